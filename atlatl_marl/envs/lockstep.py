"""N games of the single-agent env as rows of padded arrays, reset and stepped in one compiled call.

What the lockstep vector env (:class:`atlatl_marl.envs.vector.AtlatlVecEnv`) runs: the games'
arrays (:class:`Batch`), the env's per-game state (:class:`EnvState`), its settings
(:class:`VecSettings`), the local window's frames (:class:`Frames`) and the buffers a step fills
(:class:`StepBuffers`), each one named tuple, and the kernels :func:`vec_reset`,
:func:`vec_step` and :func:`vec_masks` over them.

Nothing here re-implements a rule: each game's step is the single-agent env's own kernels
(:mod:`atlatl_marl.envs.learner`: the learner's action, the opponent's play up to the learner's
next decision, the reward), its observation the observations' own kernels
(:func:`atlatl_marl.observations.fill_planes`, ``centre_hex``, ``fold_window``), its board the
state module's builders, its generators numpy's streams re-implemented
(:mod:`atlatl_marl.engine.random_stream`). What is the vector env's own is the loop over the
games, SB3's auto-reset, and drawing each reset's board and opponent seed from the env's stream
as ``SingleAgentEnv.reset`` does.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from atlatl_marl import observations as obs_module
from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.random_stream import MAX_ENTROPY_WORDS, STREAM_SIZE, as_stream, set_game_index, stream_seed
from atlatl_marl.engine.rules import BLUE, CLOCK_ON_MOVE, NEUTRAL, faction_strength, legal_action_mask
from atlatl_marl.engine.scenario import draw_generated
from atlatl_marl.engine.state import (GameDynamic, GameStatic, copy_dynamic, game_static, generated_board,
                                      start_dynamic)
from atlatl_marl.envs.learner import MAX_RESET_DRAWS, SEED_BOUND, LearnerRules, learner_action, play_until_learner, step_reward
from policies.search import opponent_game, opponent_start
from policies.turns import NO_TURN

#: Observation names the kernels build themselves, and their codes there. Any other registered
#: observation is OBS_CALLER's: the kernels leave it, and finished games, to the caller (the
#: vector env observes each game in Python, then resets the finished ones).
OBS_GLOBAL, OBS_LOCAL, OBS_CALLER = 0, 1, 2
OBSERVATION_CODES = {"global": OBS_GLOBAL, "local": OBS_LOCAL}
#: Per-env flags of a step's outcome.
OUT_ILLEGAL, OUT_DONE = 0, 1


class BatchStatic(NamedTuple):
    """The games' :class:`~atlatl_marl.engine.state.GameStatic` arrays, one row a game (unit rows
    padded to the most units, city rows to the most cities), with each game's counts; the
    scalars are every game's (all games are boards of one size, or the one fixed scenario)."""

    terrain: np.ndarray  # int8 (n, hexes)
    unit_type: np.ndarray  # int8 (n, max_units)
    unit_faction: np.ndarray  # int8 (n, max_units)
    city_hexes: np.ndarray  # int32 (n, max_cities)
    n_cities: np.ndarray  # int64 (n,)
    n_units: np.ndarray  # int64 (n,)
    max_phases: int
    city_score: float  # shared out among a game's cities by state.game_static
    loss_penalty: float
    num_actions: int


class BatchDynamic(NamedTuple):
    """The games' :class:`~atlatl_marl.engine.state.GameDynamic` arrays, one row a game."""

    unit_strength: np.ndarray  # float64 (n, max_units)
    unit_hex: np.ndarray  # int32 (n, max_units)
    unit_alive: np.ndarray  # bool (n, max_units)
    unit_done: np.ndarray  # bool (n, max_units)
    unit_skipped: np.ndarray  # bool (n, max_units)
    occupant: np.ndarray  # int32 (n, hexes)
    city_owner: np.ndarray  # int8 (n, hexes)
    clock: np.ndarray  # int64 (n, 3)
    score: np.ndarray  # float64 (n, 1)


class Geometry(NamedTuple):
    """The board's tables, shared by every game (those of :func:`atlatl_marl.engine.game.grid_of`)."""

    neighbours: np.ndarray
    action_hexes: np.ndarray
    distance: np.ndarray


class Batch(NamedTuple):
    """The games: their rows, the shared board tables, and the fixed scenario's first position
    that a reset copies (placeholders of the right types on generated boards, never read)."""

    static: BatchStatic
    dynamic: BatchDynamic
    geometry: Geometry
    fixed_static: GameStatic
    fixed_dynamic: GameDynamic


class EnvState(NamedTuple):
    """What the single-agent env keeps beside its game, one row a game."""

    env_stream: np.ndarray  # uint64 (n, STREAM_SIZE): the env's generator (boards, opponent seeds)
    opp_stream: np.ndarray  # uint64 (n, STREAM_SIZE): the opponent's generator
    opp_memory: np.ndarray  # int64 (n, 2): the opponent's turn memory (policies.turns)
    learner_memory: np.ndarray  # int64 (n, 2): the learner's turn memory
    start_strength: np.ndarray  # float64 (n,): the learner's strength at the game's start
    seed_words: np.ndarray  # uint64: work space for seeding the opponent's generator
    opp_seed: np.ndarray  # int64 (n,): the seed the game's reset drew for its opponent
    waiting: np.ndarray  # bool (n,): the game waits for a decision of the caller's opponent
    score_before: np.ndarray  # float64 (n,): blue's score before the learner's step (caller's opponent)


class VecSettings(NamedTuple):
    """The env's settings, as the kernels read them."""

    rules: LearnerRules  # what the single-agent env's kernels read
    size: int  # L of the generated boards, 0 for the fixed scenario
    observation: int  # OBS_GLOBAL, OBS_LOCAL or OBS_CALLER
    width: int
    height: int


class Frames(NamedTuple):
    """The local window's frame of every centre hex (``observations.local_frame``), as
    ``fold_window`` reads them; one dummy row for the global observation."""

    target: np.ndarray  # int64 (hexes, hexes)
    weight: np.ndarray  # float32 (hexes, hexes)


class StepBuffers(NamedTuple):
    """What a reset or a step writes, one row a game."""

    planes: np.ndarray  # float32 (n, 18, hexes): the observation's planes
    folded: np.ndarray  # float32 (n, 18, 49): the local window (one dummy cell for "global")
    terminal_planes: np.ndarray  # the same two for the last observation of a game that ended
    terminal_folded: np.ndarray
    rewards: np.ndarray  # float64 (n,)
    deltas: np.ndarray  # float64 (n,): the learner's score change
    final_scores: np.ndarray  # float64 (n,): the learner's score (final for a game that ended)
    flags: np.ndarray  # bool (n, 2): OUT_ILLEGAL, OUT_DONE
    ok: np.ndarray  # bool (n,): False where no board gave the learner a decision


def new_env_state(n: int) -> EnvState:
    """The env state of ``n`` unseeded games."""
    return EnvState(np.zeros((n, STREAM_SIZE), np.uint64), np.zeros((n, STREAM_SIZE), np.uint64),
                    np.full((n, 2), NO_TURN, np.int64), np.full((n, 2), NO_TURN, np.int64), np.zeros(n),
                    np.zeros(MAX_ENTROPY_WORDS, np.uint64), np.zeros(n, np.int64), np.zeros(n, bool), np.zeros(n))


def new_step_buffers(n: int, hexes: int, cells: int) -> StepBuffers:
    planes = np.zeros((n, obs_module.NUM_CHANNELS, hexes), np.float32)
    folded = np.zeros((n, obs_module.NUM_CHANNELS, cells), np.float32)
    return StepBuffers(planes, folded, np.zeros_like(planes), np.zeros_like(folded), np.zeros(n), np.zeros(n),
                       np.zeros(n), np.zeros((n, 2), bool), np.ones(n, bool))


# --- One game of the batch -----------------------------------------------------------------

@kernel
def game_views(k, batch):
    """Game ``k``'s ``(GameStatic, GameDynamic)`` (the rules' layout) as views of the batch rows."""
    rows, geometry = batch.static, batch.geometry
    n, c = rows.n_units[k], rows.n_cities[k]
    static = game_static(rows.terrain[k], geometry.neighbours, geometry.action_hexes, geometry.distance,
                         rows.unit_type[k, :n], rows.unit_faction[k, :n], rows.city_hexes[k, :c], rows.max_phases,
                         rows.city_score, rows.loss_penalty, rows.num_actions)
    d = batch.dynamic
    dynamic = GameDynamic(d.unit_strength[k, :n], d.unit_hex[k, :n], d.unit_alive[k, :n], d.unit_done[k, :n],
                          d.unit_skipped[k, :n], d.occupant[k], d.city_owner[k], d.clock[k], d.score[k])
    return static, dynamic


@kernel
def observe(static, dynamic, settings, frames, planes, out, scratch):
    """The learner's observation of one game: the 18 planes into ``planes``, folded into ``out``
    (18 x 49) around the single-agent env's centre for ``"local"``; nothing for OBS_CALLER."""
    if settings.observation == OBS_CALLER:
        return
    learner = settings.rules.learner
    planes[:] = 0.0
    obs_module.fill_planes(planes, learner, static, dynamic, scratch)
    if settings.observation == OBS_LOCAL:
        centre = obs_module.centre_hex(learner, static, dynamic, settings.width, settings.height)
        out[:] = 0.0
        obs_module.fold_window(planes, frames.target[centre], frames.weight[centre], out, False)


@kernel
def start_game(k, batch, env_state, settings, work, search):
    """The first part of the single-agent env's ``reset`` for game ``k``: a board (drawn from
    the env's stream, or the fixed scenario), then the opponent's seed drawn next; nothing is
    played yet. ``search``: the search opponent's room (``policies.search.OpponentRoom``), or
    None for any other opponent."""
    size = settings.size
    env_rng = as_stream(env_state.env_stream[k])
    if size > 0:  # a fresh board, drawn as scenario.generate draws it, built by the state module
        drawn_hex, drawn_faction = work[0], work[1]
        n, city, _ = draw_generated(size, env_rng, drawn_hex, drawn_faction, work[2])
        batch.static.n_units[k] = n
        batch.static.n_cities[k] = 1
        static, dynamic = game_views(k, batch)
        generated_board(city, drawn_hex, drawn_faction, static, dynamic)
        start_dynamic(static, dynamic, NEUTRAL)
    else:
        static, dynamic = game_views(k, batch)
        copy_dynamic(dynamic, batch.fixed_dynamic)
    # the opponent's generator: default_rng(env_rng.integers(SEED_BOUND))
    opp_seed = env_rng.integers(0, SEED_BOUND)
    env_state.opp_seed[k] = opp_seed
    seed_words = env_state.seed_words
    stream_seed(env_state.opp_stream[k], seed_words, set_game_index(seed_words, 0, opp_seed))
    env_state.opp_memory[k, :] = NO_TURN
    env_state.learner_memory[k, :] = NO_TURN
    env_state.start_strength[k] = faction_strength(settings.rules.learner, static, dynamic)
    if search is not None:
        opponent_start(search, k, static, dynamic, batch.static.city_score)
        opponent_game(search, k)


@kernel
def until_learner(k, batch, env_state, settings, mask, scratch, search):
    """Game ``k``'s play up to the learner's next decision (``learner.play_until_learner``);
    True while it waits for a decision of the caller's opponent."""
    static, dynamic = game_views(k, batch)
    return play_until_learner(static, dynamic, settings.rules, env_state.opp_stream[k], env_state.opp_memory[k],
                              env_state.learner_memory[k], mask, scratch, search)


@kernel
def reset_game(k, batch, env_state, settings, mask, scratch, work, search):
    """The single-agent env's ``reset`` for game ``k`` (:func:`start_game`, then the opponent's
    play up to the learner's first decision); boards on which the learner never decides are
    redrawn. Returns False when no board gave the learner a decision."""
    for _ in range(MAX_RESET_DRAWS):
        start_game(k, batch, env_state, settings, work, search)
        until_learner(k, batch, env_state, settings, mask, scratch, search)
        if batch.dynamic.clock[k, CLOCK_ON_MOVE] >= 0:
            return True
        if settings.size == 0:
            return False
    return False


@kernel
def vec_reset(indices, batch, env_state, settings, frames, buffers, search):
    """Reset the games ``indices`` and observe them (``search``: see :func:`start_game`)."""
    mask = np.empty(batch.static.num_actions, np.int8)
    scratch = np.empty((2, batch.dynamic.occupant.shape[1]), np.int64)
    work = np.empty((3, batch.dynamic.occupant.shape[1]), np.int64)
    for i in range(indices.shape[0]):
        k = indices[i]
        buffers.ok[k] = reset_game(k, batch, env_state, settings, mask, scratch, work, search)
        static, dynamic = game_views(k, batch)
        observe(static, dynamic, settings, frames, buffers.planes[k], buffers.folded[k], scratch)


@kernel
def act_game(k, action, batch, env_state, settings, buffers, mask, scratch, search):
    """The learner's ``action`` in game ``k`` (blue's score before it kept in
    ``env_state.score_before``), then the play up to the next decision (:func:`until_learner`);
    True while the game waits for the caller's opponent."""
    static, dynamic = game_views(k, batch)
    env_state.score_before[k] = dynamic.score[0]
    buffers.flags[k, OUT_ILLEGAL] = learner_action(action, static, dynamic, env_state.learner_memory[k], mask, scratch)
    if search is not None:
        opponent_game(search, k)
    return until_learner(k, batch, env_state, settings, mask, scratch, search)


@kernel
def settle_game(k, batch, env_state, settings, frames, buffers, scratch):
    """Game ``k``'s reward, score and end after the learner's step, and its last observation
    if it ended; returns whether it did."""
    static, dynamic = game_views(k, batch)
    rules = settings.rules
    reward, delta = step_reward(static, dynamic, rules, env_state.score_before[k], env_state.start_strength[k])
    buffers.rewards[k] = reward
    buffers.deltas[k] = delta
    done = dynamic.clock[CLOCK_ON_MOVE] < 0
    buffers.flags[k, OUT_DONE] = done
    buffers.final_scores[k] = (1.0 if rules.learner == BLUE else -1.0) * dynamic.score[0]
    if done:
        observe(static, dynamic, settings, frames, buffers.terminal_planes[k], buffers.terminal_folded[k], scratch)
    return done


@kernel
def vec_step(actions, batch, env_state, settings, frames, buffers, search):
    """One learner decision in every game (the single-agent env's step); finished games are
    observed into the terminal buffers, reset and observed again (SB3's auto-reset), except
    with OBS_CALLER, where the caller observes them and resets them itself
    (:func:`vec_reset`). ``search``: see :func:`start_game`."""
    mask = np.empty(batch.static.num_actions, np.int8)
    scratch = np.empty((2, batch.dynamic.occupant.shape[1]), np.int64)
    work = np.empty((3, batch.dynamic.occupant.shape[1]), np.int64)
    for k in range(actions.shape[0]):
        act_game(k, actions[k], batch, env_state, settings, buffers, mask, scratch, search)
        if settle_game(k, batch, env_state, settings, frames, buffers, scratch) and settings.observation != OBS_CALLER:
            buffers.ok[k] = reset_game(k, batch, env_state, settings, mask, scratch, work, search)
        static, dynamic = game_views(k, batch)
        observe(static, dynamic, settings, frames, buffers.planes[k], buffers.folded[k], scratch)


# --- A caller's opponent: the kernels stop wherever it is on move -----------------------------

@kernel
def vec_start(indices, batch, env_state, settings):
    """:func:`start_game` for the games ``indices`` (an opponent the caller plays)."""
    work = np.empty((3, batch.dynamic.occupant.shape[1]), np.int64)
    for i in range(indices.shape[0]):
        start_game(indices[i], batch, env_state, settings, work, None)


@kernel
def vec_until_learner(indices, batch, env_state, settings):
    """Play the games ``indices`` on up to the learner's next decision or the caller's
    opponent's (``env_state.waiting``)."""
    mask = np.empty(batch.static.num_actions, np.int8)
    scratch = np.empty((2, batch.dynamic.occupant.shape[1]), np.int64)
    for i in range(indices.shape[0]):
        k = indices[i]
        env_state.waiting[k] = until_learner(k, batch, env_state, settings, mask, scratch, None)


@kernel
def vec_act(actions, batch, env_state, settings, buffers):
    """The learner's decision in every game, then each game's play up to the next decision of
    the learner or of the caller's opponent (``env_state.waiting``)."""
    mask = np.empty(batch.static.num_actions, np.int8)
    scratch = np.empty((2, batch.dynamic.occupant.shape[1]), np.int64)
    for k in range(actions.shape[0]):
        env_state.waiting[k] = act_game(k, actions[k], batch, env_state, settings, buffers, mask, scratch, None)


@kernel
def vec_settle(batch, env_state, settings, frames, buffers):
    """Once no game waits for the caller's opponent: every game's reward, score and end, and
    the last observation of each game that ended (the caller resets those)."""
    scratch = np.empty((2, batch.dynamic.occupant.shape[1]), np.int64)
    for k in range(buffers.rewards.shape[0]):
        settle_game(k, batch, env_state, settings, frames, buffers, scratch)


@kernel
def vec_observe(indices, batch, settings, frames, buffers):
    """Observe the games ``indices`` into the step buffers."""
    scratch = np.empty((2, batch.dynamic.occupant.shape[1]), np.int64)
    for i in range(indices.shape[0]):
        k = indices[i]
        static, dynamic = game_views(k, batch)
        observe(static, dynamic, settings, frames, buffers.planes[k], buffers.folded[k], scratch)


@kernel
def vec_masks(batch, masks):
    """Every game's legal-action mask (all zeros for a finished game)."""
    scratch = np.empty((2, batch.dynamic.occupant.shape[1]), np.int64)
    for k in range(masks.shape[0]):
        static, dynamic = game_views(k, batch)
        legal_action_mask(static, dynamic, masks[k], scratch)


__all__ = ["Batch", "BatchDynamic", "BatchStatic", "EnvState", "Frames", "Geometry", "OBSERVATION_CODES", "OBS_CALLER",
           "StepBuffers", "VecSettings", "game_views", "new_env_state", "new_step_buffers", "vec_act", "vec_masks",
           "vec_observe", "vec_reset", "vec_settle", "vec_start", "vec_step", "vec_until_learner"]
