"""The two random baselines.

``random`` is Atlatl's random actor: the first unit (in unit order) that has any move or fire
target takes one of them uniformly at random; the faction passes only when no unit can act.
In the env the unit on move is exactly that unit, so the policy draws uniformly from its legal
non-skip actions.

``random-uniform`` is the learner's interface played at random, one reading of the paper's
"random-actions model": each unit is put to it once per phase, in unit order, and it draws one
of the 7 actions (0 = leave the unit, 1..6 = a neighbour) uniformly; an illegal draw does
nothing. Through the env's skip semantics it skips every unit it has already decided this
phase.
"""

from __future__ import annotations

import numpy as np

from atlatl_marl.rules import NUM_ACTIONS_RING1, SKIP, GameState

from .base import SeededPolicy


class RandomActor(SeededPolicy):
    name = "random"

    def act(self, state: GameState) -> int:
        legal = np.flatnonzero(state.legal_action_mask()[1:]) + 1
        if not len(legal):
            return SKIP
        return int(legal[self.rng.integers(len(legal))])


class OncePerUnit:
    """Tracks the paper's interface: in each phase, each unit is decided once, in unit order.

    A unit at or before the last unit decided in the current phase has had its turn, so the
    policy skips it when the env puts it on move again.
    """

    def __init__(self):
        self.key = None
        self.last_decided = -1

    def already_decided(self, state: GameState) -> bool:
        key = (id(state.game), state.phases_complete)
        if key != self.key:
            self.key, self.last_decided = key, -1
        return state.unit_on_move <= self.last_decided

    def mark(self, state: GameState) -> None:
        self.last_decided = state.unit_on_move


class RandomUniform(SeededPolicy):
    name = "random-uniform"

    def __init__(self, seed=None):
        super().__init__(seed)
        self.turns = OncePerUnit()

    def reset(self, seed=None) -> None:
        super().reset(seed)
        self.turns = OncePerUnit()

    def act(self, state: GameState) -> int:
        if self.turns.already_decided(state):
            return SKIP
        self.turns.mark(state)
        action = int(self.rng.integers(NUM_ACTIONS_RING1))
        return action if state.legal_action_mask()[action] else SKIP
