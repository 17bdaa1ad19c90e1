"""Many games of the single-agent wrapper stepped in lockstep, inside compiled kernels.

:class:`AtlatlVecEnv` is a Stable-Baselines3 ``VecEnv`` of ``n_envs`` games of
:class:`atlatl_marl.envs.single_agent.SingleAgentEnv` against a built-in opponent (``pass-agg``, ``random``,
``random-uniform``). One ``step`` takes the N learner actions and returns the N next
observations stacked (``(N, 18, H, W)`` global or ``(N, 18, 7, 7)`` local, float32), rewards,
dones and infos; :meth:`AtlatlVecEnv.masks` gives the N legal-action masks as one int8 array, so
a batched policy (DQN evaluation, PPO with several envs) does one forward pass for all games.
Finished games reset themselves, SB3's way: the returned observation is the next game's first,
and ``infos[k]["terminal_observation"]`` holds the last one.

Why a second implementation of the wrapper's ``step``: ``DummyVecEnv`` over N wrappers
(:func:`atlatl_marl.envs.make_vec_env`) pays Python's cost per env per step (the opponent's
decisions, the observation, the bookkeeping), tens of microseconds each. Here the N games live
as rows of padded arrays and one compiled call steps them all; the rules, the policies and the
observation planes are the same kernels the wrapper calls.

The games are the wrapper's, to the bit: env ``k`` of a vector env seeded ``S`` plays what an
``SingleAgentEnv`` reset with ``seed=S + k`` plays (``make_vec_env(n, seed=S)``), drawing its boards
and its opponent's seeds from the same SeedSequence/PCG64 streams (re-implemented in
:mod:`atlatl_marl.play.compiled`), and gives the same observations, rewards and masks (a test compares
them step by step).
"""

from __future__ import annotations

import os
from typing import Any, NamedTuple, Sequence

import numpy as np

from atlatl_marl import observations as obs_module
from atlatl_marl.engine.compile import COMPILED, entry_point, kernel
from atlatl_marl.engine.game import Game, grid_of
from atlatl_marl.engine.random_stream import STREAM_SIZE, as_stream, entropy_words, set_game_index, stream_seed
from atlatl_marl.engine.rules import (BLUE, CLEAR, CLOCK_FACTION, CLOCK_ON_MOVE, FACTIONS, NEUTRAL, SKIP,
                                      apply_decision, faction_strength, fire_targets, legal_action_mask,
                                      move_targets)
from atlatl_marl.engine.scenario import Scenario, draw_generated, paper_scoring
from atlatl_marl.engine.state import GameDynamic, copy_dynamic, game_static, generated_board, start_dynamic
from policies.builtin import policy_decision
from policies.turns import NO_TURN, had_turn, mark_turn
from atlatl_marl.envs.common import DEFAULT_OBSERVATION, observation_box
from atlatl_marl.envs.single_agent import INTERFACES, MAX_RESET_DRAWS, REWARDS, SEED_BOUND, TERMINAL_BONUS, SingleAgentEnv

try:  # SB3 is an optional dependency (the ``learn`` extra)
    from stable_baselines3.common.vec_env import VecEnv as _VecEnvBase
except ImportError:  # pragma: no cover
    _VecEnvBase = object

#: Observation names the lockstep env builds, and their codes in the kernels.
OBS_GLOBAL, OBS_LOCAL = 0, 1
OBSERVATION_KINDS = {"global": OBS_GLOBAL, "local": OBS_LOCAL}
REWARD_PAPER, REWARD_ATLATL, REWARD_RAW = (REWARDS.index(k) for k in ("paper", "atlatl", "raw"))
#: Per-env flags of a step's outcome.
OUT_ILLEGAL, OUT_DONE = 0, 1


# --- The batch of games --------------------------------------------------------------------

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


class EnvState(NamedTuple):
    """What the wrapper keeps beside its game, one row a game."""

    env_stream: np.ndarray  # uint64 (n, STREAM_SIZE): the env's generator (boards, opponent seeds)
    opp_stream: np.ndarray  # uint64 (n, STREAM_SIZE): the opponent's generator
    opp_memory: np.ndarray  # int64 (n, 2): the opponent's turn memory (policies.turns)
    learner_memory: np.ndarray  # int64 (n, 2): the learner's turn memory
    start_strength: np.ndarray  # float64 (n,): the learner's strength at the game's start
    seed_words: np.ndarray  # uint64: work space for seeding the opponent's generator


class VecSettings(NamedTuple):
    """The env's settings, as the kernels read them."""

    size: int  # L of the generated boards, 0 for the fixed scenario
    learner: int  # rules.BLUE or rules.RED
    paper_interface: bool  # the learner decides each unit once a phase
    opponent: int  # the opponent's fast_kind (policies.builtin)
    reward: int  # REWARD_PAPER, REWARD_ATLATL or REWARD_RAW
    observation: int  # OBS_GLOBAL or OBS_LOCAL
    width: int
    height: int


# --- One game of the batch -----------------------------------------------------------------

@kernel
def game_views(k, batch_static, batch_dynamic, geometry):
    """Game ``k``'s ``(GameStatic, GameDynamic)`` (the rules' layout) as views of the batch rows."""
    n, c = batch_static.n_units[k], batch_static.n_cities[k]
    static = game_static(batch_static.terrain[k], geometry.neighbours, geometry.action_hexes, geometry.distance,
                         batch_static.unit_type[k, :n], batch_static.unit_faction[k, :n],
                         batch_static.city_hexes[k, :c], batch_static.max_phases, batch_static.city_score,
                         batch_static.loss_penalty, batch_static.num_actions)
    rows = batch_dynamic
    dynamic = GameDynamic(rows.unit_strength[k, :n], rows.unit_hex[k, :n], rows.unit_alive[k, :n],
                          rows.unit_done[k, :n], rows.unit_skipped[k, :n], rows.occupant[k], rows.city_owner[k],
                          rows.clock[k], rows.score[k])
    return static, dynamic


@kernel(allocates=False)
def play_until_learner(static, dynamic, settings, opp_rng, opp_memory, learner_memory, mask, scratch):
    """The wrapper's ``_play_until_learner``: the opponent's decisions, and the learner's
    automatic skips of units it has decided this phase (paper interface), until the learner
    has a fresh decision or the game is over."""
    clock = dynamic.clock
    learner = settings.learner
    while clock[CLOCK_ON_MOVE] >= 0:
        if clock[CLOCK_FACTION] != learner:
            action = policy_decision(settings.opponent, static, dynamic, opp_rng, opp_memory, mask, scratch)
            apply_decision(action, static, dynamic, scratch)
        elif settings.paper_interface and had_turn(dynamic, learner_memory):
            apply_decision(SKIP, static, dynamic, scratch)
        else:
            return


@kernel(allocates=False)
def transition_reward(delta, strength_now, strength_start, terminal, kind):
    """:func:`atlatl_marl.envs.single_agent.paper_reward`, the same operations in the same order."""
    if kind == REWARD_RAW:
        return delta
    ratio = strength_now / strength_start if strength_start > 0 else 0.0
    gain = (0.0 if 0.0 > delta else delta) * ratio
    if not terminal:
        return gain
    return gain + (TERMINAL_BONUS * ratio if kind == REWARD_ATLATL else TERMINAL_BONUS)


@kernel(allocates=False)
def learner_step(action, static, dynamic, settings, opp_rng, opp_memory, learner_memory, start_strength, mask,
                 scratch):
    """The wrapper's ``step`` for one game: returns (reward, illegal, score delta)."""
    clock, score = dynamic.clock, dynamic.score
    learner = settings.learner
    sign = 1.0 if learner == BLUE else -1.0
    score_before = score[0]
    legal_action_mask(static, dynamic, mask, scratch)
    illegal = not (0 <= action < static.num_actions and mask[action] != 0)
    mark_turn(dynamic, learner_memory)
    apply_decision(SKIP if illegal else action, static, dynamic, scratch)
    play_until_learner(static, dynamic, settings, opp_rng, opp_memory, learner_memory, mask, scratch)
    delta = sign * (score[0] - score_before)
    reward = transition_reward(delta, faction_strength(learner, static, dynamic), start_strength,
                               clock[CLOCK_ON_MOVE] < 0, settings.reward)
    return reward, illegal, delta


@kernel
def observe(static, dynamic, settings, planes, out, frame_target, frame_weight, scratch):
    """The learner's observation of one game: the 18 planes (``observations.hex_planes``) into
    ``planes``, folded into ``out`` (18 x 49) around the wrapper's centre for ``"local"``."""
    unit_hex, unit_alive, clock = dynamic.unit_hex, dynamic.unit_alive, dynamic.clock
    unit_faction, unit_type, occupant = static.unit_faction, static.unit_type, dynamic.occupant
    learner = settings.learner
    planes[:] = 0.0
    obs_module.fill_planes(planes, learner, static, dynamic)
    u = clock[CLOCK_ON_MOVE]
    on_move = u >= 0 and clock[CLOCK_FACTION] == learner
    if on_move:
        n = move_targets(unit_hex[u], unit_type[u], static.terrain, static.neighbours, occupant, scratch[0],
                         scratch[1])
        for i in range(n):
            planes[obs_module.CH_LEGAL, scratch[0, i]] = 1.0
        n = fire_targets(u, unit_type, unit_faction, unit_hex, static.action_hexes, occupant, static.distance,
                         scratch[0])
        for i in range(n):
            planes[obs_module.CH_LEGAL, unit_hex[scratch[0, i]]] = 1.0
    if settings.observation == OBS_LOCAL:
        centre = -1  # observations.default_centre_unit, then the board's middle hex
        if on_move:
            centre = unit_hex[u]
        else:
            for v in range(unit_faction.shape[0]):
                if unit_alive[v] and unit_faction[v] == learner:
                    centre = unit_hex[v]
                    break
        if centre < 0:
            centre = (settings.height // 2) * settings.width + settings.width // 2
        out[:] = 0.0
        obs_module.fold_window(planes, frame_target[centre], frame_weight[centre], out, False)


@kernel
def reset_game(k, batch_static, batch_dynamic, geometry, env_state, settings, fixed_static, fixed_dynamic,
               mask, scratch, work):
    """The wrapper's ``reset`` for game ``k``: a board (drawn from the env's stream, or the
    fixed scenario), the opponent's seed drawn next, then the opponent's play up to the
    learner's first decision; boards on which the learner never decides are redrawn. Returns
    False when no board gave the learner a decision."""
    size = settings.size
    env_rng = as_stream(env_state.env_stream[k])
    opp_rng = as_stream(env_state.opp_stream[k])
    for _ in range(MAX_RESET_DRAWS):
        if size > 0:  # a fresh board, drawn as scenario.generate draws it, built by the state module
            drawn_hex, drawn_faction = work[0], work[1]
            n, city, _ = draw_generated(size, env_rng, drawn_hex, drawn_faction, work[2])
            batch_static.n_units[k] = n
            batch_static.n_cities[k] = 1
            static, dynamic = game_views(k, batch_static, batch_dynamic, geometry)
            generated_board(city, drawn_hex, drawn_faction, static, dynamic)
            start_dynamic(static, dynamic, NEUTRAL)
        else:
            static, dynamic = game_views(k, batch_static, batch_dynamic, geometry)
            copy_dynamic(dynamic, fixed_dynamic)
        # the opponent's generator: default_rng(env_rng.integers(SEED_BOUND))
        opp_seed = env_rng.integers(0, SEED_BOUND)
        seed_words = env_state.seed_words
        stream_seed(env_state.opp_stream[k], seed_words, set_game_index(seed_words, 0, opp_seed))
        env_state.opp_memory[k, :] = NO_TURN
        env_state.learner_memory[k, :] = NO_TURN
        env_state.start_strength[k] = faction_strength(settings.learner, static, dynamic)
        play_until_learner(static, dynamic, settings, opp_rng, env_state.opp_memory[k], env_state.learner_memory[k],
                           mask, scratch)
        if dynamic.clock[CLOCK_ON_MOVE] >= 0:
            return True
        if size == 0:
            return False
    return False


@kernel
def vec_reset(indices, batch_static, batch_dynamic, geometry, env_state, settings, fixed_static, fixed_dynamic,
              planes, out, frame_target, frame_weight, ok):
    """Reset the games ``indices`` and observe them."""
    mask = np.empty(batch_static.num_actions, np.int8)
    scratch = np.empty((2, batch_dynamic.occupant.shape[1]), np.int64)
    work = np.empty((3, batch_dynamic.occupant.shape[1]), np.int64)
    for i in range(indices.shape[0]):
        k = indices[i]
        ok[k] = reset_game(k, batch_static, batch_dynamic, geometry, env_state, settings, fixed_static,
                           fixed_dynamic, mask, scratch, work)
        static, dynamic = game_views(k, batch_static, batch_dynamic, geometry)
        observe(static, dynamic, settings, planes[k], out[k], frame_target, frame_weight, scratch)


@kernel
def vec_step(actions, batch_static, batch_dynamic, geometry, env_state, settings, fixed_static, fixed_dynamic,
             planes, out, terminal_planes, terminal_out, frame_target, frame_weight, rewards, deltas, final_scores,
             flags, ok):
    """One learner decision in every game; finished games are observed into the terminal
    buffers, reset and observed again (SB3's auto-reset)."""
    mask = np.empty(batch_static.num_actions, np.int8)
    scratch = np.empty((2, batch_dynamic.occupant.shape[1]), np.int64)
    work = np.empty((3, batch_dynamic.occupant.shape[1]), np.int64)
    sign = 1.0 if settings.learner == BLUE else -1.0
    for k in range(actions.shape[0]):
        static, dynamic = game_views(k, batch_static, batch_dynamic, geometry)
        opp_rng = as_stream(env_state.opp_stream[k])
        reward, illegal, delta = learner_step(actions[k], static, dynamic, settings, opp_rng,
                                              env_state.opp_memory[k], env_state.learner_memory[k],
                                              env_state.start_strength[k], mask, scratch)
        rewards[k] = reward
        deltas[k] = delta
        flags[k, OUT_ILLEGAL] = illegal
        done = dynamic.clock[CLOCK_ON_MOVE] < 0
        flags[k, OUT_DONE] = done
        final_scores[k] = sign * dynamic.score[0]
        if done:
            observe(static, dynamic, settings, terminal_planes[k], terminal_out[k], frame_target, frame_weight,
                    scratch)
            ok[k] = reset_game(k, batch_static, batch_dynamic, geometry, env_state, settings, fixed_static,
                               fixed_dynamic, mask, scratch, work)
            static, dynamic = game_views(k, batch_static, batch_dynamic, geometry)
        observe(static, dynamic, settings, planes[k], out[k], frame_target, frame_weight, scratch)


@kernel
def vec_masks(batch_static, batch_dynamic, geometry, masks):
    """Every game's legal-action mask (all zeros for a finished game)."""
    scratch = np.empty((2, batch_dynamic.occupant.shape[1]), np.int64)
    for k in range(masks.shape[0]):
        static, dynamic = game_views(k, batch_static, batch_dynamic, geometry)
        legal_action_mask(static, dynamic, masks[k], scratch)


# --- The VecEnv -----------------------------------------------------------------------------

class _CompiledGamesVecEnv(_VecEnvBase):
    """What the compiled games' VecEnvs share: their games are arrays, not env objects, so the
    only per-game method is ``action_masks()`` (for maskable algorithms) and nothing is set."""

    metadata = {"render_modes": []}

    def action_masks(self) -> np.ndarray:
        """Bool masks for maskable algorithms (sb3-contrib's MaskablePPO)."""
        return self.masks().astype(bool)

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError(f"the vector env's games are compiled state: {attr_name!r} cannot be set")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        if method_name != "action_masks" or method_args or method_kwargs:
            raise AttributeError(f"the vector env's games offer only action_masks(), not {method_name!r}")
        masks = self.action_masks()
        return [masks[k] for k in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]


class AtlatlVecEnv(_CompiledGamesVecEnv):
    """``n_envs`` lockstep games of :class:`~atlatl_marl.envs.single_agent.SingleAgentEnv` (same arguments;
    ``opponent`` must be a built-in policy name) as one Stable-Baselines3 ``VecEnv``.

    ``seed`` seeds env ``k`` with ``seed + k`` at the first reset (like ``VecEnv.seed``);
    without it each env draws fresh entropy. ``step`` returns ``(obs, rewards, dones, infos)``;
    infos carry ``score``, ``score_delta``, ``illegal`` and ``action_mask`` (of the returned
    observation, as the single-agent env's info does) and, for finished games,
    ``final_score``, ``terminal_observation`` and ``TimeLimit.truncated`` (always False). Wrap it
    in SB3's ``VecMonitor`` for episode statistics.
    """

    def __init__(self, n_envs: int, size: int | None = None, scenario: str | os.PathLike | Scenario | None = None,
                 learner="blue", opponent: str = "pass-agg", observation: str = DEFAULT_OBSERVATION, reward: str = "paper",
                 interface: str = "paper", num_actions: int | None = None, seed: int | None = None):
        if not COMPILED:
            raise RuntimeError("the lockstep vector env needs numba; use atlatl_marl.envs.make_vec_env instead")
        if _VecEnvBase is object:
            raise ImportError("the vector env is a Stable-Baselines3 VecEnv: install the learn extra "
                              "(pip install 'atlatl-marl[learn]')")
        n_envs = int(n_envs)
        if n_envs < 1:
            raise ValueError(f"n_envs must be at least 1, got {n_envs}")
        if observation not in OBSERVATION_KINDS:
            raise ValueError(f"the vector env builds the observations {sorted(OBSERVATION_KINDS)}, not "
                             f"{observation!r}; use atlatl_marl.envs.make_vec_env for others")
        if not isinstance(opponent, str) or ":" in opponent:
            raise ValueError("the vector env's opponent must be a built-in policy name "
                             "(pass-agg, random, random-uniform); use atlatl_marl.envs.make_vec_env for others")
        # The wrapper checks every argument and defines the spaces: one template env.
        template = SingleAgentEnv(size=size, scenario=scenario, learner=learner, opponent=opponent,
                             observation=observation, reward=reward, interface=interface, num_actions=num_actions)
        kind = getattr(template.opponent, "fast_kind", None)
        if kind is None:
            raise ValueError(f"opponent {opponent!r} is not a built-in policy; the vector env plays "
                             "pass-agg, random or random-uniform (use atlatl_marl.envs.make_vec_env for others)")
        super().__init__(n_envs, template.observation_space, template.action_space)
        self.template = template
        self.opponent_name = opponent
        self.learner = template.learner
        self.sign = template.sign
        self.num_actions = template.num_actions
        self.observation_name = observation
        self.render_mode = None
        fixed = template.fixed_scenario
        if fixed is not None:
            game = template.game
            width, height, max_units = game.width, game.height, game.num_units
            max_cities = max(1, len(game.city_hexes))
        else:
            game = None
            width = height = template.size
            max_units, max_cities = 2 * template.size, 1
        grid = grid_of(width, height)
        hexes = grid.size
        self.width, self.height = width, height
        self._geometry = Geometry(grid.neighbours, grid.action_hexes, grid.distance)
        self._settings = VecSettings(size=0 if fixed is not None else int(template.size), learner=int(self.learner),
                                     paper_interface=interface == INTERFACES[0], opponent=int(kind),
                                     reward=REWARDS.index(reward), observation=OBSERVATION_KINDS[observation],
                                     width=int(width), height=int(height))
        if game is not None:
            max_phases, city_score, loss_penalty = game.max_phases, game.city_score, game.loss_penalty
        else:
            max_phases, city_score, loss_penalty = paper_scoring(template.size)
        n = n_envs
        self._static = BatchStatic(np.full((n, hexes), CLEAR, np.int8), np.zeros((n, max_units), np.int8),
                                   np.zeros((n, max_units), np.int8), np.zeros((n, max_cities), np.int32),
                                   np.zeros(n, np.int64), np.zeros(n, np.int64), int(max_phases), float(city_score),
                                   float(loss_penalty), int(self.num_actions))
        self._dynamic = BatchDynamic(np.zeros((n, max_units)), np.full((n, max_units), -1, np.int32),
                                     np.zeros((n, max_units), bool), np.zeros((n, max_units), bool),
                                     np.zeros((n, max_units), bool), np.full((n, hexes), -1, np.int32),
                                     np.full((n, hexes), NEUTRAL, np.int8), np.zeros((n, 3), np.int64),
                                     np.zeros((n, 1)))
        if game is not None:
            state = game.new_initial_state()
            self._fixed_static, self._fixed_dynamic = game.static, state.dynamic
            rows = self._static
            rows.terrain[:] = game.terrain
            rows.unit_type[:] = game.unit_type
            rows.unit_faction[:] = game.unit_faction
            rows.city_hexes[:] = game.city_hexes if len(game.city_hexes) else [0]
            rows.n_cities[:] = len(game.city_hexes)
            rows.n_units[:] = game.num_units
        else:  # placeholders of the right types: generated boards never read them
            probe = Game(Scenario(width, height, (CLEAR,) * hexes, (), max_phases=0))
            self._fixed_static = probe.static
            self._fixed_dynamic = probe.new_initial_state().dynamic
        self._env_state = EnvState(np.zeros((n, STREAM_SIZE), np.uint64), np.zeros((n, STREAM_SIZE), np.uint64),
                                   np.full((n, 2), NO_TURN, np.int64), np.full((n, 2), NO_TURN, np.int64),
                                   np.zeros(n), np.zeros(entropy_words(0)[0].shape, np.uint64))
        self._seeded = np.zeros(n, bool)
        if observation == "local":
            frames = [obs_module.local_frame(width, height, c) for c in range(hexes)]
            self._frame_target = np.stack([f.target for f in frames]).astype(np.int64)
            self._frame_weight = np.stack([f.weight32 for f in frames])
            cells = obs_module.LOCAL_SIZE * obs_module.LOCAL_SIZE
        else:
            self._frame_target = np.zeros((1, hexes), np.int64)
            self._frame_weight = np.zeros((1, hexes), np.float32)
            cells = 1
        self._planes = np.zeros((n, obs_module.NUM_CHANNELS, hexes), np.float32)
        self._folded = np.zeros((n, obs_module.NUM_CHANNELS, cells), np.float32)
        self._terminal_planes = np.zeros_like(self._planes)
        self._terminal_folded = np.zeros_like(self._folded)
        self._rewards = np.zeros(n)
        self._deltas = np.zeros(n)
        self._final_scores = np.zeros(n)
        self._flags = np.zeros((n, 2), bool)
        self._ok = np.ones(n, bool)
        self._actions: np.ndarray | None = None
        self._entry_points: dict = {}
        if seed is not None:
            self.seed(seed)

    def _run(self, fn, *args):
        """``fn(*args)`` through its compiled entry point for this env's buffers (found at the
        first call, see :func:`atlatl_marl.engine.compile.entry_point`): the batch's named
        tuples would cost microseconds of numba's type dispatch at every call. Every call of one
        kernel passes the same buffers, or arrays of the same dtype and layout."""
        call = self._entry_points.get(fn)
        if call is None:
            call = self._entry_points[fn] = entry_point(fn, *args)
        return call(*args)

    # -- seeding and observations ----------------------------------------------------------------

    def _seed_streams(self) -> None:
        """Seed the envs that were given seeds (or that never had one) before a reset."""
        env_stream = self._env_state.env_stream
        for k in range(self.num_envs):
            seed = self._seeds[k]
            if seed is None and self._seeded[k]:
                continue  # keep drawing from the env's stream, as a gymnasium env does
            if seed is None:
                seed = np.random.SeedSequence().entropy
            words, n_words = entropy_words(int(seed))
            stream_seed(env_stream[k], words, n_words)
            self._seeded[k] = True
        self._reset_seeds()

    def _observations(self, planes: np.ndarray, folded: np.ndarray, indices=slice(None)) -> np.ndarray:
        if self.observation_name == "local":
            obs = folded[indices]
        else:
            obs = planes[indices]
        return obs.reshape((-1,) + self.observation_space.shape).copy()

    def _check_ok(self) -> None:
        if not self._ok.all():
            raise RuntimeError("the learner never gets a decision in this scenario "
                               f"({FACTIONS[self.learner]} against {self.opponent_name})")

    # -- VecEnv API -------------------------------------------------------------------------------

    def reset(self):
        self._seed_streams()
        self._reset_options()
        indices = np.arange(self.num_envs)
        self._run(vec_reset, indices, self._static, self._dynamic, self._geometry, self._env_state,
                  self._settings, self._fixed_static, self._fixed_dynamic, self._planes, self._folded,
                  self._frame_target, self._frame_weight, self._ok)
        self._check_ok()
        self.reset_infos = [self._info(k) for k in range(self.num_envs)]
        return self._observations(self._planes, self._folded)

    def step_async(self, actions) -> None:
        self._actions = np.array(actions, dtype=np.int64, order="C").reshape(self.num_envs)  # always a fresh C array

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        if not self._seeded.all():
            raise RuntimeError("step() before reset(): call reset() first")
        self._run(vec_step, self._actions, self._static, self._dynamic, self._geometry, self._env_state,
                  self._settings, self._fixed_static, self._fixed_dynamic, self._planes, self._folded,
                  self._terminal_planes, self._terminal_folded, self._frame_target, self._frame_weight,
                  self._rewards, self._deltas, self._final_scores, self._flags, self._ok)
        self._actions = None
        self._check_ok()
        dones = self._flags[:, OUT_DONE].copy()
        masks = self.action_masks()
        infos = []
        for k in range(self.num_envs):
            info = {"illegal": bool(self._flags[k, OUT_ILLEGAL]), "score_delta": float(self._deltas[k]),
                    "action_mask": masks[k]}
            if dones[k]:
                info["score"] = info["final_score"] = float(self._final_scores[k])
                info["terminal_observation"] = self._observations(self._terminal_planes, self._terminal_folded,
                                                                  slice(k, k + 1))[0]
                info["TimeLimit.truncated"] = False
            else:
                info["score"] = self.sign * float(self._dynamic.score[k, 0])
            infos.append(info)
        obs = self._observations(self._planes, self._folded)
        return obs, self._rewards.astype(np.float32), dones, infos

    def masks(self) -> np.ndarray:
        """int8 ``(n_envs, num_actions)``: the legal actions of each game's learner unit on move."""
        masks = np.zeros((self.num_envs, self.num_actions), np.int8)
        self._run(vec_masks, self._static, self._dynamic, self._geometry, masks)
        return masks

    def close(self) -> None:
        pass

    def _info(self, k: int) -> dict[str, Any]:
        return {"score": self.sign * float(self._dynamic.score[k, 0])}

    def _attribute(self, name: str, k: int):
        if name == "action_masks":
            return lambda: self.action_masks()[k]
        if name == "render_mode":
            return None  # the compiled games do not render
        if name in ("num_actions", "learner", "observation_name", "opponent_name"):
            return getattr(self, name)
        if name in ("observation_space", "action_space"):
            return getattr(self.template, name)
        raise AttributeError(f"the vector env's games have no attribute {name!r}")

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [self._attribute(attr_name, k) for k in self._get_indices(indices)]


def split_evenly(total: int, parts: int) -> list[int]:
    """``total`` split into ``parts`` counts as equal as can be, the first ones one larger."""
    return [total // parts + (i < total % parts) for i in range(parts)]


class MixedSizesVecEnv(_CompiledGamesVecEnv):
    """Lockstep games on generated boards of several sizes as one VecEnv, for one local-observation
    model trained across sizes (the local view is 18 x 7 x 7 whatever the board).

    ``n_envs`` games are split as evenly as possible among ``sizes`` (the first sizes get the
    extra games); each size's games are one :class:`AtlatlVecEnv`, and game ``k`` overall is
    seeded ``seed + k``. The observation space's bounds are the widest of the sizes'.
    """

    def __init__(self, n_envs: int, sizes: Sequence[int], seed: int | None = None, observation: str = "local",
                 **env_kwargs):
        sizes = [int(size) for size in sizes]
        if len(sizes) < 2 or len(set(sizes)) != len(sizes):
            raise ValueError(f"mixed sizes need two or more different sizes, got {sizes}")
        if observation != "local":
            raise ValueError("only the local observation has one shape on every board size")
        n_envs = int(n_envs)
        if n_envs < len(sizes):
            raise ValueError(f"{n_envs} games cannot cover {len(sizes)} sizes")
        counts = split_evenly(n_envs, len(sizes))
        starts = np.cumsum([0] + counts)
        self.sizes = sizes
        self.parts = [AtlatlVecEnv(count, size=size, seed=None if seed is None else int(seed) + int(start),
                                   observation=observation, **env_kwargs)
                      for size, count, start in zip(sizes, counts, starts)]
        self._slices = [slice(int(a), int(b)) for a, b in zip(starts[:-1], starts[1:])]
        first = self.parts[0]
        if any(part.action_space != first.action_space for part in self.parts):
            raise ValueError(f"the sizes {sizes} have different action spaces")
        low = np.minimum.reduce([part.observation_space.low for part in self.parts])
        high = np.maximum.reduce([part.observation_space.high for part in self.parts])
        space = observation_box(low, high, dtype=first.observation_space.dtype)
        super().__init__(n_envs, space, first.action_space)
        self.render_mode = None
        self._actions = None

    def reset(self):
        obs = np.concatenate([part.reset() for part in self.parts])
        self.reset_infos = [info for part in self.parts for info in part.reset_infos]
        return obs

    def seed(self, seed: int | None = None):
        return [s for part, where in zip(self.parts, self._slices)
                for s in part.seed(None if seed is None else seed + where.start)]

    def step_async(self, actions) -> None:
        self._actions = np.asarray(actions).reshape(self.num_envs)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        results = [part.step(self._actions[where]) for part, where in zip(self.parts, self._slices)]
        self._actions = None
        obs, rewards, dones, infos = zip(*results)
        return (np.concatenate(obs), np.concatenate(rewards), np.concatenate(dones),
                [info for part_infos in infos for info in part_infos])

    def masks(self) -> np.ndarray:
        """int8 ``(n_envs, num_actions)``: every size's masks, in game order."""
        return np.concatenate([part.masks() for part in self.parts])

    def close(self) -> None:
        for part in self.parts:
            part.close()

    def _part_of(self, k: int):
        for part, where in zip(self.parts, self._slices):
            if where.start <= k < where.stop:
                return part, k - where.start
        raise IndexError(k)

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        out = []
        for k in self._get_indices(indices):
            part, j = self._part_of(k)
            out.append(self.observation_space if attr_name == "observation_space" else part.get_attr(attr_name, [j])[0])
        return out


__all__ = ["AtlatlVecEnv", "MixedSizesVecEnv", "OBSERVATION_KINDS", "split_evenly"]
