"""Atlatl's other AIs and the searches: legal everywhere, Atlatl's semantics, the spec grammar."""

from __future__ import annotations

import glob
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from atlatl_marl.engine import rules
from atlatl_marl.engine.game import Game
from atlatl_marl.engine.scenario import ScenarioError, generate, load_scenario
from atlatl_marl.play import ScenarioSource, pit, play_game
from conftest import SCENARIO_DIRS, make_scenario
from policies import describe_policies, entries, make_policy, parse_spec
from policies.search import (PASS, FlatMonteCarlo, UCTSearch, apply_faction_action, apply_with_near,
                             codes_with_near, faction_actions, flat_mc_decision, merit_constant, new_tree,
                             rollout_tables, start_near, uct_iterations, uct_start)
from test_properties import mixed_scenarios, random_scenarios

NEW_POLICIES = ["passive", "shootback", "flat-mc:rollouts=2", "flat-mc:rollouts=2,rollout=random",
                "mcts:rollouts=12", "mcts:rollouts=6,rollout=pass-agg,c=50", "mcts:rollouts=4,nodes=3"]


def sample_scenarios():
    out = []
    for folder in SCENARIO_DIRS:
        for path in sorted(glob.glob(os.path.join(folder, "*.scn"))):
            try:
                out.append(load_scenario(path))
            except ScenarioError:  # the naval file, refused by the loader
                continue
        if out:
            return out
    return out


SAMPLES = sample_scenarios()


def play_checked(state, players):
    """Play to the end, checking every action against the rules' mask; returns the events."""
    events = []
    while not state.is_terminal():
        action = players[state.faction_on_move].act(state)
        assert state.legal_action_mask()[action] == 1, (players[state.faction_on_move], action)
        events.append(state.apply_action(action))
        assert len(events) < 20_000
    return events


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario=st.one_of(random_scenarios, mixed_scenarios(), st.sampled_from(SAMPLES)),
       spec=st.sampled_from(NEW_POLICIES), other=st.sampled_from(["pass-agg", "random", "shootback"]),
       side=st.sampled_from([0, 1]), seed=st.integers(0, 2**32 - 1))
def test_every_new_policy_is_legal_on_every_board_and_sample_file(scenario, spec, other, side, seed):
    rng = np.random.default_rng(seed)
    policy, opponent = make_policy(spec), make_policy(other)
    policy.reset(rng)
    opponent.reset(rng)
    players = (policy, opponent) if side == 0 else (opponent, policy)
    play_checked(Game(scenario).new_initial_state(), players)


@pytest.mark.parametrize("scenario", SAMPLES, ids=lambda s: s.name)
def test_passive_only_skips_and_shootback_never_moves(scenario):
    state = Game(scenario).new_initial_state()
    players = (make_policy("passive", 0), make_policy("shootback", 1))
    while not state.is_terminal():
        faction = state.faction_on_move
        could_fire = bool(state.fire_targets(state.unit_on_move))
        event = state.apply_action(players[faction].act(state))
        if faction == 0:
            assert event.kind == "skip"
        else:
            assert event.kind == ("fire" if could_fire else "skip")


def python_faction_actions(state):
    """Atlatl's legal actions of the faction on move, from the state's Python queries."""
    game = state.game
    codes = {PASS}
    for u in range(state.unit_on_move, game.num_units):
        if state.unit_skipped[u] or not state.can_act(u):
            continue
        here = int(state.unit_hex[u])
        for h in state.move_targets(u) + [int(state.unit_hex[t]) for t in state.fire_targets(u)]:
            a = state.action_towards(u, h)
            if a > 0:
                codes.add(u * game.num_actions + a)
        assert here >= 0
    return codes


@settings(max_examples=25, deadline=None)
@given(scenario=st.one_of(random_scenarios, mixed_scenarios()), seed=st.integers(0, 2**32 - 1))
def test_faction_actions_are_atlatls_legal_actions_and_apply_through_the_unit_on_move(scenario, seed):
    game = Game(scenario)
    state = game.new_initial_state()
    rng = np.random.default_rng(seed)
    codes = np.empty(game.num_units * game.num_actions + 1, np.int64)
    mask = np.empty(game.num_actions, np.int8)
    scratch = np.empty((2, game.grid.size), np.int64)
    while not state.is_terminal():
        n = faction_actions(game.static, state.dynamic, codes, mask, scratch)
        assert set(codes[:n].tolist()) == python_faction_actions(state) and n == len(set(codes[:n].tolist()))
        code = int(codes[rng.integers(n)])
        faction, phases = state.faction_on_move, state.phases_complete
        after = state.clone()
        assert apply_faction_action(code, game.static, after.dynamic, scratch)
        if code == PASS:  # a pass ends the faction's phase
            assert after.is_terminal() or after.phases_complete > phases
        else:  # skip up to the unit, then act with it
            unit, action = divmod(code, game.num_actions)
            while state.unit_on_move != unit:
                assert state.unit_on_move < unit
                state.apply_action(rules.SKIP)
            event = state.apply_action(action)
            assert event.kind in ("move", "fire") and event.faction == faction
            assert all(np.array_equal(a, b) for a, b in zip(state.dynamic, after.dynamic))
        state = after


@settings(max_examples=40, deadline=None)
@given(scenario=st.one_of(random_scenarios, mixed_scenarios(), st.sampled_from(SAMPLES)), seed=st.integers(0, 2**32 - 1))
def test_the_bitboards_give_faction_actions_and_apply_them_as_the_rules_do(scenario, seed):
    """The uniform rollout's bitboards, kept up to date move by move, give ``faction_actions``'s
    codes in its order, and applying a code through them leaves the rules' position."""
    game = Game(scenario)
    tables, usable = rollout_tables(game)
    assert usable == (game.num_actions == rules.NUM_ACTIONS_RING1)
    if not usable:
        return
    state = game.new_initial_state()
    static, rng = game.static, np.random.default_rng(seed)
    codes, other = (np.empty(game.num_units * game.num_actions + 1, np.int64) for _ in range(2))
    mask, scratch = np.empty(game.num_actions, np.int8), np.empty((2, game.grid.size), np.int64)
    near, fresh = np.zeros((2, game.grid.size), np.int64), np.zeros((2, game.grid.size), np.int64)
    start_near(static, state.dynamic, tables, near)
    while not state.is_terminal():
        start_near(static, state.dynamic, tables, fresh)
        assert np.array_equal(near, fresh)
        n = faction_actions(static, state.dynamic, codes, mask, scratch)
        assert codes_with_near(static, state.dynamic, tables, near, other) == n
        assert np.array_equal(codes[:n], other[:n])
        code = int(codes[rng.integers(n)])
        after = state.clone()
        assert apply_faction_action(code, static, state.dynamic, scratch)
        apply_with_near(code, static, after.dynamic, tables, near, scratch)
        assert all(np.array_equal(a, b) for a, b in zip(state.dynamic, after.dynamic))
    assert codes_with_near(static, state.dynamic, tables, near, other) == 0


@pytest.mark.parametrize("rollout", ["random", "pass-agg"])
@pytest.mark.parametrize("scenario", [make_scenario(["...", "..."], [("inf", "blue", 0, 0), ("inf", "blue", 1, 1),
                                                                     ("inf", "red", 2, 0)], max_phases=6)]
                         + [generate(size, 7) for size in (3, 5)] + SAMPLES[:3], ids=lambda s: s.name or "board")
def test_the_tree_is_the_same_with_bitboards_and_the_stream_as_without(scenario, rollout):
    """The fast path (bitboards, the engine's stream standing in for the generator) grows the
    very tree the plain path does (``faction_actions`` afresh, the generator itself) and leaves
    the generator where the plain path leaves it."""
    game = Game(scenario)
    state = game.new_initial_state()
    fast = UCTSearch(rollouts=200, rollout=rollout, seed=5)
    fast.search(state)
    plain = UCTSearch(rollouts=200, rollout=rollout, seed=5)
    space = plain._workspace(state)
    tree = new_tree(201)
    moves = space.moves._replace(fast=False)
    uct_start(game.static, state.dynamic, tree, moves)
    uct_iterations(game.static, state.dynamic, space.work, plain.rng, tree, 200, plain.merit(state), space.play_out,
                   moves)
    size = int(tree.size[0])
    assert size == int(fast.tree.size[0])
    assert all(np.array_equal(a[:size], b[:size], equal_nan=True) for a, b in zip(tree[:-1], fast.tree[:-1]))
    assert plain.rng.bit_generator.state == fast.rng.bit_generator.state


@pytest.mark.parametrize("rollout", ["pass-agg", "random"])
def test_flat_mc_on_the_stream_decides_and_draws_as_from_the_generator(rollout):
    state = Game(generate(4, 2)).new_initial_state()
    policy = FlatMonteCarlo(rollouts=3, rollout=rollout, seed=9)
    rng = np.random.default_rng(9)
    space = policy._workspace(state)
    for _ in range(5):
        values = np.empty(state.game.num_actions)
        plain = flat_mc_decision(state.game.static, state.dynamic, space.work, rng, 3, space.play_out,
                                 space.candidates, values, space.moves._replace(fast=False))
        action, fast_values = policy.act_with_values(state)
        assert int(plain[0]) == action and np.array_equal(values, fast_values)
        assert rng.bit_generator.state == policy.rng.bit_generator.state
        state.apply_action(action)


def one_shot_scenario():
    """Blue's infantry beside a weakened red one on a 2-hex strip: firing scores, passing does not."""
    return make_scenario([".."], [("inf", "blue", 0, 0), ("inf", "red", 1, 0, 60.0)], max_phases=2,
                         city_score=0.0)


@pytest.mark.parametrize("spec", ["flat-mc:rollouts=4", "flat-mc:rollouts=4,rollout=random", "mcts:rollouts=50",
                                  "mcts:rollouts=50,rollout=pass-agg"])
def test_the_searches_take_the_shot_that_scores(spec):
    state = Game(one_shot_scenario()).new_initial_state()
    policy = make_policy(spec, seed=3)
    fire = state.action_towards(0, int(state.unit_hex[1]))
    assert state.legal_action_mask()[fire] and policy.act(state) == fire


@settings(max_examples=20, deadline=None)
@given(scenario=random_scenarios, seed=st.integers(0, 2**32 - 1), rollout=st.sampled_from(["pass-agg", "random"]))
def test_flat_mc_values_are_each_legal_actions_mean_and_its_choice_the_best(scenario, seed, rollout):
    """The teacher's per-action values: finite for each legal action, -inf for the others, the
    choice their first argmax, and ``act`` the same decision from the same generator."""
    state = Game(scenario).new_initial_state()
    policy = make_policy(f"flat-mc:rollouts=1,rollout={rollout}", seed=seed)
    replay = make_policy(f"flat-mc:rollouts=1,rollout={rollout}", seed=seed)
    for _ in range(6):
        if state.is_terminal():
            break
        action, values = policy.act_with_values(state)
        legal = state.legal_action_mask().astype(bool)
        assert np.all(np.isneginf(values[~legal])) and np.all(np.isfinite(values[legal]))
        assert values[action] == values[legal].max() and action == int(np.flatnonzero(values == values.max())[0])
        assert replay.act(state) == action  # act is act_with_values' decision
        state.apply_action(action)


def test_the_tree_keeps_to_its_bound_and_to_its_budget():
    state = Game(make_scenario(["....", "....", "...."], [("inf", "blue", 0, 0), ("inf", "blue", 0, 2),
                                                          ("inf", "red", 3, 1)])).new_initial_state()
    bounded = UCTSearch(rollouts=300, nodes=10, seed=1)
    line = bounded.search(state)
    assert bounded.tree.size[0] <= 10 and line and bounded.tree.visits[0] == 300
    budget = UCTSearch(rollouts=40, seed=1)
    budget.search(state)
    assert budget.tree.visits[0] == 40 and budget.tree.size[0] <= 41
    timed = UCTSearch(ms=5, seed=1)
    timed.search(state)
    assert timed.rollouts_run > 0 and timed.tree.visits[0] == timed.rollouts_run


def test_the_merit_constant_is_the_score_range_over_root_two():
    cities = make_scenario(["#.", ".."], [("inf", "blue", 1, 0), ("inf", "blue", 1, 1, 80.0), ("inf", "red", 0, 1)],
                           max_phases=10, city_score=24.0, loss_penalty=-2.0)
    assert merit_constant(Game(cities)) == pytest.approx((100 + 240 - (-2.0 * 180 - 240)) / math.sqrt(2))
    no_cities = make_scenario([".."], [("inf", "blue", 0, 0), ("inf", "red", 1, 0)], max_phases=10,
                              city_score=24.0, loss_penalty=-1.0)
    assert merit_constant(Game(no_cities)) == pytest.approx((100 - (-100)) / math.sqrt(2))


def test_search_games_are_the_same_whatever_the_worker_count():
    source = ScenarioSource(size=3)
    for spec in ("mcts:rollouts=20", "flat-mc:rollouts=3"):
        one = pit(spec, "pass-agg", source, 6, seed=4, workers=1, progress=False, chunk=2)
        two = pit(spec, "pass-agg", source, 6, seed=4, workers=2, progress=False, chunk=3)
        assert np.array_equal(one.scores, two.scores)


def test_a_search_game_replays_from_its_seed():
    def run():
        state = Game(SAMPLES[0]).new_initial_state()
        rng = np.random.default_rng(11)
        blue, red = make_policy("mcts:rollouts=30"), make_policy("flat-mc:rollouts=2,rollout=random")
        blue.reset(rng)
        red.reset(rng)
        return [(e.unit, e.action) for e in play_checked(state, (blue, red))], state.score

    assert run() == run()


# -- the spec grammar ----------------------------------------------------------------------------

@pytest.mark.parametrize("spec, says", [
    ("nope", "unknown policy 'nope'"),
    ("", "non-empty"),
    ("mcts:foo=1", "unknown option 'foo'"),
    ("mcts:rollouts=abc", "rollouts must be an integer in 1..1,000,000, got 'abc'"),
    ("mcts:rollouts=0", "rollouts must be an integer"),
    ("mcts:rollouts=2.5", "rollouts must be an integer"),
    ("mcts:rollouts", "option rollouts needs a value"),
    ("mcts:rollouts=5,rollouts=6", "given twice"),
    ("mcts:rollouts=5,ms=3", "not both"),
    ("mcts:c=nan", "c must be a number"),
    ("mcts:c=-1", "c must be a number"),
    ("mcts:ms=0", "ms must be a number"),
    ("mcts:rollout=zzz", "rollout must be one of"),
    ("pass-agg:x=1", "pass-agg takes no options"),
    ("model:", "model needs its path"),
    ("x" * 10_000, "unknown policy 'xxxx"),
    ("bad\nname", "unknown policy 'bad\\nname'"),
])
def test_a_bad_spec_is_one_line_that_says_what_is_wrong(spec, says):
    with pytest.raises(ValueError) as caught:
        make_policy(spec)
    message = str(caught.value)
    assert says in message and "\n" not in message and len(message) < 500


def test_every_policy_and_option_is_listed():
    text = describe_policies()
    for entry in entries():
        assert entry.name in text
        for option in entry.options:
            assert f"{option.name}=" in text
    assert parse_spec("mcts:ms=250")[1]["ms"] == 250.0
    assert make_policy("mcts:rollouts=7,rollout=pass-agg").name == "mcts:rollouts=7,rollout=pass-agg"


def test_looking_a_policy_up_imports_no_numba():
    code = "import sys; from policies import make_policy, parse_spec; parse_spec('mcts:rollouts=5'); " \
           "print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_passive_and_shootback_play_in_the_compiled_loop_as_in_python():
    from atlatl_marl.play.compiled import play_compiled_range
    from atlatl_marl.play.games import start_game

    source = ScenarioSource(size=4)
    for blue, red in (("shootback", "pass-agg"), ("pass-agg", "passive"), ("shootback", "random")):
        kinds = (make_policy(blue).fast_kind, make_policy(red).fast_kind)
        compiled, _ = play_compiled_range(source, 5, 0, 20, *kinds)
        python = []
        for i in range(20):
            game, rng = start_game(source, 5, i)
            b, r = make_policy(blue), make_policy(red)
            b.reset(rng)
            r.reset(rng)
            python.append(play_game(game.new_initial_state(), b, r).score)
        assert np.array_equal(compiled, python)


def test_every_declared_kind_has_a_kernel_and_no_other_number_plays():
    """``policies.kinds`` declares the compiled policies once: each of its kinds is played by a
    kernel of ``builtin.policy_decision`` (a legal action), the registry and the policy objects
    read their kind from it, and a number it does not declare is never played as another policy."""
    from policies import compiled_policy_names
    from policies.builtin import compiled_kinds, policy_decision
    from policies.kinds import BUILTIN_KINDS, UNKNOWN_KIND

    state = Game(generate(4, 1)).new_initial_state()
    mask, memory = np.empty(state.game.num_actions, np.int8), np.full(2, -1, np.int64)
    for name, kind in BUILTIN_KINDS.items():
        action = policy_decision(kind, state.game.static, state.dynamic, np.random.default_rng(0), memory, mask,
                                 state._scratch)
        assert state.legal_action_mask()[action], name
        assert make_policy(name).fast_kind == kind
    assert set(compiled_policy_names()) == set(BUILTIN_KINDS)
    for kind in (-1, max(BUILTIN_KINDS.values()) + 1, 99):
        assert policy_decision(kind, state.game.static, state.dynamic, np.random.default_rng(0), memory, mask,
                               state._scratch) == UNKNOWN_KIND

    class Bogus:  # a policy object may name its kind itself, but only a declared one
        fast_kind = 99

    pass_agg = make_policy("pass-agg")
    with pytest.raises(ValueError, match="no kernel plays"):
        compiled_kinds(Bogus(), pass_agg)
    assert make_policy("mcts:rollouts=3").fast_kind is None and compiled_kinds(make_policy("flat-mc"), pass_agg) is None


@pytest.mark.slow
def test_a_person_plays_a_whole_game_against_mcts_in_atlatl_play(tmp_path):
    """``atlatl play --blue human --red mcts:rollouts=1000 --size 5``: the server plays red's
    searched decisions and a person's (random legal) clicks to the end, and saves the record."""
    import http.client
    import json
    import signal

    proc = subprocess.Popen([sys.executable, "-m", "atlatl_marl", "play", "--blue", "human", "--red",
                             "mcts:rollouts=1000", "--size", "5", "--no-browser", "--records", str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = [proc.stdout.readline() for _ in range(3)]
        assert lines[0].startswith("human (blue) vs mcts:rollouts=1000 (red)")
        url = next(line.split()[1] for line in lines if line.startswith("open "))
        host_port, token = url.split("//")[1].split("/")[0], url.split("?token=")[1]

        def post(path, body):
            connection = http.client.HTTPConnection(host_port, timeout=120)
            connection.request("POST", path, body=json.dumps(body), headers={
                "X-Atlatl-Token": token, "Content-Type": "application/json", "Host": host_port})
            reply = connection.getresponse()
            view = json.loads(reply.read())
            connection.close()
            assert reply.status == 200, view
            return view

        rng = np.random.default_rng(0)
        connection = http.client.HTTPConnection(host_port, timeout=60)
        connection.request("GET", "/api/state", headers={"X-Atlatl-Token": token, "Host": host_port})
        view = json.loads(connection.getresponse().read())
        connection.close()
        ai_moves = 0
        while view["result"] is None:
            if view["player_on_move"] == "human":
                choices = [t["action"] for t in view["targets"]] + [0]
                view = post("/api/decide", {"action": int(rng.choice(choices)), "step": view["step"]})
            else:
                view = post("/api/advance", {"step": view["step"]})
                ai_moves += 1
        assert ai_moves > 0 and view["record"]
        assert os.path.exists(os.path.join(tmp_path, view["record"]))
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize("opponent", ["passive", "shootback", "flat-mc:rollouts=2", "mcts:rollouts=10"])
def test_the_envs_take_the_new_policies_as_their_opponent(opponent):
    from atlatl_marl.envs.make import lockstep_supports, make_vec_env
    from atlatl_marl.envs.single_agent import SingleAgentEnv

    env = SingleAgentEnv(size=3, opponent=opponent)
    obs, _ = env.reset(seed=1)
    done = False
    while not done:
        mask = env.action_masks()
        obs, reward, terminated, truncated, _ = env.step(int(np.flatnonzero(mask)[-1]))
        done = terminated or truncated
    # every one of them runs inside the lockstep vector env's kernel
    assert lockstep_supports(opponent) and not lockstep_supports("mcts:ms=5")  # a time budget is not repeatable
    vec = make_vec_env(2, seed=0, size=3, opponent=opponent)
    vec.reset()
    vec.step(np.zeros(2, dtype=np.int64))
    vec.close()
