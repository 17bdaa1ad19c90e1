"""How well the network fits a teacher offline: its labels once, then each loss, evaluated as it goes.

    python benchmarks/teacher_fit.py --size 3 --teacher flat-mc:rollouts=32 --labels 60000 \\
        --losses both,soft --updates 2000 --interface free

First it plays ``--teacher-games`` games of the learner's env with the teacher deciding (its own
score there, under the interface asked for), then collects ``--labels`` teacher-played labels
(as the first round of ``atlatl train --preset search`` does), then fits a fresh small network
with each loss for ``--updates`` minibatches, printing, four times on the way, the share of
labels where the network agrees with the teacher (on labels it was fitted to, on the last
``--held-out`` labels, which it was not, and on those of them where the teacher's two best values
are more than 100 points apart), its regret by the teacher's values on the held-out labels, and
its score against Pass-Agg on ``--eval-games`` evaluation games. Figures in docs/learning.md came
from this script.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def teacher_in_env(size: int, teacher: str, interface: str, games: int) -> tuple[float, float]:
    """The teacher's mean final score (and SEM) deciding for blue in the learner's env."""
    from atlatl_marl.envs.single_agent import SingleAgentEnv
    from policies import make_policy

    env = SingleAgentEnv(size=size, opponent="pass-agg", observation="local", interface=interface)
    policy = make_policy(teacher, seed=0)
    scores = []
    for g in range(games):
        env.reset(seed=1000 + g)
        policy.reset(g)
        done, info = False, {}
        while not done:
            _, _, done, _, info = env.step(policy.act(env.game_state))
        scores.append(info["final_score"])
    return float(np.mean(scores)), float(np.std(scores) / np.sqrt(games))


#: A gap between the teacher's two best values this wide (points) makes a decision that matters.
WIDE_GAP = 100


def top_gap(values: np.ndarray) -> np.ndarray:
    """Each row's best value less its second best (NaN: illegal or unknown; no second: 0)."""
    ranked = -np.sort(-np.where(np.isfinite(values), values, -np.inf), axis=1)
    gap = ranked[:, 0] - ranked[:, 1]
    return np.where(np.isfinite(gap), gap, 0.0)


def main() -> None:
    import torch

    from atlatl_marl.learn.config import TrainConfig
    from atlatl_marl.learn.teacher import Collector, Fitter, Labels, round_tasks
    from atlatl_marl.learn.train import build_model, evaluate, make_training_env

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--size", type=int, default=3)
    p.add_argument("--teacher", default="flat-mc:rollouts=32")
    p.add_argument("--labels", type=int, default=60_000)
    p.add_argument("--losses", default="action,both,soft", help="comma list of action, values, both, soft")
    p.add_argument("--temperature", type=float, default=0.3, help="the soft loss's, in units of the value spread")
    p.add_argument("--updates", type=int, default=3000)
    p.add_argument("--interface", default="free", choices=("paper", "free"))
    p.add_argument("--teacher-games", type=int, default=300, help="games of the teacher in the env (0: skip)")
    p.add_argument("--eval-games", type=int, default=400)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--held-out", type=int, default=5000, help="the last N labels are not fitted, only measured")
    args = p.parse_args()
    torch.set_num_threads(1)
    if args.teacher_games:
        mean, sem = teacher_in_env(args.size, args.teacher, args.interface, args.teacher_games)
        print(f"{args.teacher} deciding for blue, {args.interface} interface: {mean:+.1f} +- {sem:.1f} "
              f"({args.teacher_games} games)", flush=True)
    config = TrainConfig(out="unused", preset="search", size=args.size, teacher=args.teacher,
                         interface=args.interface, tensorboard=False, progress=False)
    env_kwargs = dict(size=args.size, learner="blue", opponent="pass-agg", observation="local", reward="paper",
                      interface=args.interface)
    collector = Collector(args.workers)
    started = time.perf_counter()
    try:
        labels, _ = collector.submit(round_tasks(config, env_kwargs, 0, args.labels, None, None))()
    finally:
        collector.close()
    print(f"{labels.rows:,} labels in {time.perf_counter() - started:.0f} s", flush=True)
    held = Labels(*(a[labels.rows - args.held_out:] for a in labels))
    labels = Labels(*(a[:labels.rows - args.held_out] for a in labels))
    sample = Labels(*(a[:5000] for a in labels))
    gap = top_gap(held.values)
    wide = Labels(*(a[gap > WIDE_GAP] for a in held))
    print(f"held-out labels: {held.rows:,}; the teacher's two best values tie exactly on {np.mean(gap == 0):.0%}, "
          f"median gap {np.median(gap):.1f} points, {wide.rows:,} ({wide.rows / max(held.rows, 1):.0%}) wider than "
          f"{WIDE_GAP}", flush=True)
    for loss in args.losses.split(","):
        model = build_model(config, make_training_env(config, 0), "cpu")
        fitter = Fitter(model.q_net, "cpu", 0, loss, args.temperature)
        for _ in range(4):
            fitter.fit(labels, args.updates // 4)
            result = evaluate(config, model, args.eval_games, 10_000)
            chosen = fitter.greedy(held)
            regret = fitter.regret(held, chosen)
            print(f"{loss}: {fitter.updates} minibatches, agreement {fitter.agreement(sample):.3f} fitted, "
                  f"{fitter.agreement(held, chosen):.3f} held out, "
                  f"{fitter.agreement(wide, chosen[gap > WIDE_GAP]):.3f} where the gap is wide; "
                  f"regret {regret if regret is None else round(regret, 1)}; score {result['mean']:+.1f} +- "
                  f"{result['sem']:.1f} ({args.eval_games} games), fit {fitter.seconds:.0f} s", flush=True)

if __name__ == "__main__":
    main()
