"""The network-guided search (``az``): legal on every board, the same decisions batched as alone,
its tree's statistics, its spec, and a policy-value network's file."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from atlatl_marl.engine.game import Game
from atlatl_marl.engine.scenario import generate
from atlatl_marl.learn.model_file import ModelError, build_network, load_model, save_model
from atlatl_marl.learn.network_evaluator import NetworkEvaluator
from policies import is_model_name, make_policy
from policies.search.guided import GuidedSearch
from test_properties import mixed_scenarios, random_scenarios
from test_search import SAMPLES, one_shot_scenario, play_checked

LOCAL_CONFIG = {"algo": "teacher", "observation": "local", "obs_shape": [18, 7, 7], "frame_stack": 1,
                "n_actions": 7, "net": "small", "net_arch": [16], "activation": "relu", "extractor_kwargs":
                {"channels": 8, "layers": 1, "features_dim": 32}, "masked": True, "interface": "free"}


def network(actions: int = 7, value: bool = False, seed: int = 0):
    """A small untrained local network (with a value head when ``value``) and its config."""
    config = {**LOCAL_CONFIG, "n_actions": actions}
    if value:
        config["value_head"] = {"hidden": [16], "scale": 100.0}
    torch.manual_seed(seed)
    net = build_network(config).eval()
    return net, config


def search(actions: int = 7, value: bool = False, **options) -> GuidedSearch:
    net, config = network(actions, value)
    return GuidedSearch(NetworkEvaluator(net, config), **options)


def positions(count: int, size: int = 4, seed: int = 0):
    """Positions with a choice, from games of Pass-Agg against itself."""
    out = []
    rng = np.random.default_rng(seed)
    players = (make_policy("pass-agg", seed=1), make_policy("pass-agg", seed=2))
    board = 0
    while len(out) < count:
        state = Game(generate(size, board)).new_initial_state()
        board += 1
        while state.unit_on_move >= 0 and len(out) < count:
            if state.legal_action_mask().sum() > 1 and rng.random() < 0.3:
                out.append(state.clone())
            state.apply_action(players[state.faction_on_move].act(state))
    return out


@pytest.mark.parametrize("value, rollouts, opponent, root", [(False, 2, "search", "puct"), (True, 0, "search", "puct"),
                                                            (True, 1, "search", "puct"), (False, 2, "pass-agg", "puct"),
                                                            (False, 2, "search", "gumbel")])
def test_a_batch_of_searches_decides_as_each_search_alone(value, rollouts, opponent, root):
    states = positions(12)
    options = dict(sims=12, rollouts=rollouts, seed=5, opponent=opponent, root=root)
    together = search(value=value, **options).search_batch(states)
    for state, batched in zip(states, together):
        alone = search(value=value, **options).search_batch([state])[0]
        assert alone.action == batched.action
        np.testing.assert_array_equal(alone.visits, batched.visits)
        # a value head's float32 sums may differ in their last bits with the batch's size
        np.testing.assert_allclose(alone.means, batched.means, rtol=1e-6)
    # and another seed draws other play-outs
    if rollouts:
        other = search(value=value, **{**options, "seed": 6}).search_batch(states)
        assert any(not np.array_equal(a.means, b.means, equal_nan=True) for a, b in zip(together, other))


def test_the_root_counts_every_simulation_and_only_legal_actions():
    state = positions(1, size=5)[0]
    result = search(sims=40, rollouts=1, seed=0).search_batch([state])[0]
    legal = state.legal_action_mask().astype(bool)
    assert result.visits.sum() == 40 - 1  # the first simulation expands the root
    assert not result.visits[~legal].any() and result.priors[legal].sum() == pytest.approx(1.0)
    assert result.action == int(np.argmax(result.visits)) or result.visits[result.action] == result.visits.max()
    assert legal[result.action]


def test_the_gumbel_root_halves_its_considered_actions_phase_by_phase():
    """``root=gumbel,considered=4`` with 1 + 8 simulations: 4 actions once each, then the better
    2 twice more each (Gumbel MuZero's sequential halving); the decision is one of those two."""
    states = [p for p in positions(40, size=5, seed=4) if p.legal_action_mask().sum() >= 5][:6]
    assert states
    for result in search(sims=9, rollouts=1, seed=3, root="gumbel", considered=4).search_batch(states):
        visited = np.sort(result.visits[result.visits > 0])[::-1]
        assert visited.tolist() == [3, 3, 1, 1]
        assert result.visits[result.action] == 3
    wide = search(sims=9, rollouts=1, seed=3).search_batch(states)  # PUCT shares them otherwise
    assert any(np.sort(r.visits[r.visits > 0])[::-1].tolist() != [3, 3, 1, 1] for r in wide)
    # without the noise the considered actions are the likeliest four
    for result in search(sims=9, rollouts=1, seed=3, root="gumbel", considered=4, gumbel_scale=0).search_batch(states):
        likeliest = set(np.argsort(-result.priors, kind="stable")[:4].tolist())
        assert set(np.flatnonzero(result.visits).tolist()) == likeliest


class _CountingEvaluator:
    """An evaluator that records the faction on move at every leaf it is asked about."""

    def __init__(self, inner):
        self.inner, self.factions = inner, []

    def evaluate(self, leaves):
        self.factions += [leaf.state.faction_on_move for leaf in leaves]
        return self.inner.evaluate(leaves)


@pytest.mark.parametrize("rule", ["pass-agg", "shootback"])
def test_a_modelled_opponent_is_never_searched_and_its_draws_are_visited_in_turn(rule, monkeypatch):
    """With ``opponent=RULE`` every leaf is the searching faction's (or the game's end), and
    every node of the opponent's children is a draw among fire targets: its children are the
    rule's outcomes, visited within one of each other, and together as often as the node."""
    from policies.search.chance import RULES, opponent_outcomes

    trees = []
    real_result = GuidedSearch._result
    monkeypatch.setattr(GuidedSearch, "_result", lambda self, s: trees.append((s.root, s.tree)) or real_result(self, s))
    net, config = network()
    states = positions(24, size=5, seed=3)
    chance_nodes = 0
    for me in (0, 1):
        mine = [s for s in states if s.faction_on_move == me]
        counting = _CountingEvaluator(NetworkEvaluator(net, config))
        GuidedSearch(counting, sims=60, rollouts=1, seed=2, opponent=rule).search_batch(mine)
        assert counting.factions and set(counting.factions) == {me}  # the opponent is never a leaf
        modelled = list(trees)
        searched = _CountingEvaluator(NetworkEvaluator(net, config))
        GuidedSearch(searched, sims=60, rollouts=1, seed=2).search_batch(mine)
        assert set(searched.factions) == {0, 1}  # searched, its positions are leaves too
        del trees[len(modelled):]
    assert len(trees) == len(states)
    for root, tree in trees:
        me = root.faction_on_move
        side = 1.0 if me == 0 else -1.0
        for node in range(int(tree.size[0])):
            children = []
            child = int(tree.first_child[node])
            while child >= 0:
                children.append(child)
                child = int(tree.next_sibling[child])
            if not children or tree.side[children[0]] == side:
                continue
            chance_nodes += 1
            visits = [int(tree.visits[c]) for c in children]
            assert len(children) > 1  # a rule's decision without a draw is played through
            assert max(visits) - min(visits) <= 1 and sum(visits) == tree.visits[node]
            path, up = [], node  # the node's position: replay its path as the search does
            while up > 0:
                path.append(int(tree.action[up]))
                up = int(tree.parent[up])
            state = root.clone()
            for code in reversed(path):
                state.apply_action(code)
                _play_through(state, me, rule)
            assert state.faction_on_move == 1 - me
            out = np.zeros(state.game.num_units, np.int64)
            scratch = np.zeros((2, state.game.grid.size), np.int64)
            n = state.run(opponent_outcomes, RULES[rule], state.game.static, state.dynamic, np.random.default_rng(0),
                          out, scratch)
            assert sorted(int(tree.action[c]) for c in children) == sorted(out[:n].tolist())
    assert chance_nodes > 0


def _play_through(state, me, rule):
    """Play the forced decisions and the rule's undrawn ones (the other faction's), as the search does."""
    from policies.search.chance import RULES, opponent_outcomes

    out = np.zeros(state.game.num_units, np.int64)
    scratch = np.zeros((2, state.game.grid.size), np.int64)
    while state.unit_on_move >= 0:
        if state.legal_action_mask().sum() == 1:
            state.apply_action(int(np.flatnonzero(state.legal_action_mask())[0]))
        elif state.faction_on_move != me and state.run(opponent_outcomes, RULES[rule], state.game.static,
                                                       state.dynamic, np.random.default_rng(0), out, scratch) == 1:
            state.apply_action(int(out[0]))
        else:
            return


def test_the_search_takes_the_shot_that_scores():
    """One blue unit beside one red one: firing wins the game; the untrained network's priors
    are near uniform, the play-outs find the shot."""
    state = Game(one_shot_scenario()).new_initial_state()
    fire = state.action_towards(0, int(state.unit_hex[1]))
    assert search(sims=30, rollouts=4, seed=1).act(state) == fire


def test_a_search_without_play_outs_needs_a_value_head():
    net, config = network()
    policy = GuidedSearch(NetworkEvaluator(net, config), sims=4, rollouts=0)
    with pytest.raises(ValueError, match="no finite value"):
        policy.act(positions(1)[0])
    with pytest.raises(ValueError, match="mix > 0"):
        GuidedSearch(NetworkEvaluator(net, config), rollouts=0, mix=0.5)


def test_the_value_head_values_a_leaf_as_the_score_plus_its_estimate_from_the_side_on_move():
    from policies.search.evaluators import Leaf

    net, config = network(value=True)
    evaluator = NetworkEvaluator(net, config)
    states = positions(6)
    values, priors = evaluator.evaluate([Leaf(s, np.flatnonzero(s.legal_action_mask()), None) for s in states])
    for state, value in zip(states, values):
        frame = torch.from_numpy(evaluator._observe(state, state.faction_on_move)[None].astype(np.float32))
        with torch.no_grad():
            estimate = float(net.policy_value(frame)[1][0]) * 100.0
        side = 1.0 if state.faction_on_move == 0 else -1.0
        assert value == pytest.approx(state.score + side * estimate, rel=1e-5, abs=1e-4)
    assert all(p.sum() == pytest.approx(1.0) for p in priors)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario=st.one_of(random_scenarios, mixed_scenarios(), st.sampled_from(SAMPLES)),
       other=st.sampled_from(["pass-agg", "random", "shootback"]), side=st.sampled_from([0, 1]),
       value=st.booleans(), seed=st.integers(0, 2**32 - 1), modelled=st.sampled_from(["search", "pass-agg",
                                                                                   "shootback", "passive"]),
       root=st.sampled_from(["puct", "gumbel"]))
def test_the_guided_search_is_legal_on_every_board_and_sample_file(scenario, other, side, value, seed, modelled, root):
    game = Game(scenario)
    policy = search(game.num_actions, value, sims=3, rollouts=0 if value else 1, seed=seed, opponent=modelled,
                    root=root)
    opponent = make_policy(other, seed=seed)
    players = (policy, opponent) if side == 0 else (opponent, policy)
    play_checked(game.new_initial_state(), players)


def test_the_az_spec_plays_a_committed_model_and_answers_in_batches():
    assert is_model_name("az:model=best-L3,sims=4,rollouts=1")
    policy = make_policy("az:model=best-L3,sims=4,rollouts=1")
    assert policy.name == "az:model=best-L3,sims=4,rollouts=1"
    states = positions(3, size=3)
    assert len(policy.act_batch(states)) == 3
    # best-L3 is a policy-value model (expert iteration's): its value head alone can value the leaves
    assert len(make_policy("az:model=best-L3,sims=4,rollouts=0").act_batch(states)) == 3
    with pytest.raises(ValueError, match="no value head"):  # a distilled student has none
        distilled = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                 "docs", "results", "teacher-search", "L3-soft-seed2", "model.pt")
        make_policy(f"az:model={distilled},sims=4,rollouts=0")
    assert make_policy("az:model=best-L3").name == "az:model=best-L3,sims=16,rollouts=4"
    with pytest.raises(ValueError, match="needs a model"):
        make_policy("az:sims=4,rollouts=1")


def test_pit_plays_the_az_spec_the_same_in_lockstep_batches_of_any_size():
    from atlatl_marl.play import ScenarioSource
    from atlatl_marl.play.batched import pit_batched

    spec = "az:model=best-L3,sims=6,rollouts=1"
    source = ScenarioSource.of(size=3)
    one = pit_batched(spec, "pass-agg", source, 6, seed=3, batch=1, progress=False)
    six = pit_batched(spec, "pass-agg", source, 6, seed=3, batch=6, progress=False)
    np.testing.assert_array_equal(one.scores, six.scores)


def test_a_policy_value_model_file_round_trips_and_a_bad_value_head_is_refused(tmp_path):
    net, config = network(value=True)
    path = tmp_path / "pv.pt"
    save_model(path, net.state_dict(), config)
    loaded, loaded_config = load_model(path)
    assert loaded_config["value_head"] == config["value_head"]
    x = torch.rand(3, 18, 7, 7)
    with torch.no_grad():
        for a, b in zip(net.policy_value(x), loaded.policy_value(x)):
            torch.testing.assert_close(a, b)
    for bad in ({"hidden": [16], "scale": -1.0}, {"hidden": [16]}, {"hidden": "16", "scale": 1.0},
                {"hidden": [16], "scale": float("inf")}):
        save_model(path, net.state_dict(), {**config, "value_head": bad})
        with pytest.raises(ModelError, match="bad value_head"):
            load_model(path)
    # a value head the weights do not have
    plain, plain_config = network()
    save_model(path, plain.state_dict(), {**plain_config, "value_head": {"hidden": [16], "scale": 1.0}})
    with pytest.raises(ModelError, match="missing"):
        load_model(path)


def test_a_league_cell_records_the_model_an_az_spec_or_a_named_model_plays():
    from atlatl_marl.files import file_digest
    from atlatl_marl.learn.zoo import resolve_model_name
    from atlatl_marl.sweep.league import _model_digest, model_file_of

    path = resolve_model_name("best-L3")
    for spec in ("az:model=best-L3,sims=4,rollouts=1", f"az:model={path},rollouts=2", "model:best-L3",
                 f"model:{path}"):
        assert model_file_of(spec) == path
        assert _model_digest(spec) == file_digest(path)
    assert model_file_of("flat-mc:rollouts=2") is None and _model_digest("pass-agg") is None


def test_the_az_spec_is_the_single_agent_envs_opponent():
    from atlatl_marl.envs.single_agent import SingleAgentEnv

    env = SingleAgentEnv(size=3, opponent="az:model=best-L3,sims=4,rollouts=1", observation="local")
    _, info = env.reset(seed=1)
    done, steps = False, 0
    while not done:
        _, _, terminated, truncated, info = env.step(int(np.flatnonzero(info["action_mask"])[0]))
        done, steps = terminated or truncated, steps + 1
        assert steps < 5000
    assert env.game_state.is_terminal()


def test_a_leafs_play_outs_in_several_calls_draw_what_one_call_draws():
    """Play-outs run in calls of PLAY_OUTS_A_CALL (Ctrl-C is seen between them); the mean is that
    of one call over the same stream."""
    from policies.search import guided
    from policies.search.guided import PLAY_OUTS_A_CALL

    state = positions(1, size=5)[0]
    many = search(sims=3, rollouts=3 * PLAY_OUTS_A_CALL + 5, seed=2).search_batch([state])[0]
    original = guided.PLAY_OUTS_A_CALL
    guided.PLAY_OUTS_A_CALL = 10**6
    try:
        once = search(sims=3, rollouts=3 * PLAY_OUTS_A_CALL + 5, seed=2).search_batch([state])[0]
    finally:
        guided.PLAY_OUTS_A_CALL = original
    np.testing.assert_array_equal(many.visits, once.visits)
    np.testing.assert_allclose(many.means, once.means, rtol=1e-12)
    with pytest.raises(ValueError, match="sims must be"):
        search(sims=guided.MAX_SIMULATIONS + 1)


@pytest.mark.parametrize("options, says", [("sims=10001", "sims must be an integer in 1..10,000"),
                                           ("rollouts=10001", "rollouts must be an integer in 0..10,000"),
                                           ("c=-1", "c must be"), ("mix=2", "mix must be"),
                                           ("temperature=0", "temperature must be"),
                                           ("opponent=minimax", "opponent must be one of search, pass-agg"),
                                           ("root=ucb", "root must be one of puct, gumbel"),
                                           ("considered=1", "considered must be an integer in 2..1,024")])
def test_the_az_specs_bounds_are_one_line(options, says):
    with pytest.raises(ValueError, match=says):
        make_policy(f"az:model=best-L3,{options}")
