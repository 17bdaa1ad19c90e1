"""The OpenSpiel game's costs and OpenSpiel's MCTS beside this project's (the ``openspiel`` extra).

**clone**: ``state.clone()`` plus one ``apply_action`` of the OpenSpiel state (pyspiel's clone of
a Python state: a fresh initial state and a deepcopy of its attributes, here the engine's
position) against the engine's own ``GameState.clone()`` plus ``apply_action``, from the same
positions (a few decisions into boards of each level), in one run: the two alternate chunk by
chunk and the median over the chunks is printed, in microseconds per clone-and-move.

**mcts**: OpenSpiel's ``MCTSBot`` with its random-rollout evaluator (``openspiel:mcts``, one
rollout a simulation, the UCT constant this project's ``mcts`` takes), on the env's decisions
and on Atlatl's faction-level actions (``actions=faction``), against this project's Pass-Agg,
beside this project's ``mcts`` with the same budget (``rollouts=`` the simulations,
random rollouts): each plays blue against Pass-Agg in the games of ``atlatl pit --seed S``, and
the table gives blue's mean score +- SEM and the search's seconds per decision (process time,
its own decisions only). The project's ``mcts`` searches Atlatl's faction-level actions and
plays the best line while on move; OpenSpiel's searches the env's decisions one unit at a time.

**pass-agg**: this project's Pass-Agg as both OpenSpiel bots (``evaluate_bots``) on the games of
``atlatl pit --blue pass-agg --red pass-agg --seed S`` (game ``i`` is the OpenSpiel game
``python_atlatl(size=L,seed=S,game_index=i)``): how many final scores are identical to the pit's.

The figures only print; nothing here asserts a time.

    python benchmarks/bench_openspiel.py clone --levels 3 5 12
    python benchmarks/bench_openspiel.py mcts --levels 3 5 --games 20 --simulations 100
    python benchmarks/bench_openspiel.py pass-agg --levels 3 5 12 --games 200 \
        --scenarios tests/data/scenarios/harder.scn
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time

import numpy as np

from atlatl_marl.kernel_cache import use_source_keyed_cache

use_source_keyed_cache()  # as the atlatl command does, before any kernel is defined

import atlatl_marl.openspiel as aos  # noqa: E402
from atlatl_marl.engine.source import ScenarioSource  # noqa: E402
from atlatl_marl.play.games import play_game, start_game  # noqa: E402
from policies import make_policy  # noqa: E402


def positions(level: int, boards: int, depth: int):
    """``(OpenSpiel state, engine state)`` pairs: ``depth`` Pass-Agg decisions into ``boards``
    boards of ``level``, the same position twice."""
    out = []
    for k in range(boards):
        game = aos.AtlatlGame({"size": level, "seed": k})
        state = game.new_initial_state()
        policy = make_policy("pass-agg", seed=k)
        for _ in range(depth):
            if state.is_terminal():
                break
            state.apply_action(policy.act(state.engine_state))
        if not state.is_terminal():
            out.append((state, state.engine_state.clone()))
    return out


def time_clone(level: int, boards: int, depth: int, chunks: int, repeats: int) -> dict:
    pairs = positions(level, boards, depth)
    actions = [state.legal_actions()[-1] for state, _ in pairs]

    def openspiel_chunk():
        started = time.perf_counter()
        for _ in range(repeats):
            for (state, _), action in zip(pairs, actions):
                state.clone().apply_action(action)
        return (time.perf_counter() - started) / (repeats * len(pairs))

    def engine_chunk():
        started = time.perf_counter()
        for _ in range(repeats):
            for (_, position), action in zip(pairs, actions):
                position.clone().apply_action(action)
        return (time.perf_counter() - started) / (repeats * len(pairs))

    openspiel_chunk(), engine_chunk()  # warm up, off the clock
    ours, theirs = [], []
    for _ in range(chunks):
        theirs.append(openspiel_chunk())
        ours.append(engine_chunk())
    ratios = [t / o for t, o in zip(theirs, ours)]
    return {"level": level, "positions": len(pairs), "openspiel_us": 1e6 * statistics.median(theirs),
            "engine_us": 1e6 * statistics.median(ours), "ratio": statistics.median(ratios)}


class Timed:
    """A policy whose decisions are timed (process time) and counted."""

    def __init__(self, policy):
        self.policy, self.seconds, self.decisions = policy, 0.0, 0

    def reset(self, seed=None):
        self.policy.reset(seed)

    def act(self, state):
        started = time.process_time()
        action = self.policy.act(state)
        self.seconds += time.process_time() - started
        self.decisions += 1
        return action


def mcts_row(spec: str, level: int, games: int, seed: int) -> dict:
    blue = Timed(make_policy(spec))
    red = make_policy("pass-agg")
    scores = []
    source = ScenarioSource.of(size=level)
    game, rng = start_game(source, seed + 1, 0)  # a game of another seed first, off the clock: compiling
    blue.reset(rng)
    red.reset(rng)
    play_game(game.new_initial_state(), blue, red)
    blue.seconds, blue.decisions = 0.0, 0
    for i in range(games):
        game, rng = start_game(source, seed, i)
        blue.reset(rng)
        red.reset(rng)
        scores.append(play_game(game.new_initial_state(), blue, red).score)
    scores = np.asarray(scores)
    sem = float(scores.std(ddof=1) / math.sqrt(len(scores))) if len(scores) > 1 else 0.0
    return {"spec": spec, "level": level, "games": games, "mean": float(scores.mean()), "sem": sem,
            "wins": int((scores > 0).sum()), "draws": int((scores == 0).sum()), "losses": int((scores < 0).sum()),
            "decisions": blue.decisions, "s_per_decision": blue.seconds / max(1, blue.decisions)}


def pass_agg_row(where, games: int, seed: int) -> dict:
    """``where``: a board side, or a scenario file's path."""
    from atlatl_marl.play.pit import pit

    key = "size" if isinstance(where, int) else "scenario"
    scores = pit("pass-agg", "pass-agg", ScenarioSource.of(**{key: where}), games, seed=seed).scores
    same = 0
    for i in range(games):
        game = aos.AtlatlGame({key: where, "seed": seed, "game_index": i})
        returns = aos.play_bots(game, aos.policy_bots(game, "pass-agg", "pass-agg"))
        same += returns == [scores[i], -scores[i]]
    return {"level": where if key == "size" else os.path.basename(where), "games": games, "identical": same,
            "mean": float(scores.mean())}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("what", choices=("clone", "mcts", "pass-agg"))
    parser.add_argument("--levels", type=int, nargs="+", default=[3, 5])
    parser.add_argument("--boards", type=int, default=4, help="clone: boards a level")
    parser.add_argument("--depth", type=int, default=6, help="clone: Pass-Agg decisions into each board")
    parser.add_argument("--chunks", type=int, default=21, help="clone: chunks of each side, alternating")
    parser.add_argument("--repeats", type=int, default=200, help="clone: clone-and-moves a position a chunk")
    parser.add_argument("--games", type=int, default=20, help="mcts, pass-agg: games a row")
    parser.add_argument("--simulations", type=int, default=100, help="mcts: the budget of both searches")
    parser.add_argument("--specs", nargs="*", help="mcts: the blue specs instead of OpenSpiel's MCTS (both "
                                                      "interfaces) and this project's, at --simulations")
    parser.add_argument("--seed", type=int, default=0, help="mcts, pass-agg: the games of atlatl pit --seed")
    parser.add_argument("--scenarios", nargs="*", default=[], help="pass-agg: scenario files too")
    parser.add_argument("--json", help="also write the rows to this file")
    args = parser.parse_args(argv)
    load = os.getloadavg()[0]
    rows = []
    if args.what == "clone":
        print("| L | positions | OpenSpiel clone() + apply_action, us | engine clone() + apply_action, us | "
              "ratio (median of chunk pairs) |")
        print("|---|---|---|---|---|")
        for level in args.levels:
            row = time_clone(level, args.boards, args.depth, args.chunks, args.repeats)
            rows.append(row)
            print(f"| {level} | {row['positions']} | {row['openspiel_us']:.1f} | {row['engine_us']:.1f} | "
                  f"{row['ratio']:.2f} |", flush=True)
    elif args.what == "pass-agg":
        print("| L or scenario | games (seed) | final scores identical to the pit's | pit's mean score |")
        print("|---|---|---|---|")
        for level in [*args.levels, *args.scenarios]:
            row = pass_agg_row(level, args.games, args.seed)
            rows.append(row)
            print(f"| {row['level']} | {row['games']} ({args.seed}) | {row['identical']} of {row['games']} | "
                  f"{row['mean']:+.2f} |", flush=True)
    else:
        specs = args.specs or [f"openspiel:mcts,simulations={args.simulations}",
                               f"openspiel:mcts,simulations={args.simulations},actions=faction",
                               f"mcts:rollouts={args.simulations},rollout=random"]
        print("| L | blue (against pass-agg) | games | blue's mean score +- SEM | W/D/L | ms a decision |")
        print("|---|---|---|---|---|---|")
        for level in args.levels:
            for spec in specs:
                row = mcts_row(spec, level, args.games, args.seed)
                rows.append(row)
                print(f"| {level} | `{spec}` | {row['games']} | {row['mean']:+.1f} +- {row['sem']:.1f} | "
                      f"{row['wins']}/{row['draws']}/{row['losses']} | {1000 * row['s_per_decision']:.3g} |", flush=True)
    print(f"load average (1 min): {load:.2f} before, {os.getloadavg()[0]:.2f} after", file=sys.stderr)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"args": vars(args), "rows": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
