"""Fidelity check: this engine's scores beside the Atlatl engine's reference figures.

Plays Pass-Agg (red) against Pass-Agg, Atlatl's random actor and the uniform-7 random (blue)
on the paper's generated boards, and Pass-Agg against Pass-Agg on the sample scenario files,
then prints a Markdown table with each cell's distance from the reference in standard errors
(both standard errors combined). Reference figures: the Atlatl engine, 3,000 games a cell
(boards) and 2,000 a file, as listed in the project's rules notes.

    python benchmarks/fidelity.py --games 3000 --levels 3 5 8 --scenarios DIR
"""

from __future__ import annotations

import argparse
import math
import os
import sys

from atlatl_marl.play import ScenarioSource, pit
from atlatl_marl.engine.scenario import ScenarioError, load_scenario

#: Atlatl engine, Pass-Agg as red, 3,000 games a cell: (mean, sem) for Pass-Agg and random blue.
REFERENCE_BOARDS = {
    3: ((49.3, 5.8), (-325.1, 3.1)), 4: ((109.1, 7.3), (-451.8, 3.6)),
    5: ((117.1, 9.7), (-620.7, 3.8)), 6: ((122.5, 11.2), (-711.4, 3.9)),
    7: ((127.5, 13.7), (-854.0, 4.2)), 8: ((118.2, 15.0), (-938.1, 4.3)),
    9: ((123.1, 17.3), (-1068.3, 4.5)), 10: ((137.7, 18.9), (-1151.7, 4.6)),
    11: ((147.1, 21.3), (-1278.1, 4.8)), 12: ((118.6, 22.8), (-1353.9, 4.9)),
}
#: The paper's Table 1 (100,000 games a cell): Rule-Based and Random rows.
PAPER_ROWS = {
    3: (50.0, -339.5), 4: (97.4, -465.7), 5: (124.3, -628.8), 6: (124.5, -724.2),
    7: (133.2, -865.4), 8: (130.6, -948.0), 9: (133.1, -1078.6), 10: (134.9, -1158.4),
    11: (141.9, -1284.7), 12: (128.7, -1364.6),
}
#: Atlatl engine, Pass-Agg vs Pass-Agg, 2,000 games a file: (mean, sd); sd 0 = always that score.
REFERENCE_FILES = {
    "2v1-5x5": (50.0, 0.0), "column-5x5-water": (-112.5, 0.0), "atomic-city": (-399.375, 0.0),
    "3v3-3x3c": (-163.4, 5.8), "harder": (-899.6, 107.0), "solver4x4": (-974.7, 133.0),
    "mobile-defense": (-411.0, 231.0),
}
REFERENCE_FILE_GAMES = 2000


def z_score(mean, sem, ref_mean, ref_sem) -> float:
    spread = math.hypot(sem, ref_sem)
    return (mean - ref_mean) / spread if spread > 0 else (0.0 if mean == ref_mean else math.inf)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--games", type=int, default=3000, help="games a board cell")
    parser.add_argument("--file-games", type=int, default=2000, help="games a sample file")
    parser.add_argument("--levels", type=int, nargs="+", default=[3, 5, 8])
    parser.add_argument("--scenarios", help="folder of sample .scn files (skip the file table if absent)")
    parser.add_argument("--seed", type=int, default=2024)
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args(argv)

    print(f"## Generated boards ({args.games} games a cell, seed {args.seed}, Pass-Agg red)\n")
    print("| L | blue | ours mean +- sem | Atlatl engine | z | paper Table 1 |")
    print("|---|---|---|---|---|---|")
    for level in args.levels:
        (pa_ref, rnd_ref) = REFERENCE_BOARDS[level]
        paper_pa, paper_rnd = PAPER_ROWS[level]
        for blue, ref, paper in (("pass-agg", pa_ref, paper_pa), ("random", rnd_ref, paper_rnd),
                                 ("random-uniform", None, paper_rnd)):
            r = pit(blue, "pass-agg", ScenarioSource(size=level), args.games, seed=args.seed,
                    workers=args.workers, progress=False)
            ref_text = f"{ref[0]:.1f} +- {ref[1]:.1f}" if ref else "-"
            z = f"{z_score(r.mean, r.sem, *ref):+.2f}" if ref else "-"
            print(f"| {level} | {blue} | {r.mean:.1f} +- {r.sem:.1f} | {ref_text} | {z} | {paper:.1f} |")
            sys.stdout.flush()
    if args.scenarios:
        print(f"\n## Sample files ({args.file_games} games each, Pass-Agg vs Pass-Agg)\n")
        print("| file | ours mean (sd) | Atlatl engine mean (sd) | z |")
        print("|---|---|---|---|")
        for name, (ref_mean, ref_sd) in REFERENCE_FILES.items():
            path = os.path.join(args.scenarios, name + ".scn")
            try:
                scenario = load_scenario(path)
            except ScenarioError as exc:
                print(f"| {name} | {exc} | | |")
                continue
            r = pit("pass-agg", "pass-agg", ScenarioSource(scenario=scenario), args.file_games,
                    seed=args.seed, workers=args.workers, progress=False)
            z = z_score(r.mean, r.sem, ref_mean, ref_sd / math.sqrt(REFERENCE_FILE_GAMES))
            print(f"| {name} | {r.mean:.3f} ({r.std:.1f}) | {ref_mean} ({ref_sd:g}) | {z:+.2f} |")
            sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
