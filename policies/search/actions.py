"""Atlatl's faction-level actions, listed and applied two ways that give the same codes.

A faction-level action is a pass (the faction's phase ends) or one unit's move or fire, for
every unit of the faction on move that can still act; unit ``u``'s action ``a`` is coded
``u * num_actions + a`` (a >= 1). It maps onto the env's unit on move exactly: skip the units
before the chosen one, then act with it; a pass skips every unit left.

The plain way builds each unit's action mask from the map. With the six-neighbour actions the
same masks follow from a few bits a hex, kept up to date as units move and fall:

* ``near[f, h]``, the position's part: bit ``k`` is set when action hex ``k`` of hex ``h`` holds
  an effective unit of faction ``f`` (``k`` over the six neighbours, or over all 18 action hexes
  where some unit's fire reaches two hexes);
* the game's tables (``RolloutTables``): ``move_ok[t, h]`` bit ``k`` (``k`` < 6) when a unit of
  type ``t`` may enter the neighbour in direction ``k`` (its cost fits the movement points),
  ``fire_ok[t, h]`` bit ``k`` when action hex ``k`` lies within that type's fire range, and
  ``back[h, k]``, the index under which action hex ``k`` of ``h`` sees ``h``.

A unit of faction ``f`` and type ``t`` on ``h`` then has the actions ``k + 1`` for the bits
``k`` < 6 of ``(move_ok & ~(near[0] | near[1])) | (fire_ok & near[1 - f])``, and a move or
fire target (the rules' ``has_target``) when those bits or ``fire_ok & near[1 - f]`` (fire two
hexes away) are not empty. The actions come out in the plain way's order and number, so a
search draws the same actions with the same generator either way.

:class:`Moves` bundles the choice and its work arrays, so the tree and the evaluators list and
apply actions without knowing which way is in use.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.rules import (CLOCK_FACTION, CLOCK_ON_MOVE, CLOCK_PHASES, DID_FIRE, DID_ILLEGAL, DID_MOVE,
                                      FIRE_RANGE, IMPASSABLE, MOVE_COST, MOVEMENT_POINTS, NUM_ACTIONS_RING1,
                                      NUM_ACTIONS_RING2, advance, apply_decision, draw_integer, end_phase,
                                      legal_action_mask, resolve_decision, unit_action_mask)

#: The faction-level pass.
PASS = 0


class RolloutTables(NamedTuple):
    """A game's tables for the bitboards (see above)."""

    move_ok: np.ndarray  # int64 (unit types, hexes)
    fire_ok: np.ndarray  # int64 (unit types, hexes)
    back: np.ndarray  # int64 (hexes, 18)
    reach: np.ndarray  # int64 (1,): how many action hexes ``near`` keeps (6 when no unit fires further)


class Moves(NamedTuple):
    """How a search lists and applies faction-level actions, and the arrays it does so in."""

    fast: bool  # the bitboards apply (``fill_tables``); else each unit's mask is built
    tables: RolloutTables
    near_root: np.ndarray  # int64 (2, hexes): the root position's bitboards
    near: np.ndarray  # int64 (2, hexes): the work position's
    codes: np.ndarray  # int64 (units * num_actions + 1,): the listed codes
    mask: np.ndarray  # int8 (num_actions,)
    scratch: np.ndarray  # int64 (2, hexes)


@kernel(allocates=False)
def legal_codes(static, dynamic, mask, scratch, codes):
    """The unit on move's legal actions (its env decisions, not faction-level codes) into
    ``codes``, in increasing order; how many (0 when the game is over)."""
    legal_action_mask(static, dynamic, mask, scratch)
    n = 0
    for a in range(mask.shape[0]):
        if mask[a]:
            codes[n] = a
            n += 1
    return n


def new_tables(hexes: int) -> RolloutTables:
    return RolloutTables(np.zeros((4, hexes), np.int64), np.zeros((4, hexes), np.int64),
                         np.full((hexes, NUM_ACTIONS_RING2 - 1), -1, np.int64), np.zeros(1, np.int64))


def rollout_tables(game) -> tuple[RolloutTables, bool]:
    """The bitboards' tables of ``game`` and whether they apply (``fill_tables``)."""
    tables = new_tables(game.grid.size)
    return tables, bool(fill_tables(game.static, tables))


def new_moves(game, max_units: int | None = None) -> Moves:
    """A game's ``Moves``: the bitboards wherever they apply."""
    tables, fast = rollout_tables(game)
    hexes, units = game.grid.size, game.num_units if max_units is None else max_units
    return Moves(fast, tables, np.zeros((2, hexes), np.int64), np.zeros((2, hexes), np.int64),
                 np.empty(units * game.num_actions + 1, np.int64), np.empty(game.num_actions, np.int8),
                 np.empty((2, hexes), np.int64))


# -- the tables -----------------------------------------------------------------------------------

@kernel(allocates=False)
def fill_tables(static, tables):
    """Fill ``tables`` for the board of ``static``; whether the bitboards apply. They do not with
    the 19-action space (moves two hexes away need the movement search), nor on a map whose
    action hexes do not see each other both ways; the searches then list the actions plainly."""
    tables.move_ok[:] = 0
    tables.fire_ok[:] = 0
    tables.back[:] = -1
    if static.num_actions != NUM_ACTIONS_RING1:
        return False
    action_hexes, terrain, distance = static.action_hexes, static.terrain, static.distance
    for h in range(action_hexes.shape[0]):
        for k in range(action_hexes.shape[1]):
            there = action_hexes[h, k]
            if there < 0:
                continue
            for j in range(action_hexes.shape[1]):
                if action_hexes[there, j] == h:
                    tables.back[h, k] = j
                    break
            if tables.back[h, k] < 0:
                return False
            for t in range(MOVE_COST.shape[0]):
                if k < NUM_ACTIONS_RING1 - 1:
                    cost = MOVE_COST[t, terrain[there]]
                    if cost != IMPASSABLE and cost <= MOVEMENT_POINTS:
                        tables.move_ok[t, h] |= 1 << k
                if distance[h, there] <= FIRE_RANGE[t]:
                    tables.fire_ok[t, h] |= 1 << k
    reach = NUM_ACTIONS_RING1 - 1
    for u in range(static.unit_type.shape[0]):
        for h in range(action_hexes.shape[0]):
            if tables.fire_ok[static.unit_type[u], h] >> reach:
                reach = action_hexes.shape[1]
    tables.reach[0] = reach
    return True


# -- the bitboards --------------------------------------------------------------------------------

@kernel(allocates=False)
def start_near(static, dynamic, tables, near):
    """Fill ``near`` (int64, 2 x hexes) for the position ``dynamic``."""
    near[:] = 0
    for u in range(static.unit_faction.shape[0]):
        if dynamic.unit_alive[u]:
            _mark(dynamic.unit_hex[u], static.unit_faction[u], True, static, tables, near)


@kernel(allocates=False)
def _mark(h, faction, present, static, tables, near):
    """A unit of ``faction`` arrives on hex ``h`` (``present``) or leaves it."""
    action_hexes = static.action_hexes
    row = near[faction]
    for k in range(tables.reach[0]):
        there = action_hexes[h, k]
        if there >= 0:
            bit = 1 << tables.back[h, k]
            if present:
                row[there] |= bit
            else:
                row[there] &= ~bit


@kernel(allocates=False)
def _actions_bits(u, static, dynamic, tables, near):
    """Unit ``u``'s actions as bits (bit ``k``: action ``k + 1``), plus bit 6 when it has a
    target but no action (fire two hexes away); 0 when it has no target. The unit must be on
    the map."""
    h = dynamic.unit_hex[u]
    t = static.unit_type[u]
    enemies = near[1 - static.unit_faction[u], h]
    fire = tables.fire_ok[t, h] & enemies
    acts = ((tables.move_ok[t, h] & ~(near[0, h] | near[1, h])) | fire) & 63
    if acts == 0 and fire != 0:
        return 64
    return acts


@kernel(allocates=False)
def _advance_near(static, dynamic, tables, near):
    """The rules' ``advance``, a unit's targets read from the bitboards."""
    unit_faction = static.unit_faction
    unit_alive, unit_done, unit_skipped, clock = dynamic.unit_alive, dynamic.unit_done, dynamic.unit_skipped, \
        dynamic.clock
    while clock[CLOCK_PHASES] < static.max_phases:
        faction = clock[CLOCK_FACTION]
        for u in range(unit_faction.shape[0]):
            if unit_alive[u] and not unit_done[u] and not unit_skipped[u] and unit_faction[u] == faction \
                    and _actions_bits(u, static, dynamic, tables, near) != 0:
                clock[CLOCK_ON_MOVE] = u
                return
        end_phase(static, dynamic)
    clock[CLOCK_ON_MOVE] = -1


@kernel(allocates=False)
def _count_bits(bits):
    n = 0
    bits &= 63
    while bits:
        bits &= bits - 1
        n += 1
    return n


# -- listing the actions --------------------------------------------------------------------------

@kernel(allocates=False)
def list_codes(static, dynamic, codes, mask, scratch, tables, near):
    """Write the legal faction-level actions of the faction on move into ``codes``; return their
    count: pass first, then, for each unit that can act and has not been skipped (in unit
    order), each of its actions; zero when the game is over. With ``tables`` None each unit's
    mask is built from the map (``mask``, ``scratch``), else it is read from the bitboards
    ``near`` (``mask`` None): numba compiles only the way a call takes, since it drops a branch
    that tests a None argument."""
    on_move = dynamic.clock[CLOCK_ON_MOVE]
    if on_move < 0:
        return 0
    codes[0] = PASS
    n = 1
    num_actions = static.num_actions
    faction = dynamic.clock[CLOCK_FACTION]
    unit_faction, unit_alive, unit_done, unit_skipped = static.unit_faction, dynamic.unit_alive, dynamic.unit_done, \
        dynamic.unit_skipped
    for u in range(on_move, unit_faction.shape[0]):
        # the cheap part of the rules' can_act; a unit without targets adds no action below
        if unit_skipped[u] or not unit_alive[u] or unit_done[u] or unit_faction[u] != faction:
            continue
        if tables is None:
            # ``mask`` is never None here; testing it lets numba drop this way where it is
            if mask is not None:
                unit_action_mask(u, static, dynamic, mask, scratch)
                for a in range(1, num_actions):
                    if mask[a]:
                        codes[n] = u * num_actions + a
                        n += 1
        else:
            bits = _actions_bits(u, static, dynamic, tables, near) & 63
            a = 1
            while bits:
                if bits & 1:
                    codes[n] = u * num_actions + a
                    n += 1
                bits >>= 1
                a += 1
    return n


@kernel(allocates=False)
def faction_actions(static, dynamic, codes, mask, scratch):
    """``list_codes`` from each unit's mask. ``codes`` needs ``units * num_actions + 1`` room."""
    return list_codes(static, dynamic, codes, mask, scratch, None, None)


@kernel(allocates=False)
def codes_with_near(static, dynamic, tables, near, codes):
    """``list_codes`` from the bitboards: the same codes in the same order."""
    return list_codes(static, dynamic, codes, None, None, tables, near)


@kernel(allocates=False)
def draw_with_near(static, dynamic, rng, tables, near):
    """A uniform draw among ``faction_actions`` (the same count, the same order), from the
    bitboards without listing them: the faction-level code drawn, or -1 when the game is over."""
    clock = dynamic.clock
    on_move = clock[CLOCK_ON_MOVE]
    if on_move < 0:
        return -1
    faction = clock[CLOCK_FACTION]
    unit_faction, unit_alive, unit_done, unit_skipped = static.unit_faction, dynamic.unit_alive, dynamic.unit_done, \
        dynamic.unit_skipped
    units = unit_faction.shape[0]
    n = 1
    for u in range(on_move, units):
        if unit_alive[u] and not unit_skipped[u] and not unit_done[u] and unit_faction[u] == faction:
            n += _count_bits(_actions_bits(u, static, dynamic, tables, near))
    pick = draw_integer(rng, 0, n)
    if pick == 0:
        return PASS
    pick -= 1
    for u in range(on_move, units):
        if not unit_alive[u] or unit_skipped[u] or unit_done[u] or unit_faction[u] != faction:
            continue
        bits = _actions_bits(u, static, dynamic, tables, near) & 63
        m = _count_bits(bits)
        if pick >= m:
            pick -= m
            continue
        a = 1
        while True:
            if bits & 1:
                if pick == 0:
                    return u * static.num_actions + a
                pick -= 1
            bits >>= 1
            a += 1
    return PASS  # not reached


# -- applying an action ---------------------------------------------------------------------------

@kernel(allocates=False)
def _skip(start, stop, faction, unit_faction, unit_skipped):
    """Mark the units of ``faction`` from ``start`` up to, not including, ``stop`` skipped (the
    arrays themselves, not the game's tuples: the rollouts' hottest loop runs faster so)."""
    for v in range(start, stop):
        if unit_faction[v] == faction:
            unit_skipped[v] = True


@kernel(allocates=False)
def apply_faction_action(code, static, dynamic, scratch):
    """Apply the faction-level action ``code`` through the unit on move; False if illegal.

    Skipping the units before the chosen one (or, for a pass, all of them) one decision at a time
    ends in the same position as marking them skipped and finding the next unit on move once,
    which is what this does: the flags of units that were never on move are cleared again as soon
    as the faction acts or its phase ends.
    """
    clock = dynamic.clock
    on_move = clock[CLOCK_ON_MOVE]
    if on_move < 0:
        return False
    faction = clock[CLOCK_FACTION]
    unit_faction, unit_skipped = static.unit_faction, dynamic.unit_skipped
    if code == PASS:
        _skip(on_move, unit_faction.shape[0], faction, unit_faction, unit_skipped)
        advance(static, dynamic)
        return True
    num_actions = static.num_actions
    unit = code // num_actions
    if unit > on_move:
        _skip(on_move, unit, faction, unit_faction, unit_skipped)
        advance(static, dynamic)
    if clock[CLOCK_ON_MOVE] != unit:
        return False
    return apply_decision(code - unit * num_actions, static, dynamic, scratch)[0] != DID_ILLEGAL


@kernel(allocates=False)
def apply_with_near(code, static, dynamic, tables, near, scratch):
    """``apply_faction_action`` of a legal ``code``, keeping ``near`` up to date.

    The chosen unit can act and every unit of its faction before it is skipped or cannot, so it
    is the one ``advance`` would put on move; after its decision the next unit on move is found
    from the bitboards.
    """
    clock = dynamic.clock
    on_move = clock[CLOCK_ON_MOVE]
    faction = clock[CLOCK_FACTION]
    unit_faction, unit_skipped = static.unit_faction, dynamic.unit_skipped
    if code == PASS:
        _skip(on_move, unit_faction.shape[0], faction, unit_faction, unit_skipped)
        _advance_near(static, dynamic, tables, near)
        return
    num_actions = static.num_actions
    unit = code // num_actions
    _skip(on_move, unit, faction, unit_faction, unit_skipped)
    clock[CLOCK_ON_MOVE] = unit
    did, target, _, killed, here, there = resolve_decision(code - unit * num_actions, static, dynamic, scratch)
    if did == DID_MOVE:
        _mark(here, faction, False, static, tables, near)
        _mark(there, faction, True, static, tables, near)
    elif did == DID_FIRE and killed:
        _mark(there, static.unit_faction[target], False, static, tables, near)
    _advance_near(static, dynamic, tables, near)


# -- either way, through ``Moves`` ----------------------------------------------------------------

@kernel(allocates=False)
def moves_at_root(static, root, moves):
    """Ready ``moves`` for searches from ``root``: its bitboards, where they apply."""
    if moves.fast:
        start_near(static, root, moves.tables, moves.near_root)


@kernel(allocates=False)
def moves_from_root(moves):
    """The work position is the root again: so are its bitboards."""
    if moves.fast:
        near, near_root = moves.near, moves.near_root
        for f in range(2):
            for h in range(near.shape[1]):
                near[f, h] = near_root[f, h]


@kernel(allocates=False)
def moves_from_scratch(static, dynamic, moves):
    """The work position ``dynamic`` was reached otherwise: its bitboards afresh."""
    if moves.fast:
        start_near(static, dynamic, moves.tables, moves.near)


@kernel(allocates=False)
def moves_list(static, dynamic, moves):
    """``list_codes`` of the work position into ``moves.codes``; their count."""
    if moves.fast:
        return list_codes(static, dynamic, moves.codes, None, None, moves.tables, moves.near)
    return list_codes(static, dynamic, moves.codes, moves.mask, moves.scratch, None, None)


@kernel(allocates=False)
def moves_apply(code, static, dynamic, moves):
    """Apply the legal faction-level ``code`` to the work position."""
    if moves.fast:
        apply_with_near(code, static, dynamic, moves.tables, moves.near, moves.scratch)
    else:
        apply_faction_action(code, static, dynamic, moves.scratch)


__all__ = ["PASS", "Moves", "RolloutTables", "apply_faction_action", "apply_with_near", "codes_with_near",
           "draw_with_near", "faction_actions", "fill_tables", "legal_codes", "list_codes", "moves_apply", "moves_at_root",
           "moves_from_root", "moves_from_scratch", "moves_list", "new_moves", "new_tables", "rollout_tables",
           "start_near"]
