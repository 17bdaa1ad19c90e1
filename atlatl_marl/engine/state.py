"""A game's arrays by name, and the one builder of them.

The rule kernels (:mod:`atlatl_marl.engine.rules`) take a game as two named tuples:

* :class:`GameStatic`, what a game never changes: the map, the geometry, the unit roster and
  the scoring, with the scalar parameters as typed fields (``max_phases`` and ``num_actions``
  ints, ``city_score_each`` and ``loss_penalty`` floats);
* :class:`GameDynamic`, one position: the units' strength, hex and flags, who stands where,
  who owns each city, ``clock`` (int64, indexed by ``rules.CLOCK_PHASES``, ``CLOCK_FACTION``,
  ``CLOCK_ON_MOVE``) and ``score`` (``score[0]``: blue's score). ``clock`` and ``score`` are
  one-row arrays because the kernels change them in place.

numba compiles named tuples like tuples (fields are read by name at no cost) and caches a
kernel per combination of field types, so every builder below gives the scalar fields the
same types (int64 and float64) whoever calls it. From Python, numba's type dispatch costs
about 1.5 us more a call for each named tuple than for a plain tuple: the hot Python callers
skip it (``GameState.run``, the vector env; see :func:`atlatl_marl.engine.compile.entry_point`).

The builders, for every caller (``Game``/``GameState``, the compiled game loops, the lockstep
vector env): :func:`game_static` makes the static tuple; :func:`new_dynamic` allocates a
position's arrays; :func:`generated_board` writes one of the paper's generated L x L boards
from the generator's draws; :func:`start_dynamic` sets up a game's first position (up to its
first decision) from where its units stand. :func:`new_generated_game` chains them for a
board drawn inside a kernel.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.rules import (BLUE, CLEAR, CLOCK_FACTION, CLOCK_ON_MOVE, CLOCK_PHASES, FULL_STRENGTH,
                                      INFANTRY, NEUTRAL, URBAN, advance, update_city_owners)
from atlatl_marl.engine.scenario import draw_generated, paper_scoring


class GameStatic(NamedTuple):
    """One game's fixed data (the kernels' ``static`` argument); build it with :func:`game_static`."""

    terrain: np.ndarray  # int8 (hexes,): a rules.TERRAINS index per hex
    neighbours: np.ndarray  # int32 (hexes, 6): the neighbour in each direction, -1 off the map
    action_hexes: np.ndarray  # int32 (hexes, 18): the hex each action 1..18 points at, -1 off the map
    distance: np.ndarray  # float64 (hexes, hexes): Euclidean distance in hex widths
    unit_type: np.ndarray  # int8 (units,): a rules.UNIT_TYPES index
    unit_faction: np.ndarray  # int8 (units,): rules.BLUE or rules.RED
    city_hexes: np.ndarray  # int32 (cities,): the urban hexes
    max_phases: int  # the game ends when this many phases are complete
    city_score_each: float  # what a city adds to its owner's side at each phase end
    loss_penalty: float  # multiplies the damage blue takes (added to blue's score)
    num_actions: int  # 7 or 19


class GameDynamic(NamedTuple):
    """One position of a game (the kernels' ``dynamic`` argument); allocate it with :func:`new_dynamic`."""

    unit_strength: np.ndarray  # float64 (units,)
    unit_hex: np.ndarray  # int32 (units,): -1 once off the map
    unit_alive: np.ndarray  # bool (units,): effective and on the map
    unit_done: np.ndarray  # bool (units,): has moved or fired this phase
    unit_skipped: np.ndarray  # bool (units,): skipped since its faction last acted
    occupant: np.ndarray  # int32 (hexes,): the unit on each hex, -1 for none
    city_owner: np.ndarray  # int8 (hexes,): rules.BLUE, RED or NEUTRAL (read on city hexes only)
    clock: np.ndarray  # int64 (3,): [phases complete, faction on move, unit on move (-1: game over)]
    score: np.ndarray  # float64 (1,): blue's score


@kernel
def game_static(terrain, neighbours, action_hexes, distance, unit_type, unit_faction, city_hexes, max_phases,
                city_score, loss_penalty, num_actions):
    """The :class:`GameStatic` of these arrays; ``city_score`` is shared out among the cities."""
    n_cities = city_hexes.shape[0]
    each = city_score / n_cities if n_cities > 0 else 0.0
    return GameStatic(terrain, neighbours, action_hexes, distance, unit_type, unit_faction, city_hexes,
                      int(max_phases), float(each), float(loss_penalty), int(num_actions))


@kernel
def new_dynamic(num_units, num_hexes):
    """A :class:`GameDynamic` for ``num_units`` units on ``num_hexes`` hexes: units at full
    strength and off the map, every hex empty and neutral, the clock at the start."""
    return GameDynamic(np.full(num_units, FULL_STRENGTH), np.full(num_units, -1, np.int32),
                       np.zeros(num_units, np.bool_), np.zeros(num_units, np.bool_), np.zeros(num_units, np.bool_),
                       np.full(num_hexes, -1, np.int32), np.full(num_hexes, NEUTRAL, np.int8),
                       np.array([0, BLUE, -1], np.int64), np.zeros(1))


@kernel
def clone_dynamic(dynamic):
    """A copy of the position ``dynamic``, array by array."""
    return GameDynamic(dynamic.unit_strength.copy(), dynamic.unit_hex.copy(), dynamic.unit_alive.copy(),
                       dynamic.unit_done.copy(), dynamic.unit_skipped.copy(), dynamic.occupant.copy(),
                       dynamic.city_owner.copy(), dynamic.clock.copy(), dynamic.score.copy())


@kernel(allocates=False)
def _copy_into(target, source):
    for i in range(source.shape[0]):
        target[i] = source[i]


@kernel(allocates=False)
def copy_dynamic(target, source):
    """Copy the position ``source`` into ``target`` (same shapes), field by field."""
    _copy_into(target.unit_strength, source.unit_strength)
    _copy_into(target.unit_hex, source.unit_hex)
    _copy_into(target.unit_alive, source.unit_alive)
    _copy_into(target.unit_done, source.unit_done)
    _copy_into(target.unit_skipped, source.unit_skipped)
    _copy_into(target.occupant, source.occupant)
    _copy_into(target.city_owner, source.city_owner)
    _copy_into(target.clock, source.clock)
    _copy_into(target.score, source.score)


@kernel(allocates=False)
def start_dynamic(static, dynamic, initial_city_owner):
    """Set up the first position of a game, up to its first decision, from the units' starting
    strengths and hexes already in ``dynamic.unit_strength`` and ``dynamic.unit_hex`` (-1: not
    on the map); the cities start owned by ``initial_city_owner``, then by whoever stands on them."""
    unit_hex, occupant, city_owner, clock = dynamic.unit_hex, dynamic.occupant, dynamic.city_owner, dynamic.clock
    occupant[:] = -1
    for u in range(unit_hex.shape[0]):
        dynamic.unit_alive[u] = unit_hex[u] >= 0
        dynamic.unit_done[u] = False
        dynamic.unit_skipped[u] = False
        if unit_hex[u] >= 0:
            occupant[unit_hex[u]] = u
    city_owner[:] = NEUTRAL
    for h in static.city_hexes:
        city_owner[h] = initial_city_owner
    clock[CLOCK_PHASES] = 0
    clock[CLOCK_FACTION] = BLUE
    clock[CLOCK_ON_MOVE] = -1
    dynamic.score[0] = 0.0
    update_city_owners(static, dynamic)
    advance(static, dynamic)


@kernel(allocates=False)
def generated_board(city, drawn_hex, drawn_faction, static, dynamic):
    """Write one of the paper's generated boards, from the generator's draws
    (:func:`atlatl_marl.engine.scenario.draw_generated`: the city hex, the units' hexes and
    factions), into ``static`` (terrain, city, unit roster) and ``dynamic`` (units at full
    strength on their hexes): an L x L clear board with one city and infantry only.

    ``static``'s unit arrays set the number of units; its scalar fields are the caller's (the
    paper's: :func:`atlatl_marl.engine.scenario.paper_scoring`).
    """
    static.terrain[:] = CLEAR
    static.terrain[city] = URBAN
    static.city_hexes[0] = city
    for u in range(static.unit_type.shape[0]):
        static.unit_type[u] = INFANTRY
        static.unit_faction[u] = drawn_faction[u]
        dynamic.unit_strength[u] = FULL_STRENGTH
        dynamic.unit_hex[u] = drawn_hex[u]


@kernel
def new_generated_game(size, rng, neighbours, action_hexes, distance, num_actions):
    """Draw one of the paper's L x L boards from ``rng`` (the draws of
    :func:`atlatl_marl.engine.scenario.generate`) and return its ``(static, dynamic)`` at the
    first decision, as ``Game(generate(L, rng)).new_initial_state()`` would build them."""
    n_hexes = size * size
    drawn_hex = np.empty(2 * size, np.int64)
    drawn_faction = np.empty(2 * size, np.int64)
    n, city, _ = draw_generated(size, rng, drawn_hex, drawn_faction, np.empty(n_hexes, np.int64))
    max_phases, city_score, loss_penalty = paper_scoring(size)
    static = game_static(np.empty(n_hexes, np.int8), neighbours, action_hexes, distance, np.empty(n, np.int8),
                         np.empty(n, np.int8), np.empty(1, np.int32), max_phases, city_score, loss_penalty,
                         num_actions)
    dynamic = new_dynamic(n, n_hexes)
    generated_board(city, drawn_hex, drawn_faction, static, dynamic)
    start_dynamic(static, dynamic, NEUTRAL)
    return static, dynamic


__all__ = ["GameStatic", "GameDynamic", "game_static", "new_dynamic", "clone_dynamic", "copy_dynamic",
           "start_dynamic", "generated_board", "new_generated_game"]
