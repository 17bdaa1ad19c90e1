"""How UCT plays its line: the faction plays the most valued line of the tree for as long as it
is on move, and searches again when the line runs out, its phase is over or the game went
elsewhere. One kernel follows the line for the policy object (one game) and for the compiled
loop's lent room (one row a game), so both play the same decisions.

A faction acts at most once a unit before its phase is over (and the plan with it), so a line
is kept to ``units + 2`` entries: the rest would never be read.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.rules import CLOCK_FACTION, CLOCK_ON_MOVE, CLOCK_PHASES, SKIP, legal_action_mask

from .actions import PASS

#: What :func:`planned_action` answers when the line must be searched afresh.
REPLAN = -1


class Plans(NamedTuple):
    """Each game's planned line, one row a game."""

    line: np.ndarray  # int64 (games, max units + 2): faction-level codes
    head: np.ndarray  # int64 (games,): the next entry to play
    length: np.ndarray  # int64 (games,)
    key: np.ndarray  # int64 (games, 2): (phases complete, faction) the line was planned for


def new_plans(games: int, max_units: int) -> Plans:
    return Plans(np.zeros((games, max_units + 2), np.int64), np.zeros(games, np.int64), np.zeros(games, np.int64),
                 np.full((games, 2), -1, np.int64))


@kernel(allocates=False)
def plan_clear(plans, k):
    """Game ``k`` has no line (a new game, or the line is out of step)."""
    plans.head[k] = 0
    plans.length[k] = 0
    plans.key[k, 0] = -1
    plans.key[k, 1] = -1


@kernel(allocates=False)
def plan_store(plans, k, line, n, dynamic):
    """Game ``k``'s line is the ``n`` codes ``line`` (searched from ``dynamic``), those it can play."""
    kept = min(n, plans.line.shape[1])
    for i in range(kept):
        plans.line[k, i] = line[i]
    plans.head[k] = 0
    plans.length[k] = kept
    plans.key[k, 0] = dynamic.clock[CLOCK_PHASES]
    plans.key[k, 1] = dynamic.clock[CLOCK_FACTION]


@kernel(allocates=False)
def planned_action(static, dynamic, plans, k, mask, scratch):
    """Game ``k``'s planned decision about the unit on move of ``dynamic``: its action when the
    line's next code is that unit's and legal, a skip when it is a pass or a later unit's, or
    ``REPLAN`` (the line cleared) when there is no line for this phase and faction or the line
    is out of step with the game."""
    clock = dynamic.clock
    if plans.head[k] >= plans.length[k] or plans.key[k, 0] != clock[CLOCK_PHASES] \
            or plans.key[k, 1] != clock[CLOCK_FACTION]:
        plan_clear(plans, k)
        return REPLAN
    code = plans.line[k, plans.head[k]]
    if code == PASS:
        return SKIP
    num_actions = static.num_actions
    unit = code // num_actions
    action = code - unit * num_actions
    on_move = clock[CLOCK_ON_MOVE]
    if on_move < unit:
        return SKIP
    if on_move == unit:
        legal_action_mask(static, dynamic, mask, scratch)
        if mask[action]:
            plans.head[k] += 1
            return action
    plan_clear(plans, k)
    return REPLAN


__all__ = ["Plans", "REPLAN", "new_plans", "plan_clear", "plan_store", "planned_action"]
