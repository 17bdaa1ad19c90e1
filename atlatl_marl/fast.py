"""Whole games played inside one compiled kernel, for the built-in policies.

The per-decision path (:func:`atlatl_marl.play.play_game`) asks Python policy objects for
each action. When both policies are built-in (Pass-Agg, ``random``, ``random-uniform``: they
carry a ``fast_kind``) and numba is installed, a game is instead played start to finish by
:func:`play_to_end`, calling the *same* rule and policy kernels without returning to Python.
Both paths draw from the game's one generator in the same order, so they give identical
games for the same seed (a test plays both).
"""

from __future__ import annotations

import numpy as np

from ._jit import COMPILED, kernel
from .rules import (CLEAR, CLOCK_FACTION, CLOCK_ON_MOVE, DID_ILLEGAL, INFANTRY, NEUTRAL, NUM_ACTIONS_RING1,
                    PARAM_NUM_ACTIONS, URBAN, advance, apply_decision, grid_of, update_city_owners)
from .scenario import PAPER_CITY_SCORE, PAPER_LOSS_PENALTY, draw_generated
from policies.pass_agg import pass_agg_decision
from policies.random_actor import random_actor_decision, random_uniform_decision

PASS_AGG, RANDOM, RANDOM_UNIFORM = 0, 1, 2


@kernel(allocates=False)
def policy_decision(kind, static, dynamic, rng, memory, mask, scratch):
    """The built-in policy ``kind``'s action for the unit on move."""
    if kind == PASS_AGG:
        return pass_agg_decision(static, dynamic, rng, scratch)
    if kind == RANDOM:
        return random_actor_decision(static, dynamic, rng, mask, scratch)
    return random_uniform_decision(static, dynamic, rng, memory, mask, scratch)


@kernel(allocates=False)
def play_loop(static, dynamic, rng, blue_kind, red_kind, memory, mask, scratch):
    """Decide and apply until the game is over; returns (blue's score, decisions taken).

    Returns -1 decisions when a policy chose an illegal action (a bug: raising here would
    need the reference counting this loop is compiled without).
    """
    clock, score = dynamic[7], dynamic[8]
    decisions = 0
    while clock[CLOCK_ON_MOVE] >= 0:
        faction = clock[CLOCK_FACTION]
        kind = blue_kind if faction == 0 else red_kind
        action = policy_decision(kind, static, dynamic, rng, memory[faction], mask, scratch)
        if apply_decision(action, static, dynamic, scratch)[0] == DID_ILLEGAL:
            return score[0], -1
        decisions += 1
    return score[0], decisions


@kernel
def play_to_end(static, dynamic, rng, blue_kind, red_kind):
    """Play the state ``dynamic`` to the end; returns (blue's score, decisions taken)."""
    scratch = np.empty((2, static[0].shape[0]), np.int64)
    mask = np.empty(int(static[7][PARAM_NUM_ACTIONS]), np.int8)
    memory = np.full((2, 2), -1, np.int64)  # random-uniform's turn memory, one row a faction
    result = play_loop(static, dynamic, rng, blue_kind, red_kind, memory, mask, scratch)
    if result[1] < 0:
        raise ValueError("a built-in policy chose an illegal action")
    return result


@kernel
def play_generated_game(size, rng, blue_kind, red_kind, neighbours, action_hexes, distance):
    """Draw one of the paper's L x L scenarios from ``rng`` and play it to the end."""
    n_hexes = size * size
    unit_hex = np.empty(2 * size, np.int64)
    unit_faction = np.empty(2 * size, np.int64)
    zone = np.empty(n_hexes, np.int64)
    n, city, _ = draw_generated(size, rng, unit_hex, unit_faction, zone)
    terrain = np.full(n_hexes, CLEAR, np.int8)
    terrain[city] = URBAN
    city_hexes = np.full(1, city, np.int32)
    params = np.array([4.0 * size, PAPER_CITY_SCORE, PAPER_LOSS_PENALTY, NUM_ACTIONS_RING1 * 1.0])
    static = (terrain, neighbours, action_hexes, distance, np.full(n, INFANTRY, np.int8),
              unit_faction[:n].astype(np.int8), city_hexes, params)
    occupant = np.full(n_hexes, -1, np.int32)
    for u in range(n):
        occupant[unit_hex[u]] = u
    city_owner = np.full(n_hexes, NEUTRAL, np.int8)
    dynamic = (np.full(n, 100.0), unit_hex[:n].astype(np.int32), np.ones(n, np.bool_), np.zeros(n, np.bool_),
               np.zeros(n, np.bool_), occupant, city_owner, np.array([0, 0, -1], np.int64), np.zeros(1))
    update_city_owners(static, dynamic)
    advance(static, dynamic)
    return play_to_end(static, dynamic, rng, blue_kind, red_kind)


def fast_kinds(blue, red):
    """(blue kind, red kind) when both policies run in the compiled loop, else None."""
    kinds = (getattr(blue, "fast_kind", None), getattr(red, "fast_kind", None))
    if not COMPILED or None in kinds:
        return None
    return kinds


def play_generated(size: int, rng: np.random.Generator, blue_kind: int, red_kind: int) -> tuple[float, int]:
    grid = grid_of(size, size)
    score, decisions = play_generated_game(size, rng, blue_kind, red_kind, grid.neighbours, grid.action_hexes,
                                           grid.distance)
    return float(score), int(decisions)


def play_fixed(game, rng: np.random.Generator, blue_kind: int, red_kind: int) -> tuple[float, int]:
    """Play ``game`` from its initial state (a fresh copy) in the compiled loop."""
    state = game.new_initial_state()
    score, decisions = play_to_end(game.static, state.dynamic, rng, blue_kind, red_kind)
    return float(score), int(decisions)
