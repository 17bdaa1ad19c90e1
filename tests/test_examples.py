"""The examples that use the env through other projects' clients, run for real on a tiny budget
(each where its client is installed)."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

EXAMPLES = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "examples")


def run_example(name: str, *argv: str) -> str:
    done = subprocess.run([sys.executable, os.path.join(EXAMPLES, name), *argv], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def test_maskable_ppo_through_a_pettingzoo_base_wrapper():
    pytest.importorskip("sb3_contrib")
    out = run_example("masked_ppo_on_the_aec_env.py", "--size", "3", "--steps", "512", "--games", "5")
    assert re.search(r"against pass-agg at L = 3: mean score [+-]\d+\.\d \(standard error \d+\.\d\) over 5 games", out)
