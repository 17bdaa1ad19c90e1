"""What both search policies share: the checks of their options, their work arrays per game,
their counters, and the loop that runs a compiled search in parts (:meth:`SearchPolicy.run_in_chunks`).

A compiled search hands nothing back to Python while it runs, so neither Ctrl-C (Python's
handler runs between bytecodes) nor a clock is seen inside one call. The searches' resumable
kernels (``uct_steps``, ``flat_mc_steps``) therefore work at most a budget of steps a call (a
selection, a play-out's start, or one decision of a play-out) and keep where they are in a
``progress`` array; the policy calls them again until the search is done, each call sized to
about :data:`CHUNK_SECONDS` from the steps per second it has measured on that board. A search run
in parts draws the same numbers in the same order as in one call, so a rollout budget decides
exactly as before.
"""

from __future__ import annotations

import time

import numpy as np

from atlatl_marl.engine.game import GameState
from atlatl_marl.engine.random_stream import GeneratorStream

from ..base import SeededPolicy
from ..kinds import ROLLOUT_KINDS
from .actions import new_moves
from .evaluators import new_play_out


def check_rollout(rollout: str) -> int:
    if rollout not in ROLLOUT_KINDS:
        raise ValueError(f"unknown rollout {rollout!r}; choose one of: {', '.join(ROLLOUT_KINDS)}")
    return ROLLOUT_KINDS[rollout]


def check_count(name: str, value, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= value <= high:
        raise ValueError(f"{name} must be an integer in {low}..{high:,}, got {value!r}")
    return int(value)


#: About how long one compiled call of a search works before it hands back to Python.
CHUNK_SECONDS = 0.005
#: The steps of a board's first call, before a step's time is known there.
FIRST_CHUNK_STEPS = 16
#: The most the measured steps per second (and so a call's budget) grows from one call to the
#: next: a measure over a few microseconds is rough.
CHUNK_GROWTH = 8
#: ``progress`` entries of the resumable kernels: play-outs finished (UCT's passes), the leaf
#: whose play-out is under way (-1: none), the steps run; flat Monte Carlo's: the candidate being
#: scored, whether its play-out is under way (1) or not (0), its candidates in all.
DONE, LEAF, STEPS, CANDIDATE, PLAYING, CANDIDATES = range(6)


class Workspace:
    """Work arrays for one game's shapes: a position to play out in, the actions' arrays
    (``Moves``), the compiled play-out and flat Monte Carlo's per-action buffers."""

    def __init__(self, state: GameState, rollout: int):
        game = state.game
        self.game = game
        self.work = state.clone().dynamic
        self.moves = new_moves(game)
        self.play_out = new_play_out(rollout)
        self.candidates = np.empty(game.num_actions, np.int64)
        self.values = np.empty(game.num_actions, np.float64)
        self.stream = GeneratorStream()
        self.progress = np.zeros(6, np.int64)
        self.steps_per_s: float | None = None  # measured on this board by run_in_chunks

    def fresh_progress(self) -> np.ndarray:
        """``progress`` for a search that has not begun."""
        p = self.progress
        p[:] = 0
        p[LEAF] = -1
        return p


class SearchPolicy(SeededPolicy):
    """A search with a compiled play-out (``rollout=NAME``), its workspace and its counters."""

    def __init__(self, rollout: str, seed=None):
        super().__init__(seed)
        self.rollout_name = rollout
        self.rollout = check_rollout(rollout)
        self._space: Workspace | None = None
        self.rollouts_run = 0  # play-outs (leaves evaluated) since the policy was made; the benchmarks read them
        self.steps_run = 0  # the compiled searches' steps (selections, play-outs' starts and decisions)
        self.searches = 0

    def _workspace(self, state: GameState) -> Workspace:
        if self._space is None or self._space.game is not state.game:
            self._space = Workspace(state, self.rollout)
        return self._space

    @staticmethod
    def run_in_chunks(space: Workspace, advance, deadline: float | None = None) -> bool:
        """Call ``advance(budget)``, a resumable kernel's call that works at most ``budget`` steps
        and says whether the search is done, until it is (True) or ``time.perf_counter()`` has
        passed ``deadline`` (False). Each call's budget is about :data:`CHUNK_SECONDS` of work
        (less when the deadline is nearer) at the steps per second measured on this board, so
        Ctrl-C raises ``KeyboardInterrupt`` here within a few milliseconds."""
        while True:
            rate = space.steps_per_s
            if rate is None:
                budget = FIRST_CHUNK_STEPS
            else:
                seconds = CHUNK_SECONDS if deadline is None else \
                    min(CHUNK_SECONDS, max(deadline - time.perf_counter(), 0.0))
                budget = max(1, int(rate * seconds))
            started = time.perf_counter()
            if advance(budget):
                return True
            now = time.perf_counter()
            # the whole budget was worked: a fresh measure of a step's time
            measured = budget / max(now - started, 1e-9)
            space.steps_per_s = measured if rate is None else min(measured, CHUNK_GROWTH * rate)
            if deadline is not None and now >= deadline:
                return False

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"
