"""The openspiel extra is optional: the core never imports OpenSpiel, and without it an
``openspiel:...`` spec is refused in one line (these tests need no OpenSpiel)."""

from __future__ import annotations

import os
import subprocess
import sys

from conftest import REPO

#: Python run with OpenSpiel hidden (``import pyspiel`` fails), the repository first on the path.
HIDDEN = "import sys; sys.modules['pyspiel'] = None; sys.path.insert(0, {repo!r});\n"


def _run(code: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": REPO}
    return subprocess.run([sys.executable, "-c", HIDDEN.format(repo=REPO) + code], capture_output=True, text=True,
                          env=env, timeout=300)


def test_the_core_never_imports_openspiel():
    code = ("import atlatl_marl, atlatl_marl.cli, atlatl_marl.sweep.league, atlatl_marl.envs, policies\n"
            "from policies import make_policy, describe_policies\n"
            "make_policy('pass-agg'); describe_policies()\n"
            "import sys\n"
            "assert not any(m.startswith(('pyspiel', 'open_spiel')) for m in sys.modules if sys.modules[m])\n")
    result = _run(code)
    assert result.returncode == 0, result.stderr


def test_without_openspiel_a_spec_is_refused_in_one_line():
    code = ("from policies import make_policy\n"
            "try:\n    make_policy('openspiel:mcts')\nexcept ValueError as e:\n    print(e)\n"
            "import atlatl_marl.openspiel as a\n"
            "try:\n    a.AtlatlGame\nexcept ImportError as e:\n    print(e)\n")
    result = _run(code)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert len(lines) == 2 and all("pip install -e \".[openspiel]\"" in line for line in lines)
    assert lines[0].startswith("openspiel:mcts: OpenSpiel is not installed")


def test_a_league_without_openspiel_has_its_own_ratings_only(tmp_path):
    code = ("from atlatl_marl.sweep.league import LeagueConfig, run_league\n"
            f"s = run_league(LeagueConfig(policies=('pass-agg', 'random'), out={str(tmp_path)!r}, games=4, size=3),"
            " progress=False)\n"
            "assert all('openspiel_elo' not in row for row in s['ranking'])\n")
    result = _run(code)
    assert result.returncode == 0, result.stderr
