"""Flat Monte Carlo (``flat-mc``): each legal action of the unit on move scored by ``rollouts``
evaluations of the position it leads to (the compiled play-outs), the best mean for its faction
taken (the first on ties)."""

from __future__ import annotations

import math

import numpy as np

from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.game import GameState
from atlatl_marl.engine.random_stream import GeneratorStream, as_stream
from atlatl_marl.engine.rules import BLUE, CLOCK_FACTION, apply_decision, legal_action_mask
from atlatl_marl.engine.state import copy_dynamic

from ..registry import MAX_ROLLOUTS
from .evaluators import position_value
from .policy import SearchPolicy, check_count
from .room import FLAT_MC_ROOM, new_opponent_room


@kernel(allocates=False)
def flat_mc_decision(static, root, work, rng, rollouts, evaluator, candidates, values, moves):
    """The unit on move's legal action with the best mean of ``rollouts`` values from
    ``evaluator`` for its faction, and the evaluations run (none when only one action is legal).

    ``values[a]`` is left holding action ``a``'s mean for the faction on move (-inf where it is
    illegal; with one legal action, that action's 0.0, since nothing was played): a teacher's
    per-action estimates, which learning from search regresses on."""
    mask = moves.mask
    legal_action_mask(static, root, mask, moves.scratch)
    n = 0
    for a in range(mask.shape[0]):
        values[a] = -math.inf
        if mask[a]:
            candidates[n] = a
            n += 1
    if n == 1:
        values[candidates[0]] = 0.0
        return candidates[0], 0
    side = 1.0 if root.clock[CLOCK_FACTION] == BLUE else -1.0
    best_action = candidates[0]
    best = -math.inf
    for k in range(n):
        total = 0.0
        for _ in range(rollouts):
            copy_dynamic(work, root)
            apply_decision(candidates[k], static, work, moves.scratch)
            total += position_value(evaluator, static, work, rng, moves)
        mean = side * total / rollouts
        values[candidates[k]] = mean
        if mean > best:
            best = mean
            best_action = candidates[k]
    return best_action, n * rollouts


@kernel(allocates=False)
def flat_mc_decision_on_stream(static, root, work, stream, rollouts, evaluator, candidates, values, moves):
    """``flat_mc_decision`` drawing from the generator state ``stream`` (see ``GeneratorStream``)."""
    return flat_mc_decision(static, root, work, as_stream(stream), rollouts, evaluator, candidates, values, moves)


class FlatMonteCarlo(SearchPolicy):
    """``flat-mc:rollouts=K,rollout=NAME``: K play-outs of each legal action, the best mean."""

    def __init__(self, rollouts: int = 32, rollout: str = "pass-agg", seed=None):
        super().__init__(rollout, seed)
        self.rollouts = check_count("rollouts", rollouts, 1, MAX_ROLLOUTS)
        self.name = f"flat-mc:rollouts={self.rollouts},rollout={rollout}"

    @classmethod
    def lends_room(cls, options: dict) -> bool:
        """Every flat-mc spec plays inside a compiled loop."""
        return True

    def act(self, state: GameState) -> int:
        return self.act_with_values(state)[0]

    def opponent_room(self, max_units: int, hexes: int, num_actions: int, games: int):
        """This policy as a compiled loop's opponent, for ``games`` games of at most
        ``max_units`` units on ``hexes`` hexes (``opponent.opponent_decision``)."""
        return new_opponent_room(FLAT_MC_ROOM, self.rollouts, self.rollout, math.nan, 1, max_units, hexes,
                                 num_actions, games)

    def act_with_values(self, state: GameState) -> tuple[int, np.ndarray]:
        """The decision and each action's mean play-out score for the faction on move (-inf:
        illegal), the array being the policy's own, overwritten by the next decision."""
        space = self._workspace(state)
        rest = (self.rollouts, space.play_out, space.candidates, space.values, space.moves)
        # state.run: the compiled code without numba's dispatch on the named tuples, per call
        if GeneratorStream.usable(self.rng):
            try:
                action, played = state.run(flat_mc_decision_on_stream, state.game.static, state.dynamic, space.work,
                                           space.stream.take(self.rng), *rest)
            finally:
                space.stream.give_back(self.rng)
        else:
            action, played = state.run(flat_mc_decision, state.game.static, state.dynamic, space.work, self.rng,
                                       *rest)
        self.searches += 1
        self.rollouts_run += int(played)
        return int(action), space.values


__all__ = ["FlatMonteCarlo", "flat_mc_decision", "flat_mc_decision_on_stream"]
