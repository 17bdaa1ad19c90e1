"""Atlatl as an OpenSpiel game (``python_atlatl``), OpenSpiel's bots as policies and this
project's policies as OpenSpiel bots (the ``openspiel`` extra).

Skipped without OpenSpiel; where ATLATL_REQUIRE_OPENSPIEL is set (CI installs the extra), a
missing OpenSpiel fails instead.
"""

from __future__ import annotations

import glob
import importlib.util
import os
import pickle
import re

import numpy as np
import pytest

if os.environ.get("ATLATL_REQUIRE_OPENSPIEL"):
    import pyspiel  # noqa: F401 - fails the tests where CI promised OpenSpiel
else:
    pyspiel = pytest.importorskip("pyspiel")

import atlatl_marl.openspiel as aos  # noqa: E402 - registers python_atlatl
from atlatl_marl.engine import GameState  # noqa: E402
from atlatl_marl.engine.scenario import ScenarioError, load_scenario  # noqa: E402
from atlatl_marl.engine.source import ScenarioSource  # noqa: E402
from atlatl_marl.observations import global_observation, local_observation  # noqa: E402
from atlatl_marl.play.games import play_game, start_game  # noqa: E402
from atlatl_marl.play.pit import pit  # noqa: E402
from policies import make_policy  # noqa: E402

from conftest import HERE, REPO  # noqa: E402

SAMPLES = sorted(glob.glob(os.path.join(HERE, "data", "scenarios", "*.scn")))
PLAYTHROUGHS = [os.path.join(HERE, "data", "openspiel", name)
                for name in ("python_atlatl_L3.txt", "python_atlatl_L3_faction.txt")]


def _playable(path: str) -> bool:
    try:
        load_scenario(path)
    except ScenarioError:
        return False
    return True


@pytest.mark.parametrize("actions", ["unit", "faction"])
@pytest.mark.parametrize("size, sims", [(3, 4), (5, 3), (12, 1)])
def test_random_sim_test_on_generated_boards(size, sims, actions):
    """OpenSpiel's own game test, with serialisation, on boards of each size, either interface."""
    for seed in range(2):
        game = pyspiel.load_game("python_atlatl", {"size": size, "seed": seed, "game_index": seed + 1,
                                                   "actions": actions})
        pyspiel.random_sim_test(game, num_sims=sims, serialize=True, verbose=False)


@pytest.mark.parametrize("actions", ["unit", "faction"])
def test_random_sim_test_on_every_sample_file(actions):
    """Every sample file the engine plays passes OpenSpiel's game test; the one it refuses (an
    unknown terrain) is refused by load_game too, in the scenario's one-line message."""
    playable = [p for p in SAMPLES if _playable(p)]
    assert len(playable) >= 6
    for path in SAMPLES:
        if path in playable:
            game = pyspiel.load_game("python_atlatl", {"scenario": path, "actions": actions})
            pyspiel.random_sim_test(game, num_sims=3, serialize=True, verbose=False)
        else:
            with pytest.raises(Exception, match="unknown terrain"):
                pyspiel.load_game("python_atlatl", {"scenario": path, "actions": actions})


@pytest.mark.parametrize("path", PLAYTHROUGHS, ids=os.path.basename)
def test_playthrough_matches_the_committed_one(path):
    """The committed playthroughs (generate_playthrough, L = 3, either interface) are reproduced
    exactly. Regenerate one after a deliberate change as docs/openspiel.md says."""
    from absl import flags
    from open_spiel.python.algorithms import generate_playthrough

    if not flags.FLAGS.is_parsed():
        flags.FLAGS.mark_as_parsed()  # the replay reads one of its flags (their defaults)
    original, reproduced = generate_playthrough.replay(path)
    assert original == reproduced


def test_game_parameters_and_info():
    game = pyspiel.load_game("python_atlatl(size=5)")
    assert game.num_players() == 2 and game.num_distinct_actions() == 7
    assert game.get_type().chance_mode == pyspiel.GameType.ChanceMode.DETERMINISTIC
    assert game.get_type().information == pyspiel.GameType.Information.PERFECT_INFORMATION
    limit = game.engine.score_limit()
    assert (game.min_utility(), game.max_utility()) == (-limit, limit)
    assert game.max_game_length() == aos.max_decisions(game.engine)
    assert pyspiel.load_game("python_atlatl").engine.scenario == game.engine.scenario  # L = 5 by default
    # the board of pit's game i of seed S
    game = pyspiel.load_game("python_atlatl(size=4,seed=9,game_index=3)")
    assert game.engine.scenario == start_game(ScenarioSource.of(size=4), 9, 3)[0].scenario
    path = [p for p in SAMPLES if p.endswith("harder.scn")][0]
    game = pyspiel.load_game("python_atlatl", {"scenario": path})
    assert game.num_distinct_actions() == 19 and game.engine.scenario == load_scenario(path)


@pytest.mark.parametrize("spec, message", [
    ("python_atlatl(size=2)", "size must be a board side in 3..32"),
    ("python_atlatl(size=40)", "size must be an integer in 0..32"),
    ("python_atlatl(size=4,scenario=x.scn)", "not both"),
    ("python_atlatl(seed=-1)", "seed must be an integer"),
    ("python_atlatl(scenario=no-such-file.scn)", "no-such-file"),
    ("python_atlatl(actions=army)", "actions must be one of unit, faction"),
])
def test_bad_game_parameters_are_one_line(spec, message):
    with pytest.raises(Exception, match=message) as info:
        pyspiel.load_game(spec)
    assert "\n" not in str(info.value)


def test_a_game_never_exceeds_its_max_length_and_returns_are_the_score():
    rng = np.random.default_rng(0)
    for size in (3, 5):
        game = pyspiel.load_game(f"python_atlatl(size={size})")
        for _ in range(5):
            state = game.new_initial_state()
            total = 0.0
            while not state.is_terminal():
                state.apply_action(int(rng.choice(state.legal_actions())))
                total += state.rewards()[0]
                assert state.returns() == [state.engine_state.score, -state.engine_state.score]
            assert len(state.history()) <= game.max_game_length()
            assert total == pytest.approx(state.returns()[0])


def test_clone_copies_the_position_and_never_replays(monkeypatch):
    game = pyspiel.load_game("python_atlatl(size=5,seed=2)")
    state = game.new_initial_state()
    rng = np.random.default_rng(1)
    for _ in range(30):
        state.apply_action(int(rng.choice(state.legal_actions())))
    applied = []
    original = GameState.apply_action
    monkeypatch.setattr(GameState, "apply_action", lambda self, a: applied.append(a) or original(self, a))
    clone = state.clone()
    assert applied == []  # a copy of the arrays, not the history played again
    assert clone.history() == state.history() and str(clone) == str(state)
    for a, b in zip(clone.engine_state.dynamic, state.engine_state.dynamic):
        assert np.array_equal(a, b)
    action = clone.legal_actions()[-1]
    clone.apply_action(action)  # the clone moves alone
    assert len(applied) == 1 and len(state.history()) == 30 and str(state) != str(clone)
    again = state.clone()
    again.apply_action(action)
    assert str(again) == str(clone)
    # the initial state shares the game's first position until it moves
    fresh = game.new_initial_state()
    assert fresh.engine_state is game.first_position
    fresh.apply_action(fresh.legal_actions()[0])
    assert fresh.engine_state is not game.first_position


def test_serialisation_round_trip():
    game = pyspiel.load_game("python_atlatl(size=5,seed=3)")
    state = game.new_initial_state()
    for _ in range(12):
        state.apply_action(state.legal_actions()[-1])
    text = pyspiel.serialize_game_and_state(game, state)
    new_game, new_state = pyspiel.deserialize_game_and_state(text)
    assert str(new_game) == str(game) and str(new_state) == str(state)
    assert new_state.history() == state.history() and new_state.returns() == state.returns()
    assert new_state.legal_actions() == state.legal_actions()
    game_again = pickle.loads(pickle.dumps(game))
    assert str(game_again) == str(game) and str(game_again.new_initial_state()) == str(game.new_initial_state())
    assert str(pickle.loads(pickle.dumps(state))) == str(state)


def test_observations_are_the_projects():
    game = pyspiel.load_game("python_atlatl(size=5,seed=4)")
    state = game.new_initial_state()
    for _ in range(7):
        state.apply_action(state.legal_actions()[-1])
    for player in (0, 1):
        tensor = np.asarray(state.observation_tensor(player)).reshape(game.observation_tensor_shape())
        assert np.allclose(tensor, global_observation(state.engine_state, player).astype(np.float32))
        assert state.observation_string(player) == aos.state_text(state.engine_state)
    assert state.information_state_string(0) == state.history_str()
    from open_spiel.python.observation import make_observation

    local = make_observation(game, None, {"view": "local"})
    local.set_from(state, 1)
    assert local.dict["observation"].shape == (18, 7, 7)
    assert np.allclose(local.tensor.reshape(18, 7, 7), local_observation(state.engine_state, 1))
    with pytest.raises(ValueError, match="view must be one of global, local"):
        make_observation(game, None, {"view": "sideways"})


def test_action_strings_name_the_unit_and_the_hex():
    game = pyspiel.load_game("python_atlatl(size=3,seed=1)")
    state = game.new_initial_state()
    strings = [state.action_to_string(a) for a in state.legal_actions()]
    assert strings[0] == "blue 1 skips" and all(s.startswith("blue 1 ") for s in strings)
    assert len(set(strings)) == len(strings)
    assert state.string_to_action(strings[-1]) == state.legal_actions()[-1]


@pytest.mark.parametrize("size, games", [(3, 12), (5, 6)])
def test_pass_agg_bots_play_the_pits_games(size, games):
    """This project's Pass-Agg as both OpenSpiel bots (evaluate_bots) gives every game's final
    score exactly as ``atlatl pit --blue pass-agg --red pass-agg`` with the same seed."""
    seed = 11
    scores = pit("pass-agg", "pass-agg", ScenarioSource.of(size=size), games, seed=seed).scores
    for i in range(games):
        game = pyspiel.load_game("python_atlatl", {"size": size, "seed": seed, "game_index": i})
        returns = aos.play_bots(game, aos.policy_bots(game, "pass-agg", "pass-agg"))
        assert returns == [scores[i], -scores[i]], i


def test_pass_agg_bots_on_a_scenario_file():
    """On a fixed scenario too, and against the random actor, whose every draw comes from the game's
    one generator after Pass-Agg's."""
    path = [p for p in SAMPLES if p.endswith("mobile-defense.scn")][0]
    source = ScenarioSource.of(scenario=path)
    for red in ("pass-agg", "random"):
        scores = pit("pass-agg", red, source, 4, seed=5).scores
        for i in range(4):
            game = pyspiel.load_game("python_atlatl", {"scenario": path, "seed": 5, "game_index": i})
            assert aos.play_bots(game, aos.policy_bots(game, "pass-agg", red))[0] == scores[i], (red, i)


def test_the_bots_random_state_is_the_games_generator():
    """A RandomState on the generator's bit generator draws from the same stream: what the bot
    draws moves the game's generator on, so the other side's draws follow in game order."""
    def after_the_bots_draws():
        rng = np.random.default_rng([3, 4])
        policy = make_policy("openspiel:random")
        policy.reset(rng)
        assert policy.rng is rng
        drawn = [policy.random_state.randint(1000) for _ in range(3)]
        return drawn, rng.integers(10**9, size=4)

    untouched = np.random.default_rng([3, 4]).integers(10**9, size=4)
    (drawn, after), (drawn_again, after_again) = after_the_bots_draws(), after_the_bots_draws()
    assert drawn == drawn_again and np.array_equal(after, after_again)  # it repeats
    assert not np.array_equal(after, untouched)  # and the bot's draws moved the game's generator on


@pytest.mark.slow
def test_openspiel_mcts_in_a_pit_repeats():
    """OpenSpiel's MCTSBot as a policy: the same games for the same seed, over 1 or 2 workers."""
    source = ScenarioSource.of(size=3)
    for spec in ("openspiel:mcts,simulations=20", "openspiel:mcts,simulations=20,actions=faction"):
        one = pit(spec, "random", source, 3, seed=4).scores
        assert np.array_equal(one, pit(spec, "random", source, 3, seed=4).scores)
        assert np.array_equal(one, pit(spec, "random", source, 3, seed=4, workers=2).scores)


def test_openspiel_bots_play_legal_games():
    for spec in ("openspiel:random", "openspiel:alphabeta,depth=2", "openspiel:mcts,simulations=8,rollouts=2,c=50",
                 "openspiel:random,actions=faction", "openspiel:mcts,simulations=8,actions=faction"):
        blue = make_policy(spec)
        for i in range(2):
            game, rng = start_game(ScenarioSource.of(size=3), 0, i)
            red = make_policy("pass-agg")
            blue.reset(rng)
            red.reset(rng)
            record = play_game(game.new_initial_state(), blue, red)  # raises on an illegal action
            assert record.decisions > 0


@pytest.mark.parametrize("spec, message", [
    ("openspiel:chess", "unknown bot 'chess'; choose one of: mcts["),
    ("openspiel:mcts,sims=3", "unknown option 'sims'; its options: simulations, rollouts, c, solve"),
    ("openspiel:mcts,simulations=0", "simulations must be an integer in 1..1,000,000"),
    ("openspiel:mcts,simulations", "option simulations needs a value"),
    ("openspiel:random,depth=2", "unknown option 'depth'; its options: actions"),
    ("openspiel:alphabeta,depth=x", "depth must be an integer in 1..64"),
    ("openspiel:" + "x" * 10_000, "unknown bot 'xxxx"),
    ("openspiel:random,actions=army", "actions must be one of unit, faction, got 'army'"),
    ("openspiel:mcts,bad\nkey=1", "unknown option 'bad\\nkey'"),
])
def test_bad_bot_specs_are_one_line(spec, message):
    with pytest.raises(ValueError, match=re.escape(message)) as info:
        make_policy(spec)
    assert "\n" not in str(info.value) and len(str(info.value)) < 500


def test_openspiel_ratings_of_a_win_matrix():
    from atlatl_marl.openspiel.ratings import openspiel_ratings, outcome_matrices

    outcomes = {(0, 1): (8, 1, 1), (1, 0): (2, 0, 8), (0, 2): (9, 0, 1), (2, 0): (1, 0, 9), (1, 2): (6, 0, 4),
                (2, 1): (4, 0, 6), (0, 0): (5, 0, 5)}
    wins, draws = outcome_matrices(3, outcomes)
    assert wins[0, 1] == 16 and wins[1, 0] == 3 and draws[0, 1] == draws[1, 0] == 1 and wins[0, 0] == 0
    rated = openspiel_ratings(3, outcomes)
    assert rated["elo"][0] > rated["elo"][1] > rated["elo"][2]
    assert abs(sum(rated["elo"])) < 1e-6 and sum(rated["alpharank"]) == pytest.approx(1.0)
    assert rated["alpharank"][0] > 0.9


def test_alpharank_masses_are_never_negative():
    """alpha-rank's stationary distribution comes out of an eigen-solve, whose masses near zero
    can land a hair below it; the L = 5 league's own counts (its matrix.json) did, and printed as
    -0.0000. A mass is a probability: none below zero, all of them summing to one."""
    import json

    from atlatl_marl.sweep.league import openspiel_ratings

    with open(os.path.join(REPO, "docs", "results", "league-L5", "matrix.json")) as f:
        league = json.load(f)
    cells = {(c["blue"], c["red"]): c for c in league["cells"]}
    masses = openspiel_ratings(league["policies"], cells)["alpharank"]
    assert min(masses) >= 0.0 and sum(masses) == pytest.approx(1.0)


def test_league_reports_openspiel_ratings(tmp_path):
    from atlatl_marl.sweep.league import LeagueConfig, run_league

    config = LeagueConfig(policies=("pass-agg", "random"), out=str(tmp_path / "league"), games=20, size=3)
    summary = run_league(config, progress=False)
    rows = {row["policy"]: row for row in summary["ranking"]}
    assert rows["pass-agg"]["openspiel_elo"] > rows["random"]["openspiel_elo"]
    assert rows["pass-agg"]["alpharank"] > rows["random"]["alpharank"]
    header = (tmp_path / "league" / "ranking.csv").read_text().splitlines()[0]
    assert header.endswith(",openspiel_elo,alpharank")
    assert "## OpenSpiel's ratings" in (tmp_path / "league" / "league.md").read_text()


def _minimax(state: GameState) -> float:
    """Blue's score under best play of both sides, searched on the engine alone (no pruning)."""
    if state.unit_on_move < 0:
        return state.score
    values = []
    for action in state.legal_actions():
        child = state.clone()
        child.apply_action(action)
        values.append(_minimax(child))
    return max(values) if state.faction_on_move == 0 else min(values)


@pytest.mark.parametrize("name", ["2v1-5x5", "atomic-city"])
def test_alpha_beta_solves_small_scenarios_as_the_engine_does(name):
    """OpenSpiel's exact alpha-beta, to the full game length, finds the value a plain minimax
    over the engine's own states finds: the game is deterministic, so the exact algorithms apply."""
    from open_spiel.python.algorithms.minimax import alpha_beta_search

    path = os.path.join(HERE, "data", "scenarios", f"{name}.scn")
    expected = None
    for actions in ("unit", "faction"):  # the two interfaces are one game: the same value
        game = pyspiel.load_game("python_atlatl", {"scenario": path, "actions": actions})
        value, _ = alpha_beta_search(game, maximum_depth=game.max_game_length(), maximizing_player_id=0)
        expected = _minimax(game.engine.new_initial_state()) if expected is None else expected
        assert value == expected, actions


def test_faction_level_actions_are_the_engines_decisions():
    """A faction-level action is the engine's skips up to the chosen unit, then its action; the
    pass ends the faction's phase. Every legal faction-level action, from positions of a game."""
    game = pyspiel.load_game("python_atlatl(size=5,seed=6,actions=faction)")
    assert game.num_distinct_actions() == 1 + game.engine.num_units * 6
    assert game.max_game_length() == aos.max_decisions(game.engine, faction_level=True)
    state = game.new_initial_state()
    rng = np.random.default_rng(2)
    while not state.is_terminal():
        position = state.engine_state
        for action in state.legal_actions():
            child = state.clone()
            child.apply_action(action)
            after = child.engine_state
            if action == 0:
                assert after.phases_complete > position.phases_complete or after.unit_on_move < 0
                assert state.action_to_string(action) == f"{('blue', 'red')[position.faction_on_move]} passes"
            else:
                unit, a = divmod(action - 1, 6)
                engine = position.clone()
                while engine.unit_on_move != unit:
                    engine.apply_action(0)
                engine.apply_action(a + 1)
                for x, y in zip(engine.dynamic, after.dynamic):
                    assert np.array_equal(x, y)
        state.apply_action(int(rng.choice(state.legal_actions())))


def test_every_kind_of_policy_as_a_bot_plays_the_pits_games():
    """Flat Monte Carlo, this project's UCT and a trained model as OpenSpiel bots give the pit's
    scores too: each draws from the game's one generator, in the pit's order."""
    from atlatl_marl.play.batched import pit_specs

    model = os.path.join(os.path.dirname(HERE), "docs", "models", "dqn-local-small-L3.pt")
    source = ScenarioSource.of(size=3)
    pairs = [("flat-mc:rollouts=2", "mcts:rollouts=20")]
    if importlib.util.find_spec("torch") is not None:  # a trained model needs the learn extra
        pairs.append((f"model:{model}", "random"))
    for blue, red in pairs:
        scores = pit_specs(blue, red, source, 3, seed=8).scores
        for i in range(3):
            game = pyspiel.load_game("python_atlatl", {"size": 3, "seed": 8, "game_index": i})
            assert aos.play_bots(game, aos.policy_bots(game, blue, red))[0] == scores[i], (blue, i)
