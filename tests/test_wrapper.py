"""The single-agent wrapper: checkers, the learner's own reward, termination, the paper's interface."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from atlatl_marl.engine import rules
from atlatl_marl.observations import OBSERVATIONS
from atlatl_marl.engine.rules import BLUE, CLEAR, INFANTRY, RED, SKIP
from atlatl_marl.engine.scenario import Scenario, UnitSpec
from atlatl_marl.envs.single_agent import TERMINAL_BONUS, SingleAgentEnv, paper_reward
from atlatl_marl.envs.stacking import FrameHistory, frame_stack

W = 3  # the hand-built boards are 3 x 3, all clear, without a city
N_DIR, S_DIR = 0, 3  # direction indices; action = direction + 1


def hexat(col: int, row: int) -> int:
    return row * W + col


def board(units, max_phases: int) -> Scenario:
    """A 3 x 3 clear board without cities (so the score is combat only)."""
    specs = tuple(UnitSpec(INFANTRY, f, s, h, f"u{k}") for k, (f, s, h) in enumerate(units))
    return Scenario(W, W, (CLEAR,) * (W * W), specs, max_phases=max_phases, name="hand-built")


# Blue at the centre, red straight north of it: each is in the other's fire range.
CENTRE, NORTH = hexat(1, 1), hexat(1, 0)


def run(scenario, learner, actions, reward, opponent="pass-agg"):
    env = SingleAgentEnv(scenario=scenario, learner=learner, opponent=opponent, reward=reward)
    env.reset(seed=0)
    out = []
    for a in actions:
        _, r, terminated, truncated, info = env.step(a)
        out.append((r, terminated, truncated, info))
    return env, out


# (case, units (faction, strength, hex), max_phases, learner, learner's actions,
#  expected rewards by kind for the last step, expected final score from the learner's side)
CASES = [
    # The learner's fire kills the last enemy (60 - 50 = 10 < 50: scored 60); red's empty phase
    # then ends the game, so this one step is the final transition.
    ("learner kills last enemy", [(BLUE, 100, CENTRE), (RED, 60, NORTH)], 2, "blue", [N_DIR + 1],
     {"paper": 60 + TERMINAL_BONUS, "atlatl": 60 + TERMINAL_BONUS, "raw": 60.0}, 60.0),
    # Blue leaves its unit; Pass-Agg's red fires (50 damage), which ends the game: the learner's
    # step carries its own loss (raw -50) and the bonus; Atlatl's variant halves the bonus.
    ("opponent's move ends the game", [(BLUE, 100, CENTRE), (RED, 100, NORTH)], 2, "blue", [SKIP],
     {"paper": TERMINAL_BONUS, "atlatl": TERMINAL_BONUS * 0.5, "raw": -50.0}, -50.0),
    # Red learns. Blue (Pass-Agg) hits red to 50 before red's first decision; red fires back for
    # 25; blue's reply kills red (37.5 damage + 12.5 left = 50) and ends the game. The learner's
    # step is worth +25 - 50 from red's side: the opponent's gain is the learner's loss.
    ("learner red, opponent replies and ends the game", [(BLUE, 100, CENTRE), (RED, 100, NORTH)], 3,
     "red", [S_DIR + 1], {"paper": TERMINAL_BONUS, "atlatl": 0.0, "raw": -25.0}, -75.0),
]


@pytest.mark.parametrize("kind", ["paper", "atlatl", "raw"])
@pytest.mark.parametrize("case, units, max_phases, learner, actions, expected, final", CASES,
                         ids=[c[0] for c in CASES])
def test_final_transition_rewards(case, units, max_phases, learner, actions, expected, final, kind):
    env, steps = run(board(units, max_phases), learner, actions, kind)
    reward, terminated, truncated, info = steps[-1]
    assert terminated and not truncated
    assert reward == pytest.approx(expected[kind])
    assert info["final_score"] == pytest.approx(final)
    assert info["score"] == pytest.approx(final)
    assert env.game_state.is_terminal()


def test_kill_mid_game_gets_no_bonus_until_the_end():
    # As the first case, but four phases: the kill is not the final transition.
    scenario = board([(BLUE, 100, CENTRE), (RED, 60, NORTH)], 4)
    env, steps = run(scenario, "blue", [N_DIR + 1], "paper")
    reward, terminated, _, _ = steps[0]
    assert not terminated and reward == pytest.approx(60.0)
    _, reward, terminated, _, _ = env.step(SKIP)  # blue's phase 2, then red's empty phase 3
    assert terminated and reward == pytest.approx(TERMINAL_BONUS)


def test_engineered_reward_scales_gains_by_own_strength():
    assert paper_reward(10.0, 50.0, 100.0, False) == pytest.approx(5.0)
    assert paper_reward(-10.0, 50.0, 100.0, False) == 0.0
    assert paper_reward(10.0, 50.0, 100.0, True) == pytest.approx(5.0 + TERMINAL_BONUS)
    assert paper_reward(10.0, 50.0, 100.0, True, "atlatl") == pytest.approx(5.0 + TERMINAL_BONUS / 2)
    assert paper_reward(-10.0, 50.0, 100.0, True, "raw") == -10.0


def test_illegal_action_does_nothing_and_uses_the_turn():
    # Blue in the north-west corner: direction N (action 1) is off the map.
    scenario = board([(BLUE, 100, hexat(0, 0)), (BLUE, 100, hexat(2, 2)), (RED, 100, hexat(2, 0))], 6)
    env = SingleAgentEnv(scenario=scenario, opponent="pass-agg")
    env.reset(seed=0)
    assert env.game_state.unit_on_move == 0 and not env.action_masks()[N_DIR + 1]
    _, _, _, _, info = env.step(N_DIR + 1)
    assert info["illegal"]
    assert env.game_state.unit_hex[0] == hexat(0, 0)
    assert env.game_state.unit_on_move == 1  # the next unit, not unit 0 again


def test_paper_interface_asks_each_unit_once_per_phase_in_order():
    # Two blue units; when unit 1 moves, the rules would put skipped unit 0 on move again.
    scenario = board([(BLUE, 100, hexat(0, 2)), (BLUE, 100, hexat(2, 2)), (RED, 100, hexat(1, 0))], 8)
    for interface, second_ask in (("paper", None), ("free", 0)):
        env = SingleAgentEnv(scenario=scenario, opponent="pass-agg", interface=interface)
        env.reset(seed=0)
        assert env.game_state.unit_on_move == 0 and env.game_state.phases_complete == 0
        env.step(SKIP)
        assert env.game_state.unit_on_move == 1
        env.step(N_DIR + 1)  # unit 1 moves north
        if second_ask is None:
            assert env.game_state.phases_complete == 2  # straight to blue's next phase
        else:
            assert env.game_state.phases_complete == 0 and env.game_state.unit_on_move == second_ask


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), size=st.sampled_from([3, 4, 5]), learner=st.sampled_from(["blue", "red"]))
def test_raw_rewards_sum_to_the_learners_score(seed, size, learner):
    """Every point of the learner's score after its first decision reaches it, once, whoever's
    move scored it (what red's opponent scores before red first moves is part of red's starting
    position: a reset returns no reward); and in each phase the learner decides units in strictly
    increasing unit order."""
    env = SingleAgentEnv(size=size, learner=learner, opponent="pass-agg", reward="raw")
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    score_at_start = env.game_state.score
    total, terminated, asked = 0.0, False, {}
    while not terminated:
        state = env.game_state
        assert state.faction_on_move == env.learner and state.unit_on_move >= 0
        seen = asked.setdefault(state.phases_complete, [])
        assert not seen or state.unit_on_move > seen[-1]
        seen.append(state.unit_on_move)
        _, r, terminated, _, info = env.step(int(rng.integers(env.action_space.n)))
        total += r
    sign = 1.0 if learner == "blue" else -1.0
    assert total == pytest.approx(sign * (env.game_state.score - score_at_start))
    assert info["final_score"] == pytest.approx(sign * env.game_state.score)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_paper_reward_is_never_negative_and_ends_with_the_bonus(seed):
    env = SingleAgentEnv(size=4, opponent="random")
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    terminated = False
    while not terminated:
        mask = env.action_masks()
        _, r, terminated, _, _ = env.step(int(rng.choice(np.flatnonzero(mask))))
        assert r >= 0.0
    assert r >= TERMINAL_BONUS


def test_same_seed_same_episode():
    def episode(seed):
        env = SingleAgentEnv(size=4, opponent="random")
        obs, _ = env.reset(seed=seed)
        trace, terminated = [obs], False
        while not terminated:
            obs, r, terminated, _, _ = env.step(1)
            trace.append(obs)
        return np.stack(trace), env.game_state.score

    (a, sa), (b, sb), (c, _) = episode(7), episode(7), episode(8)
    assert sa == sb and np.array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_info_mask_matches_action_masks_and_skip_is_always_legal():
    env = SingleAgentEnv(size=3)
    _, info = env.reset(seed=3)
    terminated = False
    while not terminated:
        assert np.array_equal(info["action_mask"], env.action_masks()) and info["action_mask"][SKIP]
        assert np.array_equal(env.action_masks(), env.game_state.legal_action_mask().astype(bool))
        _, _, terminated, _, info = env.step(0)
    assert info["action_mask"][SKIP] and info["action_mask"].sum() == 1


@pytest.mark.parametrize("observation", sorted(OBSERVATIONS))
@pytest.mark.parametrize("kw", [dict(size=3), dict(size=5, learner="red", opponent="random")],
                         ids=["L3-blue", "L5-red"])
def test_gymnasium_and_sb3_checkers(observation, kw):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # SB3 warns that 18 x H x W float planes are no image
        check_env(SingleAgentEnv(observation=observation, **kw), skip_render_check=True)
        sb3_check_env(SingleAgentEnv(observation=observation, **kw))


def test_observation_is_the_learners_view():
    env = SingleAgentEnv(size=3, learner="red", observation="global")
    obs, _ = env.reset(seed=2)
    expected = OBSERVATIONS["global"][0](env.game_state, RED)
    assert np.array_equal(obs, expected) and env.observation_space.contains(obs)


def test_scenario_needing_ring2_has_19_actions():
    scenario = Scenario(W, W, (CLEAR,) * 9, (UnitSpec(rules.ARMOR, BLUE, 100, 0), UnitSpec(INFANTRY, RED, 100, 8)),
                        max_phases=4)
    env = SingleAgentEnv(scenario=scenario)
    env.reset(seed=0)
    assert env.action_space.n == 19 and env.action_masks().shape == (19,)


def test_frame_stack_matches_frame_history():
    """SuperSuit's stack (what training sees) equals FrameHistory (what a trained policy builds)."""
    stacked = frame_stack(SingleAgentEnv(size=3), 3)
    plain = SingleAgentEnv(size=3)
    history = FrameHistory(3)
    s_obs, _ = stacked.reset(seed=4)
    p_obs, _ = plain.reset(seed=4)
    assert s_obs.shape == (3 * p_obs.shape[0],) + p_obs.shape[1:]
    terminated = False
    while not terminated:
        assert np.array_equal(s_obs, history.push(p_obs))
        s_obs, _, terminated, _, _ = stacked.step(2)
        p_obs, _, _, _, _ = plain.step(2)
    held = s_obs.copy()
    stacked.reset(seed=5)
    assert np.array_equal(held, s_obs)  # an observation handed out does not change later


def test_bad_arguments_fail_early():
    with pytest.raises(ValueError):
        SingleAgentEnv(size=3, reward="nope")
    with pytest.raises(ValueError):
        SingleAgentEnv(size=3, observation="nope")
    with pytest.raises(ValueError):
        SingleAgentEnv(size=3, learner="green")
    with pytest.raises(ValueError):
        SingleAgentEnv(size=2)


@pytest.mark.parametrize("stack, dtype", [(3, None), (2, np.float16)])
def test_aec_env_composes_with_supersuit_stacking(stack, dtype):
    from pettingzoo.test import api_test

    import atlatl_marl
    from atlatl_marl.envs.stacking import aec_frame_stack

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        api_test(aec_frame_stack(atlatl_marl.env(size=3), stack, dtype=dtype), num_cycles=100)
    env = aec_frame_stack(atlatl_marl.env(size=3), stack, dtype=dtype)
    env.reset(seed=2)
    inner = env.unwrapped.observe(env.agent_selection)
    outer = env.observe(env.agent_selection)
    frames = np.split(outer["observation"], stack, axis=0)
    for frame in frames:  # a fresh stack holds the first frame in every slot
        assert np.array_equal(frame, inner["observation"].astype(frame.dtype))
    assert np.array_equal(outer["action_mask"], inner["action_mask"])
    env.step(int(np.flatnonzero(outer["action_mask"])[-1]))
    agent = env.agent_selection
    newest = np.split(env.observe(agent)["observation"], stack, axis=0)[-1]
    assert np.array_equal(newest, env.unwrapped.observe(agent)["observation"].astype(newest.dtype))
