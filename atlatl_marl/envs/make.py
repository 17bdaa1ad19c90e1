"""Building many games for SB3: one single-agent env as a thunk, and ``n_envs`` of them as a
VecEnv, the lockstep vector env wherever it can play them."""

from __future__ import annotations

from typing import Callable

import gymnasium

from atlatl_marl.envs.single_agent import SingleAgentEnv
from atlatl_marl.envs.stacking import frame_stack
from atlatl_marl.errors import UsageError


def make_env_fn(rank: int = 0, seed: int | None = None, stack: int = 1, monitor: bool = True,
                **env_kwargs) -> Callable[[], gymnasium.Env]:
    """A thunk building one (optionally frame-stacked, Monitor-wrapped) env for a VecEnv.

    Each rank is seeded ``seed + rank`` on its first reset, the way SB3's ``make_vec_env`` does.
    """

    def build() -> gymnasium.Env:
        env: gymnasium.Env = SingleAgentEnv(**env_kwargs)
        if stack > 1:
            env = frame_stack(env, stack)
        if monitor:
            from stable_baselines3.common.monitor import Monitor

            env = Monitor(env, info_keywords=("final_score",))
        if seed is not None:
            env.reset(seed=seed + rank)
        return env

    return build


def lockstep_supports(opponent, stack: int = 1) -> bool:
    """Whether the lockstep vector env can play these games: an opponent given by a name that runs
    in the compiled loops (a built-in, a ``flat-mc`` spec, an ``mcts`` spec without ``ms=``) or
    that answers in batches (``model:PATH``, ``az:...``), no frame stacking, and compiled kernels."""
    from atlatl_marl.engine.compile import COMPILED
    from policies import lockstep_opponent

    return COMPILED and int(stack) == 1 and lockstep_opponent(opponent)


def make_vec_env(n_envs: int = 1, seed: int | None = None, stack: int = 1, vec_env: str = "auto", **env_kwargs):
    """``n_envs`` games of :class:`SingleAgentEnv` as an SB3 VecEnv; game ``k`` is seeded
    ``seed + k`` at its first reset, so the games are the same whichever VecEnv plays them.

    ``vec_env``: ``"lockstep"``, all games in one compiled call (:class:`AtlatlVecEnv` under
    SB3's ``VecMonitor``); ``"dummy"``, SB3's ``DummyVecEnv`` of Monitor-wrapped envs; ``"auto"``
    (default), lockstep where :func:`lockstep_supports` the games.
    """
    opponent = env_kwargs.get("opponent", "pass-agg")
    if vec_env not in ("auto", "lockstep", "dummy"):
        raise ValueError(f"vec_env must be auto, lockstep or dummy, got {vec_env!r}")
    if vec_env == "lockstep" or (vec_env == "auto" and lockstep_supports(opponent, stack)):
        if not lockstep_supports(opponent, stack):
            raise UsageError("the lockstep vector env needs a built-in opponent (pass-agg, random, "
                             "random-uniform, passive, shootback), a search (flat-mc, mcts without ms=), a model or az, "
                             "no frame stacking and numba")
        from stable_baselines3.common.vec_env import VecMonitor

        from atlatl_marl.envs.vector import AtlatlVecEnv

        return VecMonitor(AtlatlVecEnv(n_envs, seed=seed, **env_kwargs), info_keywords=("final_score",))
    from stable_baselines3.common.vec_env import DummyVecEnv

    vec = DummyVecEnv([make_env_fn(rank, None, stack, **env_kwargs) for rank in range(n_envs)])
    if seed is not None:
        vec.seed(seed)
    return vec


def make_mixed_sizes_vec_env(n_envs: int, sizes, seed: int | None = None, **env_kwargs):
    """``n_envs`` lockstep games split among generated boards of ``sizes`` (the local observation),
    as one SB3 VecEnv (:class:`~atlatl_marl.envs.vector.MixedSizesVecEnv` under ``VecMonitor``);
    game ``k`` is seeded ``seed + k``."""
    if not lockstep_supports(env_kwargs.get("opponent", "pass-agg")):
        raise UsageError("mixed sizes play in the lockstep vector env: it needs a built-in opponent "
                         "(pass-agg, random, random-uniform, passive, shootback), a search (flat-mc, "
                         "mcts without ms=), a model or az, and numba")
    from stable_baselines3.common.vec_env import VecMonitor

    from atlatl_marl.envs.vector import MixedSizesVecEnv

    env_kwargs.pop("size", None)
    return VecMonitor(MixedSizesVecEnv(n_envs, sizes, seed=seed, **env_kwargs), info_keywords=("final_score",))
