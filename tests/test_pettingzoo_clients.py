"""The env under PettingZoo's own checkers, and the rule that an illegal move never pays.

Every checker runs on generated boards and on the mixed-arms sample files (19 actions, artillery),
with the checkers' warnings turned into failures: a warning there is something a client of the
env would trip over (an unbounded space, a state outside its space, a missing ``render_fps``).
"""

from __future__ import annotations

import copy
import os
import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, render_test, seed_test, state_test
from pettingzoo.utils.conversions import turn_based_aec_to_parallel

import atlatl_marl
from atlatl_marl.engine.rules import BLUE, FACTIONS
from policies import make_policy

#: (label, env keyword arguments); a file name is looked up in the sample folder.
CASES = [("L3", {"size": 3}), ("L5", {"size": 5}), ("L8-local", {"size": 8, "observation": "local"}),
         ("L12", {"size": 12}), ("3v3-3x3c", {"scenario": "3v3-3x3c.scn"}), ("harder", {"scenario": "harder.scn"}), ("mobile-defense", {"scenario": "mobile-defense.scn"}),
         ("solver4x4-local", {"scenario": "solver4x4.scn", "observation": "local"})]


@pytest.fixture(params=CASES, ids=[label for label, _ in CASES])
def make_env(request, samples):
    """``make_env(**more)``: a fresh wrapped env of the case."""
    kwargs = dict(request.param[1])
    if "scenario" in kwargs:
        kwargs["scenario"] = os.path.join(samples, kwargs["scenario"])
    return lambda **more: atlatl_marl.env(**kwargs, **more)


@pytest.fixture(autouse=True)
def warnings_fail():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # the agents are "blue" and "red", the factions' names, not "player_0" and "player_1"
        warnings.filterwarnings("ignore", message="We recommend agents to be named")
        # a heuristic for images, which takes an 18 x H x 3 board (width 3; the state is 36 x H x 3)
        # for an H x 3 picture; the score channel is negative when the observer is behind
        warnings.filterwarnings("ignore", message="The (observation|state) contains negative numbers and is in the shape")
        yield


def test_api_test(make_env):
    api_test(make_env(), num_cycles=300)


def test_seed_test(make_env):
    seed_test(make_env, num_cycles=300)


def test_render_test(make_env, capsys):
    render_test(make_env)
    assert "blue" in capsys.readouterr().out.lower()  # "human" printed the board


def test_state_test(make_env):
    state_test(make_env(), turn_based_aec_to_parallel(make_env()), num_cycles=300)


def test_parallel_api_test(make_env):
    parallel_api_test(turn_based_aec_to_parallel(make_env()), num_cycles=300)


def test_state_is_both_factions_global_views(make_env):
    env = make_env()
    env.reset(seed=3)
    state = env.state()
    assert state.shape == env.unwrapped.state_space.shape
    from atlatl_marl.observations import global_observation

    game_state = env.unwrapped.game_state
    half = state.shape[0] // 2
    assert np.array_equal(state[:half], global_observation(game_state, 0))
    assert np.array_equal(state[half:], global_observation(game_state, 1))


def test_infos_have_the_same_keys_every_step(make_env):
    env = make_env()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    seen = set()
    for agent in env.agent_iter(2000):
        obs, _, term, trunc, _ = env.last()
        seen.update(tuple(sorted(env.infos[a])) for a in env.agents)
        env.step(None if term or trunc else int(rng.choice(np.flatnonzero(obs["action_mask"]))))
    assert seen == {()}


def play_out(state, players) -> float:
    """Blue's final score when ``players`` play on from ``state`` (a copy is played)."""
    state = state.clone()
    while not state.is_terminal():
        state.apply_action(players[FACTIONS[state.faction_on_move]].act(state))
    return state.score


def test_an_illegal_move_never_pays_even_when_ahead():
    """In Pass-Agg against Pass-Agg at L = 5, at the start of every phase from phase 8 on where the
    faction on move is ahead, ending the game with an illegal move returns less than playing on
    (Pass-Agg for both sides, and 5 random continuations). A constant -1 fails this: a faction
    that is ahead locks in its lead."""
    checked = 0
    for seed in range(25):
        env = atlatl_marl.env(size=5)
        env.reset(seed=seed)
        players = {a: make_policy("pass-agg", seed=seed + i) for i, a in enumerate(FACTIONS)}
        randoms = {a: make_policy("random", seed=seed + 100 + i) for i, a in enumerate(FACTIONS)}
        start = env.unwrapped.game_state.score
        last_phase = -1
        for agent in env.agent_iter():
            obs, _, term, trunc, _ = env.last()
            if term or trunc:
                env.step(None)
                continue
            state = env.unwrapped.game_state
            side = 1.0 if FACTIONS.index(agent) == BLUE else -1.0
            phase_start, last_phase = state.phases_complete != last_phase, state.phases_complete
            illegal = np.flatnonzero(obs["action_mask"] == 0)
            if phase_start and state.phases_complete >= 8 and side * state.score > 0 and illegal.size:
                continuations = [play_out(state, copy.deepcopy(players))]
                continuations += [play_out(state, copy.deepcopy(randoms)) for _ in range(5)]
                trial = copy.deepcopy(env)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # the wrapper's "illegal move" warning
                    trial.step(int(illegal[0]))
                assert all(trial.unwrapped.terminations.values())
                illegal_return = side * (state.score - start) + trial.unwrapped.rewards[agent]
                for final in continuations:
                    assert illegal_return < side * (final - start)
                checked += 1
            env.step(players[agent].act(state))
    assert checked >= 40


def test_the_final_score_range_holds_on_random_continuations(samples):
    """Every final score of random play lies within the range the position promised."""
    for kwargs in ({"size": 4}, {"scenario": os.path.join(samples, "harder.scn")}):
        env = atlatl_marl.raw_env(**kwargs)
        for seed in range(15):
            env.reset(seed=seed)
            state = env.game_state
            players = {a: make_policy("random", seed=seed * 2 + i) for i, a in enumerate(FACTIONS)}
            ranges = []
            while not state.is_terminal():
                ranges.append(state.final_score_range(BLUE))
                low_red, high_red = state.final_score_range(1 - BLUE)
                assert (low_red, high_red) == (-ranges[-1][1], -ranges[-1][0])
                state.apply_action(players[FACTIONS[state.faction_on_move]].act(state))
            for low, high in ranges:
                assert low <= state.score <= high
