"""Search on the compiled engine: flat Monte Carlo and Atlatl's UCT, as interchangeable policies.

Both run inside numba kernels over the engine's named state (copy a position, apply decisions,
play it out with a built-in policy's kernel), so no Python runs per rollout, and both draw every
random number from the generator the policy is reset with: in ``atlatl pit`` that is the game's
one generator, so a game is the same whatever the worker count.

**Flat Monte Carlo** (``flat-mc``) scores each legal action of the unit on move by ``rollouts``
play-outs to the end and takes the best mean for its faction (the first on ties).

**UCT** (``mcts``) is Atlatl's ``mctsearch.uct_search`` as its ``mcts`` AI plays it:

* the tree spans both factions' decisions, over Atlatl's faction-level actions: pass (the
  faction's phase ends) or one unit's move or fire, for every unit that can still act;
* a node's untried actions are expanded in a uniformly random order (Atlatl shuffles them);
* selection maximises ``mean + c * sqrt(ln(parent visits) / visits)``, each node's mean taken
  from the side of the faction that moved into it, with ``c`` by default the scenario's score
  range over sqrt(2) (the range as Atlatl's ``mcts`` AI computes it: red's strength plus the
  cities' most, down to the loss penalty times blue's strength less the cities' most);
* rollouts play uniformly random faction-level actions, pass included, to the end;
* the search stops when the root has seen the budget of rollouts (or, with ``ms``, when the
  time is up) and the faction plays the most valued line of the tree for as long as it is on
  move, searching again when the line runs out.

A faction-level action maps onto the env's unit on move exactly: skip the units before the
chosen one, then act with it; a pass skips every unit left. The tree lives in preallocated
arrays: at most ``nodes`` nodes; once they are used, iterations go on as rollouts from the
leaves without growing the tree.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.game import GameState
from atlatl_marl.engine.rules import (BLUE, CLOCK_FACTION, CLOCK_ON_MOVE, CLOCK_PHASES, DID_FIRE, DID_ILLEGAL,
                                      DID_MOVE, FIRE_RANGE, IMPASSABLE, MOVE_COST, MOVEMENT_POINTS, NUM_ACTIONS_RING1,
                                      NUM_ACTIONS_RING2, SKIP, URBAN, advance, apply_decision, draw_integer, end_phase,
                                      legal_action_mask, resolve_decision, unit_action_mask)
from atlatl_marl.engine.random_stream import (STREAM_HAS_UINT32, STREAM_INC_HIGH, STREAM_INC_LOW, STREAM_SIZE,
                                              STREAM_STATE_HIGH, STREAM_STATE_LOW, STREAM_UINT32, as_stream)
from atlatl_marl.engine.state import GameDynamic, copy_dynamic, new_dynamic

from .base import SeededPolicy
from .builtin import play_loop
from .kinds import ROLLOUT_KINDS, UNIFORM_ROLLOUT
from .registry import DEFAULT_NODES, MAX_MS, MAX_NODES, MAX_ROLLOUTS

#: The faction-level pass; unit ``u``'s action ``a`` is coded ``u * num_actions + a`` (a >= 1).
PASS = 0
#: The longest line a UCT search plays from its tree.
LINE_ROOM = 4096


# -- faction-level actions ------------------------------------------------------------------------

@kernel(allocates=False)
def faction_actions(static, dynamic, codes, mask, scratch):
    """Write Atlatl's legal actions of the faction on move into ``codes``; return their count.

    Pass first, then, for each unit that can act and has not been skipped (in unit order), each
    of its actions. Zero when the game is over. ``codes`` needs ``units * num_actions + 1`` room.
    """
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
        # can_act's cheap tests; a unit without targets adds no action to the mask below
        if unit_skipped[u] or not unit_alive[u] or unit_done[u] or unit_faction[u] != faction:
            continue
        unit_action_mask(u, static, dynamic, mask, scratch)
        for a in range(1, num_actions):
            if mask[a]:
                codes[n] = u * num_actions + a
                n += 1
    return n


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
    unit_faction, unit_skipped = static.unit_faction, dynamic.unit_skipped
    if code == PASS:
        faction = clock[CLOCK_FACTION]
        for v in range(on_move, unit_faction.shape[0]):
            if unit_faction[v] == faction:
                unit_skipped[v] = True
        advance(static, dynamic)
        return True
    num_actions = static.num_actions
    unit = code // num_actions
    if unit > on_move:
        faction = clock[CLOCK_FACTION]
        for v in range(on_move, unit):
            if unit_faction[v] == faction:
                unit_skipped[v] = True
        advance(static, dynamic)
    if clock[CLOCK_ON_MOVE] != unit:
        return False
    return apply_decision(code - unit * num_actions, static, dynamic, scratch)[0] != DID_ILLEGAL


# -- the faction's actions from bitboards ----------------------------------------------------------
#
# A uniform faction-level rollout draws among every legal action of the faction on move at every
# decision. ``faction_actions`` finds them by building every unit's action mask from the map;
# with the six-neighbour actions the same masks follow from a few bits a hex, kept up to date as
# units move and fall:
#
# * ``near[f, h]``, the position's part: bit ``k`` is set when action hex ``k`` of hex ``h`` holds
#   an effective unit of faction ``f`` (``k`` over the six neighbours, or over all 18 action hexes
#   where some unit's fire reaches two hexes);
# * the game's tables (``RolloutTables``): ``move_ok[t, h]`` bit ``k`` (``k`` < 6) when a unit of
#   type ``t`` may enter the neighbour in direction ``k`` (its cost fits the movement points),
#   ``fire_ok[t, h]`` bit ``k`` when action hex ``k`` lies within that type's fire range, and
#   ``back[h, k]``, the index under which action hex ``k`` of ``h`` sees ``h``.
#
# A unit of faction ``f`` and type ``t`` on ``h`` then has the actions ``k + 1`` for the bits
# ``k`` < 6 of ``(move_ok & ~(near[0] | near[1])) | (fire_ok & near[1 - f])``, and a move or
# fire target (the rules' ``has_target``) when those bits or ``fire_ok & near[1 - f]`` (fire two
# hexes away) are not empty. The actions come out in ``faction_actions``'s order and number, so
# a rollout draws the same actions with the same generator.

class RolloutTables(NamedTuple):
    """A game's tables for the bitboard rollout (see above)."""

    move_ok: np.ndarray  # int64 (unit types, hexes)
    fire_ok: np.ndarray  # int64 (unit types, hexes)
    back: np.ndarray  # int64 (hexes, 18)
    reach: np.ndarray  # int64 (1,): how many action hexes ``near`` keeps (6 when no unit fires further)


def rollout_tables(game) -> tuple[RolloutTables, bool]:
    """The bitboard rollout's tables of ``game`` and whether they apply: not with the 19-action
    space (moves two hexes away need the movement search), nor on a map whose action hexes do
    not see each other both ways; the searches then enumerate ``faction_actions`` afresh."""
    static = game.static
    hexes = static.terrain.shape[0]
    tables = RolloutTables(np.zeros((4, hexes), np.int64), np.zeros((4, hexes), np.int64),
                           np.full((hexes, static.action_hexes.shape[1]), -1, np.int64), np.zeros(1, np.int64))
    usable = static.num_actions == NUM_ACTIONS_RING1 and bool(_fill_tables(static, tables))
    return tables, usable


@kernel(allocates=False)
def _fill_tables(static, tables):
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


@kernel(allocates=False)
def draw_with_near(static, dynamic, rng, tables, near):
    """A uniform draw among ``faction_actions`` (the same count, the same order), from the
    bitboards: the faction-level code drawn, or -1 when the game is over."""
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


@kernel(allocates=False)
def codes_with_near(static, dynamic, tables, near, codes):
    """``faction_actions`` from the bitboards: the same codes in the same order."""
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
        if not unit_alive[u] or unit_skipped[u] or unit_done[u] or unit_faction[u] != faction:
            continue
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
        for v in range(on_move, unit_faction.shape[0]):
            if unit_faction[v] == faction:
                unit_skipped[v] = True
        _advance_near(static, dynamic, tables, near)
        return
    num_actions = static.num_actions
    unit = code // num_actions
    for v in range(on_move, unit):
        if unit_faction[v] == faction:
            unit_skipped[v] = True
    clock[CLOCK_ON_MOVE] = unit
    did, target, _, killed, here, there = resolve_decision(code - unit * num_actions, static, dynamic, scratch)
    if did == DID_MOVE:
        _mark(here, faction, False, static, tables, near)
        _mark(there, faction, True, static, tables, near)
    elif did == DID_FIRE and killed:
        _mark(there, unit_faction[target], False, static, tables, near)
    _advance_near(static, dynamic, tables, near)


@kernel(allocates=False)
def uniform_play_out(static, dynamic, rng, tables, near, scratch):
    """Play ``dynamic`` (whose ``near`` is up to date) to the end with uniformly random
    faction-level actions on both sides; blue's score."""
    while True:
        code = draw_with_near(static, dynamic, rng, tables, near)
        if code < 0:
            return dynamic.score[0]
        apply_with_near(code, static, dynamic, tables, near, scratch)


@kernel(allocates=False)
def play_out(rollout, static, dynamic, rng, codes, memory, mask, scratch):
    """Play ``dynamic`` to the end with the rollout policy ``rollout`` on both sides; blue's score."""
    if rollout == UNIFORM_ROLLOUT:
        while dynamic.clock[CLOCK_ON_MOVE] >= 0:
            n = faction_actions(static, dynamic, codes, mask, scratch)
            apply_faction_action(codes[draw_integer(rng, 0, n)], static, dynamic, scratch)
        return dynamic.score[0]
    memory[:] = -1
    return play_loop(static, dynamic, rng, rollout, rollout, memory, mask, scratch)[0]


# -- flat Monte Carlo -----------------------------------------------------------------------------

@kernel(allocates=False)
def flat_mc_decision(static, root, work, rng, rollouts, rollout, candidates, values, codes, memory, mask, scratch):
    """The unit on move's legal action with the best mean of ``rollouts`` play-outs for its
    faction, and the play-outs run (none when only one action is legal).

    ``values[a]`` is left holding action ``a``'s mean for the faction on move (-inf where it is
    illegal; with one legal action, that action's 0.0, since nothing was played): a teacher's
    per-action estimates, which learning from search regresses on."""
    legal_action_mask(static, root, mask, scratch)
    n = 0
    for a in range(mask.shape[0]):
        values[a] = -math.inf
        if mask[a]:
            candidates[n] = a
            n += 1
    if n == 1:
        values[candidates[0]] = 0.0
        return candidates[0], 0
    side = 1.0 if root.clock[CLOCK_FACTION] == BLUE else -1.0
    best_action = candidates[0]
    best = -math.inf
    for k in range(n):
        total = 0.0
        for _ in range(rollouts):
            copy_dynamic(work, root)
            apply_decision(candidates[k], static, work, scratch)
            total += play_out(rollout, static, work, rng, codes, memory, mask, scratch)
        mean = side * total / rollouts
        values[candidates[k]] = mean
        if mean > best:
            best = mean
            best_action = candidates[k]
    return best_action, n * rollouts


@kernel(allocates=False)
def flat_mc_decision_on_stream(static, root, work, stream, rollouts, rollout, candidates, values, codes, memory, mask,
                               scratch):
    """``flat_mc_decision`` drawing from the generator state ``stream`` (see ``GeneratorStream``)."""
    return flat_mc_decision(static, root, work, as_stream(stream), rollouts, rollout, candidates, values, codes,
                            memory, mask, scratch)


# -- UCT ------------------------------------------------------------------------------------------

class SearchTree(NamedTuple):
    """The UCT tree in preallocated arrays, one entry a node (node 0 is the root)."""

    parent: np.ndarray  # int32
    first_child: np.ndarray  # int32, -1: none yet
    last_child: np.ndarray  # int32
    next_sibling: np.ndarray  # int32, -1: the last child
    children: np.ndarray  # int32: how many are expanded
    legal: np.ndarray  # int32: how many actions its position has
    action: np.ndarray  # int64: the faction-level action that led here
    side: np.ndarray  # float64: +1 when blue made that action, -1 when red did
    visits: np.ndarray  # int64
    total: np.ndarray  # float64: the rollouts' scores from ``side``'s point of view
    size: np.ndarray  # int64 (1,): nodes in use


def new_tree(capacity: int) -> SearchTree:
    return SearchTree(np.empty(capacity, np.int32), np.empty(capacity, np.int32), np.empty(capacity, np.int32),
                      np.empty(capacity, np.int32), np.empty(capacity, np.int32), np.empty(capacity, np.int32),
                      np.empty(capacity, np.int64), np.empty(capacity), np.empty(capacity, np.int64),
                      np.empty(capacity), np.zeros(1, np.int64))


@kernel(allocates=False)
def _new_node(tree, parent, action, side, legal):
    node = tree.size[0]
    tree.size[0] = node + 1
    tree.parent[node] = parent
    tree.first_child[node] = -1
    tree.last_child[node] = -1
    tree.next_sibling[node] = -1
    tree.children[node] = 0
    tree.legal[node] = legal
    tree.action[node] = action
    tree.side[node] = side
    tree.visits[node] = 0
    tree.total[node] = 0.0
    if parent >= 0:
        if tree.first_child[parent] < 0:
            tree.first_child[parent] = node
        else:
            tree.next_sibling[tree.last_child[parent]] = node
        tree.last_child[parent] = node
        tree.children[parent] += 1
    return node


@kernel(allocates=False)
def uct_start(static, root, tree, codes, mask, scratch, tables, fast, near_root):
    """Empty the tree down to its root, the position ``root`` (with ``fast``, the bitboards'
    tables apply: ``near_root`` is filled for it)."""
    tree.size[0] = 0
    if fast:
        start_near(static, root, tables, near_root)
    _new_node(tree, -1, PASS, 1.0, faction_actions(static, root, codes, mask, scratch))


@kernel(allocates=False)
def _is_child_action(tree, node, code):
    child = tree.first_child[node]
    while child >= 0:
        if tree.action[child] == code:
            return True
        child = tree.next_sibling[child]
    return False


@kernel(allocates=False)
def _faction_codes(static, dynamic, codes, mask, scratch, tables, fast, near):
    if fast:
        return codes_with_near(static, dynamic, tables, near, codes)
    return faction_actions(static, dynamic, codes, mask, scratch)


@kernel(allocates=False)
def _apply(code, static, dynamic, scratch, tables, fast, near):
    if fast:
        apply_with_near(code, static, dynamic, tables, near, scratch)
    else:
        apply_faction_action(code, static, dynamic, scratch)


@kernel(allocates=False)
def _expand(static, work, rng, tree, node, codes, mask, scratch, tables, fast, near):
    """Add one of ``node``'s untried actions, drawn uniformly, and move ``work`` there."""
    n = _faction_codes(static, work, codes, mask, scratch, tables, fast, near)
    pick = draw_integer(rng, 0, n - tree.children[node])
    code = PASS
    for k in range(n):
        if not _is_child_action(tree, node, codes[k]):
            if pick == 0:
                code = codes[k]
                break
            pick -= 1
    side = 1.0 if work.clock[CLOCK_FACTION] == BLUE else -1.0
    _apply(code, static, work, scratch, tables, fast, near)
    return _new_node(tree, node, code, side, _faction_codes(static, work, codes, mask, scratch, tables, fast, near))


@kernel(allocates=False)
def _best_child(tree, node, c):
    """The child with the highest UCB merit (the first on ties, as Python's ``max``)."""
    log_visits = math.log(tree.visits[node])
    best_child = -1
    best = -math.inf
    child = tree.first_child[node]
    while child >= 0:
        visits = tree.visits[child]
        merit = tree.total[child] / visits + c * math.sqrt(log_visits / visits)
        if merit > best:
            best = merit
            best_child = child
        child = tree.next_sibling[child]
    return best_child


@kernel(allocates=False)
def uct_iterations(static, root, work, rng, tree, iterations, c, rollout, codes, memory, mask, scratch, tables, fast,
                   near_root, near):
    """Run ``iterations`` more select / expand / roll out / back up passes; returns rollouts run.

    With ``fast`` the positions' bitboards (``near``, from ``near_root``) find the faction's
    actions, which are the same as ``faction_actions`` finds, in the same order."""
    capacity = tree.parent.shape[0]
    for _ in range(iterations):
        copy_dynamic(work, root)
        if fast:
            for f in range(2):
                for h in range(near.shape[1]):
                    near[f, h] = near_root[f, h]
        node = 0
        while work.clock[CLOCK_ON_MOVE] >= 0:
            if tree.children[node] < tree.legal[node]:
                if tree.size[0] < capacity:
                    node = _expand(static, work, rng, tree, node, codes, mask, scratch, tables, fast, near)
                break
            node = _best_child(tree, node, c)
            _apply(tree.action[node], static, work, scratch, tables, fast, near)
        if fast and rollout == UNIFORM_ROLLOUT:
            score = uniform_play_out(static, work, rng, tables, near, scratch)
        else:
            score = play_out(rollout, static, work, rng, codes, memory, mask, scratch)
        while node >= 0:
            tree.visits[node] += 1
            tree.total[node] += tree.side[node] * score
            node = tree.parent[node]
    return iterations


@kernel(allocates=False)
def uct_iterations_on_stream(static, root, work, stream, tree, iterations, c, rollout, codes, memory, mask, scratch,
                             tables, fast, near_root, near):
    """``uct_iterations`` drawing from the generator state ``stream`` (see ``GeneratorStream``)."""
    return uct_iterations(static, root, work, as_stream(stream), tree, iterations, c, rollout, codes, memory, mask,
                          scratch, tables, fast, near_root, near)


@kernel(allocates=False)
def best_line(tree, side, out):
    """Write the root's most valued line (highest mean at each node) into ``out`` for as long as
    the faction of ``side`` (+1 blue, -1 red) makes its moves; return its length."""
    n = 0
    node = 0
    while tree.first_child[node] >= 0 and n < out.shape[0]:
        best = -math.inf
        best_child = -1
        child = tree.first_child[node]
        while child >= 0:
            mean = tree.total[child] / tree.visits[child]
            if mean > best:
                best = mean
                best_child = child
            child = tree.next_sibling[child]
        if tree.side[best_child] != side:
            break
        out[n] = tree.action[best_child]
        n += 1
        node = best_child
    return n


def merit_constant(game) -> float:
    """Atlatl's UCB constant for a scenario: its score range over sqrt(2), the range as Atlatl's
    ``mcts`` AI computes it from the starting strengths, ``cityScore``, ``maxPhases`` and
    ``lossPenalty``."""
    scenario = game.scenario
    blue = sum(u.strength for u in scenario.units if u.faction == BLUE)
    red = sum(u.strength for u in scenario.units if u.faction != BLUE)
    has_cities = bool(np.any(np.asarray(scenario.terrain).reshape(-1) == URBAN))
    cities = float(scenario.city_score) * int(scenario.max_phases) if has_cities else 0.0
    highest = red + cities
    lowest = float(scenario.loss_penalty) * blue - cities
    return (highest - lowest) / math.sqrt(2)


# -- a search as a compiled loop's opponent ------------------------------------------------------

FLAT_MC_ROOM, MCTS_ROOM = 0, 1


class OpponentRoom(NamedTuple):
    """A search lent to a compiled loop as its opponent (the lockstep vector env,
    ``atlatl_marl.envs.learner.play_until_learner``): its settings, its work arrays sized for the
    loop's largest game, and what UCT keeps of each game between its decisions (its planned
    line, Atlatl's merit constant). The generator is the loop's, one a game; ``current`` names
    the game being played (``opponent_game``), ``opponent_start`` readies a game's row."""

    kind: int  # FLAT_MC_ROOM or MCTS_ROOM
    rollouts: int
    rollout: int  # the rollout kind (policies.kinds)
    c: float  # UCT's constant; NaN: each game's merit constant
    work: GameDynamic  # the largest game's shapes; a game uses its first units
    candidates: np.ndarray  # int64 (num_actions,)
    values: np.ndarray  # float64 (num_actions,)
    codes: np.ndarray  # int64 (max units * num_actions + 1,)
    memory: np.ndarray  # int64 (2, 2)
    tree: SearchTree
    line: np.ndarray  # int64: best_line's room, as long as UCTSearch's
    tables: RolloutTables  # the bitboards' tables, filled for each search's board
    near_root: np.ndarray  # int64 (2, hexes)
    near: np.ndarray  # int64 (2, hexes)
    plan: np.ndarray  # int64 (games, max units + 2): each game's planned line (see UCTSearch.act)
    plan_head: np.ndarray  # int64 (games,): the next entry to play
    plan_len: np.ndarray  # int64 (games,)
    plan_key: np.ndarray  # int64 (games, 2): (phases complete, faction) the line was planned for
    merit: np.ndarray  # float64 (games,)
    current: np.ndarray  # int64 (1,)


def new_opponent_room(kind: int, rollouts: int, rollout: int, c: float, tree_nodes: int, max_units: int, hexes: int,
                      num_actions: int, games: int) -> OpponentRoom:
    tables = RolloutTables(np.zeros((4, hexes), np.int64), np.zeros((4, hexes), np.int64),
                           np.full((hexes, NUM_ACTIONS_RING2 - 1), -1, np.int64), np.zeros(1, np.int64))
    return OpponentRoom(kind, rollouts, rollout, c, new_dynamic(max_units, hexes), np.empty(num_actions, np.int64),
                        np.empty(num_actions, np.float64), np.empty(max_units * num_actions + 1, np.int64),
                        np.full((2, 2), -1, np.int64), new_tree(tree_nodes), np.empty(LINE_ROOM, np.int64), tables,
                        np.zeros((2, hexes), np.int64), np.zeros((2, hexes), np.int64),
                        np.zeros((games, max_units + 2), np.int64), np.zeros(games, np.int64),
                        np.zeros(games, np.int64), np.full((games, 2), -1, np.int64), np.zeros(games),
                        np.zeros(1, np.int64))


@kernel(allocates=False)
def opponent_game(room, k):
    """The room serves game ``k`` until told otherwise."""
    room.current[0] = k


@kernel(allocates=False)
def opponent_start(room, k, static, dynamic, city_score):
    """Game ``k`` starts from ``dynamic`` (its first position; ``city_score``, the scenario's,
    before it is shared among the cities): no line planned, and Atlatl's merit constant as
    ``merit_constant`` computes it from the starting strengths."""
    room.plan_head[k] = 0
    room.plan_len[k] = 0
    room.plan_key[k, 0] = -1
    room.plan_key[k, 1] = -1
    blue = 0.0
    red = 0.0
    for u in range(static.unit_faction.shape[0]):
        if static.unit_faction[u] == BLUE:
            blue += dynamic.unit_strength[u]
        else:
            red += dynamic.unit_strength[u]
    cities = city_score * static.max_phases if static.city_hexes.shape[0] > 0 else 0.0
    room.merit[k] = ((red + cities) - (static.loss_penalty * blue - cities)) / math.sqrt(2)


@kernel(allocates=False)
def _room_search(static, root, work, rng, room, k, mask, scratch):
    """``UCTSearch.search`` of game ``k``'s position ``root``: the line into the game's plan."""
    tables = room.tables
    tables.move_ok[:] = 0
    tables.fire_ok[:] = 0
    tables.back[:] = -1
    fast = static.num_actions == NUM_ACTIONS_RING1 and _fill_tables(static, tables)
    c = room.merit[k] if math.isnan(room.c) else room.c
    uct_start(static, root, room.tree, room.codes, mask, scratch, tables, fast, room.near_root)
    uct_iterations(static, root, work, rng, room.tree, room.rollouts, c, room.rollout, room.codes, room.memory, mask,
                   scratch, tables, fast, room.near_root, room.near)
    side = 1.0 if root.clock[CLOCK_FACTION] == BLUE else -1.0
    n = best_line(room.tree, side, room.line)
    # a faction plays at most one action a unit before its phase (the line's key) is over, so
    # the entries past its units are never read: the plan keeps only those
    kept = min(n, room.plan.shape[1])
    for i in range(kept):
        room.plan[k, i] = room.line[i]
    room.plan_head[k] = 0
    room.plan_len[k] = kept
    return n


@kernel(allocates=False)
def _room_mcts_decision(static, dynamic, work, rng, room, mask, scratch):
    """``UCTSearch.act`` for the room's current game."""
    k = room.current[0]
    clock = dynamic.clock
    if room.plan_key[k, 0] != clock[CLOCK_PHASES] or room.plan_key[k, 1] != clock[CLOCK_FACTION]:
        room.plan_key[k, 0] = clock[CLOCK_PHASES]
        room.plan_key[k, 1] = clock[CLOCK_FACTION]
        room.plan_head[k] = 0
        room.plan_len[k] = 0
    num_actions = static.num_actions
    for _ in range(2):
        if room.plan_head[k] >= room.plan_len[k]:
            if _room_search(static, dynamic, work, rng, room, k, mask, scratch) == 0:
                return SKIP
        code = room.plan[k, room.plan_head[k]]
        if code == PASS:
            return SKIP
        unit = code // num_actions
        action = code - unit * num_actions
        on_move = clock[CLOCK_ON_MOVE]
        if on_move < unit:
            return SKIP
        if on_move == unit:
            legal_action_mask(static, dynamic, mask, scratch)
            if mask[action]:
                room.plan_head[k] += 1
                return action
        room.plan_head[k] = 0  # out of step with the game: search again
        room.plan_len[k] = 0
    return SKIP


@kernel(allocates=False)
def opponent_decision(static, dynamic, rng, room, mask, scratch):
    """The lent search's decision about the unit on move of the room's current game: what its
    policy's ``act`` decides from the same position with the same generator."""
    n = dynamic.unit_strength.shape[0]
    w = room.work
    work = GameDynamic(w.unit_strength[:n], w.unit_hex[:n], w.unit_alive[:n], w.unit_done[:n], w.unit_skipped[:n],
                       w.occupant, w.city_owner, w.clock, w.score)
    if room.kind == FLAT_MC_ROOM:
        return flat_mc_decision(static, dynamic, work, rng, room.rollouts, room.rollout, room.candidates,
                                room.values, room.codes, room.memory, mask, scratch)[0]
    return _room_mcts_decision(static, dynamic, work, rng, room, mask, scratch)


# -- the policies ---------------------------------------------------------------------------------

_MASK64 = (1 << 64) - 1


class GeneratorStream:
    """A numpy generator's PCG64 state lent to a kernel as the engine's bit-exact game stream
    (``atlatl_marl.engine.random_stream``), whose draws cost a fraction of numba's
    ``Generator.integers`` and are the same numbers: ``take`` copies the generator's state into
    ``state``, the kernel draws, ``give_back`` sets the generator where the kernel left it, so
    the generator goes on exactly as if the kernel had drawn from it. Only for PCG64 generators
    (``usable``); the kernels draw from the generator itself otherwise."""

    def __init__(self):
        self.state = np.zeros(STREAM_SIZE, np.uint64)

    @staticmethod
    def usable(rng) -> bool:
        return type(rng.bit_generator) is np.random.PCG64

    def take(self, rng) -> np.ndarray:
        d = rng.bit_generator.state
        state, inc = int(d["state"]["state"]), int(d["state"]["inc"])
        s = self.state
        s[STREAM_STATE_HIGH], s[STREAM_STATE_LOW] = state >> 64, state & _MASK64
        s[STREAM_INC_HIGH], s[STREAM_INC_LOW] = inc >> 64, inc & _MASK64
        s[STREAM_HAS_UINT32], s[STREAM_UINT32] = int(d["has_uint32"]), int(d["uinteger"])
        return s

    def give_back(self, rng) -> None:
        s = [int(x) for x in self.state]
        rng.bit_generator.state = {
            "bit_generator": "PCG64",
            "state": {"state": (s[STREAM_STATE_HIGH] << 64) | s[STREAM_STATE_LOW],
                      "inc": (s[STREAM_INC_HIGH] << 64) | s[STREAM_INC_LOW]},
            "has_uint32": s[STREAM_HAS_UINT32], "uinteger": s[STREAM_UINT32]}


class _Workspace:
    """Work arrays for one game's shapes: a position to play out in and the kernels' buffers."""

    def __init__(self, state: GameState):
        game = state.game
        self.game = game
        self.work = state.clone().dynamic
        self.codes = np.empty(game.num_units * game.num_actions + 1, np.int64)
        self.candidates = np.empty(game.num_actions, np.int64)
        self.values = np.empty(game.num_actions, np.float64)
        self.mask = np.empty(game.num_actions, np.int8)
        self.memory = np.full((2, 2), -1, np.int64)
        self.scratch = np.empty((2, game.grid.size), np.int64)
        self.tables, self.fast = rollout_tables(game)
        self.stream = GeneratorStream()
        self.near_root = np.zeros((2, game.grid.size), np.int64)
        self.near = np.zeros((2, game.grid.size), np.int64)


def _check_rollout(rollout: str) -> int:
    if rollout not in ROLLOUT_KINDS:
        raise ValueError(f"unknown rollout {rollout!r}; choose one of: {', '.join(ROLLOUT_KINDS)}")
    return ROLLOUT_KINDS[rollout]


def _check_count(name: str, value, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= value <= high:
        raise ValueError(f"{name} must be an integer in {low}..{high:,}, got {value!r}")
    return int(value)


class SearchPolicy(SeededPolicy):
    """What both searches share: their workspace per game and their counters."""

    def __init__(self, seed=None):
        super().__init__(seed)
        self._space: _Workspace | None = None
        self.rollouts_run = 0  # play-outs since the policy was made (the benchmarks read them)
        self.searches = 0

    def _workspace(self, state: GameState) -> _Workspace:
        if self._space is None or self._space.game is not state.game:
            self._space = _Workspace(state)
        return self._space

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


class FlatMonteCarlo(SearchPolicy):
    """``flat-mc:rollouts=K,rollout=NAME``: K play-outs of each legal action, the best mean."""

    fast_kind = None

    def __init__(self, rollouts: int = 32, rollout: str = "pass-agg", seed=None):
        super().__init__(seed)
        self.rollouts = _check_count("rollouts", rollouts, 1, MAX_ROLLOUTS)
        self.rollout_name = rollout
        self.rollout = _check_rollout(rollout)
        self.name = f"flat-mc:rollouts={self.rollouts},rollout={rollout}"

    def act(self, state: GameState) -> int:
        return self.act_with_values(state)[0]

    def opponent_room(self, max_units: int, hexes: int, num_actions: int, games: int) -> OpponentRoom:
        """This policy as a compiled loop's opponent, for ``games`` games of at most
        ``max_units`` units on ``hexes`` hexes (``opponent_decision``)."""
        return new_opponent_room(FLAT_MC_ROOM, self.rollouts, self.rollout, math.nan, 1, max_units, hexes,
                                 num_actions, games)

    def act_with_values(self, state: GameState) -> tuple[int, np.ndarray]:
        """The decision and each action's mean play-out score for the faction on move (-inf:
        illegal), the array being the policy's own, overwritten by the next decision."""
        space = self._workspace(state)
        rest = (self.rollouts, self.rollout, space.candidates, space.values, space.codes, space.memory, space.mask,
                space.scratch)
        if GeneratorStream.usable(self.rng):
            try:
                action, played = flat_mc_decision_on_stream(state.game.static, state.dynamic, space.work,
                                                            space.stream.take(self.rng), *rest)
            finally:
                space.stream.give_back(self.rng)
        else:
            action, played = flat_mc_decision(state.game.static, state.dynamic, space.work, self.rng, *rest)
        self.searches += 1
        self.rollouts_run += int(played)
        return int(action), space.values


class UCTSearch(SearchPolicy):
    """``mcts:rollouts=N`` (or ``ms=T``), ``rollout=NAME``, ``c=C``, ``nodes=M``: Atlatl's UCT."""

    fast_kind = None

    def __init__(self, rollouts: int = 1000, ms: float | None = None, rollout: str = "random",
                 c: float | None = None, nodes: int = DEFAULT_NODES, seed=None):
        super().__init__(seed)
        self.rollouts = _check_count("rollouts", rollouts, 1, MAX_ROLLOUTS)
        if ms is not None and not (isinstance(ms, (int, float)) and 1 <= ms <= MAX_MS):
            raise ValueError(f"ms must be a number of milliseconds in 1..{MAX_MS:,.0f}, got {ms!r}")
        if c is not None and not (isinstance(c, (int, float)) and 0 <= c < math.inf):
            raise ValueError(f"c must be a finite number >= 0, got {c!r}")
        self.ms = None if ms is None else float(ms)
        self.c = None if c is None else float(c)
        self.rollout_name = rollout
        self.rollout = _check_rollout(rollout)
        self.nodes = _check_count("nodes", nodes, 2, MAX_NODES)
        budget = f"ms={self.ms:g}" if self.ms is not None else f"rollouts={self.rollouts}"
        self.name = f"mcts:{budget},rollout={rollout}" + ("" if c is None else f",c={self.c:g}")
        capacity = self.nodes if self.ms is not None else min(self.nodes, self.rollouts + 1)
        self.tree = new_tree(capacity)
        self._line = np.empty(LINE_ROOM, np.int64)
        self._plan: list[int] = []
        self._plan_key = None
        self._constants: dict[int, float] = {}

    def reset(self, seed=None) -> None:
        super().reset(seed)
        self._plan, self._plan_key = [], None

    def opponent_room(self, max_units: int, hexes: int, num_actions: int, games: int) -> OpponentRoom:
        """This policy as a compiled loop's opponent (``opponent_decision``), for ``games`` games
        of at most ``max_units`` units on ``hexes`` hexes; with a rollout budget only."""
        if self.ms is not None:
            raise ValueError("a compiled loop plays mcts with a rollout budget (rollouts=), not ms=")
        return new_opponent_room(MCTS_ROOM, self.rollouts, self.rollout, math.nan if self.c is None else self.c,
                                 self.tree.parent.shape[0], max_units, hexes, num_actions, games)

    def merit(self, state: GameState) -> float:
        if self.c is not None:
            return self.c
        key = id(state.game)
        if key not in self._constants:
            self._constants = {key: merit_constant(state.game)}
        return self._constants[key]

    def search(self, state: GameState) -> list[int]:
        """The faction-level line the search finds from ``state``, the faction's own moves only."""
        space = self._workspace(state)
        static, root, tree = state.game.static, state.dynamic, self.tree
        c = self.merit(state)
        uct_start(static, root, tree, space.codes, space.mask, space.scratch, space.tables, space.fast, space.near_root)
        on_stream = GeneratorStream.usable(self.rng)
        iterate = uct_iterations_on_stream if on_stream else uct_iterations
        args = (static, root, space.work, space.stream.take(self.rng) if on_stream else self.rng, tree)
        rest = (c, self.rollout, space.codes, space.memory, space.mask, space.scratch, space.tables, space.fast,
                space.near_root, space.near)
        try:
            if self.ms is None:
                self.rollouts_run += iterate(*args, self.rollouts, *rest)
            else:
                deadline = time.perf_counter() + self.ms / 1000.0
                chunk = 8
                while True:
                    started = time.perf_counter()
                    self.rollouts_run += iterate(*args, chunk, *rest)
                    now = time.perf_counter()
                    if now >= deadline:
                        break
                    per_iteration = (now - started) / chunk
                    chunk = int(max(1, min(chunk * 4, (deadline - now) / max(per_iteration, 1e-9) / 2)))
        finally:
            if on_stream:
                space.stream.give_back(self.rng)
        self.searches += 1
        side = 1.0 if state.faction_on_move == BLUE else -1.0
        return [int(a) for a in self._line[:best_line(tree, side, self._line)]]

    def act(self, state: GameState) -> int:
        key = (id(state.game), state.phases_complete, state.faction_on_move)
        if key != self._plan_key:
            self._plan, self._plan_key = [], key
        num_actions = state.game.num_actions
        for _ in range(2):
            if not self._plan:
                self._plan = self.search(state)
                if not self._plan:
                    return SKIP
            code = self._plan[0]
            if code == PASS:
                return SKIP
            unit, action = divmod(code, num_actions)
            if state.unit_on_move < unit:
                return SKIP
            if state.unit_on_move == unit and state.legal_action_mask()[action]:
                self._plan.pop(0)
                return action
            self._plan = []  # out of step with the game (the state was changed elsewhere): search again
        return SKIP


__all__ = ["FlatMonteCarlo", "UCTSearch", "OpponentRoom", "opponent_decision", "PASS", "faction_actions", "apply_faction_action",
           "merit_constant", "new_tree", "uct_start", "uct_iterations", "best_line", "flat_mc_decision"]
