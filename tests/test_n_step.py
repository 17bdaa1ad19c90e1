"""n-step returns (``--n-step``): masked DQN's replay buffer windows, table-driven and against
SB3's own ``NStepReplayBuffer``; the option through training and its refusals."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from stable_baselines3.common.buffers import NStepReplayBuffer

from atlatl_marl.errors import UsageError
from atlatl_marl.learn.config import TrainConfig
from atlatl_marl.learn.masked_dqn import MaskedReplayBuffer

OBS_SPACE = gym.spaces.Box(-1e9, 1e9, (1,), np.float32)
ACTIONS = gym.spaces.Discrete(3)

#: One game's steps in a buffer of one env: "" plays on, "t" ends the game, "x" truncates it.
#: Step t's reward is 2 ** t, and with gamma 0.5 every step of a window adds 2 ** start to its
#: return, so a window of k steps from ``start`` returns k * 2 ** start.
ENDS = ["", "", "t", "", "x", ""]
GAMMA = 0.5


def mask_of(step: int) -> list[bool]:
    return [True, step % 2 == 0, step % 3 == 0]


def filled_buffer(n_steps: int) -> MaskedReplayBuffer:
    buffer = MaskedReplayBuffer(16, OBS_SPACE, ACTIONS, "cpu", 1, n_steps=n_steps, gamma=GAMMA)
    for step, end in enumerate(ENDS):
        buffer.add(np.array([[step]], np.float32), np.array([[100 + step]], np.float32), np.array([[0]]),
                   np.array([2.0 ** step], np.float32), np.array([end != ""]),
                   [{"TimeLimit.truncated": end == "x", "action_mask": np.array(mask_of(step))}])
    return buffer


@pytest.mark.parametrize("n_steps, start, taken, terminal", [
    (3, 0, 3, True),    # three steps, the third ends the game
    (3, 1, 2, True),    # cut at the game's end
    (3, 2, 1, True),    # the last step of a game
    (3, 3, 2, False),   # cut at a truncation: the target still bootstraps
    (3, 4, 1, False),
    (3, 5, 1, False),   # the newest step: what follows it is not yet stored
    (5, 3, 2, False),
    (1, 0, 1, False),   # the one-step target
    (1, 2, 1, True),
    (2, 0, 2, False),
])
def test_a_window_stops_at_the_games_end_and_at_the_newest_step(n_steps, start, taken, terminal):
    samples = filled_buffer(n_steps)._get_samples(np.array([start]))
    last = start + taken - 1
    assert float(samples.rewards) == taken * 2.0 ** start
    assert float(samples.discounts) == GAMMA ** taken
    assert float(samples.dones) == float(terminal)
    assert float(samples.observations) == start
    assert float(samples.next_observations) == 100 + last
    assert samples.next_action_masks.tolist() == [mask_of(last)]


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_steps=st.integers(1, 6), n_envs=st.integers(1, 3),
       size=st.integers(4, 30))
def test_masked_windows_are_sb3s_n_step_transitions(seed, n_steps, n_envs, size):
    """Filled alike (wrapping round included) and sampled with the same draws, the masked buffer
    gives SB3's NStepReplayBuffer's transitions, and the mask stored where each window ends."""
    rng = np.random.default_rng(seed)
    ours = MaskedReplayBuffer(size, OBS_SPACE, ACTIONS, "cpu", n_envs, n_steps=n_steps, gamma=0.9)
    sb3 = NStepReplayBuffer(size, OBS_SPACE, ACTIONS, "cpu", n_envs, n_steps=n_steps, gamma=0.9)
    masks_by_next_obs = {}
    for _ in range(int(rng.integers(1, 3 * size))):
        obs, next_obs = rng.random((n_envs, 1)).astype(np.float32), rng.random((n_envs, 1)).astype(np.float32)
        done = rng.random(n_envs) < 0.2
        masks = rng.random((n_envs, 3)) < 0.5
        infos = [{"TimeLimit.truncated": bool(done[i] and rng.random() < 0.3), "action_mask": masks[i]}
                 for i in range(n_envs)]
        masks_by_next_obs.update({float(next_obs[i, 0]): masks[i].tolist() for i in range(n_envs)})
        args = (obs, next_obs, rng.integers(0, 3, (n_envs, 1)), rng.random(n_envs).astype(np.float32), done, infos)
        ours.add(*args)
        sb3.add(*args)
    draw = int(rng.integers(2**31))
    np.random.seed(draw)
    expected = sb3.sample(16)
    np.random.seed(draw)
    got = ours.sample(16)
    for field in ("observations", "actions", "next_observations", "dones", "rewards", "discounts"):
        np.testing.assert_allclose(getattr(got, field).numpy(), getattr(expected, field).numpy(), rtol=1e-6,
                                   err_msg=field)
    assert got.next_action_masks.tolist() == [masks_by_next_obs[float(v)] for v in got.next_observations[:, 0]]


def test_masked_dqn_hands_its_own_gamma_and_n_steps_to_its_buffer():
    """Built directly, without replay-buffer settings, masked DQN's buffer discounts with the
    algorithm's gamma, and n_steps reaches it without SB3's warning that a custom buffer ignores it."""
    import warnings

    from atlatl_marl.envs.single_agent import SingleAgentEnv
    from atlatl_marl.learn.masked_dqn import MaskedDQN

    env = SingleAgentEnv(size=3)
    for n_steps in (1, 4):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            model = MaskedDQN("MlpPolicy", env, gamma=0.8, n_steps=n_steps, buffer_size=100, device="cpu")
        assert (model.n_steps, model.replay_buffer.n_steps, model.replay_buffer.gamma) == (n_steps, n_steps, 0.8)


@pytest.mark.slow
def test_n_step_reaches_both_dqns_buffers_and_the_run_files(tmp_path):
    from stable_baselines3.common.buffers import NStepReplayBuffer as SB3NStep

    from atlatl_marl.learn.train import build_model, make_training_env, train

    for algo in ("masked-dqn", "dqn"):
        config = TrainConfig(preset="lockstep", out=str(tmp_path / algo), obs="local", size=3, n_envs=4, steps=400, learning_starts=50,
                             algo=algo, n_step=3, eval_every=0, eval_games=0, checkpoint_every=0, progress=False,
                             tensorboard=False, threads=1)
        model = build_model(config, make_training_env(config, seed=0), "cpu")
        assert model.n_steps == model.replay_buffer.n_steps == 3 and model.replay_buffer.gamma == config.gamma
        assert isinstance(model.replay_buffer, MaskedReplayBuffer if algo == "masked-dqn" else SB3NStep)
        meta = train(config).metadata
        assert meta["hyperparameters"]["n_step"] == 3 and meta["gradient_updates"] > 0
    with pytest.raises(UsageError, match="n_step sets"):
        TrainConfig(out="unused", algo="maskable-ppo", n_step=3)
    with pytest.raises(UsageError):
        TrainConfig(out="unused", n_step=0)
