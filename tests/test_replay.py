"""Recorded games, exact replay, the HTML viewer (in headless Chromium) and rgb_array frames."""

from __future__ import annotations

import copy
import dataclasses
import json
import os
import re
import subprocess
import sys
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from atlatl_marl import cli, render
from atlatl_marl.engine import Game, rules
from atlatl_marl.engine.scenario import generate, load_scenario
from atlatl_marl.envs.aec import raw_env
from atlatl_marl.errors import AtlatlError
from atlatl_marl.play import ScenarioSource, pit, play_game
from atlatl_marl.replay import record as replay
from atlatl_marl.replay import recording, viewer
from browser import BROWSER_TIMEOUT_S, Browser
from conftest import REPO, load_script, make_scenario, sample_dir
from policies import make_policy

POLICY_PAIRS = [("pass-agg", "random"), ("random", "pass-agg"), ("random-uniform", "random"),
                ("pass-agg", "pass-agg")]
SAMPLE_FILES = ["2v1-5x5.scn", "3v3-3x3c.scn", "column-5x5-water.scn", "mobile-defense.scn",
                "harder.scn"]


def sample(name: str):
    d = sample_dir()
    if d is None:
        pytest.skip("no sample .scn folder")
    return load_scenario(os.path.join(d, name))


def played(game: Game, blue: str, red: str, seeds=(1, 2)):
    """Score and decision count of the game played directly (no recording)."""
    b, r = make_policy(blue, seed=seeds[0]), make_policy(red, seed=seeds[1])
    result = play_game(game.new_initial_state(), b, r)
    return result.score, result.decisions


def mobile_record():
    return recording.record_game(sample("mobile-defense.scn"), "pass-agg", "random", 1, 2)


# --- Recording and exact replay ---------------------------------------------------------------

@pytest.mark.parametrize("blue,red", POLICY_PAIRS)
@pytest.mark.parametrize("where", ["L3", "L5", "L8"] + SAMPLE_FILES)
def test_record_replays_exactly(where, blue, red, tmp_path):
    scenario = generate(int(where[1:]), 7) if where.startswith("L") else sample(where)
    game = Game(scenario)
    record = recording.record_game(game, blue, red, 1, 2)
    score, decisions = played(game, blue, red)
    assert record["final"]["score"] == score and len(record["decisions"]) == decisions
    path = tmp_path / "game.json"
    replay.save_record(record, path)
    loaded = replay.load_record(path)
    assert loaded == json.loads(json.dumps(record))
    scores = [state.score for state, _ in replay.replay_states(loaded)]  # the live state: read it now
    assert scores[1:] == [entry["score"] for entry in loaded["decisions"]]
    final = replay.replay_record(loaded)
    assert final.is_terminal() and final.score == score


@settings(max_examples=15, deadline=None)
@given(size=st.integers(3, 6), seed=st.integers(0, 2**32 - 1),
       pair=st.sampled_from(POLICY_PAIRS))
def test_any_recorded_game_round_trips(size, seed, pair):
    game = Game(generate(size, seed))
    record = recording.record_game(game, pair[0], pair[1], seed, seed + 1)
    loaded = json.loads(replay.dumps_record(record))
    final = replay.replay_record(loaded)
    assert final.score == record["final"]["score"] == played(game, *pair, seeds=(seed, seed + 1))[0]
    phases = sum(d.get("phases_ended", 0) for d in record["decisions"]) + record["start"]["phases_complete"]
    assert phases == game.max_phases


def test_decision_entries_describe_what_happened():
    record = mobile_record()
    state = Game(sample("mobile-defense.scn")).new_initial_state()
    for entry in record["decisions"]:
        assert entry["faction"] == rules.FACTIONS[state.faction_on_move]
        assert entry["unit"] == state.unit_on_move
        before = state.clone()
        state.apply_action(entry["action"])
        if entry["kind"] == "fire":
            target = entry["target"]
            assert rules.FACTIONS[state.game.unit_faction[target]] != entry["faction"]
            g = state.game
            hit = rules.fire_damage(before.unit_strength[entry["unit"]], g.unit_type[entry["unit"]],
                                    g.unit_type[target], g.terrain[before.unit_hex[target]])
            assert entry["killed"] == (not state.unit_alive[target])
            if entry["killed"]:  # the hit and whatever strength it left are scored
                assert entry["damage"] == max(hit, before.unit_strength[target])
            else:
                assert entry["damage"] == hit == before.unit_strength[target] - state.unit_strength[target]
        elif entry["kind"] == "move":
            assert state.game.grid.name(state.unit_hex[entry["unit"]]) == entry["to"]
        if "phases_ended" in entry:
            assert state.phases_complete - before.phases_complete == entry["phases_ended"]
            owners = {state.game.grid.name(h): ("neutral", "blue", "red")[state.city_owner[h] + 1]
                      for h in state.game.city_hexes}
            assert entry["cities"] == owners
    kinds = {d["kind"] for d in record["decisions"]}
    assert {"move", "fire", "skip"} <= kinds
    # The score moves only by fire damage and the cities' phase-end points.
    score = record["start"]["score"]
    loss = state.game.loss_penalty
    for d in record["decisions"]:
        if d["kind"] == "fire":
            red_hit = state.game.unit_faction[d["target"]] == rules.RED
            score += d["damage"] if red_hit else loss * d["damage"]
        score += d.get("city_score", 0.0)
        assert score == pytest.approx(d["score"], abs=1e-9)


def test_record_pit_games_match_the_pit_run(tmp_path):
    source = ScenarioSource(size=4)
    result = pit("pass-agg", "random", source, 5, seed=3)
    paths = recording.record_pit_games(tmp_path / "games", "pass-agg", "random", source, 5, seed=3)
    assert [p.name for p in paths] == [recording.GAME_FILE.format(index=i) for i in range(5)]
    scores = [replay.replay_record(replay.load_record(p)).score for p in paths]
    assert scores == list(result.scores)
    info = replay.load_record(paths[2])["info"]
    assert info["seed"] == 3 and info["game"] == 2


def test_record_from_env_events():
    env = raw_env(scenario=sample("mobile-defense.scn"))
    env.reset(seed=4)
    rng = np.random.default_rng(0)
    events = []
    for agent in env.agent_iter():
        obs, _, term, trunc, _ = env.last()
        if term or trunc:
            env.step(None)
            continue
        legal = np.flatnonzero(obs["action_mask"])
        env.step(int(rng.choice(legal)))
        events.append(env.unwrapped.last_event)
    record = replay.record_from_events(env.unwrapped.game, events, players={"blue": "env", "red": "env"})
    assert replay.replay_record(record).score == env.unwrapped.game_state.score


def test_a_game_with_no_decision():
    """A board where nobody can ever act: every phase ends at once, and the record is empty."""
    scenario = make_scenario(["#~."], [("inf", "blue", 0, 0), ("inf", "red", 2, 0)], max_phases=6)
    record = recording.record_game(scenario, "pass-agg", "random", 0, 0)
    assert record["decisions"] == [] and record["start"]["phases_complete"] == 6
    assert record["final"]["score"] == 6 * 24.0  # blue holds the only city every phase
    data = viewer.viewer_data(json.loads(replay.dumps_record(record)))
    assert len(data["frames"]) == 1 and data["frames"][0]["phase_text"].endswith("(game over)")


def test_events_that_do_not_follow_are_refused():
    game = Game(generate(4, 0))
    result = play_game(game.new_initial_state(), make_policy("random", seed=0), make_policy("random", seed=1),
                       record=True)
    events = list(result.events)
    events[0], events[1] = events[1], events[0]
    with pytest.raises(replay.ReplayError):
        replay.record_from_events(game, events)


def test_the_record_format_needs_only_the_rules():
    """The format module imports no game runner, CLI or viewer; its errors are the user's."""
    assert issubclass(replay.ReplayError, AtlatlError) and issubclass(replay.ReplayError, ValueError)
    code = ("import sys, atlatl_marl.replay.record, atlatl_marl.replay.atlatl_log; "
            "print(sorted(m for m in sys.modules if m.startswith(('atlatl_marl.play', 'atlatl_marl.cli', "
            "'atlatl_marl.replay.viewer', 'argparse'))))")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# --- Records that must not replay -----------------------------------------------------------

def _first(record, kind):
    return next(i for i, d in enumerate(record["decisions"]) if d["kind"] == kind)


def _illegal_action(record):
    i = _first(record, "move")
    record["decisions"][i]["action"] = record["num_actions"] + 3
    return "decision"


def _damage(record):
    i = _first(record, "fire")
    record["decisions"][i]["damage"] = np.nextafter(record["decisions"][i]["damage"], np.inf)
    return "damage"


def _score_one_ulp(record):
    i = len(record["decisions"]) // 2
    record["decisions"][i]["score"] = np.nextafter(record["decisions"][i]["score"], -np.inf)
    return "score"


def _wrong_unit(record):
    record["decisions"][0]["unit"] += 1
    return "unit"


def _killed_flag(record):
    i = _first(record, "fire")
    record["decisions"][i]["killed"] = not record["decisions"][i]["killed"]
    return "killed"


def _extra_key(record):
    record["decisions"][0]["note"] = "hello"
    return "note"


def _truncated(record):
    del record["decisions"][-3:]
    return "final"


def _one_too_many(record):
    record["decisions"].append(dict(record["decisions"][-1]))
    return "already over"


def _city_owner(record):
    i = next(i for i, d in enumerate(record["decisions"]) if "cities" in d)
    hexname = next(iter(record["decisions"][i]["cities"]))
    record["decisions"][i]["cities"][hexname] = "purple"
    return "cities"


def _width(record):
    record["width"] += 1
    return "record says"


def _version(record):
    record["version"] = replay.VERSION + 1
    return "version"


def _format(record):
    record["format"] = "something-else"
    return "not a game record"


def _bad_scenario(record):
    record["scenario"]["units"][0]["type"] = "ddg"
    return "bad scenario"


def _action_type(record):
    record["decisions"][0]["action"] = "3"
    return "integer"


TAMPERING = [_illegal_action, _damage, _score_one_ulp, _wrong_unit, _killed_flag, _extra_key, _truncated,
             _one_too_many, _city_owner, _width, _version, _format, _bad_scenario, _action_type]


@pytest.mark.parametrize("tamper", TAMPERING, ids=lambda f: f.__name__.strip("_"))
def test_tampered_records_are_refused(tamper):
    record = json.loads(replay.dumps_record(mobile_record()))
    replay.replay_record(copy.deepcopy(record))  # the untouched record replays
    expect = tamper(record)
    with pytest.raises(replay.ReplayError) as info:
        replay.replay_record(record)
    message = str(info.value)
    assert expect in message and "\n" not in message


@pytest.mark.parametrize("content,expect", [
    (b"{not json", "not a JSON game record (line 1"),
    (b"\xff\xfe", "not a JSON game record"),
    (b"[1, 2]", "not a game record"),
    (b'{"format": "atlatl-replay", "version": 1}', "'scenario' is missing"),
])
def test_unreadable_files_are_one_line_errors(tmp_path, content, expect):
    path = tmp_path / "bad.json"
    path.write_bytes(content)
    with pytest.raises(replay.ReplayError) as info:
        replay.load_record(path)
    assert expect in str(info.value) and str(info.value).startswith("bad.json: ")


def test_missing_and_oversized_files(tmp_path, monkeypatch):
    with pytest.raises(replay.ReplayError, match="cannot read file"):
        replay.load_record(tmp_path / "nope.json")
    path = tmp_path / "big.json"
    replay.save_record(mobile_record(), path)
    monkeypatch.setattr(replay, "MAX_RECORD_BYTES", 100)
    with pytest.raises(replay.ReplayError, match="more than the 100 allowed"):
        replay.load_record(path)


# --- The page --------------------------------------------------------------------------------

def _page_data(page: str) -> dict:
    match = re.search(r'<script id="replay-data" type="application/json">(.*?)</script>', page, re.S)
    return json.loads(match.group(1))


def test_page_is_self_contained():
    page = viewer.replay_html(mobile_record())
    assert "default-src 'none'" in page
    for needle in ("http://", "https://", "src=", "href=", "url(", "@import", "fetch(", "XMLHttpRequest"):
        assert needle not in page, needle
    data = _page_data(page)
    assert len(data["frames"]) == len(mobile_record()["decisions"]) + 1


def test_page_escapes_hostile_names():
    hostile = "</script><script>window.pwned=1</script>&<b>"
    scenario = make_scenario(["...", ".#.", "..."], [("inf", "blue", 0, 0), ("inf", "red", 2, 2)], max_phases=4)
    units = (dataclasses.replace(scenario.units[0], name=hostile),) + scenario.units[1:]
    scenario = dataclasses.replace(scenario, units=units, name=hostile)
    record = recording.record_game(scenario, "pass-agg", "pass-agg", 0, 0)
    page = viewer.replay_html(record)
    assert "<script>window.pwned" not in page and "<b>" not in page
    assert page.count("</script>") == 3  # the data block, the board script and the viewer's script
    data = _page_data(page)
    assert hostile in data["units"][0]["name"] and data["title"] == hostile


def test_a_placeholder_in_a_name_stays_text():
    scenario = make_scenario(["...", ".#.", "..."], [("inf", "blue", 0, 0), ("inf", "red", 2, 2)], max_phases=4)
    scenario = dataclasses.replace(scenario, name="@DATA@ and @TITLE@")
    page = viewer.replay_html(recording.record_game(scenario, "pass-agg", "pass-agg", 0, 0))
    assert "<title>@DATA@ and @TITLE@: pass-agg (blue) vs pass-agg (red)</title>" in page
    assert _page_data(page)["title"] == "@DATA@ and @TITLE@"


def test_frames_follow_the_rules():
    record = mobile_record()
    data = viewer.viewer_data(record)
    for frame, (state, event) in zip(viewer.full_frames(data), replay.replay_states(record)):
        assert frame["score_text"] == f"{state.score:+.3f}" and frame["unit_on_move"] == state.unit_on_move
        alive = [int(h) for h in np.where(state.unit_alive, state.unit_hex, -1)]
        assert frame["unit_hex"] == alive
        assert (frame["line"] is None) == (event is None or event.kind == "skip")
        if frame["line"] is not None:
            assert frame["line"] == {"kind": event.kind, "from_hex": event.from_hex, "to_hex": event.to_hex}
    assert list(viewer.full_frames(data))[-1]["phase_text"].endswith("(game over)")


# --- rgb_array -------------------------------------------------------------------------------

def _outline_colours(picture, state, u):
    """Colours within a pixel of the middle of the top edge of unit ``u``'s box (its outline)."""
    centres, _ = render.board_layout(state.game.width, state.game.height)
    r = render.STYLE["radius"]
    cx, cy = centres[state.unit_hex[u]]
    top = int(round(cy + (render.STYLE["box_dy"] - render.STYLE["box_half_h"]) * r))
    x = int(round(cx))
    return {tuple(int(v) for v in c) for c in picture[top - 1:top + 2, x - 1:x + 2].reshape(-1, 3)}


def test_rgb_array_draws_board_units_and_shots():
    record = mobile_record()
    steps = list((s.clone(), e) for s, e in replay.replay_states(record))
    state, _ = steps[0]
    picture = render.rgb_array(state)
    _, (width, height) = render.board_layout(state.game.width, state.game.height)
    assert picture.shape == (height, width, 3) and picture.dtype == np.uint8
    others = [u for u in range(state.game.num_units) if u != state.unit_on_move and state.unit_alive[u]]
    assert render.STYLE["on_move"] in _outline_colours(picture, state, state.unit_on_move)
    assert render.STYLE["on_move"] not in _outline_colours(picture, state, others[0])
    assert render.STYLE["unit_edge"] in _outline_colours(picture, state, others[0])
    fire = next(k for k, (_, e) in enumerate(steps) if e is not None and e.kind == "fire")
    fire_colour = np.all(render.rgb_array(*steps[fire]) == render.STYLE["fire"], axis=2)
    no_line = np.all(render.rgb_array(steps[fire][0]) == render.STYLE["fire"], axis=2)
    assert fire_colour.sum() > 20 and no_line.sum() == 0


def test_env_rgb_array_is_the_same_picture():
    env = raw_env(size=4, render_mode="rgb_array")
    env.reset(seed=2)
    assert np.array_equal(env.render(), render.rgb_array(env.unwrapped.game_state))


def test_gif_example(tmp_path):
    module = load_script("examples", "record_gif")
    gif, record = tmp_path / "game.gif", tmp_path / "game.json"
    assert module.main(["--size", "3", "--seed", "1", "-o", str(gif), "--record", str(record)]) == 0
    from PIL import Image

    with Image.open(gif) as image:
        frames = image.n_frames
    assert frames == len(replay.load_record(record)["decisions"]) + 1


# --- Command line ----------------------------------------------------------------------------

def test_cli_replay_writes_page_and_checks(tmp_path, capsys):
    path = tmp_path / "game.json"
    replay.save_record(mobile_record(), path)
    assert cli.main(["replay", str(path), "-o", str(tmp_path / "out.html")]) == 0
    assert _page_data((tmp_path / "out.html").read_text())["frames"]
    assert cli.main(["replay", str(path)]) == 0
    assert (tmp_path / "game.html").exists()
    assert cli.main(["replay", str(path), "--check"]) == 0
    assert "replay exactly" in capsys.readouterr().out
    (tmp_path / "bad.json").write_text("{}")
    assert cli.main(["replay", str(tmp_path / "bad.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("atlatl replay: error: bad.json:") and "\n" not in err
    assert cli.main(["replay", str(path), "-o", str(tmp_path / "no-such-folder" / "game.html")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("atlatl replay: error: cannot write ") and "game.html" in err and "\n" not in err


def test_cli_pit_records_its_games(tmp_path, capsys):
    out = tmp_path / "games"
    assert cli.main(["pit", "--blue", "pass-agg", "--red", "random", "--size", "3", "--games", "3",
                     "--seed", "5", "--json", "--record", str(out)]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)  # stdout stays one JSON object; what was written is said on stderr
    assert captured.err.startswith(f"atlatl pit: recorded 3 game(s) in {out} (game-000000.json .. game-000002.json;")
    assert captured.err.count("\n") == 1
    finals = [replay.replay_record(replay.load_record(p)).score for p in sorted(out.iterdir())]
    assert len(finals) == 3 and summary["mean"] == pytest.approx(np.mean(finals), abs=1e-9)
    assert summary["min"] == min(finals) and summary["max"] == max(finals)
    (tmp_path / "file").write_text("")
    assert cli.main(["pit", "--size", "3", "--games", "1", "--record", str(tmp_path / "file")]) == 2
    assert "cannot record games" in capsys.readouterr().err


def test_cli_pit_writes_each_games_score_in_game_order_and_keeps_an_existing_file(tmp_path, capsys):
    """The scores file holds the summary and blue's final score in each game, the recorded games'
    own finals in their order; a second run does not replace it without --overwrite."""
    out, scores = tmp_path / "games", tmp_path / "scores.json"
    argv = ["pit", "--blue", "random", "--red", "pass-agg", "--size", "3", "--games", "4", "--seed", "8",
            "--no-progress", "--scores", str(scores)]
    assert cli.main(argv + ["--record", str(out)]) == 0
    written = json.loads(scores.read_text())
    finals = [replay.replay_record(replay.load_record(p)).score for p in sorted(out.iterdir())]
    assert written["scores"] == pytest.approx(finals, abs=1e-9) and written["games"] == 4
    assert written["mean"] == pytest.approx(np.mean(finals), abs=1e-9) and len(set(finals)) > 1
    capsys.readouterr()
    before = scores.read_text()
    assert cli.main(argv[:-2] + ["--scores", str(scores), "--games", "2"]) == 2
    err = capsys.readouterr().err
    assert "exists" in err and "--overwrite" in err and err.count("\n") == 1 and scores.read_text() == before
    assert cli.main(argv + ["--games", "2", "--overwrite"]) == 0
    assert len(json.loads(scores.read_text())["scores"]) == 2


def test_cli_replay_of_a_recorded_folder_writes_each_page_and_an_index(tmp_path, capsys):
    """``atlatl replay DIR`` on what ``pit --record DIR`` wrote: each game checked, a page each,
    an index linking them with their scores; a bad record is one line and exit 1."""
    games = tmp_path / "games"
    assert cli.main(["pit", "--blue", "pass-agg", "--red", "random", "--size", "3", "--games", "3",
                     "--seed", "5", "--record", str(games)]) == 0
    capsys.readouterr()
    pages = tmp_path / "pages"
    assert cli.main(["replay", str(games), "-o", str(pages)]) == 0
    out = capsys.readouterr().out
    assert "3 of 3 games replay exactly" in out
    index = (pages / "index.html").read_text()
    for k in range(3):
        record = replay.load_record(games / f"game-{k:06d}.json")
        assert _page_data((pages / f"game-{k:06d}.html").read_text())["frames"]
        assert f'<a href="game-{k:06d}.html">' in index
        assert viewer.score_text(replay.replay_record(record).score) in index
    (games / "broken.json").write_text("{}")
    assert cli.main(["replay", str(games), "--check"]) == 1
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].startswith("broken.json: ") and lines[-1].endswith("3 of 4 games replay exactly; 1 did not")
    empty = tmp_path / "empty"
    empty.mkdir()
    assert cli.main(["replay", str(empty)]) == 2
    assert "holds no game records" in capsys.readouterr().err


# --- Headless Chromium -----------------------------------------------------------------------

#: Largest colour difference (0..255) of any 8 x 8 block between the page's board and
#: rgb_array at the same step: anti-aliasing and fonts stay well under it, a unit in the wrong
#: place or a missing line goes well over it (checked below against the next step's picture).
BLOCK = 8
SAME_PICTURE_MAX = 64.0
#: How far (a fraction of the game) a click on the slider may land from where it points: the
#: thumb's width makes the track a little shorter than the element.
SLIDER_SLACK = 0.1


def _blocks(picture: np.ndarray) -> np.ndarray:
    h, w = (picture.shape[0] // BLOCK) * BLOCK, (picture.shape[1] // BLOCK) * BLOCK
    return picture[:h, :w].astype(float).reshape(h // BLOCK, BLOCK, w // BLOCK, BLOCK, 3).mean(axis=(1, 3))


def _picture_distance(a: np.ndarray, b: np.ndarray) -> float:
    assert a.shape == b.shape
    return float(np.abs(_blocks(a) - _blocks(b)).max())


def _as_on_the_page(b: Browser, picture: np.ndarray, shown: np.ndarray) -> np.ndarray:
    """rgb_array's ``picture`` as the page draws it: without the status band (the page prints
    that line above the board) or the padding to the picture's minimum width, scaled to the
    board's size on the page (``shown``, its screenshot)."""
    from PIL import Image

    natural = int(b.js("+document.getElementById('board').dataset.naturalWidth"))
    board = picture[int(render.STYLE["header"]):, :natural]
    return np.asarray(Image.fromarray(board).resize((shown.shape[1], shown.shape[0]), Image.BILINEAR))


def _expect(state) -> tuple[str, float]:
    """Phase number (as the page must show it) and score, straight from the rules' state."""
    phase = state.game.max_phases if state.is_terminal() else state.phases_complete + 1
    return f"{phase}/{state.game.max_phases}", state.score


def _shown(b: Browser) -> tuple[str, float]:
    return b.text("phase").split(" ")[0], float(b.text("score"))


def test_viewer_in_headless_chromium(browser, tmp_path):
    record = mobile_record()
    states = [(s.clone(), e) for s, e in replay.replay_states(record)]
    last = len(states) - 1
    page = tmp_path / "game.html"
    viewer.write_html(record, page)
    browser.open(page.as_uri())
    assert browser.js("document.body.dataset.ready") == "1" and browser.step() == 0
    assert int(browser.text("steps")) == last

    def check(step):
        assert browser.step() == step
        phase, score = _shown(browser)
        want_phase, want_score = _expect(states[step][0])
        assert phase == want_phase and score == pytest.approx(want_score, abs=5e-4)

    check(0)
    # Step with the right arrow through the first phase end and the first shot.
    first_phase_end = next(i for i, d in enumerate(record["decisions"]) if "phases_ended" in d) + 1
    first_fire = next(i for i, d in enumerate(record["decisions"]) if d["kind"] == "fire") + 1
    phases_seen, scores_seen = set(), set()
    for step in range(1, max(first_phase_end, first_fire) + 1):
        browser.press("ArrowRight")
        check(step)
        phases_seen.add(_shown(browser)[0])
        scores_seen.add(_shown(browser)[1])
    assert len(phases_seen) >= 2 and len(scores_seen) >= 2  # the phase and the score both changed

    # The shot is drawn as a line from shooter to target.
    browser.press("Home")
    for _ in range(first_fire):
        browser.press("ArrowRight")
    _, event = states[first_fire]
    line = browser.js("(function () { const l = document.querySelector('line.fire'); return l && "
                      "[+l.getAttribute('x1'), +l.getAttribute('y1'), +l.getAttribute('x2'), +l.getAttribute('y2')]; })()")
    centres, _ = render.board_layout(states[0][0].game.width, states[0][0].game.height)
    assert line == pytest.approx([*centres[event.from_hex], *centres[event.to_hex]], abs=1e-3)

    # Screenshot during the test: not blank, and the board is rgb_array's picture of this step.
    whole = browser.screenshot()
    assert len(np.unique(whole.reshape(-1, 3), axis=0)) > 50 and whole.std() > 20
    board = browser.screenshot(browser.rect("#board"))
    same = _picture_distance(board, _as_on_the_page(browser, render.rgb_array(*states[first_fire]), board))
    other = _picture_distance(board, _as_on_the_page(browser, render.rgb_array(*states[first_fire + 1]), board))
    assert same < SAME_PICTURE_MAX < other
    assert "phase" not in browser.js("document.getElementById('board').textContent")  # the line is printed once

    # Back, ten at a time, the ends, and the buttons.
    browser.press("ArrowLeft")
    check(first_fire - 1)
    browser.press("ArrowRight", shift=True)
    check(min(last, first_fire - 1 + viewer.BIG_STEP))
    browser.press("End")
    check(last)
    assert "game over" in browser.text("phase")
    browser.press("ArrowRight")
    check(last)
    browser.click("#first")
    check(0)
    browser.click("#next")
    browser.click("#next")
    check(2)
    browser.click("#prev")
    check(1)
    assert browser.js("location.hash") == "#step=1"
    # A click three quarters along the slider jumps to about three quarters of the game.
    browser.click("#slider", across=0.75)
    jumped = browser.step()
    assert abs(jumped - 0.75 * last) <= SLIDER_SLACK * last
    check(jumped)

    # Space plays, space again pauses.
    browser.press(" ")
    assert browser.js("document.body.dataset.playing") == "1"
    deadline = time.monotonic() + BROWSER_TIMEOUT_S
    while browser.step() < 3 and time.monotonic() < deadline:
        time.sleep(0.05)
    browser.press(" ")
    assert browser.js("document.body.dataset.playing") == "0"
    paused_at = browser.step()
    assert paused_at >= 3
    check(paused_at)


def test_viewer_layout_and_key_at_a_small_and_a_large_window(browser):
    from browser import check_page_layout

    page = os.path.join(REPO, "docs", "replay-mobile-defense.html")  # the docs' sample page (a test checks it is current)
    key = ["blue unit, its strength below", "red unit, its strength below", "the unit on move (outlined)",
           "city held by blue", "city held by red", "city held by nobody",
           "the last decision: fire (ring on the target)", "the last decision: move (dot where it came from)",
           "mechanised infantry", "armour", "artillery", "clear", "urban"]
    check_page_layout(browser, lambda viewport: browser.open("file://" + page + "#step=11", viewport), "replay", key)
    assert "click: move there" not in browser.text("key")  # nothing to click on a replay


def test_viewer_opens_at_the_step_in_the_url(browser, tmp_path):
    record = mobile_record()
    page = tmp_path / "game.html"
    viewer.write_html(record, page)
    states = [s.clone() for s, _ in replay.replay_states(record)]
    for step in (5, len(states) - 1):
        browser.open(page.as_uri() + f"#step={step}")
        assert browser.step() == step
        phase, score = _shown(browser)
        assert (phase, score) == (_expect(states[step])[0], pytest.approx(states[step].score, abs=5e-4))
    browser.js("location.hash = '#step=3'")  # editing the address moves the viewer too
    deadline = time.monotonic() + BROWSER_TIMEOUT_S
    while browser.step() != 3 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert browser.step() == 3 and _shown(browser)[0] == _expect(states[3])[0]


def test_docs_sample_still_replays():
    """The replay in the docs follows the rules as they are (a policy change may alter which
    game a seed gives, but never whether a recorded game replays)."""
    documented = replay.load_record(os.path.join(REPO, "docs", "replay-mobile-defense.json"))
    final = replay.replay_record(documented)
    assert final.is_terminal() and documented["players"] == {"blue": "pass-agg", "red": "pass-agg"}


def test_docs_page_is_the_current_viewer():
    """The sample page in the docs is what this viewer writes for the sample record."""
    docs = os.path.join(REPO, "docs")
    record = replay.load_record(os.path.join(docs, "replay-mobile-defense.json"))
    with open(os.path.join(docs, "replay-mobile-defense.html"), encoding="utf-8") as f:
        page = f.read()
    assert page == viewer.replay_html(record, "replay-mobile-defense.json"), (
        "regenerate it: atlatl replay docs/replay-mobile-defense.json -o docs/replay-mobile-defense.html")


@pytest.mark.parametrize("width,height", [(1, 1), (1, 2), (3, 3), (2, 5)])
def test_the_status_line_fits_the_picture_on_small_boards(width, height):
    """The picture (and the viewer's board, which has its size) is wide enough for the longest
    status line a game can show: the header is never clipped."""
    _, size = render.board_layout(width, height)
    font = render._font(render.STYLE["status_font"])
    longest = "phase 999/999  score -99999.500  blue on move"
    assert render.STYLE["margin"] + font.getlength(longest) <= size[0]
