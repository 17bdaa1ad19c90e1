"""Time the observation functions, and the env's step rate with each observation.

Prints one line per figure: microseconds to build an observation of a state from a random
playout (best of several repeats, so other load on the machine inflates it least), and env
steps per second (random legal actions, including the env's own rules work; ``raw_env``, and
once the PettingZoo-wrapped ``env``). Run it pinned to one core, e.g.
``taskset -c 1 python benchmarks/bench_observations.py``.
"""

from __future__ import annotations

import argparse
import time
import timeit

import numpy as np

import atlatl_marl
from atlatl_marl import observations as obs
from atlatl_marl.engine.game import Game
from atlatl_marl.engine.scenario import generate

PLAYOUT_STATES = 50  # states sampled from random playouts, cycled through by the timings
REPEATS = 5


def playout_states(size: int, count: int, seed: int) -> list:
    """States met during random legal play on generated boards (each one not terminal)."""
    rng = np.random.default_rng(seed)
    states = []
    while len(states) < count:
        state = Game(generate(size, rng)).new_initial_state()
        while not state.is_terminal() and len(states) < count:
            if rng.random() < 0.2:
                states.append(state.clone())
            state.apply_action(int(rng.choice(state.legal_actions())))
    return states


def time_observation(fn, states, number: int) -> float:
    """Best-of-repeats microseconds per call, cycling through ``states``."""
    faction = [int(s.faction_on_move) for s in states]
    k = len(states)

    def run():
        for i in range(number):
            fn(states[i % k], faction[i % k])

    run()  # warm the caches (static planes, local frames)
    return min(timeit.repeat(run, number=1, repeat=REPEATS)) / number * 1e6


def env_steps_per_second(size: int, observation, steps: int, seed: int, wrapped: bool = False, **kw) -> float:
    env = (atlatl_marl.env if wrapped else atlatl_marl.raw_env)(size=size, observation=observation, **kw)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    best = 0.0
    for _ in range(REPEATS):
        done = 0
        start = time.perf_counter()
        while done < steps:
            o, _, term, trunc, _ = env.last()
            if term or trunc:
                env.reset()
                continue
            legal = np.flatnonzero(o["action_mask"])
            env.step(int(legal[rng.integers(legal.size)]))
            done += 1
        best = max(best, steps / (time.perf_counter() - start))
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[5, 12])
    parser.add_argument("--calls", type=int, default=2000, help="calls per timing repeat")
    parser.add_argument("--steps", type=int, default=3000, help="env steps per repeat")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    zeros = np.zeros(obs.LOCAL_SHAPE, dtype=np.float32)
    constant_fn, constant_shape = obs.local_observer(constant_channels="constant")
    for size in args.sizes:
        states = playout_states(size, PLAYOUT_STATES, args.seed)
        for name, fn in (("hex_planes", obs.hex_planes), ("global", obs.global_observation),
                         ("local", obs.local_observation)):
            print(f"L={size:2d}  {name:10s} {time_observation(fn, states, args.calls):7.1f} us/observation")
        planes = [obs.hex_planes(s, s.faction_on_move) for s in states]
        centres = [int(s.unit_hex[s.unit_on_move]) for s in states]
        fold = min(timeit.repeat(
            lambda: [obs.localize(p, size, size, c) for p, c in zip(planes, centres)],
            number=max(1, args.calls // len(states)), repeat=REPEATS))
        fold_us = fold / (max(1, args.calls // len(states)) * len(states)) * 1e6
        print(f"L={size:2d}  {'localize':10s} {fold_us:7.1f} us/observation (the fold alone, planes given)")
        for label, observation, kw in (
                ("no observation", lambda s, f: zeros, {"observation_shape": obs.LOCAL_SHAPE}),
                ("global", "global", {}),
                ("local", "local", {}),
                ("local constant", constant_fn, {"observation_shape": constant_shape})):
            rate = env_steps_per_second(size, observation, args.steps, args.seed, **kw)
            print(f"L={size:2d}  raw env, {label:15s} {rate:8.0f} steps/s")
        rate = env_steps_per_second(size, "local", args.steps, args.seed, wrapped=True)
        print(f"L={size:2d}  wrapped env (atlatl_marl.env), local {rate:8.0f} steps/s")


if __name__ == "__main__":
    main()
