"""Warm start: fit a DQN's Q-network to Pass-Agg's own decisions before it learns by itself.

The simulator is exact and fast, so demonstrations cost next to nothing: the learner's env is
played with Pass-Agg deciding for the learner's units (:func:`collect_demonstrations`), and the
Q-network is fitted to them (:func:`imitate`) in one of two ways:

* ``ranking``: rank each demonstrated action first among the legal ones (cross-entropy over the
  masked Q-values). The Q-values come out as logits, on no particular scale, so the first TD
  updates must rescale them, and the ranking can be lost on the way.
* ``returns``: fit the demonstrated action's Q-value to the discounted return that followed it
  in the teacher's game (the teacher's own action values, on the training reward's scale), and
  keep every other legal action at least a margin below it (DQfD's large-margin loss, Hester et
  al. 2018). The TD targets then start consistent with the values they bootstrap from.

The target network starts as a copy. DQN then trains as usual from there; whether each start is
worth its minute is measured in docs/learning.md.
"""

from __future__ import annotations

import numpy as np

from atlatl_marl.settings import SettingError
from atlatl_marl.split import split_evenly

#: How a warm start fits the Q-network to the demonstrations (see the module's docstring).
IMITATION_TARGETS = ("ranking", "returns")
#: The teacher whose decisions are imitated.
TEACHER = "pass-agg"
#: Demonstrations in one supervised minibatch.
IMITATION_BATCH = 256
IMITATION_LEARNING_RATE = 1e-3
#: The ``returns`` fit's margin, as a share of the spread (standard deviation) of the
#: demonstrations' returns, so that it follows the reward's scale.
MARGIN_SHARE = 0.1
#: The margin loss's weight beside the regression: the returns are noisy (their spread is as large
#: as their mean), so at weight 1 the regression drowns the ranking (56% agreement after 500
#: minibatches at L = 5 against 93% for ``ranking``); at 30 it is 97% after 2,000.
MARGIN_WEIGHT = 30.0
#: With mixed sizes, size i's demonstration games are seeded this far times i from the first's.
SIZE_SEED_STRIDE = 7919


def collect_demonstrations(config, count: int, seed: int):
    """:func:`collect_game_demonstrations` on the run's board, or split evenly among its mixed
    sizes (concatenated, in size order)."""
    if not config.sizes:
        return collect_game_demonstrations(config, config.size, count, seed)
    counts = split_evenly(count, len(config.sizes))
    parts = [collect_game_demonstrations(config, size, n, seed + SIZE_SEED_STRIDE * i)
             for i, (size, n) in enumerate(zip(config.sizes, counts)) if n]
    return tuple(np.concatenate(arrays) for arrays in zip(*parts))


def collect_game_demonstrations(config, size: int | None, count: int, seed: int):
    """``count`` of the teacher's decisions for the learner's units, in the learner's env:
    ``(observations, actions, masks, returns)``, where ``returns[k]`` is the discounted
    (``config.gamma``) sum of the learner's rewards from decision ``k`` to its game's end (the
    last game is played out for it)."""
    from atlatl_marl.envs.single_agent import SingleAgentEnv
    from policies import make_policy

    if config.frame_stack != 1:
        raise SettingError(lambda n: f"{n('demonstrations')} needs {n('frame_stack', 1)}")
    env = SingleAgentEnv(size=None if config.scenario else size, scenario=config.scenario,
                         learner=config.learner, opponent=config.opponent, observation=config.obs,
                         reward=config.reward, interface=config.interface)
    teacher = make_policy(TEACHER, seed=seed)
    observations = np.empty((count,) + env.observation_space.shape, dtype=np.float32)
    actions = np.empty(count, dtype=np.int64)
    masks = np.empty((count, env.action_space.n), dtype=bool)
    rewards, game_ends = [], []
    obs, info = env.reset(seed=seed)
    teacher.reset(seed)
    games = 0
    while len(rewards) < count or not game_ends or game_ends[-1] != len(rewards):
        k = len(rewards)
        action = teacher.act(env.game_state)
        if k < count:
            observations[k], masks[k], actions[k] = obs, info["action_mask"], action
        obs, reward, terminated, truncated, info = env.step(int(action))
        rewards.append(float(reward))
        if terminated or truncated:
            game_ends.append(len(rewards))
            games += 1
            obs, info = env.reset(seed=seed + games)
            teacher.reset(seed + games)
    return observations, actions, masks, discounted_returns(rewards, game_ends, config.gamma)[:count]


def discounted_returns(rewards, game_ends, gamma: float) -> np.ndarray:
    """Each step's discounted return to the end of its game (``game_ends``: one past each
    game's last step, increasing, the last one ``len(rewards)``)."""
    out = np.empty(len(rewards), dtype=np.float32)
    start = 0
    for end in game_ends:
        following = 0.0
        for k in range(end - 1, start - 1, -1):
            following = rewards[k] + gamma * following
            out[k] = following
        start = end
    return out


def imitate(model, observations, actions, masks, returns, updates: int, seed: int,
            target: str = "ranking") -> float:
    """Train ``model``'s Q-network for ``updates`` minibatches to put the demonstrated action
    first (``target``: how, see the module's docstring); copy it into the target network.
    Returns the share of demonstrations whose action is then the greedy one."""
    import torch

    q_net = model.policy.q_net
    optimizer = torch.optim.Adam(q_net.parameters(), lr=IMITATION_LEARNING_RATE)
    rng = np.random.default_rng(seed)
    device = model.device
    obs_all = torch.as_tensor(observations, device=device)
    act_all = torch.as_tensor(actions, device=device)
    mask_all = torch.as_tensor(masks, device=device)
    if target not in IMITATION_TARGETS:
        raise ValueError(f"target must be one of {', '.join(IMITATION_TARGETS)}, got {target!r}")
    return_all = torch.as_tensor(returns, dtype=torch.float32, device=device)
    spread = returns_spread(returns)
    q_net.train()
    for _ in range(int(updates)):
        index = torch.as_tensor(rng.integers(0, len(actions), size=IMITATION_BATCH), device=device)
        if target == "ranking":
            q = q_net(obs_all[index]).masked_fill(~mask_all[index], -1e9)
            loss = torch.nn.functional.cross_entropy(q, act_all[index])
        else:
            loss = _returns_loss(q_net(obs_all[index]), act_all[index], mask_all[index], return_all[index], spread)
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


def _returns_loss(q, actions, masks, returns, spread: float):
    """The demonstrated action's Q-value regressed on its return, plus DQfD's large-margin
    loss over the legal actions; both in units of the returns' spread."""
    import torch

    from atlatl_marl.learn.masked_dqn import large_margin_loss

    chosen = q.gather(1, actions.reshape(-1, 1)).squeeze(1)
    regression = torch.nn.functional.mse_loss(chosen / spread, returns / spread)
    return regression + MARGIN_WEIGHT * large_margin_loss(q, actions, masks, MARGIN_SHARE * spread) / spread


def returns_spread(returns) -> float:
    """The standard deviation of the demonstrations' returns (kept above zero): the ``returns``
    fit's unit."""
    return max(float(np.std(np.asarray(returns))), 1e-6)


def margin(returns) -> float:
    """The large-margin loss's margin for these demonstrations' returns (see MARGIN_SHARE)."""
    return MARGIN_SHARE * returns_spread(returns)


__all__ = ["IMITATION_TARGETS", "TEACHER", "collect_demonstrations", "discounted_returns", "imitate", "margin", "returns_spread"]
