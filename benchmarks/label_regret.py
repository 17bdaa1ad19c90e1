"""Where a student's choices cost, by its teacher's own values: the regret of each model's legal
argmax over the newest labels a teacher run checkpointed, broken down by the phase, by whether
the teacher's best action is a skip, and by the size of the regret.

The labels are the newest chunks of those the run's latest checkpoint keeps (read and checked
as a resume reads them), so the positions are the ones that run's network played into and the values are its
teacher's (flat Monte Carlo's means, or the guided search's completed values: noisy where the
search spent few simulations). Each model is scored on the same labels, so two fits can be told
apart decision by decision.

    python benchmarks/label_regret.py RUN_DIR MODEL [MODEL ...] [--chunks 4]
"""

from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np

from atlatl_marl import observations as obs
from atlatl_marl.learn.checkpoints import CHECKPOINT_DIR, LATEST_FILE, Checkpointer
from atlatl_marl.learn.model_file import load_model
from atlatl_marl.learn.teacher import Fitter, Labels, label_regrets

#: Regret above this many points counts as a costly decision.
COSTLY = 50.0


def newest_labels(run_dir: str, chunks: int) -> Labels:
    """The newest ``chunks`` of the label chunks the run's latest checkpoint names, read and
    checked as a resume reads them (dtypes, shapes, legal actions)."""
    if not os.path.isfile(os.path.join(run_dir, CHECKPOINT_DIR, LATEST_FILE)):
        raise SystemExit(f"{run_dir}: no checkpoint (a teacher or expert-iteration run's folder)")
    checkpointer = Checkpointer(run_dir)
    checkpointer.read_label_index()
    checkpointer.label_chunks = checkpointer.label_chunks[-chunks:]
    labels = checkpointer.restored_labels(
        Labels._fields, lambda a: Labels.checked(a, a["observations"].shape[1:], a["masks"].shape[1]),
        optional=("finals",))
    if labels is None:
        raise SystemExit(f"{run_dir}: its checkpoint keeps no labels")
    return labels


def report(name: str, labels: Labels, chosen: np.ndarray) -> None:
    valued = np.isfinite(labels.values).any(axis=1)
    regret = label_regrets(labels.values, chosen)
    teacher_best = np.where(np.isfinite(labels.values), labels.values, -np.inf).argmax(axis=1)
    # the phase plane's centre cell: the unit's own hex in the local view, a board hex in the global
    # one (the local view's perimeter cells are decayed sums, not the plane's value)
    plane = labels.observations[:, obs.CH_PHASE]
    phase_value = plane[:, plane.shape[1] // 2, plane.shape[2] // 2].astype(np.float64)
    phases = np.rint(np.log(np.clip(phase_value, 1e-12, 1.0)) / math.log(0.9)).astype(int)
    total = np.nansum(regret)
    print(f"{name}: {valued.sum():,} labels with values, mean regret {np.nanmean(regret):.2f} points, "
          f"the teacher's best chosen {np.mean(chosen[valued] == teacher_best[valued]):.3f}")

    def row(what: str, rows: np.ndarray) -> None:
        rows = rows & valued
        if rows.any():
            print(f"  {what:34s} {rows.mean():6.1%} of labels, {np.nanmean(regret[rows]):6.2f} points each, "
                  f"{np.nansum(regret[rows]) / total:6.1%} of the regret")

    row(f"regret above {COSTLY:g}", regret > COSTLY)
    row("the teacher's best is a skip", teacher_best == 0)
    row("the student skips, the teacher acts", (chosen == 0) & (teacher_best != 0))
    row("both act, differently", (chosen != 0) & (teacher_best != 0) & (chosen != teacher_best))
    for phase in sorted(set(phases.tolist())):
        row(f"{phase} phases complete", phases == phase)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", help="a teacher or expert-iteration run's folder (its checkpoints hold the labels)")
    parser.add_argument("models", nargs="+", help="model files to score on those labels")
    parser.add_argument("--chunks", type=int, default=4, help="the newest label chunks (rounds) to read")
    args = parser.parse_args(argv)
    if not 1 <= args.chunks <= 1000:
        parser.error("--chunks must be in 1..1000")
    import torch

    torch.set_num_threads(1)
    labels = newest_labels(args.run_dir, args.chunks)
    for path in args.models:
        net, _ = load_model(path)
        report(path, labels, Fitter(net, "cpu", 0, "soft").greedy(labels))
    return 0


if __name__ == "__main__":
    sys.exit(main())
