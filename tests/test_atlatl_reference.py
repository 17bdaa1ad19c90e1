"""The Atlatl reference driver's own parts (the parts that need no Atlatl checkout).

``benchmarks/atlatl_reference.py`` draws the paper's boards with Atlatl's calls; its zones, side
pairs and unit counts must be this project's generator's, and its statistics and the merit
constant must be what its docstrings say.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from atlatl_marl.engine.scenario import SIDES, ZONE_NAMES, start_zone, unit_count_range
from conftest import load_script

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIOS = os.path.join(ROOT, "tests", "data", "scenarios")


ref = load_script("benchmarks", "atlatl_reference")
ATLATL_ZONE = {"north": "north", "south": "south", "east": "east", "west": "west",
               "middle-ns": "ns-middle", "middle-ew": "ew-middle"}


@pytest.mark.parametrize("size", range(3, 13))
@pytest.mark.parametrize("zone", ZONE_NAMES)
def test_zones_are_the_projects(size, zone):
    ours = {f"hex-{c}-{r}" for c, r in start_zone(zone, size)}
    theirs = ref.zone_hex_ids(size, ATLATL_ZONE[zone])
    assert len(theirs) == len(set(theirs))
    assert set(theirs) == ours


def test_side_pairs_and_unit_counts_are_the_projects():
    assert [tuple(ZONE_NAMES[z] for z in pair) for pair in SIDES] == [tuple(p) for p in ref.SIDES]
    for size in range(3, 13):
        assert int(math.floor(size / 2 + 0.5)) == unit_count_range(size)[0]


@pytest.mark.parametrize("name,expected", [
    # no city: max = red strength 100; min = lossPenalty -1 x blue strength 200
    ("2v1-5x5", (100 - (-200)) / math.sqrt(2)),
    # one city, cityScore 24 x maxPhases 3 = 72 each way; 300 strength a side
    ("3v3-3x3c", ((300 + 72) - (-300 - 72)) / math.sqrt(2)),
    # lossPenalty -2, 10 phases: max 100 + 240, min -200 - 240
    ("atomic-city", ((100 + 240) - (-200 - 240)) / math.sqrt(2)),
])
def test_merit_constant_from_the_score_range(name, expected):
    with open(os.path.join(SCENARIOS, name + ".scn")) as handle:
        assert ref.merit_constant(json.load(handle)) == pytest.approx(expected)


def test_summary_matches_numpy():
    scores = np.random.default_rng(3).normal(-120.0, 300.0, size=257)
    entry = {"games": len(scores), "sum": float(scores.sum()), "sum_sq": float((scores ** 2).sum())}
    s = ref.summary(entry)
    assert s["mean"] == pytest.approx(scores.mean())
    assert s["sd"] == pytest.approx(scores.std(ddof=1))
    assert s["sem"] == pytest.approx(scores.std(ddof=1) / math.sqrt(len(scores)))


@pytest.mark.parametrize("cell", ["passive-vs-pass-agg@L5", "passive/pass-agg", "nobody/pass-agg@L5",
                                  "mcts:0/pass-agg@L5", "mcts:x/pass-agg@L5"])
def test_bad_cells_are_one_line_errors(cell):
    with pytest.raises(SystemExit) as info:
        ref.parse_cell(cell)
    message = str(info.value)
    assert message.startswith("error: ") and "\n" not in message


def test_fidelity_maps_the_players_and_keeps_cells_with_games(tmp_path):
    fidelity = load_script("benchmarks", "fidelity")
    assert fidelity.our_policy("mcts:100") == "mcts:rollouts=100"
    assert fidelity.our_policy("shootback") == "shootback"
    path = tmp_path / "ref.json"
    cell = {"games": 10, "target_games": 10, "mean": 1.0, "sem": 0.5}
    path.write_text(json.dumps({"cells": {"passive/pass-agg@L3": cell, "shootback/random@L5": cell,
                                          "passive/random@L8": dict(cell, games=1)}}))
    assert [n for n, _ in fidelity.reference_cells(str(path))] == ["passive/pass-agg@L3", "shootback/random@L5"]
    assert [n for n, _ in fidelity.reference_cells(str(path), ["*@L5"])] == ["shootback/random@L5"]
