"""Fidelity check: this engine's scores beside the Atlatl engine's reference figures.

Plays Pass-Agg (red) against Pass-Agg, Atlatl's random actor and the uniform-7 random (blue)
on the paper's generated boards, and Pass-Agg against Pass-Agg on the sample scenario files,
then prints a Markdown table with each cell's distance from the reference in standard errors
(both standard errors combined). Reference figures: the Atlatl engine, 3,000 games a cell
(boards) and 2,000 a file, as listed in the project's rules notes.

With ``--reference FILE`` (the JSON written by ``benchmarks/atlatl_reference.py``, which plays
the Atlatl engine's own AIs), every cell of that file is also played here with ``pit``, with as many
games as Atlatl's and this run's seed, and set beside Atlatl's figure; ``--only-reference`` skips
the other tables, ``--cells`` picks cells of the file (shell patterns).

    python benchmarks/fidelity.py --games 3000 --levels 3 5 8 --scenarios DIR
    python benchmarks/fidelity.py --only-reference --reference benchmarks/atlatl_reference.json \
        --scenarios DIR
"""

from __future__ import annotations

import argparse
import fnmatch
import json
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


def our_policy(atlatl_name: str) -> str:
    """This project's policy spec for a player name of ``atlatl_reference.py``."""
    if atlatl_name.startswith("mcts:"):
        return f"mcts:rollouts={int(atlatl_name[5:])}"
    return atlatl_name


def reference_cells(path: str, patterns=None) -> list[tuple[str, dict]]:
    """The cells of an ``atlatl_reference.py`` results file, in file order: those with at least two
    games (a cell stopped early counts with the games it has)."""
    with open(path) as handle:
        data = json.load(handle)
    cells = [(name, entry) for name, entry in data["cells"].items() if entry["games"] >= 2]
    if patterns:
        cells = [(n, e) for n, e in cells if any(fnmatch.fnmatchcase(n, p) for p in patterns)]
    return cells


def cell_source(board: str, scenarios: str | None) -> ScenarioSource:
    if board.startswith("L") and board[1:].isdigit():
        return ScenarioSource(size=int(board[1:]))
    if not scenarios:
        raise SystemExit(f"error: cell board {board!r} is a scenario file: pass --scenarios DIR")
    return ScenarioSource(scenario=load_scenario(os.path.join(scenarios, board + ".scn")))


def compare_reference(path: str, scenarios: str | None, seed: int, workers: int, patterns=None) -> list[dict]:
    """Play each reference cell here and print ours beside Atlatl's; returns the rows."""
    print(f"\n## Atlatl's AIs (cells of {os.path.basename(path)}; ours with seed {seed})\n")
    print("| blue | red | board | games | ours mean +- sem | Atlatl engine mean +- sem | z | within 3 SEM | "
          "ours s/game |")
    print("|---|---|---|---|---|---|---|---|---|")
    rows = []
    for name, ref in reference_cells(path, patterns):
        pair, board = name.split("@")
        blue, red = pair.split("/")
        r = pit(our_policy(blue), our_policy(red), cell_source(board, scenarios), ref["games"], seed=seed,
                workers=workers, progress=False)
        z = z_score(r.mean, r.sem, ref["mean"], ref["sem"])
        row = {"cell": name, "blue": blue, "red": red, "board": board, "games": r.games, "mean": r.mean,
               "sd": r.std, "sem": r.sem, "ref_mean": ref["mean"], "ref_sd": ref["sd"], "ref_sem": ref["sem"],
               "z": z if math.isfinite(z) else None, "seconds_per_game": r.seconds / r.games,
               "ref_cpu_s_per_game": ref["cpu_s"] / ref["games"] if ref.get("cpu_s") else None}
        rows.append(row)
        print(f"| {blue} | {red} | {board} | {r.games} | {r.mean:.1f} +- {r.sem:.1f} | "
              f"{ref['mean']:.1f} +- {ref['sem']:.1f} | {z:+.2f} | {'yes' if abs(z) <= 3 else 'no'} | "
              f"{row['seconds_per_game']:.4f} |")
        sys.stdout.flush()
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--games", type=int, default=3000, help="games a board cell")
    parser.add_argument("--file-games", type=int, default=2000, help="games a sample file")
    parser.add_argument("--levels", type=int, nargs="+", default=[3, 5, 8])
    parser.add_argument("--scenarios", help="folder of sample .scn files (skip the file table if absent)")
    parser.add_argument("--seed", type=int, default=2024)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--reference", help="results JSON of benchmarks/atlatl_reference.py to compare with")
    parser.add_argument("--cells", nargs="+", help="with --reference: only cells matching these patterns")
    parser.add_argument("--only-reference", action="store_true", help="only the --reference table")
    parser.add_argument("--json-out", help="with --reference: also write the compared cells to this JSON file")
    args = parser.parse_args(argv)
    if args.only_reference and not args.reference:
        parser.error("--only-reference needs --reference FILE")
    if not args.only_reference:
        base_tables(args)
    if args.reference:
        rows = compare_reference(args.reference, args.scenarios, args.seed, args.workers, args.cells)
        if args.json_out:
            with open(args.json_out, "w") as handle:
                json.dump({"seed": args.seed, "reference": os.path.basename(args.reference), "cells": rows},
                          handle, indent=1)
                handle.write("\n")
    return 0


def base_tables(args) -> None:
    """The Pass-Agg and random tables against the figures listed above."""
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


if __name__ == "__main__":
    sys.exit(main())
