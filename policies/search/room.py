"""The room of a search lent to a compiled loop as its opponent (the lockstep vector env,
``atlatl_marl.envs.learner.play_until_learner``; its decisions: :mod:`.opponent`): it holds its settings, its work arrays
sized for the loop's largest game, and what UCT keeps of each game between its decisions (its
planned line, Atlatl's merit constant). The generator is the loop's, one a game; ``current``
names the game being played (``opponent_game``), ``opponent_start`` readies a game's row."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.state import GameDynamic, new_dynamic

from .actions import RolloutTables, new_tables
from .evaluators import PlayOut, new_play_out
from .plans import Plans, new_plans, plan_clear
from .tree import LINE_ROOM, SearchTree, merit_of, new_tree

FLAT_MC_ROOM, MCTS_ROOM = 0, 1


class OpponentRoom(NamedTuple):
    """A lent search's settings and work arrays (see the module's text)."""

    kind: int  # FLAT_MC_ROOM or MCTS_ROOM
    rollouts: int
    c: float  # UCT's constant; NaN: each game's merit constant
    play_out: PlayOut  # the compiled evaluator
    work: GameDynamic  # the largest game's shapes; a game uses its first units
    candidates: np.ndarray  # int64 (num_actions,)
    values: np.ndarray  # float64 (num_actions,)
    codes: np.ndarray  # int64 (max units * num_actions + 1,)
    tree: SearchTree
    line: np.ndarray  # int64: best_line's room, as long as UCTSearch's
    tables: RolloutTables  # the bitboards' tables, filled for each search's board
    near_root: np.ndarray  # int64 (2, hexes)
    near: np.ndarray  # int64 (2, hexes)
    plans: Plans  # each game's planned line
    merit: np.ndarray  # float64 (games,)
    current: np.ndarray  # int64 (1,)


def new_opponent_room(kind: int, rollouts: int, rollout: int, c: float, tree_nodes: int, max_units: int, hexes: int,
                      num_actions: int, games: int) -> OpponentRoom:
    return OpponentRoom(kind, rollouts, c, new_play_out(rollout), new_dynamic(max_units, hexes),
                        np.empty(num_actions, np.int64), np.empty(num_actions, np.float64),
                        np.empty(max_units * num_actions + 1, np.int64), new_tree(tree_nodes),
                        np.empty(LINE_ROOM, np.int64), new_tables(hexes), np.zeros((2, hexes), np.int64),
                        np.zeros((2, hexes), np.int64), new_plans(games, max_units), np.zeros(games),
                        np.zeros(1, np.int64))


@kernel(allocates=False)
def opponent_game(room, k):
    """The room serves game ``k`` until told otherwise."""
    room.current[0] = k


@kernel(allocates=False)
def opponent_start(room, k, static, dynamic, city_score):
    """Game ``k`` starts from ``dynamic`` (its first position; ``city_score``, the scenario's,
    before it is shared among the cities): no line planned, and Atlatl's merit constant."""
    plan_clear(room.plans, k)
    room.merit[k] = merit_of(static, dynamic, city_score)


__all__ = ["FLAT_MC_ROOM", "MCTS_ROOM", "OpponentRoom", "new_opponent_room", "opponent_game", "opponent_start"]
