"""The decision of a search lent to a compiled loop as its opponent, from its room
(:mod:`.room`): what the policy's ``act`` decides from the same position with the same
generator, flat Monte Carlo's or UCT's (following its planned line as :mod:`.plans` says)."""

from __future__ import annotations

import math

from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.rules import BLUE, CLOCK_FACTION, SKIP
from atlatl_marl.engine.state import GameDynamic

from .actions import Moves, fill_tables
from .flat_mc import flat_mc_decision
from .plans import REPLAN, plan_store, planned_action
from .room import FLAT_MC_ROOM
from .tree import best_line
from .uct import uct_iterations, uct_start


@kernel(allocates=False)
def _room_search(static, root, work, rng, room, k, mask, scratch):
    """``UCTSearch.search`` of game ``k``'s position ``root``: the line into the game's plan."""
    moves = Moves(fill_tables(static, room.tables), room.tables, room.near_root, room.near, room.codes, mask, scratch)
    c = room.merit[k] if math.isnan(room.c) else room.c
    uct_start(static, root, room.tree, moves)
    uct_iterations(static, root, work, rng, room.tree, room.rollouts, c, room.play_out, moves)
    side = 1.0 if root.clock[CLOCK_FACTION] == BLUE else -1.0
    n = best_line(room.tree, side, room.line)
    if n > 0:
        plan_store(room.plans, k, room.line, n, root)
    return n


@kernel(allocates=False)
def _room_mcts_decision(static, dynamic, work, rng, room, mask, scratch):
    """``UCTSearch.act`` for the room's current game."""
    k = room.current[0]
    action = planned_action(static, dynamic, room.plans, k, mask, scratch)
    if action == REPLAN:
        if _room_search(static, dynamic, work, rng, room, k, mask, scratch) == 0:
            return SKIP
        action = planned_action(static, dynamic, room.plans, k, mask, scratch)
    return SKIP if action == REPLAN else action


@kernel(allocates=False)
def opponent_decision(static, dynamic, rng, room, mask, scratch):
    """The lent search's decision about the unit on move of the room's current game: what its
    policy's ``act`` decides from the same position with the same generator."""
    n = dynamic.unit_strength.shape[0]
    w = room.work
    work = GameDynamic(w.unit_strength[:n], w.unit_hex[:n], w.unit_alive[:n], w.unit_done[:n], w.unit_skipped[:n],
                       w.occupant, w.city_owner, w.clock, w.score)
    if room.kind == FLAT_MC_ROOM:
        moves = Moves(False, room.tables, room.near_root, room.near, room.codes, mask, scratch)
        return flat_mc_decision(static, dynamic, work, rng, room.rollouts, room.play_out, room.candidates,
                                room.values, moves)[0]
    return _room_mcts_decision(static, dynamic, work, rng, room, mask, scratch)


__all__ = ["opponent_decision"]
