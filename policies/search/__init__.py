"""Search on the compiled engine: flat Monte Carlo and Atlatl's UCT, as interchangeable policies.

Both run inside numba kernels over the engine's named state (copy a position, apply decisions,
evaluate the leaf), so no Python runs per rollout, and both draw every random number from the
generator the policy is reset with: in ``atlatl pit`` that is the game's one generator, so a
game is the same whatever the worker count.

The modules, from the bottom up:

* :mod:`.actions`: Atlatl's faction-level actions, listed from each unit's mask or from
  bitboards, the same codes either way (``Moves``);
* :mod:`.evaluators`: what scores a leaf and orders its children, the seam: the compiled
  play-outs (``PlayOut``) and the protocol of Python evaluators (``Evaluator``,
  ``register_evaluator``);
* :mod:`.tree`: the tree as dense arrays and its steps ``select``, ``expand``, ``backup``;
* :mod:`.plans`: playing the line a search found;
* :mod:`.flat_mc` (``flat-mc``) and :mod:`.uct` (``mcts``): the drivers and the policies;
* :mod:`.room` and :mod:`.opponent`: a search lent to a compiled loop as its opponent, its
  work arrays (``OpponentRoom``) and its decisions (``opponent_decision``).
"""

from __future__ import annotations

from .actions import (PASS, Moves, apply_faction_action, apply_with_near, codes_with_near, faction_actions,
                      new_moves, rollout_tables, start_near)
from .evaluators import Evaluator, Leaf, PlayOut, PlayOutEvaluator, new_play_out, register_evaluator
from .flat_mc import FlatMonteCarlo, flat_mc_decision
from .opponent import opponent_decision
from .room import OpponentRoom, opponent_game, opponent_start
from .tree import SearchTree, backup, best_line, expand, new_tree, select
from .uct import TreeSearch, UCTSearch, merit_constant, search_in_lockstep, uct_iterations, uct_start

__all__ = ["PASS", "Evaluator", "FlatMonteCarlo", "Leaf", "Moves", "OpponentRoom", "PlayOut", "PlayOutEvaluator",
           "SearchTree", "TreeSearch", "UCTSearch", "apply_faction_action", "apply_with_near", "backup", "best_line",
           "codes_with_near", "expand", "faction_actions", "flat_mc_decision", "merit_constant", "new_moves",
           "new_play_out", "new_tree", "opponent_decision", "opponent_game", "opponent_start", "register_evaluator",
           "rollout_tables", "search_in_lockstep", "select", "start_near", "uct_iterations", "uct_start"]
