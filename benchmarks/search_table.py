"""The searches against Pass-Agg at L = 3..12: mean +- SEM and seconds a game on one core.

Each cell is ``atlatl pit --blue SPEC --red pass-agg --size L --games N --seed S`` in this one
process (one core, one thread). ``N`` is chosen per cell from a time budget: a probe of
``--probe`` games measures the seconds a game, then ``N = clamp(budget / seconds a game,
--min-games, --max-games)`` games are played (the probe's games are games 0.. of the same run, so
they are played again). Pass-Agg's own score on the same N games is measured beside each cell,
and, at the levels given by ``--local L=MODEL``, a trained Local model's (batched, same seed).
The paper's Local (Table 1) is printed beside them.

Results go to ``--out`` (JSON) after every cell; a rerun skips the cells already there, so a
killed run continues. ``--markdown`` prints the table from the JSON file.

    python benchmarks/search_table.py --out docs/results/search/table.json --budget 60 \\
        --specs flat-mc:rollouts=4 flat-mc:rollouts=16 mcts:rollouts=100 mcts:rollouts=300
    python benchmarks/search_table.py --out docs/results/search/table.json --markdown
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from atlatl_marl.files import atomic_write_json
from atlatl_marl.play import ScenarioSource, pit
from atlatl_marl.sweep.report import PAPER_TABLE1

DEFAULT_SPECS = ["flat-mc:rollouts=4", "flat-mc:rollouts=16", "flat-mc:rollouts=64", "mcts:rollouts=100",
                 "mcts:rollouts=300", "mcts:rollouts=1000", "mcts:rollouts=300,rollout=pass-agg"]


def load(path: str) -> dict:
    if os.path.exists(path):
        with open(path) as f:
            return json.load(f)
    return {"cells": {}}


def play(spec: str, level: int, games: int, seed: int) -> dict:
    started = time.process_time()
    if spec.startswith("model:"):
        from atlatl_marl.play.batched import pit_batched

        result = pit_batched(spec, "pass-agg", ScenarioSource(size=level), games, seed=seed, progress=False)
    else:
        result = pit(spec, "pass-agg", ScenarioSource(size=level), games, seed=seed, progress=False)
    seconds = time.process_time() - started
    return {"mean": result.mean, "sem": result.sem, "games": result.games, "cpu_s_per_game": seconds / games}


def run_cell(spec: str, level: int, args) -> dict:
    play(spec, level, 1, args.seed)  # loads the compiled kernels, which the probe should not time
    probe = play(spec, level, args.probe, args.seed)
    games = int(min(args.max_games, max(args.min_games, args.budget / max(probe["cpu_s_per_game"], 1e-9))))
    cell = play(spec, level, games, args.seed)
    cell["pass_agg"] = play("pass-agg", level, games, args.seed)
    return cell


def markdown(data: dict) -> str:
    specs = data["specs"]
    levels = data["levels"]
    local = data.get("local", {})
    lines = ["| L | " + " | ".join(f"`{s}`" for s in specs) + " | Pass-Agg | best committed Local | paper's Local |",
             "|---|" + "---|" * (len(specs) + 3)]
    for level in levels:
        row = [str(level)]
        pass_agg = None
        for spec in specs:
            cell = data["cells"].get(f"{spec}@{level}")
            if cell is None:
                row.append("-")
                continue
            row.append(f"{cell['mean']:+.1f} +- {cell['sem']:.1f} ({cell['games']} g, {cell['cpu_s_per_game']:.2f} s/g)")
            pass_agg = pass_agg or cell["pass_agg"]
        row.append(f"{pass_agg['mean']:+.1f} +- {pass_agg['sem']:.1f}" if pass_agg else "-")
        trained = data["cells"].get(f"local@{level}")
        row.append(f"{trained['mean']:+.1f} +- {trained['sem']:.1f} ({trained['games']} g; Pass-Agg "
                   f"{trained['pass_agg']['mean']:+.1f})" if trained else "-")
        row.append(f"{PAPER_TABLE1['local'][level - 3]:+.1f}")
        lines.append("| " + " | ".join(row) + " |")
    if local:
        lines.append("")
        lines.append("Local models: " + ", ".join(f"L = {k}: `{v}`" for k, v in sorted(local.items())))
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True, help="JSON results (resumed when it exists)")
    parser.add_argument("--specs", nargs="+", default=DEFAULT_SPECS)
    parser.add_argument("--levels", type=int, nargs="+", default=list(range(3, 13)))
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--budget", type=float, default=60.0, help="CPU seconds a cell aims at")
    parser.add_argument("--probe", type=int, default=4, help="games that measure a cell's speed first")
    parser.add_argument("--min-games", type=int, default=20)
    parser.add_argument("--max-games", type=int, default=500)
    parser.add_argument("--local", action="append", default=[], metavar="L=MODEL",
                        help="a trained Local model to measure at level L (repeatable)")
    parser.add_argument("--local-games", type=int, default=2000)
    parser.add_argument("--markdown", action="store_true", help="print the table of --out and stop")
    args = parser.parse_args(argv)
    data = load(args.out)
    if args.markdown:
        print(markdown(data))
        return 0
    data.update(specs=args.specs, levels=args.levels, seed=args.seed, budget_cpu_s=args.budget,
                local={int(k): v for k, v in (item.split("=", 1) for item in args.local)})
    for item in args.local:
        level, model = item.split("=", 1)
        key = f"local@{int(level)}"
        if key not in data["cells"]:
            cell = play("model:" + model, int(level), args.local_games, args.seed)
            cell["pass_agg"] = play("pass-agg", int(level), args.local_games, args.seed)
            data["cells"][key] = cell
            atomic_write_json(args.out, data)
    for level in args.levels:
        for spec in args.specs:
            key = f"{spec}@{level}"
            if key in data["cells"]:
                continue
            cell = run_cell(spec, level, args)
            data["cells"][key] = cell
            atomic_write_json(args.out, data)
            print(f"{key}: {cell['mean']:+.1f} +- {cell['sem']:.1f} over {cell['games']} games, "
                  f"{cell['cpu_s_per_game']:.3f} CPU s a game (Pass-Agg {cell['pass_agg']['mean']:+.1f})", flush=True)
    print(markdown(data))
    return 0


if __name__ == "__main__":
    sys.exit(main())
