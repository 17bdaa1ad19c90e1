"""The exact solver against a brute-force enumeration in plain Python, its bounds, and its play."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest
from conftest import TYPE_CODES, make_scenario
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from atlatl_marl.engine import rules
from atlatl_marl.engine.game import Game
from atlatl_marl.engine.source import ScenarioSource
from atlatl_marl.play.games import play_game, start_game
from policies import make_policy
from policies.search.exact import BestResponse, ExactSolver, solve, static_bounds
from policies.pass_agg import PassAgg
from policies.simple_ais import Shootback

# Tiny boards, each with a chance (a unit with two fire targets) or a city, or both.
BOARDS = {
    "2v1-city": (["#..", "..."], [("inf", "blue", 0, 1), ("inf", "blue", 2, 1), ("inf", "red", 1, 0)], 4),
    "1v2-rough": (["^.", ".#"], [("inf", "blue", 1, 1), ("inf", "red", 0, 0), ("inf", "red", 1, 0)], 4),
    "1v1-urban": (["..", "#."], [("inf", "blue", 0, 0), ("inf", "red", 1, 1)], 6),
    "2v2-line": (["....", "..#."], [("inf", "blue", 0, 0), ("inf", "blue", 0, 1), ("inf", "red", 2, 0),
                                    ("inf", "red", 3, 1)], 3),
    "2v1-weak": (["...", "#.."], [("inf", "blue", 0, 0, 60.0), ("inf", "blue", 2, 0), ("inf", "red", 1, 1, 80.0)],
                 4),
}


def tiny(name: str) -> Game:
    rows, units, phases = BOARDS[name]
    return Game(make_scenario(rows, units, max_phases=phases))


def rule_outcomes(state, rule: str):
    """The rule's decisions about the unit on move with their probabilities, read off the
    rule's definition: a uniform draw among several fire targets, else its one decision."""
    if rule == "passive":
        return [(0, 1.0)]
    u = state.unit_on_move
    targets = state.fire_targets(u)
    if len(targets) > 1:
        return [(state.action_towards(u, int(state.unit_hex[t])), 1.0 / len(targets)) for t in targets]
    player = PassAgg(seed=0) if rule == "pass-agg" else Shootback(seed=0)
    return [(player.act(state), 1.0)]


def _key(state) -> bytes:
    d = state.dynamic
    return b"".join(np.asarray(a).tobytes() for a in (d.unit_strength, d.unit_hex, d.unit_done, d.unit_skipped,
                                                          d.city_owner, d.clock))


def brute_force(state, me: int, rule: str, memo: dict | None = None) -> float:
    """The expected change of blue's score from ``state`` to the end, ``me`` choosing every
    unit-level decision (skips included) best for its side, the other side playing ``rule``
    (``optimal``: its best): every line of the game enumerated from the env's own decisions, no
    table; with ``memo`` (a dict), each position once, memoised on the whole position."""
    if state.unit_on_move < 0:
        return 0.0
    key = _key(state) if memo is not None else None
    if key is not None and key in memo:
        return memo[key]
    faction = state.faction_on_move
    if faction == me or rule == "optimal":
        values = []
        for action in state.legal_actions():
            child = state.clone()
            child.apply_action(int(action))
            values.append(child.score - state.score + brute_force(child, me, rule, memo))
        value = max(values) if faction == rules.BLUE else min(values)
    else:
        value = 0.0
        for action, p in rule_outcomes(state, rule):
            child = state.clone()
            child.apply_action(int(action))
            value += p * (child.score - state.score + brute_force(child, me, rule, memo))
    if key is not None:
        memo[key] = value
    return value


@lru_cache(maxsize=None)
def brute(name: str, me: int, rule: str) -> float:
    state = tiny(name).new_initial_state()
    return state.score + brute_force(state, me, rule)


@pytest.mark.parametrize("name", sorted(BOARDS))
def test_best_response_to_pass_agg_equals_brute_force(name):
    game = tiny(name)
    result = solve(game.new_initial_state())
    assert result.exact and result.low == result.high == result.value
    assert result.value == pytest.approx(brute(name, rules.BLUE, "pass-agg"), abs=1e-9)


@pytest.mark.parametrize("name", sorted(BOARDS))
def test_minimax_equals_brute_force(name):
    result = solve(tiny(name).new_initial_state(), opponent="optimal")
    assert result.exact
    assert result.value == pytest.approx(brute(name, rules.BLUE, "optimal"), abs=1e-9)


@pytest.mark.parametrize("rule", ["shootback", "passive"])
def test_other_rules_and_reds_best_response_equal_brute_force(rule):
    for name in ("2v1-city", "1v2-rough"):
        assert solve(tiny(name).new_initial_state(), opponent=rule).value == \
            pytest.approx(brute(name, rules.BLUE, rule), abs=1e-9)
    # red answering blue's Pass-Agg: red minimises blue's score
    assert solve(tiny("2v1-city").new_initial_state(), me=rules.RED).value == \
        pytest.approx(brute("2v1-city", rules.RED, "pass-agg"), abs=1e-9)


def test_the_value_orders_the_opponents():
    """Optimal red concedes no more than Pass-Agg does, and blue's best response to Pass-Agg is
    worth at least the minimax value."""
    for name in BOARDS:
        state = tiny(name).new_initial_state()
        assert solve(state, opponent="optimal").value <= solve(state).value + 1e-9


def test_a_spent_budget_gives_bounds_that_hold_the_value():
    source = ScenarioSource.of(size=3)
    game, _ = start_game(source, 2026, 3)
    state = game.new_initial_state()
    full = ExactSolver(game).solve(state)
    exact = full.value
    for budget in ({"nodes": 1}, {"nodes": full.nodes // 40}, {"nodes": full.nodes // 2}, {"seconds": 0.0}):
        cut = ExactSolver(game).solve(state, **budget)
        assert not cut.exact and cut.value is None
        assert cut.low <= exact <= cut.high
    assert "not exact" in str(cut)
    for opponent in ("optimal",):
        cut = ExactSolver(game, opponent=opponent).solve(state, nodes=20000)
        assert not cut.exact and cut.low <= cut.high
        # the tiny boards' minimax values lie in their bounds too
        small = tiny("2v2-line").new_initial_state()
        bounds = ExactSolver(small.game, opponent=opponent).solve(small, nodes=50)
        assert bounds.low <= brute("2v2-line", rules.BLUE, "optimal") <= bounds.high


def test_a_full_table_overwrites_entries_and_stays_exact():
    source = ScenarioSource.of(size=3)
    game, _ = start_game(source, 2026, 8)
    state = game.new_initial_state()
    roomy = ExactSolver(game).solve(state)
    cramped_solver = ExactSolver(game, memory_mb=0.1)
    cramped = cramped_solver.solve(state)
    assert cramped_solver.table.hashes.shape[0] == 1024 and cramped.evictions > 0
    assert cramped.exact and cramped.value == roomy.value
    assert cramped.table_bytes <= 0.1 * 2 ** 20


def play(policy, game, seed, games, red=None):
    scores = []
    for i in range(games):
        rng = np.random.default_rng([seed, i])
        blue = policy
        opponent = red if red is not None else PassAgg()
        blue.reset(rng)
        opponent.reset(rng)
        scores.append(play_game(game.new_initial_state(), blue, opponent).score)
    return np.array(scores)


def within_noise(scores, value, k=3.0):
    sem = scores.std(ddof=1) / math.sqrt(scores.size) if scores.std() > 0 else 0.0
    return abs(scores.mean() - value) <= k * sem + 1e-9


@pytest.mark.parametrize("name", ["2v1-city", "1v2-rough", "2v1-weak"])
def test_the_played_mean_agrees_with_the_expectation(name):
    game = tiny(name)
    value = solve(game.new_initial_state()).value
    scores = play(make_policy("best-response"), game, 7, 300)
    assert within_noise(scores, value)


def test_minimax_play_scores_the_value_against_its_own_minimax():
    game = tiny("2v2-line")
    value = solve(game.new_initial_state(), opponent="optimal").value
    scores = play(BestResponse(opponent="optimal"), game, 1, 3, red=BestResponse(opponent="optimal"))
    assert np.all(scores == value)  # both sides optimal, no chance: the value itself


def test_no_player_beats_the_optimum_on_its_board():
    """Over many small L = 3 boards, each player's mean stays below the board's optimum within
    noise, board by board and on average."""
    source = ScenarioSource.of(size=3)
    players = {"pass-agg": "pass-agg", "random": "random", "flat-mc": "flat-mc:rollouts=4"}
    boards = []
    for i in range(200):
        game, _ = start_game(source, 11, i)
        if game.num_units == 4:
            boards.append(game)
        if len(boards) == 12:
            break
    gaps = {name: [] for name in players}
    for b, game in enumerate(boards):
        optimum = solve(game.new_initial_state()).value
        best = play(BestResponse(), game, 100 + b, 30)
        assert within_noise(best, optimum, k=4.0)
        for name, spec in players.items():
            scores = play(make_policy(spec), game, 200 + b, 30)
            sem = scores.std(ddof=1) / math.sqrt(scores.size)
            assert scores.mean() <= optimum + 4.0 * sem + 1e-9, (name, b)
            gaps[name].append(scores.mean() - optimum)
    for name, g in gaps.items():
        g = np.array(g)
        assert g.mean() <= 3.0 * g.std(ddof=1) / math.sqrt(g.size) + 1e-9, name


def test_the_spec_and_its_options():
    policy = make_policy("best-response:opponent=optimal,memory=16,seconds=5")
    assert isinstance(policy, BestResponse) and policy.opponent == "optimal" and policy.seconds == 5.0
    with pytest.raises(ValueError, match="opponent must be one of"):
        make_policy("best-response:opponent=random")
    with pytest.raises(ValueError, match="memory"):
        make_policy("best-response:memory=0")


def test_the_policy_keeps_its_table_for_the_same_rules():
    game = tiny("2v1-city")
    policy = BestResponse()
    state = game.new_initial_state()
    policy.act(state)
    solver = policy._solver
    again = Game(game.scenario)  # another Game object, the same rules
    policy.act(again.new_initial_state())
    assert policy._solver is solver and solver.table.stats[1] > 0
    other = tiny("1v2-rough")
    policy.act(other.new_initial_state())
    assert policy._solver is not solver


def extreme_change(state, highest: bool, memo: dict) -> float:
    """The largest (or smallest) change of blue's score from ``state`` to the end over every line
    of play of both factions (each unit-level decision, skips included): what no bound may
    leave out, by enumeration."""
    if state.unit_on_move < 0:
        return 0.0
    key = _key(state)
    if key not in memo:
        values = []
        for action in state.legal_actions():
            child = state.clone()
            child.apply_action(action)
            values.append(child.score - state.score + extreme_change(child, highest, memo))
        memo[key] = max(values) if highest else min(values)
    return memo[key]


UNIT_TYPES = sorted(TYPE_CODES)


@st.composite
def tiny_games(draw):
    width, height = draw(st.sampled_from([(2, 2), (3, 2), (3, 3), (4, 2), (5, 1), (5, 2), (6, 1)]))
    rows = ["".join(draw(st.sampled_from("....^,##~")) for _ in range(width)) for _ in range(height)]
    hexes = draw(st.lists(st.integers(0, width * height - 1), min_size=2, max_size=3, unique=True))
    units = []
    for k, h in enumerate(hexes):
        faction = "blue" if k == 0 else ("red" if k == 1 else draw(st.sampled_from(["blue", "red"])))
        units.append((draw(st.sampled_from(UNIT_TYPES)), faction, h % width, h // width,
                      draw(st.sampled_from([100.0, 100.0, 75.0, 55.0]))))
    scenario = make_scenario(rows, units, max_phases=draw(st.integers(1, 4)),
                             city_score=draw(st.sampled_from([24.0, 7.5, -10.0])),
                             loss_penalty=draw(st.sampled_from([-1.0, -0.5, 0.5])))
    return Game(scenario, num_actions=draw(st.sampled_from([None, 19]))), draw(st.integers(0, 2**16))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tiny_games())
def test_the_static_bounds_hold_every_line_of_play(game_and_seed):
    """The solver cuts a position off on its static bounds, so they must hold over every line of
    play of both sides, from every position: checked against the enumerated extremes at the
    positions of a random line through tiny boards of every unit type, both action sets, city
    points of either sign and loss penalties of either sign."""
    game, seed = game_and_seed
    rng = np.random.default_rng(seed)
    state = game.new_initial_state()
    most, least = {}, {}
    while True:
        low, high = static_bounds(game.static, state.dynamic) if state.unit_on_move >= 0 else (0.0, 0.0)
        assert low <= extreme_change(state, False, least) <= extreme_change(state, True, most) <= high
        if state.unit_on_move < 0:
            break
        actions = state.legal_actions()
        state.apply_action(int(actions[rng.integers(len(actions))]))


@st.composite
def crowded_games(draw):
    """Tiny boards with up to three units a side, so that a faction's units act in many orders."""
    width, height = draw(st.sampled_from([(3, 2), (4, 2), (3, 3), (5, 2)]))
    rows = ["".join(draw(st.sampled_from("....^,#~")) for _ in range(width)) for _ in range(height)]
    hexes = draw(st.lists(st.integers(0, width * height - 1), min_size=3, max_size=5, unique=True))
    units = []
    for k, h in enumerate(hexes):
        faction = ("blue", "blue", "red")[k] if k < 3 else draw(st.sampled_from(["blue", "red"]))
        units.append((draw(st.sampled_from(UNIT_TYPES)), faction, h % width, h // width,
                      draw(st.sampled_from([100.0, 100.0, 60.0, 30.0]))))
    scenario = make_scenario(rows, units, max_phases=draw(st.integers(1, 3)),
                             city_score=draw(st.sampled_from([24.0, 7.5])),
                             loss_penalty=draw(st.sampled_from([-1.0, -0.5])))
    game = Game(scenario, num_actions=draw(st.sampled_from([None, None, 19])))
    return game, draw(st.sampled_from([(rules.BLUE, "pass-agg"), (rules.BLUE, "optimal"), (rules.RED, "pass-agg")]))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(crowded_games())
def test_the_solver_equals_a_memoised_brute_force_with_many_units(game_and_side):
    """Over boards where two or three units of a faction can act in many orders within a phase
    (the solver's faction-level actions and its table merge the orders), its value must be that
    of every order of unit-level decisions enumerated, skips included."""
    game, (me, rule) = game_and_side
    state = game.new_initial_state()
    expected = state.score + brute_force(state, me, rule, {})
    assert ExactSolver(game, me=me, opponent=rule).solve(state).value == pytest.approx(expected, abs=1e-9)


def test_the_players_benchmark_pairs_pits_scores_with_the_optimum_of_the_same_games(tmp_path, capsys):
    """``bench_exact.py players``: a player's gap to the optimum is its per-game scores less the
    boards' exact values, game by game; the games of another seed are refused."""
    import json

    from atlatl_marl.cli import main as atlatl
    from conftest import load_script

    bench = load_script("benchmarks", "bench_exact")
    optimum = tmp_path / "optimum.json"
    assert bench.main(["generated", "--size", "3", "--games", "4", "--seed", "11", "--no-play",
                       "--out", str(optimum)]) == 0
    values = [row["value"] for row in json.loads(optimum.read_text())["rows"]]
    for seed, name in ((11, "same.json"), (12, "other.json")):
        assert atlatl(["pit", "--blue", "pass-agg", "--red", "pass-agg", "--size", "3", "--games", "4", "--seed",
                       str(seed), "--scores", str(tmp_path / name), "--no-progress"]) == 0
    scores = json.loads((tmp_path / "same.json").read_text())["scores"]
    out = tmp_path / "gaps.json"
    assert bench.main(["players", "--optimum", str(optimum), str(tmp_path / "same.json"), "--out", str(out)]) == 0
    row = json.loads(out.read_text())["players"][0]
    gaps = np.array(scores) - np.array(values)
    assert row["blue"] == "pass-agg" and row["gap"] == pytest.approx(gaps.mean())
    assert row["gap_sem"] == pytest.approx(gaps.std(ddof=1) / 2.0) and row["gap"] <= 1e-9  # none beats it here
    with pytest.raises(SystemExit, match="not the games of"):
        bench.main(["players", "--optimum", str(optimum), str(tmp_path / "other.json")])
