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

from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.game import GameState
from atlatl_marl.engine.rules import NUM_ACTIONS_RING1, SKIP, draw_integer, legal_action_mask

from .base import SeededPolicy
from .turns import TurnMemory, take_turn


@kernel(allocates=False)
def random_actor_decision(static, dynamic, rng, mask, scratch):
    """One of the unit on move's legal non-skip actions, uniformly."""
    legal_action_mask(static, dynamic, mask, scratch)
    count = 0
    for a in range(1, mask.shape[0]):
        count += mask[a]
    if count == 0:
        return SKIP
    pick = draw_integer(rng, 0, count)
    for a in range(1, mask.shape[0]):
        if mask[a]:
            if pick == 0:
                return a
            pick -= 1
    return SKIP


@kernel(allocates=False)
def random_uniform_decision(static, dynamic, rng, memory, mask, scratch):
    """A uniform draw of the 7 learner actions for a unit's turn; illegal draws do nothing."""
    if not take_turn(dynamic, memory):
        return SKIP
    action = draw_integer(rng, 0, NUM_ACTIONS_RING1)
    legal_action_mask(static, dynamic, mask, scratch)
    return action if mask[action] else SKIP


class RandomActor(SeededPolicy):
    name = "random"

    def act(self, state: GameState) -> int:
        mask = np.empty(state.game.num_actions, dtype=np.int8)
        return int(state.run(random_actor_decision, state.game.static, state.dynamic, self.rng, mask, state._scratch))


class RandomUniform(SeededPolicy):
    name = "random-uniform"

    def __init__(self, seed=None):
        super().__init__(seed)
        self.turns = TurnMemory()

    def reset(self, seed=None) -> None:
        super().reset(seed)
        self.turns = TurnMemory()

    def act(self, state: GameState) -> int:
        mask = np.empty(state.game.num_actions, dtype=np.int8)
        return int(state.run(random_uniform_decision, state.game.static, state.dynamic, self.rng, self.turns.memory,
                             mask, state._scratch))
