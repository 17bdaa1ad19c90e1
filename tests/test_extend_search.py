"""The search's evaluator seam: an evaluator written outside the library plugs into the tree, the
worked example of docs/architecture.md runs as written, and the Python driver grows the tree the
compiled driver grows."""

from __future__ import annotations

import os
import re

import numpy as np
import pytest

from atlatl_marl.engine.game import Game
from atlatl_marl.engine.scenario import generate
from conftest import REPO, make_scenario
from policies import make_policy
from policies.search import (PlayOutEvaluator, TreeSearch, UCTSearch, new_tree, register_evaluator,
                             search_in_lockstep, uct_iterations, uct_start)
from test_search import one_shot_scenario, play_checked

ARCHITECTURE = os.path.join(REPO, "docs", "architecture.md")


def worked_example() -> str:
    """The Python block under "Where a new search evaluator goes" in docs/architecture.md."""
    text = open(ARCHITECTURE, encoding="utf-8").read()
    section = text.split("## Where a new search evaluator goes", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


@pytest.fixture(scope="module")
def example():
    names: dict = {}
    exec(compile(worked_example(), "docs/architecture.md", "exec"), names)
    return names


def test_the_worked_example_searches_with_its_evaluator_and_plays_legal_games(example):
    policy = example["policy"]
    assert isinstance(policy, UCTSearch) and policy.name.endswith("evaluator=score-so-far")
    state = Game(generate(4, 3)).new_initial_state()
    policy.reset(np.random.default_rng(0))
    line = policy.search(state)
    assert line and policy.tree.visits[0] == 200 == policy.rollouts_run
    # every child of an expanded node came with the evaluator's prior, which sums to one
    tree, size = policy.tree, int(policy.tree.size[0])
    assert np.all(np.isfinite(tree.prior[1:size]))
    assert tree.prior[1:size][tree.parent[1:size] == 0].sum() == pytest.approx(1.0)
    opponent = make_policy("pass-agg", seed=1)
    play_checked(Game(generate(3, 5)).new_initial_state(), (policy, opponent))


def test_a_value_only_evaluator_keeps_atlatls_expansion(example):
    """Without priors the tree is Atlatl's (one untried action a visit, UCB); the evaluator only
    scores the leaves. Both evaluators take the shot that scores."""
    class ValueOnly(example["ScoreSoFar"]):
        gives_priors = False

    register_evaluator("value-only", ValueOnly)
    for name in ("score-so-far", "value-only"):
        state = Game(one_shot_scenario()).new_initial_state()
        policy = make_policy(f"mcts:rollouts=30,evaluator={name}", seed=3)
        fire = state.action_towards(0, int(state.unit_hex[1]))
        assert policy.act(state) == fire
    assert np.all(np.isnan(policy.tree.prior[:int(policy.tree.size[0])]))


def test_an_unknown_evaluator_is_refused_in_one_line():
    with pytest.raises(ValueError, match="unknown evaluator 'nope'"):
        make_policy("mcts:evaluator=nope")


def test_an_evaluator_search_does_not_claim_the_compiled_loops():
    from policies import lockstep_opponent

    assert lockstep_opponent("mcts:rollouts=5") and lockstep_opponent("flat-mc:rollouts=1")
    assert not lockstep_opponent("mcts:rollouts=5,evaluator=score-so-far")
    assert not lockstep_opponent("mcts:ms=5")


@pytest.mark.parametrize("rollout", ["random", "pass-agg"])
@pytest.mark.parametrize("scenario", [generate(3, 7), generate(5, 2),
                                      make_scenario(["....", "...."], [("inf", "blue", 0, 0), ("mech", "blue", 1, 1),
                                                                       ("inf", "red", 3, 0)], max_phases=6)],
                         ids=["L3", "L5", "19-actions"])
def test_the_python_driver_grows_the_compiled_drivers_tree(scenario, rollout):
    """The compiled play-out behind the Python protocol, driven a leaf a round: the very tree
    the compiled loop grows, and the generator left in the same place."""
    game = Game(scenario)
    state = game.new_initial_state()
    compiled = UCTSearch(rollouts=150, rollout=rollout, seed=4)
    space = compiled._workspace(state)
    tree = new_tree(151)
    uct_start(game.static, state.dynamic, tree, space.moves)
    uct_iterations(game.static, state.dynamic, space.work, compiled.rng, tree, 150, compiled.merit(state),
                   space.play_out, space.moves)
    python = UCTSearch(rollouts=150, rollout=rollout, seed=4)
    lockstep = [TreeSearch(state, new_tree(151), python.rng, python.merit(state))]
    assert search_in_lockstep(lockstep, PlayOutEvaluator(compiled.rollout), 150) == 150
    size = int(tree.size[0])
    assert size == int(lockstep[0].tree.size[0])
    assert all(np.array_equal(a[:size], b[:size], equal_nan=True) for a, b in zip(tree[:-1], lockstep[0].tree[:-1]))
    assert python.rng.bit_generator.state == compiled.rng.bit_generator.state


def test_many_trees_share_one_evaluator_call_a_round():
    """The lockstep driver asks the evaluator once a round about every tree's leaf (terminals
    are scored by the game itself): what a batched network pass needs."""
    calls = []

    class Counting:
        gives_priors = True

        def evaluate(self, leaves):
            calls.append(len(leaves))
            return np.zeros(len(leaves)), [np.ones(len(leaf.codes)) / len(leaf.codes) for leaf in leaves]

    roots = [Game(generate(size, seed)).new_initial_state() for size, seed in ((3, 1), (4, 2), (5, 3))]
    searches = [TreeSearch(root, new_tree(41 * 40), np.random.default_rng(i), 50.0) for i, root in enumerate(roots)]
    assert search_in_lockstep(searches, Counting(), 40) == 120
    assert len(calls) == 40 and calls[0] == 3 and all(n <= 3 for n in calls)
    assert all(s.tree.visits[0] == 40 for s in searches)
