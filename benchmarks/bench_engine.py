"""Engine speed: Pass-Agg against Pass-Agg (and random against Pass-Agg), games/s and decisions/s.

Runs in one process on one core (pin it with ``taskset -c 0`` for steadier figures) and prints
a Markdown table beside the Atlatl engine's figures measured on the same kind of machine.
Figures are wall-clock, in-process, after a short warm-up; ``--outside`` also times whole
``atlatl pit`` processes, start-up included.

    python benchmarks/bench_engine.py --levels 3 5 8 10 12 --seconds 5
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

from atlatl_marl.play import ScenarioSource, pit

#: Atlatl engine, Pass-Agg vs Pass-Agg, one core of this machine (games/s).
ATLATL_GAMES_PER_S = {3: 343, 5: 125, 8: 32, 10: 13, 12: 8.4}


def measure(blue: str, red: str, level: int, seconds: float, seed: int = 0):
    """Play batches until ``seconds`` have passed; returns (games/s, decisions/s, games)."""
    pit(blue, red, ScenarioSource(size=level), 5, seed=seed + 99, progress=False)  # warm-up
    games = decisions = 0
    elapsed = 0.0
    batch = 20
    while elapsed < seconds:
        r = pit(blue, red, ScenarioSource(size=level), batch, seed=seed + games, progress=False)
        games += r.games
        decisions += r.decisions
        elapsed += r.seconds
        batch = min(batch * 2, 2000)
    return games / elapsed, decisions / elapsed, games


def outside(blue: str, red: str, level: int, games: int) -> float:
    """games/s of a whole ``atlatl pit`` process, start-up included."""
    cmd = [sys.executable, "-m", "atlatl_marl.cli", "pit", "--blue", blue, "--red", red, "--size", str(level),
           "--games", str(games), "--json"]
    start = time.perf_counter()
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    elapsed = time.perf_counter() - start
    json.loads(out)
    return games / elapsed


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--levels", type=int, nargs="+", default=[3, 5, 8, 10, 12])
    parser.add_argument("--seconds", type=float, default=3.0, help="time spent per cell")
    parser.add_argument("--outside", type=int, default=0, metavar="GAMES",
                        help="also time a whole `atlatl pit` process of GAMES games per level")
    args = parser.parse_args(argv)
    print("| L | Pass-Agg vs Pass-Agg games/s | decisions/s | Atlatl games/s | ratio | random vs Pass-Agg games/s |"
          + (" whole process games/s |" if args.outside else ""))
    print("|---|---|---|---|---|---|" + ("---|" if args.outside else ""))
    for level in args.levels:
        gps, dps, _ = measure("pass-agg", "pass-agg", level, args.seconds)
        rgps, _, _ = measure("random", "pass-agg", level, args.seconds)
        ref = ATLATL_GAMES_PER_S.get(level)
        ratio = f"{gps / ref:.1f}x" if ref else "-"
        row = f"| {level} | {gps:.0f} | {dps:.0f} | {ref if ref else '-'} | {ratio} | {rgps:.0f} |"
        if args.outside:
            row += f" {outside('pass-agg', 'pass-agg', level, args.outside):.0f} |"
        print(row)
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
