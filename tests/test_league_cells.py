"""League cells read as strictly as run files: a damaged, inflated, foreign or mismatched cell is
one line naming it, before any game is played, and ``--force`` plays it again."""

from __future__ import annotations

import errno
import io
import json
import os
import shutil

import numpy as np
import pytest

from atlatl_marl.errors import UsageError
from atlatl_marl.sweep.league import CELLS_DIR, LeagueConfig, cell_file, expected_meta, read_cell, run_league
from conftest import sample_dir

GAMES = 20


def _league(out, **kw) -> LeagueConfig:
    return LeagueConfig(policies=("pass-agg", "random"), out=str(out), games=GAMES, seed=1, **{"size": 3, **kw})


def _cell(config) -> str:
    return os.path.join(config.out, CELLS_DIR, cell_file("pass-agg", "random"))


def _write(path, scores, meta) -> None:
    buffer = io.BytesIO()
    np.savez_compressed(buffer, scores=scores, meta=np.array(meta if isinstance(meta, str) else json.dumps(meta)))
    with open(path, "wb") as f:
        f.write(buffer.getvalue())


def _meta(config):
    return expected_meta(config, "pass-agg", "random")


DAMAGE = {
    "meta not an object": lambda c: _write(_cell(c), np.zeros(GAMES), json.dumps([1, 2])),
    "meta not JSON": lambda c: _write(_cell(c), np.zeros(GAMES), "{games: 20"),
    "an empty file": lambda c: open(_cell(c), "wb").close(),
    "a truncated file": lambda c: open(_cell(c), "r+b").truncate(os.path.getsize(_cell(c)) // 2),
    "a NaN score": lambda c: _write(_cell(c), np.r_[np.zeros(GAMES - 1), np.nan], _meta(c)),
    "no scores": lambda c: _write(_cell(c), np.zeros(0), _meta(c)),
    "one game of +1e6 where the meta says 20": lambda c: _write(_cell(c), np.array([1e6]), _meta(c)),
    "a 2-D array": lambda c: _write(_cell(c), np.zeros((GAMES, 2)), _meta(c)),
    "scores that inflate far past 20 games": lambda c: _write(_cell(c), np.zeros(400_000), _meta(c)),
    "a FIFO named like the cell": lambda c: (os.remove(_cell(c)), os.mkfifo(_cell(c))),
    "a folder named like the cell": lambda c: (os.remove(_cell(c)), os.mkdir(_cell(c))),
}


@pytest.mark.parametrize("damage", list(DAMAGE), ids=list(DAMAGE))
def test_a_damaged_cell_is_one_line_and_force_plays_it_again(tmp_path, damage, monkeypatch):
    config = _league(tmp_path / "league")
    run_league(config, progress=False)
    good, _ = read_cell(_cell(config), GAMES)
    DAMAGE[damage](config)
    played = []
    import atlatl_marl.sweep.league as league_module

    real = league_module._play_cells
    monkeypatch.setattr(league_module, "_play_cells", lambda c, todo, p: played.append(list(todo)) or real(c, todo, p))
    with pytest.raises(UsageError) as caught:
        run_league(config, progress=False)
    line = str(caught.value)
    assert "pass-agg vs random" in line and "damaged" in line and "--force" in line and "\n" not in line
    assert played == []  # refused before any game
    if damage == "a folder named like the cell":
        with pytest.raises(UsageError, match="cannot replace the cell"):
            run_league(config, force=True, progress=False)
        shutil.rmtree(_cell(config))
    run_league(config, force=True, progress=False)
    again, _ = read_cell(_cell(config), GAMES)
    assert np.array_equal(again, good)


def test_cells_of_another_scenario_with_the_same_file_name_are_not_reused(tmp_path):
    """A league on b/map.scn in the folder of one on a/map.scn printed a's result as b's."""
    for folder, sample in (("a", "3v3-3x3c.scn"), ("b", "atomic-city.scn")):
        os.makedirs(tmp_path / folder)
        shutil.copy(os.path.join(sample_dir(), sample), tmp_path / folder / "map.scn")
    out = tmp_path / "league"
    run_league(_league(out, size=None, scenario=str(tmp_path / "a" / "map.scn")), progress=False)
    with pytest.raises(UsageError, match="scenario_sha256"):
        run_league(_league(out, size=None, scenario=str(tmp_path / "b" / "map.scn")), progress=False)


def test_a_read_only_or_full_league_folder_is_one_line(tmp_path, monkeypatch):
    config = _league(tmp_path / "league")
    import atlatl_marl.files as files

    real_open = open

    def refusing(path, *args, **kwargs):
        if str(path).endswith(".league.lock"):
            raise OSError(errno.EROFS, "Read-only file system")
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr("builtins.open", refusing)
    with pytest.raises(UsageError, match="Read-only file system"):
        run_league(config, progress=False)
    monkeypatch.setattr("builtins.open", real_open)

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(files, "atomic_write", full)
    import atlatl_marl.sweep.league as league_module

    monkeypatch.setattr(league_module, "atomic_write", full)
    with pytest.raises(UsageError, match="cannot write the league's cells in .*No space left"):
        run_league(config, progress=False)
