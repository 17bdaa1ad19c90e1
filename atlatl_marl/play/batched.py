"""Many games in lockstep, so that policies which answer a batch of states at once (a network's
forward pass) are asked once per round for all the games waiting on them.

:func:`pit_batched` plays the same games as :func:`atlatl_marl.play.pit.pit` (same seeds, same
scores); policies without ``act_batch`` are asked game by game in between.
"""

from __future__ import annotations

import math
import os
import sys

import numpy as np

from atlatl_marl.play.games import start_game
from atlatl_marl.play.pit import GameTally, pit
from policies import is_model_name, make_policy

#: Default number of games evaluated in lockstep by :func:`pit_batched`.
DEFAULT_BATCH = 256


class _Slot:
    __slots__ = ("index", "state", "players")

    def __init__(self, index, state, players):
        self.index, self.state, self.players = index, state, players


def pit_batched(blue, red, source, games: int, seed: int = 0, batch: int = DEFAULT_BATCH,
                progress: bool | None = None, warm_up: bool = True, workers: int = 1):
    """Like :func:`atlatl_marl.play.pit` (same games, same seeds, same scores), with up to
    ``batch`` games in lockstep: every policy that has ``act_batch`` answers all of them with one
    forward pass per round. ``blue``/``red`` are policy names or built policies; a built
    policy without ``act_batch`` is used for one game at a time only when ``batch == 1``.
    With ``workers > 1`` (names only) the games are split into contiguous ranges played in
    that many fresh processes, each with its own copy of the policies."""
    batch = max(1, min(int(batch), games))
    workers = max(1, min(int(workers), games))
    names = isinstance(blue, str) and isinstance(red, str)
    if workers > 1 and not names:
        raise ValueError("workers > 1 needs the policies' names: each process builds its own")

    shared = [_build(blue), _build(red)]
    if names and warm_up:
        # game 0 once, off the clock, with the policies just built (a model is loaded once): a
        # first run's compiling is not counted in the speed
        with GameTally(1, "warm-up", False) as warm:
            _play_batched(shared, (blue, red), source, seed, 0, 1, 1, warm)
    with GameTally(games, "batched pit", progress) as tally:
        if workers == 1:
            _play_batched(shared, (blue, red), source, seed, 0, games, batch, tally)
        else:
            _play_in_processes(blue, red, source, seed, games, batch, workers, tally)
        return tally.result(_policy_label(blue), _policy_label(red), source, seed, workers)


def _build(spec):
    return make_policy(spec) if isinstance(spec, str) else spec


def _play_batched(shared, specs, source, seed: int, first: int, stop: int, batch: int, tally: GameTally) -> None:
    """Games ``first..stop-1`` with the built policies ``shared``, up to ``batch`` at once, into
    ``tally`` (at their index less ``first``)."""
    batch = max(1, min(batch, stop - first))
    batched = [hasattr(p, "act_batch") for p in shared]
    for side, spec in enumerate(specs):
        if not batched[side] and not isinstance(spec, str) and batch > 1:
            raise ValueError("a policy object without act_batch needs batch=1; pass its name instead")
    spare: list[list] = [[], []]  # per-game instances of unbatched policies, reused across games

    def players_for(blue_seed, red_seed):
        players = []
        for side, game_seed in ((0, blue_seed), (1, red_seed)):
            if batched[side]:
                p = shared[side]  # deterministic; its per-game bookkeeping is keyed by the state
            else:
                p = spare[side].pop() if spare[side] else (shared[side] if batch == 1 else _build(specs[side]))
                p.reset(game_seed)
            players.append(p)
        return players

    def start(i) -> _Slot:
        game, rng = start_game(source, seed, i)  # as pit starts it: the same game
        return _Slot(i, game.new_initial_state(), players_for(rng, rng))

    next_game = first
    active: list[_Slot] = []
    while active or next_game < stop:
        while len(active) < batch and next_game < stop:
            active.append(start(next_game))
            next_game += 1
        waiting: dict[int, list[_Slot]] = {}
        still = []
        decisions = 0
        for slot in active:
            state = slot.state
            while state.unit_on_move >= 0 and not batched[state.faction_on_move]:
                state.apply_action(slot.players[state.faction_on_move].act(state))
                decisions += 1
            if state.unit_on_move < 0:
                tally.add(slot.index - first, state.score, 0)
                for side in (0, 1):
                    if not batched[side]:
                        spare[side].append(slot.players[side])
                continue
            waiting.setdefault(state.faction_on_move, []).append(slot)
            still.append(slot)
        active = still
        for side, group in waiting.items():
            states = [slot.state for slot in group]
            for state, action in zip(states, shared[side].act_batch(states)):
                state.apply_action(action)
                decisions += 1
        tally.decisions += decisions


#: Ranges a worker process plays, per worker: several, so that the progress bar moves.
RANGES_PER_WORKER = 4
#: The policies a worker process built, by their two names: a model is loaded once a process.
_WORKER_POLICIES: dict = {}


def _worker_start(threads: int) -> None:
    """Each process's share of the cores for torch's own threads (read when torch is imported).
    Its notes go nowhere: the main process's warm-up game has printed each of them once."""
    os.environ["OMP_NUM_THREADS"] = str(threads)
    os.environ["MKL_NUM_THREADS"] = str(threads)
    sys.stderr = open(os.devnull, "w")


def _worker_range(task) -> tuple[int, np.ndarray, int]:
    blue, red, source, seed, first, stop, batch = task
    shared = _WORKER_POLICIES.get((blue, red))
    if shared is None:
        shared = _WORKER_POLICIES[(blue, red)] = [_build(blue), _build(red)]
    with GameTally(stop - first, "range", False) as tally:
        _play_batched(shared, (blue, red), source, seed, first, stop, batch, tally)
        return first, tally.scores, tally.decisions


def _play_in_processes(blue: str, red: str, source, seed: int, games: int, batch: int, workers: int,
                       tally: GameTally) -> None:
    """Contiguous ranges of the games in ``workers`` fresh (spawned) processes: a forked copy of
    a process that has started torch's thread pool can hang, a spawned one starts clean. The
    pool is terminated on the way out, also when interrupted."""
    import multiprocessing as mp

    size = max(1, math.ceil(games / (workers * RANGES_PER_WORKER)))
    tasks = [(blue, red, source, seed, s, min(s + size, games), batch) for s in range(0, games, size)]
    threads = max(1, (os.cpu_count() or 1) // workers)
    with mp.get_context("spawn").Pool(workers, initializer=_worker_start, initargs=(threads,)) as pool:
        for first, scores, decisions in pool.imap_unordered(_worker_range, tasks):
            tally.add(first, scores, decisions)


def pit_specs(blue: str, red: str, source, games: int, seed: int = 0, workers: int = 1, batch: int = DEFAULT_BATCH,
              progress: bool | None = None):
    """The games ``atlatl pit`` plays for two specs: in lockstep batches when a side is a trained
    model, else :func:`~atlatl_marl.play.pit.pit`; both over ``workers`` processes, and both
    give the same scores for the same games and seed."""
    if is_model_name(blue) or is_model_name(red):
        return pit_batched(blue, red, source, games, seed=seed, batch=batch, progress=progress, workers=workers)
    return pit(blue, red, source, games, seed=seed, workers=workers, progress=progress)


def _policy_label(spec) -> str:
    return spec if isinstance(spec, str) else getattr(spec, "name", type(spec).__name__)
