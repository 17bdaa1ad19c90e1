"""Scenarios: the paper's random generator, and Atlatl's ``.scn`` files (load and save).

A :class:`Scenario` is plain data: map size, terrain per hex, the unit roster in unit order,
and the scoring parameters. Scenario files are untrusted input: every problem is reported as
a :class:`ScenarioError` whose message is one line naming the file and the problem.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field

import numpy as np

from atlatl_marl.engine import rules
from atlatl_marl.errors import AtlatlError
from atlatl_marl.files import atomic_write_text, display_name, flag_field, read_json_file, shown, text_field
from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.hexgrid import MAX_MAP_SIDE, HexGrid, hex_name, parse_hex_name

# Bounds of what a scenario may ask for (every one checked before anything is allocated; the
# largest map side, MAX_MAP_SIDE, is the hex grid's, :mod:`atlatl_marl.engine.hexgrid`).
#: Largest scenario file read: Atlatl's own files are a few kB, a full 32 x 32 map about 300 kB.
MAX_FILE_BYTES = 16 * 1024 * 1024
#: Most phases a game may last: Atlatl's default is 20, the generator's 4 L at most 128; a
#: thousand keeps every game to seconds (2**64 would run for ever).
MAX_PHASES = 1000
#: Most units a scenario may list: one per hex of the largest map (units never share a hex).
MAX_UNITS = MAX_MAP_SIDE * MAX_MAP_SIDE
#: Largest |cityScore| and |lossPenalty|: Atlatl's are 24 and -2; up to a million every score a
#: game can reach stays below 2**53 (exact in a double) and far from overflow.
MAX_SCORE_PARAMETER = 1e6
#: Longest scenario or unit name: a file name's limit (scenario names come from file names).
MAX_NAME_CHARS = 255

#: The scoring of the paper's generated boards (:func:`paper_scoring`): the city's worth, the
#: loss penalty, and the phases an L x L board lasts, per unit of L.
PAPER_CITY_SCORE = 24.0
PAPER_LOSS_PENALTY = -1.0
PAPER_PHASES_PER_SIDE = 4


class ScenarioError(AtlatlError, ValueError):
    """A scenario file or description that cannot be played; the message is one line."""


@dataclass(frozen=True)
class UnitSpec:
    type: int  # index into rules.UNIT_TYPES
    faction: int  # rules.BLUE or rules.RED
    strength: float = rules.FULL_STRENGTH
    hex: int = -1  # flat hex index, or -1 when the unit is not on the map
    name: str = ""


@dataclass(frozen=True)
class Scenario:
    width: int
    height: int
    terrain: tuple[int, ...]  # one rules.TERRAINS index per hex, flat index row * width + col
    units: tuple[UnitSpec, ...]
    max_phases: int
    city_score: float = PAPER_CITY_SCORE
    loss_penalty: float = PAPER_LOSS_PENALTY
    initial_city_owner: int = rules.NEUTRAL
    name: str = ""
    meta: dict = field(default_factory=dict, compare=False, hash=False)


# --- The paper's generator ------------------------------------------------------------------

ZONE_NAMES = ("north", "south", "east", "west", "middle-ns", "middle-ew")
NORTH, SOUTH, EAST, WEST, MIDDLE_NS, MIDDLE_EW = range(6)
#: (blue's side, red's side), drawn uniformly.
SIDES = ((NORTH, SOUTH), (SOUTH, NORTH), (EAST, WEST), (WEST, EAST))
SIDE_TABLE = np.array(SIDES, dtype=np.int64)


@kernel
def paper_scoring(size):
    """``(max_phases, city_score, loss_penalty)`` of a generated L x L board: ``(4 L, 24, -1)``."""
    return PAPER_PHASES_PER_SIDE * size, PAPER_CITY_SCORE, PAPER_LOSS_PENALTY


@kernel
def round_half_up(x):
    return int(np.floor(x + 0.5))


@kernel
def unit_count_range(size):
    """Inclusive range a faction's unit count is drawn from: ``[round_half_up(L/2), L]``."""
    return round_half_up(size / 2), size


@kernel
def zone_hexes(zone, size, out):
    """Write the flat hexes of a start zone (or middle band) into ``out``, row by row; return the count.

    With ``lo = L//2 - 1`` and ``hi = L//2 + 1``: north is rows 0..lo, south rows hi..L-1, west
    columns 0..lo, east columns hi..L-1; the middle band is row (or column) L//2.
    """
    lo, hi, mid = size // 2 - 1, size // 2 + 1, size // 2
    count = 0
    for row in range(size):
        for col in range(size):
            inside = ((zone == NORTH and row <= lo) or (zone == SOUTH and row >= hi)
                      or (zone == WEST and col <= lo) or (zone == EAST and col >= hi)
                      or (zone == MIDDLE_NS and row == mid) or (zone == MIDDLE_EW and col == mid))
            if inside:
                out[count] = row * size + col
                count += 1
    return count


@kernel
def draw_generated(size, rng, unit_hex_out, unit_faction_out, zone_scratch):
    """The paper's random draws for an L x L board, into preallocated arrays.

    Draw order: the sides; blue's count, then its hexes (distinct, a partial Fisher-Yates
    shuffle of its zone); red's count and hexes; then the city hex. Returns
    ``(number of units, city hex, side pair index)``; units are blue's then red's.
    """
    pair = rng.integers(0, 4)
    low, high = unit_count_range(size)
    n_units = 0
    counts = np.zeros(2, np.int64)
    for faction in range(2):
        zone_size = zone_hexes(SIDE_TABLE[pair, faction], size, zone_scratch)
        count = rng.integers(low, high + 1)
        counts[faction] = count
        for k in range(count):
            j = rng.integers(k, zone_size)
            zone_scratch[k], zone_scratch[j] = zone_scratch[j], zone_scratch[k]
            unit_hex_out[n_units] = zone_scratch[k]
            unit_faction_out[n_units] = faction
            n_units += 1
    if counts[0] < counts[1]:
        city_zone = SIDE_TABLE[pair, 0]
    elif counts[1] < counts[0]:
        city_zone = SIDE_TABLE[pair, 1]
    else:
        city_zone = MIDDLE_NS if SIDE_TABLE[pair, 0] in (NORTH, SOUTH) else MIDDLE_EW
    zone_size = zone_hexes(city_zone, size, zone_scratch)
    city = zone_scratch[rng.integers(0, zone_size)]
    return n_units, city, pair


def start_zone(side: str, size: int) -> list[tuple[int, int]]:
    """Hexes ``(col, row)`` of a start zone (or of the ``"middle-ns"``/``"middle-ew"`` band)."""
    if side not in ZONE_NAMES:
        raise ValueError(f"unknown side {side!r}")
    out = np.empty(size * size, dtype=np.int64)
    n = zone_hexes(ZONE_NAMES.index(side), size, out)
    return [(int(h) % size, int(h) // size) for h in out[:n]]


def generate(size: int, rng: np.random.Generator | int | None = None) -> Scenario:
    """The paper's scenario at complexity level ``size`` (an L x L clear board, one city)."""
    if isinstance(size, bool) or not isinstance(size, (int, np.integer, float)) or int(size) != size \
            or not 3 <= size <= MAX_MAP_SIDE:
        raise ScenarioError(f"the generator needs a board side L in 3..{MAX_MAP_SIDE}, got {shown(size)}")
    size = int(size)
    rng = np.random.default_rng(rng)
    unit_hex = np.empty(2 * size, dtype=np.int64)
    unit_faction = np.empty(2 * size, dtype=np.int64)
    n, city, pair = draw_generated(size, rng, unit_hex, unit_faction, np.empty(size * size, dtype=np.int64))
    units: list[UnitSpec] = []
    for k in range(n):
        faction = int(unit_faction[k])
        number = sum(1 for u in units if u.faction == faction) + 1
        units.append(UnitSpec(rules.INFANTRY, faction, rules.FULL_STRENGTH, int(unit_hex[k]),
                              f"{rules.FACTIONS[faction]} {number}"))
    terrain = [rules.CLEAR] * (size * size)
    terrain[int(city)] = rules.URBAN
    blue_side, red_side = (ZONE_NAMES[z] for z in SIDES[int(pair)])
    max_phases, city_score, loss_penalty = paper_scoring(size)
    return Scenario(size, size, tuple(terrain), tuple(units), max_phases=int(max_phases),
                    city_score=float(city_score), loss_penalty=float(loss_penalty),
                    name=f"generated-L{size}", meta={"blue_side": blue_side, "red_side": red_side})


# --- Atlatl .scn files ----------------------------------------------------------------------

def _parse_hex_name(value, where: str) -> tuple[int, int]:
    try:
        return parse_hex_name(value)
    except ValueError as exc:
        raise ScenarioError(f"{where}: {exc}") from None


def _number(value, where: str, low: float, high: float) -> float:
    """A JSON number (not a boolean, not a string) in ``low..high``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{where}: expected a number, got {shown(value)}")
    if not low <= value <= high:
        raise ScenarioError(f"{where}: {value:g} is outside {low:g}..{high:g}")
    return float(value)


def _int(value, where: str, low: int | None = None, high: int | None = None) -> int:
    """A JSON integer (not a boolean, not a float) in ``low..high``."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(f"{where}: expected an integer, got {shown(value)}")
    if (low is not None and value < low) or (high is not None and value > high):
        raise ScenarioError(f"{where}: {shown(value)} is outside {low}..{high}")
    return value


def _flag(value, where: str) -> bool:
    return flag_field(value, where, ScenarioError)


def _text(value, where: str) -> str:
    """A name: a string of printable characters, at most MAX_NAME_CHARS of them."""
    return text_field(value, where, MAX_NAME_CHARS, ScenarioError)


def scenario_from_dict(data, name: str = "scenario") -> Scenario:
    """Build a :class:`Scenario` from a parsed ``.scn`` document, validating everything.

    Every field's type is checked strictly and every number against its bound, before anything
    is built; what would change the game without a word (a string where a flag belongs, an
    on-map unit too weak to be effective, a unit above full strength, a side with no unit on the
    map, fog of war) is refused. Messages are one line naming ``name`` and the field.
    """
    if not isinstance(data, dict):
        raise ScenarioError(f"{name}: top level must be a JSON object")
    mapdata = data.get("map")
    if not isinstance(mapdata, dict) or not isinstance(mapdata.get("hexes"), list) or not mapdata["hexes"]:
        raise ScenarioError(f"{name}: no map (expected a 'map' object with a non-empty 'hexes' list)")
    if _flag(mapdata.get("fogOfWar"), f"{name}: map.fogOfWar"):
        raise ScenarioError(f"{name}: map.fogOfWar is true; this engine plays with full information only")
    if len(mapdata["hexes"]) > MAX_MAP_SIDE * MAX_MAP_SIDE:
        raise ScenarioError(f"{name}: map.hexes lists {len(mapdata['hexes'])} hexes; a map of at most "
                            f"{MAX_MAP_SIDE} x {MAX_MAP_SIDE} has {MAX_MAP_SIDE * MAX_MAP_SIDE}")
    cells: dict[tuple[int, int], int] = {}
    for k, h in enumerate(mapdata["hexes"]):
        where = f"{name}: map.hexes[{k}]"
        if not isinstance(h, dict):
            raise ScenarioError(f"{where}: expected an object")
        col = _int(h.get("x_offset"), f"{where}.x_offset")
        row = _int(h.get("y_offset"), f"{where}.y_offset")
        if not (0 <= col < MAX_MAP_SIDE and 0 <= row < MAX_MAP_SIDE):
            raise ScenarioError(f"{where}: hex ({shown(col)}, {shown(row)}) is outside 0..{MAX_MAP_SIDE - 1}")
        terrain = h.get("terrain")
        if not isinstance(terrain, str) or terrain not in rules.TERRAINS:
            raise ScenarioError(f"{where}: unknown terrain {shown(terrain)} (this model knows "
                                f"{', '.join(rules.TERRAINS)})")
        if (col, row) in cells:
            raise ScenarioError(f"{where}: hex {hex_name(col, row)} is listed twice")
        cells[(col, row)] = rules.TERRAINS.index(terrain)
    width = 1 + max(c for c, _ in cells)
    height = 1 + max(r for _, r in cells)
    terrain = [rules.UNUSED] * (width * height)  # hexes a file leaves out are off limits
    for (col, row), t in cells.items():
        terrain[row * width + col] = t

    units_data = data.get("units", [])
    if not isinstance(units_data, list):
        raise ScenarioError(f"{name}: 'units' must be a list")
    if len(units_data) > MAX_UNITS:
        raise ScenarioError(f"{name}: 'units' lists {len(units_data)} units, more than the {MAX_UNITS} allowed")
    units: list[UnitSpec] = []
    taken: dict[int, str] = {}
    for k, u in enumerate(units_data):
        where = f"{name}: units[{k}]"
        if not isinstance(u, dict):
            raise ScenarioError(f"{where}: expected an object")
        for key in ("longName", "name"):
            if u.get(key) is not None:
                _text(u[key], f"{where}.{key}")
        label = u.get("longName") or u.get("name") or str(k)
        where = f"{name}: unit {k} ({shown(label)[1:-1] if isinstance(label, str) else label})"
        utype = u.get("type")
        if not isinstance(utype, str) or utype not in rules.UNIT_TYPES:
            raise ScenarioError(f"{where}: unknown unit type {shown(utype)} (this model knows "
                                f"{', '.join(rules.UNIT_TYPES)})")
        faction = u.get("faction")
        if not isinstance(faction, str) or faction not in rules.FACTIONS:
            raise ScenarioError(f"{where}: unknown faction {shown(faction)} (expected blue or red)")
        raw_strength = u.get("currentStrength", rules.FULL_STRENGTH)
        if isinstance(raw_strength, (int, float)) and not isinstance(raw_strength, bool) and raw_strength < 0:
            raise ScenarioError(f"{where}: negative strength {raw_strength:g}")
        strength = _number(raw_strength, f"{where}: currentStrength", 0.0, rules.FULL_STRENGTH)
        if "fullStrength" in u and u["fullStrength"] is not None:
            full = _number(u["fullStrength"], f"{where}: fullStrength", 0.0, 1e300)
            if full != rules.FULL_STRENGTH:
                raise ScenarioError(f"{where}: fullStrength {full:g}; this engine's units all have full "
                                    f"strength {rules.FULL_STRENGTH:g}")
        _flag(u.get("canMove"), f"{where}: canMove")
        out = _flag(u.get("ineffective"), f"{where}: ineffective")
        place = u.get("hex")
        if place is not None and not isinstance(place, str):
            raise ScenarioError(f"{where}: hex must be a hex name or null, got {shown(place)}")
        hex_index = -1
        if place is not None and not out:
            col, row = _parse_hex_name(place, where)
            if (col, row) not in cells:
                raise ScenarioError(f"{where}: stands on {place}, which is not on the map")
            hex_index = row * width + col
            if hex_index in taken:
                raise ScenarioError(f"{where}: two units on {place} ({taken[hex_index]} is there)")
            if rules.MOVE_COST[rules.UNIT_TYPES.index(utype), terrain[hex_index]] == rules.IMPASSABLE:
                raise ScenarioError(f"{where}: stands on {rules.TERRAINS[terrain[hex_index]]} "
                                    f"at {place}, where a {utype} cannot be")
            if strength < rules.INEFFECTIVE_BELOW:
                raise ScenarioError(f"{where}: strength {strength:g} on the map, below the "
                                    f"{rules.INEFFECTIVE_BELOW:g} an effective unit needs (mark it ineffective)")
            taken[hex_index] = shown(label)[1:-1] if isinstance(label, str) else str(label)
        units.append(UnitSpec(rules.UNIT_TYPES.index(utype), rules.FACTIONS.index(faction),
                              strength, hex_index, str(label)))
    for faction, faction_name in enumerate(rules.FACTIONS):
        if not any(u.faction == faction and u.hex >= 0 for u in units):
            raise ScenarioError(f"{name}: units: {faction_name} has no unit on the map (a game needs both sides)")

    score = data.get("score")
    if score is None:
        max_phases, loss, city = rules.DEFAULT_MAX_PHASES, rules.DEFAULT_LOSS_PENALTY, rules.DEFAULT_CITY_SCORE
    elif isinstance(score, dict):
        max_phases = _int(score.get("maxPhases", rules.DEFAULT_MAX_PHASES), f"{name}: score.maxPhases")
        if max_phases < 1:
            raise ScenarioError(f"{name}: score.maxPhases must be at least 1, got {max_phases}")
        if max_phases > MAX_PHASES:
            raise ScenarioError(f"{name}: score.maxPhases {shown(max_phases)} is more than the {MAX_PHASES} allowed")
        loss = _number(score.get("lossPenalty", rules.DEFAULT_LOSS_PENALTY), f"{name}: score.lossPenalty",
                       -MAX_SCORE_PARAMETER, MAX_SCORE_PARAMETER)
        city = _number(score.get("cityScore", rules.DEFAULT_CITY_SCORE), f"{name}: score.cityScore",
                       -MAX_SCORE_PARAMETER, MAX_SCORE_PARAMETER)
    else:
        raise ScenarioError(f"{name}: 'score' must be an object")
    owner = mapdata.get("initialCityOwnership", "neutral")
    if not isinstance(owner, str) or owner not in ("neutral", "blue", "red"):
        raise ScenarioError(f"{name}: map.initialCityOwnership must be neutral, blue or red, got {shown(owner)}")
    return Scenario(width, height, tuple(terrain), tuple(units), max_phases, city, loss,
                    rules.NEUTRAL if owner == "neutral" else rules.FACTIONS.index(owner),
                    name=name)


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Read an Atlatl ``.scn`` file; raise :class:`ScenarioError` with one clear line on any problem."""
    name = display_name(path)
    data = read_json_file(path, MAX_FILE_BYTES, "scenario file", ScenarioError)
    scenario = scenario_from_dict(data, name=os.path.splitext(name)[0])
    return scenario


def scenario_to_dict(scenario: Scenario) -> dict:
    """The Atlatl ``.scn`` document of a scenario (round-trips through :func:`scenario_from_dict`)."""
    grid = HexGrid(scenario.width, scenario.height)
    hexes = []
    for h in range(grid.size):
        col, row = grid.coords(h)
        if scenario.terrain[h] == rules.UNUSED:
            continue
        hexes.append({"x_offset": col, "y_offset": row, "terrain": rules.TERRAINS[scenario.terrain[h]],
                      "setup": None})
    units = []
    for k, u in enumerate(scenario.units):
        faction = rules.FACTIONS[u.faction]
        label = u.name or f"{faction} {k + 1}"
        units.append({
            "type": rules.UNIT_TYPES[u.type], "faction": faction, "name": label, "longName": label,
            "uniqueId": f"{faction} {label}", "currentStrength": u.strength,
            "fullStrength": rules.FULL_STRENGTH,
            "hex": grid.name(u.hex) if u.hex >= 0 else None,
            "canMove": False, "ineffective": u.hex < 0,
        })
    owner = "neutral" if scenario.initial_city_owner == rules.NEUTRAL else rules.FACTIONS[scenario.initial_city_owner]
    return {
        # Atlatl's map loader also reads the drawing's edges and paths: none, so that it loads the file
        "map": {"hexes": hexes, "edges": [], "paths": [], "fogOfWar": False, "initialCityOwnership": owner},
        "units": units,
        "score": {"maxPhases": scenario.max_phases, "lossPenalty": scenario.loss_penalty,
                  "cityScore": scenario.city_score},
    }


def save_scenario(scenario: Scenario, path: str | os.PathLike) -> None:
    """Write a scenario as an Atlatl ``.scn`` file (atomically)."""
    atomic_write_text(path, json.dumps(scenario_to_dict(scenario), indent=1))
