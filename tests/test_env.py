"""The PettingZoo AEC env: masks, rewards at the end of the game, seeding, rendering (PettingZoo's own
checkers are in test_pettingzoo_clients.py)."""

from __future__ import annotations


import numpy as np
import pytest

import atlatl_marl
from atlatl_marl.engine import rules
from atlatl_marl.envs.aec import raw_env

from conftest import make_scenario


def test_action_space_size():
    assert atlatl_marl.env(size=5).action_space("blue").n == 7
    assert atlatl_marl.env(size=5, num_actions=19).action_space("red").n == 19
    sc = make_scenario(["...", "..."], [("arm", "blue", 0, 0), ("inf", "red", 2, 1)])
    assert raw_env(scenario=sc).action_space("blue").n == 19
    with pytest.raises(ValueError):
        raw_env(scenario=sc, num_actions=7)


def _play_random(e, seed):
    rng = np.random.default_rng(seed)
    e.reset(seed=seed)
    for agent in e.agent_iter():
        obs, reward, term, trunc, info = e.last()
        if term or trunc:
            e.step(None)
            continue
        mask = obs["action_mask"]
        assert mask.dtype == np.int8 and mask[0] == 1
        other = "red" if agent == "blue" else "blue"
        assert not e.observe(other)["action_mask"].any()
        e.step(int(rng.choice(np.flatnonzero(mask))))


@pytest.mark.parametrize("size", [3, 6])
def test_masks_never_empty_for_agent_on_move_and_zero_for_other(size):
    e = atlatl_marl.env(size=size)
    for seed in range(5):
        _play_random(e, seed)


def test_rewards_are_zero_sum_score_deltas_and_loser_gets_final_reward():
    """The final reward reaches both agents, including the one whose turn it was not."""
    e = atlatl_marl.env(size=4)
    rng = np.random.default_rng(0)
    for seed in range(10):
        e.reset(seed=seed)
        totals = {"blue": 0.0, "red": 0.0}
        finals = {}
        for agent in e.agent_iter():
            obs, reward, term, trunc, info = e.last()
            totals[agent] += reward
            if term or trunc:
                finals[agent] = reward
                e.step(None)
                continue
            e.step(int(rng.choice(np.flatnonzero(obs["action_mask"]))))
        score = e.unwrapped.game_state.score
        assert totals["blue"] == pytest.approx(score)
        assert totals["red"] == pytest.approx(-score)
        assert set(finals) == {"blue", "red"}


def test_opponent_move_ending_the_game_rewards_the_other_agent():
    # One phase: blue fires and kills red's unit standing on a city; the game then ends.
    sc = make_scenario(["#", "."], [("inf", "blue", 0, 1), ("inf", "red", 0, 0, 60)], max_phases=2)
    e = atlatl_marl.env(scenario=sc)
    e.reset()
    assert e.agent_selection == "blue"
    e.step(1)  # blue fires north: 50 damage on urban halves to 25 -> red at 35 < 50: removed
    # blue's phase ended with red still owning the city (-24); red has no units, so its phase
    # ends at once (-24 more) and the game is over.
    assert all(e.terminations.values())
    rewards = {}
    for agent in e.agent_iter():
        _, reward, term, _, _ = e.last()
        rewards[agent] = reward
        e.step(None)
    expected_blue = 60.0 - 24.0 - 24.0
    assert rewards["blue"] == pytest.approx(expected_blue)
    assert rewards["red"] == pytest.approx(-expected_blue)


def test_illegal_action_terminates_with_penalty_when_wrapped_and_raises_raw():
    e = atlatl_marl.env(size=3)
    e.reset(seed=1)
    agent = e.agent_selection
    mask = e.observe(agent)["action_mask"]
    illegal = int(np.flatnonzero(mask == 0)[0])
    expected = e.unwrapped.illegal_move_reward(agent)
    e.step(illegal)
    assert all(e.terminations.values())
    assert e.rewards[agent] == expected < -1
    other = next(a for a in e.possible_agents if a != agent)
    assert e.rewards[other] == 0
    r = raw_env(size=3)
    r.reset(seed=1)
    mask = r.observe(r.agent_selection)["action_mask"]
    with pytest.raises(ValueError):
        r.step(int(np.flatnonzero(mask == 0)[0]))


def test_reset_seed_fixes_the_scenario():
    a, b = raw_env(size=6), raw_env(size=6)
    a.reset(seed=42)
    b.reset(seed=42)
    assert a.game.scenario == b.game.scenario
    b.reset(seed=43)
    assert a.game.scenario != b.game.scenario


def test_observation_is_from_the_observer_side():
    e = raw_env(size=5, observation="global")
    e.reset(seed=3)
    blue = e.observe("blue")["observation"]
    red = e.observe("red")["observation"]
    assert blue.shape == (18, 5, 5) and blue.dtype == np.float32
    assert np.array_equal(blue[3], red[4]) and np.array_equal(blue[4], red[3])
    assert blue[0].sum() == 1 and red[0].sum() == 0  # blue is on move


@pytest.mark.parametrize("mode", ["ansi", "rgb_array"])
def test_render_modes(mode):
    e = atlatl_marl.env(size=4, render_mode=mode)
    e.reset(seed=0)
    out = e.render()
    if mode == "ansi":
        assert isinstance(out, str) and "phase 1/16" in out
        board, key = out.split("key: ")
        assert "BI100" in board and "[r]" in board  # the unit on move, a city red holds
        for token in ("Bi100", "BI100", "on move", "i infantry", "# urban", "[-] nobody", "[b] blue"):
            assert token in key
        assert max(len(line) for line in out.splitlines()) <= 110
    else:
        assert out.dtype == np.uint8 and out.ndim == 3 and out.shape[2] == 3 and out.std() > 0


def test_bad_arguments():
    with pytest.raises(ValueError):
        raw_env(size=3, scenario=make_scenario(["..."], [("inf", "blue", 0, 0), ("inf", "red", 2, 0)]))
    with pytest.raises(ValueError):
        raw_env(size=2)
    with pytest.raises(ValueError):
        raw_env(size=3, observation="nope")
    with pytest.raises(ValueError):
        raw_env(size=3, render_mode="video")


def test_game_over_at_reset_is_handled():
    sc = make_scenario(["."], [], max_phases=3)
    e = atlatl_marl.env(scenario=sc)
    e.reset()
    assert all(e.terminations.values())
    for agent in e.agent_iter():
        e.step(None)
    assert e.unwrapped.game_state.phases_complete == 3 and rules.BLUE == 0
