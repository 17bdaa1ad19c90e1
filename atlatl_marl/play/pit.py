"""Many games between two policies (``pit``), over several processes.

Game ``i`` of a run seeded ``S`` is :func:`atlatl_marl.play.games.start_game`'s, whoever plays
it: a worker process, the compiled loop, or the batched runner; so results do not depend on how
games are spread over workers.
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass

import numpy as np

from atlatl_marl.play.compiled import play_compiled_range
from atlatl_marl.engine.source import ScenarioSource
from atlatl_marl.play.games import play_game, start_game
from policies import make_policy
from policies.builtin import compiled_kinds


#: The most games one run plays: their scores are kept in memory (8 bytes a game).
MAX_GAMES = 10**8
#: The most processes a run of games (pit, a league, a sweep's cells) starts at once: each is an
#: interpreter of about 150 MB (with torch and a model, several hundred), and more than the
#: cores only wait.
MAX_WORKERS = 64


def _play_range(args) -> tuple[int, np.ndarray, np.ndarray]:
    """Worker body: play games ``start..stop-1``; returns their scores and decision counts."""
    source, blue_name, red_name, seed, start, stop = args
    blue = make_policy(blue_name)
    red = make_policy(red_name)
    kinds = compiled_kinds(blue, red)
    if kinds is not None:  # the whole range in one compiled call, same games
        return (start, *play_compiled_range(source, seed, start, stop, *kinds))
    scores = np.empty(stop - start)
    decisions = np.empty(stop - start, dtype=np.int64)
    for k, i in enumerate(range(start, stop)):
        game, rng = start_game(source, seed, i)
        blue.reset(rng)
        red.reset(rng)
        result = play_game(game.new_initial_state(), blue, red)
        scores[k] = result.score
        decisions[k] = result.decisions
    return start, scores, decisions


@dataclass
class PitResult:
    blue: str
    red: str
    source: str
    seed: int
    scores: np.ndarray
    decisions: int
    seconds: float
    workers: int

    @property
    def games(self) -> int:
        return len(self.scores)

    @property
    def mean(self) -> float:
        return float(self.scores.mean())

    @property
    def std(self) -> float:
        return float(self.scores.std(ddof=1)) if self.games > 1 else 0.0

    @property
    def sem(self) -> float:
        return self.std / math.sqrt(self.games) if self.games > 1 else 0.0

    def summary(self) -> dict:
        return {
            "blue": self.blue, "red": self.red, "scenario": self.source, "seed": self.seed,
            "games": self.games, "mean": self.mean, "sem": self.sem, "std": self.std,
            "min": float(self.scores.min()), "max": float(self.scores.max()),
            "blue_wins": int((self.scores > 0).sum()), "draws": int((self.scores == 0).sum()),
            "red_wins": int((self.scores < 0).sum()),
            "decisions": self.decisions, "seconds": self.seconds,
            "games_per_s": self.games / max(self.seconds, 1e-9),  # finite: the summary is strict JSON
            "decisions_per_s": self.decisions / max(self.seconds, 1e-9),
            "workers": self.workers,
        }


class GameTally:
    """What every runner of many games keeps: blue's scores in game order, the decision count,
    the progress bar (shown when ``progress`` is true, or by default on a terminal) and the
    clock; :meth:`result` makes the :class:`PitResult`. Use it as a context manager, so the
    bar is closed however the run ends."""

    def __init__(self, games: int, label: str, progress: bool | None = None):
        if not 1 <= games <= MAX_GAMES:
            raise ValueError(f"games must be in 1..{MAX_GAMES:,}, got {games}")
        self.scores = np.empty(games)
        self.decisions = 0
        if progress is None:
            progress = sys.stderr.isatty()
        self._bar = None
        if progress:
            from tqdm import tqdm

            self._bar = tqdm(total=games, unit="game", desc=label, file=sys.stderr)
        self._started = time.perf_counter()

    def add(self, start: int, scores, decisions: int) -> None:
        """Games ``start, start + 1, ...`` ended with blue's ``scores`` after ``decisions`` in all."""
        scores = np.atleast_1d(scores)
        self.scores[start:start + len(scores)] = scores
        self.decisions += int(decisions)
        if self._bar is not None:
            self._bar.update(len(scores))

    def result(self, blue: str, red: str, source: ScenarioSource, seed: int, workers: int) -> PitResult:
        return PitResult(blue, red, source.describe(), seed, self.scores, self.decisions,
                         time.perf_counter() - self._started, workers)

    def __enter__(self) -> "GameTally":
        return self

    def __exit__(self, *exc) -> None:
        if self._bar is not None:
            self._bar.close()


def pit(blue: str, red: str, source: ScenarioSource, games: int, seed: int = 0, workers: int = 1,
        progress: bool | None = None, chunk: int | None = None) -> PitResult:
    """Play ``games`` games of ``blue`` against ``red`` (policy names); blue's scores in game order.

    Game 0 is played once before the clock starts, so that compiling the rules (on a machine's
    first run) is not counted in the speed, and forked workers start with the compiled code."""
    if not 1 <= games <= MAX_GAMES:
        raise ValueError(f"games must be in 1..{MAX_GAMES:,}, got {games}")
    make_policy(blue), make_policy(red)  # fail fast on a bad name, before any worker starts
    _play_range((source, blue, red, seed, 0, 1))
    workers = max(1, min(int(workers), games))
    if chunk is None:
        chunk = max(1, min(500, math.ceil(games / (workers * 8))))
    tasks = [(source, blue, red, seed, s, min(s + chunk, games)) for s in range(0, games, chunk)]
    with GameTally(games, f"{blue} vs {red}", progress) as tally:
        if workers == 1:
            results = map(_play_range, tasks)
            for start, scores, decisions in results:
                tally.add(start, scores, decisions.sum())
        else:
            import multiprocessing as mp

            # the pool is terminated on the way out, also when interrupted
            with mp.get_context("fork" if os.name == "posix" else "spawn").Pool(workers) as pool:
                for start, scores, decisions in pool.imap_unordered(_play_range, tasks):
                    tally.add(start, scores, decisions.sum())
        return tally.result(blue, red, source, seed, workers)
