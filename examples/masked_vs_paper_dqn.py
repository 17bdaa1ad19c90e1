"""Masked DQN against the paper's DQN: train both for several seeds, then score them on the same games.

Each (algorithm, seed) is one `atlatl train --preset paper` run (local observation, small net,
the paper's hyperparameters, blue against Pass-Agg). Finished runs are reused, and a killed run resumes from
its checkpoint, so the script can be stopped and started again. Every model then plays the same
`--games` games against Pass-Agg (seed 0), once as trained and, for the paper's DQN, once more
with its greedy choice restricted to legal actions. That separates masked *training* from masked
*play*. Pass-Agg's own score on those games is the bar. Prints a Markdown table and writes the
mean learning curves (the runs' in-training evaluations) to OUT/curves.png.

    python examples/masked_vs_paper_dqn.py --size 3 --steps 150000 --seeds 1 2 3 4 5 --workers 2
"""

import argparse
import json
import os
from multiprocessing import Pool

import numpy as np

from atlatl_marl.play import ScenarioSource, pit
from atlatl_marl.learn.checkpoints import METADATA_FILE, MODEL_FILE, RUN_FILE
from atlatl_marl.learn.config import TrainConfig
from atlatl_marl.learn.train import train

ALGOS = ("dqn", "masked-dqn")

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--size", type=int, default=3, help="board size L")
parser.add_argument("--steps", type=int, default=150_000, help="training steps a run")
parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
parser.add_argument("--games", type=int, default=5000, help="evaluation games a model")
parser.add_argument("--workers", type=int, default=1, help="runs trained at once (one core each)")
parser.add_argument("--out", default="runs/masked-vs-dqn")


def run_dir(args, algo, seed):
    return os.path.join(args.out, f"{algo}-s{seed}")


def train_one(job):
    args, algo, seed = job
    out = run_dir(args, algo, seed)
    if os.path.exists(os.path.join(out, MODEL_FILE)):
        return out  # finished earlier
    config = TrainConfig(out=out, preset="paper", obs="local", size=args.size, steps=args.steps, seed=seed,
                         net="small", algo=algo, threads=1, progress=False, tensorboard=False)
    train(config, resume=os.path.exists(os.path.join(out, RUN_FILE)))
    return out


def evaluate(path, mask, args):
    from atlatl_marl.learn.model_policy import ModelPolicy
    from atlatl_marl.play.batched import pit_batched

    policy = ModelPolicy(path, mask=mask, threads=1)
    result = pit_batched(policy, "pass-agg", ScenarioSource(size=args.size), args.games, seed=0, progress=False)
    return result.mean, result.sem


def main():
    args = parser.parse_args()
    jobs = [(args, algo, seed) for seed in args.seeds for algo in ALGOS]
    with Pool(args.workers) as pool:  # one torch thread a run
        for out in pool.imap_unordered(train_one, jobs):
            print("trained", out, flush=True)

    bar = pit("pass-agg", "pass-agg", ScenarioSource(size=args.size), args.games, seed=0).summary()
    rows = {("dqn", None): [], ("dqn", True): [], ("masked-dqn", None): []}
    curves = {algo: [] for algo in ALGOS}
    for algo, mask in rows:
        for seed in args.seeds:
            out = run_dir(args, algo, seed)
            rows[algo, mask].append(evaluate(os.path.join(out, MODEL_FILE), mask, args))
            if mask is None:
                with open(os.path.join(out, METADATA_FILE)) as f:
                    evals = json.load(f)["evaluations"]
                by_step = {e["step"]: e["mean"] for e in evals}  # the final evaluation may repeat the last
                curves[algo].append(sorted(by_step.items()))

    names = {("dqn", None): "paper's DQN", ("dqn", True): "paper's DQN, masked greedy play",
             ("masked-dqn", None): "masked DQN"}
    print(f"\nL = {args.size}, {args.steps:,} steps a run, {args.games:,} games a model against Pass-Agg (seed 0)\n")
    print("| learner | " + " | ".join(f"seed {s}" for s in args.seeds) + " | mean of seeds |")
    print("|---|" + "---|" * (len(args.seeds) + 1))
    for key, scores in rows.items():
        cells = " | ".join(f"{m:+.1f} +- {e:.1f}" for m, e in scores)
        means = np.array([m for m, _ in scores])
        spread = means.std(ddof=1) / np.sqrt(len(means)) if len(means) > 1 else 0.0
        print(f"| {names[key]} | {cells} | {means.mean():+.1f} +- {spread:.1f} |")
    print(f"| Pass-Agg (the bar) | {bar['mean']:+.1f} +- {bar['sem']:.1f} |")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6), dpi=120)
    for algo, label in (("dqn", "paper's DQN"), ("masked-dqn", "masked DQN")):
        steps = [s for s, _ in curves[algo][0]]
        values = np.array([[m for _, m in c] for c in curves[algo]])
        ax.plot(steps, values.mean(axis=0), label=f"{label} (mean of {len(values)} seeds)")
        ax.fill_between(steps, values.min(axis=0), values.max(axis=0), alpha=0.2)
    ax.axhline(bar["mean"], color="grey", linestyle="--", label=f"Pass-Agg ({args.games:,} games)")
    ax.set_xlabel("training steps")
    ax.set_ylabel("score against Pass-Agg")
    ax.set_title(f"L = {args.size}: evaluations during training (200 games each; band: min-max of seeds)",
                 fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = os.path.join(args.out, "curves.png")
    fig.savefig(path)
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
