"""What a new user meets first: the compile notice, missing extras, a failed run and its retry,
records not overwritten silently, progress bars only on terminals, labelled standard errors."""

from __future__ import annotations

import json
import os
import sys

import pytest

from atlatl_marl.cli import main, missing_extra_message
from atlatl_marl.engine import compile as compile_module
from atlatl_marl.learn.checkpoints import RUN_FILE

TRAIN = ["train", "--preset", "lockstep", "--size", "3", "--obs", "local", "--envs", "4", "--steps", "300", "--learning-starts", "50",
         "--checkpoint-every", "0", "--eval-every", "0", "--eval-games", "0", "--no-tensorboard", "--threads", "1"]


def test_a_missing_extra_is_one_line_with_its_install_command(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "torch", None)  # `import torch` now fails as if not installed
    monkeypatch.setattr(compile_module, "cache_is_cold", lambda: False)  # no compile notice before the error
    out = str(tmp_path / "run")
    assert main(TRAIN + ["--out", out]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("atlatl train: error: this needs the 'learn' extra") and "\n" not in err
    assert "pip install 'atlatl-marl[learn]'" in err
    assert not os.path.exists(os.path.join(out, RUN_FILE))


@pytest.mark.parametrize("module,extra", [("torch", "learn"), ("sb3_contrib.ppo_mask", "learn"),
                                          ("matplotlib.pyplot", "plot"), ("ray", "ray")])
def test_each_optional_module_names_its_extra(module, extra):
    assert f"atlatl-marl[{extra}]" in missing_extra_message(ModuleNotFoundError(name=module))


def test_a_missing_module_of_no_extra_keeps_its_traceback():
    assert missing_extra_message(ModuleNotFoundError(name="atlatl_marl.nothing")) is None


@pytest.mark.slow
def test_a_run_that_fails_before_its_first_checkpoint_does_not_block_its_retry(monkeypatch, tmp_path):
    import atlatl_marl.learn.train as train_module

    real = train_module.build_model

    def broken(*args, **kwargs):
        raise RuntimeError("out of memory")

    out = str(tmp_path / "run")
    monkeypatch.setattr(train_module, "build_model", broken)
    with pytest.raises(RuntimeError):
        main(TRAIN + ["--out", out, "--no-progress"])
    assert not os.path.exists(os.path.join(out, RUN_FILE))
    monkeypatch.setattr(train_module, "build_model", real)
    assert main(TRAIN + ["--out", out, "--no-progress"]) == 0
    assert json.load(open(os.path.join(out, RUN_FILE)))["steps"] == 300


@pytest.mark.slow
def test_training_draws_no_progress_bar_into_a_log(tmp_path, capsys):
    assert main(TRAIN + ["--out", str(tmp_path / "run")]) == 0  # progress on by default
    captured = capsys.readouterr()
    assert "step/s" not in captured.err and "\r" not in captured.err  # stderr is not a terminal here


def test_the_standard_error_is_labelled(capsys):
    assert main(["pit", "--size", "3", "--games", "20", "--no-progress"]) == 0
    assert "standard error" in capsys.readouterr().out


def test_a_cold_compile_cache_is_announced_in_one_line(monkeypatch, tmp_path, capsys):
    if not compile_module.COMPILED:
        pytest.skip("kernels are not compiled here")
    monkeypatch.setattr(compile_module._numba.config, "CACHE_DIR", str(tmp_path))
    assert compile_module.cache_is_cold()
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "rules.apply_decision-1.py311.nbi").write_bytes(b"")
    assert not compile_module.cache_is_cold()
    monkeypatch.setattr(compile_module, "cache_is_cold", lambda: True)
    assert main(["pit", "--size", "3", "--games", "5", "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "compiling the game's rules for this machine, once" in err


# --- the envs as a PettingZoo or Gymnasium user meets them ------------------------------------

def test_the_envs_play_a_default_board_with_the_local_observation_the_cli_trains_on():
    import atlatl_marl
    from atlatl_marl import observations
    from atlatl_marl.envs.common import DEFAULT_SIZE
    from atlatl_marl.envs.single_agent import SingleAgentEnv
    from atlatl_marl.learn.config import TrainConfig

    env = atlatl_marl.env()  # no arguments: PettingZoo users expect a working board
    env.reset(seed=0)
    assert env.unwrapped.game_state.game.width == DEFAULT_SIZE
    assert env.unwrapped.observation_name == observations.DEFAULT_OBSERVATION == "local"
    assert env.observation_space("blue")["observation"].shape == observations.LOCAL_SHAPE
    assert SingleAgentEnv().observation_name == "local"
    assert TrainConfig(out="x", size=3).obs == observations.DEFAULT_OBSERVATION
    assert {"env", "raw_env"} <= set(dir(atlatl_marl))


@pytest.mark.parametrize("kwargs", [dict(size=5), dict(size=12, observation="global")])
def test_an_observation_space_prints_in_one_short_line(kwargs):
    import atlatl_marl

    env = atlatl_marl.env(**kwargs)
    for space in (env.observation_space("blue"), env.unwrapped.state_space):
        text = repr(space)
        assert "\n" not in text and len(text) < 200, text
    box = env.observation_space("blue")["observation"]
    assert "channel 17" in repr(box) and box.low.shape == box.shape  # the bounds are still per element
    assert box.low[17].min() < 0 and box.low[:17].min() == 0


@pytest.mark.parametrize("order", ["import atlatl_marl, gymnasium", "import gymnasium, atlatl_marl"])
def test_gymnasium_make_finds_the_single_agent_env_whichever_is_imported_first(order):
    import subprocess

    code = (f"{order}\n"
            "from gymnasium.utils.env_checker import check_env\n"
            "env = gymnasium.make(atlatl_marl.GYMNASIUM_ID, size=3, opponent='random')\n"
            "obs, info = env.reset(seed=0)\n"
            "obs, reward, terminated, truncated, info = env.step(0)\n"
            "check_env(env.unwrapped, skip_render_check=True)\n"
            "print(env.unwrapped.spec.id, obs.shape, gymnasium.make(atlatl_marl.GYMNASIUM_ID).unwrapped.size)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["atlatl_marl/Atlatl-v0", "(18,", "7,", "7)", "5"]


def test_importing_the_package_does_not_import_gymnasium():
    import subprocess

    done = subprocess.run([sys.executable, "-c", "import sys, atlatl_marl; print('gymnasium' in sys.modules)"],
                          capture_output=True, text=True, timeout=60)
    assert done.stdout.strip() == "False", done.stderr


# --- a trained model played outside what it was trained for -------------------------------------

MODELS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "docs", "models")


@pytest.mark.parametrize("blue,red,size,note", [
    ("pass-agg", "model:LOCAL", 5, "was trained as blue on L = 3 and plays red on L = 5 here"),
    ("pass-agg", "model:LOCAL", 3, "was trained as blue on L = 3 and plays red on L = 3 here"),
    ("model:LOCAL", "pass-agg", 4, "was trained as blue on L = 3 and plays blue on L = 4 here"),
    ("model:LOCAL", "pass-agg", 3, None),
])
def test_a_model_played_outside_its_side_or_sizes_says_so_in_one_line(monkeypatch, capsys, blue, red, size, note):
    pytest.importorskip("torch")
    import atlatl_marl.learn.model_policy as model_policy

    monkeypatch.setattr(model_policy, "_NOTED", set())
    local = os.path.join(MODELS, "dqn-local-small-L3.pt")
    args = ["pit", "--blue", blue.replace("LOCAL", local), "--red", red.replace("LOCAL", local),
            "--size", str(size), "--games", "4", "--no-progress"]
    assert main(args) == 0
    err = capsys.readouterr().err
    if note is None:
        assert err == ""
    else:
        assert err == (f"note: dqn-local-small-L3.pt {note}: its local observation fits, but how well it plays "
                       "there is untested\n")


def test_a_model_whose_observation_cannot_fit_the_board_is_refused_without_a_note(monkeypatch, capsys):
    pytest.importorskip("torch")
    import atlatl_marl.learn.model_policy as model_policy

    monkeypatch.setattr(model_policy, "_NOTED", set())
    model = "model:" + os.path.join(MODELS, "dqn-global-small-L3.pt")
    assert main(["pit", "--blue", model, "--size", "5", "--games", "2", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("atlatl pit: error: dqn-global-small-L3.pt: the model takes global observations of "
                          "18 x 3 x 3") and err.count("\n") == 1 and "note:" not in err


def test_the_note_reads_the_run_folders_description(tmp_path):
    pytest.importorskip("torch")
    import shutil

    from atlatl_marl.learn.model_policy import trained_for

    shutil.copy(os.path.join(MODELS, "dqn-local-small-L3.pt"), tmp_path / "model.pt")
    assert trained_for(tmp_path / "model.pt") is None  # no description: no note, play goes on
    (tmp_path / "model.json").write_text(json.dumps({"learner": "red", "size": None, "mixed_sizes": [3, 4],
                                                     "scenario": None}))
    assert trained_for(tmp_path / "model.pt") == {"learner": "red", "sizes": [3, 4], "scenario": None}
    (tmp_path / "model.json").write_text("{not json")
    assert trained_for(tmp_path / "model.pt") is None
