"""The lockstep vector env's step speed, this tree's code against an earlier commit's, in one run.

Times ``AtlatlVecEnv.step`` (64 games by default, the local observation, Pass-Agg replying, a
uniform legal action per game drawn from ``action_masks()``) at each level, for the working
tree and for ``--old`` (by default the commit before the kernels moved to ``envs/learner.py``),
checked out into a temporary ``git worktree`` outside the repository and removed afterwards.

Each tree runs in its own worker subprocess. A run is ``--rounds`` rounds; each round starts a
fresh worker of each tree and times ``--chunks`` chunks of ``--steps`` step calls a level in
each, the two trees alternating chunk by chunk (old, new, new, old, ...), so that a change in
the machine's load falls on both sides of a pair. Only the ``step`` calls are timed, not drawing
the actions, in CPU time (``time.process_time``: what a loaded machine's other work changes
least) and in wall time.

    python benchmarks/bench_vector.py                        # L = 3 and 5, 5 rounds of 10 chunks
    python benchmarks/bench_vector.py --levels 5 --rounds 9 --old HEAD~3

Prints each round's medians, then two Markdown tables (steps per CPU second, steps per second of
wall time): the median of each tree and the median of the paired ratios, new / old (below 1 the
new code is slower), with their middle half. The first worker of each tree compiles its kernels
(a minute or two for the old one, whose cache starts empty); that warm-up is not timed.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: The commit before "One kernel per rule for the single-agent and the lockstep env" (94a10ca).
DEFAULT_OLD = "94a10ca^"

#: Runs inside each tree: a worker that reads "LEVEL STEPS" lines and answers each with
#: "STEPS_PER_CPU_S STEPS_PER_WALL_S" of that many step calls (one env a level, kept between chunks).
WORKER_SCRIPT = r"""
import sys, time, warnings
import numpy as np
try:
    from atlatl_marl.kernel_cache import use_source_keyed_cache  # the entry points' cache, where it exists
except ImportError:
    pass
else:
    use_source_keyed_cache()
from atlatl_marl.envs.vector import AtlatlVecEnv

n_envs = int(sys.argv[1])
envs, rngs = {}, {}
for line in sys.stdin:
    level, steps = map(int, line.split())
    if level not in envs:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            envs[level] = AtlatlVecEnv(n_envs, size=level, observation="local", opponent="pass-agg", seed=0)
        envs[level].reset()
        rngs[level] = np.random.default_rng(0)
    env, rng = envs[level], rngs[level]
    cpu = wall = 0.0
    for _ in range(steps):
        masks = env.action_masks()
        pick = (rng.random((n_envs, 1)) * masks.sum(axis=1, keepdims=True)).astype(np.int64)
        actions = (np.cumsum(masks, axis=1) > pick).argmax(axis=1)
        start_cpu, start_wall = time.process_time(), time.perf_counter()
        env.step(actions)
        cpu += time.process_time() - start_cpu
        wall += time.perf_counter() - start_wall
    print(steps * n_envs / cpu, steps * n_envs / wall, flush=True)
"""


class Worker:
    """One tree's worker subprocess (its own imports, its own compiled kernels)."""

    def __init__(self, tree: str, cpu: int | None, n_envs: int):
        env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
        env["PYTHONPATH"] = tree
        env["PYTHONHASHSEED"] = "0"
        pin = (lambda: os.sched_setaffinity(0, {cpu})) if cpu is not None and hasattr(os, "sched_setaffinity") else None
        self.tree = tree
        self.proc = subprocess.Popen([sys.executable, "-c", WORKER_SCRIPT, str(n_envs)], cwd=tree, env=env,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, preexec_fn=pin)

    def time(self, level: int, steps: int) -> tuple[float, float]:
        self.proc.stdin.write(f"{level} {steps}\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            err = self.proc.stderr.read()
            sys.exit(f"bench_vector: the worker in {self.tree} failed:\n{err.strip()[-2000:]}")
        per_cpu, per_wall = line.split()
        return float(per_cpu), float(per_wall)

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--old", default=DEFAULT_OLD, help=f"the commit to compare with (default {DEFAULT_OLD})")
    parser.add_argument("--levels", type=int, nargs="+", default=[3, 5])
    parser.add_argument("--n-envs", type=int, default=64, help="games in the vector env (default 64)")
    parser.add_argument("--steps", type=int, default=300, help="step calls a timed chunk (default 300)")
    parser.add_argument("--chunks", type=int, default=10, help="timed chunks a level, tree and round (default 10)")
    parser.add_argument("--rounds", type=int, default=5, help="fresh workers of each tree (default 5)")
    parser.add_argument("--warmup", type=int, default=100, help="untimed step calls first (default 100)")
    parser.add_argument("--cpu", type=int, default=None, help="pin every timing to this core (default: unpinned)")
    args = parser.parse_args(argv)

    old_commit = subprocess.run(["git", "rev-parse", "--short", args.old], cwd=REPO, capture_output=True,
                                text=True)
    if old_commit.returncode != 0:
        sys.exit(f"bench_vector: {args.old!r} is not a commit of this repository")
    new_commit = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=REPO, capture_output=True,
                                text=True).stdout.strip()
    old_name = old_commit.stdout.strip()
    scratch = tempfile.mkdtemp(prefix="bench-vector-")
    old_tree = os.path.join(scratch, "old")
    subprocess.run(["git", "worktree", "add", "--quiet", "--detach", old_tree, old_name], cwd=REPO, check=True)
    try:
        trees = {"old": old_tree, "new": REPO}
        print(f"old: {old_name}, new: this tree ({new_commit}); {args.n_envs} games, local observation, "
              f"Pass-Agg replying; {args.rounds} rounds of a fresh worker a tree, {args.chunks} chunks of "
              f"{args.steps} step calls a level and tree in each, old and new alternating", flush=True)
        for name, tree in trees.items():  # compiles (or loads) each tree's kernels: not timed
            print(f"warming up {name} (compiling its kernels where they are not cached)...", flush=True)
            worker = Worker(tree, args.cpu, args.n_envs)
            for level in args.levels:
                worker.time(level, 10)
            worker.close()
        rates = {name: {level: [] for level in args.levels} for name in trees}
        for round_ in range(args.rounds):
            workers = {name: Worker(tree, args.cpu, args.n_envs) for name, tree in trees.items()}
            for level in args.levels:  # untimed: each env's first steps
                for worker in workers.values():
                    worker.time(level, args.warmup)
            for chunk in range(args.chunks):
                order = ("old", "new") if (round_ + chunk) % 2 == 0 else ("new", "old")
                for level in args.levels:
                    for name in order:
                        rates[name][level].append(workers[name].time(level, args.steps))
            for worker in workers.values():
                worker.close()
            last = slice(-args.chunks, None)
            print(f"round {round_ + 1}: " + "; ".join(
                f"L={lv} old {statistics.median(r[0] for r in rates['old'][lv][last]):,.0f}, "
                f"new {statistics.median(r[0] for r in rates['new'][lv][last]):,.0f} steps/CPU-s"
                for lv in args.levels), flush=True)
        pairs = args.rounds * args.chunks
        for unit, which in (("steps per CPU second", 0), ("steps per second of wall time", 1)):
            print(f"\n{unit}; new / old: the median of the {pairs} paired ratios (chunks timed side by side)\n")
            print(f"| L | old ({old_name}) | new | new / old | middle half of the ratios |")
            print("|---|---|---|---|---|")
            for level in args.levels:
                old = [r[which] for r in rates["old"][level]]
                new = [r[which] for r in rates["new"][level]]
                ratios = sorted(n / o for n, o in zip(new, old))
                quartiles = statistics.quantiles(ratios, n=4)
                print(f"| {level} | {statistics.median(old):,.0f} | {statistics.median(new):,.0f} | "
                      f"{statistics.median(ratios):.3f} | {quartiles[0]:.3f} .. {quartiles[2]:.3f} |")
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", old_tree], cwd=REPO, capture_output=True)
        shutil.rmtree(scratch, ignore_errors=True)
        subprocess.run(["git", "worktree", "prune"], cwd=REPO, capture_output=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
