"""Many games of the single-agent wrapper stepped in lockstep, inside compiled kernels.

:class:`AtlatlVecEnv` is a Stable-Baselines3 ``VecEnv`` of ``n_envs`` games of
:class:`atlatl_marl.envs.single_agent.SingleAgentEnv` against an opponent that runs in the compiled
loops: a built-in (``pass-agg``, ``random``, ``random-uniform``, ``passive``, ``shootback``) or
a search (``flat-mc:...``, ``mcts:rollouts=N,...``, its kernel lent its work arrays); or against
a policy that answers many states at once from Python (a model, ``model:PATH``, or the
network-guided search ``az:...``): the kernels then stop each game where that opponent is on
move, and the env asks it once for all the games waiting on it (one forward pass, or one
lockstep search, for all of them) before the kernels go on. One ``step`` takes the N learner actions and returns the N next
observations stacked (``(N, 18, H, W)`` global or ``(N, 18, 7, 7)`` local, float32, built in the
kernels; any other observation of the registry is its function called on each game), rewards,
dones and infos; :meth:`AtlatlVecEnv.masks` gives the N legal-action masks as one int8 array, so
a batched policy (DQN evaluation, PPO with several envs) does one forward pass for all games.
Finished games reset themselves, SB3's way: the returned observation is the next game's first,
and ``infos[k]["terminal_observation"]`` holds the last one.

Why not ``DummyVecEnv`` over N wrappers (:func:`atlatl_marl.envs.make_vec_env`): it pays
Python's cost per env per step (the opponent's decisions, the observation, the bookkeeping),
tens of microseconds each. Here the N games live as rows of padded arrays and one compiled call
steps them all (:mod:`atlatl_marl.envs.lockstep`), calling the very kernels the wrapper calls
(:mod:`atlatl_marl.envs.learner`, the observations' ``fill_planes``); this module is the thin
SB3 adapter over them, and :class:`MixedSizesVecEnv` the composite of several board sizes.

The games are the wrapper's, to the bit: env ``k`` of a vector env seeded ``S`` plays what an
``SingleAgentEnv`` reset with ``seed=S + k`` plays (``make_vec_env(n, seed=S)``), drawing its boards
and its opponent's seeds from the same SeedSequence/PCG64 streams (re-implemented in
:mod:`atlatl_marl.engine.random_stream`), and gives the same observations, rewards and masks (a test compares
them step by step).
"""

from __future__ import annotations

import os
from typing import Any, Sequence

import numpy as np

from atlatl_marl import observations as obs_module
from atlatl_marl.engine.compile import COMPILED, entry_point
from atlatl_marl.engine.game import Game, GameState, grid_of
from atlatl_marl.engine.random_stream import entropy_words, stream_seed
from atlatl_marl.engine.rules import CLEAR, CLOCK_ON_MOVE, FACTIONS, NEUTRAL
from atlatl_marl.engine.scenario import Scenario, UnitSpec, paper_scoring
from atlatl_marl.engine.state import GameDynamic
from atlatl_marl.envs.common import DEFAULT_OBSERVATION, observation_box
from atlatl_marl.envs.learner import EXTERNAL_OPPONENT, MAX_RESET_DRAWS, REWARDS, SEARCH_OPPONENT, LearnerRules
from atlatl_marl.envs.lockstep import (OBS_CALLER, OBSERVATION_CODES, OUT_DONE, OUT_ILLEGAL, Batch, BatchDynamic, BatchStatic,
                                       Frames, Geometry, VecSettings, new_env_state, new_step_buffers, vec_act, vec_masks,
                                       vec_observe, vec_reset, vec_settle, vec_start, vec_step, vec_until_learner)
from atlatl_marl.envs.single_agent import INTERFACES, SingleAgentEnv
from atlatl_marl.split import split_evenly
from policies.registry import echo, lockstep_opponent

try:  # SB3 is an optional dependency (the ``learn`` extra)
    from stable_baselines3.common.vec_env import VecEnv as _VecEnvBase
except ImportError:  # pragma: no cover
    _VecEnvBase = object


#: Most games one vector env plays in lockstep: four times training's MAX_ENVS (1024). Each game
#: holds its own state and observation rows, so 10**9 games asked for tens of GB before failing.
MAX_VEC_GAMES = 4096


def game_count(n_envs) -> int:
    """``n_envs`` checked before anything is allocated for it: an integer (1.5 is not rounded to
    1) in ``1..MAX_VEC_GAMES``."""
    if isinstance(n_envs, (bool, np.bool_)) or not isinstance(n_envs, (int, np.integer)):
        raise TypeError(f"n_envs must be an integer, got {type(n_envs).__name__} {str(n_envs)[:40]}")
    if not 1 <= n_envs <= MAX_VEC_GAMES:
        shown_count = n_envs if int(n_envs).bit_length() < 64 else "more"
        raise ValueError(f"n_envs must be in 1..{MAX_VEC_GAMES}, got {shown_count}")
    return int(n_envs)


def _indices(indices, n: int) -> list[int]:
    """The env indices an SB3 ``VecEnv`` method is asked about: all, one, or a list."""
    if indices is None:
        return list(range(n))
    if isinstance(indices, (int, np.integer)):
        return [int(indices)]
    return [int(k) for k in indices]


class _Rows:
    """A game's rows as :class:`~atlatl_marl.engine.game.GameState` copies a position from."""

    def __init__(self, dynamic: GameDynamic):
        self.dynamic = dynamic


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
        return [masks[k] for k in _indices(indices, self.num_envs)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in _indices(indices, self.num_envs)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]


class AtlatlVecEnv(_CompiledGamesVecEnv):
    """``n_envs`` lockstep games of :class:`~atlatl_marl.envs.single_agent.SingleAgentEnv` (same arguments;
    ``opponent`` must be a built-in policy name, a ``flat-mc`` spec, an ``mcts`` spec with a
    rollout budget, or a policy that answers in batches: ``model:PATH``, ``az:...``) as one
    Stable-Baselines3 ``VecEnv``.

    A batched opponent is one policy object for all the games, never reset: each of its calls
    hands it every waiting game's seed (``act_batch(states, seeds)``, the seed the single-agent
    env's reset would have given that game's policy), and its states are views of the games'
    rows, one object a game and episode, so a model's per-game memory lasts the episode.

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
        n_envs = game_count(n_envs)
        if not isinstance(opponent, str) or not lockstep_opponent(opponent):
            raise ValueError(f"the vector env's opponent must be a built-in policy, flat-mc, mcts without ms=, "
                             f"a model or az, not {echo(opponent)}; use atlatl_marl.envs.make_vec_env for others")
        # The wrapper checks every argument and defines the spaces: one template env.
        template = SingleAgentEnv(size=size, scenario=scenario, learner=learner, opponent=opponent,
                                  observation=observation, reward=reward, interface=interface,
                                  num_actions=num_actions)
        kind = getattr(template.opponent, "fast_kind", None)
        lend = getattr(template.opponent, "opponent_room", None)  # a search played in the kernels
        # else a policy asked from Python, for all the games waiting on it at once
        self._opponent = template.opponent if kind is None and lend is None else None
        if self._opponent is not None and not hasattr(self._opponent, "act_batch"):
            raise ValueError(f"opponent {echo(opponent)} neither runs in the compiled loops nor answers in batches "
                             "(use atlatl_marl.envs.make_vec_env for it)")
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
            max_phases, city_score, loss_penalty = game.max_phases, game.city_score, game.loss_penalty
        else:
            game = None
            width = height = template.size
            max_units, max_cities = 2 * template.size, 1
            max_phases, city_score, loss_penalty = paper_scoring(template.size)
        grid = grid_of(width, height)
        hexes = grid.size
        self.width, self.height = width, height
        code = int(kind) if kind is not None else SEARCH_OPPONENT if lend is not None else EXTERNAL_OPPONENT
        rules = LearnerRules(int(self.learner), interface == INTERFACES[0], code, REWARDS.index(reward))
        # the search opponent's settings and work arrays; None compiles the kernels without it
        self._search = None if lend is None else lend(max_units, hexes, self.num_actions, n_envs)
        self._states: list[GameState | None] = [None] * n_envs  # a batched opponent's views of the games
        self._settings = VecSettings(rules, size=0 if fixed is not None else int(template.size),
                                     observation=OBSERVATION_CODES.get(observation, OBS_CALLER), width=int(width),
                                     height=int(height))
        # an observation the kernels do not build is the registry's function, called on each game
        self._observe = None if observation in OBSERVATION_CODES else obs_module.OBSERVATIONS[observation][0]
        n = n_envs
        rows = BatchStatic(np.full((n, hexes), CLEAR, np.int8), np.zeros((n, max_units), np.int8),
                           np.zeros((n, max_units), np.int8), np.zeros((n, max_cities), np.int32),
                           np.zeros(n, np.int64), np.zeros(n, np.int64), int(max_phases), float(city_score),
                           float(loss_penalty), int(self.num_actions))
        positions = BatchDynamic(np.zeros((n, max_units)), np.full((n, max_units), -1, np.int32),
                                 np.zeros((n, max_units), bool), np.zeros((n, max_units), bool),
                                 np.zeros((n, max_units), bool), np.full((n, hexes), -1, np.int32),
                                 np.full((n, hexes), NEUTRAL, np.int8), np.zeros((n, 3), np.int64), np.zeros((n, 1)))
        if game is not None:
            fixed_static, fixed_dynamic = game.static, game.new_initial_state().dynamic
            rows.terrain[:] = game.terrain
            rows.unit_type[:] = game.unit_type
            rows.unit_faction[:] = game.unit_faction
            rows.city_hexes[:] = game.city_hexes if len(game.city_hexes) else [0]
            rows.n_cities[:] = len(game.city_hexes)
            rows.n_units[:] = game.num_units
        else:  # placeholders of the right types: generated boards never read them
            probe = Game(Scenario(width, height, (CLEAR,) * hexes, (), max_phases=0))
            fixed_static, fixed_dynamic = probe.static, probe.new_initial_state().dynamic
        self._batch = Batch(rows, positions, Geometry(grid.neighbours, grid.action_hexes, grid.distance),
                            fixed_static, fixed_dynamic)
        self._env_state = new_env_state(n)
        self._seeded = np.zeros(n, bool)
        self._next_seeds: list[int | None] = [None] * n
        if observation == "local":
            frames = [obs_module.local_frame(width, height, c) for c in range(hexes)]
            self._frames = Frames(np.stack([f.target for f in frames]).astype(np.int64),
                                  np.stack([f.weight32 for f in frames]))
            cells = obs_module.LOCAL_SIZE * obs_module.LOCAL_SIZE
        else:
            self._frames = Frames(np.zeros((1, hexes), np.int64), np.zeros((1, hexes), np.float32))
            cells = 1
        self._buffers = new_step_buffers(n, hexes, cells)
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

    def seed(self, seed: int | None = None) -> list[int]:
        """Seed env ``k`` with ``seed + k`` at the next reset (SB3's ``VecEnv.seed``; a random
        seed when None)."""
        if seed is None:
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))
        self._next_seeds = [int(seed) + k for k in range(self.num_envs)]
        return list(self._next_seeds)

    def set_options(self, options=None) -> None:
        """The games take no reset options."""
        if options:
            raise ValueError("the vector env's games take no reset options")

    def _seed_streams(self) -> None:
        """Seed the envs that were given seeds (or that never had one) before a reset."""
        env_stream = self._env_state.env_stream
        for k, seed in enumerate(self._next_seeds):
            if seed is None and self._seeded[k]:
                continue  # keep drawing from the env's stream, as a gymnasium env does
            if seed is None:
                seed = np.random.SeedSequence().entropy
            words, n_words = entropy_words(int(seed))
            stream_seed(env_stream[k], words, n_words)
            self._seeded[k] = True
        self._next_seeds = [None] * self.num_envs

    def _observations(self, planes: np.ndarray, folded: np.ndarray, indices=slice(None)) -> np.ndarray:
        obs = folded[indices] if self.observation_name == "local" else planes[indices]
        return obs.reshape((-1,) + self.observation_space.shape).copy()

    def _observed(self, games) -> np.ndarray:
        """The registry's observation of each of ``games``, from the learner's side."""
        return np.stack([self._observe(self.game_state(k), self.learner) for k in games]).astype(np.float32)

    def game_state(self, k: int) -> GameState:
        """Game ``k`` as a :class:`~atlatl_marl.engine.game.GameState` (a copy of its rows), for
        an observation the kernels do not build, which reads a game state."""
        if self._states[k] is not None:
            return self._states[k].clone()
        return GameState(self._board(k), _copy_from=_Rows(self._views(k)))

    def _board(self, k: int) -> Game:
        """Game ``k``'s board and roster as a :class:`~atlatl_marl.engine.game.Game` (the units
        where they stand now: their starting hexes when asked at the game's start)."""
        if self.template.fixed_scenario is not None:
            return self.template.game
        rows, d = self._batch.static, self._batch.dynamic
        units = tuple(UnitSpec(int(rows.unit_type[k, u]), int(rows.unit_faction[k, u]), hex=int(d.unit_hex[k, u]))
                      for u in range(int(rows.n_units[k])))
        return Game(Scenario(self.width, self.height, tuple(int(t) for t in rows.terrain[k]), units,
                             max_phases=rows.max_phases, city_score=rows.city_score,
                             loss_penalty=rows.loss_penalty), num_actions=self.num_actions)

    def _views(self, k: int) -> GameDynamic:
        """Game ``k``'s rows of the batch, as views in the rules' layout."""
        d, n = self._batch.dynamic, int(self._batch.static.n_units[k])
        return GameDynamic(d.unit_strength[k, :n], d.unit_hex[k, :n], d.unit_alive[k, :n], d.unit_done[k, :n],
                           d.unit_skipped[k, :n], d.occupant[k], d.city_owner[k], d.clock[k], d.score[k])

    # -- a batched opponent, asked from Python -----------------------------------------------------

    def _reset_asking(self, indices: np.ndarray) -> None:
        """Reset the games ``indices`` as the kernels' ``reset_game`` does, the opponent's
        decisions asked here: each board drawn (with its opponent's seed), played up to the
        learner's first decision, redrawn where the learner gets none."""
        pending = np.asarray(indices, np.int64)
        ok = self._buffers.ok
        for _ in range(MAX_RESET_DRAWS):
            if not pending.size:
                return
            self._run(vec_start, pending, self._batch, self._env_state, self._settings)
            for k in pending:
                self._states[k] = GameState.over(self._board(int(k)), self._views(int(k)))
            self._run(vec_until_learner, pending, self._batch, self._env_state, self._settings)
            self._ask_opponent()
            decides = self._batch.dynamic.clock[pending, CLOCK_ON_MOVE] >= 0
            ok[pending[decides]] = True
            pending = pending[~decides]
            if self.template.fixed_scenario is not None:
                break
        ok[pending] = False

    def _ask_opponent(self) -> None:
        """Ask the opponent for every waiting game's decision at once, apply them, and play on,
        until no game waits for it (each round is one decision a game, and games end)."""
        waiting = np.flatnonzero(self._env_state.waiting)
        while waiting.size:
            states = [self._states[k] for k in waiting]
            seeds = [int(self._env_state.opp_seed[k]) for k in waiting]
            for state, action in zip(states, self._opponent.act_batch(states, seeds=seeds)):
                state.apply_action(action)
            self._run(vec_until_learner, waiting.astype(np.int64), self._batch, self._env_state, self._settings)
            waiting = np.flatnonzero(self._env_state.waiting)

    def _observe_all(self) -> None:
        self._run(vec_observe, np.arange(self.num_envs, dtype=np.int64), self._batch, self._settings, self._frames,
                  self._buffers)

    def _check_ok(self) -> None:
        if not self._buffers.ok.all():
            raise RuntimeError("the learner never gets a decision in this scenario "
                               f"({FACTIONS[self.learner]} against {self.opponent_name})")

    # -- VecEnv API -------------------------------------------------------------------------------

    def reset(self):
        self._seed_streams()
        if self._opponent is not None:
            self._reset_asking(np.arange(self.num_envs))
            self._observe_all()
        else:
            self._run(vec_reset, np.arange(self.num_envs), self._batch, self._env_state, self._settings, self._frames,
                      self._buffers, self._search)
        self._check_ok()
        self.reset_infos = [self._info(k) for k in range(self.num_envs)]
        if self._observe is not None:
            return self._observed(range(self.num_envs))
        return self._observations(self._buffers.planes, self._buffers.folded)

    def step_async(self, actions) -> None:
        self._actions = np.array(actions, dtype=np.int64, order="C").reshape(self.num_envs)  # always a fresh C array

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        if not self._seeded.all():
            raise RuntimeError("step() before reset(): call reset() first")
        out = self._buffers
        if self._opponent is not None:
            self._run(vec_act, self._actions, self._batch, self._env_state, self._settings, out)
            self._ask_opponent()
            self._run(vec_settle, self._batch, self._env_state, self._settings, self._frames, out)
        else:
            self._run(vec_step, self._actions, self._batch, self._env_state, self._settings, self._frames, out,
                      self._search)
        self._actions = None
        dones = out.flags[:, OUT_DONE].copy()
        terminal = {}
        if self._observe is not None:  # the finished games, observed here
            terminal = {int(k): self._observed([k])[0] for k in np.flatnonzero(dones)}
        if self._opponent is not None:  # the finished games reset here (the kernels stopped at them)
            self._reset_asking(np.flatnonzero(dones))
            self._observe_all()
        elif self._observe is not None:
            self._run(vec_reset, np.flatnonzero(dones).astype(np.int64), self._batch, self._env_state, self._settings,
                      self._frames, self._buffers, self._search)
        self._check_ok()
        masks = self.action_masks()
        infos = []
        for k in range(self.num_envs):
            info = {"illegal": bool(out.flags[k, OUT_ILLEGAL]), "score_delta": float(out.deltas[k]),
                    "action_mask": masks[k]}
            if dones[k]:
                info["score"] = info["final_score"] = float(out.final_scores[k])
                info["terminal_observation"] = terminal[k] if terminal else self._observations(
                    out.terminal_planes, out.terminal_folded, slice(k, k + 1))[0]
                info["TimeLimit.truncated"] = False
            else:
                info["score"] = self._score(k)
            infos.append(info)
        obs = self._observed(range(self.num_envs)) if self._observe is not None else self._observations(
            out.planes, out.folded)
        return obs, out.rewards.astype(np.float32), dones, infos

    def masks(self) -> np.ndarray:
        """int8 ``(n_envs, num_actions)``: the legal actions of each game's learner unit on move."""
        masks = np.zeros((self.num_envs, self.num_actions), np.int8)
        self._run(vec_masks, self._batch, masks)
        return masks

    def close(self) -> None:
        pass

    def _score(self, k: int) -> float:
        return self.sign * float(self._batch.dynamic.score[k, 0])

    def _info(self, k: int) -> dict[str, Any]:
        return {"score": self._score(k)}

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
        return [self._attribute(attr_name, k) for k in _indices(indices, self.num_envs)]


class MixedSizesVecEnv(_CompiledGamesVecEnv):
    """Lockstep games on generated boards of several sizes as one VecEnv, for one model trained
    across sizes: the observation must have one shape on every board (the local view is
    18 x 7 x 7 whatever the board).

    ``n_envs`` games are split as evenly as possible among ``sizes`` (the first sizes get the
    extra games); each size's games are one :class:`AtlatlVecEnv`, and game ``k`` overall is
    seeded ``seed + k``. The observation space's bounds are the widest of the sizes'.
    """

    def __init__(self, n_envs: int, sizes: Sequence[int], seed: int | None = None, observation: str = "local",
                 **env_kwargs):
        sizes = [int(size) for size in sizes]
        if len(sizes) < 2 or len(set(sizes)) != len(sizes):
            raise ValueError(f"mixed sizes need two or more different sizes, got {sizes}")
        n_envs = game_count(n_envs)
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
        if any(part.observation_space.shape != first.observation_space.shape for part in self.parts):
            raise ValueError(f"the observation {observation!r} has not one shape on every board size (the local "
                             "observation has): the sizes cannot share one model")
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
        for k in _indices(indices, self.num_envs):
            part, j = self._part_of(k)
            out.append(self.observation_space if attr_name == "observation_space" else part.get_attr(attr_name, [j])[0])
        return out


__all__ = ["AtlatlVecEnv", "MixedSizesVecEnv", "split_evenly"]
