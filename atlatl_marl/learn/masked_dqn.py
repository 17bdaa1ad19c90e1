"""DQN with action masking (an option beyond the paper) as a Stable-Baselines3 ``DQN`` subclass.

Stock SB3 DQN explores with ``action_space.sample()`` and acts by ``argmax`` over every action
(SB3 issue 1352). Masking done right covers all three places an action is chosen
(tianshou issues 222 and 309):

* the greedy choice: illegal Q-values are pushed to ``-inf`` before the ``argmax``;
* exploration, the random warm-up before ``learning_starts`` included: uniform over legal actions;
* the TD target: the max over next actions runs over the next state's legal actions, so the
  replay buffer stores the next state's mask (:class:`MaskedReplayBuffer`).

The env must provide ``action_masks()`` (the wrapper's :meth:`~atlatl_marl.envs.single_agent.SingleAgentEnv.action_masks`)
and put the mask of the observation it returns into ``info["action_mask"]``; the wrapper does
both. A mask is never empty: skip (action 0) is always legal, and a finished game reports skip.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from stable_baselines3 import DQN
from stable_baselines3.common.buffers import ReplayBuffer

MASK_INFO_KEY = "action_mask"


class MaskedReplayBufferSamples(NamedTuple):
    observations: torch.Tensor
    actions: torch.Tensor
    next_observations: torch.Tensor
    dones: torch.Tensor
    rewards: torch.Tensor
    next_action_masks: torch.Tensor
    #: what the target's value is discounted by: gamma, or gamma ** k for a k-step return
    discounts: torch.Tensor


class MaskedReplayBuffer(ReplayBuffer):
    """A replay buffer that also keeps each transition's next-state action mask.

    With ``n_steps > 1`` a sample is an n-step transition (as SB3's ``NStepReplayBuffer``):
    the discounted sum of up to ``n_steps`` rewards of one game, the observation and mask where
    they end, and ``gamma ** k`` for the ``k`` steps taken. A window ends early at a game's end
    (terminal or truncated) and at the newest stored step, past which the rows are older games.
    """

    def __init__(self, buffer_size, observation_space, action_space, device="auto", n_envs=1,
                 optimize_memory_usage=False, handle_timeout_termination=True, n_steps: int = 1,
                 gamma: float = 0.99):
        super().__init__(buffer_size, observation_space, action_space, device, n_envs,
                         optimize_memory_usage, handle_timeout_termination)
        if optimize_memory_usage:
            raise ValueError("MaskedReplayBuffer keeps next observations: optimize_memory_usage is not supported")
        if int(n_steps) < 1:
            raise ValueError(f"n_steps must be at least 1, got {n_steps}")
        self.n_steps, self.gamma = int(n_steps), float(gamma)
        self.next_action_masks = np.ones((self.buffer_size, self.n_envs, int(action_space.n)), dtype=bool)

    def add(self, obs, next_obs, action, reward, done, infos: list[dict[str, Any]]) -> None:
        pos = self.pos
        for env_index, info in enumerate(infos):
            mask = info.get(MASK_INFO_KEY)
            if mask is None:
                raise KeyError(f"masked DQN needs info[{MASK_INFO_KEY!r}] from every step")
            self.next_action_masks[pos, env_index] = np.asarray(mask, dtype=bool)
        super().add(obs, next_obs, action, reward, done, infos)

    def _window(self, batch_inds: np.ndarray, env_indices: np.ndarray, env):
        """Each sample's n-step window: its last row, its discounted reward sum and its length."""
        rows = (batch_inds[:, None] + np.arange(self.n_steps)) % self.buffer_size  # (batch, n)
        envs = env_indices[:, None]
        newest = (self.pos - 1) % self.buffer_size
        ends = (self.dones[rows, envs] > 0) | (self.timeouts[rows, envs] > 0) | (rows == newest)
        ends[:, -1] = True
        last = ends.argmax(axis=1)  # the first row that ends the window
        taken = np.arange(self.n_steps) <= last[:, None]
        powers = self.gamma ** np.arange(self.n_steps, dtype=np.float64)
        rewards = self._normalize_reward(self.rewards[rows, envs], env)
        returns = (rewards * powers * taken).sum(axis=1)
        return rows[np.arange(len(rows)), last], returns, last + 1

    def _get_samples(self, batch_inds, env=None) -> MaskedReplayBufferSamples:
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        last, rewards, taken = self._window(np.asarray(batch_inds), env_indices, env)  # n = 1: the row itself
        discounts = self.gamma ** taken
        dones = self.dones[last, env_indices] * (1 - self.timeouts[last, env_indices])
        data = (
            self._normalize_obs(self.observations[batch_inds, env_indices, :], env),
            self.actions[batch_inds, env_indices, :],
            self._normalize_obs(self.next_observations[last, env_indices, :], env),
            dones.reshape(-1, 1),
            np.asarray(rewards, dtype=np.float32).reshape(-1, 1),
        )
        tensors = tuple(map(self.to_torch, data))
        masks = torch.as_tensor(self.next_action_masks[last, env_indices], device=self.device)
        discounts = self.to_torch(np.asarray(discounts, dtype=np.float32).reshape(-1, 1))
        return MaskedReplayBufferSamples(*tensors, masks, discounts)


def large_margin_loss(q_values: torch.Tensor, actions: torch.Tensor, masks: torch.Tensor, margin: float) -> torch.Tensor:
    """DQfD's supervised loss (Hester et al. 2018): how far the best legal action, with ``margin``
    added to every action but the demonstrated one, is above the demonstrated action's value;
    zero once that action leads every other legal one by ``margin``."""
    chosen = q_values.gather(1, actions.reshape(-1, 1)).squeeze(1)
    margins = torch.full_like(q_values, float(margin))
    margins.scatter_(1, actions.reshape(-1, 1), 0.0)
    best = (q_values + margins).masked_fill(~masks, -torch.inf).max(dim=1).values
    return (best - chosen).mean()


def kept_weight(weight: float, decay_steps: int, steps: int) -> float:
    """The kept demonstration loss's weight after ``steps`` env steps: ``weight`` throughout
    when ``decay_steps`` is 0 (DQfD), else falling linearly from ``weight`` to zero at
    ``decay_steps``."""
    if not decay_steps:
        return weight
    return weight * max(0.0, 1.0 - steps / decay_steps)


class KeptDemonstrations(NamedTuple):
    """Demonstrations whose margin loss stays in masked DQN's updates (see ``keep_demonstrations``)."""

    observations: torch.Tensor
    actions: torch.Tensor
    masks: torch.Tensor
    weight: float
    margin: float
    batch_size: int
    decay_steps: int


def masked_argmax(q_values: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
    """``argmax`` over legal actions only (``masks`` bool, same shape as ``q_values``)."""
    return q_values.masked_fill(~masks, -torch.inf).argmax(dim=1)


def sample_legal(masks: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One uniformly random legal action per row of ``masks``."""
    out = np.empty(len(masks), dtype=np.int64)
    for i, row in enumerate(masks):
        legal = np.flatnonzero(row)
        out[i] = legal[rng.integers(len(legal))]
    return out


class MaskedDQN(DQN):
    """SB3 ``DQN`` that masks the greedy choice, exploration and the target's max."""

    def __init__(self, policy, env, *args, replay_buffer_class=None, **kwargs):
        super().__init__(policy, env, *args, replay_buffer_class=replay_buffer_class or MaskedReplayBuffer,
                         **kwargs)
        self._mask_rng = np.random.default_rng(kwargs.get("seed"))
        self._demonstrations: KeptDemonstrations | None = None

    def _setup_model(self) -> None:
        """SB3's setup, with ``n_steps`` and ``gamma`` handed to the masked buffer, which takes
        the n-step window itself (SB3 sets up n-step returns for its own buffer only, and warns
        that a custom one ignores ``n_steps``)."""
        self.replay_buffer_kwargs = {**self.replay_buffer_kwargs, "n_steps": self.n_steps, "gamma": self.gamma}
        n_steps, self.n_steps = self.n_steps, 1
        super()._setup_model()
        self.n_steps = n_steps

    def keep_demonstrations(self, observations, actions, masks, weight: float, margin: float,
                            batch_size: int, decay_steps: int = 0) -> None:
        """Add ``weight`` times :func:`large_margin_loss` on ``batch_size`` of these
        demonstrations to every gradient step (DQfD's supervised term, kept through training so
        that TD's first, noisy updates cannot undo the warm start).

        With ``decay_steps`` the weight falls linearly to zero over that many env steps
        (:func:`kept_weight`): the learner starts held near its teacher and is later left to TD
        alone; once the weight is zero the demonstration batch is no longer drawn."""
        as_tensor = lambda a: torch.as_tensor(a, device=self.device)  # noqa: E731
        self._demonstrations = KeptDemonstrations(as_tensor(observations), as_tensor(actions).long(),
                                                  as_tensor(masks).bool(), float(weight), float(margin),
                                                  int(batch_size), int(decay_steps))

    def _kept_weight(self) -> float:
        kept = self._demonstrations
        return 0.0 if kept is None else kept_weight(kept.weight, kept.decay_steps, self.num_timesteps)

    def _env_masks(self) -> np.ndarray:
        return np.stack([np.asarray(m, dtype=bool) for m in self.env.env_method("action_masks")])

    def _sample_action(self, learning_starts, action_noise=None, n_envs=1):
        masks = self._env_masks()
        if self.num_timesteps < learning_starts:
            action = sample_legal(masks, self._mask_rng)
        else:
            action, _ = self.predict(self._last_obs, deterministic=False, action_masks=masks)
        return action, action

    def predict(self, observation, state=None, episode_start=None, deterministic=False,
                action_masks: np.ndarray | None = None):
        """Epsilon-greedy (or greedy when ``deterministic``) over legal actions.

        Without ``action_masks`` this is stock DQN's ``predict``.
        """
        if action_masks is None:
            return super().predict(observation, state, episode_start, deterministic)
        masks = np.asarray(action_masks, dtype=bool).reshape(-1, self.action_space.n)
        if not deterministic and self._mask_rng.random() < self.exploration_rate:
            return sample_legal(masks, self._mask_rng), state
        self.policy.set_training_mode(False)
        obs_tensor, _ = self.policy.obs_to_tensor(observation)
        with torch.no_grad():
            q_values = self.q_net(obs_tensor)
            actions = masked_argmax(q_values, torch.as_tensor(masks, device=q_values.device))
        return actions.cpu().numpy(), state

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """DQN's update with the target's max taken over the next state's legal actions."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        losses = []
        for _ in range(gradient_steps):
            batch = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            with torch.no_grad():
                next_q = self.q_net_target(batch.next_observations)
                next_q = next_q.masked_fill(~batch.next_action_masks, -torch.inf).max(dim=1).values
                # a done transition's target ignores next_q (its mask may be skip-only)
                next_q = torch.where(batch.dones.reshape(-1) > 0, torch.zeros_like(next_q), next_q)
                target = batch.rewards + (1 - batch.dones) * batch.discounts * next_q.reshape(-1, 1)
            observations = batch.observations
            weight = self._kept_weight()
            if weight > 0:  # a demonstration batch in the same forward pass
                kept = self._demonstrations
                pick = torch.as_tensor(self._mask_rng.integers(0, len(kept.actions), size=kept.batch_size),
                                       device=self.device)
                observations = torch.cat([observations, kept.observations[pick]])
            q_values = self.q_net(observations)
            current = torch.gather(q_values[:len(target)], dim=1, index=batch.actions.long())
            loss = F.smooth_l1_loss(current, target)
            if weight > 0:
                loss = loss + weight * large_margin_loss(q_values[len(target):], kept.actions[pick], kept.masks[pick],
                                                         kept.margin)
            losses.append(loss.item())
            self.policy.optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", float(np.mean(losses)))
