"""The compiled searches stop when asked: they hand back to Python every few milliseconds of
work (so Ctrl-C is seen), ``ms=`` is a time budget, a decision's work is bounded, and running
a search in parts decides exactly as one call did (docs/reliability.md: the Ctrl-C row and the
search rows after it)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from atlatl_marl.engine import rules
from atlatl_marl.engine.game import Game
from atlatl_marl.engine.scenario import MAX_MAP_SIDE, MAX_PHASES, Scenario, UnitSpec, generate
from policies import describe_policies, make_policy
from policies.kinds import ROLLOUT_KINDS
from policies.search import FlatMonteCarlo, UCTSearch, flat_mc_decision, new_tree, uct_iterations, uct_start
from policies.search.flat_mc import flat_mc_begin, flat_mc_choice, flat_mc_steps
from policies.search.policy import CHUNK_SECONDS, DONE, LEAF, STEPS
from policies.search.uct import uct_steps
from test_properties import mixed_scenarios, random_scenarios

ROLLOUTS = sorted(ROLLOUT_KINDS)


def largest_scenario() -> Scenario:
    """The largest scenario the loader accepts: 32 x 32 hexes, 512 units, 1,000 phases (one
    random play-out is about a second here; the default rollouts=1000 about 30 minutes)."""
    side = MAX_MAP_SIDE
    units = [UnitSpec(rules.INFANTRY, rules.BLUE, rules.FULL_STRENGTH, k, f"b{k}") for k in range(side * 8)]
    units += [UnitSpec(rules.INFANTRY, rules.RED, rules.FULL_STRENGTH, side * side - 1 - k, f"r{k}")
              for k in range(side * 8)]
    terrain = [rules.CLEAR] * (side * side)
    terrain[side * side // 2 + side // 2] = rules.URBAN
    return Scenario(side, side, tuple(terrain), tuple(units), max_phases=MAX_PHASES, name="largest")


def in_parts(advance, budgets):
    """Call ``advance(budget)`` with the budgets in turn (cycled) until it is done; each call's
    steps (``progress[STEPS]``'s growth, read by ``advance``) are checked against its budget."""
    calls = 0
    while True:
        budget = budgets[calls % len(budgets)]
        done, used = advance(budget)
        assert 0 <= used <= budget, (used, budget)
        calls += 1
        if done:
            return calls


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario=st.one_of(random_scenarios, mixed_scenarios()), rollout=st.sampled_from(ROLLOUTS),
       rollouts=st.integers(1, 30), budgets=st.lists(st.integers(1, 60), min_size=1, max_size=5),
       fast=st.booleans(), seed=st.integers(0, 2**32 - 1))
def test_uct_in_parts_grows_the_tree_and_draws_as_one_call(scenario, rollout, rollouts, budgets, fast, seed):
    """``uct_steps`` called with budgets of any sizes: no call works past its budget, and the
    tree and the generator end as one ``uct_iterations`` call leaves them (so a rollout budget
    decides as before)."""
    game = Game(scenario)
    state = game.new_initial_state()
    if state.is_terminal():
        return
    static, root = game.static, state.dynamic
    trees, generators = [], []
    for parts in (False, True):
        policy = UCTSearch(rollouts=rollouts, rollout=rollout, seed=seed)
        space = policy._workspace(state)
        moves = space.moves._replace(fast=space.moves.fast and fast)
        tree = new_tree(rollouts + 1)
        uct_start(static, root, tree, moves)
        c = policy.merit(state)
        if parts:
            progress = space.fresh_progress()

            def advance(budget):
                before = int(progress[STEPS])
                done = uct_steps(static, root, space.work, policy.rng, tree, rollouts, c, space.play_out, moves,
                                 progress, budget)
                return done, int(progress[STEPS]) - before

            in_parts(advance, budgets)
            assert progress[DONE] == rollouts and progress[LEAF] == -1
        else:
            uct_iterations(static, root, space.work, policy.rng, tree, rollouts, c, space.play_out, moves)
        trees.append(tree)
        generators.append(policy.rng.bit_generator.state)
    size = int(trees[0].size[0])
    assert size == int(trees[1].size[0])
    assert all(np.array_equal(a[:size], b[:size], equal_nan=True) for a, b in zip(trees[0][:-1], trees[1][:-1]))
    assert generators[0] == generators[1]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario=st.one_of(random_scenarios, mixed_scenarios()), rollout=st.sampled_from(ROLLOUTS),
       rollouts=st.integers(1, 6), budgets=st.lists(st.integers(1, 60), min_size=1, max_size=5),
       fast=st.booleans(), seed=st.integers(0, 2**32 - 1))
def test_flat_mc_in_parts_decides_and_draws_as_one_call(scenario, rollout, rollouts, budgets, fast, seed):
    """``flat_mc_steps`` called with budgets of any sizes: no call works past its budget, and
    the decision, every action's value and the generator are ``flat_mc_decision``'s."""
    game = Game(scenario)
    state = game.new_initial_state()
    if state.is_terminal():
        return
    static, root = game.static, state.dynamic
    policy = FlatMonteCarlo(rollouts=rollouts, rollout=rollout, seed=seed)
    space = policy._workspace(state)
    moves = space.moves._replace(fast=space.moves.fast and fast)
    rng = np.random.default_rng(seed)
    values = np.empty(game.num_actions)
    action, played = flat_mc_decision(static, root, space.work, rng, rollouts, space.play_out, space.candidates,
                                      values, moves)
    progress = space.progress
    n = flat_mc_begin(static, root, space.candidates, space.values, moves, progress)

    def advance(budget):
        before = int(progress[STEPS])
        done = flat_mc_steps(static, root, space.work, policy.rng, rollouts, space.play_out, space.candidates,
                             space.values, moves, progress, budget)
        return done, int(progress[STEPS]) - before

    if n > 1:
        in_parts(advance, budgets)
    assert flat_mc_choice(space.candidates, space.values, n) == action
    assert np.array_equal(values, space.values) and played == (n * rollouts if n > 1 else 0)
    assert rng.bit_generator.state == policy.rng.bit_generator.state


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario=st.one_of(random_scenarios, mixed_scenarios()), rollout=st.sampled_from(ROLLOUTS),
       rollouts=st.integers(1, 20), seed=st.integers(0, 2**32 - 1))
def test_a_decision_works_at_most_its_stated_bound(scenario, rollout, rollouts, seed):
    """The bound ``atlatl policies`` states: a search's steps (selections, play-outs' starts and
    their decisions) are at most ``rollouts x (1 + phases x units)`` for mcts, and that times the
    legal actions for flat-mc."""
    game = Game(scenario)
    state = game.new_initial_state()
    if state.is_terminal():
        return
    per_play_out = 1 + game.max_phases * game.num_units
    mcts = make_policy(f"mcts:rollouts={rollouts},rollout={rollout}", seed=seed)
    mcts.search(state)
    assert 0 < mcts.steps_run <= rollouts * per_play_out
    flat = make_policy(f"flat-mc:rollouts={rollouts},rollout={rollout}", seed=seed)
    flat.act(state)
    legal = int(state.legal_action_mask().sum())
    assert flat.steps_run <= legal * rollouts * per_play_out


def test_atlatl_policies_states_each_searchs_bound():
    text = describe_policies()
    assert "rollouts x (1 + phases x units)" in text and "legal actions x rollouts x (1 + phases x units)" in text
    assert "Ctrl-C" in text


@pytest.fixture(scope="module")
def largest_state():
    state = Game(largest_scenario()).new_initial_state()
    make_policy("mcts:ms=1", seed=0).search(Game(generate(4, 0)).new_initial_state())  # compiled before timing
    return state


@pytest.mark.parametrize("ms", [1, 300])
def test_ms_is_a_time_budget_on_the_largest_board(largest_state, ms):
    """``ms=1`` and ``ms=1000`` both took 15 s a search on the largest board (a first chunk of 8
    play-outs before the clock was read). Now a search ends within a chunk of its deadline; the
    bound here (the budget plus 1.5 s) is loose for a shared machine, and the work done is at
    most what the clock allowed: no play-out finishes in 1 ms on this board."""
    policy = make_policy(f"mcts:ms={ms}", seed=0)
    started = time.perf_counter()
    policy.search(largest_state)
    took = time.perf_counter() - started
    assert took < ms / 1000 + 1.5, f"ms={ms} took {took:.1f} s"
    if ms == 1:
        assert policy.rollouts_run == 0 and policy.act(largest_state) == rules.SKIP  # nothing found: a pass
    assert policy.tree.visits[0] == policy.rollouts_run  # an unfinished play-out is left out


def test_a_long_search_hands_back_to_python_every_few_milliseconds(largest_state, monkeypatch):
    """What makes Ctrl-C work: a search's compiled calls return to Python, each with a budget of
    about ``CHUNK_SECONDS`` of work, so a search of a million rollouts is many short calls. The
    calls are counted through the one loop that makes them (``SearchPolicy.run_in_chunks``), and
    the search is stopped from there after 40 calls, as a KeyboardInterrupt would stop it."""
    from policies.search import policy as policy_module

    calls = []
    original = policy_module.SearchPolicy.run_in_chunks

    def counted(space, advance, deadline=None):
        def one(budget):
            calls.append((budget, time.perf_counter()))
            if len(calls) > 40:
                raise KeyboardInterrupt
            return advance(budget)
        return original(space, one, deadline)

    monkeypatch.setattr(policy_module.SearchPolicy, "run_in_chunks", staticmethod(counted))
    for spec in ("mcts:rollouts=1000000", "flat-mc:rollouts=1000000"):
        calls.clear()
        policy = make_policy(spec, seed=0)
        with pytest.raises(KeyboardInterrupt):
            policy.act(largest_state)
        assert len(calls) == 41
        # each call's budget is the steps of about CHUNK_SECONDS at the rate measured on this board
        gaps = np.diff([t for _, t in calls[1:]])
        assert np.median(gaps) < 50 * CHUNK_SECONDS, (spec, gaps)
