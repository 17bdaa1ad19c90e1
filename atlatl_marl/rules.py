"""The Atlatl combat model: rule tables, a static :class:`Game` and a mutable :class:`GameState`.

This module is the single home of every rule. It imports nothing from gymnasium or pettingzoo:
the env, the observations and the policies all read the game through :class:`GameState`.

Shape of the API, in the spirit of OpenSpiel: ``Game(scenario)`` is the static description
(map, unit roster, scoring) and ``game.new_initial_state()`` gives a ``GameState`` with
``legal_actions()``, ``apply_action()``, ``clone()``, ``score``, ``returns()`` and
``is_terminal()``. State lives in flat numpy arrays (a unit table and per-hex arrays) so the
hot path can be compiled or batched without moving a rule.

Decisions. A phase belongs to one faction. Each decision is about that faction's *unit on
move*: the first unit, in unit order, that can still act (effective, not yet moved or fired
this phase, and with at least one move or fire target) and that has not been skipped since
the faction last acted. Action 0 skips it; action ``k`` in 1..6 acts on the neighbour in
direction ``k - 1``; with the 19-action space, 7..18 act on the ring-2 hexes in Atlatl's
order. "Acting" on a hex is moving there when it is a move target, or firing at the enemy
standing there when that enemy is in range. When every unit that can still act has been
skipped since the faction's last action, the phase ends.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .hexgrid import HexGrid

if TYPE_CHECKING:  # pragma: no cover
    from .scenario import Scenario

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


# --- Pure rule functions over arrays (kept numba-friendly: no Python objects inside) -------

def move_targets(origin: int, unit_type: int, terrain: np.ndarray, neighbours: np.ndarray,
                 occupant: np.ndarray) -> list[int]:
    """Hexes a unit may move to, in Atlatl's order.

    A first-in-first-out breadth-first search from ``origin``, neighbours in direction order;
    occupied hexes are never entered or passed through; a hex whose total cost is at most
    ``MOVEMENT_POINTS`` is a target, and the search continues from it only while the total is
    under ``MOVEMENT_POINTS``.
    """
    targets: list[int] = []
    seen = {origin}
    queue_hex = [origin]
    queue_cost = [0]
    head = 0
    while head < len(queue_hex):
        here = queue_hex[head]
        spent = queue_cost[head]
        head += 1
        for direction in range(6):
            there = int(neighbours[here, direction])
            if there < 0 or there in seen or occupant[there] >= 0:
                continue
            cost = MOVE_COST[unit_type, terrain[there]]
            if cost == IMPASSABLE:
                continue
            total = spent + cost
            if total > MOVEMENT_POINTS:
                continue
            seen.add(there)
            targets.append(there)
            if total < MOVEMENT_POINTS:
                queue_hex.append(there)
                queue_cost.append(total)
    return targets


def fire_targets(shooter: int, unit_type: np.ndarray, unit_faction: np.ndarray,
                 unit_hex: np.ndarray, unit_alive: np.ndarray, action_hexes: np.ndarray,
                 occupant: np.ndarray, distance: np.ndarray) -> list[int]:
    """Enemy units in range of ``shooter``, in action order of the hexes they stand on."""
    here = unit_hex[shooter]
    reach = FIRE_RANGE[unit_type[shooter]]
    targets: list[int] = []
    for there in action_hexes[here]:
        if there < 0:
            continue
        target = occupant[there]
        if (target >= 0 and unit_alive[target] and unit_faction[target] != unit_faction[shooter]
                and distance[here, there] <= reach):
            targets.append(int(target))
    return targets


def fire_damage(shooter_strength: float, shooter_type: int, target_type: int,
                target_terrain: int) -> float:
    """Strength the target loses (Atlatl's defensive term is all zeros and is left out)."""
    return (shooter_strength * FIREPOWER[shooter_type, target_type]
            * TERRAIN_DAMAGE[target_type, target_terrain] * DAMAGE_SCALE)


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


class Game:
    """Static description of one scenario: map, unit roster and scoring."""

    def __init__(self, scenario: "Scenario", num_actions: int | None = None):
        self.scenario = scenario
        self.grid = HexGrid(scenario.width, scenario.height)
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
            src = _copy_from
            self.unit_strength = src.unit_strength.copy()
            self.unit_hex = src.unit_hex.copy()
            self.unit_alive = src.unit_alive.copy()
            self.unit_done = src.unit_done.copy()
            self.unit_skipped = src.unit_skipped.copy()
            self.occupant = src.occupant.copy()
            self.city_owner = src.city_owner.copy()
            self.score = src.score
            self.phases_complete = src.phases_complete
            self.faction_on_move = src.faction_on_move
            self.unit_on_move = src.unit_on_move
            return
        sc = game.scenario
        n = game.num_units
        self.unit_strength = np.array([u.strength for u in sc.units], dtype=np.float64)
        self.unit_hex = np.array([u.hex for u in sc.units], dtype=np.int32)
        self.unit_alive = self.unit_hex >= 0
        self.unit_done = np.zeros(n, dtype=bool)
        self.unit_skipped = np.zeros(n, dtype=bool)
        self.occupant = np.full(game.grid.size, -1, dtype=np.int32)
        for u in range(n):
            if self.unit_alive[u]:
                self.occupant[self.unit_hex[u]] = u
        self.city_owner = np.full(game.grid.size, NEUTRAL, dtype=np.int8)
        self.city_owner[game.city_hexes] = sc.initial_city_owner
        self.score = 0.0
        self.phases_complete = 0
        self.faction_on_move = BLUE
        self.unit_on_move = -1
        self._update_city_owners()
        self._advance()

    # -- queries ------------------------------------------------------------------------------

    def clone(self) -> "GameState":
        return GameState(self.game, _copy_from=self)

    def is_terminal(self) -> bool:
        return self.phases_complete >= self.game.max_phases

    def returns(self) -> tuple[float, float]:
        """Zero-sum returns so far: (blue, red)."""
        return self.score, -self.score

    def move_targets(self, unit: int) -> list[int]:
        g = self.game
        return move_targets(int(self.unit_hex[unit]), int(g.unit_type[unit]), g.terrain,
                            g.grid.neighbours, self.occupant)

    def fire_targets(self, unit: int) -> list[int]:
        g = self.game
        return fire_targets(unit, g.unit_type, g.unit_faction, self.unit_hex, self.unit_alive,
                            g.grid.action_hexes, self.occupant, g.grid.distance)

    def can_act(self, unit: int) -> bool:
        """Effective, of the faction on move, not yet acted this phase, and with a target."""
        if (not self.unit_alive[unit] or self.unit_done[unit]
                or self.game.unit_faction[unit] != self.faction_on_move):
            return False
        return bool(self.fire_targets(unit)) or bool(self.move_targets(unit))

    def action_hex(self, unit: int, action: int) -> int:
        """The hex that ``action`` (1..num_actions-1) of ``unit`` points at, or -1."""
        return int(self.game.grid.action_hexes[self.unit_hex[unit], action - 1])

    def legal_action_mask(self) -> np.ndarray:
        """int8 mask over the action space for the unit on move (all zeros when terminal)."""
        mask = np.zeros(self.game.num_actions, dtype=np.int8)
        u = self.unit_on_move
        if u < 0:
            return mask
        mask[SKIP] = 1
        hexes = self.game.grid.action_hexes[self.unit_hex[u], : self.game.num_actions - 1]
        lookup = {int(h): k + 1 for k, h in enumerate(hexes) if h >= 0}
        for h in self.move_targets(u):
            if h in lookup:
                mask[lookup[h]] = 1
        for t in self.fire_targets(u):
            mask[lookup[int(self.unit_hex[t])]] = 1
        return mask

    def legal_actions(self) -> list[int]:
        return [int(a) for a in np.flatnonzero(self.legal_action_mask())]

    def faction_strength(self, faction: int) -> float:
        """Total strength of the faction's effective units, summed in unit order."""
        total = 0.0
        for u in range(self.game.num_units):
            if self.unit_alive[u] and self.game.unit_faction[u] == faction:
                total += float(self.unit_strength[u])
        return total

    # -- transitions ---------------------------------------------------------------------------

    def apply_action(self, action: int) -> Event:
        """Apply the decision ``action`` about the unit on move; raise ValueError if illegal."""
        u = self.unit_on_move
        if u < 0:
            raise ValueError("the game is over: no unit is on move")
        action = int(action)
        faction = self.faction_on_move
        score_before = self.score
        phases_before = self.phases_complete
        if action == SKIP:
            self.unit_skipped[u] = True
            event = Event("skip", faction, u, action)
        else:
            if not 0 < action < self.game.num_actions:
                raise ValueError(f"action {action} is outside 0..{self.game.num_actions - 1}")
            there = self.action_hex(u, action)
            target = self.occupant[there] if there >= 0 else -1
            if there >= 0 and target >= 0 and target in self.fire_targets(u):
                event = self._fire(u, int(target), action)
            elif there >= 0 and there in self.move_targets(u):
                event = self._move(u, there, action)
            else:
                raise ValueError(f"action {action} is illegal for unit {u} at hex "
                                 f"{self.game.grid.coords(int(self.unit_hex[u]))}")
            self.unit_done[u] = True
            self.unit_skipped[self.game.unit_faction == faction] = False
        self._advance()
        return Event(event.kind, event.faction, event.unit, event.action, event.from_hex,
                     event.to_hex, event.target, event.damage, event.killed,
                     self.score - score_before, self.phases_complete - phases_before)

    def _move(self, u: int, there: int, action: int) -> Event:
        here = int(self.unit_hex[u])
        self.occupant[here] = -1
        self.occupant[there] = u
        self.unit_hex[u] = there
        return Event("move", self.faction_on_move, u, action, here, there)

    def _fire(self, shooter: int, target: int, action: int) -> Event:
        g = self.game
        there = int(self.unit_hex[target])
        damage = fire_damage(self.unit_strength[shooter], g.unit_type[shooter], g.unit_type[target],
                             g.terrain[there])
        self.unit_strength[target] -= damage
        scored = damage
        killed = self.unit_strength[target] < INEFFECTIVE_BELOW
        if killed:
            scored += self.unit_strength[target]
            self.unit_strength[target] = 0.0
            self.unit_alive[target] = False
            self.unit_hex[target] = -1
            self.occupant[there] = -1
        self.score += scored if g.unit_faction[target] == RED else g.loss_penalty * scored
        return Event("fire", self.faction_on_move, shooter, action, int(self.unit_hex[shooter]),
                     there, target, scored, bool(killed))

    def _update_city_owners(self) -> None:
        for h in self.game.city_hexes:
            u = self.occupant[h]
            if u >= 0:
                self.city_owner[h] = self.game.unit_faction[u]

    def _end_phase(self) -> None:
        self._update_city_owners()
        each = self.game.city_score_each
        for h in self.game.city_hexes:  # one city at a time, as Atlatl sums them
            if self.city_owner[h] == BLUE:
                self.score += each
            elif self.city_owner[h] == RED:
                self.score -= each
        self.phases_complete += 1
        self.faction_on_move = 1 - self.faction_on_move
        self.unit_done[:] = False
        self.unit_skipped[:] = False

    def _find_unit_on_move(self) -> int:
        for u in range(self.game.num_units):
            if not self.unit_skipped[u] and self.can_act(u):
                return u
        return -1

    def _advance(self) -> None:
        """Find the next unit on move, ending phases (and the game) as needed."""
        while not self.is_terminal():
            u = self._find_unit_on_move()
            if u >= 0:
                self.unit_on_move = u
                return
            self._end_phase()
        self.unit_on_move = -1
