"""Atlatl game logs: reading them, checking them against the rules, and the CLI.

The two files in ``tests/data/atlatl-logs`` are in the format of Atlatl's ``--blueReplay`` log,
written by a reading of Atlatl's server code (Pass-Agg on both sides; Atlatl's random actor
against Pass-Agg with ``--logActions``, two games). Other logs here are written from this
engine's own games, so the reader is also tested without those files.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from atlatl_marl.engine import Game, rules
from atlatl_marl.engine.rules import FACTIONS
from atlatl_marl.engine.scenario import generate, scenario_to_dict
from atlatl_marl.play import play_game
from atlatl_marl.replay import atlatl_log
from atlatl_marl.replay import record as replay
from atlatl_marl.replay.record import ReplayError
from policies import make_policy

HERE = os.path.dirname(__file__)
LOGS = os.path.join(HERE, "data", "atlatl-logs")
PASS_AGG_LOG = os.path.join(LOGS, "solver4x4-pass-agg.js")
RANDOM_LOG = os.path.join(LOGS, "solver4x4-random-actions.js")


# --- Writing logs in Atlatl's format from this engine's games -----------------------------------

def _observation(state, leftover) -> dict:
    game = state.game
    doc = scenario_to_dict(game.scenario)
    units = []
    for u, spec in enumerate(doc["units"]):
        alive = bool(state.unit_alive[u])
        units.append({
            "type": spec["type"], "faction": spec["faction"], "longName": spec["longName"],
            "currentStrength": float(state.unit_strength[u]) if alive else leftover.get(u, 0.0),
            "hex": game.grid.name(state.unit_hex[u]) if alive else None,
            "canMove": bool(alive and not state.is_terminal() and game.unit_faction[u] == state.faction_on_move
                            and not state.unit_done[u]),
            "ineffective": not alive, "detected": False})
    owners = {game.grid.name(h): ("neutral", "blue", "red")[int(state.city_owner[h]) + 1]
              for h in game.city_hexes}
    status = {"cityOwner": owners, "score": state.score, "phaseCount": state.phases_complete,
              "isTerminal": state.is_terminal(), "onMove": FACTIONS[state.faction_on_move],
              "setupMode": False}
    return {"type": "observation", "observation": {"units": units, "status": status}}


def write_log(path, games, with_actions=False):
    """An Atlatl-format log of ``games``: (Game, events) pairs, one transition per non-skip event
    (the skips that end a phase become a pass)."""
    lines = ["replayData = [\n"]

    def put(message):
        lines.append("'" + json.dumps(message) + "',\n")

    for game, events in games:
        doc = scenario_to_dict(game.scenario)
        put({"type": "parameters", "parameters": doc})
        state = game.new_initial_state()
        leftover = {}  # Atlatl keeps what a destroyed unit had left after the hit, maybe negative
        put(_observation(state, leftover))
        names = [f"{u['faction']} {u['longName']}" for u in doc["units"]]
        for event in events:
            phases = state.phases_complete
            before = state.clone()
            state.apply_action(event.action)
            if event.kind == "fire" and event.killed:
                t, u = event.target, event.unit
                hit = rules.fire_damage(before.unit_strength[u], game.unit_type[u], game.unit_type[t],
                                        game.terrain[before.unit_hex[t]])
                leftover[t] = float(before.unit_strength[t] - hit)
            if event.kind == "skip" and state.phases_complete == phases:
                continue  # Atlatl's agents skip without a transition
            if with_actions:
                if event.kind == "move":
                    action = {"type": "move", "mover": names[event.unit],
                              "destination": game.grid.name(event.to_hex)}
                elif event.kind == "fire":
                    action = {"type": "fire", "source": names[event.unit], "target": names[event.target]}
                else:
                    action = {"type": "pass"}
                put({"type": "action", "action": action})
            put(_observation(state, leftover))
    lines.append("]\n")
    with open(path, "w", encoding="utf-8") as f:
        f.write("".join(lines))


def played(scenario, blue="pass-agg", red="pass-agg", seed=0):
    game = Game(scenario)
    players = []
    for name, k in ((blue, seed), (red, seed + 1)):
        policy = make_policy(name, seed=k)
        policy.reset(k)
        players.append(policy)
    result = play_game(game.new_initial_state(), *players, record=True)
    return game, result.events, result


# --- The files written by a reading of Atlatl's code --------------------------------------------

@pytest.mark.slow
def test_pass_agg_log_matches_the_rules_to_the_last_bit():
    record, checked = atlatl_log.import_log(PASS_AGG_LOG)
    messages = atlatl_log.read_log(PASS_AGG_LOG)
    final = [m for m in messages if m["type"] == "observation"][-1]["observation"]["status"]
    assert final["isTerminal"] and record["final"]["score"] == final["score"] == -986.53125
    assert checked == 31 and record["final"]["over"]
    # The game has a hit bigger than what was left of a unit (Atlatl logs a negative strength).
    units = [m for m in messages if m["type"] == "observation"][-1]["observation"]["units"]
    assert any(u["currentStrength"] < 0 for u in units)
    # The record replays through the rules by itself.
    assert replay.replay_record(record).score == final["score"]


@pytest.mark.slow
def test_log_with_actions_and_two_games():
    games = atlatl_log.split_games(atlatl_log.read_log(RANDOM_LOG))
    assert len(games) == 2
    scores = [atlatl_log.import_log(RANDOM_LOG, game_number=k)[0]["final"]["score"] for k in range(2)]
    assert scores == [-1267.0, -1292.0]


def test_a_changed_score_is_caught_and_named():
    messages = atlatl_log.read_log(PASS_AGG_LOG)
    scenario, game_messages = atlatl_log.split_games(messages)[0]
    observations = [m for m in game_messages if m["type"] == "observation"]
    observations[12]["observation"]["status"]["score"] += 0.5
    with pytest.raises(ReplayError, match=r"observation 13: the score is"):
        atlatl_log.import_game(scenario, game_messages, "tampered")


def test_an_impossible_move_is_caught():
    scenario, game_messages = atlatl_log.split_games(atlatl_log.read_log(PASS_AGG_LOG))[0]
    observations = [m for m in game_messages if m["type"] == "observation"]
    # Teleport a unit across the board between two observations.
    for obs in observations[5:]:
        for u in obs["observation"]["units"]:
            if u["longName"] == "G/1/2" and u["hex"] is not None:
                u["hex"] = "hex-0-2" if u["hex"] != "hex-0-2" else "hex-0-3"
    with pytest.raises(ReplayError, match=r"observation \d+: "):
        atlatl_log.import_game(scenario, game_messages, "teleport")


# --- Logs of this engine's own games ----------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("with_actions", [False, True])
@pytest.mark.parametrize("blue", ["pass-agg", "random"])
def test_this_engines_games_read_back(tmp_path, blue, with_actions):
    games = [played(generate(5, rng=k), blue=blue, seed=k)[:2] for k in range(3)]
    path = tmp_path / "log.js"
    write_log(path, games, with_actions)
    for k, (game, events) in enumerate(games):
        record, _ = atlatl_log.import_log(path, game_number=k)
        expected = replay.record_from_events(game, events)
        assert record["final"] == expected["final"]
        ours = [(d["unit"], d["kind"], d.get("to")) for d in record["decisions"] if d["kind"] != "skip"]
        theirs = [(d["unit"], d["kind"], d.get("to")) for d in expected["decisions"] if d["kind"] != "skip"]
        assert ours == theirs


@pytest.mark.slow
def test_mixed_arms_game_reads_back_without_actions(tmp_path):
    sc = replay.game_of(atlatl_log.import_log(PASS_AGG_LOG)[0]).scenario
    game, events, result = played(sc, seed=4)
    path = tmp_path / "log.js"
    write_log(path, [(game, events)])
    assert atlatl_log.import_log(path)[0]["final"]["score"] == result.score


# --- Bad files ------------------------------------------------------------------------------------

@pytest.mark.parametrize("text,message", [
    ("", "not an Atlatl game log"),
    ("{\"format\": \"atlatl-replay\"}\n", "not an Atlatl game log"),
    ("replayData = [\n'{\"type\": \"parameters\", \"parameters\": {}}',\n", "cut short"),
    ("replayData = [\n{\"type\": 1}\n]\n", "line 2 is not a quoted message"),
    ("replayData = [\n'{not json}',\n]\n", "line 2 is not a JSON message"),
    ("replayData = [\n'[1, 2]',\n]\n", "line 2 is not a message"),
    ("replayData = [\n]\n", "no game in the log"),
    ("replayData = [\n'{\"type\": \"observation\"}',\n]\n", "before the game's parameters"),
])
def test_bad_logs_get_one_line(tmp_path, text, message):
    path = tmp_path / "bad.js"
    path.write_text(text)
    with pytest.raises(ReplayError, match=message) as info:
        atlatl_log.import_log(path)
    assert "\n" not in str(info.value)


def test_fog_and_missing_game(tmp_path):
    with pytest.raises(ReplayError, match="no game 2"):
        atlatl_log.import_log(RANDOM_LOG, game_number=2)
    lines = open(PASS_AGG_LOG, encoding="utf-8").read().splitlines(keepends=True)
    first_obs = next(i for i, line in enumerate(lines) if line.startswith("'{\"type\": \"observation\""))
    lines[first_obs + 3] = lines[first_obs + 3].replace('"hex": "hex-3-3"', '"hex": "fog"', 1)
    assert '"fog"' in lines[first_obs + 3]
    path = tmp_path / "fog.js"
    path.write_text("".join(lines))
    with pytest.raises(ReplayError, match="fog of war"):
        atlatl_log.import_log(path)


@pytest.mark.parametrize("hex_text,message", [("hex-3-x", "malformed hex name 'hex-3-x'"),
                                              ("hex-9-1", "'hex-9-1' is not on the map")])
def test_bad_hex_names_get_one_line(tmp_path, hex_text, message):
    lines = open(PASS_AGG_LOG, encoding="utf-8").read().splitlines(keepends=True)
    first_obs = next(i for i, line in enumerate(lines) if line.startswith("'{\"type\": \"observation\""))
    lines[first_obs + 3] = lines[first_obs + 3].replace('"hex": "hex-3-3"', f'"hex": "{hex_text}"', 1)
    assert hex_text in lines[first_obs + 3]
    path = tmp_path / "bad-hex.js"
    path.write_text("".join(lines))
    with pytest.raises(ReplayError, match=message) as info:
        atlatl_log.import_log(path)
    assert "observation" in str(info.value) and "\n" not in str(info.value)


# --- The command line -----------------------------------------------------------------------------

def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "atlatl_marl", *args], capture_output=True, text=True)


@pytest.mark.slow
def test_cli_checks_a_log_writes_a_page_and_a_record(tmp_path):
    out = run_cli("replay", PASS_AGG_LOG, "--check")
    assert out.returncode == 0, out.stderr
    assert "31 observations match this engine" in out.stdout and "-986.531" in out.stdout
    page, saved = tmp_path / "game.html", tmp_path / "game.json"
    out = run_cli("replay", RANDOM_LOG, "--game", "1", "-o", str(page), "--save-record", str(saved))
    assert out.returncode == 0, out.stderr
    assert page.read_text().startswith("<!DOCTYPE html>")
    assert run_cli("replay", str(saved), "--check").returncode == 0
    out = run_cli("replay", RANDOM_LOG, "--game", "7")
    assert out.returncode == 2 and "no game 7" in out.stderr and "Traceback" not in out.stderr
