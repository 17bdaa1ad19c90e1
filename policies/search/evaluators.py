"""What scores a search's leaves and orders their children: the evaluator seam.

Two kinds of evaluator serve the same tree kernels (:mod:`.tree`):

* **compiled**, :class:`PlayOut`: a play-out to the end by a built-in policy on both sides, or
  Atlatl's uniform faction-level rollout; the leaf's value is blue's final score. The compiled
  drivers (``uct_iterations``, ``flat_mc_decision``) call :func:`leaf_value` inside their own
  loop, so no Python runs per rollout. It gives no priors: children are expanded in Atlatl's
  uniformly random order.
* **Python**, anything with the :class:`Evaluator` protocol: the Python driver
  (``search_in_lockstep``) selects one leaf in each of many trees, hands all the leaves to one
  ``evaluate`` call (one batched network pass, say), then expands and backs up. An evaluator
  that ``gives_priors`` orders a leaf's children by its priors (PUCT); one that does not keeps
  Atlatl's expansion and UCB selection and only replaces the play-out.

:func:`register_evaluator` names a Python evaluator for the ``mcts`` spec's ``evaluator=``
option; :class:`PlayOutEvaluator` is the compiled play-out behind that protocol, for checking
that both drivers grow the same tree.
"""

from __future__ import annotations

from typing import Callable, NamedTuple, Protocol, Sequence

import numpy as np

from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.game import GameState
from atlatl_marl.engine.rules import CLOCK_FACTION, CLOCK_ON_MOVE, DID_ILLEGAL, apply_decision, draw_integer

from ..builtin import play_loop, policy_decision
from ..kinds import UNIFORM_ROLLOUT
from .actions import (apply_faction_action, apply_with_near, draw_with_near, faction_actions, moves_from_scratch,
                      new_moves)


class PlayOut(NamedTuple):
    """The compiled evaluator: play the leaf out with the rollout policy ``rollout``
    (``policies.kinds.ROLLOUT_KINDS``) on both sides."""

    rollout: int
    memory: np.ndarray  # int64 (2, 2): the rollout policy's turn memory, one row a faction


def new_play_out(rollout: int) -> PlayOut:
    return PlayOut(int(rollout), np.full((2, 2), -1, np.int64))


@kernel(allocates=False)
def uniform_play_out(static, dynamic, rng, tables, near, scratch):
    """Play ``dynamic`` (whose ``near`` is up to date) to the end with uniformly random
    faction-level actions on both sides; blue's score."""
    while True:
        code = draw_with_near(static, dynamic, rng, tables, near)
        if code < 0:
            return dynamic.score[0]
        apply_with_near(code, static, dynamic, tables, near, scratch)


@kernel(allocates=False)
def play_out(rollout, static, dynamic, rng, codes, memory, mask, scratch):
    """Play ``dynamic`` to the end with the rollout policy ``rollout`` on both sides; blue's score."""
    if rollout == UNIFORM_ROLLOUT:
        while dynamic.clock[CLOCK_ON_MOVE] >= 0:
            n = faction_actions(static, dynamic, codes, mask, scratch)
            apply_faction_action(codes[draw_integer(rng, 0, n)], static, dynamic, scratch)
        return dynamic.score[0]
    memory[:] = -1
    return play_loop(static, dynamic, rng, rollout, rollout, memory, mask, scratch)[0]


@kernel(allocates=False)
def leaf_value(evaluator, static, work, rng, moves):
    """The compiled evaluator's value (blue's score) of the work position, whose bitboards in
    ``moves`` are up to date; the play-out leaves ``work`` at the game's end."""
    if moves.fast and evaluator.rollout == UNIFORM_ROLLOUT:
        return uniform_play_out(static, work, rng, moves.tables, moves.near, moves.scratch)
    return play_out(evaluator.rollout, static, work, rng, moves.codes, evaluator.memory, moves.mask, moves.scratch)


@kernel(allocates=False)
def position_value(evaluator, static, work, rng, moves):
    """``leaf_value`` of a position reached without the bitboards (flat Monte Carlo's): they are
    built first where the play-out reads them."""
    if moves.fast and evaluator.rollout == UNIFORM_ROLLOUT:
        moves_from_scratch(static, work, moves)
    return leaf_value(evaluator, static, work, rng, moves)


@kernel(allocates=False)
def leaf_start(evaluator):
    """Ready the compiled evaluator for a play-out that :func:`leaf_steps` plays in parts (as
    ``play_out`` readies it: the rollout policy's turn memory forgotten)."""
    evaluator.memory[:] = -1


@kernel(allocates=False)
def leaf_steps(evaluator, static, work, rng, moves, budget):
    """At most ``budget`` decisions more of the play-out :func:`leaf_value` plays from the work
    position (its bitboards in ``moves`` up to date when it began, :func:`leaf_start` called then):
    ``(done, blue's score when done, decisions taken)``. A play-out played in parts of any sizes
    makes the decisions and the draws, in the same order, that one ``leaf_value`` call makes."""
    clock = work.clock
    steps = 0
    if moves.fast and evaluator.rollout == UNIFORM_ROLLOUT:  # uniform_play_out's loop
        while clock[CLOCK_ON_MOVE] >= 0:  # draw_with_near's -1: the game is over
            if steps >= budget:
                return False, 0.0, steps
            code = draw_with_near(static, work, rng, moves.tables, moves.near)
            apply_with_near(code, static, work, moves.tables, moves.near, moves.scratch)
            steps += 1
        return True, work.score[0], steps
    if evaluator.rollout == UNIFORM_ROLLOUT:  # play_out's loop
        while clock[CLOCK_ON_MOVE] >= 0:
            if steps >= budget:
                return False, 0.0, steps
            n = faction_actions(static, work, moves.codes, moves.mask, moves.scratch)
            apply_faction_action(moves.codes[draw_integer(rng, 0, n)], static, work, moves.scratch)
            steps += 1
        return True, work.score[0], steps
    memory = evaluator.memory
    while clock[CLOCK_ON_MOVE] >= 0:  # builtin.play_loop's, both sides the rollout policy
        if steps >= budget:
            return False, 0.0, steps
        faction = clock[CLOCK_FACTION]
        action = policy_decision(evaluator.rollout, static, work, rng, memory[faction], moves.mask, moves.scratch)
        steps += 1
        if apply_decision(action, static, work, moves.scratch)[0] == DID_ILLEGAL:
            break
    return True, work.score[0], steps


# -- Python evaluators ----------------------------------------------------------------------------

class Leaf(NamedTuple):
    """One leaf handed to a Python evaluator."""

    state: GameState  # the leaf's position: a copy the evaluator may change
    codes: np.ndarray  # int64: its faction-level actions, in the order the priors follow
    rng: np.random.Generator  # the search's generator, for an evaluator that draws


class Evaluator(Protocol):
    """A Python evaluator: the values of many leaves at once, and their children's priors."""

    #: whether ``evaluate`` returns priors, which then order every node's children (PUCT)
    gives_priors: bool

    def evaluate(self, leaves: Sequence[Leaf]) -> tuple[np.ndarray, Sequence[np.ndarray] | None]:
        """Each leaf's value from blue's side (a score estimate) and, with ``gives_priors``, a
        prior for each of its ``codes`` (non-negative; the tree uses them as they are)."""


_EVALUATORS: dict[str, Callable[[], Evaluator]] = {}


def register_evaluator(name: str, factory: Callable[[], Evaluator]) -> None:
    """Name an evaluator for ``mcts:evaluator=NAME``; ``factory()`` builds one per policy."""
    _EVALUATORS[name] = factory


def make_evaluator(name: str) -> Evaluator:
    if name not in _EVALUATORS:
        known = ", ".join(sorted(_EVALUATORS)) or "none registered"
        raise ValueError(f"mcts: unknown evaluator {name!r}; the registered ones: {known}")
    return _EVALUATORS[name]()


class PlayOutEvaluator:
    """The compiled play-out as a Python evaluator (no priors): the Python driver with it grows
    the tree the compiled driver grows, draw for draw."""

    gives_priors = False

    def __init__(self, rollout: int):
        self.play_out = new_play_out(rollout)
        self._moves = None

    def evaluate(self, leaves):
        values = np.empty(len(leaves))
        for i, leaf in enumerate(leaves):
            game = leaf.state.game
            if self._moves is None or self._moves[0] is not game:
                self._moves = (game, new_moves(game))
            values[i] = position_value(self.play_out, game.static, leaf.state.dynamic, leaf.rng, self._moves[1])
        return values, None


__all__ = ["Evaluator", "Leaf", "PlayOut", "PlayOutEvaluator", "leaf_start", "leaf_steps", "leaf_value",
           "make_evaluator", "new_play_out",
           "play_out", "position_value", "register_evaluator", "uniform_play_out"]
