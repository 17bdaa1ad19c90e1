"""One DQN gradient update in float32 and under bfloat16 autocast, by network and batch size.

The update is what bounds training on a CPU (see bench_training.py), so a faster update is more
learning per minute, if it is as good. This times the update alone: the target network's max
over a batch of next observations, the online network's chosen Q-values, the Huber loss,
backward and Adam, on random local observations (18 x 7 x 7). Under autocast the matrix products
run in bfloat16 (oneDNN uses AMX or AVX-512 BF16 where the CPU has them); the loss and the
optimizer stay in float32. Whether bfloat16's 8-bit mantissa keeps the Q-values' ranking is not
measured here: that takes training runs at equal wall time. Run it alone on the machine::

    taskset -c 1 python benchmarks/bench_update_precision.py
"""

from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402

from atlatl_marl.engine.rules import NUM_ACTIONS_RING1 as ACTIONS  # noqa: E402
from atlatl_marl.learn.config import TrainConfig  # noqa: E402
from atlatl_marl.settings import field_default  # noqa: E402
from atlatl_marl.learn.nets import ActionValueNet  # noqa: E402
from atlatl_marl.observations import LOCAL_SHAPE  # noqa: E402

GAMMA = field_default(TrainConfig, "gamma")


def time_update(net: str, batch: int, bf16: bool, repeats: int) -> float:
    """Seconds per update (after a warm-up)."""
    space = gym.spaces.Box(0.0, 1.0, LOCAL_SHAPE, np.float32)
    online, target = ActionValueNet(space, net, ACTIONS), ActionValueNet(space, net, ACTIONS)
    optimizer = torch.optim.Adam(online.parameters(), lr=2e-4)
    generator = torch.Generator().manual_seed(0)
    obs, next_obs = (torch.rand(batch, *LOCAL_SHAPE, generator=generator) for _ in range(2))
    actions = torch.randint(0, ACTIONS, (batch, 1), generator=generator)
    rewards = torch.rand(batch, generator=generator)

    def update():
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            with torch.no_grad():
                next_q = target(next_obs).max(dim=1).values.float()
            chosen = online(obs).gather(1, actions).squeeze(1).float()
        loss = F.smooth_l1_loss(chosen, rewards + GAMMA * next_q)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    for _ in range(max(3, repeats // 5)):
        update()
    started = time.perf_counter()
    for _ in range(repeats):
        update()
    return (time.perf_counter() - started) / repeats


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--nets", nargs="+", default=["small", "paper"], choices=("small", "paper"))
    parser.add_argument("--batches", nargs="+", type=int, default=[64, 256])
    parser.add_argument("--repeats", type=int, default=100, help="timed updates of the small net (the paper's: a fifth)")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(f"one DQN update, {args.threads} thread(s); torch {torch.__version__}")
    print("| network | batch | float32 | bfloat16 autocast | speed-up |")
    print("|---|---:|---:|---:|---:|")
    for net in args.nets:
        repeats = args.repeats if net == "small" else max(5, args.repeats // 5)
        for batch in args.batches:
            full = time_update(net, batch, False, repeats)
            half = time_update(net, batch, True, repeats)
            print(f"| {net} | {batch} | {full * 1e3:.1f} ms | {half * 1e3:.1f} ms | {full / half:.2f}x |", flush=True)


if __name__ == "__main__":
    main()
