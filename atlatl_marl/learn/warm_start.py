"""Warm start: fit a DQN's Q-network to Pass-Agg's own decisions before it learns by itself.

The simulator is exact and fast, so demonstrations cost next to nothing: the learner's env is
played with Pass-Agg deciding for the learner's units (:func:`collect_demonstrations`), and the
Q-network is trained to rank each demonstrated action first among the legal ones (cross-entropy
over the masked Q-values, :func:`imitate`). The target network starts as a copy. DQN then trains
as usual from there; whether this start is worth its minute is measured in docs/learning.md.
"""

from __future__ import annotations

import numpy as np

from atlatl_marl.errors import UsageError
from atlatl_marl.learn.config import TrainConfig

#: The teacher whose decisions are imitated.
TEACHER = "pass-agg"
#: Demonstrations in one supervised minibatch.
IMITATION_BATCH = 256
IMITATION_LEARNING_RATE = 1e-3


def collect_demonstrations(config: TrainConfig, count: int, seed: int):
    """``count`` of the teacher's decisions for the learner's units, in the learner's env:
    ``(observations, actions, masks)``."""
    from atlatl_marl.envs.single_agent import SingleAgentEnv
    from policies import make_policy

    if config.frame_stack != 1:
        raise UsageError("--demonstrations needs --frame-stack 1")
    env = SingleAgentEnv(size=None if config.scenario else config.size, scenario=config.scenario,
                         learner=config.learner, opponent=config.opponent, observation=config.obs,
                         reward=config.reward, interface=config.interface)
    teacher = make_policy(TEACHER, seed=seed)
    observations = np.empty((count,) + env.observation_space.shape, dtype=np.float32)
    actions = np.empty(count, dtype=np.int64)
    masks = np.empty((count, env.action_space.n), dtype=bool)
    obs, info = env.reset(seed=seed)
    teacher.reset(seed)
    games = 0
    for k in range(count):
        observations[k], masks[k] = obs, info["action_mask"]
        actions[k] = teacher.act(env.game_state)
        obs, _, terminated, truncated, info = env.step(int(actions[k]))
        if terminated or truncated:
            games += 1
            obs, info = env.reset(seed=seed + games)
            teacher.reset(seed + games)
    return observations, actions, masks


def imitate(model, observations, actions, masks, updates: int, seed: int) -> float:
    """Train ``model``'s Q-network for ``updates`` minibatches to put the demonstrated action
    first; copy it into the target network. Returns the share of demonstrations whose action is
    then the greedy one."""
    import torch

    q_net = model.policy.q_net
    optimizer = torch.optim.Adam(q_net.parameters(), lr=IMITATION_LEARNING_RATE)
    rng = np.random.default_rng(seed)
    device = model.device
    obs_all = torch.as_tensor(observations, device=device)
    act_all = torch.as_tensor(actions, device=device)
    mask_all = torch.as_tensor(masks, device=device)
    q_net.train()
    for _ in range(int(updates)):
        index = torch.as_tensor(rng.integers(0, len(actions), size=IMITATION_BATCH), device=device)
        q = q_net(obs_all[index]).masked_fill(~mask_all[index], -1e9)
        loss = torch.nn.functional.cross_entropy(q, act_all[index])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    model.policy.q_net_target.load_state_dict(q_net.state_dict())
    with torch.no_grad():
        agree = 0
        for start in range(0, len(actions), 4096):
            q = q_net(obs_all[start:start + 4096]).masked_fill(~mask_all[start:start + 4096], -1e9)
            agree += int((q.argmax(dim=1) == act_all[start:start + 4096]).sum())
    return agree / len(actions)


__all__ = ["TEACHER", "collect_demonstrations", "imitate"]
