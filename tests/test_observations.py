"""Observations: the global planes, and the paper's localized 18 x 7 x 7 window.

Hand-made boards come from ``conftest.make_scenario``; expected values are written out from the
paper's formula and the rules' hex geometry, not read back from the implementation.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pettingzoo.test import api_test

import atlatl_marl
from atlatl_marl import observations as obs
from atlatl_marl.engine import rules
from atlatl_marl.engine.hexgrid import HexGrid
from atlatl_marl.engine.game import Game
from atlatl_marl.observations import DecayProfile
from atlatl_marl.engine.scenario import generate, load_scenario
from conftest import hex_of, make_scenario

PLAYABLE_SAMPLES = ("2v1-5x5", "3v3-3x3c", "atomic-city", "column-5x5-water", "harder",
                    "mobile-defense", "solver4x4")
WINDOW = HexGrid(obs.LOCAL_SIZE, obs.LOCAL_SIZE)  # the window as a board of its own


def flat(cell):
    return cell[0] * obs.LOCAL_SIZE + cell[1]


def playout(game: Game, seed: int, every: int = 1):
    """States of one random legal playout (each non-terminal state, then the terminal one)."""
    rng = np.random.default_rng(seed)
    state = game.new_initial_state()
    k = 0
    while not state.is_terminal():
        if k % every == 0:
            yield state
        state.apply_action(int(rng.choice(state.legal_actions())))
        k += 1
    yield state


def sample_games(samples):
    return [Game(load_scenario(os.path.join(samples, f"{name}.scn"))) for name in PLAYABLE_SAMPLES]


# --- shape and dtype --------------------------------------------------------------------------

@pytest.mark.parametrize("size", range(3, 17))
def test_shapes_on_generated_boards(size):
    game = Game(generate(size, size))
    for state in playout(game, size, every=7):
        for faction in (rules.BLUE, rules.RED):
            g = obs.global_observation(state, faction)
            lo = obs.local_observation(state, faction)
            assert g.shape == (18, size, size) and g.dtype == np.float32
            assert lo.shape == obs.LOCAL_SHAPE == (18, 7, 7) and lo.dtype == np.float32
            assert np.all(lo <= 1.0)


def test_shapes_on_sample_files(samples):
    for game in sample_games(samples):
        for state in playout(game, 1, every=3):
            lo = obs.local_observation(state, state.faction_on_move)
            assert lo.shape == (18, 7, 7) and lo.dtype == np.float32
            assert obs.global_observation(state, 0).shape == (18, game.height, game.width)


# --- the local frame: neighbours, parity, edges ------------------------------------------------

def test_published_neighbour_cells():
    # the centre (3, 3) sits in an odd window column: the odd-column offsets of the rules
    assert obs.LOCAL_NEIGHBOUR_CELLS == ((2, 3), (3, 4), (4, 4), (4, 3), (4, 2), (3, 2))
    assert obs.LOCAL_ACTION_CELLS[:6] == obs.LOCAL_NEIGHBOUR_CELLS
    assert obs.LOCAL_ACTION_CELLS[6:] == ((1, 3), (2, 4), (2, 5), (3, 5), (4, 5), (5, 4),
                                          (5, 3), (5, 2), (4, 1), (3, 1), (2, 1), (2, 2))
    # and they are the centre's neighbours when the window is read as a hex board
    centre = flat(obs.LOCAL_CENTRE)
    assert [flat(c) for c in obs.LOCAL_NEIGHBOUR_CELLS] == WINDOW.neighbours[centre].tolist()
    assert [flat(c) for c in obs.LOCAL_ACTION_CELLS[6:]] == WINDOW.ring2[centre].tolist()


@pytest.mark.parametrize("width, height, col, row, present", [
    (4, 4, 1, 1, {0, 1, 2, 3, 4, 5}),  # odd column, inside
    (4, 4, 2, 2, {0, 1, 2, 3, 4, 5}),  # even column, inside
    (4, 4, 0, 0, {2, 3}),  # corner, even column
    (4, 4, 3, 0, {3, 4, 5}),  # corner, odd column
    (4, 4, 0, 3, {0, 1, 2}),  # corner, even column
    (4, 4, 3, 3, {0, 5}),  # corner, odd column
    (5, 5, 2, 0, {2, 3, 4}),  # top edge, even column
    (5, 5, 1, 0, {1, 2, 3, 4, 5}),  # top edge, odd column
    (5, 5, 1, 4, {0, 1, 5}),  # bottom edge, odd column
    (1, 1, 0, 0, set()),
    (1, 3, 0, 1, {0, 3}),
])
def test_neighbours_land_on_the_published_cells(width, height, col, row, present):
    grid = HexGrid(width, height)
    centre = grid.index(col, row)
    frame = obs.build_frame(width, height, centre)
    assert frame.cell[centre] == flat(obs.LOCAL_CENTRE)
    found = set()
    for d in range(6):
        n = grid.neighbours[centre, d]
        if n >= 0:
            found.add(d)
            assert frame.cell[n] == flat(obs.LOCAL_NEIGHBOUR_CELLS[d]), d
        else:  # no hex of the board lands on an off-board neighbour's cell
            assert flat(obs.LOCAL_NEIGHBOUR_CELLS[d]) not in frame.cell.tolist()
    assert found == present


@settings(max_examples=60, deadline=None)
@given(width=st.integers(1, 12), height=st.integers(1, 12), data=st.data())
def test_window_keeps_hex_adjacency(width, height, data):
    """Read as a 7 x 7 hex board (column 0 even), the window has the board's neighbourhoods."""
    grid = HexGrid(width, height)
    centre = data.draw(st.integers(0, grid.size - 1))
    frame = obs.build_frame(width, height, centre)
    inner = np.flatnonzero(frame.cell >= 0)
    assert len(set(frame.cell[inner].tolist())) == inner.size  # one hex a cell
    for h in inner:
        for d in range(6):
            n = grid.neighbours[h, d]
            if n >= 0 and frame.cell[n] >= 0:
                assert WINDOW.neighbours[frame.cell[h], d] == frame.cell[n]
    # the inner 5 x 5 holds every hex within two steps of the centre
    for n in grid.action_hexes[centre]:
        if n >= 0:
            assert frame.cell[n] >= 0


def test_legal_channel_agrees_with_the_action_mask(samples):
    games = sample_games(samples) + [Game(generate(size, size)) for size in (3, 6, 9)]
    checked = 0
    for game in games:
        for state in playout(game, 2):
            if state.is_terminal():
                continue
            mask = state.legal_action_mask()
            local = obs.local_observation(state, state.faction_on_move)
            legal = local[obs.CH_LEGAL]
            for k in range(game.num_actions - 1):
                assert legal[obs.LOCAL_ACTION_CELLS[k]] == mask[k + 1], (game.scenario.name, k)
                checked += 1
            # legal targets are at most two steps away: nothing else is marked
            expected = np.zeros((7, 7), dtype=np.float32)
            for k in range(game.num_actions - 1):
                expected[obs.LOCAL_ACTION_CELLS[k]] = mask[k + 1]
            assert np.array_equal(legal, expected)
            assert local[obs.CH_ON_MOVE].sum() == 1 and local[obs.CH_ON_MOVE][obs.LOCAL_CENTRE] == 1
    assert checked > 1000


# --- the perimeter ----------------------------------------------------------------------------

def test_a_board_inside_the_window_has_an_empty_perimeter():
    sc = make_scenario(["...", ".#.", "..."], [("inf", "blue", 1, 1), ("inf", "red", 0, 0, 70.0)])
    state = Game(sc).new_initial_state()
    local = obs.local_observation(state, rules.BLUE)
    rows, cols = zip(*obs.PERIMETER_CELLS)
    assert not local[:, rows, cols].any()
    # and the inner window is the board, hex for hex
    planes = obs.hex_planes(state, rules.BLUE)
    frame = obs.local_frame(3, 3, hex_of(sc, 1, 1))
    assert np.all(frame.cell >= 0)
    assert np.array_equal(local.reshape(18, 49)[:, frame.cell], planes)
    assert local[obs.CH_ENEMY_STRENGTH][2, 2] == pytest.approx(0.7)  # (0, 0) is dcol -2, dy2 -3


def paper_w(d):
    """The paper's formula as printed, floored at 0.01 (written out independently)."""
    if d <= 3:
        return 1.0
    if d < 7:
        return 1 - 0.9 * (d - 3) / (7 - 3)
    if d < 100:
        return max(0.1 - 0.9 * (d - 7) / (100 - 7), 0.01)
    return 0.01


def test_hand_computed_sector_sums():
    # 11 x 11 clear board, blue at (5, 5); red units at known bearings and distances
    rows = ["." * 11] * 11
    units = [("inf", "blue", 5, 5),
             ("inf", "red", 5, 0),  # due north, 5 rows: d = 5, sector 0 -> cell (0, 3)
             ("inf", "red", 5, 1, 50.0),  # due north, d = 4: same sector, half strength
             ("inf", "red", 9, 5),  # due east (same column parity): d = 4 * sqrt(3)/2, sector 6
             ("inf", "red", 7, 2, 80.0),  # dcol 2, 3 rows up: bearing 30, d = sqrt(12), sector 2
             ("inf", "red", 5, 10, 60.0)]  # due south, d = 5: sector 12 -> cell (6, 3)
    state = Game(make_scenario(rows, units)).new_initial_state()
    assert state.unit_on_move == 0
    enemy = obs.local_observation(state, rules.BLUE)[obs.CH_ENEMY_STRENGTH]
    expected = np.zeros((7, 7))
    expected[0, 3] = 1.0 * paper_w(5) + 0.5 * paper_w(4)  # 0.55 + 0.3875
    expected[3, 6] = paper_w(2 * math.sqrt(3))
    expected[0, 5] = 0.8 * paper_w(math.sqrt(12))
    expected[6, 3] = 0.6 * paper_w(5)
    assert expected[0, 3] == pytest.approx(0.9375)
    np.testing.assert_allclose(enemy, expected, rtol=1e-6, atol=1e-7)
    assert obs.PERIMETER_CELLS[0] == (0, 3) and obs.PERIMETER_CELLS[2] == (0, 5)
    assert obs.PERIMETER_CELLS[6] == (3, 6) and obs.PERIMETER_CELLS[12] == (6, 3)


def test_cells_are_clipped_at_one():
    rows = ["." * 11] * 11
    units = [("inf", "blue", 5, 5), ("inf", "red", 5, 0), ("inf", "red", 5, 1)]  # 0.55 + 0.775
    state = Game(make_scenario(rows, units)).new_initial_state()
    local = obs.local_observation(state, rules.BLUE)
    assert local[obs.CH_ENEMY_STRENGTH][0, 3] == 1.0
    assert local[obs.CH_TERRAIN + rules.CLEAR].max() == 1.0  # the clear hexes of a sector add up
    planes = np.full((1, 121), 0.4, dtype=np.float32)
    folded = obs.localize(planes, 11, 11, hex_of(state.game.scenario, 5, 5))
    assert folded.max() == 1.0 and folded[0][obs.LOCAL_CENTRE] == pytest.approx(0.4)


@settings(max_examples=80, deadline=None)
@given(width=st.integers(1, 25), height=st.integers(1, 25), sectors=st.sampled_from(obs.SECTOR_RULES),
       data=st.data())
def test_one_hex_lands_in_one_cell_with_its_weight(width, height, sectors, data):
    size = width * height
    centre = data.draw(st.integers(0, size - 1))
    h = data.draw(st.integers(0, size - 1))
    value = data.draw(st.floats(0.01, 1.0))
    planes = np.zeros((1, size), dtype=np.float32)
    planes[0, h] = value
    folded = obs.localize(planes, width, height, centre, sectors=sectors)[0]
    grid = HexGrid(width, height)
    d = grid.distance[centre, h]
    nonzero = np.argwhere(folded != 0)
    assert len(nonzero) == 1
    cell = tuple(nonzero[0])
    if cell in obs.PERIMETER_CELLS:
        assert folded[cell] == pytest.approx(value * paper_w(d), rel=1e-5)
        # the bearing, from the rules' hex centres, points into the cell's sector
        dx = (grid.centre_x[h] - grid.centre_x[centre]) / 6 * math.sqrt(3)
        dy = (grid.centre_y[h] - grid.centre_y[centre]) / 2
        bearing = math.degrees(math.atan2(dx, -dy)) % 360
        k = obs.PERIMETER_CELLS.index(cell)
        if sectors == "equal":
            gap = abs((bearing - 15 * k + 180) % 360 - 180)
            assert gap <= 7.5 + 1e-9
        else:
            gaps = np.abs((bearing - obs.PERIMETER_BEARINGS + 180) % 360 - 180)
            assert gaps[k] == pytest.approx(gaps.min())
    else:
        assert folded[cell] == pytest.approx(value)
        assert d <= 3  # the inner window is within three hex widths


def test_perimeter_bearings_of_the_window():
    # straight up, and the cells that lie on the 30-degree lines of hex geometry
    b = dict(zip(obs.PERIMETER_CELLS, obs.PERIMETER_BEARINGS))
    for cell, bearing in [((0, 3), 0), ((0, 5), 30), ((2, 6), 60), ((5, 6), 120), ((6, 5), 150),
                          ((6, 3), 180), ((3, 0), 360 - math.degrees(math.atan2(1.5 * math.sqrt(3), 0.5))), ((0, 1), 330)]:
        assert b[cell] == pytest.approx(bearing, abs=1e-4)


# --- the decay profile ------------------------------------------------------------------------

@pytest.mark.parametrize("profile, d, w", [
    (obs.PAPER_DECAY, 0.0, 1.0),
    (obs.PAPER_DECAY, 3.0, 1.0),
    (obs.PAPER_DECAY, 5.0, 0.55),
    (obs.PAPER_DECAY, 7.0, 0.1),
    (obs.PAPER_DECAY, 10.0, 0.1 - 0.9 * 3 / 93),
    (obs.PAPER_DECAY, 7 + 93 / 9, 0.01),  # the printed piece crosses zero: floored
    (obs.PAPER_DECAY, 99.9, 0.01),
    (obs.PAPER_DECAY, 100.0, 0.01),
    (obs.PAPER_DECAY, 1e6, 0.01),
    (obs.CONTINUOUS_DECAY, 7.0, 0.1),
    (obs.CONTINUOUS_DECAY, 53.5, 0.055),
    (obs.CONTINUOUS_DECAY, 100.0, 0.01),
    (obs.CONTINUOUS_DECAY, 500.0, 0.01),
])
def test_decay_values(profile, d, w):
    assert profile(d) == pytest.approx(w, abs=1e-12)


def test_the_printed_formula_without_its_floor():
    printed = DecayProfile("printed", obs.PAPER_DECAY.breakpoints, obs.PAPER_DECAY.pieces)
    assert printed(7 + 93 / 9) == pytest.approx(0.0, abs=1e-12)
    assert printed(100 - 1e-9) == pytest.approx(-0.8, abs=1e-9)
    assert printed(100.0) == 0.01  # the jump at 100 belongs to the last piece
    assert obs.CONTINUOUS_DECAY(100 - 1e-9) == pytest.approx(0.01, abs=1e-9)  # no jump


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0, 500), min_size=2, max_size=20))
def test_decay_is_non_increasing_and_bounded(ds):
    ds = np.sort(np.array(ds))
    for profile in (obs.PAPER_DECAY, obs.CONTINUOUS_DECAY):
        w = profile(ds)
        assert np.all(np.diff(w) <= 1e-12)
        assert np.all((w >= 0.01 - 1e-12) & (w <= 1.0))


def test_profiles_from_lists_and_without_breakpoints():
    flat = DecayProfile("flat", [], [[0.5, 0.5]])
    assert flat(0.0) == flat(1e3) == 0.5
    ramp = DecayProfile("ramp", [1, 3], [(1, 1), (1, 0), (0, 0)])
    assert ramp.breakpoints == (1.0, 3.0) and ramp(2.0) == pytest.approx(0.5)
    sc = make_scenario(["." * 9] * 9, [("inf", "blue", 4, 4), ("inf", "red", 4, 0)])  # north, d = 4
    state = Game(sc).new_initial_state()
    view = obs.local_observation(state, rules.BLUE, profile=flat)
    assert view[obs.CH_ENEMY_STRENGTH][0, 3] == pytest.approx(0.5)  # hashable: it keys the cache


@pytest.mark.parametrize("breakpoints, pieces", [
    ((3.0,), ((1.0, 1.0),)),  # too few pieces
    ((3.0, 3.0), ((1.0, 1.0), (1.0, 0.5), (0.5, 0.5))),  # not increasing
    ((3.0,), ((1.0, 0.5), (0.5, 0.5))),  # unbounded first piece that is not constant
])
def test_bad_profiles_are_refused(breakpoints, pieces):
    with pytest.raises(ValueError):
        DecayProfile("bad", breakpoints, pieces)


# --- constant channels, centring, options ---------------------------------------------------

def test_constant_channels():
    sc = make_scenario(["...", "...", "..."], [("inf", "blue", 0, 1), ("inf", "red", 1, 1)])
    state = Game(sc).new_initial_state()
    assert state.apply_action(1 + 2).kind == "fire"  # blue fires south-east: 50 damage
    assert state.faction_on_move == rules.RED and state.score == 50.0
    phase = obs.PHASE_DECAY ** state.phases_complete
    paper = obs.local_observation(state, rules.RED, unit=1)
    kept = obs.local_observation(state, rules.RED, unit=1, constant_channels="constant")
    assert np.all(kept[obs.CH_PHASE] == np.float32(phase))
    assert np.all(kept[obs.CH_SCORE] == np.float32(-0.05))  # red's side
    # the paper's processing: the value on the board hexes of the window, zero off the board
    frame = obs.local_frame(3, 3, hex_of(sc, 1, 1))
    on_board = np.zeros(49, dtype=bool)
    on_board[frame.cell[frame.cell >= 0]] = True
    assert np.all(paper[obs.CH_PHASE].ravel()[on_board] == np.float32(phase))
    assert not paper[obs.CH_PHASE].ravel()[~on_board].any()
    np.testing.assert_array_equal(paper[:obs.CH_PHASE], kept[:obs.CH_PHASE])


def test_constant_phase_saturates_on_a_big_board():
    state = Game(generate(16, 3)).new_initial_state()
    local = obs.local_observation(state, rules.BLUE)
    rows, cols = zip(*obs.PERIMETER_CELLS)
    assert local[obs.CH_PHASE][rows, cols].max() == 1.0  # sums of weights, clipped


def test_default_centre_and_named_units():
    sc = make_scenario(["....."] * 5, [("inf", "blue", 1, 1), ("inf", "blue", 3, 3), ("inf", "red", 4, 0)])
    game = Game(sc)
    state = game.new_initial_state()
    assert obs.default_centre_unit(state, rules.BLUE) == state.unit_on_move == 0
    assert obs.default_centre_unit(state, rules.RED) == 2  # not on move: first effective unit
    red_view = obs.local_observation(state, rules.RED)
    assert red_view[obs.CH_OWN_STRENGTH][obs.LOCAL_CENTRE] == 1.0
    assert not red_view[obs.CH_ON_MOVE].any()  # blue's unit on move is not marked for red
    second = obs.local_observation(state, rules.BLUE, unit=1)
    assert second[obs.CH_OWN_STRENGTH][obs.LOCAL_CENTRE] == 1.0
    assert second[obs.CH_ON_MOVE].sum() == 1 and second[obs.CH_ON_MOVE][obs.LOCAL_CENTRE] == 0
    state.unit_alive[2] = False
    state.occupant[state.unit_hex[2]] = -1
    state.unit_hex[2] = -1
    with pytest.raises(ValueError):
        obs.local_observation(state, rules.BLUE, unit=2)
    # no effective unit: the middle hex of the board
    assert obs.default_centre_unit(state, rules.RED) == -1
    alone = obs.local_observation(state, rules.RED)
    assert alone[obs.CH_TERRAIN + rules.CLEAR][obs.LOCAL_CENTRE] == 1.0
    frame = obs.local_frame(5, 5, hex_of(sc, 2, 2))
    assert alone[obs.CH_OWN_STRENGTH].sum() == 0
    assert np.array_equal(alone.reshape(18, 49)[:, frame.cell[frame.cell >= 0]],
                          obs.hex_planes(state, rules.RED)[:, frame.cell >= 0].clip(max=1))


def reference_planes(state, faction):
    """The channel table of the module docstring, written out hex by hex from the public API."""
    game = state.game
    planes = np.zeros((18, game.grid.size), dtype=np.float32)
    for h in range(game.grid.size):
        t = int(game.terrain[h])
        if t != rules.UNUSED:
            planes[obs.CH_TERRAIN + t, h] = 1
        planes[obs.CH_PHASE, h] = 0.9 ** state.phases_complete
        planes[obs.CH_SCORE, h] = (state.score if faction == rules.BLUE else -state.score) / 1000
        if t == rules.URBAN and state.city_owner[h] != rules.NEUTRAL:
            planes[obs.CH_OWN_CITY if state.city_owner[h] == faction else obs.CH_ENEMY_CITY, h] = 1
    for u in range(game.num_units):
        if state.unit_alive[u]:
            h = state.unit_hex[u]
            own = game.unit_faction[u] == faction
            planes[obs.CH_OWN_STRENGTH if own else obs.CH_ENEMY_STRENGTH, h] = state.unit_strength[u] / 100
            planes[obs.CH_UNIT_TYPE + game.unit_type[u], h] = 1
            if state.unit_on_move >= 0 and state.faction_on_move == faction and state.can_act(u):
                planes[obs.CH_CAN_ACT, h] = 1
    u = state.unit_on_move
    if u >= 0 and state.faction_on_move == faction:
        planes[obs.CH_ON_MOVE, state.unit_hex[u]] = 1
        for h in state.move_targets(u):
            planes[obs.CH_LEGAL, h] = 1
        for t in state.fire_targets(u):
            planes[obs.CH_LEGAL, state.unit_hex[t]] = 1
    return planes


def test_planes_follow_the_channel_table(samples):
    games = sample_games(samples) + [Game(generate(size, size)) for size in (3, 7)]
    for game in games:
        for state in playout(game, 4, every=2):
            for faction in (rules.BLUE, rules.RED):
                np.testing.assert_allclose(obs.hex_planes(state, faction), reference_planes(state, faction),
                                           rtol=1e-6, atol=1e-7)


def test_can_act_and_legal_channels_match_the_rules(samples):
    games = sample_games(samples) + [Game(generate(size, size)) for size in (4, 8)]
    for game in games:
        for state in playout(game, 3):
            for faction in (rules.BLUE, rules.RED):
                planes = obs.hex_planes(state, faction)
                if state.unit_on_move < 0 or faction != state.faction_on_move:
                    assert not planes[:obs.CH_LEGAL + 1].any()
                    continue
                can_act = [u for u in range(game.num_units) if state.can_act(u)]
                assert np.flatnonzero(planes[obs.CH_CAN_ACT]).tolist() == sorted(state.unit_hex[can_act].tolist())
                u = state.unit_on_move
                legal = set(state.move_targets(u)) | {int(state.unit_hex[t]) for t in state.fire_targets(u)}
                assert set(np.flatnonzero(planes[obs.CH_LEGAL]).tolist()) == legal


@settings(max_examples=40, deadline=None)
@given(width=st.integers(1, 14), height=st.integers(1, 14), keep=st.booleans(), data=st.data())
def test_numpy_fold_matches_the_kernel(width, height, keep, data):
    size = width * height
    centre = data.draw(st.integers(0, size - 1))
    seed = data.draw(st.integers(0, 2**16))
    planes = np.random.default_rng(seed).uniform(-0.5, 1.0, (obs.NUM_CHANNELS, size)).astype(np.float32)
    frame = obs.local_frame(width, height, centre)
    a = np.zeros((obs.NUM_CHANNELS, 49), np.float32)
    b = np.zeros((obs.NUM_CHANNELS, 49), np.float32)
    obs.fold_window(planes, frame.target, frame.weight32, a, keep)
    obs._fold_numpy(planes, frame.target, frame.weight32, b, keep)
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-5)
    assert a.max() <= 1.0


def test_bad_options_are_refused():
    state = Game(generate(4, 0)).new_initial_state()
    with pytest.raises(ValueError):
        obs.local_observation(state, 0, constant_channels="nope")
    with pytest.raises(ValueError):
        obs.local_observation(state, 0, sectors="nope")
    with pytest.raises(ValueError):
        obs.localize(np.zeros((18, 16), np.float32), 4, 4, 16)
    with pytest.raises(ValueError):
        obs.localize(np.zeros((18, 15), np.float32), 4, 4, 0)
    with pytest.raises(ValueError):
        obs.local_observer("nope")


# --- in the env -------------------------------------------------------------------------------

@pytest.mark.parametrize("size", [3, 7])
def test_env_with_local_observations(size):
    e = atlatl_marl.env(size=size, observation="local")
    e.reset(seed=1)
    agent = e.agent_selection
    o = e.observe(agent)
    assert e.observation_space(agent)["observation"].shape == (18, 7, 7)
    assert e.observation_space(agent).contains(o)
    mask = o["action_mask"]
    for d, cell in enumerate(obs.LOCAL_NEIGHBOUR_CELLS):
        assert o["observation"][obs.CH_LEGAL][cell] == mask[d + 1]
    api_test(atlatl_marl.env(size=size, observation="local"), num_cycles=20)


def test_env_with_local_options():
    fn, shape = obs.local_observer("continuous", constant_channels="constant", sectors="nearest")
    e = atlatl_marl.env(size=6, observation=fn, observation_shape=shape)
    e.reset(seed=2)
    o = e.observe(e.agent_selection)["observation"]
    state = e.unwrapped.game_state
    assert np.array_equal(o, obs.local_observation(state, state.faction_on_move, profile=obs.CONTINUOUS_DECAY,
                                                   constant_channels="constant", sectors="nearest"))
    assert np.all(o[obs.CH_PHASE] == 1.0)
