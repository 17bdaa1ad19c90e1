"""The lockstep vector env and the compiled loop's generator.

The vector env must play exactly the wrapper's games: env k seeded S against an
``SingleAgentEnv`` reset with seed S + k (``make_vec_env(vec_env="dummy")``), compared step by step on
observations, rewards, dones, infos and masks. The generator must draw exactly what numpy's
``default_rng([seed, i]).integers`` draws.
"""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from atlatl_marl.engine import compile as _jit
from atlatl_marl.observations import CH_PHASE
from atlatl_marl.play import ScenarioSource, pit

needs_numba = pytest.mark.skipif(not _jit.COMPILED, reason="numba is not installed: there is no compiled path")
try:
    import stable_baselines3  # noqa: F401 - the vector env is an SB3 VecEnv (the ``learn`` extra)
    HAVE_SB3 = True
except ImportError:  # pragma: no cover
    HAVE_SB3 = False
needs_sb3 = pytest.mark.skipif(not (_jit.COMPILED and HAVE_SB3), reason="the vector env needs numba and SB3")

if _jit.COMPILED:
    import numba

    from atlatl_marl.engine.random_stream import STREAM_SIZE, as_stream, entropy_words, set_game_index, stream_seed

    @numba.njit(cache=False)
    def _draws(entropy, n_seed_words, index, lows, highs, out):
        state = np.empty(STREAM_SIZE, np.uint64)
        stream_seed(state, entropy, set_game_index(entropy, n_seed_words, index))
        rng = as_stream(state)
        for k in range(lows.shape[0]):
            out[k] = rng.integers(lows[k], highs[k])


def stream_draws(seed: int, index: int, lows, highs) -> np.ndarray:
    entropy, n_words = entropy_words(seed)
    out = np.empty(len(lows), np.int64)
    _draws(entropy, n_words, index, np.asarray(lows, np.int64), np.asarray(highs, np.int64), out)
    return out


def numpy_draws(seed: int, index: int, lows, highs) -> np.ndarray:
    rng = np.random.default_rng([seed, index])
    return np.array([rng.integers(lo, hi) for lo, hi in zip(lows, highs)], dtype=np.int64)


# --- the generator ---------------------------------------------------------------------------

# (seed, game index): one 32-bit word each, the word boundaries, several-word seeds.
SEEDS = [(0, 0), (0, 1), (11, 7), (2**32 - 1, 2**32 - 1), (2**32, 2**32), (2**40 + 5, 3),
         (12345678901234567, 99), (2**127 + 3, 1)]
# Spans: a single value, small counts (32-bit Lemire), the 32-bit edge, 64-bit spans.
SPANS = [1, 2, 3, 6, 7, 18, 2**31, 2**32 - 1, 2**32, 2**32 + 1, 2**62, 2**63 - 2]


@needs_numba
@pytest.mark.parametrize("seed,index", SEEDS)
def test_stream_draws_what_numpy_draws(seed, index):
    spans = np.array(SPANS * 20, dtype=np.int64)
    lows = np.resize(np.array([0, -3, 5, 1]), spans.size)
    highs = lows + spans
    assert np.array_equal(stream_draws(seed, index, lows, highs), numpy_draws(seed, index, lows, highs))


@needs_numba
@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**96), index=st.integers(0, 2**40),
       bounds=st.lists(st.tuples(st.integers(-1000, 1000), st.integers(1, 2**40)), min_size=1, max_size=40))
def test_stream_matches_numpy_for_any_seed(seed, index, bounds):
    lows = [lo for lo, _ in bounds]
    highs = [lo + span for lo, span in bounds]
    assert np.array_equal(stream_draws(seed, index, lows, highs), numpy_draws(seed, index, lows, highs))


@needs_numba
def test_negative_seed_is_refused_as_numpy_does():
    with pytest.raises(ValueError):
        np.random.default_rng([-1, 0])
    with pytest.raises(ValueError):
        entropy_words(-1)


@needs_numba
@pytest.mark.parametrize("chunk", [1, 7, 500])
def test_pit_scores_do_not_depend_on_the_chunking(chunk):
    source = ScenarioSource(size=4)
    one = pit("pass-agg", "random", source, 30, seed=5, progress=False, chunk=1).scores
    assert np.array_equal(pit("pass-agg", "random", source, 30, seed=5, progress=False, chunk=chunk).scores, one)


# --- the vector env --------------------------------------------------------------------------

if _jit.COMPILED and HAVE_SB3:
    from stable_baselines3.common.vec_env import VecEnv

    from atlatl_marl.envs.vector import AtlatlVecEnv
    from atlatl_marl.envs.make import make_vec_env


def samples_path(samples, name):
    return os.path.join(samples, name)


def pick_actions(rng, masks, illegal_share=0.15, num_actions=7):
    """Mostly legal actions, some illegal ones (they use up the unit's turn)."""
    out = []
    for m in masks:
        if rng.random() < illegal_share:
            out.append(int(rng.integers(num_actions)))
        else:
            out.append(int(rng.choice(np.flatnonzero(m))))
    return np.array(out)


def assert_same_games(kwargs, n_envs=3, steps=150, seed=4):
    """Step the lockstep env and make_vec_env side by side with the same actions."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fast = AtlatlVecEnv(n_envs, seed=seed, **kwargs)
        ref = make_vec_env(n_envs, seed=seed, vec_env="dummy", **kwargs)
    obs, ref_obs = fast.reset(), ref.reset()
    assert obs.dtype == np.float32 and obs.shape == (n_envs,) + fast.observation_space.shape
    assert np.array_equal(obs, ref_obs)
    rng = np.random.default_rng(seed)
    finished = 0
    for step in range(steps):
        masks = fast.masks()
        assert masks.dtype == np.int8
        assert np.array_equal(masks.astype(bool), np.stack(ref.env_method("action_masks"))), step
        actions = pick_actions(rng, masks, num_actions=fast.num_actions)
        obs, rewards, dones, infos = fast.step(actions)
        ref_obs, ref_rewards, ref_dones, ref_infos = ref.step(actions)
        assert np.array_equal(obs, ref_obs), step
        assert np.array_equal(rewards, ref_rewards), step
        assert np.array_equal(dones, ref_dones), step
        for info, ref_info in zip(infos, ref_infos):
            for key in ("score", "score_delta", "illegal", "final_score"):
                assert info.get(key) == ref_info.get(key), (step, key)
            if "terminal_observation" in ref_info:
                assert np.array_equal(info["terminal_observation"], ref_info["terminal_observation"])
                finished += 1
    return finished


GENERATED = [
    dict(size=4, observation="global"),
    dict(size=5, observation="local", learner="red"),
    dict(size=6, observation="local", opponent="random", reward="atlatl"),
    dict(size=4, observation="global", opponent="random-uniform", interface="free", reward="raw"),
]


@needs_sb3
@pytest.mark.parametrize("kwargs", GENERATED, ids=lambda k: "-".join(f"{v}" for v in k.values()))
def test_lockstep_env_plays_the_wrappers_games(kwargs):
    assert assert_same_games(kwargs) > 0  # some games finished and were reset


SEARCH_OPPONENTS = [
    dict(size=4, observation="global", opponent="flat-mc:rollouts=2"),
    dict(size=3, observation="local", learner="red", opponent="flat-mc:rollouts=2,rollout=random"),
    dict(size=5, observation="local", opponent="flat-mc:rollouts=1,rollout=random-uniform", interface="free"),
    dict(size=4, observation="global", opponent="mcts:rollouts=20"),
    dict(size=3, observation="local", learner="red", opponent="mcts:rollouts=12,rollout=pass-agg,c=30"),
    dict(size=5, observation="local", opponent="mcts:rollouts=30,nodes=8", interface="free"),
]


@needs_sb3
@pytest.mark.parametrize("kwargs", SEARCH_OPPONENTS, ids=lambda k: "-".join(f"{v}" for v in k.values()))
def test_lockstep_env_with_a_search_opponent_plays_the_wrappers_games(kwargs):
    """flat-mc and mcts decide inside the lockstep kernel, lent their work arrays, as their
    policy objects decide in the single-agent env: the same games from the same seeds."""
    assert assert_same_games(kwargs, steps=80) > 0


@needs_sb3
@pytest.mark.parametrize("name,opponent", [("mobile-defense.scn", "flat-mc:rollouts=1"),
                                           ("mobile-defense.scn", "mcts:rollouts=10"),
                                           ("3v3-3x3c.scn", "mcts:rollouts=25")])
def test_lockstep_env_with_a_search_opponent_on_a_scenario_file(samples, name, opponent):
    assert_same_games(dict(scenario=samples_path(samples, name), observation="local", opponent=opponent), steps=60)


#: Opponents that answer in batches from Python: the kernels stop each game where they are on
#: move and the env asks them for all the waiting games at once.
BATCHED_OPPONENTS = [
    dict(size=3, observation="local", opponent="az:model=best-L3,sims=4,rollouts=1"),
    dict(size=3, observation="local", learner="red", opponent="az:model=best-L3,sims=3,rollouts=0"),
    dict(size=4, observation="global", opponent="model:docs/results/sweep-nstep-10min/models/global-L4/model.pt"),
    dict(size=4, observation="local", learner="red", opponent="model:best-L4"),
    dict(size=4, observation="local", learner="red", interface="free",
         opponent="model:docs/results/sweep-search/models/local-L4/model.pt"),
]


@needs_sb3
@pytest.mark.parametrize("kwargs", BATCHED_OPPONENTS, ids=lambda k: "-".join(f"{v}" for v in k.values()))
def test_lockstep_env_with_a_batched_opponent_plays_the_wrappers_games(kwargs):
    """az and the models play as the single-agent env's opponent plays, from the same seeds:
    each game's search seeded by that game's own seed, a model's once-per-unit memory kept per
    game and episode (the model trained as blue plays red here, and the other way round)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert assert_same_games(kwargs, steps=60) > 0


@needs_sb3
def test_lockstep_env_with_a_batched_opponent_on_a_scenario_file(samples):
    assert assert_same_games(dict(scenario=samples_path(samples, "3v3-3x3c.scn"), observation="local",
                                  opponent="az:model=best-L3,sims=3,rollouts=1"), steps=40) > 0


@needs_sb3
def test_a_batched_opponent_is_asked_for_all_the_waiting_games_at_once():
    """One call of the opponent's act_batch answers many games: a step's replies take as many
    calls as the longest run of the opponent's decisions, not one call a game."""
    env = AtlatlVecEnv(16, size=3, observation="local", opponent="az:model=best-L3,sims=2,rollouts=0", seed=3)
    sizes = []
    original = env._opponent.act_batch

    def counted(states, seeds=None):
        sizes.append(len(states))
        assert len(set(map(id, states))) == len(states)
        return original(states, seeds=seeds)

    env._opponent.act_batch = counted
    env.reset()
    rng = np.random.default_rng(0)
    for _ in range(10):
        env.step(pick_actions(rng, env.masks(), illegal_share=0.0))
    assert sum(sizes) > 3 * len(sizes)  # several games a call on average
    assert max(sizes) > 8


@needs_sb3
def test_a_batched_opponents_illegal_decision_is_refused():
    env = AtlatlVecEnv(2, size=3, observation="local", opponent="az:model=best-L3,sims=2,rollouts=0", seed=3)
    env.reset()
    env._opponent.act_batch = lambda states, seeds=None: [99 for _ in states]
    with pytest.raises(ValueError, match="action"):
        for _ in range(50):  # the learner's units decide, then the opponent is asked
            env.step(np.zeros(2, np.int64))


@needs_sb3
def test_mixed_sizes_play_a_batched_opponent():
    from atlatl_marl.envs.vector import MixedSizesVecEnv

    env = MixedSizesVecEnv(4, [3, 4], seed=0, opponent="az:model=best-L3,sims=2,rollouts=1")
    obs = env.reset()
    assert obs.shape == (4, 18, 7, 7)
    for _ in range(20):
        obs, rewards, dones, infos = env.step(pick_actions(np.random.default_rng(1), env.masks(), illegal_share=0.0))
    assert np.isfinite(rewards).all()


@needs_sb3
@pytest.mark.parametrize("name,observation", [("mobile-defense.scn", "local"), ("harder.scn", "global")])
def test_lockstep_env_on_a_scenario_file(samples, name, observation):
    assert_same_games(dict(scenario=samples_path(samples, name), observation=observation), steps=100)


@needs_sb3
def test_auto_reset_returns_the_next_games_first_observation():
    env = AtlatlVecEnv(2, size=3, observation="global", seed=1)
    obs = env.reset()
    rng = np.random.default_rng(0)
    for _ in range(200):
        obs, rewards, dones, infos = env.step(pick_actions(rng, env.masks(), 0.0))
        for k in np.flatnonzero(dones):
            info = infos[k]
            assert info["TimeLimit.truncated"] is False
            assert info["score"] == info["final_score"]
            assert info["terminal_observation"].shape == env.observation_space.shape
            # the returned observation is the next game's first decision (blue moves in phase 0)
            assert (obs[k][CH_PHASE] == 1.0).all()
            assert (info["terminal_observation"][CH_PHASE] < 1.0).all()
            assert env.masks()[k][0] == 1
        if dones.any():
            return
    pytest.fail("no game finished")


@needs_sb3
def test_same_seed_same_trajectory_other_seed_other_boards():
    def trajectory(seed):
        env = AtlatlVecEnv(3, size=5, observation="local", seed=seed)
        out = [env.reset()]
        rng = np.random.default_rng(9)
        for _ in range(40):
            obs, rewards, dones, _ = env.step(pick_actions(rng, env.masks()))
            out += [obs, rewards, dones]
        return out

    a, b, c = trajectory(3), trajectory(3), trajectory(4)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[0], c[0])


@needs_sb3
def test_reseeding_restarts_the_streams():
    env = AtlatlVecEnv(2, size=4, seed=8)
    first = env.reset()
    env.step(np.zeros(2, np.int64))
    env.seed(8)
    assert np.array_equal(env.reset(), first)


@needs_sb3
def test_masks_for_maskable_ppo():
    from sb3_contrib.common.maskable.utils import get_action_masks, is_masking_supported

    env = AtlatlVecEnv(4, size=5, observation="local", seed=0)
    env.reset()
    assert isinstance(env, VecEnv)
    assert is_masking_supported(env)
    masks = get_action_masks(env)
    assert masks.shape == (4, env.num_actions) and masks.dtype == bool
    assert np.array_equal(masks, env.masks().astype(bool))
    assert masks[:, 0].all()  # skipping is always legal for the unit on move
    assert env.env_method("action_masks", indices=[2])[0].tolist() == masks[2].tolist()


@needs_sb3
def test_sb3_wrappers_and_a_short_maskable_ppo_run():
    from sb3_contrib import MaskablePPO
    from stable_baselines3.common.utils import check_for_correct_spaces
    from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor

    env = VecMonitor(VecCheckNan(AtlatlVecEnv(4, size=4, observation="local", seed=2), raise_exception=True))
    check_for_correct_spaces(env, env.observation_space, env.action_space)
    model = MaskablePPO("MlpPolicy", env, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=128)
    assert model.num_timesteps >= 128


@needs_sb3
def test_mixed_sizes_play_each_sizes_lockstep_games():
    """Game k of a mixed env seeded S is game k - start of its size's AtlatlVecEnv seeded
    S + start: the same observations, rewards, dones, infos and masks, step by step."""
    from atlatl_marl.envs.make import make_mixed_sizes_vec_env
    from atlatl_marl.envs.vector import MixedSizesVecEnv

    mixed = MixedSizesVecEnv(7, sizes=[3, 5, 4], seed=11)  # 3, 2 and 2 games
    parts = [AtlatlVecEnv(3, size=3, observation="local", seed=11), AtlatlVecEnv(2, size=5, observation="local", seed=14),
             AtlatlVecEnv(2, size=4, observation="local", seed=16)]
    assert mixed.observation_space.shape == (18, 7, 7)
    assert all(mixed.observation_space.contains(p.observation_space.high) for p in parts)
    obs = mixed.reset()
    assert np.array_equal(obs, np.concatenate([p.reset() for p in parts]))
    rng = np.random.default_rng(0)
    finished = 0
    for step in range(120):
        masks = mixed.masks()
        assert np.array_equal(masks, np.concatenate([p.masks() for p in parts]))
        assert np.array_equal(np.stack(mixed.env_method("action_masks")), masks.astype(bool))
        actions = pick_actions(rng, masks)
        obs, rewards, dones, infos = mixed.step(actions)
        ref = [p.step(a) for p, a in zip(parts, np.split(actions, [3, 5]))]
        assert np.array_equal(obs, np.concatenate([r[0] for r in ref])), step
        assert np.array_equal(rewards, np.concatenate([r[1] for r in ref])), step
        assert np.array_equal(dones, np.concatenate([r[2] for r in ref])), step
        ref_infos = [info for r in ref for info in r[3]]
        for info, ref_info in zip(infos, ref_infos):
            assert info.keys() == ref_info.keys()
            assert all(np.array_equal(info[key], ref_info[key]) for key in info)
        finished += int(dones.sum())
        assert all(mixed.observation_space.contains(o) for o in obs)
    assert finished > 0
    monitored = make_mixed_sizes_vec_env(4, sizes=(3, 4), seed=0, observation="local", opponent="pass-agg")
    assert monitored.reset().shape == (4, 18, 7, 7)


@needs_sb3
@pytest.mark.parametrize("kwargs,message", [
    (dict(sizes=[3]), "two or more"),
    (dict(sizes=[3, 3]), "two or more"),
    (dict(sizes=[3, 4], observation="global"), "local observation"),
    (dict(sizes=[3, 4, 5], n_envs=2), "cannot cover"),
    (dict(sizes=[3, 4], opponent="best-response"), "built-in"),
])
def test_mixed_sizes_refuse_what_they_cannot_play(kwargs, message):
    from atlatl_marl.envs.vector import MixedSizesVecEnv

    kwargs = {"n_envs": 4, **kwargs}
    with pytest.raises(ValueError, match=message):
        MixedSizesVecEnv(kwargs.pop("n_envs"), **kwargs)


@needs_sb3
@pytest.mark.parametrize("kwargs,message", [
    (dict(size=4, opponent="best-response"), "built-in"),
    (dict(size=4, opponent="dqn:nothing.pt"), "no such model file"),
    (dict(size=4, opponent="mcts:ms=5"), "built-in"),
    (dict(size=4, observation="nope"), "observation"),
    (dict(size=4, interface="nope"), "interface"),
])
def test_refuses_what_it_cannot_play(kwargs, message):
    with pytest.raises(ValueError, match=message):
        AtlatlVecEnv(2, **kwargs)


@needs_sb3
def test_step_before_reset_is_an_error():
    env = AtlatlVecEnv(1, size=3)
    with pytest.raises(RuntimeError):
        env.step(np.zeros(1, np.int64))


@needs_sb3
@pytest.mark.parametrize("kwargs", [dict(size=4), dict(scenario="3v3-3x3c")])
def test_batch_views_have_the_games_numba_types(samples, kwargs):
    """A game of the batch reaches the rules with the numba types of Game.static and
    GameState.dynamic, so each rule kernel is compiled once for both (scalars included)."""
    from atlatl_marl.engine import Game, generate, load_scenario
    from atlatl_marl.envs.lockstep import game_views

    if "scenario" in kwargs:
        kwargs = dict(scenario=load_scenario(os.path.join(samples, kwargs["scenario"] + ".scn")))
        game = Game(kwargs["scenario"])
    else:
        game = Game(generate(kwargs["size"], 0))
    env = AtlatlVecEnv(2, seed=0, **kwargs)
    env.reset()
    static, dynamic = game_views(1, env._batch)
    assert numba.typeof(static) == numba.typeof(game.static)
    assert numba.typeof(dynamic) == numba.typeof(game.new_initial_state().dynamic)


# --- the compiled cache --------------------------------------------------------------------

CACHE_DIR_SCRIPT = "from atlatl_marl import kernel_cache; print(kernel_cache.use_source_keyed_cache())"
IMPORT_SCRIPT = ("import os, numba, atlatl_marl.engine, atlatl_marl.envs, policies; "
                 "print(repr(numba.config.CACHE_DIR), os.environ.get('NUMBA_CACHE_DIR'))")


def _without_cache_variable(pythonpath) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(pythonpath)
    return env


@needs_numba
def test_importing_the_package_sets_no_cache_of_numbas(tmp_path):
    """A library's import changes no process-wide setting: numba's cache folder stays numba's own,
    and no folder is removed."""
    import subprocess
    import sys

    from conftest import REPO

    import shutil

    for package in ("atlatl_marl", "policies"):
        shutil.copytree(os.path.join(REPO, package), tmp_path / package,
                        ignore=shutil.ignore_patterns("__pycache__"))
    env = _without_cache_variable(tmp_path)
    stale = tmp_path / "atlatl_marl" / "__pycache__" / "numba-0000000000000000"
    stale.mkdir(parents=True)
    os.utime(stale, (0, 0))
    numba_default = subprocess.run([sys.executable, "-c", "import numba; print(repr(numba.config.CACHE_DIR))"],
                                   env=env, check=True, capture_output=True, text=True).stdout.split()[0]
    out = subprocess.run([sys.executable, "-c", IMPORT_SCRIPT], env=env, cwd=tmp_path, check=True,
                         capture_output=True, text=True).stdout.split()
    assert out == [numba_default, "None"]
    assert stale.is_dir()  # an old cache folder is the entry points' to prune


@needs_numba
def test_editing_any_kernel_file_starts_a_fresh_cache(tmp_path):
    """numba checks a cached kernel against its own file only, so the entry points' cache folder
    is keyed on every kernel source: an edit of the rules must not leave the game loop's old copy
    in use."""
    import shutil
    import subprocess
    import sys

    from conftest import REPO

    for package in ("atlatl_marl", "policies"):
        shutil.copytree(os.path.join(REPO, package), tmp_path / package,
                        ignore=shutil.ignore_patterns("__pycache__"))
    env = _without_cache_variable(tmp_path)

    def cache_dir():
        return subprocess.run([sys.executable, "-c", CACHE_DIR_SCRIPT], env=env, cwd=tmp_path, check=True,
                              capture_output=True, text=True).stdout.strip()

    before = cache_dir()
    assert before.startswith(str(tmp_path))
    assert cache_dir() == before  # stable while nothing changes
    with open(tmp_path / "atlatl_marl" / "engine" / "rules.py", "a") as f:
        f.write("\n# an edit\n")
    assert cache_dir() != before


def test_the_command_line_caches_in_the_source_keyed_folder(tmp_path):
    """``atlatl`` sets numba's own variable before the kernels are defined, so the command and
    its worker processes share the source-keyed cache."""
    import subprocess
    import sys

    from conftest import REPO

    script = ("import os, sys; from atlatl_marl.cli import main; from atlatl_marl import kernel_cache; "
              "main(['pit', '--size', '3', '--games', '1', '--no-progress']); import numba; "
              "print(numba.config.CACHE_DIR == os.environ['NUMBA_CACHE_DIR'] == kernel_cache.source_keyed_cache_dir())")
    out = subprocess.run([sys.executable, "-c", script], env=_without_cache_variable(REPO), check=True,
                         capture_output=True, text=True).stdout
    assert out.strip().endswith("True")
