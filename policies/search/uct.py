"""Atlatl's UCT (``mctsearch.uct_search`` as its ``mcts`` AI plays it): the drivers and the policy.

* :func:`uct_iterations`, the compiled driver: select, play out with a compiled evaluator
  (:class:`~.evaluators.PlayOut`), back up, all in one kernel;
* :func:`search_in_lockstep`, the Python driver: one round selects a leaf in each of many trees,
  hands all the leaves to one Python evaluator call, then expands and backs up each tree;
* :class:`UCTSearch`, the ``mcts`` policy: it searches with either driver and plays the line
  found (:mod:`.plans`).

The default constant ``c`` is Atlatl's (``tree.merit_of``).
"""

from __future__ import annotations

import math
import time
from typing import Sequence

import numpy as np

from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.game import GameState
from atlatl_marl.engine.random_stream import GeneratorStream, as_stream
from atlatl_marl.engine.rules import BLUE, CLOCK_ON_MOVE, SKIP
from atlatl_marl.engine.state import copy_dynamic

from ..registry import DEFAULT_NODES, MAX_MS, MAX_NODES, MAX_ROLLOUTS
from .actions import faction_actions, moves_at_root, moves_from_root, moves_list, new_moves
from .evaluators import Evaluator, Leaf, leaf_start, leaf_steps, leaf_value, make_evaluator
from .plans import REPLAN, new_plans, plan_store, planned_action
from .policy import DONE, LEAF, STEPS, SearchPolicy, check_count
from .room import MCTS_ROOM, new_opponent_room
from .tree import LINE_ROOM, backup, best_line, expand, merit_of, new_tree, select, tree_start

#: The passes an ``ms=`` search asks ``uct_steps`` for: more than any clock allows.
UNBOUNDED = 2**62


def merit_constant(game) -> float:
    """``merit_of`` a game's first position."""
    return float(merit_of(game.static, game.new_initial_state().dynamic, float(game.city_score)))


@kernel(allocates=False)
def uct_start(static, root, tree, moves):
    """Empty the tree down to its root, the position ``root``, and ready ``moves`` for it."""
    moves_at_root(static, root, moves)
    tree_start(tree, faction_actions(static, root, moves.codes, moves.mask, moves.scratch))


@kernel(allocates=False)
def uct_iterations(static, root, work, rng, tree, iterations, c, evaluator, moves):
    """Run ``iterations`` more select / play out / back up passes with the compiled evaluator
    ``evaluator``; returns the play-outs run."""
    for _ in range(iterations):
        copy_dynamic(work, root)
        moves_from_root(moves)
        node = select(static, work, rng, tree, c, None, moves)
        backup(tree, node, leaf_value(evaluator, static, work, rng, moves))
    return iterations


@kernel(allocates=False)
def uct_steps(static, root, work, rng, tree, iterations, c, evaluator, moves, progress, budget):
    """``uct_iterations`` in parts: go on with the search ``progress`` describes (int64:
    ``progress[DONE]`` passes finished, ``progress[LEAF]`` the leaf whose play-out is under way or
    -1, ``progress[STEPS]`` the steps run) for at most ``budget`` steps (a selection, or one
    decision of a play-out), until ``iterations`` passes are finished; True when they are.
    Started with ``progress`` ``(0, -1, 0)``, a search run in parts of any sizes draws, and grows
    the tree, as one ``uct_iterations(iterations)`` call does."""
    steps = 0
    while True:
        if progress[LEAF] < 0:
            if progress[DONE] >= iterations or steps >= budget:
                break
            copy_dynamic(work, root)
            moves_from_root(moves)
            progress[LEAF] = select(static, work, rng, tree, c, None, moves)
            leaf_start(evaluator)
            steps += 1
        done, value, used = leaf_steps(evaluator, static, work, rng, moves, budget - steps)
        steps += used
        if not done:
            break
        backup(tree, progress[LEAF], value)
        progress[DONE] += 1
        progress[LEAF] = -1
    progress[STEPS] += steps
    return progress[LEAF] < 0 and progress[DONE] >= iterations


@kernel(allocates=False)
def uct_steps_on_stream(static, root, work, stream, tree, iterations, c, evaluator, moves, progress, budget):
    """``uct_steps`` drawing from the generator state ``stream`` (see ``GeneratorStream``)."""
    return uct_steps(static, root, work, as_stream(stream), tree, iterations, c, evaluator, moves, progress, budget)


@kernel(allocates=False)
def uct_iterations_on_stream(static, root, work, stream, tree, iterations, c, evaluator, moves):
    """``uct_iterations`` drawing from the generator state ``stream`` (see ``GeneratorStream``)."""
    return uct_iterations(static, root, work, as_stream(stream), tree, iterations, c, evaluator, moves)


class TreeSearch:
    """One tree of the Python driver, emptied down to the root ``root``: its generator, its
    constant ``c``, a work position and its own ``Moves`` (the actions' work arrays)."""

    def __init__(self, root: GameState, tree, rng: np.random.Generator, c: float, moves=None):
        self.root, self.tree, self.rng, self.c = root, tree, rng, c
        self.moves = new_moves(root.game) if moves is None else moves
        self.work = root.clone()
        uct_start(root.game.static, root.dynamic, tree, self.moves)


def search_in_lockstep(searches: Sequence[TreeSearch], evaluator: Evaluator, rounds: int) -> int:
    """Run ``rounds`` rounds over every tree: each selects one leaf, one ``evaluator.evaluate``
    call scores all the leaves that are not terminal (a terminal is worth its final score),
    and each tree expands (with priors) and backs up its leaf. Returns the leaves backed up."""
    priors = True if evaluator.gives_priors else None
    for _ in range(rounds):
        leaves, asked = [], []
        for s in searches:
            static, work = s.root.game.static, s.work.dynamic
            copy_dynamic(work, s.root.dynamic)
            moves_from_root(s.moves)
            node = select(static, work, s.rng, s.tree, s.c, priors, s.moves)
            n = moves_list(static, work, s.moves)
            leaves.append((node, n, s.moves.codes[:n].copy()))
            if work.clock[CLOCK_ON_MOVE] >= 0:
                asked.append(len(leaves) - 1)
        values = np.array([s.work.score for s in searches], np.float64)
        if asked:
            batch = [Leaf(searches[i].work.clone(), leaves[i][2], searches[i].rng) for i in asked]
            estimates, child_priors = evaluator.evaluate(batch)
            for j, i in enumerate(asked):
                values[i] = estimates[j]
                if priors is not None:
                    node, n, codes = leaves[i]
                    expand(searches[i].tree, node, searches[i].work.dynamic, codes, n,
                           np.asarray(child_priors[j], np.float64))
        for s, (node, _, _), value in zip(searches, leaves, values):
            backup(s.tree, node, float(value))
    return rounds * len(searches)


class UCTSearch(SearchPolicy):
    """``mcts:rollouts=N`` (or ``ms=T``), ``rollout=NAME``, ``c=C``, ``nodes=M``, ``evaluator=E``:
    Atlatl's UCT, or with a registered evaluator (``register_evaluator``) its values and priors."""

    def __init__(self, rollouts: int = 1000, ms: float | None = None, rollout: str = "random",
                 c: float | None = None, nodes: int = DEFAULT_NODES, evaluator: str | Evaluator | None = None,
                 seed=None):
        super().__init__(rollout, seed)
        self.rollouts = check_count("rollouts", rollouts, 1, MAX_ROLLOUTS)
        if ms is not None and not (isinstance(ms, (int, float)) and 1 <= ms <= MAX_MS):
            raise ValueError(f"ms must be a number of milliseconds in 1..{MAX_MS:,.0f}, got {ms!r}")
        if c is not None and not (isinstance(c, (int, float)) and 0 <= c < math.inf):
            raise ValueError(f"c must be a finite number >= 0, got {c!r}")
        self.ms = None if ms is None else float(ms)
        self.c = None if c is None else float(c)
        self.nodes = check_count("nodes", nodes, 2, MAX_NODES)
        self.evaluator = make_evaluator(evaluator) if isinstance(evaluator, str) else evaluator
        budget = f"ms={self.ms:g}" if self.ms is not None else f"rollouts={self.rollouts}"
        self.name = f"mcts:{budget},rollout={rollout}" + ("" if c is None else f",c={self.c:g}") \
            + ("" if self.nodes == DEFAULT_NODES else f",nodes={self.nodes}") \
            + (f",evaluator={evaluator}" if isinstance(evaluator, str) else "")
        capacity = self.nodes if self.ms is not None else min(self.nodes, self.rollouts + 1)
        self.tree = new_tree(capacity)
        self._line = np.empty(LINE_ROOM, np.int64)
        self._plans = None
        self._constants: dict[int, float] = {}

    @classmethod
    def lends_room(cls, options: dict) -> bool:
        """Only a repeatable search with the compiled play-outs plays inside a compiled loop."""
        return options.get("ms") is None and options.get("evaluator") is None

    def reset(self, seed=None) -> None:
        super().reset(seed)
        self._plans = None

    def opponent_room(self, max_units: int, hexes: int, num_actions: int, games: int):
        """This policy as a compiled loop's opponent (``opponent.opponent_decision``), for ``games``
        games of at most ``max_units`` units on ``hexes`` hexes; with a rollout budget only."""
        if self.ms is not None or self.evaluator is not None:
            raise ValueError("a compiled loop plays mcts with a rollout budget (rollouts=) and its play-outs, "
                             "not ms= or evaluator=")
        return new_opponent_room(MCTS_ROOM, self.rollouts, self.rollout, math.nan if self.c is None else self.c,
                                 self.tree.parent.shape[0], max_units, hexes, num_actions, games)

    def merit(self, state: GameState) -> float:
        if self.c is not None:
            return self.c
        key = id(state.game)
        if key not in self._constants:
            self._constants = {key: merit_constant(state.game)}
        return self._constants[key]

    def _run(self, iterate) -> None:
        """The Python driver: call ``iterate(count)`` for the rollout budget, or in growing chunks
        (from one round) until ``ms`` is up."""
        if self.ms is None:
            self.rollouts_run += iterate(self.rollouts)
            return
        deadline = time.perf_counter() + self.ms / 1000.0
        chunk = 1
        while True:
            started = time.perf_counter()
            self.rollouts_run += iterate(chunk)
            now = time.perf_counter()
            if now >= deadline:
                break
            per_iteration = (now - started) / chunk
            chunk = int(max(1, min(chunk * 4, (deadline - now) / max(per_iteration, 1e-9) / 2)))

    def search(self, state: GameState) -> list[int]:
        """The faction-level line the search finds from ``state``, the faction's own moves only."""
        space = self._workspace(state)
        static, root, tree, c = state.game.static, state.dynamic, self.tree, self.merit(state)
        if self.evaluator is not None:
            if self.evaluator.gives_priors and self.ms is None:
                # each expansion adds all of a leaf's children at once
                room = min(self.nodes, (self.rollouts + 1) * (space.moves.codes.shape[0]))
                if tree.parent.shape[0] < room:
                    tree = self.tree = new_tree(room)
            lockstep = [TreeSearch(state, tree, self.rng, c, space.moves)]
            self._run(lambda count: search_in_lockstep(lockstep, self.evaluator, count))
        else:
            # the compiled driver, in calls of a few milliseconds' work each (SearchPolicy.run_in_chunks):
            # Ctrl-C and the clock are seen between them, and a rollout budget grows the same tree
            deadline = None if self.ms is None else time.perf_counter() + self.ms / 1000.0
            iterations = self.rollouts if self.ms is None else UNBOUNDED
            # state.run: the compiled code without numba's dispatch on the named tuples, per call
            state.run(uct_start, static, root, tree, space.moves)
            progress = space.fresh_progress()
            on_stream = GeneratorStream.usable(self.rng)
            step = uct_steps_on_stream if on_stream else uct_steps
            rng = space.stream.take(self.rng) if on_stream else self.rng
            work, play_out, moves = space.work, space.play_out, space.moves
            try:
                self.run_in_chunks(space, lambda budget: state.run(step, static, root, work, rng, tree, iterations, c,
                                                                   play_out, moves, progress, budget), deadline)
            finally:
                if on_stream:
                    space.stream.give_back(self.rng)
                self.rollouts_run += int(progress[DONE])
                self.steps_run += int(progress[STEPS])
        self.searches += 1
        side = 1.0 if state.faction_on_move == BLUE else -1.0
        return [int(a) for a in self._line[:best_line(tree, side, self._line)]]

    def act(self, state: GameState) -> int:
        if self._plans is None or self._plans[0] is not state.game:
            self._plans = (state.game, new_plans(1, state.game.num_units))
        plans = self._plans[1]
        space = self._workspace(state)
        ask = (state.game.static, state.dynamic, plans, 0, space.moves.mask, space.moves.scratch)
        action = state.run(planned_action, *ask)
        if action == REPLAN:
            line = np.asarray(self.search(state), np.int64)
            if line.shape[0] == 0:
                return SKIP
            state.run(plan_store, plans, 0, line, line.shape[0], state.dynamic)
            action = state.run(planned_action, *ask)
        # a line searched from this very position starts in step: REPLAN again cannot happen
        return SKIP if action == REPLAN else int(action)


__all__ = ["TreeSearch", "UCTSearch", "merit_constant", "search_in_lockstep",
           "uct_iterations", "uct_iterations_on_stream", "uct_start", "uct_steps", "uct_steps_on_stream"]
