"""Speed of the compiled searches: rollouts/s and decisions/s at L = 3..12, on one core, and
Atlatl's own ``mctsearch.uct_search`` beside this project's UCT on the same positions.

For each level, ``--boards`` boards of the paper's generator (board k drawn with seed k) are
searched from their first position: this project's UCT (``mcts``, random rollouts, Atlatl's
merit constant) with ``--rollouts`` rollouts, and flat Monte Carlo with ``--flat-rollouts``
play-outs per action (Pass-Agg rollouts). Decisions/s plays one game a board of each search as
blue against Pass-Agg (UCT with ``--game-rollouts``) and divides the search's decisions by the
time it took. Everything runs in
this one process on one thread; compiling happens before any clock starts.

With ``--atlatl DIR`` (a checkout of the public Atlatl engine; its modules need ``psutil`` and
``websockets`` in this Python), each board is also written as an Atlatl ``.scn`` and Atlatl's
``uct_search`` runs from its first position with the same budget and merit constant, timed with
``time.process_time`` as Atlatl's mcts AI times itself; the ratio of the two rollout rates is
printed, measured in this one run. The machine's load average (1 minute) before and after the
run is printed and written beside the figures: the clocks are process time, but a loaded
machine still slows both engines.

    python benchmarks/bench_search.py --levels 3 5 8 12 --rollouts 1000 --boards 3
    python benchmarks/bench_search.py --levels 5 --rollouts 1000 --boards 3 --atlatl ATLATL_DIR --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

from atlatl_marl.engine.game import Game
from atlatl_marl.engine.scenario import generate, save_scenario
from atlatl_marl.play import play_game
from policies import make_policy
from policies.search import UCTSearch, merit_constant


def our_uct(state, rollouts: int) -> float:
    """Seconds (process time) of one UCT search of ``rollouts`` random rollouts from ``state``."""
    policy = UCTSearch(rollouts=rollouts, seed=0)
    started = time.process_time()
    policy.search(state)
    return time.process_time() - started


def decisions_per_s(scenario, spec: str) -> tuple[float, float]:
    """(decisions/s, rollouts/s) of ``spec`` playing blue against Pass-Agg for one game."""
    policy, red = make_policy(spec, seed=1), make_policy("pass-agg", seed=2)
    spent = [0.0]

    class Timed:
        def reset(self, seed=None):
            policy.reset(seed)

        def act(self, state):
            started = time.process_time()
            action = policy.act(state)
            spent[0] += time.process_time() - started
            return action

    play_game(Game(scenario).new_initial_state(), Timed(), red)
    seconds = max(spent[0], 1e-9)
    return policy.searches / seconds, policy.rollouts_run / seconds


def atlatl_uct(atlatl, path: str, rollouts: int) -> float:
    """Seconds (process time) of Atlatl's ``uct_search`` from the first position of the file,
    with the merit constant Atlatl's mcts AI computes (``atlatl_reference.merit_constant``)."""
    import random

    from atlatl_reference import merit_constant as atlatl_merit

    with open(path) as f:
        scenario = json.load(f)
    game = atlatl.game.Game(scenario)
    state = game.initial_state()
    constant = atlatl_merit(scenario)
    random.seed(0)
    started = time.process_time()
    line = atlatl.mctsearch.uct_search(game, merit_const=constant, max_rollouts=rollouts, init_state=state)
    seconds = time.process_time() - started
    if not line:
        raise RuntimeError("Atlatl's uct_search returned no action")
    return seconds


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--levels", type=int, nargs="+", default=list(range(3, 13)))
    parser.add_argument("--rollouts", type=int, default=1000, help="UCT rollouts per search (both engines)")
    parser.add_argument("--flat-rollouts", type=int, default=16, help="flat-mc play-outs per action")
    parser.add_argument("--game-rollouts", type=int, default=100, help="UCT rollouts per search in the decisions/s games")
    parser.add_argument("--boards", type=int, default=3, help="boards a level (board k: generator seed k)")
    parser.add_argument("--atlatl", metavar="DIR", help="an Atlatl checkout: time its uct_search beside ours")
    parser.add_argument("--atlatl-levels", type=int, nargs="+", default=[5], help="levels Atlatl is timed at")
    parser.add_argument("--no-games", action="store_true", help="skip the decisions/s games")
    parser.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    args = parser.parse_args(argv)
    atlatl = None
    if args.atlatl:
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        from atlatl_reference import Atlatl

        atlatl = Atlatl(args.atlatl)
    load_before = os.getloadavg()[0]
    warm = Game(generate(3, 0)).new_initial_state()  # compile before any clock starts
    our_uct(warm, 10)
    decisions_per_s(generate(3, 0), "flat-mc:rollouts=1")
    decisions_per_s(generate(3, 0), "mcts:rollouts=10")  # the kernels of playing a planned line
    rows = []
    print(f"{'L':>3} {'UCT rollouts/s':>15} {'UCT decisions/s':>16} {'flat-mc rollouts/s':>19} "
          f"{'flat-mc decisions/s':>20} {'Atlatl rollouts/s':>18} {'ratio':>8}")
    with tempfile.TemporaryDirectory() as folder:
        for level in args.levels:
            ours_s = theirs_s = 0.0
            uct_games, flat_games = [], []
            for board in range(args.boards):
                scenario = generate(level, board)
                state = Game(scenario).new_initial_state()
                ours_s += our_uct(state, args.rollouts)
                if atlatl is not None and level in args.atlatl_levels:
                    path = os.path.join(folder, f"L{level}-{board}.scn")
                    save_scenario(scenario, path)
                    theirs_s += atlatl_uct(atlatl, path, args.rollouts)
                if not args.no_games:
                    uct_games.append(decisions_per_s(scenario, f"mcts:rollouts={args.game_rollouts}"))
                    flat_games.append(decisions_per_s(scenario, f"flat-mc:rollouts={args.flat_rollouts}"))
            total = args.rollouts * args.boards
            row = {"level": level, "boards": args.boards, "rollouts": args.rollouts,
                   "uct_rollouts_per_s": total / ours_s,
                   "merit_constant_board0": merit_constant(Game(generate(level, 0)))}
            if uct_games:
                row["uct_decisions_per_s"] = sum(d for d, _ in uct_games) / len(uct_games)
                row["flat_mc_rollouts_per_s"] = sum(r for _, r in flat_games) / len(flat_games)
                row["flat_mc_decisions_per_s"] = sum(d for d, _ in flat_games) / len(flat_games)
            if theirs_s:
                row["atlatl_rollouts_per_s"] = total / theirs_s
                row["ratio"] = row["uct_rollouts_per_s"] / row["atlatl_rollouts_per_s"]
            rows.append(row)

            def cell(key, fmt):
                return format(row[key], fmt) if key in row else "-"

            print(f"{level:>3} {cell('uct_rollouts_per_s', ',.0f'):>15} {cell('uct_decisions_per_s', ',.1f'):>16} "
                  f"{cell('flat_mc_rollouts_per_s', ',.0f'):>19} {cell('flat_mc_decisions_per_s', ',.1f'):>20} "
                  f"{cell('atlatl_rollouts_per_s', ',.1f'):>18} {cell('ratio', ',.0f'):>8}", flush=True)
    load_after = os.getloadavg()[0]
    print(f"load average (1 min): {load_before:.2f} before, {load_after:.2f} after; {os.cpu_count()} CPUs")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "flat_rollouts": args.flat_rollouts, "game_rollouts": args.game_rollouts,
                       "load_average_before": load_before, "load_average_after": load_after,
                       "cpus": os.cpu_count()}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
