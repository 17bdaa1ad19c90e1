"""The paper's generator, and loading/saving Atlatl .scn files (including hostile ones)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from atlatl_marl.engine import rules
from atlatl_marl.engine.game import Game
from atlatl_marl.engine.scenario import (ScenarioError, generate, load_scenario, save_scenario, scenario_from_dict,
                                  scenario_to_dict, start_zone, unit_count_range)

# --- generator ----------------------------------------------------------------------------

ZONE_ROWS = [
    # L, side, expected rows (north/south) or columns (east/west)
    (3, "north", [0]), (3, "south", [2]), (3, "west", [0]), (3, "east", [2]),
    (4, "north", [0, 1]), (4, "south", [3]), (4, "west", [0, 1]), (4, "east", [3]),
    (5, "north", [0, 1]), (5, "south", [3, 4]), (5, "west", [0, 1]), (5, "east", [3, 4]),
]


@pytest.mark.parametrize("size,side,lines", ZONE_ROWS)
def test_start_zones(size, side, lines):
    zone = start_zone(side, size)
    index = 1 if side in ("north", "south") else 0
    assert sorted({h[index] for h in zone}) == lines
    assert len(zone) == len(lines) * size


@pytest.mark.parametrize("size,middle", [(3, 1), (4, 2), (5, 2)])
def test_middle_band(size, middle):
    assert {r for _, r in start_zone("middle-ns", size)} == {middle}
    assert {c for c, _ in start_zone("middle-ew", size)} == {middle}


@pytest.mark.parametrize("size,low,high", [(3, 2, 3), (4, 2, 4), (5, 3, 5), (10, 5, 10), (11, 6, 11), (12, 6, 12)])
def test_unit_count_range(size, low, high):
    assert unit_count_range(size) == (low, high)


@pytest.mark.parametrize("size", [3, 4, 5, 8, 12])
def test_generated_scenarios_follow_the_paper(size):
    rng = np.random.default_rng(size)
    seen_counts = set()
    for _ in range(200):
        sc = generate(size, rng)
        assert (sc.width, sc.height, sc.max_phases) == (size, size, 4 * size)
        assert sc.city_score == 24 and sc.loss_penalty == -1
        assert sorted(set(sc.terrain)) == [rules.CLEAR, rules.URBAN] and sc.terrain.count(rules.URBAN) == 1
        city = sc.terrain.index(rules.URBAN)
        city_cr = (city % size, city // size)
        low, high = unit_count_range(size)
        counts = {}
        for faction, side in ((rules.BLUE, sc.meta["blue_side"]), (rules.RED, sc.meta["red_side"])):
            mine = [u for u in sc.units if u.faction == faction]
            counts[faction] = len(mine)
            assert low <= len(mine) <= high
            zone = set(start_zone(side, size))
            assert all((u.hex % size, u.hex // size) in zone for u in mine)
            assert all(u.type == rules.INFANTRY and u.strength == 100 for u in mine)
        seen_counts.add(counts[rules.BLUE])
        assert len({u.hex for u in sc.units}) == len(sc.units)
        assert [u.faction for u in sc.units] == sorted(u.faction for u in sc.units)  # blue first
        if counts[rules.BLUE] < counts[rules.RED]:
            assert city_cr in start_zone(sc.meta["blue_side"], size)
        elif counts[rules.RED] < counts[rules.BLUE]:
            assert city_cr in start_zone(sc.meta["red_side"], size)
        else:
            band = "middle-ns" if sc.meta["blue_side"] in ("north", "south") else "middle-ew"
            assert city_cr in start_zone(band, size)
    assert seen_counts == set(range(low, high + 1))


def test_generator_sides_are_opposite_and_all_drawn():
    pairs = {(s.meta["blue_side"], s.meta["red_side"]) for s in (generate(5, i) for i in range(100))}
    assert pairs == {("north", "south"), ("south", "north"), ("east", "west"), ("west", "east")}


def test_generator_is_reproducible_from_a_seed():
    assert generate(7, 123) == generate(7, 123)
    assert any(generate(7, 123) != generate(7, s) for s in range(5))


@pytest.mark.parametrize("bad", [2, 0, -1, 3.5])
def test_generator_rejects_small_boards(bad):
    with pytest.raises(ValueError):
        generate(bad, 0)


# --- sample files -------------------------------------------------------------------------

PLAYABLE = ["2v1-5x5", "3v3-3x3c", "atomic-city", "column-5x5-water", "harder", "mobile-defense", "solver4x4"]


@pytest.mark.parametrize("name", PLAYABLE)
def test_every_sample_file_loads_and_round_trips(samples, name, tmp_path):
    sc = load_scenario(os.path.join(samples, name + ".scn"))
    raw = json.load(open(os.path.join(samples, name + ".scn")))
    assert len(sc.units) == len(raw["units"])
    assert [rules.UNIT_TYPES[u.type] for u in sc.units] == [u["type"] for u in raw["units"]]
    state = Game(sc).new_initial_state()
    assert state.unit_alive.sum() == sum(1 for u in raw["units"] if u["hex"] and not u.get("ineffective"))
    path = tmp_path / "copy.scn"
    save_scenario(sc, path)
    again = load_scenario(path)
    assert (again.width, again.height, again.terrain, again.max_phases) == (sc.width, sc.height, sc.terrain, sc.max_phases)
    assert [(u.type, u.faction, u.strength, u.hex) for u in again.units] == [(u.type, u.faction, u.strength, u.hex) for u in sc.units]
    assert (again.city_score, again.loss_penalty) == (sc.city_score, sc.loss_penalty)


def test_naval_sample_is_rejected_clearly(samples):
    with pytest.raises(ScenarioError) as info:
        load_scenario(os.path.join(samples, "Scenario1middleIsland.scn"))
    message = str(info.value)
    assert "\n" not in message and "coast" in message and "Scenario1middleIsland" in message


# --- hostile files ------------------------------------------------------------------------

def _base() -> dict:
    hexes = [{"x_offset": c, "y_offset": r, "terrain": "clear"} for c in range(3) for r in range(3)]
    units = [
        {"type": "infantry", "faction": "blue", "longName": "A", "currentStrength": 100, "hex": "hex-0-0"},
        {"type": "infantry", "faction": "red", "longName": "B", "currentStrength": 100, "hex": "hex-2-2"},
    ]
    return {"map": {"hexes": hexes}, "units": units, "score": {"maxPhases": 4, "lossPenalty": -1, "cityScore": 24}}


def _edit(change):
    doc = _base()
    change(doc)
    return doc


BAD_DOCUMENTS = [
    ("no map", lambda d: d.pop("map"), "no map"),
    ("empty map", lambda d: d["map"].update(hexes=[]), "no map"),
    ("two units on one hex", lambda d: d["units"][1].update(hex="hex-0-0"), "two units on hex-0-0"),
    ("unit off the map", lambda d: d["units"][0].update(hex="hex-7-1"), "not on the map"),
    ("unknown unit type", lambda d: d["units"][0].update(type="ddg"), "unknown unit type 'ddg'"),
    ("unknown terrain", lambda d: d["map"]["hexes"][0].update(terrain="coast"), "unknown terrain 'coast'"),
    ("negative strength", lambda d: d["units"][1].update(currentStrength=-5), "negative strength"),
    ("strength not a number", lambda d: d["units"][1].update(currentStrength="lots"), "currentStrength"),
    ("bad faction", lambda d: d["units"][1].update(faction="green"), "unknown faction"),
    ("malformed hex name", lambda d: d["units"][1].update(hex="h-1"), "malformed hex name"),
    ("duplicate hex", lambda d: d["map"]["hexes"].append({"x_offset": 0, "y_offset": 0, "terrain": "clear"}), "listed twice"),
    ("unit on water", lambda d: d["map"]["hexes"][0].update(terrain="water"), "cannot be"),
    ("bad maxPhases", lambda d: d["score"].update(maxPhases=0), "maxPhases"),
    ("huge coordinate", lambda d: d["map"]["hexes"][0].update(x_offset=10 ** 9), "outside"),
    ("units not a list", lambda d: d.update(units={"a": 1}), "'units' must be a list"),
    ("top level list", None, "top level"),
]


@pytest.mark.parametrize("label,change,expected", BAD_DOCUMENTS, ids=[b[0] for b in BAD_DOCUMENTS])
def test_bad_documents_are_rejected_with_one_line(label, change, expected, tmp_path):
    doc = [1, 2] if change is None else _edit(change)
    path = tmp_path / "bad.scn"
    path.write_text(json.dumps(doc))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert expected in message and "\n" not in message and message.startswith("bad")


@pytest.mark.parametrize("content", [b"", b"{not json", b"\xff\xfe\x00", b"[" * 100000])
def test_non_json_is_rejected(content, tmp_path):
    path = tmp_path / "junk.scn"
    path.write_bytes(content)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert "not a JSON scenario file" in str(info.value)


def test_missing_file_is_one_line(tmp_path):
    with pytest.raises(ScenarioError) as info:
        load_scenario(tmp_path / "nope.scn")
    assert "cannot read file" in str(info.value)


def test_defaults_without_score_block():
    doc = _base()
    del doc["score"]
    sc = scenario_from_dict(doc)
    assert (sc.max_phases, sc.loss_penalty, sc.city_score) == (20, -2.0, 24.0)


def test_generated_scenario_round_trips_through_scn():
    sc = generate(6, 5)
    again = scenario_from_dict(json.loads(json.dumps(scenario_to_dict(sc))))
    assert again.terrain == sc.terrain and [u.hex for u in again.units] == [u.hex for u in sc.units]


def test_cli_reports_bad_file_without_traceback(tmp_path):
    path = tmp_path / "bad.scn"
    path.write_text(json.dumps(_edit(lambda d: d["units"][0].update(type="ddg"))))
    proc = subprocess.run([sys.executable, "-m", "atlatl_marl", "pit", "--scenario", str(path), "--games", "1"],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert "unknown unit type 'ddg'" in proc.stderr
