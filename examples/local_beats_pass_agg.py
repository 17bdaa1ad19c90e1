"""The paper's headline on a CPU: a Local model against Pass-Agg at L = 3, 4 and 5, several seeds.

Each (level, seed) is one `atlatl train --preset lockstep` run: masked DQN over
64 lockstep games, the small network, the local observation, blue against Pass-Agg. A finished
run is reused (its saved settings must be the ones asked for) and a killed run resumes from its
checkpoint, so the script can be stopped and started again. Every model then plays `--games`
games against Pass-Agg, the very games Pass-Agg plays against itself (seed `--eval-seed`), so
the bar and the models are scored on the same boards. Prints a Markdown table (also OUT/results.md,
with the paper's figures beside ours), writes OUT/scores.json and the learning curves (the runs'
evaluations during training) to OUT/curves.png.

    python examples/local_beats_pass_agg.py --levels 3 4 5 --seeds 0 1 2 --steps 500000 --workers 2
    python examples/local_beats_pass_agg.py --levels 5 --steps 2400000 --max-minutes 40 --workers 2
    python examples/local_beats_pass_agg.py --levels 5 --steps 2400000 --max-minutes 45 --workers 3 \
        --demonstrations 20000 --initial-eps 0.1 --out runs/l5-warm
"""

import argparse
import json
import os
import subprocess
import sys
from multiprocessing import Pool

import numpy as np

from atlatl_marl.learn.checkpoints import METADATA_FILE, MODEL_FILE, RUN_FILE
from atlatl_marl.play import ScenarioSource, pit
from atlatl_marl.play.batched import pit_batched

#: The paper's Table 1: Local and Rule-Based (Pass-Agg) against Pass-Agg.
PAPER_LOCAL = {3: 181.4, 4: 227.7, 5: 225.3}
PAPER_RULE_BASED = {3: 50.0, 4: 97.4, 5: 124.3}

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--levels", type=int, nargs="+", default=[3, 4, 5], help="board sizes L")
parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="training seeds")
parser.add_argument("--steps", type=int, default=500_000, help="training steps a run")
parser.add_argument("--max-minutes", type=float, default=None,
                    help="stop each run after this many minutes of training, whatever step it has reached")
parser.add_argument("--checkpoint-every", type=int, default=250_000, help="steps between resumable checkpoints")
parser.add_argument("--demonstrations", type=int, default=0,
                    help="warm-start each run from this many of Pass-Agg's decisions (train --demonstrations)")
parser.add_argument("--imitation", choices=("ranking", "returns"), default="ranking",
                    help="how the warm start fits the Q-network (train --imitation)")
parser.add_argument("--imitation-weight", type=float, default=0.0,
                    help="keep the warm start's loss in every update with this weight (train --imitation-weight)")
parser.add_argument("--initial-eps", type=float, default=None, help="the runs' first epsilon (train --initial-eps)")
parser.add_argument("--n-step", type=int, default=1, help="n-step returns in the TD target (train --n-step)")
parser.add_argument("--games", type=int, default=10_000, help="evaluation games a model")
parser.add_argument("--eval-seed", type=int, default=0, help="seed of the evaluation games")
parser.add_argument("--workers", type=int, default=1, help="runs trained at once (one core each)")
parser.add_argument("--out", default="runs/local-vs-pass-agg")


def run_dir(args, level, seed):
    return os.path.join(args.out, f"local-L{level}-seed{seed}")


def train_command(args, level, seed):
    """The `atlatl train` command of one run."""
    return [sys.executable, "-m", "atlatl_marl", "train", "--preset", "lockstep", "--size", str(level), "--obs", "local",
            "--steps", str(args.steps), "--seed", str(seed), "--out", run_dir(args, level, seed),
            "--eval-every", "50000", "--eval-games", "300", "--checkpoint-every", str(args.checkpoint_every),
            "--no-progress", "--threads", "1"] + (["--max-minutes", str(args.max_minutes)] if args.max_minutes else []) \
        + (["--demonstrations", str(args.demonstrations), "--imitation", args.imitation,
            "--imitation-weight", str(args.imitation_weight)] if args.demonstrations else []) \
        + (["--initial-eps", str(args.initial_eps)] if args.initial_eps is not None else []) \
        + (["--n-step", str(args.n_step)] if args.n_step > 1 else [])


def train_one(job):
    args, level, seed = job
    out = run_dir(args, level, seed)
    command = train_command(args, level, seed)
    if os.path.exists(os.path.join(out, RUN_FILE)):
        with open(os.path.join(out, RUN_FILE)) as f:
            saved = json.load(f)
        warm = (args.imitation, args.imitation_weight) if args.demonstrations else ("ranking", 0.0)
        asked = (level, seed, args.steps, "lockstep", args.max_minutes, args.demonstrations,
                 1.0 if args.initial_eps is None else args.initial_eps, *warm, args.n_step)
        if (saved["size"], saved["seed"], saved["steps"], saved["preset"], saved.get("max_minutes"),
                saved.get("demonstrations", 0), saved.get("exploration_initial_eps", 1.0),
                saved.get("imitation", "ranking"), saved.get("imitation_weight", 0.0), saved.get("n_step", 1)) != asked:
            raise SystemExit(f"{out} holds another run (L={saved['size']}, seed {saved['seed']}, "
                             f"{saved['steps']} steps, at most {saved.get('max_minutes')} minutes); "
                             "choose another --out")
        if os.path.exists(os.path.join(out, MODEL_FILE)):
            return out  # finished earlier
        command.append("--resume")
    subprocess.run(command, check=True)
    return out


def curve(out):
    with open(os.path.join(out, METADATA_FILE)) as f:
        meta = json.load(f)
    by_step = {e["step"]: e["mean"] for e in meta["evaluations"]}  # the final evaluation may repeat the last
    return sorted(by_step.items()), meta["wall_seconds"]


def main():
    args = parser.parse_args()
    jobs = [(args, level, seed) for level in args.levels for seed in args.seeds]
    with Pool(args.workers) as pool:  # one torch thread a run
        for out in pool.imap_unordered(train_one, jobs):
            print("trained", out, flush=True)

    results = {}
    for level in args.levels:
        source = ScenarioSource(size=level)
        bar = pit("pass-agg", "pass-agg", source, args.games, seed=args.eval_seed, progress=False)
        models = []
        for seed in args.seeds:
            out = run_dir(args, level, seed)
            played = pit_batched("model:" + os.path.join(out, MODEL_FILE), "pass-agg", source, args.games,
                                 seed=args.eval_seed, progress=False)
            steps_curve, wall = curve(out)
            models.append({"seed": seed, "mean": played.mean, "sem": played.sem, "wall_seconds": wall,
                           "curve": steps_curve})
        results[level] = {"pass_agg": {"mean": bar.mean, "sem": bar.sem}, "models": models}

    lines = [f"{args.games:,} games a cell against Pass-Agg (seed {args.eval_seed}: the games Pass-Agg plays "
             f"against itself); {args.steps:,} training steps a model"
             + (f", at most {args.max_minutes:g} minutes" if args.max_minutes else "")
             + (f", warm-started from {args.demonstrations:,} Pass-Agg decisions (--imitation {args.imitation}, "
                f"--imitation-weight {args.imitation_weight:g})" if args.demonstrations else "")
             + (f", first epsilon {args.initial_eps:g}" if args.initial_eps is not None else "")
             + (f", {args.n_step}-step returns" if args.n_step > 1 else "")
             + "; each cell: mean +- standard error (wall time of training, steps reached)", "",
             "| L | " + " | ".join(f"Local, seed {s}" for s in args.seeds)
             + " | Local, mean of seeds | Pass-Agg | Local - Pass-Agg | paper: Local | paper: Pass-Agg |",
             "|---|" + "---|" * (len(args.seeds) + 6)]
    for level, r in results.items():
        means = np.array([m["mean"] for m in r["models"]])
        spread = means.std(ddof=1) / np.sqrt(len(means)) if len(means) > 1 else 0.0
        cells = " | ".join(f"{m['mean']:+.1f} +- {m['sem']:.1f} ({m['wall_seconds'] / 60:.0f} min, "
                           f"{m['curve'][-1][0] / 1e6:.2f}M)"
                           for m in r["models"])
        bar = r["pass_agg"]
        lines.append(f"| {level} | {cells} | {means.mean():+.1f} +- {spread:.1f} | {bar['mean']:+.1f} +- "
                     f"{bar['sem']:.1f} | {means.mean() - bar['mean']:+.1f} | {PAPER_LOCAL.get(level, '')} | "
                     f"{PAPER_RULE_BASED.get(level, '')} |")
    text = "\n".join(lines)
    print("\n" + text)
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "results.md"), "w") as f:
        f.write(text + "\n")
    with open(os.path.join(args.out, "scores.json"), "w") as f:
        json.dump({str(k): v for k, v in results.items()}, f, indent=1)

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(4 * len(results), 3.4), dpi=120, squeeze=False)
    for ax, (level, r) in zip(axes[0], results.items()):
        for m in r["models"]:
            steps, values = zip(*m["curve"])
            ax.plot(steps, values, alpha=0.8, label=f"seed {m['seed']}")
        ax.axhline(r["pass_agg"]["mean"], color="grey", linestyle="--", label="Pass-Agg")
        if level in PAPER_LOCAL:
            ax.axhline(PAPER_LOCAL[level], color="black", linestyle=":", label="paper's Local")
        ax.set(title=f"L = {level}", xlabel="training steps", ylabel="score against Pass-Agg (300 games)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, "curves.png"))
    print(f"\nwrote {os.path.join(args.out, 'curves.png')}")


if __name__ == "__main__":
    main()
