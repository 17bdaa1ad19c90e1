"""Engine speed on one core: Pass-Agg vs Pass-Agg games/s, AEC-env and vector-env steps/s.

Prints Markdown tables beside the Atlatl engine's figures (measured on one core of the same
kind of machine):

* games/s of Pass-Agg vs Pass-Agg at each L, timed two ways: a whole ``atlatl pit`` process
  (start-up, imports and loading the compiled cache included: what a user waits for), and
  in-process after a warm-up (the engine alone);
* steps/s of the PettingZoo AEC env with local observations (a legal action drawn from the
  mask each step; every ``env.step`` counts), as a whole process and in-process;
* env steps/s of the lockstep vector env (:mod:`atlatl_marl.envs.vector`) beside SB3's
  ``DummyVecEnv`` over the single-agent wrapper, in-process.

Every process runs pinned to one core (``--cpu``, default 0) so the figures are one core's.
The machine's load moves figures by up to 2x: compare rows measured in the same run, and
repeat (``--repeat`` keeps the best of several whole-process runs).

    python benchmarks/bench_engine.py                      # all tables
    python benchmarks/bench_engine.py --levels 5 10 --games 100000 --skip-env
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

#: Atlatl engine, Pass-Agg vs Pass-Agg, one core of this machine (games/s).
ATLATL_GAMES_PER_S = {3: 343, 5: 125, 8: 32, 10: 13, 12: 8.4}
#: The issue's goal: at least this many times the Atlatl engine (at L = 5 and 10).
GOAL_RATIO = 100
#: Whole-process runs play enough games to last a few seconds at these speeds.
DEFAULT_GAMES = {3: 100_000, 5: 100_000, 8: 50_000, 10: 20_000, 12: 20_000}
AEC_LEVELS = (5, 12)

AEC_SCRIPT = """
import sys, time
import numpy as np
import atlatl_marl
size, steps, seed = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
env = atlatl_marl.env(size=size, observation="local")
env.reset(seed=seed)
rng = np.random.default_rng(seed)
done = 0
start = time.perf_counter()
while done < steps:
    for agent in env.agent_iter():
        obs, reward, terminated, truncated, info = env.last()
        if terminated or truncated:
            action = None
        else:
            action = int(rng.choice(np.flatnonzero(obs["action_mask"])))
        env.step(action)
        done += 1
        if done >= steps:
            break
    else:
        env.reset()
print(steps / (time.perf_counter() - start))
"""


def pin(cpu: int) -> None:
    """Run this process (and its children) on one core."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {cpu})


def whole_process(cmd: list[str], cpu: int, repeat: int) -> tuple[float, str]:
    """Best wall time of ``repeat`` runs of ``cmd`` on core ``cpu``, start-up included; its stdout."""
    best, out = float("inf"), ""
    for _ in range(repeat):
        start = time.perf_counter()
        result = subprocess.run(cmd, check=True, capture_output=True, text=True,
                                preexec_fn=(lambda: pin(cpu)) if hasattr(os, "sched_setaffinity") else None)
        elapsed = time.perf_counter() - start
        if elapsed < best:
            best, out = elapsed, result.stdout
    return best, out


def pit_command(level: int, games: int, blue: str = "pass-agg", red: str = "pass-agg") -> list[str]:
    return [sys.executable, "-m", "atlatl_marl", "pit", "--blue", blue, "--red", red, "--size", str(level),
            "--games", str(games), "--json"]


def in_process_games(level: int, seconds: float, blue: str = "pass-agg", red: str = "pass-agg"):
    """games/s and decisions/s of ``pit`` in this process, after a warm-up."""
    from atlatl_marl.play import ScenarioSource, pit

    pit(blue, red, ScenarioSource(size=level), 5, seed=99, progress=False)  # loads the compiled code
    games = decisions = 0
    elapsed = 0.0
    batch = 200
    while elapsed < seconds:
        r = pit(blue, red, ScenarioSource(size=level), batch, seed=games, progress=False)
        games += r.games
        decisions += r.decisions
        elapsed += r.seconds
        batch = min(batch * 2, 20_000)
    return games / elapsed, decisions / elapsed


def in_process_aec(level: int, seconds: float) -> float:
    import atlatl_marl

    env = atlatl_marl.env(size=level, observation="local")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        for agent in env.agent_iter():
            obs, reward, terminated, truncated, info = env.last()
            action = None if terminated or truncated else int(rng.choice(np.flatnonzero(obs["action_mask"])))
            env.step(action)
            steps += 1
        env.reset()
    return steps / (time.perf_counter() - start)


def vector_steps(make, n_envs: int, seconds: float) -> float:
    """Env steps/s (n_envs per ``step``) with legal actions drawn from the stacked masks."""
    env = make()
    env.reset()
    rng = np.random.default_rng(0)
    steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        masks = np.stack(env.env_method("action_masks"))
        # a uniform legal action per env, drawn for all envs at once
        pick = (rng.random((n_envs, 1)) * masks.sum(axis=1, keepdims=True)).astype(np.int64)
        actions = (np.cumsum(masks, axis=1) > pick).argmax(axis=1)
        env.step(actions)
        steps += n_envs
    return steps / (time.perf_counter() - start)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--levels", type=int, nargs="+", default=[3, 5, 8, 10, 12])
    parser.add_argument("--games", type=int, default=None,
                        help="games per whole-process run (default: by level, a few seconds each)")
    parser.add_argument("--seconds", type=float, default=3.0, help="time spent per in-process cell")
    parser.add_argument("--repeat", type=int, default=1, help="whole-process runs per cell (the best is kept)")
    parser.add_argument("--cpu", type=int, default=0, help="the core every measurement runs on")
    parser.add_argument("--aec-steps", type=int, default=50_000, help="steps of a whole-process AEC run")
    parser.add_argument("--n-envs", type=int, default=16, help="games in the vector-env rows")
    parser.add_argument("--skip-env", action="store_true", help="only the games/s table")
    args = parser.parse_args(argv)
    pin(args.cpu)

    print(f"Pass-Agg vs Pass-Agg, one core (cpu {args.cpu})\n")
    print("| L | whole process games/s | games | wall s | in-process games/s | decisions/s | Atlatl games/s "
          "| whole process / Atlatl |")
    print("|---|---|---|---|---|---|---|---|")
    for level in args.levels:
        games = args.games or DEFAULT_GAMES.get(level, 20_000)
        wall, out = whole_process(pit_command(level, games), args.cpu, args.repeat)
        assert json.loads(out)["games"] == games
        gps, dps = in_process_games(level, args.seconds)
        ref = ATLATL_GAMES_PER_S.get(level)
        ratio = f"{games / wall / ref:.0f}x" if ref else "-"
        print(f"| {level} | {games / wall:,.0f} | {games:,} | {wall:.2f} | {gps:,.0f} | {dps:,.0f} | "
              f"{ref if ref else '-'} | {ratio} |")
        sys.stdout.flush()
    if args.skip_env:
        return 0

    print("\nAEC env (PettingZoo), local observations, a random legal action a step, one core\n")
    print("| L | whole process steps/s | steps | wall s | in-process steps/s |")
    print("|---|---|---|---|---|")
    for level in AEC_LEVELS:
        wall, _ = whole_process([sys.executable, "-c", AEC_SCRIPT, str(level), str(args.aec_steps), "0"],
                                args.cpu, args.repeat)
        inside = in_process_aec(level, args.seconds)
        print(f"| {level} | {args.aec_steps / wall:,.0f} | {args.aec_steps:,} | {wall:.2f} | {inside:,.0f} |")
        sys.stdout.flush()

    import warnings

    from atlatl_marl.envs.vector import AtlatlVecEnv
    from atlatl_marl.envs.make import make_vec_env

    n = args.n_envs
    print(f"\nSingle-agent wrapper against Pass-Agg, local observations, {n} envs, in-process, one core\n")
    print("| L | lockstep vector env steps/s | DummyVecEnv steps/s | ratio |")
    print("|---|---|---|---|")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for level in AEC_LEVELS:
            fast = vector_steps(lambda: AtlatlVecEnv(n, size=level, observation="local", seed=0), n, args.seconds)
            dummy = vector_steps(lambda: make_vec_env(n, seed=0, vec_env="dummy", size=level, observation="local"), n,
                                 args.seconds)
            print(f"| {level} | {fast:,.0f} | {dummy:,.0f} | {fast / dummy:.1f}x |")
            sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
