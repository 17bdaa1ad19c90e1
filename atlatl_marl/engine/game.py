"""The Python faces of the rules: a static :class:`Game`, a mutable :class:`GameState`, and the
:class:`Event` each decision makes.

Every rule lives in :mod:`atlatl_marl.engine.rules` as a kernel over a game's two named tuples
(:mod:`atlatl_marl.engine.state`); ``Game.static`` and ``GameState.dynamic`` are those tuples,
built by the state module's builders, and the methods here call the kernels on them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from atlatl_marl.engine.compile import entry_point, type_key
from atlatl_marl.engine.hexgrid import HexGrid
from atlatl_marl.engine.rules import (BLUE, CLOCK_FACTION, CLOCK_ON_MOVE, CLOCK_PHASES, DID_ILLEGAL, EVENT_KINDS,
                                      INFANTRY, LARGEST_HIT_PER_STRENGTH, NUM_ACTIONS_RING1, NUM_ACTIONS_RING2, URBAN,
                                      action_towards, apply_decision, can_act, city_points, faction_strength,
                                      fire_targets, legal_action_mask, move_targets, new_scratch, score_change_range)
from atlatl_marl.engine.state import GameDynamic, game_static, new_dynamic, start_dynamic

if TYPE_CHECKING:  # pragma: no cover
    from atlatl_marl.engine.scenario import Scenario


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


def largest_hit(shooter_strength: float) -> float:
    """An upper bound on the damage one shot of a unit of ``shooter_strength`` can do, over every
    unit type and terrain (the rules' firepower and terrain tables at their largest)."""
    return float(shooter_strength) * LARGEST_HIT_PER_STRENGTH


def score_limit(strengths, loss_penalty: float, city_score: float, max_phases: int) -> float:
    """The largest ``|score|`` a game can reach that starts at score 0 with units of these
    ``strengths`` (either faction's: each faction is bounded as if it had all of them)."""
    strengths = [float(s) for s in strengths]
    total, count = sum(strengths), len(strengths)
    low, high = score_change_range(total, total, largest_hit(max(strengths, default=0.0)), count, count,
                                   loss_penalty, city_score, max_phases)
    return max(-low, high)


_GRIDS: dict[tuple[int, int], HexGrid] = {}
#: Compiled entry points of the kernels run through :meth:`GameState.run`, by kernel and the
#: numba types of the game's static tuple.
_ENTRY_POINTS: dict = {}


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
        terrain = np.asarray(scenario.terrain, dtype=np.int8).reshape(-1)
        if terrain.shape != (self.grid.size,):
            raise ValueError("terrain must hold one entry per hex")
        self.num_units = len(scenario.units)
        unit_type = np.array([u.type for u in scenario.units], dtype=np.int8)
        needs_ring2 = bool(np.any(unit_type != INFANTRY))
        if num_actions is None:
            num_actions = NUM_ACTIONS_RING2 if needs_ring2 else NUM_ACTIONS_RING1
        if num_actions not in (NUM_ACTIONS_RING1, NUM_ACTIONS_RING2):
            raise ValueError(f"num_actions must be 7 or 19, got {num_actions}")
        if needs_ring2 and num_actions == NUM_ACTIONS_RING1:
            raise ValueError("this scenario has units that act two hexes away: it needs 19 actions")
        self.static = game_static(terrain, self.grid.neighbours, self.grid.action_hexes, self.grid.distance,
                                  unit_type, np.array([u.faction for u in scenario.units], dtype=np.int8),
                                  np.flatnonzero(terrain == URBAN).astype(np.int32), int(scenario.max_phases),
                                  float(scenario.city_score), float(scenario.loss_penalty), int(num_actions))
        self.terrain, self.unit_type = self.static.terrain, self.static.unit_type
        self.unit_faction, self.city_hexes = self.static.unit_faction, self.static.city_hexes
        self.max_phases = self.static.max_phases
        self.city_score = float(scenario.city_score)
        self.loss_penalty = self.static.loss_penalty
        self.city_score_each = self.static.city_score_each
        self.num_actions = self.static.num_actions
        self._static_types = type_key(self.static)

    @property
    def width(self) -> int:
        return self.grid.width

    @property
    def height(self) -> int:
        return self.grid.height

    def new_initial_state(self) -> "GameState":
        return GameState(self)

    def score_limit(self) -> float:
        """The largest ``|score|`` any game of this scenario can reach (see :func:`score_limit`)."""
        return score_limit([u.strength for u in self.scenario.units], self.loss_penalty, self.city_score,
                           self.max_phases)


class GameState:
    """A position of the game, with the faction and the unit on move."""

    def __init__(self, game: Game, _copy_from: "GameState | None" = None):
        self.game = game
        if _copy_from is not None:
            self._set_dynamic(GameDynamic._make([a.copy() for a in _copy_from.dynamic]))
            return
        units = game.scenario.units
        dynamic = new_dynamic(game.num_units, game.grid.size)
        dynamic.unit_strength[:] = [u.strength for u in units]
        dynamic.unit_hex[:] = [u.hex for u in units]
        self.run(start_dynamic, game.static, dynamic, int(game.scenario.initial_city_owner))
        self._set_dynamic(dynamic)

    @classmethod
    def over(cls, game: Game, dynamic: GameDynamic) -> "GameState":
        """The state whose position *is* ``dynamic``'s arrays, not a copy of them: a view of one
        game's rows of the lockstep vector env, which its kernels and this state's methods both
        move. The arrays must have the rules' layout (``new_dynamic``'s dtypes, ``game``'s units)."""
        state = cls.__new__(cls)
        state.game = game
        state._set_dynamic(dynamic)
        return state

    def _set_dynamic(self, dynamic: GameDynamic) -> None:
        self.dynamic = dynamic
        self.unit_strength, self.unit_hex, self.unit_alive = dynamic.unit_strength, dynamic.unit_hex, dynamic.unit_alive
        self.unit_done, self.unit_skipped = dynamic.unit_done, dynamic.unit_skipped
        self.occupant, self.city_owner = dynamic.occupant, dynamic.city_owner
        self._clock, self._score = dynamic.clock, dynamic.score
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

    def run(self, fn, *args):
        """``fn(*args)`` for a kernel ``fn`` of this state, without numba's dispatch on the
        arguments' types, which costs more than a small kernel's work (see
        :func:`atlatl_marl.engine.compile.entry_point`).

        For the hot calls of the engine's faces, the built-in policies and the turn memory. The
        compiled code is chosen by ``fn`` and the types of the game's static tuple, so every call
        of one kernel through ``run`` must pass the other arguments with the same types: this
        state's ``dynamic`` (whose types every state shares), work arrays of fixed dtypes, ints.
        """
        key = (fn, self.game._static_types)
        call = _ENTRY_POINTS.get(key)
        if call is None:
            call = _ENTRY_POINTS[key] = entry_point(fn, *args)
        return call(*args)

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
        return bool(self.run(can_act, int(unit), self.game.static, self.dynamic))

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
        self.run(legal_action_mask, self.game.static, self.dynamic, mask, self._scratch)
        return mask

    def legal_actions(self) -> list[int]:
        return [int(a) for a in np.flatnonzero(self.legal_action_mask())]

    def faction_strength(self, faction: int) -> float:
        """Total strength of the faction's effective units, summed in unit order."""
        return float(self.run(faction_strength, int(faction), self.game.static, self.dynamic))

    def city_points(self) -> float:
        """What a phase end would add to blue's score for the cities as they are owned now."""
        return float(self.run(city_points, self.game.static, self.dynamic))

    def final_score_range(self, faction: int = BLUE) -> tuple[float, float]:
        """Bounds ``(lowest, highest)`` on the final score from ``faction``'s side over every
        legal continuation from here, both factions playing anything (see
        :func:`score_change_range`). An env uses the lower bound to make an illegal move worth
        less than any legal one."""
        game = self.game
        alive = self.unit_alive
        strength = np.where(alive, self.unit_strength, 0.0)
        blue = game.unit_faction == BLUE
        shot = largest_hit(strength.max(initial=0.0))
        low, high = score_change_range(float(strength[blue].sum()), float(strength[~blue].sum()), shot,
                                       int(np.count_nonzero(alive & blue)), int(np.count_nonzero(alive & ~blue)),
                                       game.loss_penalty, game.city_score, game.max_phases - self.phases_complete)
        low, high = self.score + low, self.score + high
        return (low, high) if faction == BLUE else (-high, -low)

    # -- transitions ---------------------------------------------------------------------------

    def apply_action(self, action: int) -> Event:
        """Apply the decision ``action`` about the unit on move; raise ValueError if illegal.

        ``action`` is an integer (Python's or numpy's, or a one-element integer array) in
        ``0..num_actions-1``: a float (``3.9``), a string (``'3'``) or a boolean is a TypeError and
        an integer out of range (``2**64``) a ValueError, before the rules see it."""
        action = checked_action(action, self.game.num_actions)
        u = self.unit_on_move
        if u < 0:
            raise ValueError("the game is over: no unit is on move")
        faction = self.faction_on_move
        score_before = self.score
        phases_before = self.phases_complete
        did, target, scored, killed, from_hex, to_hex = self.run(apply_decision, int(action), self.game.static,
                                                                 self.dynamic, self._scratch)
        if did == DID_ILLEGAL:
            raise ValueError(f"action {action} is illegal for unit {u} at hex "
                             f"{self.game.grid.coords(int(self.unit_hex[u]))}")
        return Event(EVENT_KINDS[did], faction, u, int(action), int(from_hex), int(to_hex), int(target),
                     float(scored), bool(killed), self.score - score_before, self.phases_complete - phases_before)


def checked_action(action, num_actions: int) -> int:
    """``action`` as a Python int, checked to be an integer action in ``0..num_actions-1``."""
    if isinstance(action, np.ndarray) and action.size == 1 and action.dtype.kind in "iu":
        action = action.reshape(()).item()
    if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
        text = repr(action)
        text = text if len(text) <= 40 else text[:40] + "..."
        raise TypeError(f"an action must be an integer, got {type(action).__name__} {text}")
    action = int(action)
    if not 0 <= action < num_actions:
        what = str(action) if action.bit_length() <= 64 else f"an integer of {action.bit_length()} bits"
        raise ValueError(f"action {what} is outside the action space 0..{num_actions - 1}")
    return action


__all__ = ["Event", "Game", "GameState", "checked_action", "grid_of", "largest_hit", "score_change_range", "score_limit"]
