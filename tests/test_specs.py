"""Canonical policy specs (one name for one policy) and a UCB constant that is never negative."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from atlatl_marl.engine.game import Game
from conftest import make_scenario
from policies import canonical_spec, make_policy
from policies.search import merit_constant

EQUIVALENT = [
    ("mcts", "mcts:rollouts=1000", "mcts:rollouts=1_000", "mcts:rollouts=\uff11\uff10\uff10\uff10",
     "mcts: rollouts=1000", "mcts:rollouts=1000,rollout=random,nodes=1000000"),
    ("flat-mc", "flat-mc:rollouts=32", "flat-mc:rollout=pass-agg,rollouts=32"),
    ("model:x.pt", "dqn:x.pt"),
]


@pytest.mark.parametrize("specs", EQUIVALENT, ids=[s[0] for s in EQUIVALENT])
def test_equivalent_specs_have_one_canonical_form(specs):
    """A league ranked mcts, mcts:rollouts=1000, mcts:rollouts=1_000, full-width digits and
    "mcts: rollouts=1000" as five policies."""
    assert {canonical_spec(s) for s in specs} == {specs[0]}


@pytest.mark.parametrize("spec", ["mcts:rollouts=300,rollout=pass-agg", "mcts:nodes=5000", "mcts:c=2.5",
                                  "flat-mc:rollouts=16", "mcts:ms=250", "pass-agg", "model:best-L5"])
def test_a_canonical_spec_is_its_own_canonical_form_and_names_the_same_policy(spec):
    canonical = canonical_spec(spec)
    assert canonical == spec and canonical_spec(canonical) == canonical


def test_the_league_refuses_two_specs_of_one_policy_and_names_each_canonically():
    from atlatl_marl.sweep.league import LeagueConfig

    with pytest.raises(ValueError, match="'mcts' and 'mcts:rollouts=1_000' are both mcts"):
        LeagueConfig(policies=("mcts", "mcts:rollouts=1_000"), out="x", size=3)
    config = LeagueConfig(policies=("mcts:rollouts=1000,c=2", "dqn:m.pt"), out="x", size=3)
    assert config.policies == ("mcts:c=2", "model:m.pt")


def test_the_search_names_its_node_budget():
    assert make_policy("mcts:nodes=5000").name.endswith(",nodes=5000")
    assert "nodes" not in make_policy("mcts").name


@settings(max_examples=40, deadline=None)
@given(loss_penalty=st.floats(-1e6, 1e6, allow_nan=False), city_score=st.floats(-1e6, 1e6, allow_nan=False),
       strength=st.floats(1, 100))
def test_the_ucb_constant_is_never_negative_or_nan(loss_penalty, city_score, strength):
    """With a positive lossPenalty the default constant was -636 and the search stopped
    exploring; where Atlatl's formula holds (penalty <= 0, cityScore >= 0) it is unchanged."""
    scenario = make_scenario([".#.", "..."], [("inf", "blue", 0, 0, strength), ("inf", "red", 2, 1)],
                             city_score=city_score, loss_penalty=loss_penalty)
    game = Game(scenario)
    c = merit_constant(game)
    assert math.isfinite(c) and c >= 0
    if loss_penalty <= 0 and city_score >= 0:
        cities = city_score * scenario.max_phases
        assert c == ((100.0 + cities) - (loss_penalty * strength - cities)) / math.sqrt(2)
