"""The Atlatl combat model: names, rule tables and the rules as kernels.

This module is the single home of every rule. It imports nothing from gymnasium or pettingzoo:
the env, the observations and the policies all read the game through the kernels here, or
through their Python faces in :mod:`atlatl_marl.engine.game` (``Game``, ``GameState``,
``Event``), which offer an API in the spirit of OpenSpiel: ``Game(scenario)`` is the static
description (map, unit roster, scoring) and ``game.new_initial_state()`` gives a
``GameState`` with ``legal_actions()``, ``apply_action()``, ``clone()``, ``score``,
``returns()`` and ``is_terminal()``.

Decisions. A phase belongs to one faction. Each decision is about that faction's *unit on
move*: the first unit, in unit order, that can still act (effective, not yet moved or fired
this phase, and with at least one move or fire target) and that has not been skipped since
the faction last acted. Action 0 skips it; action ``k`` in 1..6 acts on the neighbour in
direction ``k - 1``; with the 19-action space, 7..18 act on the ring-2 hexes in Atlatl's
order. "Acting" on a hex is firing at the enemy standing there when that enemy is in range,
or moving there when it is a move target. When every unit that can still act has been skipped
since the faction's last action, the phase ends.

Layout. The rules are *kernels*: plain functions over numpy arrays, compiled by numba when it
is installed (see :mod:`atlatl_marl.engine.compile`) and interpreted otherwise, so a whole game
can run compiled without a second copy of any rule. A game is two named tuples of arrays,
defined (with their one builder) in :mod:`atlatl_marl.engine.state`:

* ``static``, a ``GameStatic`` (per game): ``terrain``, ``neighbours``, ``action_hexes``,
  ``distance``, ``unit_type``, ``unit_faction``, ``city_hexes``, and the scalars
  ``max_phases`` (int), ``city_score_each`` (float), ``loss_penalty`` (float) and
  ``num_actions`` (int);
* ``dynamic``, a ``GameDynamic`` (per position): ``unit_strength``, ``unit_hex``,
  ``unit_alive``, ``unit_done``, ``unit_skipped``, ``occupant``, ``city_owner``, ``clock``
  and ``score``; ``clock`` is ``[phases complete, faction on move, unit on move]`` (int64,
  indexed by ``CLOCK_PHASES``, ``CLOCK_FACTION``, ``CLOCK_ON_MOVE``; the unit is -1 once the
  game is over) and ``score`` is ``[blue's score]``, small arrays the kernels change in place.

Kernels read them by field name (``static.unit_faction``, ``dynamic.clock[CLOCK_ON_MOVE]``).
"""

from __future__ import annotations

import numpy as np

from atlatl_marl.engine.compile import kernel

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
#: An upper bound on one shot's damage per point of the shooter's strength: the firepower and
#: terrain tables at their largest.
LARGEST_HIT_PER_STRENGTH = float(FIREPOWER.max()) * float(TERRAIN_DAMAGE.max()) * DAMAGE_SCALE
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

# Indices into ``dynamic.clock`` (see the module docstring).
CLOCK_PHASES, CLOCK_FACTION, CLOCK_ON_MOVE = 0, 1, 2

# What a decision did (``apply_decision``'s first result).
DID_ILLEGAL, DID_SKIP, DID_MOVE, DID_FIRE = -1, 0, 1, 2
EVENT_KINDS = {DID_SKIP: "skip", DID_MOVE: "move", DID_FIRE: "fire"}


# --- Kernels: the rules as functions over arrays ------------------------------------------

@kernel(allocates=False)
def score_change_range(blue_strength, red_strength, largest_shot, blue_units, red_units, loss_penalty, city_score,
                       phase_ends):
    """Bounds ``(lowest, highest)`` on how much blue's score can still change.

    From the scoring rules: damage scored on a unit is at most its strength plus one shot (a shot
    larger than what is left of a unit is scored in full), damage on red adds to blue's score,
    damage on blue adds ``loss_penalty`` times itself, and each phase end moves the score by at
    most ``|city_score|`` (the city points summed over the cities). ``*_strength`` are a
    faction's total strength, ``*_units`` its unit count.
    """
    blue_reach = blue_strength + blue_units * largest_shot
    red_reach = red_strength + red_units * largest_shot
    cities = abs(city_score) * phase_ends
    lowest = min(0.0, loss_penalty) * blue_reach - cities
    highest = red_reach + max(0.0, loss_penalty) * blue_reach + cities
    return lowest, highest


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
    if not dynamic.unit_alive[u] or dynamic.unit_done[u] or static.unit_faction[u] != dynamic.clock[CLOCK_FACTION]:
        return False
    return has_target(u, static.unit_type, static.unit_faction, dynamic.unit_hex, static.terrain, static.neighbours,
                      static.action_hexes, dynamic.occupant, static.distance)


@kernel(allocates=False)
def faction_strength(faction, static, dynamic):
    """Total strength of the faction's effective units, summed in unit order."""
    unit_faction = static.unit_faction
    unit_strength, unit_alive = dynamic.unit_strength, dynamic.unit_alive
    total = 0.0
    for u in range(unit_faction.shape[0]):
        if unit_alive[u] and unit_faction[u] == faction:
            total += unit_strength[u]
    return total


@kernel(allocates=False)
def update_city_owners(static, dynamic):
    """Each city hex occupied by a unit becomes that unit's faction's."""
    unit_faction, occupant, city_owner = static.unit_faction, dynamic.occupant, dynamic.city_owner
    for h in static.city_hexes:
        if occupant[h] >= 0:
            city_owner[h] = unit_faction[occupant[h]]


@kernel(allocates=False)
def city_points(static, dynamic):
    """What a phase end adds to blue's score for the cities as they are owned now.

    As Atlatl does it: summed city by city, then added to the score in one go (the order of the
    additions decides the last bit when a city is worth 24 / n).
    """
    city_owner = dynamic.city_owner
    each = static.city_score_each
    delta = 0.0
    for h in static.city_hexes:
        if city_owner[h] == BLUE:
            delta += each
        elif city_owner[h] == RED:
            delta -= each
    return delta


@kernel(allocates=False)
def end_phase(static, dynamic):
    """Cities change hands, the city score is added, the other faction moves."""
    clock = dynamic.clock
    update_city_owners(static, dynamic)
    dynamic.score[0] += city_points(static, dynamic)
    clock[CLOCK_PHASES] += 1
    clock[CLOCK_FACTION] = 1 - clock[CLOCK_FACTION]
    dynamic.unit_done[:] = False
    dynamic.unit_skipped[:] = False


@kernel(allocates=False)
def advance(static, dynamic):
    """Find the next unit on move, ending phases (and the game) as needed."""
    unit_type, unit_faction, terrain = static.unit_type, static.unit_faction, static.terrain
    neighbours, action_hexes, distance = static.neighbours, static.action_hexes, static.distance
    unit_hex, unit_alive, occupant, clock = dynamic.unit_hex, dynamic.unit_alive, dynamic.occupant, dynamic.clock
    unit_done, unit_skipped = dynamic.unit_done, dynamic.unit_skipped
    while clock[CLOCK_PHASES] < static.max_phases:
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
    u = dynamic.clock[CLOCK_ON_MOVE]
    if u < 0:
        mask[:] = 0
        return
    unit_action_mask(u, static, dynamic, mask, scratch)


@kernel(allocates=False)
def unit_action_mask(u, static, dynamic, mask, scratch):
    """Fill ``mask`` with the actions unit ``u`` would have if it were on move: skip, and each
    action pointing at a move or fire target (the search enumerates a faction's units with it)."""
    action_hexes, unit_type, unit_faction = static.action_hexes, static.unit_type, static.unit_faction
    unit_hex, occupant = dynamic.unit_hex, dynamic.occupant
    mask[:] = 0
    mask[SKIP] = 1
    here = unit_hex[u]
    num_actions = static.num_actions
    if num_actions == NUM_ACTIONS_RING1:
        # only the six neighbours have actions: a free one is a move target when its cost fits
        # (the search below finds exactly these), an occupied one a fire target when in range
        for k in range(NUM_ACTIONS_RING1 - 1):
            there = action_hexes[here, k]
            if there < 0:
                continue
            target = occupant[there]
            if target >= 0:
                if in_fire_range(u, target, unit_type, unit_faction, unit_hex, occupant, static.distance):
                    mask[k + 1] = 1
            else:
                cost = MOVE_COST[unit_type[u], static.terrain[there]]
                if cost != IMPASSABLE and cost <= MOVEMENT_POINTS:
                    mask[k + 1] = 1
        return
    n = move_targets(here, unit_type[u], static.terrain, static.neighbours, occupant, scratch[0], scratch[1])
    for k in range(n):
        a = action_towards(here, scratch[0, k], action_hexes, num_actions)
        if a > 0:
            mask[a] = 1
    n = fire_targets(u, unit_type, unit_faction, unit_hex, action_hexes, occupant, static.distance, scratch[0])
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
    result = resolve_decision(action, static, dynamic, scratch)
    if result[0] != DID_ILLEGAL:
        advance(static, dynamic)
    return result


@kernel(allocates=False)
def resolve_decision(action, static, dynamic, scratch):
    """``apply_decision`` up to, not including, finding the next unit on move (``advance``).

    The unit on move skips, moves or fires and the flags change as ``apply_decision`` says; the
    clock still names the unit that decided. The search calls it to find the next unit on move
    from the action masks it keeps up to date (``policies.search``), which is ``advance`` in fewer
    steps.
    """
    terrain, unit_type, unit_faction = static.terrain, static.unit_type, static.unit_faction
    unit_strength, unit_hex, unit_alive = dynamic.unit_strength, dynamic.unit_hex, dynamic.unit_alive
    action_hexes, occupant = static.action_hexes, dynamic.occupant
    u = dynamic.clock[CLOCK_ON_MOVE]
    if u < 0:
        return DID_ILLEGAL, -1, 0.0, False, -1, -1
    here = unit_hex[u]
    if action == SKIP:
        dynamic.unit_skipped[u] = True
        return DID_SKIP, -1, 0.0, False, -1, -1
    if action < 0 or action >= static.num_actions:
        return DID_ILLEGAL, -1, 0.0, False, here, -1
    there = action_hexes[here, action - 1]
    if there < 0:
        return DID_ILLEGAL, -1, 0.0, False, here, -1
    target = occupant[there]
    did = DID_ILLEGAL
    scored = 0.0
    killed = False
    if target >= 0 and in_fire_range(u, target, unit_type, unit_faction, unit_hex, occupant, static.distance):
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
            dynamic.score[0] += scored
        else:
            dynamic.score[0] += static.loss_penalty * scored
        did = DID_FIRE
    elif target < 0:
        if action < NUM_ACTIONS_RING1:  # a neighbour: reached directly when its cost fits, or not at all
            cost = MOVE_COST[unit_type[u], terrain[there]]
            reachable = cost != IMPASSABLE and cost <= MOVEMENT_POINTS
        else:
            reachable = False
            n = move_targets(here, unit_type[u], terrain, static.neighbours, occupant, scratch[0], scratch[1])
            for k in range(n):
                if scratch[0, k] == there:
                    reachable = True
                    break
        if reachable:
            occupant[here] = -1
            occupant[there] = u
            unit_hex[u] = there
            did = DID_MOVE
    if did == DID_ILLEGAL:
        return DID_ILLEGAL, -1, 0.0, False, here, -1
    dynamic.unit_done[u] = True
    unit_skipped = dynamic.unit_skipped
    for v in range(unit_faction.shape[0]):  # the faction acted: its skipped units are asked again
        if unit_faction[v] == unit_faction[u]:
            unit_skipped[v] = False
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

