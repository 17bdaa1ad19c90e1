"""Property tests: invariants at every step of random games, and whole-game determinism."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from atlatl_marl.engine import rules
from atlatl_marl.play import ScenarioSource, pit, play_game, start_game
from atlatl_marl.engine.game import Game
from atlatl_marl.engine.scenario import Scenario, UnitSpec, generate
from policies import make_policy


def check_invariants(state):
    game = state.game
    occupied = state.occupant >= 0
    # occupancy and the unit table agree, one unit per hex
    for u in range(game.num_units):
        if state.unit_alive[u]:
            assert state.occupant[state.unit_hex[u]] == u
            assert state.unit_strength[u] >= rules.INEFFECTIVE_BELOW or state.unit_strength[u] == game.scenario.units[u].strength
            assert rules.MOVE_COST[game.unit_type[u], game.terrain[state.unit_hex[u]]] != rules.IMPASSABLE
        else:
            assert state.unit_hex[u] == -1
    assert occupied.sum() == state.unit_alive.sum()
    # cities keep an owner once taken; non-city hexes have none
    non_city = np.ones(game.grid.size, dtype=bool)
    non_city[game.city_hexes] = False
    assert (state.city_owner[non_city] == rules.NEUTRAL).all()
    # the unit on move belongs to the faction on move and can act; the mask offers skip
    if state.is_terminal():
        assert state.unit_on_move == -1 and not state.legal_action_mask().any()
    else:
        u = state.unit_on_move
        assert game.unit_faction[u] == state.faction_on_move and state.can_act(u) and not state.unit_skipped[u]
        mask = state.legal_action_mask()
        assert mask.dtype == np.int8 and mask[0] == 1 and mask.sum() >= 2
        assert 0 <= state.phases_complete < game.max_phases


random_scenarios = st.builds(
    lambda size, seed: generate(size, seed),
    st.integers(min_value=3, max_value=9), st.integers(min_value=0, max_value=2**32 - 1))


@st.composite
def mixed_scenarios(draw):
    """Small boards of every terrain and unit type, to reach rules the generator never uses."""
    width = draw(st.integers(2, 6))
    height = draw(st.integers(2, 6))
    terrain = draw(st.lists(st.sampled_from(range(6)), min_size=width * height, max_size=width * height))
    n = draw(st.integers(0, min(8, width * height)))
    hexes = draw(st.lists(st.integers(0, width * height - 1), min_size=n, max_size=n, unique=True))
    units = []
    for h in hexes:
        t = draw(st.sampled_from(range(4)))
        if rules.MOVE_COST[t, terrain[h]] == rules.IMPASSABLE:
            continue
        strength = draw(st.sampled_from([50.0, 62.5, 100.0]))
        units.append(UnitSpec(t, draw(st.sampled_from([0, 1])), strength, h))
    return Scenario(width, height, tuple(terrain), tuple(units), draw(st.integers(1, 12)),
                    24.0, draw(st.sampled_from([-1.0, -2.0])), draw(st.sampled_from([-1, 0, 1])))


@settings(max_examples=40, deadline=None)
@given(scenario=st.one_of(random_scenarios, mixed_scenarios()), seed=st.integers(0, 2**32 - 1),
       blue=st.sampled_from(["pass-agg", "random", "random-uniform"]),
       red=st.sampled_from(["pass-agg", "random", "random-uniform"]))
def test_invariants_hold_at_every_step(scenario, seed, blue, red):
    state = Game(scenario).new_initial_state()
    players = (make_policy(blue, seed), make_policy(red, seed + 1))
    check_invariants(state)
    total = state.score  # phases with no decision can end before the first one
    steps = 0
    while not state.is_terminal():
        action = players[state.faction_on_move].act(state)
        assert state.legal_action_mask()[action] == 1
        before = state.score
        event = state.apply_action(action)
        assert event.score_delta == state.score - before
        total += event.score_delta
        check_invariants(state)
        steps += 1
        assert steps < 10_000
    assert abs(total - state.score) < 1e-9


@settings(max_examples=15, deadline=None)
@given(size=st.integers(3, 8), seed=st.integers(0, 2**31))
def test_whole_game_is_determined_by_the_seed(size, seed):
    def run():
        game, rng = start_game(ScenarioSource(size=size), seed, 0)
        record = play_game(game.new_initial_state(), make_policy("random", rng),
                           make_policy("pass-agg", rng), record=True)
        return record.score, [(e.kind, e.unit, e.action, e.to_hex) for e in record.events]

    assert run() == run()


def test_pit_is_the_same_whatever_the_worker_count():
    source = ScenarioSource(size=4)
    one = pit("random", "pass-agg", source, 60, seed=9, workers=1, progress=False, chunk=7)
    two = pit("random", "pass-agg", source, 60, seed=9, workers=2, progress=False, chunk=5)
    assert np.array_equal(one.scores, two.scores)
    other = pit("random", "pass-agg", source, 60, seed=10, workers=1, progress=False)
    assert not np.array_equal(one.scores, other.scores)
