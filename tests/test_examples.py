"""The examples and the README's snippet, run for real on a tiny budget (each where what it needs is
installed): each says what it did and where it wrote it."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLES = os.path.join(REPO, "examples")


def run_example(name: str, *argv: str, cwd=None) -> str:
    done = subprocess.run([sys.executable, os.path.join(EXAMPLES, name), *argv], capture_output=True, text=True,
                          timeout=600, cwd=cwd)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


@pytest.mark.slow
def test_maskable_ppo_through_a_pettingzoo_base_wrapper():
    pytest.importorskip("sb3_contrib")
    out = run_example("masked_ppo_on_the_aec_env.py", "--size", "3", "--steps", "512", "--games", "5")
    lines = out.splitlines()
    # it says what it is doing before the long part, then a line every tenth of the training
    assert lines[0] == "training MaskablePPO for 512 steps as blue against pass-agg at L = 3 (local observation)"
    progress = [line for line in lines if re.fullmatch(r"  [\d,]+ of 512 steps, \d+ s \(\d+ steps/s\)", line)]
    assert len(progress) >= 9
    assert "playing 5 evaluation games" in lines
    assert re.search(r"against pass-agg at L = 3: mean score [+-]\d+\.\d \(standard error \d+\.\d\) over 5 games",
                     lines[-1])


@pytest.mark.slow  # a whole process; test_replay.py::test_gif_example runs the example's main() in the quick subset
def test_record_gif_says_what_it_wrote(tmp_path):
    pytest.importorskip("PIL")
    gif, record = tmp_path / "game.gif", tmp_path / "game.json"
    out = run_example("record_gif.py", "--size", "3", "-o", str(gif), "--record", str(record)).splitlines()
    assert re.fullmatch(rf"wrote {re.escape(str(record))}: the game's record, \d+ decisions \(atlatl replay "
                        rf"{re.escape(str(record))} -o game.html draws it as a page\)", out[0])
    assert re.fullmatch(rf"wrote {re.escape(str(gif))}: an animated GIF of \d+ frames, pass-agg \(blue\) against "
                        r"random \(red\), final score [+-]\d+\.\d{3}", out[1])
    assert gif.stat().st_size > 0 and record.stat().st_size > 0


@pytest.mark.slow  # a whole process; the figure itself is checked in the quick subset, in-process, below
def test_draw_observations_says_what_it_wrote(tmp_path):
    pytest.importorskip("matplotlib")
    from PIL import Image

    picture = tmp_path / "obs.png"
    out = run_example("draw_observations.py", "--size", "4", "--out", str(picture))
    assert out.strip() == (f"wrote {picture}: the board (generated-L4, 4 x 4) beside its global (18 x 4 x 4) and local "
                           "(18 x 7 x 7) observations, from blue's side")
    with Image.open(picture) as image:
        assert image.mode == "RGB"  # opaque: no alpha channel to store


def test_the_observation_figure_has_its_colour_bars_and_a_key():
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    from atlatl_marl.engine.game import Game
    from conftest import load_script

    module = load_script("examples", "draw_observations")

    state = Game(module.figure5_board()).new_initial_state()
    fig = module.figure(state, state.faction_on_move)
    try:
        bars = sorted(ax.get_xlabel() for ax in fig.axes if hasattr(ax, "_colorbar"))
        assert len(bars) == 4  # the 0..1 scale and the score's, under each observation
        assert bars.count("channels 0-16") == 2 and sum("channel 17" in label for label in bars) == 2
        keys = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
        texts = [t.get_text() for t in keys[0].get_texts()]
        assert len(keys) == 1 and "the unit on move" in texts and "urban" in texts and "clear" in texts
    finally:
        plt.close(fig)


def test_the_readme_snippet_prints_what_the_readme_says(tmp_path):
    with open(os.path.join(REPO, "README.md")) as f:
        readme = f.read()
    code = re.search(r"```python\n(import atlatl_marl\n.*?)```", readme, re.S).group(1)
    claimed = re.search(r"prints the final board and `(blue's final score [+-]\d+\.\d)`", readme).group(1)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, cwd=tmp_path,
                          env={**os.environ, "PYTHONPATH": REPO})
    assert done.returncode == 0, done.stderr[-3000:]
    lines = done.stdout.strip().splitlines()
    assert lines[-1] == claimed
    assert lines[0].endswith("game over") and any(line.startswith("key: ") for line in lines)


def _number(text: str) -> float:
    return float(text.replace(",", ""))


def test_the_readme_figures_agree_with_the_cli_and_docs_speed():
    """The README's sample output starts with the CLI's own compile notice, and its Speed
    section's figures are docs/speed.md's (whole process within its rounding, in-process exact)."""
    from atlatl_marl.cli import COMPILE_TIME

    with open(os.path.join(REPO, "README.md")) as f:
        readme = f.read()
    with open(os.path.join(REPO, "docs", "speed.md")) as f:
        speed = f.read()
    assert f"atlatl pit: compiling the game's rules for this machine, once ({COMPILE_TIME})...\n" in readme
    table = {int(m.group(1)): (_number(m.group(2)), _number(m.group(3)))
             for m in re.finditer(r"^\| (\d+) \| ([\d,]+) \| [\d.,]+ \| [^|]+\| ([\d,]+) \|",
                                  speed.split("Environments", 1)[0], re.M)}  # the games table
    section = readme.split("## Speed", 1)[1]
    whole, in_process = section.split("in-process", 1)
    whole_figures = re.findall(r"([\d,]+)(?: games/s)? at L = (\d+)", whole)
    in_figures = re.findall(r"([\d,]+)(?: games/s)? at L = (\d+)", in_process.split(".", 1)[0])
    assert len(whole_figures) == 4 and len(in_figures) == 2
    for figure, level in whole_figures:
        assert abs(_number(figure) - table[int(level)][0]) <= 0.02 * table[int(level)][0], (figure, level)
    for figure, level in in_figures:
        assert _number(figure) == table[int(level)][1], (figure, level)
