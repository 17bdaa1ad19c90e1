"""Hostile and careless input (issue 14): every file and value a user can hand in is refused with
one line naming the file and the field, or gives a valid game; never a traceback, a hang, memory
out of bounds or a non-finite number.

Table-driven cases, one per check (each case fails if its check is removed: its message fragment
is the check's own), then hypothesis fuzzers that mutate the sample scenarios, a saved record, an
Atlatl log and a model config.
"""

from __future__ import annotations

import copy
import glob
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import atlatl_marl
from atlatl_marl.cli import main
from atlatl_marl.engine import rules
from atlatl_marl.engine.game import Game
from atlatl_marl.engine.hexgrid import MAX_MAP_SIDE, HexGrid
from atlatl_marl.engine.scenario import (MAX_PHASES, MAX_UNITS, ScenarioError, generate, load_scenario,
                                         scenario_from_dict)
from atlatl_marl.errors import AtlatlError
from atlatl_marl.files import MAX_SHOWN_CHARS, atomic_write_text, read_bytes, shown
from atlatl_marl.replay import atlatl_log
from atlatl_marl.replay.record import ReplayError, dumps_record, load_record, replay_record, save_record
from atlatl_marl.replay.recording import record_game
from atlatl_marl.learn.checkpoints import CHECKPOINT_DIR, LATEST_FILE, METADATA_FILE, MODEL_FILE, RUN_FILE
from conftest import child_pids, make_scenario

HERE = os.path.dirname(os.path.abspath(__file__))
SCENARIOS = os.path.join(HERE, "data", "scenarios")
SAMPLE_FILES = sorted(f for f in os.listdir(SCENARIOS) if f.endswith(".scn"))
LOG = os.path.join(HERE, "data", "atlatl-logs", "solver4x4-pass-agg.js")
#: Longest message any refusal may print (a 10 MB value must not be repeated).
MAX_MESSAGE = 400

#: Examples per fuzzer (HOSTILE_EXAMPLES raises it for a longer hunt off CI).
EXAMPLES = int(os.environ.get("HOSTILE_EXAMPLES", "40"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                        HealthCheck.too_slow])


def one_line(exc: BaseException) -> str:
    message = str(exc)
    assert isinstance(exc, AtlatlError), f"{type(exc).__name__}: {message}"
    assert "\n" not in message and "\r" not in message, message
    assert len(message) <= MAX_MESSAGE, message[:500]
    return message


def sample(name: str = "2v1-5x5.scn") -> dict:
    with open(os.path.join(SCENARIOS, name), encoding="utf-8") as f:
        return json.load(f)


def write_json(path, doc) -> str:
    path.write_text(json.dumps(doc))
    return str(path)


# --- Scenarios ---------------------------------------------------------------------------------

def _red_gone(d):
    d["units"] = [u for u in d["units"] if u["faction"] != "red"]


def _red_out(d):
    for u in d["units"]:
        if u["faction"] == "red":
            u["ineffective"] = True


def _hex_at(col, row):
    def change(d):
        d["map"]["hexes"].append({"x_offset": col, "y_offset": row, "terrain": "clear"})
    return change


def _unit(k, **fields):
    return lambda d: d["units"][k].update(fields)


def _score(**fields):
    return lambda d: d["score"].update(fields)


def _many_units(d):
    d["units"] = [dict(d["units"][0], hex=None, ineffective=True) for _ in range(MAX_UNITS + 1)]


SCENARIO_CASES = [
    # item 5: fields that would change the game without a word
    ("ineffective as a string", _unit(0, ineffective="false"), "ineffective: expected true or false"),
    ("canMove as a string", _unit(0, canMove="yes"), "canMove: expected true or false"),
    ("effective unit below 50", _unit(0, currentStrength=40), "below the 50 an effective unit needs"),
    ("strength above full", _unit(0, currentStrength=150), "currentStrength: 150 is outside 0..100"),
    ("fullStrength not 100", _unit(0, fullStrength=200), "full strength 100"),
    ("a side with no units", _red_gone, "red has no unit on the map"),
    ("a side with every unit out", _red_out, "red has no unit on the map"),
    ("fog of war", lambda d: d["map"].update(fogOfWar=True), "fogOfWar is true"),
    ("fogOfWar as a string", lambda d: d["map"].update(fogOfWar="false"), "fogOfWar: expected true or false"),
    # item 4: numbers that would overflow to Infinity/NaN
    ("strength 1e308", _unit(0, currentStrength=1e308), "currentStrength: 1e+308 is outside"),
    ("lossPenalty 1e308", _score(lossPenalty=1e308), "score.lossPenalty: 1e+308 is outside"),
    ("cityScore -1e308", _score(cityScore=-1e308), "score.cityScore: -1e+308 is outside"),
    ("cityScore as a string", _score(cityScore="24"), "score.cityScore: expected a number"),
    # item 8: phases
    ("maxPhases 2**64", _score(maxPhases=2 ** 64), f"more than the {MAX_PHASES} allowed"),
    ("maxPhases 10**12", _score(maxPhases=10 ** 12), f"more than the {MAX_PHASES} allowed"),
    ("maxPhases a float", _score(maxPhases=4.5), "score.maxPhases: expected an integer"),
    ("maxPhases a boolean", _score(maxPhases=True), "score.maxPhases: expected an integer"),
    # item 9: map size
    ("hex at (199, 199)", _hex_at(199, 199), f"outside 0..{MAX_MAP_SIDE - 1}"),
    ("hex at (255, 255)", _hex_at(255, 255), f"outside 0..{MAX_MAP_SIDE - 1}"),
    ("hex at (32, 0)", _hex_at(MAX_MAP_SIDE, 0), f"outside 0..{MAX_MAP_SIDE - 1}"),
    ("x_offset a float", lambda d: d["map"]["hexes"][0].update(x_offset=1.0), "x_offset: expected an integer"),
    ("too many units", _many_units, f"more than the {MAX_UNITS} allowed"),
    # strict types
    ("terrain a list", lambda d: d["map"]["hexes"][0].update(terrain=["clear"]), "unknown terrain"),
    ("unit type a number", _unit(0, type=3), "unknown unit type 3"),
    ("faction a list", _unit(0, faction=["blue"]), "unknown faction"),
    ("hex a number", _unit(0, hex=7), "hex must be a hex name or null"),
    ("longName a number", _unit(0, longName=7), "units[0].longName: expected a string"),
    ("longName with a newline", _unit(0, longName="a\nb"), "holds control or unpaired characters"),
    ("city owner a number", lambda d: d["map"].update(initialCityOwnership=1), "initialCityOwnership"),
    # tracebacks of the issue, and values shortened
    ("hex name with a superscript digit", _unit(0, hex="hex-\u00b2-0"), "malformed hex name 'hex-\u00b2-0'"),
    ("hex name of 5000 digits", _unit(0, hex="hex-" + "1" * 5000 + "-0"), "malformed hex name"),
    ("a 10 MB terrain", lambda d: d["map"]["hexes"][0].update(terrain="x" * 10 ** 7), "unknown terrain 'xxx"),
    ("a 10 MB name", _unit(0, longName="x" * 10 ** 7), "a name of 10000000 characters"),
]


@pytest.mark.parametrize("case,change,expected", SCENARIO_CASES, ids=[c[0] for c in SCENARIO_CASES])
def test_bad_scenarios_get_one_line(tmp_path, case, change, expected):
    doc = sample()
    change(doc)
    with pytest.raises(ScenarioError) as info:
        load_scenario(write_json(tmp_path / "bad.scn", doc))
    message = one_line(info.value)
    assert message.startswith("bad") and expected in message


@pytest.mark.parametrize("content,expected", [
    (b'{"score": {"maxPhases": NaN}}', "NaN is not a JSON number"),
    (b'{"score": {"cityScore": Infinity}}', "Infinity is not a JSON number"),
    (b'{"score": {"cityScore": -Infinity}}', "-Infinity is not a JSON number"),
    (b'{"score": {"cityScore": 1e999}}', "too large for a double"),
    (b'{"score": {"maxPhases": ' + b"9" * 5000 + b"}}", "an integer of 5000 digits"),
    (b'{"name": "\\ud800"}', "lone surrogate"),
    (b'{"a": {"\\udfff": 1}}', "lone surrogate"),
], ids=["NaN", "Infinity", "-Infinity", "1e999", "5000 digits", "lone surrogate", "surrogate key"])
def test_strict_json(tmp_path, content, expected):
    path = tmp_path / "bad.scn"
    path.write_bytes(content)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert expected in one_line(info.value)


def test_what_is_allowed_still_loads(tmp_path):
    """The bounds' edges and ordinary oddities stay playable: a hex at (31, 31), maxPhases at
    its bound, an out unit below 50, a surrogate pair (an emoji) in a name."""
    doc = sample()
    doc["map"]["hexes"].append({"x_offset": MAX_MAP_SIDE - 1, "y_offset": MAX_MAP_SIDE - 1, "terrain": "clear"})
    doc["score"]["maxPhases"] = MAX_PHASES
    doc["units"][0].update(longName="A \U0001F600")
    doc["units"].append(dict(doc["units"][0], longName="out", currentStrength=10, hex=None, ineffective=True))
    path = tmp_path / "edge.scn"
    path.write_text(json.dumps(doc))  # ensure_ascii: the emoji is written as a surrogate pair
    assert "\\ud83d\\ude00" in path.read_text()
    sc = load_scenario(path)
    assert (sc.width, sc.height, sc.max_phases) == (MAX_MAP_SIDE, MAX_MAP_SIDE, MAX_PHASES)
    assert sc.units[0].name == "A \U0001F600" and sc.units[-1].hex == -1


def test_the_generator_and_the_grid_are_bounded():
    """``--size 10**9`` was a MemoryError; a grid past the bound is refused before its tables."""
    for size in (10 ** 9, MAX_MAP_SIDE + 1, 2, 3.5, "5", True):
        with pytest.raises(ScenarioError, match="the generator needs a board side L in 3..32"):
            generate(size, 0)
    assert generate(MAX_MAP_SIDE, 0).width == MAX_MAP_SIDE
    with pytest.raises(ValueError, match="at most 32 x 32"):
        HexGrid(199, 199)


# --- Only regular files, with the size cap enforced while reading ---------------------------------

def _fifo(tmp_path):
    path = tmp_path / "fifo"
    os.mkfifo(path)
    return str(path)


def _loaders():
    from atlatl_marl.learn.model_file import load_model

    return [("scenario", load_scenario), ("record", load_record), ("log", atlatl_log.import_log),
            ("model", load_model)]


def _finishes(call, seconds: float = 20.0):
    """Run ``call`` in a thread; return what it raised (a test fails when it blocks)."""
    outcome = []

    def run():
        try:
            call()
            outcome.append(None)
        except BaseException as exc:  # noqa: BLE001 - handed to the test
            outcome.append(exc)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(seconds)
    assert not thread.is_alive(), "the loader blocked"
    return outcome[0]


@pytest.mark.parametrize("special", ["fifo", "/dev/zero", "folder"])
@pytest.mark.parametrize("kind", ["scenario", "record", "log", "model"])
def test_only_regular_files_are_read(tmp_path, kind, special):
    """A FIFO blocked for ever and /dev/zero ate memory: both reported 0 bytes to getsize."""
    path = {"fifo": lambda: _fifo(tmp_path), "/dev/zero": lambda: "/dev/zero",
            "folder": lambda: str(tmp_path)}[special]()
    if not os.path.exists(path):
        pytest.skip(f"no {path} here")
    load = dict(_loaders())[kind]
    error = _finishes(lambda: load(path))
    assert error is not None
    assert "not a regular file" in one_line(error)
    assert atlatl_log.is_atlatl_log(path) is False


def test_the_size_cap_holds_while_reading():
    """/proc files say they are empty and are not: the cap is enforced on what is read."""
    path = "/proc/self/status"
    if not os.path.exists(path) or os.path.getsize(path) != 0:
        pytest.skip("no /proc file that hides its size")
    with pytest.raises(ReplayError, match="holds more than the 100 bytes allowed"):
        read_bytes(path, 100, ReplayError)
    assert len(read_bytes(path, 1 << 20, ReplayError)) > 100


# --- Records ------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def saved_record():
    return json.loads(dumps_record(record_game(generate(3, 0), "random", "random", 0, 1)))


def _decision(**fields):
    return lambda r: r["decisions"][0].update(fields)


RECORD_CASES = [
    ("action 2**64", _decision(action=2 ** 64), "decision 1: action 18446744073709551616 is outside 0..6"),
    ("action 2**200", _decision(action=2 ** 200), "is outside 0..6"),
    ("action -1", _decision(action=-1), "action -1 is outside 0..6"),
    ("action a string", _decision(action="3"), "has no integer 'action'"),
    ("action a float", _decision(action=1.0), "has no integer 'action'"),
    ("players a list", lambda r: r.update(players=["random", "random"]), "'players' must be an object"),
    ("players of a third side", lambda r: r.update(players={"green": "x"}), "its keys are blue and red"),
    ("player a number", lambda r: r.update(players={"blue": 5}), "players.blue: expected a string"),
    ("info a list", lambda r: r.update(info=[1]), "'info' must be an object"),
    ("final deleted", lambda r: r.pop("final"), "'final' is missing or not a object (a record cut short?)"),
    ("start deleted", lambda r: r.pop("start"), "'start' is missing"),
    ("width 10**9", lambda r: r.update(width=10 ** 9), f"'width' 1000000000 is outside 1..{MAX_MAP_SIDE}"),
    ("num_actions 8", lambda r: r.update(num_actions=8), "'num_actions' must be 7 or 19"),
    ("version true", lambda r: r.update(version=True), "record version True"),
    ("name a number", lambda r: r.update(name=5), "'name': expected a string"),
    ("name with a newline", lambda r: r.update(name="a\nb"), "holds control or unpaired characters"),
    ("a 10 MB kind", _decision(kind="k" * 10 ** 7), "recorded kind='kkk"),
    ("maxPhases 2**64 inside", lambda r: r["scenario"]["score"].update(maxPhases=2 ** 64), "bad scenario in record"),
    ("strength as a string inside", lambda r: r["scenario"]["units"][0].update(ineffective="false"),
     "ineffective: expected true or false"),
]


@pytest.mark.parametrize("case,change,expected", RECORD_CASES, ids=[c[0] for c in RECORD_CASES])
def test_bad_records_get_one_line(tmp_path, saved_record, case, change, expected):
    record = copy.deepcopy(saved_record)
    replay_record(copy.deepcopy(record))  # the untouched record replays
    change(record)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(record))
    with pytest.raises(ReplayError) as info:
        replay_record(load_record(path), "bad.json")
    message = one_line(info.value)
    assert message.startswith("bad.json: ") and expected in message


def test_a_lone_surrogate_in_a_record_name_leaves_nothing_behind(tmp_path, saved_record):
    """The record is refused in one line, and no page or temporary file is written."""
    from atlatl_marl.cli.replay import run

    folder = tmp_path / "in"
    folder.mkdir()
    path = folder / "game.json"
    path.write_text(json.dumps(dict(saved_record, name="\ud800x")))  # json escapes it: \ud800
    args = type("Args", (), {"record": str(path), "output": None, "check": False, "game": 0,
                             "save_record": None})()
    with pytest.raises(ReplayError) as info:
        run(args)
    assert "lone surrogate" in one_line(info.value)
    assert sorted(os.listdir(folder)) == ["game.json"]
    with pytest.raises(UnicodeEncodeError):
        atomic_write_text(folder / "out.txt", "\ud800")  # text that is not UTF-8 writes nothing
    assert sorted(os.listdir(folder)) == ["game.json"]


def test_a_record_still_saves_loads_and_replays(tmp_path, saved_record):
    path = tmp_path / "ok.json"
    save_record(saved_record, path)
    assert math.isfinite(replay_record(load_record(path)).score)


# --- Atlatl logs ----------------------------------------------------------------------------------

def write_log(path, messages: list[dict], raw: dict[int, str] | None = None) -> str:
    """An Atlatl log of ``messages``; ``raw`` replaces message i's JSON text."""
    lines = ["replayData = ["]
    for i, m in enumerate(messages):
        lines.append("'" + (raw or {}).get(i, json.dumps(m)) + "',")
    lines.append("]")
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def _first_observation(messages) -> int:
    return next(i for i, m in enumerate(messages) if m["type"] == "observation"
                and not m["observation"]["status"].get("setupMode"))


def _status(**fields):
    def change(messages):
        messages[_first_observation(messages)]["observation"]["status"].update(fields)
    return change


def _log_unit(k, **fields):
    def change(messages):
        messages[_first_observation(messages)]["observation"]["units"][k].update(fields)
    return change


def _shared_hex(messages):
    units = messages[_first_observation(messages)]["observation"]["units"]
    units[1]["hex"] = units[0]["hex"]


def _on_water(messages):
    units = messages[_first_observation(messages)]["observation"]["units"]
    units[0]["hex"] = "hex-3-0"  # water in solver4x4


LOG_CASES = [
    ("phaseCount 10**12", _status(phaseCount=10 ** 12), f"status.phaseCount: expected an integer in 0..{MAX_PHASES}"),
    ("phaseCount a string", _status(phaseCount="0"), "status.phaseCount"),
    ("score a string", _status(score="0"), "status.score: expected a number"),
    ("onMove a number", _status(onMove=1), "status.onMove: expected blue or red"),
    ("setupMode a string", _status(setupMode="false"), "status.setupMode: expected true or false"),
    ("cityOwner a list", _status(cityOwner=["x"]), "status.cityOwner: expected an object"),
    ("strength a string", _log_unit(0, currentStrength="100"), "currentStrength: expected a finite number"),
    ("strength above full", _log_unit(0, currentStrength=101), "currentStrength: expected a finite number"),
    ("ineffective a string", _log_unit(0, ineffective="false"), "ineffective: expected true or false"),
    ("hex a number", _log_unit(0, hex=3), "hex: expected a hex name or null"),
    ("an unknown unit", _log_unit(0, longName="nobody"), "'red nobody' is not a unit of the scenario"),
    # item 6: the start positions taken from the first observation are checked
    ("two units on one hex at the start", _shared_hex, "two units on hex-0-1"),
    ("a unit on water at the start", _on_water, "where a infantry cannot be"),
]


@pytest.mark.parametrize("case,change,expected", LOG_CASES, ids=[c[0] for c in LOG_CASES])
def test_bad_logs_get_one_line(tmp_path, case, change, expected):
    messages = atlatl_log.read_log(LOG)
    change(messages)
    with pytest.raises(ReplayError) as info:
        atlatl_log.import_log(write_log(tmp_path / "bad.js", messages))
    message = one_line(info.value)
    assert message.startswith("bad.js") and expected in message


@pytest.mark.parametrize("number,expected", [("1e999", "too large for a double"), ("NaN", "NaN is not a JSON"),
                                             ("9" * 5000, "an integer of 5000 digits")])
def test_log_numbers_json_cannot_hold(tmp_path, number, expected):
    """``phaseCount`` 1e999 was an OverflowError traceback."""
    messages = atlatl_log.read_log(LOG)
    i = _first_observation(messages)
    text = json.dumps(messages[i]).replace('"phaseCount": 0', f'"phaseCount": {number}')
    assert number in text
    with pytest.raises(ReplayError) as info:
        atlatl_log.import_log(write_log(tmp_path / "bad.js", messages, {i: text}))
    assert expected in one_line(info.value) and f"line {i + 2}" in str(info.value)


def test_the_sample_log_still_imports(tmp_path):
    messages = atlatl_log.read_log(LOG)
    record, checked = atlatl_log.import_log(write_log(tmp_path / "ok.js", messages))
    assert checked > 0 and math.isfinite(record["final"]["score"])


# --- Model files ----------------------------------------------------------------------------------

TINY_CONFIG = {"algo": "dqn", "observation": "global", "obs_shape": [18, 3, 3], "frame_stack": 1, "n_actions": 7,
               "net": "small", "net_arch": [8], "activation": "relu",
               "extractor_kwargs": {"features_dim": 8, "channels": 4, "layers": 1}, "masked": False,
               "interface": "paper"}


@pytest.fixture(scope="module")
def tiny_weights():
    import torch

    from atlatl_marl.learn.model_file import build_network

    torch.manual_seed(0)
    return {k: v.clone() for k, v in build_network(TINY_CONFIG).state_dict().items()}


def save_tiny(path, weights, config=None) -> str:
    from atlatl_marl.learn.model_file import save_model

    save_model(path, weights, config or TINY_CONFIG)
    return str(path)


def _kwargs(**fields):
    return lambda c, w: c["extractor_kwargs"].update(fields)


def _config(**fields):
    return lambda c, w: c.update(fields)


def _nan_weight(c, w):
    key = next(iter(w))
    w[key] = w[key].clone()
    w[key].view(-1)[0] = float("nan")


MODEL_CASES = [
    ("features_dim 10**9", _kwargs(features_dim=10 ** 9), "extractor_kwargs.features_dim 1000000000"),
    ("layers 10**6", _kwargs(layers=10 ** 6), "extractor_kwargs.layers 1000000"),
    ("channels 10**9", _kwargs(channels=10 ** 9), "extractor_kwargs.channels"),
    ("column_parity 2", _kwargs(column_parity=2), "extractor_kwargs.column_parity"),
    ("features_dim a boolean", _kwargs(features_dim=True), "extractor_kwargs.features_dim True"),
    ("an unknown kwarg", _kwargs(width=3), "bad extractor_kwargs"),
    ("net_arch 10**9 wide", _config(net_arch=[10 ** 9]), "bad net_arch"),
    ("net_arch 10**6 deep", _config(net_arch=[8] * 10 ** 6), "bad net_arch"),
    ("frame_stack 10**6", _config(frame_stack=10 ** 6), "bad frame_stack"),
    ("obs_shape 10**6 wide", _config(obs_shape=[18, 3, 10 ** 6]), "bad obs_shape"),
    ("obs_shape of floats", _config(obs_shape=[18.0, 3, 3]), "bad obs_shape"),
    ("n_actions 8", _config(n_actions=8), "bad n_actions 8"),
    ("masked a string", _config(masked="false"), "masked must be true or false"),
    ("net a list", _config(net=["small"]), "net must be a string"),
    # within every bound, but asking for far more than the file holds: refused before building
    ("a config of 5e9 weights", lambda c, w: (c.update(obs_shape=[1024, 32, 32], net_arch=[4096] * 16),
                                              c["extractor_kwargs"].update(features_dim=4096, channels=1024,
                                                                           layers=64)),
     "weights do not fit the network its config describes"),
    ("a weight missing", lambda c, w: w.pop(next(iter(w))), "weights do not fit the network its config describes (missing"),
    ("a NaN weight", _nan_weight, "holds NaN or infinity"),
]


@pytest.mark.parametrize("case,change,expected", MODEL_CASES, ids=[c[0] for c in MODEL_CASES])
def test_bad_model_files_get_one_line(tmp_path, monkeypatch, tiny_weights, case, change, expected):
    from atlatl_marl.learn import model_file
    from atlatl_marl.learn.model_file import ModelError, load_model

    config, weights = copy.deepcopy(TINY_CONFIG), dict(tiny_weights)
    change(config, weights)
    path = save_tiny(tmp_path / "bad.pt", weights, config)
    built = []  # the device of every network built while loading

    def build(c):
        net = real_build(c)
        built.extend({p.device.type for p in net.parameters()})
        return net

    real_build = model_file.build_network
    monkeypatch.setattr(model_file, "build_network", build)
    with pytest.raises(ModelError) as info:
        load_model(path)
    # refused before a byte is allocated: 5e9 weights would not fit in memory
    assert set(built) <= {"meta"}, f"built a network on {built} before refusing the file"
    message = one_line(info.value)
    assert message.startswith("bad.pt: ") and expected in message


def _board(size):
    return Game(generate(size, 0)).new_initial_state()


def _nineteen_actions():
    doc = sample("solver4x4.scn")
    return Game(scenario_from_dict(doc)).new_initial_state()


@pytest.mark.parametrize("state,expected", [
    (lambda: _board(4), "observations of 18 x 3 x 3, this 4 x 4 board gives 18 x 4 x 4"),
    (lambda: _nineteen_actions(), "the model has 7 actions, this game 19"),
], ids=["another board size", "a 19-action scenario"])
def test_a_model_on_a_board_it_does_not_fit(tmp_path, tiny_weights, state, expected):
    """A global model at another size was a traceback; a 7-action model on a 19-action scenario
    played silently."""
    from atlatl_marl.learn.model_file import ModelError
    from atlatl_marl.learn.model_policy import ModelPolicy

    policy = ModelPolicy(save_tiny(tmp_path / "tiny.pt", tiny_weights))
    assert 0 <= policy.act(_board(3)) < 7  # the board it was made for
    with pytest.raises(ModelError) as info:
        policy.act(state())
    assert expected in one_line(info.value)


# --- The env's step -------------------------------------------------------------------------------

@pytest.mark.parametrize("action,error,expected", [
    (2 ** 64, ValueError, "action 18446744073709551616 is outside the action space 0..6"),
    (-1, ValueError, "action -1 is outside"),
    (7, ValueError, "action 7 is outside"),
    ("3", TypeError, "got str '3'"),
    (1.9, TypeError, "got float 1.9"),
    (1.0, TypeError, "got float 1.0"),
    (True, TypeError, "got bool True"),
    (np.float64(2), TypeError, "got float64"),
    (None, TypeError, "got NoneType None"),
], ids=["2**64", "-1", "7", "'3'", "1.9", "1.0", "True", "np.float64", "None"])
def test_raw_env_step_refuses_what_is_not_an_action(action, error, expected):
    from atlatl_marl.envs.aec import raw_env

    env = raw_env(size=3)
    env.reset(seed=0)
    before = (env.game_state.unit_on_move, env.game_state.score, env.agent_selection)
    with pytest.raises(error) as info:
        env.step(action)
    assert expected in str(info.value) and "\n" not in str(info.value)
    assert (env.game_state.unit_on_move, env.game_state.score, env.agent_selection) == before
    env.step(np.int64(0))  # numpy integers (what spaces sample) still play
    env.step(np.array([0]))


# --- Messages -----------------------------------------------------------------------------------

@pytest.mark.parametrize("value", ["x" * 10 ** 7, list(range(10 ** 6)), {str(i): i for i in range(10 ** 5)},
                                   2 ** 100000, "a\nb\x00c\ud800", b"\xff" * 1000],
                         ids=["10 MB string", "long list", "big dict", "huge int", "control characters", "bytes"])
def test_shown_values_are_short_and_one_line(value):
    text = shown(value)
    assert len(text) <= MAX_SHOWN_CHARS + 20 and text.isprintable()


@pytest.mark.slow
def test_cli_prints_one_line_for_a_fifo_and_a_huge_size(tmp_path):
    """Through the command line: exit 2, one line, no traceback, promptly."""
    fifo = _fifo(tmp_path)
    for args in (["replay", fifo, "--check"], ["pit", "--size", str(10 ** 9), "--games", "1"]):
        proc = subprocess.run([sys.executable, "-m", "atlatl_marl", *args], capture_output=True, text=True,
                              timeout=300, cwd=os.path.dirname(HERE))
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr


# --- Fuzzers ------------------------------------------------------------------------------------

HOSTILE = [None, True, False, "false", "", "hex-\u00b2-0", "hex-99-99", "hex-0-0", "x" * 300, "\ud800", -1, 0, 1,
           49.9, 50, 100.0001, 2 ** 64, 10 ** 12, 1e308, -1e308, 4.5, [], {}, [1, 2], {"a": 1}]


#: Fields whose checks the fuzzers aim at (half the mutations pick one of them when there is one).
AIMED = {"currentStrength", "fullStrength", "ineffective", "canMove", "hex", "type", "faction", "longName",
         "maxPhases", "cityScore", "lossPenalty", "fogOfWar", "initialCityOwnership", "x_offset", "y_offset",
         "terrain", "action", "unit", "players", "final", "start", "name", "width", "height", "num_actions",
         "phaseCount", "score", "onMove", "setupMode", "isTerminal", "cityOwner", "obs_shape", "frame_stack",
         "n_actions", "net_arch", "features_dim", "channels", "layers", "column_parity", "masked", "net"}


def _slots(doc):
    """Every (container, key) of a JSON document, in a fixed order."""
    out = []
    if isinstance(doc, dict):
        for k in list(doc):
            out.append((doc, k))
            out.extend(_slots(doc[k]))
    elif isinstance(doc, list):
        for i in range(len(doc)):
            out.append((doc, i))
            out.extend(_slots(doc[i]))
    return out


def mutate(doc, data, rounds=3):
    """Replace or delete up to ``rounds`` values anywhere in ``doc``, drawn by hypothesis."""
    for _ in range(data.draw(st.integers(1, rounds))):
        slots = _slots(doc)
        aimed = [slot for slot in slots if slot[1] in AIMED]
        if aimed and data.draw(st.booleans()):
            slots = aimed
        if not slots:
            return
        container, key = slots[data.draw(st.integers(0, len(slots) - 1))]
        if data.draw(st.integers(0, 4)) == 0 and isinstance(container, dict):
            del container[key]
        else:
            container[key] = copy.deepcopy(data.draw(st.sampled_from(HOSTILE)))  # HOSTILE stays as it is


def play_out(game: Game, seed: int) -> float:
    """Play a game with random legal actions to its end; return the finite final score."""
    rng = np.random.default_rng(seed)
    state = game.new_initial_state()
    assert math.isfinite(game.score_limit())
    for _ in range(200_000):
        if state.is_terminal():
            break
        legal = np.flatnonzero(state.legal_action_mask())
        state.apply_action(int(rng.choice(legal)))
        assert math.isfinite(state.score)
    assert state.is_terminal()
    return state.score


def valid_scenario(sc) -> None:
    on_map = [u.hex for u in sc.units if u.hex >= 0]
    assert len(on_map) == len(set(on_map)) and 1 <= sc.max_phases <= MAX_PHASES
    assert sc.width <= MAX_MAP_SIDE and sc.height <= MAX_MAP_SIDE
    assert all(0 <= u.strength <= rules.FULL_STRENGTH for u in sc.units)
    assert all(u.strength >= rules.INEFFECTIVE_BELOW for u in sc.units if u.hex >= 0)
    assert {u.faction for u in sc.units if u.hex >= 0} == {rules.BLUE, rules.RED}
    assert math.isfinite(sc.city_score) and math.isfinite(sc.loss_penalty)


@FUZZ
@given(name=st.sampled_from(SAMPLE_FILES), data=st.data())
def test_fuzzed_scenarios_load_or_get_one_line(tmp_path, name, data):
    doc = sample(name)
    mutate(doc, data)
    path = tmp_path / "fuzzed.scn"
    path.write_text(json.dumps(doc))
    try:
        sc = load_scenario(path)
    except AtlatlError as exc:
        one_line(exc)
        return
    valid_scenario(sc)
    assert math.isfinite(play_out(Game(sc), 0))


@FUZZ
@given(data=st.data())
def test_fuzzed_records_replay_or_get_one_line(tmp_path, saved_record, data):
    record = copy.deepcopy(saved_record)
    mutate(record, data)
    path = tmp_path / "fuzzed.json"
    path.write_text(json.dumps(record))
    try:
        state = replay_record(load_record(path), "fuzzed.json")
    except AtlatlError as exc:
        one_line(exc)
        return
    assert state.is_terminal() and math.isfinite(state.score)


@settings(max_examples=min(EXAMPLES, 30), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzzed_logs_import_or_get_one_line(tmp_path, data):
    messages = atlatl_log.read_log(LOG)
    target = messages[data.draw(st.integers(0, min(len(messages) - 1, 6)))]  # the scenario and the start
    mutate(target, data, rounds=2)
    try:
        record, _ = atlatl_log.import_log(write_log(tmp_path / "fuzzed.js", messages))
    except AtlatlError as exc:
        one_line(exc)
        return
    assert math.isfinite(record["final"]["score"])


@FUZZ
@given(data=st.data())
def test_fuzzed_model_configs_load_or_get_one_line(tmp_path, tiny_weights, data):
    import torch

    from atlatl_marl.learn.model_file import load_model

    config = copy.deepcopy(TINY_CONFIG)
    mutate(config, data, rounds=2)
    for key in TINY_CONFIG:  # save_model needs every key; a deleted one comes back hostile
        config.setdefault(key, copy.deepcopy(data.draw(st.sampled_from(HOSTILE))))
    path = save_tiny(tmp_path / "fuzzed.pt", tiny_weights, config)
    try:
        net, loaded = load_model(path)
    except AtlatlError as exc:
        one_line(exc)
        return
    with torch.no_grad():
        out = net(torch.zeros(1, *loaded["obs_shape"]))
    assert out.shape == (1, loaded["n_actions"]) and bool(torch.isfinite(out).all())


# === Runs, sweeps, long commands and output (docs/reliability.md, second part) =====================
#
# The cases of issue 14 that are not about a loader: runs addressed by their folder, damaged runs,
# sweep cells of other settings, one sweep a folder, killed sweeps, Ctrl-C, strict JSON out,
# nothing overwritten without asking, rewards that sum to the engine's score.

# --- damaged runs, conflicting options, folders that are files: one line each --------------------

RESUMABLE = ["train", "--preset", "lockstep", "--size", "3", "--obs", "local", "--envs", "4", "--steps", "400", "--learning-starts", "50",
             "--checkpoint-every", "200", "--eval-every", "0", "--eval-games", "0", "--no-tensorboard",
             "--no-progress", "--threads", "1"]


@pytest.fixture(scope="module")
def checkpointed_run(tmp_path_factory):
    """A run killed after its first checkpoint: the files as such a run leaves them."""
    from atlatl_marl.cli import main

    out = str(tmp_path_factory.mktemp("resumable") / "run")
    assert main(RESUMABLE + ["--out", out]) == 0
    os.remove(os.path.join(out, MODEL_FILE))
    return out


def _cut(path: str) -> None:
    with open(path, "rb") as f:
        data = f.read()
    with open(path, "wb") as f:
        f.write(data[: len(data) // 2])


def _edit_state(run: str, change) -> None:
    """Write the latest checkpoint back with its saved run state replaced by ``change(state)``."""
    import torch

    from atlatl_marl.learn.checkpoints import Checkpointer

    checkpointer = Checkpointer(run)
    path = os.path.join(checkpointer.dir, checkpointer.latest()["checkpoint"])
    payload = torch.load(path, weights_only=True)
    payload["extra"] = json.dumps(change(json.loads(payload["extra"])))
    torch.save(payload, path)


DAMAGE = [
    ("run.json cut short", lambda d: _cut(os.path.join(d, RUN_FILE))),
    ("run.json a list", lambda d: open(os.path.join(d, RUN_FILE), "w").write("[1, 2]")),
    ("latest.json cut short", lambda d: _cut(os.path.join(d, CHECKPOINT_DIR, LATEST_FILE))),
    ("the checkpoint cut short", lambda d: _cut(os.path.join(
        d, CHECKPOINT_DIR, json.load(open(os.path.join(d, CHECKPOINT_DIR, LATEST_FILE)))["checkpoint"]))),
    ("a replay chunk cut short", lambda d: _cut(os.path.join(
        d, CHECKPOINT_DIR, json.load(open(os.path.join(d, CHECKPOINT_DIR, LATEST_FILE)))["chunks"][0]["file"]))),
    ("the checkpoint replaced by text", lambda d: open(os.path.join(
        d, CHECKPOINT_DIR, json.load(open(os.path.join(d, CHECKPOINT_DIR, LATEST_FILE)))["checkpoint"]), "w").write("x")),
    ("a counter of its state a word", lambda d: _edit_state(d, lambda state: {**state, "teacher_updates": "many"})),
    ("a counter of its state below zero", lambda d: _edit_state(d, lambda state: {**state, "next_checkpoint": -5})),
    ("a counter of its state past any run's", lambda d: _edit_state(d, lambda state: {**state, "wall_seconds": 1e300})),
    ("a count of its state a fraction", lambda d: _edit_state(d, lambda state: {**state, "teacher_round": 2.5})),
    ("its state a list", lambda d: _edit_state(d, lambda state: [state])),
]


@pytest.mark.slow
@pytest.mark.parametrize("case,damage", DAMAGE, ids=[c for c, _ in DAMAGE])
def test_resuming_a_damaged_run_is_one_line(checkpointed_run, tmp_path, capsys, case, damage):
    import shutil

    from atlatl_marl.cli import main

    run = str(tmp_path / "copy")
    shutil.copytree(checkpointed_run, run)
    damage(run)
    capsys.readouterr()
    assert main(["train", "--resume", "--out", run, "--threads", "1", "--no-progress"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()  # (the tiny run's few-updates warning may come first)
    errors = [line for line in lines if line.startswith("atlatl train: error: ")]
    assert len(errors) == 1 and errors[0] == lines[-1] and "damaged" in errors[0] and run in errors[0]


@pytest.mark.slow
def test_resume_refuses_options_that_change_the_run(checkpointed_run, capsys):
    from atlatl_marl.cli import main

    assert main(["train", "--resume", "--out", checkpointed_run, "--steps", "900", "--threads", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--steps 900 was given (the run's: 400)" in err and "\n" not in err


def test_out_naming_a_file_is_one_line(tmp_path, capsys):
    from atlatl_marl.cli import main

    target = tmp_path / "file"
    target.write_text("x")
    assert main(RESUMABLE + ["--out", str(target)]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


@pytest.mark.parametrize("flag,value,message", [
    ("--gamma", "2", "must be at most 1.0"), ("--lr", "nan", "must be a finite number"),
    ("--envs", "5000", "must be at most 1024"), ("--final-eps", "-0.5", "must be at least 0.0"),
])
def test_numbers_out_of_their_bounds_are_refused(flag, value, message, capsys):
    from atlatl_marl.cli import main

    with pytest.raises(SystemExit):
        main(["train", flag, value])
    assert message in capsys.readouterr().err


@pytest.mark.slow
def test_resume_works_on_the_folder_given(tmp_path):
    """A copied run resumes in the copy: the original's files are left as they were."""
    import shutil

    from atlatl_marl.cli import main

    original, copy = str(tmp_path / "original"), str(tmp_path / "copy")
    options = ["train", "--preset", "lockstep", "--size", "3", "--obs", "local", "--envs", "4", "--steps", "400", "--learning-starts", "50",
               "--checkpoint-every", "100", "--eval-every", "0", "--eval-games", "0", "--no-tensorboard",
               "--no-progress", "--threads", "1"]
    assert main(options + ["--out", original]) == 0
    shutil.copytree(original, copy)
    os.remove(os.path.join(copy, MODEL_FILE))
    before = os.stat(os.path.join(original, MODEL_FILE)).st_mtime_ns
    assert main(["train", "--resume", "--out", copy, "--threads", "1", "--no-progress"]) == 0
    assert os.path.exists(os.path.join(copy, MODEL_FILE))
    assert os.stat(os.path.join(original, MODEL_FILE)).st_mtime_ns == before
    assert json.load(open(os.path.join(copy, METADATA_FILE)))["resumes"] == 1


# --- cells made with other settings, one sweep a folder, workers that die with the sweep ---------

EVAL_ONLY = ["--levels", "3", "--models", "rule-based,random", "--no-progress"]
#: A sweep that trains two small models: long enough to kill it while its workers train.
TRAINING_SWEEP = ["--levels", "3,4", "--models", "local", "--train-steps", "100000", "--eval-games", "20",
                  "--net", "small", "--seed", "3", "--no-progress"]


def _scores(out) -> dict:
    result = {}
    for path in sorted(glob.glob(os.path.join(out, "scores", "*.npz"))):
        with np.load(path) as data:
            result[os.path.basename(path)] = data["scores"].copy()
    return result


def _main(out, *argv) -> int:
    from atlatl_marl.cli import main

    return main(["sweep", "--out", str(out), *EVAL_ONLY, *argv])


@pytest.mark.slow
def test_cells_made_with_other_settings_are_refused_or_recomputed(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert _main(out, "--eval-games", "20", "--seed", "0") == 0
    made = _scores(out)
    capsys.readouterr()
    assert _main(out, "--eval-games", "500", "--seed", "7") == 2
    err = capsys.readouterr().err.strip()
    assert "was made with other settings: games=20 (this sweep: 500)" in err and "--force" in err and "\n" not in err
    assert _scores(out).keys() == made.keys() and all(np.array_equal(made[k], _scores(out)[k]) for k in made)
    assert _main(out, "--eval-games", "20", "--seed", "0") == 0  # the same settings reuse the cells
    assert all(np.array_equal(made[k], _scores(out)[k]) for k in made)
    assert _main(out, "--eval-games", "500", "--seed", "7", "--force") == 0
    assert all(len(v) == 500 for v in _scores(out).values())


@pytest.mark.slow
def test_a_training_cell_of_other_settings_is_refused(tmp_path, capsys):
    from atlatl_marl.cli import main

    argv = ["sweep", "--out", str(tmp_path / "sweep"), "--levels", "3", "--models", "local", "--train-steps", "200",
            "--eval-games", "20", "--net", "small", "--seed", "3", "--no-progress"]
    assert main(argv) == 0
    capsys.readouterr()
    argv[argv.index("--train-steps") + 1] = "300"
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "was trained with other settings: steps=200 (this sweep: 300)" in err
    # a cell trained before a setting existed was trained at that setting's default, and is reused
    run_path = tmp_path / "sweep" / "models" / "local-L3" / RUN_FILE
    argv[argv.index("--train-steps") + 1] = "200"
    saved = json.loads(run_path.read_text())
    del saved["imitation"]
    run_path.write_text(json.dumps(saved))
    assert main(argv) == 0
    saved["exploration_final_eps"] = 0.5
    run_path.write_text(json.dumps(saved))
    assert main(argv) == 2
    assert "exploration_final_eps=0.5 (this sweep: 0.01)" in capsys.readouterr().err


def test_an_existing_file_as_out_is_one_line(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("x")
    assert _main(target) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads processes from /proc")
def test_a_killed_sweep_takes_its_workers_with_it_and_holds_its_folder(tmp_path):
    out = tmp_path / "sweep"
    proc = subprocess.Popen([sys.executable, "-m", "atlatl_marl", "sweep", "--out", str(out), *TRAINING_SWEEP,
                             "--workers", "2"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env=dict(os.environ, PYTHONPATH=os.path.dirname(HERE)))
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and len(glob.glob(os.path.join(out, "models", "*", "run.json"))) < 2:
            time.sleep(0.2)
        workers = child_pids(proc.pid)
        assert len(workers) >= 2, "the sweep's workers did not start"
        from atlatl_marl.cli import main

        assert main(["sweep", "--out", str(out), *TRAINING_SWEEP]) == 2  # a second sweep on the folder is refused
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.2)
        assert not any(_alive(w) for w in workers), "workers outlived the killed sweep"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


# --- Ctrl-C ends every long command within a second or two ---------------------------------------

LONG_COMMANDS = {
    "pit": ["pit", "--size", "12", "--games", "10000000", "--no-progress"],
    "pit, 2 workers": ["pit", "--size", "12", "--games", "10000000", "--workers", "2", "--no-progress"],
    "train": ["train", "--preset", "lockstep", "--size", "5", "--obs", "local", "--steps", "10000000", "--envs", "8", "--no-progress",
              "--no-tensorboard", "--threads", "1", "--eval-every", "0", "--eval-games", "0"],
    # one compiled search of a million rollouts: before its calls were cut into parts of a few
    # milliseconds (policies.search.policy.run_in_chunks) each ran on 60 s after SIGINT
    "pit, mcts:rollouts=1000000": ["pit", "--size", "8", "--blue", "mcts:rollouts=1000000", "--red", "pass-agg",
                                   "--games", "4", "--no-progress"],
    "pit, flat-mc:rollouts=1000000": ["pit", "--size", "8", "--blue", "flat-mc:rollouts=1000000", "--red",
                                      "pass-agg", "--games", "4", "--no-progress"],
    "pit, mcts:ms=600000": ["pit", "--size", "8", "--blue", "mcts:ms=600000", "--red", "pass-agg", "--games", "4",
                            "--no-progress"],
    "league, 1 worker, searches": ["league", "--size", "8", "--policies", "mcts:rollouts=1000000,flat-mc:rollouts=1000000",
                                   "--games", "2", "--workers", "1", "--no-progress"],
    "train, flat-mc teacher in this process": ["train", "--size", "8", "--teacher", "flat-mc:rollouts=1000000",
                                               "--teacher-workers", "0", "--no-progress", "--no-tensorboard",
                                               "--threads", "1"],
    "train, flat-mc teacher in a worker": ["train", "--size", "8", "--teacher", "flat-mc:rollouts=1000000",
                                           "--teacher-workers", "1", "--no-progress", "--no-tensorboard",
                                           "--threads", "1"],
}


def _cpu_seconds(pid: int) -> float:
    """CPU seconds (user and system) that process ``pid`` and its live children have used (from
    /proc): how far into its work a process is, whatever the machine's load."""
    total = 0.0
    for p in [pid, *child_pids(pid)]:
        try:
            with open(f"/proc/{p}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return total


#: CPU seconds a long command has used when it is interrupted: past its imports, into the work.
INTO_THE_WORK_CPU_S = 6.0
#: Only a guard against a hang: a command that handles Ctrl-C stops within a second or two.
STOP_GUARD_S = 60
#: CPU seconds a command may spend between Ctrl-C and its exit (the interpreter's teardown included).
STOP_CPU_S = 3.0


@pytest.mark.slow
@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads processes from /proc")
@pytest.mark.parametrize("name", list(LONG_COMMANDS))
def test_ctrl_c_stops_a_long_command_at_once(name, tmp_path):
    argv = list(LONG_COMMANDS[name])
    if argv[0] in ("train", "league"):
        argv += ["--out", str(tmp_path / "run")]
    proc = subprocess.Popen([sys.executable, "-m", "atlatl_marl", *argv], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                            env=dict(os.environ, PYTHONPATH=os.path.dirname(HERE)))
    try:
        # well into the work (imports and the first games or updates), measured in the command's
        # own CPU time so that a loaded machine only makes the wait longer
        while proc.poll() is None and _cpu_seconds(proc.pid) < INTO_THE_WORK_CPU_S:
            time.sleep(0.1)
        assert proc.poll() is None, proc.stderr.read()
        used = _cpu_seconds(proc.pid)
        proc.send_signal(signal.SIGINT)
        guard = time.monotonic() + STOP_GUARD_S
        while time.monotonic() < guard:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                proc.returncode = os.waitstatus_to_exitcode(status)
                break
            time.sleep(0.05)
        assert proc.returncode is not None, f"{name} did not stop"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = proc.stderr.read()
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err, err
    # at once: the work done after Ctrl-C (the command's and its reaped workers' CPU time) is small
    stopping = usage.ru_utime + usage.ru_stime - used
    assert stopping < STOP_CPU_S, f"{name} used {stopping:.1f} CPU s to stop"


@pytest.mark.parametrize("units,owner", [
    ([("inf", "red", 0, 0)], rules.NEUTRAL),           # blue has no unit: its phases end at once
    ([("inf", "red", 0, 0), ("inf", "blue", 2, 0)], rules.RED),  # ... and a city red owns from the start
    ([("inf", "blue", 0, 0)], rules.NEUTRAL),
])
def test_rewards_sum_to_the_engine_score_whatever_reset_plays(units, owner):
    """Points scored while reset() sets up the start reach the rewards too."""
    sc = make_scenario(["#.#"], units, max_phases=6, initial_city_owner=owner)
    e = atlatl_marl.env(scenario=sc)
    e.reset()
    totals = {a: 0.0 for a in e.possible_agents}
    rng = np.random.default_rng(0)
    for agent in e.agent_iter():
        obs, reward, term, trunc, _ = e.last()
        totals[agent] += reward
        e.step(None if term or trunc else int(rng.choice(np.flatnonzero(obs["action_mask"]))))
    score = e.unwrapped.game_state.score
    assert score != 0
    assert totals["blue"] == pytest.approx(score) and totals["red"] == pytest.approx(-score)


def test_recording_into_a_folder_of_records_is_refused_unless_asked(tmp_path, capsys):
    folder = tmp_path / "games"
    options = ["pit", "--size", "3", "--games", "3", "--record", str(folder)]
    assert main(options) == 0
    assert sorted(p.name for p in folder.iterdir()) == [f"game-00000{i}.json" for i in range(3)]
    capsys.readouterr()
    before = (folder / "game-000000.json").read_bytes()
    assert main(["pit", "--size", "3", "--games", "2", "--seed", "5", "--record", str(folder)]) == 2
    err = capsys.readouterr().err.strip()
    assert "already holds 3 game record(s)" in err and "--overwrite" in err and "\n" not in err
    assert (folder / "game-000000.json").read_bytes() == before and len(list(folder.iterdir())) == 3
    (folder / "notes.txt").write_text("mine")
    assert main(["pit", "--size", "3", "--games", "2", "--seed", "5", "--record", str(folder), "--overwrite"]) == 0
    assert sorted(p.name for p in folder.iterdir()) == ["game-000000.json", "game-000001.json", "notes.txt"]


def test_pit_json_is_strict_json(capsys):
    assert main(["pit", "--size", "3", "--games", "5", "--json"]) == 0
    out = capsys.readouterr().out
    json.loads(out, parse_constant=lambda name: pytest.fail(f"{name} in the JSON"))


def test_a_non_finite_result_is_one_line_not_invalid_json(monkeypatch, capsys):
    import numpy as np

    import importlib

    pit_module = importlib.import_module("atlatl_marl.play.pit")  # the module, not the function
    real = pit_module.PitResult.summary
    monkeypatch.setattr(pit_module.PitResult, "summary", lambda self: {**real(self), "mean": float(np.inf)})
    assert main(["pit", "--size", "3", "--games", "5", "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "not finite" in captured.err


@pytest.mark.parametrize("argv,message", [
    (["train", "--seed", "-5"], "must be at least 0"),
    (["train", "--seed", str(2**40)], "must be at most"),
    (["sweep", "--seed", "-1"], "must be at least 0"),
])
def test_seeds_out_of_range_are_refused_by_the_parser(argv, message, capsys):
    with pytest.raises(SystemExit):
        main(argv)
    assert message in capsys.readouterr().err


def test_replay_never_writes_its_page_over_the_game(tmp_path, capsys):
    assert main(["pit", "--size", "3", "--games", "1", "--record", str(tmp_path / "g")]) == 0
    game = tmp_path / "g" / "game-000000.json"
    before = game.read_bytes()
    assert main(["replay", str(game), "-o", str(game)]) == 2
    assert "would overwrite the game file" in capsys.readouterr().err
    assert game.read_bytes() == before


def test_a_sweep_without_its_plot_extra_stops_before_any_training(monkeypatch, tmp_path, capsys):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "matplotlib" else real(name, *a))
    assert main(["sweep", "--out", str(tmp_path / "s"), "--levels", "3", "--models", "local", "--no-progress"]) == 2
    assert "atlatl-marl[plot]" in capsys.readouterr().err
    assert not os.path.exists(tmp_path / "s" / "models")


@pytest.mark.parametrize("argv", [
    ["train", "--preset", "lockstep", "--size", "3", "--steps", "400", "--learning-starts", "50", "--envs", "4", "--out", "/proc/atlatl-x"],
    ["sweep", "--levels", "3", "--models", "rule-based", "--out", "/proc/atlatl-y"],
])
def test_a_folder_that_cannot_be_made_is_one_line(argv, capsys):
    if not os.path.isdir("/proc"):
        pytest.skip("needs /proc, where no folder can be made")
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "cannot make the" in err and "/proc/atlatl-" in err
