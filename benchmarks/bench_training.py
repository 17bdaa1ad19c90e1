"""Training throughput of any configuration: steps/s, updates/s, and where the time goes.

The configuration is given with ``atlatl train``'s own options (``--preset``, ``--size``,
``--algo``, ``--envs``, ``--train-freq``, ...). It trains past a short warm-up (learning starts
at once, epsilon held at 0.1, the mid-run mix of random and greedy), then times ``--measure``
more steps, splitting the wall time into

* env: the VecEnv's step (the learner's moves, the opponent's replies, observations, rewards);
* act: choosing the actions (DQN's epsilon-greedy ``predict``, one forward pass for all envs;
  PPO's policy forward);
* update: the gradient steps (DQN: online and target nets on a batch, backward, Adam; PPO: its
  epochs over the rollout);
* other: SB3's bookkeeping (replay buffer, callbacks, logging).

``--table`` prints the older fixed table instead (the paper's DQN, one env, by net, observation
and size), and then the evaluation speed of a model file (``pit`` against ``pit_batched``). Run
it alone on the machine; pin it for steadier figures::

    taskset -c 1 python benchmarks/bench_training.py --size 5                 # the default preset
    taskset -c 1 python benchmarks/bench_training.py --preset paper --net small --size 3
    taskset -c 1 python benchmarks/bench_training.py --algo maskable-ppo --size 3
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


def measure(config, warmup: int, steps: int) -> dict:
    """Train ``config`` for ``warmup`` steps, then time ``steps`` more: steps/s, updates/s and
    the shares of the wall time (env, act, update, other)."""
    from atlatl_marl.learn.train import build_model, make_training_env

    env = make_training_env(config, seed=0)
    model = build_model(config, env, "cpu")
    model.learn(warmup)
    timers = {k: Timer() for k in ("env", "act", "update")}
    env.step_wait = timers["env"].wrap(env.step_wait)  # the VecEnv's step: the games and the opponent
    if config.algo == "maskable-ppo":
        model.policy.forward = timers["act"].wrap(model.policy.forward)
    else:
        model.predict = timers["act"].wrap(model.predict)
    model.train = timers["update"].wrap(model.train)
    updates_before = int(getattr(model, "_n_updates", 0))
    started_at = model.num_timesteps
    t = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    wall = time.perf_counter() - t
    done = model.num_timesteps - started_at
    shares = {k: v.seconds / wall for k, v in timers.items()}
    shares["other"] = 1.0 - sum(shares.values())
    updates = int(getattr(model, "_n_updates", 0)) - updates_before
    return {"steps_per_s": done / wall, "updates_per_s": updates / wall, "steps": done, **shares}


def bench_config(net: str, obs: str, size: int, steps: int) -> dict:
    """The paper's DQN on one env (the fixed table)."""
    from atlatl_marl.learn.config import TrainConfig

    config = TrainConfig(out=tempfile.mkdtemp(prefix="bench-train-"), preset="paper", obs=obs, size=size, net=net,
                         steps=WARMUP + steps, learning_starts=LEARNING_STARTS, exploration_initial_eps=MEASURE_EPS,
                         exploration_final_eps=MEASURE_EPS, tensorboard=False, progress=False)
    return {"net": net, "obs": obs, "L": size, **measure(config, WARMUP, steps)}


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
    from atlatl_marl.learn.model_file import inference_state_dict, model_config
    from atlatl_marl.learn.train import build_model, make_training_env
    from atlatl_marl.learn.model_file import save_model
    from atlatl_marl.play.batched import pit_batched

    config = TrainConfig(out="unused", preset="paper", obs=obs, size=size, net=net, tensorboard=False)
    model = build_model(config, make_training_env(config, seed=0), "cpu")
    path = os.path.join(tempfile.mkdtemp(prefix="bench-eval-"), "model.pt")
    save_model(path, inference_state_dict(model), model_config(config, model))
    source = ScenarioSource(size=size)
    one = pit(f"dqn:{path}", "pass-agg", source, games, seed=0, progress=False)
    many = pit_batched(f"dqn:{path}", "pass-agg", source, games, seed=0, progress=False)
    assert (one.scores == many.scores).all()
    return {"net": net, "obs": obs, "L": size, "games": games,
            "pit_games_per_s": games / one.seconds, "batched_games_per_s": games / many.seconds}


def bench_any(args) -> int:
    """One configuration from ``atlatl train``'s options."""
    from dataclasses import replace

    from atlatl_marl.cli.options import config_kwargs
    from atlatl_marl.learn.config import TrainConfig
    from atlatl_marl.learn.dqn import MASKED_DQN

    config = TrainConfig(**{**config_kwargs(args, TrainConfig), "out": tempfile.mkdtemp(prefix="bench-train-"),
                            "tensorboard": False, "progress": False, "eval_every": 0, "checkpoint_every": 0})
    per_call = config.n_envs * (config.ppo_n_steps if config.algo == "maskable-ppo" else config.train_freq)
    warmup = max(args.warmup, 2 * per_call)
    # the updates of DQN are what is timed here: a preset's teacher is left out, masked DQN instead
    config = replace(config, algo=MASKED_DQN if config.has_teacher else config.algo, teacher="none", steps=warmup + args.measure, learning_starts=min(config.learning_starts, warmup // 2),
                     exploration_initial_eps=MEASURE_EPS, exploration_final_eps=MEASURE_EPS)
    r = measure(config, warmup, args.measure)
    where = f"L={config.size}" if config.scenario is None else config.scenario
    print(f"{config.algo} ({config.preset} preset), {config.net} net, {config.obs}, {where}, {config.n_envs} env(s) "
          f"({config.vec_env}), update every {config.train_freq} x {config.gradient_steps} gradient step(s), "
          f"batch {config.batch_size}, {config.threads} thread(s)")
    print(f"  {r['steps_per_s']:,.0f} steps/s, {r['updates_per_s']:,.1f} updates/s over {r['steps']:,} steps; "
          f"time: update {r['update']:.0%}, act {r['act']:.0%}, env {r['env']:.0%}, other {r['other']:.0%}")
    return 0


def main(argv=None) -> int:
    from atlatl_marl.cli.options import add_config_options
    from atlatl_marl.learn.config import TrainConfig

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_config_options(parser, TrainConfig)
    parser.add_argument("--measure", type=int, default=20_000, help="timed steps (one configuration)")
    parser.add_argument("--warmup", type=int, default=2_000, help="steps before the timing (one configuration)")
    parser.add_argument("--table", action="store_true", help="the fixed table of the paper's DQN instead")
    parser.add_argument("--steps-small", type=int, default=800, help="timed steps, small net")
    parser.add_argument("--steps-paper", type=int, default=200, help="timed steps, paper net")
    parser.add_argument("--sizes", type=int, nargs="+", default=[3, 12])
    parser.add_argument("--table-eval-games", type=int, default=500, help="games of the evaluation timing (--table)")
    parser.add_argument("--quick", action="store_true", help="one small configuration only")
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(args.threads)
    if not args.table:
        return bench_any(args)
    print(f"torch {torch.__version__}, {args.threads} thread(s), {os.cpu_count()} CPU(s)")
    nets = ["small"] if args.quick else ["small", "paper"]
    sizes = args.sizes[:1] if args.quick else args.sizes
    print("\nwrapper alone (random legal actions, Pass-Agg replies)")
    for size in sizes:
        for obs in ("local", "global"):
            print(f"  L={size:2d} {obs:6s}  {bench_env(obs, size, 2000):7.0f} steps/s")
    print("\nDQN training (steady state: train every 4 steps, batch 64, eps 0.1)")
    print(f"  {'net':5s} {'obs':6s} {'L':>2s}  {'steps/s':>8s}  {'env':>5s} {'act':>5s} {'update':>6s} {'other':>5s}")
    for net in nets:
        for size in sizes:
            for obs in ("local", "global"):
                steps = args.steps_small if net == "small" else args.steps_paper
                r = bench_config(net, obs, size, steps)
                print(f"  {net:5s} {obs:6s} {size:2d}  {r['steps_per_s']:8.1f}  {r['env']:5.0%} {r['act']:5.0%} "
                      f"{r['update']:6.0%} {r['other']:5.0%}", flush=True)
    print("\nevaluation of a model file against Pass-Agg (games/s)")
    for net in nets:
        for obs in ("local", "global"):
            r = bench_eval(net, obs, sizes[0], args.table_eval_games)
            print(f"  {net:5s} {obs:6s} L={r['L']}  pit {r['pit_games_per_s']:7.1f}   "
                  f"pit_batched {r['batched_games_per_s']:7.1f}  ({r['games']} games)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
