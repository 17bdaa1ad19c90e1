"""The search tree as dense arrays, and the three steps every driver runs on it.

A driver repeats: :func:`select` (descend from the root to a leaf, applying each action to a
work position), have an evaluator score the leaf, :func:`expand` it with priors when the
evaluator gives them, :func:`backup` the value. The compiled drivers run the steps inside one
kernel with a compiled evaluator; the Python driver runs them over many trees at once and asks a
Python evaluator about all their leaves in one call. The steps are the same kernels either way.

Without priors the tree is Atlatl's UCT (``mctsearch.uct_search``): a node's untried actions are
expanded one an iteration in a uniformly random order, and selection maximises
``mean + c * sqrt(ln(parent visits) / visits)``, each node's mean taken from the side of the
faction that moved into it, ties to the first child as Python's ``max``. With priors a leaf's
children are all added at once, each with its prior ``p``, and selection maximises
``mean + c * p * sqrt(parent visits) / (1 + visits)`` (PUCT; an unvisited child's mean counts
as 0). At most ``capacity`` nodes: once they are used, iterations go on from the leaves without
growing the tree. The constant ``c`` defaults to Atlatl's (``merit_of``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.rules import BLUE, CLOCK_FACTION, CLOCK_ON_MOVE, draw_integer

from .actions import PASS, moves_apply, moves_list

#: The longest line :func:`best_line` reads from a tree.
LINE_ROOM = 4096


class SearchTree(NamedTuple):
    """The tree in preallocated arrays, one entry a node (node 0 is the root)."""

    parent: np.ndarray  # int32
    first_child: np.ndarray  # int32, -1: none yet
    last_child: np.ndarray  # int32
    next_sibling: np.ndarray  # int32, -1: the last child
    children: np.ndarray  # int32: how many are expanded
    legal: np.ndarray  # int32: how many actions its position has (-1: not known yet, with priors)
    action: np.ndarray  # int64: the faction-level action that led here
    side: np.ndarray  # float64: +1 when blue made that action, -1 when red did
    visits: np.ndarray  # int64
    total: np.ndarray  # float64: the values backed up, from ``side``'s point of view
    prior: np.ndarray  # float64: the evaluator's prior of the action that led here (NaN: none)
    size: np.ndarray  # int64 (1,): nodes in use


def new_tree(capacity: int) -> SearchTree:
    return SearchTree(np.empty(capacity, np.int32), np.empty(capacity, np.int32), np.empty(capacity, np.int32),
                      np.empty(capacity, np.int32), np.empty(capacity, np.int32), np.empty(capacity, np.int32),
                      np.empty(capacity, np.int64), np.empty(capacity), np.empty(capacity, np.int64),
                      np.empty(capacity), np.empty(capacity), np.zeros(1, np.int64))


@kernel(allocates=False)
def _new_node(tree, parent, action, side, legal, prior):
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
    tree.prior[node] = prior
    if parent >= 0:
        if tree.first_child[parent] < 0:
            tree.first_child[parent] = node
        else:
            tree.next_sibling[tree.last_child[parent]] = node
        tree.last_child[parent] = node
        tree.children[parent] += 1
    return node


@kernel(allocates=False)
def tree_start(tree, legal):
    """Empty the tree down to its root, a position with ``legal`` actions."""
    tree.size[0] = 0
    _new_node(tree, -1, PASS, 1.0, legal, math.nan)


@kernel(allocates=False)
def _is_child_action(tree, node, code):
    child = tree.first_child[node]
    while child >= 0:
        if tree.action[child] == code:
            return True
        child = tree.next_sibling[child]
    return False


@kernel(allocates=False)
def _expand_one(static, work, rng, tree, node, moves):
    """Add one of ``node``'s untried actions, drawn uniformly, and move ``work`` there."""
    n = moves_list(static, work, moves)
    codes = moves.codes
    pick = draw_integer(rng, 0, n - tree.children[node])
    code = PASS
    for k in range(n):
        if not _is_child_action(tree, node, codes[k]):
            if pick == 0:
                code = codes[k]
                break
            pick -= 1
    side = 1.0 if work.clock[CLOCK_FACTION] == BLUE else -1.0
    moves_apply(code, static, work, moves)
    return _new_node(tree, node, code, side, moves_list(static, work, moves), math.nan)


@kernel(allocates=False)
def _best_child(tree, node, c, priors):
    """The child with the highest merit, the first on ties (as Python's ``max``): UCB with
    ``priors`` None, else PUCT."""
    log_visits = math.log(tree.visits[node])
    root_visits = math.sqrt(tree.visits[node])
    best_child = -1
    best = -math.inf
    child = tree.first_child[node]
    while child >= 0:
        visits = tree.visits[child]
        if priors is None:
            merit = tree.total[child] / visits + c * math.sqrt(log_visits / visits)
        else:
            mean = tree.total[child] / visits if visits > 0 else 0.0
            merit = mean + c * tree.prior[child] * root_visits / (1 + visits)
        if merit > best:
            best = merit
            best_child = child
        child = tree.next_sibling[child]
    return best_child


@kernel(allocates=False)
def select(static, work, rng, tree, c, priors, moves):
    """Descend from the root (``work`` holds its position, ``moves`` its bitboards) to a leaf,
    applying each action to ``work``; return the leaf. With ``priors`` None the leaf is the child
    just expanded (Atlatl's one untried action a visit) or a terminal or, with the tree full, a
    node whose actions are not all tried (and numba compiles that way alone, as the compiled
    drivers want it); with ``priors`` True it is the first node without children, which the
    caller expands with the evaluator's priors."""
    capacity = tree.parent.shape[0]
    node = 0
    while work.clock[CLOCK_ON_MOVE] >= 0:
        if priors is None:
            if tree.children[node] < tree.legal[node]:
                if tree.size[0] < capacity:
                    node = _expand_one(static, work, rng, tree, node, moves)
                break
        elif tree.children[node] == 0:
            break
        node = _best_child(tree, node, c, priors)
        moves_apply(tree.action[node], static, work, moves)
    return node


@kernel(allocates=False)
def expand(tree, node, work, codes, n, priors):
    """Add all of ``node``'s children at once (its position ``work`` has the ``n`` actions
    ``codes``), child ``k`` with the prior ``priors[k]``; False, adding none, when they do not fit."""
    if tree.children[node] > 0 or tree.size[0] + n > tree.parent.shape[0]:
        return False
    side = 1.0 if work.clock[CLOCK_FACTION] == BLUE else -1.0
    tree.legal[node] = n
    for k in range(n):
        _new_node(tree, node, codes[k], side, -1, priors[k])
    return True


@kernel(allocates=False)
def backup(tree, node, value):
    """Add the value ``value`` (blue's side) to ``node`` and each node above it."""
    while node >= 0:
        tree.visits[node] += 1
        tree.total[node] += tree.side[node] * value
        node = tree.parent[node]


@kernel(allocates=False)
def best_line(tree, side, out):
    """Write the root's most valued line (highest mean at each node, among visited children) into
    ``out`` for as long as the faction of ``side`` (+1 blue, -1 red) makes its moves; return its
    length."""
    n = 0
    node = 0
    while tree.first_child[node] >= 0 and n < out.shape[0]:
        best = -math.inf
        best_child = -1
        child = tree.first_child[node]
        while child >= 0:
            if tree.visits[child] > 0:
                mean = tree.total[child] / tree.visits[child]
                if mean > best:
                    best = mean
                    best_child = child
            child = tree.next_sibling[child]
        if best_child < 0 or tree.side[best_child] != side:
            break
        out[n] = tree.action[best_child]
        n += 1
        node = best_child
    return n


@kernel(allocates=False)
def merit_of(static, dynamic, city_score):
    """Atlatl's UCB constant for the game starting from ``dynamic``: its score range over
    sqrt(2), from the starting strengths, ``cityScore`` (``city_score``, before it is shared
    among the cities), ``maxPhases`` and ``lossPenalty``.

    Atlatl writes the range as ``(red + cities) - (lossPenalty * blue - cities)``, which holds
    for a loss penalty of at most 0 (its files' -2, the generator's -1). A positive one (blue's
    losses then add to blue's score) made that negative, and a negative constant stops the
    search exploring (as does a negative ``cityScore``); the range is then the highest score
    less the lowest, which is Atlatl's formula where its assumptions hold, and never negative."""
    blue = 0.0
    red = 0.0
    for u in range(static.unit_faction.shape[0]):
        if static.unit_faction[u] == BLUE:
            blue += dynamic.unit_strength[u]
        else:
            red += dynamic.unit_strength[u]
    cities = city_score * static.max_phases if static.city_hexes.shape[0] > 0 else 0.0
    if static.loss_penalty <= 0.0 and cities >= 0.0:  # Atlatl's own sum, to the last bit
        return ((red + cities) - (static.loss_penalty * blue - cities)) / math.sqrt(2)
    highest = red + max(static.loss_penalty, 0.0) * blue + abs(cities)
    lowest = min(static.loss_penalty, 0.0) * blue - abs(cities)
    return (highest - lowest) / math.sqrt(2)


__all__ = ["LINE_ROOM", "SearchTree", "backup", "best_line", "expand", "merit_of", "new_tree", "select", "tree_start"]
