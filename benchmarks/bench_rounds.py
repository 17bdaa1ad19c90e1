"""A teacher run's curve by round: after each round, the student alone (one forward pass a
decision), the network-guided search over that round's network, and the run's teacher, all on
the same games against the run's opponent, with Pass-Agg's own score on them.

The run must have been trained with ``atlatl train ... --keep-rounds`` (its folder then holds
``rounds/round-NN.pt``, each round's own network). A run on mixed sizes is scored on one of
them at a time (``--size``). The searching player is ``az`` with the
run's own guided-search options (its ``guided_search`` hyperparameter; ``--search`` for a run
without one). The run's ``model.pt`` (with ``--teacher-average``, the mean of the last rounds)
is scored too, as the row ``final``.

Each row is written to ``--json`` as soon as it is measured, and a rerun with the same file
keeps the rows it holds, so a killed run loses at most one row. ``--plot`` draws the curves.

    python benchmarks/bench_rounds.py RUN_DIR --games 500 --json rounds.json --plot rounds.png
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from bench_guided import one_way  # noqa: E402

from atlatl_marl.engine.source import ScenarioSource  # noqa: E402
from atlatl_marl.files import atomic_write_json  # noqa: E402

ROUND_FILE = re.compile(r"round-(\d+)\.pt$")
DEFAULT_SEARCH = "sims=16,rollouts=4,c=0.6"


def round_files(run_dir: str) -> list[tuple[int, str]]:
    """(round number, path) of each kept round's network, in round order."""
    found = []
    for path in glob.glob(os.path.join(run_dir, "rounds", "round-*.pt")):
        match = ROUND_FILE.search(path)
        if match:
            found.append((int(match.group(1)), path))
    return sorted(found)


def read_run(run_dir: str) -> dict:
    with open(os.path.join(run_dir, "run.json"), encoding="utf-8") as f:
        return json.load(f)


def scored_size(run: dict, size: int | None, error) -> int:
    """The size a run is scored on: ``size``, which must be one the run trained on (with mixed
    sizes it must be given); else the run's own size."""
    sizes = run.get("sizes") or [run["size"]]
    if size is None:
        if len(sizes) > 1:
            error(f"the run trained on sizes {', '.join(map(str, sizes))}: give --size, one of them")
        return int(sizes[0])
    if size not in sizes:
        error(f"--size {size}: the run trained on {', '.join(map(str, sizes))}")
    return size


def planned_rows(run_dir: str, run: dict, every: int, search: str | None) -> list[dict]:
    """The rows to measure: the teacher and Pass-Agg once, then student and search by round."""
    options = search or run.get("guided_search") or DEFAULT_SEARCH
    rows = [{"kind": "teacher", "round": None, "spec": run["teacher"]},
            {"kind": "pass-agg", "round": None, "spec": "pass-agg"}]
    rounds = round_files(run_dir)
    if not rounds:
        raise SystemExit(f"bench_rounds: {run_dir} has no rounds/round-NN.pt (train it with --keep-rounds)")
    last = rounds[-1][0]
    for number, path in rounds:
        if number % every and number != last:
            continue
        rows.append({"kind": "student", "round": number, "spec": f"model:{path}"})
        rows.append({"kind": "search", "round": number, "spec": f"az:model={path},{options}"})
    final = os.path.join(run_dir, "model.pt")
    rows.append({"kind": "student", "round": "final", "spec": f"model:{final}"})
    rows.append({"kind": "search", "round": "final", "spec": f"az:model={final},{options}"})
    return rows


def plot(figures: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    rows = figures["rows"]
    fig, ax = plt.subplots(figsize=(7, 4.2))
    last = max((r["round"] for r in rows if isinstance(r["round"], int)), default=0)
    for kind, style in (("student", "o-"), ("search", "s-")):
        points = sorted((r["round"], r["mean"], r["sem"]) for r in rows if r["kind"] == kind and r["round"] != "final")
        if points:
            x, y, e = zip(*points)
            label = "student (one forward pass)" if kind == "student" else "az over that round's network"
            line = ax.errorbar(x, y, yerr=e, fmt=style, ms=3, capsize=2, label=label)
            for r in rows:  # the run's model (the mean of its last rounds, if averaged), right of the last round
                if r["kind"] == kind and r["round"] == "final":
                    ax.errorbar([last + 1], [r["mean"]], yerr=[r["sem"]], fmt="*", ms=9, capsize=2,
                                color=line[0].get_color(), label=f"{kind}: the run's model.pt")
    for kind, color in (("teacher", "black"), ("pass-agg", "grey")):
        for r in rows:
            if r["kind"] == kind:
                ax.axhline(r["mean"], color=color, ls="--", lw=1, label=f"{r['spec']} {r['mean']:+.1f}")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("teacher round")
    ax.set_ylabel(f"mean score against {figures['red']} ({figures['games']} games of seed {figures['seed']})")
    ax.set_title(f"L = {figures['size']}: {figures['run']}")
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", help="a run folder trained with --keep-rounds")
    parser.add_argument("--games", type=int, default=500, help="games a row (the same games for every row)")
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--every", type=int, default=1, help="score every K-th round (and the last)")
    parser.add_argument("--search", help="az options for the searching player (default: the run's own)")
    parser.add_argument("--batch", type=int, default=256, help="games in lockstep")
    parser.add_argument("--json", required=True, help="write (and resume) the figures here")
    parser.add_argument("--plot", help="draw the curves into this PNG")
    parser.add_argument("--title", help="the plot's name of the run (default: its folder's name)")
    parser.add_argument("--size", type=int, help="the board size to score on: one of a mixed-size run's sizes "
                                                 "(required for one; default: the run's own size)")
    args = parser.parse_args(argv)
    if args.games < 2 or args.every < 1:
        parser.error("--games must be at least 2 and --every at least 1")
    run = read_run(args.run)
    if run.get("scenario"):
        parser.error("bench_rounds scores runs on generated boards, not on a scenario file")
    size = scored_size(run, args.size, parser.error)
    figures = {"run": args.title or os.path.basename(os.path.normpath(args.run)), "size": size, "games": args.games,
               "seed": args.seed, "red": run.get("opponent", "pass-agg"),
               "command": "python benchmarks/bench_rounds.py " + " ".join(argv or sys.argv[1:]), "rows": []}
    if os.path.exists(args.json):
        with open(args.json, encoding="utf-8") as f:
            old = json.load(f)
        if (old.get("size"), old.get("games"), old.get("seed")) != (figures["size"], args.games, args.seed):
            parser.error(f"{args.json} holds figures of other games; give another --json")
        figures["rows"] = old["rows"]
    done = {(r["kind"], r["spec"]) for r in figures["rows"]}
    source = ScenarioSource.of(size=size)
    todo = [row for row in planned_rows(args.run, run, args.every, args.search) if (row["kind"], row["spec"]) not in done]
    for i, row in enumerate(todo, 1):
        result = one_way(row["spec"], figures["red"], source, args.games, args.seed, args.batch)
        figures["rows"].append({**row, "mean": result["mean"], "sem": result["sem"],
                                "ms_per_decision": result["blue_ms_per_decision"], "scores": result["scores"]})
        atomic_write_json(args.json, figures)
        print(f"[{i}/{len(todo)}] {row['kind']} round {row['round']}: {result['mean']:+.1f} +- {result['sem']:.1f} "
              f"({result['blue_ms_per_decision']:.2f} ms a decision)", flush=True)
    if args.plot:
        plot(figures, args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
