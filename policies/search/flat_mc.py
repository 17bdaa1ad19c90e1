"""Flat Monte Carlo (``flat-mc``): each legal action of the unit on move scored by ``rollouts``
evaluations of the position it leads to (the compiled play-outs), the best mean for its faction
taken (the first on ties)."""

from __future__ import annotations

import math

import numpy as np

from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.game import GameState
from atlatl_marl.engine.random_stream import GeneratorStream, as_stream
from atlatl_marl.engine.rules import BLUE, CLOCK_FACTION, apply_decision
from atlatl_marl.engine.state import copy_dynamic

from ..kinds import UNIFORM_ROLLOUT
from ..registry import MAX_ROLLOUTS
from .actions import legal_codes, moves_from_scratch
from .evaluators import leaf_start, leaf_steps, position_value
from .policy import CANDIDATE, CANDIDATES, DONE, PLAYING, STEPS, SearchPolicy, check_count
from .room import FLAT_MC_ROOM, new_opponent_room


@kernel(allocates=False)
def flat_mc_candidates(static, root, candidates, values, moves):
    """The unit on move's legal actions into ``candidates``, ``values`` -inf everywhere but 0.0
    for a lone legal action (nothing is played for it); how many."""
    n = legal_codes(static, root, moves.mask, moves.scratch, candidates)
    for a in range(moves.mask.shape[0]):
        values[a] = -math.inf
    if n == 1:
        values[candidates[0]] = 0.0
    return n


@kernel(allocates=False)
def flat_mc_decision(static, root, work, rng, rollouts, evaluator, candidates, values, moves):
    """The unit on move's legal action with the best mean of ``rollouts`` values from
    ``evaluator`` for its faction, and the evaluations run (none when only one action is legal).

    ``values[a]`` is left holding action ``a``'s mean for the faction on move (-inf where it is
    illegal; with one legal action, that action's 0.0, since nothing was played): a teacher's
    per-action estimates, which learning from search regresses on."""
    n = flat_mc_candidates(static, root, candidates, values, moves)
    if n == 1:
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


@kernel(allocates=False)
def flat_mc_begin(static, root, candidates, values, moves, progress):
    """Ready ``flat_mc_steps`` for a decision from ``root``: its legal actions listed in
    ``candidates`` and counted in ``progress[CANDIDATES]``, ``values`` as ``flat_mc_decision``
    leaves them before any play-out, the rest of ``progress`` zero. Returns the count."""
    n = flat_mc_candidates(static, root, candidates, values, moves)
    progress[:] = 0
    progress[CANDIDATES] = n
    return n


@kernel(allocates=False)
def flat_mc_steps(static, root, work, rng, rollouts, evaluator, candidates, values, moves, progress, budget):
    """``flat_mc_decision``'s play-outs in parts: go on with the decision ``flat_mc_begin``
    readied for at most ``budget`` steps (a play-out's start, or one of its decisions); True
    once every candidate's mean is in ``values``. ``progress``: the candidate being scored, the
    play-outs of it finished, whether one is under way, the steps run; its running total is kept
    in its ``values`` entry. Run in parts of any sizes, it draws and sums as one
    ``flat_mc_decision`` call does."""
    n = progress[CANDIDATES]
    if n == 1:
        return True
    side = 1.0 if root.clock[CLOCK_FACTION] == BLUE else -1.0
    steps = 0
    finished = True
    while progress[CANDIDATE] < n:
        a = candidates[progress[CANDIDATE]]
        if progress[PLAYING] == 0:
            if steps >= budget:
                finished = False
                break
            if progress[DONE] == 0:
                values[a] = 0.0
            copy_dynamic(work, root)
            apply_decision(a, static, work, moves.scratch)
            if moves.fast and evaluator.rollout == UNIFORM_ROLLOUT:  # position_value's bitboards
                moves_from_scratch(static, work, moves)
            leaf_start(evaluator)
            progress[PLAYING] = 1
            steps += 1
        done, value, used = leaf_steps(evaluator, static, work, rng, moves, budget - steps)
        steps += used
        if not done:
            finished = False
            break
        values[a] += value
        progress[PLAYING] = 0
        progress[DONE] += 1
        if progress[DONE] == rollouts:
            values[a] = side * values[a] / rollouts
            progress[DONE] = 0
            progress[CANDIDATE] += 1
    progress[STEPS] += steps
    return finished


@kernel(allocates=False)
def flat_mc_steps_on_stream(static, root, work, stream, rollouts, evaluator, candidates, values, moves, progress,
                            budget):
    """``flat_mc_steps`` drawing from the generator state ``stream`` (see ``GeneratorStream``)."""
    return flat_mc_steps(static, root, work, as_stream(stream), rollouts, evaluator, candidates, values, moves,
                         progress, budget)


@kernel(allocates=False)
def flat_mc_choice(candidates, values, n):
    """``flat_mc_decision``'s choice once ``flat_mc_steps`` is done: the first of the ``n``
    candidates with the best mean."""
    best_action = candidates[0]
    best = -math.inf
    for k in range(n):
        if values[candidates[k]] > best:
            best = values[candidates[k]]
            best_action = candidates[k]
    return best_action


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
        static, root, candidates, values, moves = state.game.static, state.dynamic, space.candidates, space.values, \
            space.moves
        # state.run: the compiled code without numba's dispatch on the named tuples, per call
        n = state.run(flat_mc_begin, static, root, candidates, values, moves, space.progress)
        if n > 1:  # the play-outs, in calls of a few milliseconds' work (SearchPolicy.run_in_chunks)
            on_stream = GeneratorStream.usable(self.rng)
            step = flat_mc_steps_on_stream if on_stream else flat_mc_steps
            rng = space.stream.take(self.rng) if on_stream else self.rng
            rollouts, play_out, work, progress = self.rollouts, space.play_out, space.work, space.progress
            try:
                self.run_in_chunks(space, lambda budget: state.run(step, static, root, work, rng, rollouts, play_out,
                                                                   candidates, values, moves, progress, budget))
            finally:
                if on_stream:
                    space.stream.give_back(self.rng)
                self.steps_run += int(progress[STEPS])
        action = state.run(flat_mc_choice, candidates, values, n)
        self.searches += 1
        self.rollouts_run += n * self.rollouts if n > 1 else 0
        return int(action), values


__all__ = ["FlatMonteCarlo", "flat_mc_begin", "flat_mc_choice", "flat_mc_decision", "flat_mc_decision_on_stream",
           "flat_mc_steps", "flat_mc_steps_on_stream"]
