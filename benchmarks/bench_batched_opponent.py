"""A batched opponent (a model, ``az``) in the lockstep vector env against the same games in
SB3's ``DummyVecEnv`` of single-agent envs, in one run.

Both play the same games from the same seeds (``tests/test_vector.py`` checks it step by step);
the lockstep env asks the opponent once for all the games waiting on it, one forward pass (or
one lockstep search) for all of them, where each single-agent env asks it for its own game. Each
side steps ``--steps`` times with the first legal action of each game, alternating in
``--chunks`` chunks (dummy, lockstep, lockstep, dummy, ...) so that a change of the machine's
load falls on both; only the ``step`` calls are timed, in process time and in wall time.

    python benchmarks/bench_batched_opponent.py --size 5 --envs 64 \\
        --opponent az:model=best-L5,sims=10,rollouts=3 model:best-L5
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np


def first_legal(masks: np.ndarray) -> np.ndarray:
    return np.argmax(masks, axis=1)


def timed_steps(env, masks_of, steps: int) -> tuple[float, float]:
    cpu, wall = time.process_time(), time.perf_counter()
    for _ in range(steps):
        env.step(first_legal(masks_of()))
    return time.process_time() - cpu, time.perf_counter() - wall


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=5, help="board size L (default 5)")
    parser.add_argument("--envs", type=int, default=64, help="games stepped together (default 64)")
    parser.add_argument("--opponent", nargs="+", default=["model:best-L5"],
                        help="batched opponents' specs (default model:best-L5)")
    parser.add_argument("--steps", type=int, default=20, help="step calls a chunk (default 20)")
    parser.add_argument("--chunks", type=int, default=4, help="chunks a side, alternating (default 4)")
    args = parser.parse_args(argv)
    from atlatl_marl.envs import make_vec_env

    print(f"L = {args.size}, {args.envs} games, {args.chunks} chunks of {args.steps} steps a side")
    print("| opponent | DummyVecEnv steps/CPU s | lockstep steps/CPU s | ratio | wall ratio |")
    print("|---|---:|---:|---:|---:|")
    for spec in args.opponent:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            envs = {kind: make_vec_env(args.envs, seed=0, vec_env=kind, size=args.size, opponent=spec)
                    for kind in ("dummy", "lockstep")}
        masks = {"dummy": lambda: np.stack(envs["dummy"].env_method("action_masks")).astype(np.int8),
                 "lockstep": lambda: envs["lockstep"].venv.masks()}
        for env in envs.values():
            env.reset()
        totals = {kind: [0.0, 0.0] for kind in envs}
        for chunk in range(args.chunks):
            order = ("dummy", "lockstep") if chunk % 2 == 0 else ("lockstep", "dummy")
            for kind in order:
                cpu, wall = timed_steps(envs[kind], masks[kind], args.steps)
                totals[kind][0] += cpu
                totals[kind][1] += wall
        steps = args.steps * args.chunks * args.envs
        dummy, lock = totals["dummy"], totals["lockstep"]
        print(f"| `{spec}` | {steps / dummy[0]:,.0f} | {steps / lock[0]:,.0f} | {dummy[0] / lock[0]:.2f} "
              f"| {dummy[1] / lock[1]:.2f} |", flush=True)


if __name__ == "__main__":
    main()
