"""What both search policies share: the checks of their options, their work arrays per game and
their counters."""

from __future__ import annotations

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


class SearchPolicy(SeededPolicy):
    """A search with a compiled play-out (``rollout=NAME``), its workspace and its counters."""

    def __init__(self, rollout: str, seed=None):
        super().__init__(seed)
        self.rollout_name = rollout
        self.rollout = check_rollout(rollout)
        self._space: Workspace | None = None
        self.rollouts_run = 0  # play-outs (leaves evaluated) since the policy was made; the benchmarks read them
        self.searches = 0

    def _workspace(self, state: GameState) -> Workspace:
        if self._space is None or self._space.game is not state.game:
            self._space = Workspace(state, self.rollout)
        return self._space

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"
