"""Strength and cost of searches on the same games: each blue spec against one red spec, with
blue's CPU time per decision measured in the same run.

Every spec plays the same games (``atlatl pit``'s: game i of seed S), in lockstep batches so that
a network-guided search (``az``) scores the leaves of all the batch's games in one forward pass;
policies that answer one state at a time are asked one state at a time, one generator for the
batch (so the boards are pit's, a search's draws are not: its figures are not pit's to the digit). Blue's time is the
process time spent inside blue's policy calls (its searches, its forward passes, its
observations), divided by blue's decisions; red's is measured the same way. The machine's load
average before and after is printed: process time still slows on a loaded machine, so compare
specs measured in one run.

    python benchmarks/bench_guided.py --size 5 --games 200 --blue flat-mc:rollouts=32 \\
        az:model=best-L5,sims=16,rollouts=4 --json out.json
    python benchmarks/bench_guided.py --size 5 --games 1000 --blue az:model=best-L5,sims=16,rollouts=4 \\
        --red flat-mc:rollouts=32 --both-sides
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from atlatl_marl.engine.source import ScenarioSource
from atlatl_marl.files import atomic_write_json
from atlatl_marl.play.batched import pit_batched
from policies import make_policy


class Timed:
    """A built policy that counts its decisions and the process time it spends on them."""

    def __init__(self, spec: str):
        self.spec = spec
        self.policy = make_policy(spec, seed=0)
        self.name = getattr(self.policy, "name", spec)
        self.seconds = 0.0
        self.decisions = 0

    def reset(self, seed=None):
        self.policy.reset(seed)

    def act_batch(self, states):
        started = time.process_time()
        if hasattr(self.policy, "act_batch"):
            actions = self.policy.act_batch(states)
        else:
            actions = [self.policy.act(state) for state in states]
        self.seconds += time.process_time() - started
        self.decisions += len(states)
        return actions

    def ms_per_decision(self) -> float:
        return 1000.0 * self.seconds / max(1, self.decisions)


def one_way(blue: str, red: str, source, games: int, seed: int, batch: int) -> dict:
    """``blue`` against ``red`` on ``games`` games; each side's name, score and ms a decision."""
    sides = [Timed(blue), Timed(red)]
    pit_batched(sides[0], sides[1], source, 1, seed=seed + 1, batch=1, progress=False)  # compiling, off the clock
    for side in sides:
        side.seconds, side.decisions = 0.0, 0
    result = pit_batched(sides[0], sides[1], source, games, seed=seed, batch=batch, progress=False)
    return _summary(result, sides)


def _summary(result, sides) -> dict:
    scores = np.asarray(getattr(result, "scores"))
    return {"blue": sides[0].name, "red": sides[1].name, "games": int(len(scores)), "mean": float(scores.mean()),
            "sem": float(scores.std(ddof=1) / np.sqrt(len(scores))) if len(scores) > 1 else 0.0,
            "blue_wins": int((scores > 0).sum()), "red_wins": int((scores < 0).sum()),
            "blue_ms_per_decision": round(sides[0].ms_per_decision(), 3),
            "red_ms_per_decision": round(sides[1].ms_per_decision(), 3),
            "blue_decisions": sides[0].decisions, "red_decisions": sides[1].decisions, "scores": scores.tolist()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, required=True, help="the paper's generated L x L boards")
    parser.add_argument("--games", type=int, default=200)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--blue", nargs="+", required=True, help="blue specs, each played on the same games")
    parser.add_argument("--red", default="pass-agg")
    parser.add_argument("--both-sides", action="store_true",
                        help="also play each blue spec as red against the red spec as blue (head to head)")
    parser.add_argument("--batch", type=int, default=256, help="games in lockstep")
    parser.add_argument("--json", help="write the figures here (scores included)")
    args = parser.parse_args(argv)
    if args.json and os.path.lexists(args.json):
        parser.error(f"{args.json} exists: choose another --json file")
    source = ScenarioSource.of(size=args.size)
    load = os.getloadavg()[0]
    rows = []

    def write(after: float | None) -> None:
        """The figures so far (each row as it is measured: a killed run keeps its finished rows)."""
        if args.json:
            atomic_write_json(args.json, {"size": args.size, "seed": args.seed, "red": args.red, "load_before": load,
                                          "load_after": after,
                                          "command": "python benchmarks/bench_guided.py " + " ".join(argv or sys.argv[1:]),
                                          "rows": rows})

    pairs = [(spec, args.red) for spec in args.blue]
    if args.both_sides:
        pairs = [pair for spec in args.blue for pair in ((spec, args.red), (args.red, spec))]
    for blue, red in pairs:
        row = one_way(blue, red, source, args.games, args.seed, args.batch)
        rows.append(row)
        print(f"L={args.size} {row['blue']} vs {row['red']}: {row['mean']:+.1f} +- {row['sem']:.1f} "
              f"({row['games']} games, {row['blue_wins']} blue wins), blue {row['blue_ms_per_decision']:.2f} ms a "
              f"decision, red {row['red_ms_per_decision']:.2f}", flush=True)
        write(None)
    after = os.getloadavg()[0]
    print(f"load average (1 min): {load:.2f} before, {after:.2f} after", file=sys.stderr)
    write(after)
    return 0


if __name__ == "__main__":
    sys.exit(main())
