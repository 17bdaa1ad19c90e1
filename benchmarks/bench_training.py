"""Training throughput: DQN steps/s by network, observation and board size, and where the time goes.

Each configuration trains the paper's DQN (train every 4 steps, batch 64) against Pass-Agg past a
short warm-up, then times ``--steps`` more steps, splitting the wall time into

* env: the wrapper's ``step`` (the learner's move, Pass-Agg's replies, the observation, reward),
* act: choosing the action (one forward pass on one observation, epsilon-greedy),
* train: the gradient steps (forward of online and target nets on 64 observations, backward, Adam),
* other: SB3's bookkeeping (replay buffer, callbacks, logging).

Then it times evaluation of a (fresh) model file: ``pit`` one decision at a time against
``pit_batched`` in lockstep. Run it alone on the machine; pin it for steadier figures::

    taskset -c 1 python benchmarks/bench_training.py --threads 1
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

#: Steps SB3 plays before the measurement (past learning_starts, so every 4th step trains).
WARMUP = 300
LEARNING_STARTS = 200
#: Exploration is held at this epsilon while measuring (the mid-run mix of random and greedy).
MEASURE_EPS = 0.1


class Timer:
    def __init__(self):
        self.seconds = 0.0

    def wrap(self, fn):
        def timed(*args, **kwargs):
            t = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - t
        return timed


def bench_config(net: str, obs: str, size: int, steps: int) -> dict:
    from atlatl_marl.learn.config import TrainConfig
    from atlatl_marl.learn.train import build_model, make_training_env

    config = TrainConfig(out=tempfile.mkdtemp(prefix="bench-train-"), obs=obs, size=size, net=net,
                         steps=WARMUP + steps, learning_starts=LEARNING_STARTS, exploration_initial_eps=MEASURE_EPS,
                         exploration_final_eps=MEASURE_EPS, tensorboard=False, progress=False)
    env = make_training_env(config, seed=0)
    model = build_model(config, env, "cpu")
    model.learn(WARMUP)
    timers = {k: Timer() for k in ("env", "act", "train")}
    env.step = timers["env"].wrap(env.step)  # the VecEnv's step: the wrapper and its opponent
    model.predict = timers["act"].wrap(model.predict)
    model.train = timers["train"].wrap(model.train)
    t = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    wall = time.perf_counter() - t
    shares = {k: v.seconds / wall for k, v in timers.items()}
    shares["other"] = 1.0 - sum(shares.values())
    return {"net": net, "obs": obs, "L": size, "steps_per_s": steps / wall, **shares}


def bench_env(obs: str, size: int, steps: int) -> float:
    """The wrapper alone (random legal actions, Pass-Agg replying): steps/s."""
    import numpy as np

    from atlatl_marl.envs.single_agent import SingleAgentEnv

    env = SingleAgentEnv(size=size, observation=obs)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    t = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, _, _ = env.step(int(rng.choice(np.flatnonzero(env.action_masks()))))
        if terminated:
            env.reset()
    return steps / (time.perf_counter() - t)


def bench_eval(net: str, obs: str, size: int, games: int) -> dict:
    """Games/s of a model file against Pass-Agg: per decision (pit) and in lockstep (pit_batched)."""
    from atlatl_marl.play import ScenarioSource, pit
    from atlatl_marl.learn.config import TrainConfig
    from atlatl_marl.learn.train import build_model, inference_state_dict, make_training_env, model_config
    from atlatl_marl.learn.model_file import save_model
    from atlatl_marl.play.batched import pit_batched

    config = TrainConfig(out="unused", obs=obs, size=size, net=net, tensorboard=False)
    model = build_model(config, make_training_env(config, seed=0), "cpu")
    path = os.path.join(tempfile.mkdtemp(prefix="bench-eval-"), "model.pt")
    save_model(path, inference_state_dict(model), model_config(config, model))
    source = ScenarioSource(size=size)
    one = pit(f"dqn:{path}", "pass-agg", source, games, seed=0, progress=False)
    many = pit_batched(f"dqn:{path}", "pass-agg", source, games, seed=0, progress=False)
    assert (one.scores == many.scores).all()
    return {"net": net, "obs": obs, "L": size, "games": games,
            "pit_games_per_s": games / one.seconds, "batched_games_per_s": games / many.seconds}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--steps-small", type=int, default=800, help="timed steps, small net")
    parser.add_argument("--steps-paper", type=int, default=200, help="timed steps, paper net")
    parser.add_argument("--sizes", type=int, nargs="+", default=[3, 12])
    parser.add_argument("--eval-games", type=int, default=500)
    parser.add_argument("--quick", action="store_true", help="one small configuration only")
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {args.threads} thread(s), {os.cpu_count()} CPU(s)")
    nets = ["small"] if args.quick else ["small", "paper"]
    sizes = args.sizes[:1] if args.quick else args.sizes
    print("\nwrapper alone (random legal actions, Pass-Agg replies)")
    for size in sizes:
        for obs in ("local", "global"):
            print(f"  L={size:2d} {obs:6s}  {bench_env(obs, size, 2000):7.0f} steps/s")
    print("\nDQN training (steady state: train every 4 steps, batch 64, eps 0.1)")
    print(f"  {'net':5s} {'obs':6s} {'L':>2s}  {'steps/s':>8s}  {'env':>5s} {'act':>5s} {'train':>5s} {'other':>5s}")
    for net in nets:
        for size in sizes:
            for obs in ("local", "global"):
                steps = args.steps_small if net == "small" else args.steps_paper
                r = bench_config(net, obs, size, steps)
                print(f"  {net:5s} {obs:6s} {size:2d}  {r['steps_per_s']:8.1f}  {r['env']:5.0%} {r['act']:5.0%} "
                      f"{r['train']:5.0%} {r['other']:5.0%}", flush=True)
    print("\nevaluation of a model file against Pass-Agg (games/s)")
    for net in nets:
        for obs in ("local", "global"):
            r = bench_eval(net, obs, sizes[0], args.eval_games)
            print(f"  {net:5s} {obs:6s} L={r['L']}  pit {r['pit_games_per_s']:7.1f}   "
                  f"pit_batched {r['batched_games_per_s']:7.1f}  ({r['games']} games)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
