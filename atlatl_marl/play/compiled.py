"""Whole games played inside one compiled kernel, for the built-in policies.

The per-decision path (:func:`atlatl_marl.play.games.play_game`) asks Python policy objects for
each action. When both policies are built-in (Pass-Agg, ``random``, ``random-uniform``: they
carry a ``fast_kind``) and numba is installed, a game is instead played start to finish by
:func:`play_loop`, calling the *same* rule and policy kernels without returning to Python, and
:func:`play_compiled_range` plays a whole range of a run's games in one call. Both paths draw
from the game's one generator in the same order, so they give identical games for the same seed
(a test plays both). Where the time goes, and the figures: ``docs/speed.md``.
"""

from __future__ import annotations

import numpy as np

from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.game import grid_of
from atlatl_marl.engine.random_stream import STREAM_SIZE, as_stream, entropy_words, set_game_index, stream_seed
from atlatl_marl.engine.rules import NUM_ACTIONS_RING1
from atlatl_marl.engine.state import clone_dynamic, copy_dynamic, new_generated_game
from policies.builtin import play_loop


@kernel
def play_to_end(static, dynamic, rng, blue_kind, red_kind):
    """Play the state ``dynamic`` to the end; returns (blue's score, decisions taken)."""
    scratch = np.empty((2, static.terrain.shape[0]), np.int64)
    mask = np.empty(static.num_actions, np.int8)
    memory = np.full((2, 2), -1, np.int64)  # random-uniform's turn memory, one row a faction
    result = play_loop(static, dynamic, rng, blue_kind, red_kind, memory, mask, scratch)
    if result[1] < 0:
        raise ValueError("a built-in policy chose an illegal action")
    return result


@kernel
def play_generated_game(size, rng, blue_kind, red_kind, neighbours, action_hexes, distance):
    """Draw one of the paper's L x L scenarios from ``rng`` and play it to the end."""
    static, dynamic = new_generated_game(size, rng, neighbours, action_hexes, distance, NUM_ACTIONS_RING1)
    return play_to_end(static, dynamic, rng, blue_kind, red_kind)


@kernel
def play_generated_games(size, blue_kind, red_kind, entropy, n_seed_words, start, scores, decisions,
                         neighbours, action_hexes, distance):
    """Games ``start, start+1, ...`` of a run on generated L x L boards, each seeded as
    ``default_rng([seed, i])`` (``entropy`` holds the seed's words); scores and decision
    counts into the two arrays."""
    state = np.empty(STREAM_SIZE, np.uint64)
    rng = as_stream(state)
    for k in range(scores.shape[0]):
        stream_seed(state, entropy, set_game_index(entropy, n_seed_words, start + k))
        scores[k], decisions[k] = play_generated_game(size, rng, blue_kind, red_kind, neighbours, action_hexes,
                                                      distance)


@kernel
def play_fixed_games(static, initial, blue_kind, red_kind, entropy, n_seed_words, start, scores, decisions):
    """Like :func:`play_generated_games`, every game from the state ``initial`` of one scenario."""
    state = np.empty(STREAM_SIZE, np.uint64)
    rng = as_stream(state)
    dynamic = clone_dynamic(initial)
    scratch = np.empty((2, static.terrain.shape[0]), np.int64)
    mask = np.empty(static.num_actions, np.int8)
    memory = np.empty((2, 2), np.int64)
    for k in range(scores.shape[0]):
        stream_seed(state, entropy, set_game_index(entropy, n_seed_words, start + k))
        copy_dynamic(dynamic, initial)
        memory[:] = -1
        scores[k], decisions[k] = play_loop(static, dynamic, rng, blue_kind, red_kind, memory, mask, scratch)
        if decisions[k] < 0:
            raise ValueError("a built-in policy chose an illegal action")


def play_compiled_range(source, seed: int, start: int, stop: int, blue_kind: int, red_kind: int):
    """Games ``start..stop-1`` of a run seeded ``seed`` (``play.ScenarioSource``), all in one
    compiled call; returns (scores, decision counts). Game i draws exactly what
    ``default_rng([seed, i])`` would."""
    entropy, n_words = entropy_words(seed)
    scores = np.empty(stop - start)
    decisions = np.empty(stop - start, dtype=np.int64)
    if source.scenario is None:
        grid = grid_of(source.size, source.size)
        play_generated_games(source.size, blue_kind, red_kind, entropy, n_words, start, scores, decisions,
                             grid.neighbours, grid.action_hexes, grid.distance)
    else:
        game = source.game_for(None)
        play_fixed_games(game.static, game.new_initial_state().dynamic, blue_kind, red_kind, entropy, n_words,
                         start, scores, decisions)
    return scores, decisions
