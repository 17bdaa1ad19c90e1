"""Hostile and careless input, second round: run folders shared by two commands, run files that
are not files, model files that inflate or overflow, bounds checked before allocation, actions
that are not integers, and the smaller defects (newlines in paths, planted symlinks, a full disk,
the env before reset, a cache that only grew).

Each case was a hang, a traceback, memory exhausted or a wrong result before its check.
"""

from __future__ import annotations

import errno
import json
import os
import resource
import stat
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from atlatl_marl.cli import main
from atlatl_marl.engine.game import Game
from atlatl_marl.engine.scenario import generate
from atlatl_marl.errors import AtlatlError, UsageError
from atlatl_marl.learn.checkpoints import CHECKPOINT_DIR, LATEST_FILE, RUN_FILE, RUN_LOCK_FILE
from test_hostile_input import RESUMABLE, TINY_CONFIG, one_line, save_tiny


def run_cli(args: list[str], timeout: float = 120, memory_gb: float = 4) -> subprocess.CompletedProcess:
    """``atlatl ARGS`` in a child bounded in time and memory (a hang or a runaway read fails the
    test instead of the machine)."""
    limit = int(memory_gb * 2**30)

    def bound():
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    try:
        return subprocess.run([sys.executable, "-m", "atlatl_marl", *args], capture_output=True, text=True,
                              timeout=timeout, preexec_fn=bound)
    except subprocess.TimeoutExpired:
        pytest.fail(f"atlatl {' '.join(args)[:80]} did not finish within {timeout} s")


def error_line(done: subprocess.CompletedProcess) -> str:
    lines = done.stderr.strip().splitlines()
    errors = [line for line in lines if ": error: " in line]
    assert done.returncode == 2 and len(errors) == 1 and errors[0] == lines[-1], done.stderr[-2000:]
    return errors[0]


# --- 9. one command at a time in a run folder ------------------------------------------------------

@pytest.fixture
def held_run(tmp_path):
    """A run folder whose lock another process holds (as a running ``atlatl train`` does)."""
    out = tmp_path / "run"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", (
        "import fcntl, sys, time; f = open(sys.argv[1], 'a'); fcntl.flock(f, fcntl.LOCK_EX); "
        "print('held', flush=True); time.sleep(600)"), str(out / RUN_LOCK_FILE)], stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    yield str(out)
    holder.kill()
    holder.wait()


# A whole process each; a fresh train's check is also test_a_fresh_run_checks_for_a_run_under_its_lock
# (in-process), so the quick subset runs only the --resume case here.
@pytest.mark.parametrize("resume", [pytest.param(False, marks=pytest.mark.slow), True], ids=["train", "train --resume"])
def test_a_second_train_on_one_folder_is_refused(held_run, resume):
    """Two trains on one --out both passed the check; one died, run.json said seed 1 and the model
    seed 2's; two --resume both exited 0, overwriting each other."""
    from atlatl_marl.learn.checkpoints import write_run_config
    from atlatl_marl.learn.config import TrainConfig

    run_file = os.path.join(held_run, RUN_FILE)
    if resume:
        write_run_config(TrainConfig(preset="lockstep", out=held_run, size=3, obs="local", n_envs=4, steps=400))
    before = open(run_file).read() if resume else None
    args = ["train", "--resume", "--out", held_run, "--threads", "1", "--no-progress"] if resume else \
        RESUMABLE + ["--out", held_run]
    assert "another atlatl train is running in" in error_line(run_cli(args))
    assert (open(run_file).read() == before) if resume else not os.path.exists(run_file)


def test_a_fresh_run_checks_for_a_run_under_its_lock(tmp_path):
    """The command line's check came before anything was held: train() itself now checks again."""
    from atlatl_marl.learn.checkpoints import write_run_config
    from atlatl_marl.learn.config import TrainConfig
    from atlatl_marl.learn.train import train

    config = TrainConfig(preset="lockstep", out=str(tmp_path / "run"), size=3, obs="local", n_envs=4, steps=400, seed=1)
    os.makedirs(config.out)
    write_run_config(config)
    before = open(os.path.join(config.out, RUN_FILE)).read()
    with pytest.raises(UsageError, match="already holds a run"):
        train(TrainConfig(preset="lockstep", out=config.out, size=3, obs="local", n_envs=4, steps=400, seed=2))
    assert open(os.path.join(config.out, RUN_FILE)).read() == before


def test_a_run_refused_before_it_began_leaves_no_folder(tmp_path):
    from atlatl_marl.learn.config import TrainConfig
    from atlatl_marl.learn.train import train

    out = tmp_path / "never"
    with pytest.raises(AtlatlError):
        train(TrainConfig(preset="lockstep", out=str(out), size=3, obs="local", n_envs=4, steps=400, opponent="alien"))
    assert not out.exists()


# --- 10. run files are read as the loaders read theirs ---------------------------------------------

def _special(path: str, kind: str) -> None:
    if os.path.exists(path):
        os.remove(path)
    if kind == "fifo":
        os.mkfifo(path)
    else:
        os.symlink("/dev/zero", path)


# Each case is a whole process: the quick subset keeps one a file and one a kind (a FIFO for
# run.json, /dev/zero for the checkpoint pointer), the slow runs the other two.
@pytest.mark.parametrize("which,kind", [
    (RUN_FILE, "fifo"),
    pytest.param(RUN_FILE, "/dev/zero", marks=pytest.mark.slow),
    pytest.param(os.path.join(CHECKPOINT_DIR, LATEST_FILE), "fifo", marks=pytest.mark.slow),
    (os.path.join(CHECKPOINT_DIR, LATEST_FILE), "/dev/zero"),
], ids=["run.json-fifo", "run.json-/dev/zero", "checkpoints/latest.json-fifo", "checkpoints/latest.json-/dev/zero"])
def test_run_files_that_are_not_regular_files_are_one_line(tmp_path, which, kind):
    """--resume blocked for ever on a FIFO, and read /dev/zero until memory ran out."""
    from atlatl_marl.learn.checkpoints import write_run_config
    from atlatl_marl.learn.config import TrainConfig

    out = str(tmp_path / "run")
    os.makedirs(os.path.join(out, CHECKPOINT_DIR))
    write_run_config(TrainConfig(preset="lockstep", out=out, size=3, obs="local", n_envs=4, steps=400))
    _special(os.path.join(out, which), kind)
    line = error_line(run_cli(["train", "--resume", "--out", out, "--threads", "1", "--no-progress"],
                              timeout=60, memory_gb=3))
    assert "not a regular file" in line


# --- 11, 12. model files: inflation before loading, finite Q-values after ---------------------------

@pytest.fixture
def tiny_file(tmp_path):
    import torch

    from atlatl_marl.learn.model_file import build_network

    torch.manual_seed(0)
    return save_tiny(tmp_path / "tiny.pt", build_network(TINY_CONFIG).state_dict())


def _bomb(source: str, target: str, inflated: int) -> str:
    """``source`` with its first weight record replaced by ``inflated`` zero bytes, deflated."""
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w") as zout:
        names = zin.namelist()
        victim = next(n for n in names if "/data/" in n)
        for name in names:
            if name != victim:
                zout.writestr(zin.getinfo(name), zin.read(name))
                continue
            info = zipfile.ZipInfo(name)
            info.compress_type, info._compresslevel = zipfile.ZIP_DEFLATED, 1
            with zout.open(info, "w", force_zip64=True) as f:
                zeros = bytes(1 << 22)
                for _ in range(inflated // len(zeros)):
                    f.write(zeros)
    return target


@pytest.mark.parametrize("inflated,expected", [
    (600 * 2**20, "inflate to more than the"),  # more than any model file holds
    (64 * 2**20, "a zip bomb"),  # within the cap, but inflating far more than torch's stored members
], ids=["600 MiB in all", "a 1000:1 member"])
def test_a_zip_bomb_model_file_is_refused_before_inflating(tmp_path, tiny_file, monkeypatch, inflated, expected):
    """An 8.8 MiB model.pt whose first weight inflated to 8 GiB took 52 s and 8.7 GB."""
    import torch

    from atlatl_marl.learn.model_file import ModelError, load_model

    bomb = _bomb(tiny_file, str(tmp_path / "bomb.pt"), inflated)
    assert os.path.getsize(bomb) < inflated / 50
    loaded = []
    real_load = torch.load
    monkeypatch.setattr(torch, "load", lambda *a, **k: loaded.append(1) or real_load(*a, **k))
    with pytest.raises(ModelError) as info:
        load_model(bomb)
    assert expected in one_line(info.value) and not loaded  # refused before torch inflated anything


def _overflowing(path, tmp_path) -> str:
    import torch

    from atlatl_marl.learn.model_file import build_network

    torch.manual_seed(0)
    weights = {k: v * 1e37 if v.is_floating_point() else v for k, v in build_network(TINY_CONFIG).state_dict().items()}
    assert all(bool(torch.isfinite(v).all()) for v in weights.values())
    return save_tiny(tmp_path / path, weights)


def test_finite_weights_that_overflow_are_refused_when_loaded(tmp_path):
    """All weights x1e37: NaN Q-values, argmax picked skip, pit exited 0 with a normal score."""
    from atlatl_marl.learn.model_file import ModelError, load_model

    with pytest.raises(ModelError) as info:
        load_model(_overflowing("huge.pt", tmp_path))
    assert "non-finite Q-values" in one_line(info.value)


def test_pit_with_an_overflowing_model_is_one_line(tmp_path, capsys):
    path = _overflowing("huge.pt", tmp_path)
    assert main(["pit", "--blue", "model:" + path, "--size", "3", "--games", "2"]) == 2
    assert "non-finite Q-values" in capsys.readouterr().err


# --- 13. bounds before allocation, actions as integers ----------------------------------------------

def test_size_ranges_are_bounded_before_they_are_built():
    """--levels 3-100000000 and --mixed-sizes 3-N built the range first: 24 s, 5.2 GB, MemoryError."""
    from atlatl_marl.learn.config import parse_sizes

    for text in ("3-100000000", "3.." + "9" * 18, "1-5", "5-3"):
        with pytest.raises(ValueError, match="board sizes are sides L from 3 to"):
            parse_sizes(text)
    assert parse_sizes("3-5") == (3, 4, 5)


@pytest.mark.slow  # whole processes (with a memory limit); the parser itself is checked just above
@pytest.mark.parametrize("args", [["sweep", "--levels", "3-100000000", "--out", "unused"],
                                  ["train", "--mixed-sizes", "3-100000000", "--out", "unused"]],
                         ids=["sweep --levels", "train --mixed-sizes"])
def test_cli_size_ranges_are_one_line(args):
    assert "board sizes are sides L from 3 to" in error_line(run_cli(args, timeout=60, memory_gb=3))


@pytest.mark.parametrize("n_envs,error", [(10**9, ValueError), (0, ValueError), (1.5, TypeError), ("4", TypeError),
                                          (True, TypeError)])
def test_the_vector_env_checks_its_game_count_first(n_envs, error):
    """AtlatlVecEnv(10**9) was killed at 23 GB, and n_envs=1.5 silently became 1."""
    from atlatl_marl.envs.vector import AtlatlVecEnv, MixedSizesVecEnv

    with pytest.raises(error, match="n_envs"):
        AtlatlVecEnv(n_envs, size=3)
    with pytest.raises(error, match="n_envs"):
        MixedSizesVecEnv(n_envs, [3, 4])


@pytest.mark.parametrize("action,error", [(3.9, TypeError), ("3", TypeError), (1.0, TypeError), (True, TypeError),
                                          (None, TypeError), (np.float64(2), TypeError), (2**64, ValueError),
                                          (-1, ValueError), (7, ValueError)])
def test_apply_action_takes_integer_actions_only(action, error):
    """GameState.apply_action took 3.9 and '3' as 3; 2**64 was a numba OverflowError."""
    state = Game(generate(3, 0)).new_initial_state()
    before = [a.copy() for a in state.dynamic]
    with pytest.raises(error):
        state.apply_action(action)
    assert all(np.array_equal(a, b) for a, b in zip(before, state.dynamic))
    state.apply_action(np.int64(0))  # numpy integers still play
    state.apply_action(np.array([0]))


def test_play_refuses_a_policy_that_returns_floats():
    """A float-returning policy ran through pit()'s games silently."""
    from atlatl_marl.play.games import play_game
    from policies import make_policy

    class FloatPolicy:
        name = "float"

        def reset(self, seed=None):
            pass

        def act(self, state):
            return float(state.legal_actions()[-1]) + 0.5

    with pytest.raises(TypeError, match="an action must be an integer"):
        play_game(Game(generate(3, 0)).new_initial_state(), FloatPolicy(), make_policy("random"))


# --- 15. the smaller defects -------------------------------------------------------------------------

def test_a_full_disk_during_training_is_one_line(tmp_path, monkeypatch):
    """A full disk during train was a traceback (the last checkpoint stayed intact)."""
    from atlatl_marl.learn import checkpoints
    from atlatl_marl.learn.config import TrainConfig
    from atlatl_marl.learn.train import train

    def full(path, write):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), path)

    monkeypatch.setattr(checkpoints, "atomic_write", full)
    # the first checkpoint, at step 60 (a few updates in), is the write that fails
    config = TrainConfig(preset="lockstep", out=str(tmp_path / "run"), size=3, obs="local", n_envs=4, steps=400, learning_starts=50,
                         checkpoint_every=60, eval_every=0, eval_games=0, tensorboard=False, progress=False, threads=1)
    with pytest.raises(UsageError) as info:
        train(config)
    assert "No space left on device" in one_line(info.value) and "--resume" in str(info.value)


@pytest.mark.parametrize("args,expected", [
    (["train", "--resume", "--out", "no\nrun"], "no\\nrun holds no run.json"),
    (["pit", "--blue", "x" * 2**20, "--size", "3", "--games", "1"], "..."),
], ids=["a path with a newline", "a 1 MB policy name"])
def test_error_lines_stay_one_short_line(capsys, args, expected):
    """A newline in a path split the one-line error, and a 1 MB policy name was echoed in full."""
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err and len(err) <= 1100, err[:300]


def test_writing_over_a_planted_symlink_copies_no_setuid_mode(tmp_path):
    from atlatl_marl.files import atomic_write_text

    target = tmp_path / "target"
    target.write_text("secret")
    os.chmod(target, 0o6755)
    link = tmp_path / "out.json"
    os.symlink(target, link)
    atomic_write_text(link, "{}")
    assert not link.is_symlink() and target.read_text() == "secret"
    assert not os.stat(link).st_mode & (stat.S_ISUID | stat.S_ISGID)
    regular = tmp_path / "regular"
    regular.write_text("x")
    os.chmod(regular, 0o4640)
    atomic_write_text(regular, "y")
    assert stat.S_IMODE(os.stat(regular).st_mode) == 0o640  # its permissions, not its setuid bit


def test_a_new_files_mode_leaves_the_umask_alone(tmp_path, monkeypatch):
    """_new_file_mode set the umask to 0 and back: a thread writing meanwhile made a 0o666 file."""
    from atlatl_marl import files

    calls = []
    monkeypatch.setattr(os, "umask", lambda mask: calls.append(mask) or 0o022)
    files.atomic_write_text(tmp_path / "new.json", "{}")
    assert calls == []


def test_the_aec_env_before_reset_and_a_foreign_agent_are_one_line():
    """raw_env before reset() gave AttributeError, and observe('green') gave 'tuple.index(x)'."""
    from atlatl_marl.envs.aec import raw_env

    env = raw_env(size=3)
    for call in (lambda: env.observe("blue"), lambda: env.step(0), lambda: env.state()):
        with pytest.raises(RuntimeError, match="call reset"):
            call()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="no agent 'green': the agents are blue and red"):
        env.observe("green")


def test_the_fixed_game_cache_is_bounded():
    """ScenarioSource's fixed-game cache grew about 130 KB a file and was never cleared."""
    import dataclasses

    from atlatl_marl.engine import source as source_module
    from atlatl_marl.engine.source import ScenarioSource

    base = generate(3, 0)
    for k in range(3 * source_module.GAME_CACHE_SIZE):
        ScenarioSource(scenario=dataclasses.replace(base, name=f"s{k}")).game_for(None)
    assert len(source_module._GAME_CACHE) <= source_module.GAME_CACHE_SIZE
    scenario = dataclasses.replace(base, name="kept")
    source = ScenarioSource(scenario=scenario)
    assert source.game_for(None) is source.game_for(None)  # still a cache


# --- 14. a replay page grows with the changes, not with steps x board --------------------------------

def crowded_record() -> dict:
    """A random game on a 16 x 16 board of 96 units a side (within every bound)."""
    from atlatl_marl.replay.record import dumps_record
    from atlatl_marl.replay.recording import record_game
    from conftest import make_scenario
    from policies import make_policy

    units = [("inf", faction, col, row) for faction, rows in (("blue", range(0, 6)), ("red", range(10, 16)))
             for row in rows for col in range(16)]
    scenario = make_scenario(["." * 16] * 16, units, max_phases=6)
    return json.loads(dumps_record(record_game(scenario, make_policy("random"), make_policy("random"), 0, 1)))


def test_a_replay_page_grows_with_the_changes():
    """Reported: 32 x 32, 512 units, 1000 phases gave a 456 MB page in 94 s and 5.7 GB, a whole frame a step."""
    from atlatl_marl.replay import viewer
    from atlatl_marl.replay.record import replay_states

    record = crowded_record()
    page = viewer.replay_html(record)
    data = viewer.viewer_data(record)
    whole = [viewer.frame(state, event, step) for step, (state, event) in enumerate(replay_states(record))]
    assert len(whole) > 500
    assert list(viewer.full_frames(data)) == whole  # the changes give back every frame exactly
    whole_bytes = sum(len(json.dumps(f)) for f in whole)
    assert len(page) < whole_bytes / 5, (len(page), whole_bytes)


def test_the_replay_page_shows_every_step_from_its_changes(browser, tmp_path):
    """The page rebuilds each step's frame from the changes, in any order of visits."""
    from atlatl_marl.replay import viewer

    record = crowded_record()
    data = viewer.viewer_data(record)
    whole = list(viewer.full_frames(data))
    page = tmp_path / "game.html"
    viewer.write_html(record, page)
    browser.open(page.as_uri())
    order = [len(whole) - 1, 0, data["keyframe_every"] + 3, 5, *np.random.default_rng(0).integers(0, len(whole), 40)]
    for step in order:
        assert browser.js(f"window.atlatlFrameAt({int(step)})") == whole[int(step)], step


def test_pit_refuses_a_seed_its_records_could_not_hold(tmp_path, capsys):
    """pit --seed with more than 100 digits wrote records that replay refused."""
    with pytest.raises(SystemExit) as info:  # argparse's refusal of an option's value
        main(["pit", "--size", "3", "--games", "1", "--seed", "1" * 101, "--record", str(tmp_path / "r")])
    assert info.value.code == 2 and "--seed" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
    from atlatl_marl.cli.pit import MAX_SEED

    assert main(["pit", "--size", "3", "--games", "1", "--seed", str(MAX_SEED), "--record", str(tmp_path / "ok")]) == 0
    from atlatl_marl.replay.record import load_record, replay_record

    replay_record(load_record(str(tmp_path / "ok" / "game-000000.json")))


def test_pit_record_on_a_small_disk_stops_before_playing(tmp_path, capsys, monkeypatch):
    """pit --record on a small disk played every game before it found it could not write."""
    from collections import namedtuple

    from atlatl_marl.play import batched

    played = []
    real = getattr(batched, "pit_specs", None)
    monkeypatch.setattr(batched, "pit_specs", lambda *a, **k: played.append(1) or real(*a, **k), raising=False)
    small = namedtuple("statvfs", "f_bavail f_frsize")(10, 4096)  # 40 kB free
    monkeypatch.setattr(os, "statvfs", lambda path: small)
    assert main(["pit", "--size", "3", "--games", "1000", "--record", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "cannot record games in" in err and "MB are free" in err and err.count("\n") == 1
    assert not played


@pytest.fixture
def small_disk(tmp_path):
    """A real file system of 256 KiB (tmpfs, mounted for the test; root only), so that a write
    fails as it does on a full disk, inside torch's own zip writer too."""
    mount = tmp_path / "small-disk"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mount)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {done.stderr.decode(errors='replace').strip()[:200]}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], capture_output=True)


def test_a_disk_that_fills_during_the_teacher_checkpoint_is_one_line(small_disk):
    """The default preset saves through the teacher's checkpoint, where torch's zip writer turned
    the full disk into ``RuntimeError: [enforce fail at inline_container.cc:672] unexpected pos``
    and the run ended in a traceback."""
    from atlatl_marl.learn.config import TrainConfig
    from atlatl_marl.learn.train import train

    config = TrainConfig(out=str(small_disk / "run"), size=3, teacher="flat-mc:rollouts=2", teacher_labels=120,
                         teacher_rounds=2, teacher_updates=5, teacher_workers=0, eval_games=0, progress=False,
                         tensorboard=False, threads=1)
    assert config.preset == "search"  # the default preset
    with pytest.raises(UsageError) as info:
        train(config)
    assert "No space left on device" in one_line(info.value) and "--resume" in str(info.value)
