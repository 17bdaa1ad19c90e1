"""The Atlatl combat model: rule tables, a static :class:`Game` and a mutable :class:`GameState`.

This module is the single home of every rule. It imports nothing from gymnasium or pettingzoo:
the env, the observations and the policies all read the game through :class:`GameState`.

Shape of the API, in the spirit of OpenSpiel: ``Game(scenario)`` is the static description
(map, unit roster, scoring) and ``game.new_initial_state()`` gives a ``GameState`` with
``legal_actions()``, ``apply_action()``, ``clone()``, ``score``, ``returns()`` and
``is_terminal()``.

Decisions. A phase belongs to one faction. Each decision is about that faction's *unit on
move*: the first unit, in unit order, that can still act (effective, not yet moved or fired
this phase, and with at least one move or fire target) and that has not been skipped since
the faction last acted. Action 0 skips it; action ``k`` in 1..6 acts on the neighbour in
direction ``k - 1``; with the 19-action space, 7..18 act on the ring-2 hexes in Atlatl's
order. "Acting" on a hex is firing at the enemy standing there when that enemy is in range,
or moving there when it is a move target. When every unit that can still act has been skipped
since the faction's last action, the phase ends.

Layout. The rules are *kernels*: plain functions over numpy arrays, compiled by numba when it
is installed (see :mod:`atlatl_marl.engine.compile`) and interpreted otherwise, so a whole game can run
compiled without a second copy of any rule. A state is two tuples of arrays:

* ``static`` (per game): ``(terrain, neighbours, action_hexes, distance, unit_type,
  unit_faction, city_hexes, params)`` with ``params = [max_phases, city_score_each,
  loss_penalty, num_actions]``;
* ``dynamic`` (per state): ``(unit_strength, unit_hex, unit_alive, unit_done, unit_skipped,
  occupant, city_owner, clock, score)`` with ``clock = [phases_complete, faction_on_move,
  unit_on_move]`` and ``score = [blue's score]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.hexgrid import HexGrid

if TYPE_CHECKING:  # pragma: no cover
    from atlatl_marl.engine.scenario import Scenario

# --- Names ---------------------------------------------------------------------------------

FACTIONS = ("blue", "red")
BLUE, RED = 0, 1
NEUTRAL = -1  # owner of a city nobody has taken yet

TERRAINS = ("clear", "water", "rough", "marsh", "urban", "unused")
CLEAR, WATER, ROUGH, MARSH, URBAN, UNUSED = range(6)

UNIT_TYPES = ("infantry", "mechinf", "armor", "artillery")
INFANTRY, MECHINF, ARMOR, ARTILLERY = range(4)

# --- Rule tables (rows: unit type; columns: TERRAINS or UNIT_TYPES) -------------------------

IMPASSABLE = -1
MOVEMENT_POINTS = 100
#: Cost of entering a hex, by unit type and terrain.
MOVE_COST = np.array([
    # clear water       rough marsh       urban unused
    [100, IMPASSABLE, 100, 100, 100, IMPASSABLE],          # infantry
    [50, IMPASSABLE, 100, 100, 100, IMPASSABLE],           # mechinf
    [50, IMPASSABLE, 100, 100, 100, IMPASSABLE],           # armor
    [50, IMPASSABLE, 100, IMPASSABLE, 100, IMPASSABLE],    # artillery
], dtype=np.int64)

#: Fire range, Euclidean distance in hex widths (at most).
FIRE_RANGE = np.array([1.0, 1.0, 1.0, 2.0])

#: Firepower of a shooter (row) against a target type (column).
FIREPOWER = np.array([
    # infantry mechinf armor artillery
    [1.0, 1.0, 0.5, 1.5],    # infantry
    [0.75, 1.0, 0.75, 1.5],  # mechinf
    [0.5, 0.75, 1.0, 1.0],   # armor
    [1.0, 0.75, 0.5, 1.5],   # artillery
])

#: Damage multiplier of a target type (row) standing on a terrain (column).
TERRAIN_DAMAGE = np.array([
    # clear water rough marsh urban unused
    [1.0, 1.0, 0.5, 1.0, 0.5, 1.0],  # infantry
    [1.0, 1.0, 1.0, 2.0, 1.0, 1.0],  # mechinf
    [1.0, 1.0, 1.0, 2.0, 1.0, 1.0],  # armor
    [1.0, 1.0, 1.0, 2.0, 1.0, 1.0],  # artillery
])

DAMAGE_SCALE = 0.5
FULL_STRENGTH = 100.0
#: A unit whose strength drops strictly below this becomes ineffective and leaves the map.
INEFFECTIVE_BELOW = 50.0

#: Scoring defaults of a ``.scn`` file without a ``score`` block.
DEFAULT_MAX_PHASES = 20
DEFAULT_LOSS_PENALTY = -2.0
DEFAULT_CITY_SCORE = 24.0

NUM_ACTIONS_RING1 = 7
NUM_ACTIONS_RING2 = 19
SKIP = 0

# Indices into the state's small arrays (see the module docstring).
PARAM_MAX_PHASES, PARAM_CITY_SCORE_EACH, PARAM_LOSS_PENALTY, PARAM_NUM_ACTIONS = 0, 1, 2, 3
CLOCK_PHASES, CLOCK_FACTION, CLOCK_ON_MOVE = 0, 1, 2

# What a decision did (``apply_decision``'s first result).
DID_ILLEGAL, DID_SKIP, DID_MOVE, DID_FIRE = -1, 0, 1, 2
EVENT_KINDS = {DID_SKIP: "skip", DID_MOVE: "move", DID_FIRE: "fire"}


# --- Kernels: the rules as functions over arrays ------------------------------------------

@kernel(allocates=False)
def move_targets(origin, unit_type, terrain, neighbours, occupant, out, totals):
    """Write the hexes a unit may move to into ``out``, in Atlatl's order; return their count.

    A first-in-first-out breadth-first search from ``origin``, neighbours in direction order;
    occupied hexes are never entered or passed through; a hex whose total cost is at most
    ``MOVEMENT_POINTS`` is a target, and the search continues from it only while the total is
    under ``MOVEMENT_POINTS``. The search queue is the origin followed by the targets whose
    total is under ``MOVEMENT_POINTS``, in the order found, so ``out`` (with the totals in
    ``totals``) doubles as the queue.
    """
    count = 0
    head = -1  # -1: the origin, then positions in ``out``
    while head < count:
        if head < 0:
            here, spent = origin, 0
        else:
            here, spent = out[head], totals[head]
        head += 1
        if spent >= MOVEMENT_POINTS:
            continue
        for direction in range(6):
            there = neighbours[here, direction]
            if there < 0 or occupant[there] >= 0:  # off the map, or occupied (the origin too)
                continue
            cost = MOVE_COST[unit_type, terrain[there]]
            if cost == IMPASSABLE or spent + cost > MOVEMENT_POINTS:
                continue
            already = False
            for k in range(count):
                if out[k] == there:
                    already = True
                    break
            if not already:
                out[count] = there
                totals[count] = spent + cost
                count += 1
    return count


@kernel(allocates=False)
def in_fire_range(shooter, target, unit_type, unit_faction, unit_hex, occupant, distance):
    """Whether ``target`` is an effective enemy of ``shooter`` within its fire range."""
    if target < 0 or unit_faction[target] == unit_faction[shooter] or occupant[unit_hex[target]] != target:
        return False
    return distance[unit_hex[shooter], unit_hex[target]] <= FIRE_RANGE[unit_type[shooter]]


@kernel(allocates=False)
def fire_targets(shooter, unit_type, unit_faction, unit_hex, action_hexes, occupant, distance, out):
    """Write the enemy units in range of ``shooter`` into ``out`` (in action order of their
    hexes); return their count."""
    count = 0
    here = unit_hex[shooter]
    for k in range(action_hexes.shape[1]):
        there = action_hexes[here, k]
        if there >= 0 and in_fire_range(shooter, occupant[there], unit_type, unit_faction, unit_hex,
                                        occupant, distance):
            out[count] = occupant[there]
            count += 1
    return count


@kernel(allocates=False)
def fire_damage(shooter_strength, shooter_type, target_type, target_terrain):
    """Strength the target loses (Atlatl's defensive term is all zeros and is left out)."""
    return (shooter_strength * FIREPOWER[shooter_type, target_type]
            * TERRAIN_DAMAGE[target_type, target_terrain] * DAMAGE_SCALE)


@kernel(allocates=False)
def action_towards(here, there, action_hexes, num_actions):
    """The action (1..num_actions-1) from hex ``here`` that points at hex ``there``, or -1."""
    for k in range(num_actions - 1):
        if action_hexes[here, k] == there:
            return k + 1
    return -1


@kernel(allocates=False)
def has_target(u, unit_type, unit_faction, unit_hex, terrain, neighbours, action_hexes, occupant, distance):
    """Whether unit ``u`` has any move target or fire target."""
    here = unit_hex[u]
    # A move target exists iff some neighbour can be entered: a longer move passes through one.
    for direction in range(6):
        there = neighbours[here, direction]
        if there >= 0 and occupant[there] < 0:
            cost = MOVE_COST[unit_type[u], terrain[there]]
            if cost != IMPASSABLE and cost <= MOVEMENT_POINTS:
                return True
    for k in range(action_hexes.shape[1]):
        there = action_hexes[here, k]
        if there >= 0 and in_fire_range(u, occupant[there], unit_type, unit_faction, unit_hex, occupant, distance):
            return True
    return False


@kernel(allocates=False)
def can_act(u, static, dynamic):
    """Effective, of the faction on move, not yet acted this phase, and with a move or fire target."""
    terrain, neighbours, action_hexes, distance, unit_type, unit_faction, city_hexes, params = static
    unit_strength, unit_hex, unit_alive, unit_done, unit_skipped, occupant, city_owner, clock, score = dynamic
    if not unit_alive[u] or unit_done[u] or unit_faction[u] != clock[CLOCK_FACTION]:
        return False
    return has_target(u, unit_type, unit_faction, unit_hex, terrain, neighbours, action_hexes, occupant, distance)


@kernel(allocates=False)
def faction_strength(faction, static, dynamic):
    """Total strength of the faction's effective units, summed in unit order."""
    unit_faction = static[5]
    unit_strength, unit_alive = dynamic[0], dynamic[2]
    total = 0.0
    for u in range(unit_faction.shape[0]):
        if unit_alive[u] and unit_faction[u] == faction:
            total += unit_strength[u]
    return total


@kernel(allocates=False)
def update_city_owners(static, dynamic):
    """Each city hex occupied by a unit becomes that unit's faction's."""
    city_hexes, unit_faction = static[6], static[5]
    occupant, city_owner = dynamic[5], dynamic[6]
    for h in city_hexes:
        if occupant[h] >= 0:
            city_owner[h] = unit_faction[occupant[h]]


@kernel(allocates=False)
def city_points(static, dynamic):
    """What a phase end adds to blue's score for the cities as they are owned now.

    As Atlatl does it: summed city by city, then added to the score in one go (the order of the
    additions decides the last bit when a city is worth 24 / n).
    """
    city_hexes, params = static[6], static[7]
    city_owner = dynamic[6]
    each = params[PARAM_CITY_SCORE_EACH]
    delta = 0.0
    for h in city_hexes:
        if city_owner[h] == BLUE:
            delta += each
        elif city_owner[h] == RED:
            delta -= each
    return delta


@kernel(allocates=False)
def end_phase(static, dynamic):
    """Cities change hands, the city score is added, the other faction moves."""
    unit_done, unit_skipped, clock, score = dynamic[3], dynamic[4], dynamic[7], dynamic[8]
    update_city_owners(static, dynamic)
    score[0] += city_points(static, dynamic)
    clock[CLOCK_PHASES] += 1
    clock[CLOCK_FACTION] = 1 - clock[CLOCK_FACTION]
    unit_done[:] = False
    unit_skipped[:] = False


@kernel(allocates=False)
def advance(static, dynamic):
    """Find the next unit on move, ending phases (and the game) as needed."""
    terrain, neighbours, action_hexes, distance, unit_type, unit_faction, city_hexes, params = static
    unit_strength, unit_hex, unit_alive, unit_done, unit_skipped, occupant, city_owner, clock, score = dynamic
    while clock[CLOCK_PHASES] < params[PARAM_MAX_PHASES]:
        faction = clock[CLOCK_FACTION]
        for u in range(unit_faction.shape[0]):  # can_act(u), unrolled: cheap tests first
            if (unit_alive[u] and not unit_done[u] and not unit_skipped[u] and unit_faction[u] == faction
                    and has_target(u, unit_type, unit_faction, unit_hex, terrain, neighbours, action_hexes,
                                   occupant, distance)):
                clock[CLOCK_ON_MOVE] = u
                return
        end_phase(static, dynamic)
    clock[CLOCK_ON_MOVE] = -1


@kernel(allocates=False)
def legal_action_mask(static, dynamic, mask, scratch):
    """Fill the int8 ``mask`` for the unit on move (all zeros when the game is over)."""
    action_hexes, unit_type, unit_faction, params = static[2], static[4], static[5], static[7]
    distance, terrain, neighbours = static[3], static[0], static[1]
    unit_hex, occupant, clock = dynamic[1], dynamic[5], dynamic[7]
    mask[:] = 0
    u = clock[CLOCK_ON_MOVE]
    if u < 0:
        return
    mask[SKIP] = 1
    here = unit_hex[u]
    num_actions = int(params[PARAM_NUM_ACTIONS])
    n = move_targets(here, unit_type[u], terrain, neighbours, occupant, scratch[0], scratch[1])
    for k in range(n):
        a = action_towards(here, scratch[0, k], action_hexes, num_actions)
        if a > 0:
            mask[a] = 1
    n = fire_targets(u, unit_type, unit_faction, unit_hex, action_hexes, occupant, distance, scratch[0])
    for k in range(n):
        a = action_towards(here, unit_hex[scratch[0, k]], action_hexes, num_actions)
        if a > 0:
            mask[a] = 1


@kernel(allocates=False)
def apply_decision(action, static, dynamic, scratch):
    """Apply ``action`` to the unit on move and advance to the next decision.

    Returns ``(did, target, damage_scored, killed, from_hex, to_hex)``; ``did`` is
    ``DID_ILLEGAL`` (and nothing changes) when the action is not legal.
    """
    terrain, neighbours, action_hexes, distance, unit_type, unit_faction, city_hexes, params = static
    unit_strength, unit_hex, unit_alive, unit_done, unit_skipped, occupant, city_owner, clock, score = dynamic
    u = clock[CLOCK_ON_MOVE]
    if u < 0:
        return DID_ILLEGAL, -1, 0.0, False, -1, -1
    here = unit_hex[u]
    if action == SKIP:
        unit_skipped[u] = True
        advance(static, dynamic)
        return DID_SKIP, -1, 0.0, False, -1, -1
    if action < 0 or action >= params[PARAM_NUM_ACTIONS]:
        return DID_ILLEGAL, -1, 0.0, False, here, -1
    there = action_hexes[here, action - 1]
    if there < 0:
        return DID_ILLEGAL, -1, 0.0, False, here, -1
    target = occupant[there]
    did = DID_ILLEGAL
    scored = 0.0
    killed = False
    if target >= 0 and in_fire_range(u, target, unit_type, unit_faction, unit_hex, occupant, distance):
        damage = fire_damage(unit_strength[u], unit_type[u], unit_type[target], terrain[there])
        unit_strength[target] -= damage
        scored = damage
        if unit_strength[target] < INEFFECTIVE_BELOW:
            killed = True
            if unit_strength[target] > 0.0:  # what is left of the unit is scored too; a hit
                scored += unit_strength[target]  # larger than the unit is scored in full
            unit_strength[target] = 0.0
            unit_alive[target] = False
            unit_hex[target] = -1
            occupant[there] = -1
        if unit_faction[target] == RED:
            score[0] += scored
        else:
            score[0] += params[PARAM_LOSS_PENALTY] * scored
        did = DID_FIRE
    elif target < 0:
        n = move_targets(here, unit_type[u], terrain, neighbours, occupant, scratch[0], scratch[1])
        for k in range(n):
            if scratch[0, k] == there:
                occupant[here] = -1
                occupant[there] = u
                unit_hex[u] = there
                did = DID_MOVE
                break
    if did == DID_ILLEGAL:
        return DID_ILLEGAL, -1, 0.0, False, here, -1
    unit_done[u] = True
    for v in range(unit_faction.shape[0]):  # the faction acted: its skipped units are asked again
        if unit_faction[v] == unit_faction[u]:
            unit_skipped[v] = False
    advance(static, dynamic)
    return did, target if did == DID_FIRE else -1, scored, killed, here, there


@kernel
def draw_integer(rng, low, high):
    """One integer drawn uniformly from ``low..high-1`` by the game's generator: ``rng.integers``.

    Kernels draw through this one call, so they carry no reference counting themselves
    (see ``kernel(allocates=False)``): numpy's ``Generator.integers`` allocates under numba.
    """
    return rng.integers(low, high)


def new_scratch(num_hexes: int) -> np.ndarray:
    """Work space the kernels that search (``scratch`` arguments) write into: 2 rows of hexes."""
    return np.empty((2, num_hexes), dtype=np.int64)


# --- Game and state -------------------------------------------------------------------------

@dataclass(frozen=True)
class Event:
    """What one decision did, for logs and replays."""

    kind: str  # "skip", "move" or "fire"
    faction: int
    unit: int
    action: int
    from_hex: int = -1
    to_hex: int = -1
    target: int = -1
    damage: float = 0.0
    killed: bool = False
    score_delta: float = 0.0  # including any phase ends the decision triggered
    phases_ended: int = 0


_GRIDS: dict[tuple[int, int], HexGrid] = {}


def grid_of(width: int, height: int) -> HexGrid:
    """The (shared, read-only) geometry of a ``width`` x ``height`` map."""
    grid = _GRIDS.get((width, height))
    if grid is None:
        grid = _GRIDS[(width, height)] = HexGrid(width, height)
        for table in (grid.neighbours, grid.ring2, grid.action_hexes, grid.distance):
            table.setflags(write=False)
    return grid


class Game:
    """Static description of one scenario: map, unit roster and scoring."""

    def __init__(self, scenario: "Scenario", num_actions: int | None = None):
        self.scenario = scenario
        self.grid = grid_of(scenario.width, scenario.height)
        self.terrain = np.asarray(scenario.terrain, dtype=np.int8).reshape(-1)
        if self.terrain.shape != (self.grid.size,):
            raise ValueError("terrain must hold one entry per hex")
        self.city_hexes = np.flatnonzero(self.terrain == URBAN).astype(np.int32)
        self.num_units = len(scenario.units)
        self.unit_type = np.array([u.type for u in scenario.units], dtype=np.int8)
        self.unit_faction = np.array([u.faction for u in scenario.units], dtype=np.int8)
        self.max_phases = int(scenario.max_phases)
        self.city_score = float(scenario.city_score)
        self.loss_penalty = float(scenario.loss_penalty)
        self.city_score_each = (self.city_score / len(self.city_hexes)) if len(self.city_hexes) else 0.0
        needs_ring2 = bool(np.any(self.unit_type != INFANTRY))
        if num_actions is None:
            num_actions = NUM_ACTIONS_RING2 if needs_ring2 else NUM_ACTIONS_RING1
        if num_actions not in (NUM_ACTIONS_RING1, NUM_ACTIONS_RING2):
            raise ValueError(f"num_actions must be 7 or 19, got {num_actions}")
        if needs_ring2 and num_actions == NUM_ACTIONS_RING1:
            raise ValueError("this scenario has units that act two hexes away: it needs 19 actions")
        self.num_actions = num_actions
        params = np.array([self.max_phases, self.city_score_each, self.loss_penalty, num_actions], dtype=np.float64)
        self.static = (self.terrain, self.grid.neighbours, self.grid.action_hexes, self.grid.distance,
                       self.unit_type, self.unit_faction, self.city_hexes, params)

    @property
    def width(self) -> int:
        return self.grid.width

    @property
    def height(self) -> int:
        return self.grid.height

    def new_initial_state(self) -> "GameState":
        return GameState(self)


class GameState:
    """A position of the game, with the faction and the unit on move."""

    def __init__(self, game: Game, _copy_from: "GameState | None" = None):
        self.game = game
        if _copy_from is not None:
            self._set_dynamic(tuple(a.copy() for a in _copy_from.dynamic))
            return
        sc = game.scenario
        n = game.num_units
        unit_hex = np.array([u.hex for u in sc.units], dtype=np.int32)
        occupant = np.full(game.grid.size, -1, dtype=np.int32)
        for u in range(n):
            if unit_hex[u] >= 0:
                occupant[unit_hex[u]] = u
        city_owner = np.full(game.grid.size, NEUTRAL, dtype=np.int8)
        city_owner[game.city_hexes] = sc.initial_city_owner
        self._set_dynamic((
            np.array([u.strength for u in sc.units], dtype=np.float64),  # unit_strength
            unit_hex,
            unit_hex >= 0,  # unit_alive
            np.zeros(n, dtype=bool),  # unit_done
            np.zeros(n, dtype=bool),  # unit_skipped
            occupant,
            city_owner,
            np.array([0, BLUE, -1], dtype=np.int64),  # clock: phases complete, faction, unit on move
            np.zeros(1, dtype=np.float64),  # score
        ))
        update_city_owners(game.static, self.dynamic)
        advance(game.static, self.dynamic)

    def _set_dynamic(self, dynamic: tuple) -> None:
        self.dynamic = dynamic
        (self.unit_strength, self.unit_hex, self.unit_alive, self.unit_done, self.unit_skipped,
         self.occupant, self.city_owner, self._clock, self._score) = dynamic
        self._scratch = new_scratch(self.game.grid.size)

    # -- queries ------------------------------------------------------------------------------

    @property
    def score(self) -> float:
        """Atlatl's score, always from blue's side."""
        return float(self._score[0])

    @property
    def phases_complete(self) -> int:
        return int(self._clock[CLOCK_PHASES])

    @property
    def faction_on_move(self) -> int:
        return int(self._clock[CLOCK_FACTION])

    @property
    def unit_on_move(self) -> int:
        """The unit the next decision is about, or -1 when the game is over."""
        return int(self._clock[CLOCK_ON_MOVE])

    def clone(self) -> "GameState":
        return GameState(self.game, _copy_from=self)

    def is_terminal(self) -> bool:
        return self.phases_complete >= self.game.max_phases

    def returns(self) -> tuple[float, float]:
        """Zero-sum returns so far: (blue, red)."""
        return self.score, -self.score

    def move_targets(self, unit: int) -> list[int]:
        g = self.game
        n = move_targets(int(self.unit_hex[unit]), int(g.unit_type[unit]), g.terrain, g.grid.neighbours,
                         self.occupant, self._scratch[0], self._scratch[1])
        return [int(h) for h in self._scratch[0, :n]]

    def fire_targets(self, unit: int) -> list[int]:
        g = self.game
        n = fire_targets(unit, g.unit_type, g.unit_faction, self.unit_hex, g.grid.action_hexes, self.occupant,
                         g.grid.distance, self._scratch[0])
        return [int(t) for t in self._scratch[0, :n]]

    def can_act(self, unit: int) -> bool:
        """Effective, of the faction on move, not yet acted this phase, and with a target."""
        return bool(can_act(unit, self.game.static, self.dynamic))

    def action_hex(self, unit: int, action: int) -> int:
        """The hex that ``action`` (1..num_actions-1) of ``unit`` points at, or -1."""
        return int(self.game.grid.action_hexes[self.unit_hex[unit], action - 1])

    def action_towards(self, unit: int, hex_index: int) -> int:
        """The action of ``unit`` that points at ``hex_index``, or -1 when it is out of reach."""
        return int(action_towards(int(self.unit_hex[unit]), hex_index, self.game.grid.action_hexes,
                                  self.game.num_actions))

    def legal_action_mask(self) -> np.ndarray:
        """int8 mask over the action space for the unit on move (all zeros when terminal)."""
        mask = np.zeros(self.game.num_actions, dtype=np.int8)
        legal_action_mask(self.game.static, self.dynamic, mask, self._scratch)
        return mask

    def legal_actions(self) -> list[int]:
        return [int(a) for a in np.flatnonzero(self.legal_action_mask())]

    def faction_strength(self, faction: int) -> float:
        """Total strength of the faction's effective units, summed in unit order."""
        return float(faction_strength(faction, self.game.static, self.dynamic))

    def city_points(self) -> float:
        """What a phase end would add to blue's score for the cities as they are owned now."""
        return float(city_points(self.game.static, self.dynamic))

    # -- transitions ---------------------------------------------------------------------------

    def apply_action(self, action: int) -> Event:
        """Apply the decision ``action`` about the unit on move; raise ValueError if illegal."""
        u = self.unit_on_move
        if u < 0:
            raise ValueError("the game is over: no unit is on move")
        faction = self.faction_on_move
        score_before = self.score
        phases_before = self.phases_complete
        did, target, scored, killed, from_hex, to_hex = apply_decision(int(action), self.game.static, self.dynamic,
                                                                       self._scratch)
        if did == DID_ILLEGAL:
            raise ValueError(f"action {action} is illegal for unit {u} at hex "
                             f"{self.game.grid.coords(int(self.unit_hex[u]))}")
        return Event(EVENT_KINDS[did], faction, u, int(action), int(from_hex), int(to_hex), int(target),
                     float(scored), bool(killed), self.score - score_before, self.phases_complete - phases_before)
