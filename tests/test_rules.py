"""Table-driven tests of every rule in the spec, on small hand-made boards."""

from __future__ import annotations

import math

import numpy as np
import pytest

from atlatl_marl.engine import rules
from atlatl_marl.engine.game import Game
from atlatl_marl.engine.hexgrid import HexGrid, hex_centre, hex_distance
from atlatl_marl.engine.scenario import generate
from atlatl_marl.engine.state import GameDynamic, GameStatic, new_generated_game

from conftest import TERRAIN_CODES, TYPE_CODES, hex_of, make_scenario

# --- geometry -----------------------------------------------------------------------------

NEIGHBOUR_ROWS = [
    # (col, row) -> neighbours in direction order on a 5 x 5 map (col, row) or None
    ((2, 2), [(2, 1), (3, 1), (3, 2), (2, 3), (1, 2), (1, 1)]),
    ((1, 2), [(1, 1), (2, 2), (2, 3), (1, 3), (0, 3), (0, 2)]),
    ((0, 0), [None, None, (1, 0), (0, 1), None, None]),
    ((4, 4), [(4, 3), None, None, None, (3, 4), (3, 3)]),
    ((3, 4), [(3, 3), (4, 4), None, None, None, (2, 4)]),
]


@pytest.mark.parametrize("hex_, expected", NEIGHBOUR_ROWS)
def test_neighbour_table(hex_, expected):
    grid = HexGrid(5, 5)
    got = [grid.coords(n) if n >= 0 else None for n in grid.neighbours[grid.index(*hex_)]]
    assert got == expected


def test_neighbours_are_mutual_and_at_distance_one():
    grid = HexGrid(6, 5)
    for h in range(grid.size):
        for d, n in enumerate(grid.neighbours[h]):
            if n >= 0:
                assert grid.neighbours[n, (d + 3) % 6] == h
                assert abs(grid.distance[h, n] - 1.0) < 1e-12


def test_distance_last_bit_and_table_matches_formula():
    # A diagonal neighbour comes out one ulp under 1 with Atlatl's order of operations.
    xa, ya = hex_centre(0, 0)
    xb, yb = hex_centre(1, 0)
    assert hex_distance(xa, ya, xb, yb) == 0.9999999999999999
    assert hex_distance(*hex_centre(0, 0), *hex_centre(0, 1)) == 1.0
    grid = HexGrid(7, 6)
    for a in range(grid.size):
        for b in range(grid.size):
            assert grid.distance[a, b] == hex_distance(*hex_centre(*grid.coords(a)), *hex_centre(*grid.coords(b)))


def test_ring2_hexes_are_two_steps_away():
    grid = HexGrid(7, 7)
    centre = grid.index(3, 3)
    ring1 = set(grid.neighbours[centre])
    for n in grid.ring2[centre]:
        assert n >= 0 and n not in ring1 and n != centre
        assert any(n in grid.neighbours[m] for m in ring1)
        assert 1.7 < grid.distance[centre, n] <= 2.0
    assert len(set(grid.ring2[centre])) == 12


# --- movement -----------------------------------------------------------------------------

COST_ROWS = [(t, k, int(rules.MOVE_COST[t, k])) for t in range(4) for k in range(6)]


@pytest.mark.parametrize("unit_type,terrain,cost", COST_ROWS)
def test_entering_one_hex(unit_type, terrain, cost):
    """A unit next to a hex of each terrain can enter it iff the cost is at most 100."""
    code = {v: k for k, v in TERRAIN_CODES.items()}[terrain]
    type_code = {v: k for k, v in TYPE_CODES.items()}[unit_type]
    # unit at (0,1) clear; the hex to its north (0,0) has the terrain under test
    sc = make_scenario([code + "x", ".x", "xx"], [(type_code, "blue", 0, 1)])
    state = Game(sc).new_initial_state()
    targets = state.move_targets(0)
    assert (hex_of(sc, 0, 0) in targets) == (cost != rules.IMPASSABLE)


@pytest.mark.parametrize("unit,first,expected_ring2", [
    ("inf", ".", False),   # infantry: one hex only
    ("arm", ".", True),    # armour crosses two clear hexes (50 + 50)
    ("mech", ".", True),
    ("art", ".", True),
    ("arm", "^", False),   # rough costs 100: no further
    ("arm", ",", False),   # marsh costs 100
    ("art", ",", False),   # artillery cannot enter marsh at all
])
def test_two_hex_moves(unit, first, expected_ring2):
    # a single column: unit at (0,2), the next hex north (0,1) has terrain `first`, then (0,0) clear
    sc = make_scenario([".", first, "."], [(unit, "blue", 0, 2)])
    state = Game(sc).new_initial_state()
    targets = state.move_targets(0)
    assert (hex_of(sc, 0, 0) in targets) == expected_ring2


def test_occupied_hex_is_never_entered_nor_passed_through():
    sc = make_scenario([".", ".", "."], [("arm", "blue", 0, 2), ("inf", "blue", 0, 1)])
    state = Game(sc).new_initial_state()
    assert state.move_targets(0) == []
    sc = make_scenario([".", ".", "."], [("arm", "blue", 0, 2), ("inf", "red", 0, 1, 100)])
    assert Game(sc).new_initial_state().move_targets(0) == []


def test_move_search_order_is_breadth_first_in_direction_order():
    sc = make_scenario(["....."] * 5, [("arm", "blue", 2, 2)])
    game = Game(sc)
    state = game.new_initial_state()
    targets = state.move_targets(0)
    centre = hex_of(sc, 2, 2)
    assert targets[:6] == list(game.grid.neighbours[centre])
    assert set(targets[6:]) == set(game.grid.ring2[centre])
    # second ring in the order the first-ring hexes expand it
    expected = []
    seen = {centre, *targets[:6]}
    for parent in targets[:6]:
        for n in game.grid.neighbours[parent]:
            if n >= 0 and n not in seen:
                seen.add(n)
                expected.append(int(n))
    assert targets[6:] == expected


# --- combat -------------------------------------------------------------------------------

DAMAGE_ROWS = [
    (s, t, k, 100 * rules.FIREPOWER[s, t] * rules.TERRAIN_DAMAGE[t, k] * 0.5)
    for s in range(4) for t in range(4) for k in (rules.CLEAR, rules.ROUGH, rules.MARSH, rules.URBAN)
]


@pytest.mark.parametrize("shooter,target,terrain,expected", DAMAGE_ROWS)
def test_damage_table(shooter, target, terrain, expected):
    assert rules.fire_damage(100.0, shooter, target, terrain) == pytest.approx(expected, abs=0)


@pytest.mark.parametrize("shooter_type,target_type,target_terrain,damage", [
    ("inf", "inf", ".", 50.0),   # exactly 50 left: stays in play
    ("inf", "inf", "^", 25.0),   # rough halves damage to infantry
    ("inf", "inf", "#", 25.0),   # so does urban
    ("inf", "arm", ",", 50.0),   # marsh doubles damage to vehicles: 100*0.5*2*0.5
    ("arm", "arm", ".", 50.0),
    ("inf", "art", ".", 75.0),   # 100*1.5*0.5 -> 25 left: removed, 100 scored
    ("mech", "inf", ".", 37.5),
])
def test_fire_on_a_board(shooter_type, target_type, target_terrain, damage):
    sc = make_scenario([target_terrain, "."], [(shooter_type, "blue", 0, 1), (target_type, "red", 0, 0)])
    state = Game(sc).new_initial_state()
    assert state.unit_on_move == 0
    event = state.apply_action(1)  # direction 0: north
    assert event.kind == "fire"
    remaining = 100.0 - damage
    if remaining < rules.INEFFECTIVE_BELOW:
        assert event.killed and not state.unit_alive[1] and state.occupant[hex_of(sc, 0, 0)] == -1
        assert event.damage == 100.0  # remaining strength is added to what is scored
    else:
        assert not event.killed and state.unit_alive[1]
        assert state.unit_strength[1] == remaining
        assert event.damage == damage


@pytest.mark.parametrize("target_type,target_terrain,strength,scored", [
    ("inf", ".", 75.0, 75.0),     # 50 damage leaves 25 (< 50): 50 + the 25 left
    ("art", ".", 60.0, 75.0),     # 75 damage on 60: the whole hit, nothing left to add
    ("mech", ",", 56.25, 100.0),  # marsh doubles: 100 on 56.25
    ("art", ",", 100.0, 150.0),   # 150 on a full-strength unit
])
def test_a_kill_scores_the_whole_hit_plus_any_strength_left(target_type, target_terrain, strength, scored):
    # Atlatl adds max(strength left, 0) to the hit: a hit bigger than the unit is scored in full.
    sc = make_scenario([target_terrain, "."], [("inf", "blue", 0, 1), (target_type, "red", 0, 0, strength)],
                       loss_penalty=-2.0)
    state = Game(sc).new_initial_state()
    event = state.apply_action(1)
    assert event.killed and event.damage == scored and state.score == scored
    sc = make_scenario([target_terrain, "."], [(target_type, "blue", 0, 0, strength), ("inf", "red", 0, 1)],
                       loss_penalty=-2.0)
    state = Game(sc).new_initial_state()
    state.apply_action(0)  # blue skips; red fires north
    assert state.apply_action(1).killed and state.score == -2.0 * scored


def test_exactly_fifty_stays_and_below_fifty_goes():
    sc = make_scenario([".", ".", "."], [("inf", "blue", 0, 2), ("inf", "blue", 0, 0), ("inf", "red", 0, 1)],
                       max_phases=3)
    state = Game(sc).new_initial_state()
    state.apply_action(1)  # unit 0 fires north: 50 damage, exactly 50 left
    assert state.unit_alive[2] and state.unit_strength[2] == 50.0
    assert state.score == 50.0
    state.apply_action(4)  # unit 1 fires south: 50 more, 0 left (< 50): removed
    assert not state.unit_alive[2]
    assert state.score == 100.0


def test_loss_penalty_scores_blue_losses():
    sc = make_scenario([".", "."], [("inf", "blue", 0, 1), ("inf", "red", 0, 0)], loss_penalty=-2.0)
    state = Game(sc).new_initial_state()
    state.apply_action(0)  # blue skips: phase ends
    assert state.faction_on_move == rules.RED
    state.apply_action(4)  # red fires south at blue: 50 damage
    assert state.score == -100.0


def test_artillery_fires_two_hexes_away_and_infantry_does_not():
    sc = make_scenario([".", ".", "."], [("art", "blue", 0, 2), ("inf", "red", 0, 0)])
    game = Game(sc)
    assert game.num_actions == 19
    state = game.new_initial_state()
    assert state.fire_targets(0) == [1]
    mask = state.legal_action_mask()
    assert mask[7] == 1  # ring-2 index 0 is straight north, two rows up
    event = state.apply_action(7)
    assert event.kind == "fire" and event.damage == 50.0  # 100 * 1.0 * 1 * 0.5
    sc = make_scenario([".", ".", "."], [("inf", "blue", 0, 2), ("inf", "red", 0, 0)])
    assert Game(sc).new_initial_state().fire_targets(0) == []


def test_no_return_fire():
    sc = make_scenario([".", "."], [("inf", "blue", 0, 1), ("inf", "red", 0, 0)])
    state = Game(sc).new_initial_state()
    state.apply_action(1)
    assert state.unit_strength[0] == 100.0


# --- phases, cities, score ----------------------------------------------------------------

def test_phase_ends_when_every_unit_skipped_and_factions_alternate():
    sc = make_scenario(["...", "...", "..."], [("inf", "blue", 0, 0), ("inf", "blue", 2, 0), ("inf", "red", 1, 2)],
                       max_phases=4)
    state = Game(sc).new_initial_state()
    assert (state.faction_on_move, state.unit_on_move) == (rules.BLUE, 0)
    state.apply_action(0)
    assert (state.faction_on_move, state.unit_on_move, state.phases_complete) == (rules.BLUE, 1, 0)
    state.apply_action(0)
    assert (state.faction_on_move, state.unit_on_move, state.phases_complete) == (rules.RED, 2, 1)


def test_skipped_units_are_revisited_after_an_action():
    sc = make_scenario(["...", "...", "..."], [("inf", "blue", 0, 0), ("inf", "blue", 2, 0), ("inf", "red", 1, 2)])
    state = Game(sc).new_initial_state()
    state.apply_action(0)  # skip unit 0
    assert state.unit_on_move == 1
    state.apply_action(4)  # unit 1 moves
    assert state.unit_on_move == 0  # unit 0 is asked again
    state.apply_action(0)
    assert state.faction_on_move == rules.RED  # unit 1 has moved: phase over


def test_city_kept_after_leaving_until_enemy_stands_on_it():
    sc = make_scenario(["#..", "...", "..."], [("inf", "blue", 0, 0), ("inf", "red", 2, 2)], max_phases=6)
    state = Game(sc).new_initial_state()
    city = hex_of(sc, 0, 0)
    assert state.city_owner[city] == rules.BLUE  # occupied at the start
    state.apply_action(3)  # blue moves south, off the city
    assert state.phases_complete == 1 and state.city_owner[city] == rules.BLUE
    assert state.score == 24.0
    state.apply_action(0)  # red skips
    assert state.score == 48.0 and state.city_owner[city] == rules.BLUE


def test_city_changes_hands_at_phase_end():
    sc = make_scenario(["#.", ".."], [("inf", "red", 1, 0)], max_phases=2, initial_city_owner=rules.BLUE)
    state = Game(sc).new_initial_state()
    # blue has no units: its phase ends at once (+24 for the blue city)
    assert state.faction_on_move == rules.RED and state.score == 24.0
    state.apply_action(6)  # direction 5 (NW) of odd column 1 is (0, 0): onto the city
    assert state.city_owner[hex_of(sc, 0, 0)] == rules.RED
    assert state.score == 0.0  # +24 then -24


def test_city_score_is_shared_between_cities():
    sc = make_scenario(["#.#"], [("inf", "blue", 0, 0), ("inf", "blue", 2, 0)], max_phases=1, city_score=24.0)
    state = Game(sc).new_initial_state()
    state.apply_action(0)
    state.apply_action(0)
    assert state.is_terminal() and state.score == 24.0  # 12 + 12


def test_game_ends_after_max_phases_even_without_units():
    sc = make_scenario(["#", "."], [("inf", "red", 0, 0)], max_phases=5)
    state = Game(sc).new_initial_state()
    while not state.is_terminal():
        state.apply_action(0)
    assert state.phases_complete == 5 and state.unit_on_move == -1
    assert state.score == -24.0 * 5
    with pytest.raises(ValueError):
        state.apply_action(0)


def test_illegal_action_raises_and_changes_nothing():
    sc = make_scenario(["~", "."], [("inf", "blue", 0, 1)])
    state = Game(sc).new_initial_state()
    before = state.clone()
    with pytest.raises(ValueError):
        state.apply_action(1)  # water to the north
    assert np.array_equal(before.unit_hex, state.unit_hex) and before.score == state.score


def test_clone_is_independent():
    sc = make_scenario(["..", ".."], [("inf", "blue", 0, 0), ("inf", "red", 1, 1)])
    state = Game(sc).new_initial_state()
    copy = state.clone()
    state.apply_action(state.legal_actions()[-1])
    assert not np.array_equal(copy.unit_hex, state.unit_hex) or copy.score != state.score
    assert copy.unit_on_move == 0


def test_faction_strength_posture_input():
    sc = make_scenario(["...."], [("inf", "blue", 0, 0, 60), ("inf", "blue", 1, 0, 70.5), ("inf", "red", 3, 0)])
    state = Game(sc).new_initial_state()
    assert state.faction_strength(rules.BLUE) == 130.5
    assert state.faction_strength(rules.RED) == 100.0
    assert math.isfinite(state.faction_strength(rules.RED))


def test_city_score_of_a_phase_is_summed_before_it_is_added():
    """Seven cities are worth 24/7 each; Atlatl adds each phase's sum, not each city in turn,
    and after three phases the two orders differ in the last bit."""
    sc = make_scenario(["#######", "......."], [("inf", "blue", c, 0) for c in range(6)], max_phases=3,
                       city_score=24.0, loss_penalty=-1.0)
    state = Game(sc).new_initial_state()
    while not state.is_terminal():
        state.apply_action(0)
    each = 24.0 / 7
    phase_sum, by_phase, by_city = 0.0, 0.0, 0.0
    for _ in range(6):
        phase_sum += each
    for _ in range(3):
        by_phase += phase_sum
        for _ in range(6):
            by_city += each
    assert by_phase != by_city  # the test can tell the two orders apart
    assert state.score == by_phase


# --- the game's named tuples and their builder ---------------------------------------------

@pytest.mark.parametrize("size,seed", [(3, 0), (5, 7), (8, 2)])
def test_a_board_built_inside_a_kernel_is_the_generated_scenarios_game(size, seed):
    """state.new_generated_game (the compiled loops' board) builds what Game(generate(L, rng))
    and its initial state hold, field by field, from the same draws."""
    want = Game(generate(size, np.random.default_rng(seed)))
    grid = want.grid
    static, dynamic = new_generated_game(size, np.random.default_rng(seed), grid.neighbours, grid.action_hexes,
                                         grid.distance, want.num_actions)
    assert isinstance(static, GameStatic) and isinstance(dynamic, GameDynamic)
    for name, value in zip(GameStatic._fields, want.static):
        assert np.array_equal(getattr(static, name), value) and type(getattr(static, name)) is type(value), name
    for name, value in zip(GameDynamic._fields, want.new_initial_state().dynamic):
        got = getattr(dynamic, name)
        assert got.dtype == value.dtype and np.array_equal(got, value), name


def test_static_scalars_are_typed_and_shared_out():
    sc = make_scenario(["#.#", "..."], [("inf", "blue", 1, 1)], max_phases=6, city_score=24.0, loss_penalty=-2.0)
    static = Game(sc, num_actions=19).static
    assert (static.max_phases, static.city_score_each, static.loss_penalty, static.num_actions) == (6, 12.0, -2.0, 19)
    assert [type(v) for v in static[7:]] == [int, float, float, int]
