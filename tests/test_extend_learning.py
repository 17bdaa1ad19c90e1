"""Where a new algorithm and a new observation go, as docs/architecture.md shows them: a toy one of
each, registered from here with no edit to the library, then trained and observed by the same
lockstep env, training config, command line and model files as the built-in ones."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from atlatl_marl import observations
from atlatl_marl.learn.algorithms import Algorithm, ReturnSettings, register_algorithm, unregister_algorithm

# --- a toy observation: the unit on move, the strengths and the legal targets of the global view

TOY_CHANNELS = [observations.CH_ON_MOVE, observations.CH_LEGAL, observations.CH_OWN_STRENGTH,
                observations.CH_ENEMY_STRENGTH]


def toy_observation(state, faction):
    return observations.global_observation(state, faction)[TOY_CHANNELS]


def toy_shape(game):
    return (len(TOY_CHANNELS), *observations.global_shape(game)[1:])


def toy_bounds(game, score_limit, strength_limit):
    low, high = observations.global_bounds(game, score_limit, strength_limit)
    return low[TOY_CHANNELS], high[TOY_CHANNELS]


# --- a toy algorithm: regress each played action's value onto the reward that followed it --------

def toy_build(config, env, device, tensorboard=None):
    """A masked DQN's network, as the model to train (the model file exports its Q-network)."""
    from atlatl_marl.learn.dqn import build

    return build(config, env, device, tensorboard, masked=True)


def toy_run(run) -> dict:
    """Random legal play for ``config.steps`` steps; each minibatch fits Q(s, a) to the reward."""
    import torch

    config, model, env = run.config, run.model, run.env
    optimizer = torch.optim.Adam(model.q_net.parameters(), lr=config.learning_rate)
    rng = np.random.default_rng(config.seed)
    obs = env.reset()
    updates = 0
    while model.num_timesteps < config.steps:
        masks = np.stack(env.env_method("action_masks"))
        actions = np.array([rng.choice(np.flatnonzero(mask)) for mask in masks])
        next_obs, rewards, _, _ = env.step(actions)
        q = model.q_net(torch.as_tensor(obs, device=model.device))
        chosen = q.gather(1, torch.as_tensor(actions, device=model.device).reshape(-1, 1)).squeeze(1)
        loss = torch.nn.functional.mse_loss(chosen, torch.as_tensor(rewards, device=model.device))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        updates += 1
        model.num_timesteps += env.num_envs
        obs = next_obs
    return {"toy": {"updates": updates}}


TOY = Algorithm("toy-reward", "regress the played action's value on its reward", build=toy_build, run=toy_run,
                settings=ReturnSettings)


@pytest.fixture
def registered():
    observations.register_observation("toy-obs", toy_observation, toy_shape, toy_bounds)
    register_algorithm(TOY)
    yield
    unregister_algorithm(TOY.name)
    observations.unregister_observation("toy-obs")


def test_the_lockstep_env_plays_a_registered_observation_as_the_single_agent_env_does(registered):
    from atlatl_marl.envs.single_agent import SingleAgentEnv
    from atlatl_marl.envs.vector import AtlatlVecEnv

    vec = AtlatlVecEnv(3, size=3, observation="toy-obs", seed=11)
    singles = [SingleAgentEnv(size=3, observation="toy-obs") for _ in range(3)]
    obs = vec.reset()
    expected = [env.reset(seed=11 + k)[0] for k, env in enumerate(singles)]
    assert obs.shape == (3, 4, 3, 3) and np.array_equal(obs, np.stack(expected))
    rng = np.random.default_rng(0)
    finished = 0
    for _ in range(60):
        actions = [int(rng.choice(np.flatnonzero(mask))) for mask in vec.action_masks()]
        obs, rewards, dones, infos = vec.step(actions)
        for k, env in enumerate(singles):
            single_obs, reward, terminated, _, _ = env.step(actions[k])
            assert reward == pytest.approx(rewards[k]) and terminated == dones[k]
            if terminated:
                assert np.array_equal(infos[k]["terminal_observation"], single_obs)
                finished += 1
                continue  # the vector env has reset that game itself, from its own stream
            assert np.array_equal(obs[k], single_obs)
        if dones.any():
            break
    assert finished


def test_a_registered_algorithm_trains_on_a_registered_observation(registered, tmp_path):
    from atlatl_marl.learn.checkpoints import METADATA_FILE, RUN_FILE
    from atlatl_marl.learn.config import TrainConfig
    from atlatl_marl.learn.model_file import load_model
    from atlatl_marl.learn.train import train
    from atlatl_marl.play import ScenarioSource, pit

    config = TrainConfig(out=str(tmp_path / "toy"), algo="toy-reward", obs="toy-obs", preset="lockstep", size=3,
                         n_envs=4, steps=200, eval_every=0, eval_games=4, checkpoint_every=0, tensorboard=False,
                         progress=False, threads=1)
    result = train(config)
    meta = json.load(open(os.path.join(result.out, METADATA_FILE)))
    assert meta["algo"] == "toy-reward" and meta["obs"] == "toy-obs" and meta["toy"]["updates"] == 50
    assert set(meta["hyperparameters"]) == {"learning_rate", "batch_size", "gamma", "n_envs", "net_arch"}
    saved = json.load(open(os.path.join(result.out, RUN_FILE)))
    assert "buffer_size" not in saved and "teacher" not in saved and TrainConfig.from_dict(saved) == config
    _, model_config = load_model(result.model_path)
    assert (model_config["algo"], model_config["observation"], model_config["obs_shape"]) == ("toy-reward", "toy-obs",
                                                                                             [4, 3, 3])
    scores = pit("model:" + result.model_path, "pass-agg", ScenarioSource(size=3), games=4, seed=0).scores
    assert np.all(np.isfinite(scores))


def test_the_command_line_offers_what_is_registered(registered, tmp_path, capsys):
    from atlatl_marl.cli import main

    with pytest.raises(SystemExit):
        main(["train", "--help"])
    out = capsys.readouterr().out
    assert "toy-reward" in out and "toy-obs" in out
    assert main(["train", "--algo", "toy-reward", "--obs", "toy-obs", "--preset", "lockstep", "--size", "3",
                 "--envs", "2", "--steps", "40", "--eval-games", "2", "--eval-every", "0", "--checkpoint-every", "0",
                 "--no-tensorboard", "--no-progress", "--threads", "1", "--out", str(tmp_path / "cli")]) == 0
    assert "trained toy-reward (small net, toy-obs obs) for 40 steps" in capsys.readouterr().out
