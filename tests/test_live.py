"""``atlatl play``: the live game's checks, the server's refusals, and a person playing whole games
in headless Chromium with trusted clicks and keys."""

from __future__ import annotations

import http.client
import json
import os
import threading
import time
from contextlib import contextmanager

import numpy as np
import pytest

from atlatl_marl.engine import rules
from atlatl_marl.engine.source import ScenarioSource
from atlatl_marl.live.server import MAX_BODY, LiveServer
from atlatl_marl.live.session import LiveError, LiveGame, PolicyThinking, StaleDecision
from atlatl_marl.play import pit
from atlatl_marl.replay.record import load_record, record_from_events, replay_record
from atlatl_marl.replay.viewer import phase_text, score_text
from conftest import REPO

#: Seconds a page may take to settle after a decision before the test fails.
SETTLE_S = 20.0


def snapshot(live: LiveGame):
    return [a.copy() for a in live.state.dynamic], len(live.events), live.seed


def unchanged(live: LiveGame, before) -> bool:
    arrays, count, seed = before
    return (count == len(live.events) and seed == live.seed
            and all(np.array_equal(a, b) for a, b in zip(arrays, live.state.dynamic)))


def play_session(live: LiveGame, rng) -> None:
    """Play ``live`` to the end: random legal decisions for the people, the policies' own."""
    while live.player_on_move() is not None:
        if live.player_on_move() == "human":
            live.decide(int(rng.choice(live.state.legal_actions())))
        else:
            live.advance()


# --- the game ------------------------------------------------------------------------------------

def test_a_whole_game_is_saved_as_a_record_that_replays_to_its_score(tmp_path):
    live = LiveGame(ScenarioSource(size=3), "human", "pass-agg", seed=2, records_dir=tmp_path)
    play_session(live, np.random.default_rng(0))
    record = load_record(live.record_path)
    assert record["players"] == {"blue": "human", "red": "pass-agg"}
    assert replay_record(record).score == live.state.score
    assert live.view()["result"]["text"] in ("a draw", f"{live.result()['winner']} wins by {abs(live.state.score):g}")


def test_policies_play_the_game_pit_plays_first(tmp_path):
    live = LiveGame(ScenarioSource(size=4), "pass-agg", "random", seed=7, records_dir=tmp_path)
    while live.player_on_move() is not None:
        live.advance()
    assert live.state.score == pit("pass-agg", "random", ScenarioSource(size=4), 1, seed=7).scores[0]


def test_a_person_plays_against_a_trained_model(tmp_path):
    model = os.path.join(REPO, "docs", "results", "local-vs-pass-agg", "models", "local-L3-seed0", "model.pt")
    live = LiveGame(ScenarioSource(size=3), "human", "model:" + model, seed=0, records_dir=tmp_path)
    play_session(live, np.random.default_rng(0))
    record = load_record(live.record_path)
    assert record["players"]["red"] == "model:" + model
    assert replay_record(record).score == live.state.score


def test_human_against_human_takes_every_decision(tmp_path):
    live = LiveGame(ScenarioSource(size=3), "human", "human", seed=0, records_dir=tmp_path)
    with pytest.raises(LiveError):
        live.advance()
    play_session(live, np.random.default_rng(1))
    assert replay_record(load_record(live.record_path)).score == live.state.score


REFUSED = [
    ("an illegal action", lambda live: live.decide(int(np.flatnonzero(live.state.legal_action_mask() == 0)[0]))),
    ("an action out of range", lambda live: live.decide(live.game.num_actions)),
    ("a negative action", lambda live: live.decide(-1)),
    ("a huge action", lambda live: live.decide(2**64)),
    ("a string action", lambda live: live.decide("1")),
    ("a float action", lambda live: live.decide(1.0)),
    ("a bool action", lambda live: live.decide(True)),
    ("advance on a person's turn", lambda live: live.advance()),
    ("a negative seed", lambda live: live.new_game(-1)),
    ("a string seed", lambda live: live.new_game("3")),
]


@pytest.mark.parametrize("case,request_", REFUSED, ids=[c for c, _ in REFUSED])
def test_a_refused_request_changes_nothing(tmp_path, case, request_):
    live = LiveGame(ScenarioSource(size=3), "human", "pass-agg", seed=0, records_dir=tmp_path)
    live.decide(int(live.state.legal_actions()[-1]))
    before = snapshot(live)
    with pytest.raises(LiveError):
        request_(live)
    assert unchanged(live, before)


def test_a_decision_on_a_policys_turn_or_after_the_end_is_refused(tmp_path):
    live = LiveGame(ScenarioSource(size=3), "pass-agg", "human", seed=0, records_dir=tmp_path)
    before = snapshot(live)
    with pytest.raises(LiveError, match="not a person's turn"):
        live.decide(0)
    assert unchanged(live, before)
    play_session(live, np.random.default_rng(0))
    with pytest.raises(LiveError, match="over"):
        live.decide(0)


def test_bad_player_names_are_refused_at_once(tmp_path):
    with pytest.raises(ValueError):
        LiveGame(ScenarioSource(size=3), "human", "alien", records_dir=tmp_path)


def test_a_decision_being_chosen_is_one_at_a_time_and_stale_after_a_new_game(tmp_path):
    """begin_advance hands out one decision at a time; one chosen for a game that was replaced
    meanwhile is refused and changes nothing, and the view says who thinks while it lasts."""
    live = LiveGame(ScenarioSource(size=3), "pass-agg", "pass-agg", seed=0, records_dir=tmp_path)
    thinking = live.begin_advance(step=0)
    assert live.view()["thinking"]["player"] == "pass-agg" and live.view()["thinking"]["seconds"] >= 0
    with pytest.raises(PolicyThinking):
        live.begin_advance(step=0)
    action = thinking.policy.act(thinking.state)
    live.finish_advance(thinking, action)
    assert len(live.events) == 1 and live.view()["thinking"] is None

    thinking = live.begin_advance(step=1)
    action = thinking.policy.act(thinking.state)
    live.new_game(5)
    before = snapshot(live)
    with pytest.raises(StaleDecision, match="moved on"):
        live.finish_advance(thinking, action)
    assert unchanged(live, before) and live.view()["thinking"] is None
    live.advance(step=0)  # the new game's own policy goes on as usual
    assert len(live.events) == 1


@pytest.mark.parametrize("size,blue,red,seed", [(3, "pass-agg", "random", 0), (5, "random", "pass-agg", 3),
                                                 (5, "shootback", "random-uniform", 7), (8, "random", "random", 1)])
def test_the_score_breakdown_adds_up_to_the_score_at_every_step(tmp_path, size, blue, red, seed):
    """Cities, red's losses and blue's losses times the loss penalty are blue's score, decision
    by decision; each log line with a score change says it."""
    live = LiveGame(ScenarioSource(size=size), blue, red, seed=seed, records_dir=tmp_path)
    while live.player_on_move() is not None:
        live.advance()
        b = live.view()["breakdown"]
        assert b["cities"] + b["red_strength_lost"] + b["loss_penalty"] * b["blue_strength_lost"] == \
            pytest.approx(live.state.score, abs=1e-6)
        event = live.events[-1]
        assert live.view()["log"][-1].endswith(f"[blue's score {event.score_delta:+g}]") == bool(event.score_delta)
    b = live.view()["breakdown"]
    assert b["red_units_destroyed"] == sum(not alive for alive, f in zip(live.state.unit_alive, live.game.unit_faction)
                                           if f == rules.RED)
    assert b["blue_units_destroyed"] == sum(not alive for alive, f in zip(live.state.unit_alive, live.game.unit_faction)
                                            if f == rules.BLUE)


# --- the server -----------------------------------------------------------------------------------

@contextmanager
def serving(live: LiveGame, delay_ms: int = 0):
    server = LiveServer(live, delay_ms=delay_ms)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield server
    finally:
        server.shutdown()
        thread.join(timeout=10)


def call(server: LiveServer, method: str, path: str, body=None, token: str | None = "auto",
         headers: dict | None = None, raw: bytes | None = None, timeout: float = 10):
    """(status, parsed JSON or raw bytes, headers) of one request."""
    connection = http.client.HTTPConnection(server.host, server.port, timeout=timeout)
    sent = {"Host": f"127.0.0.1:{server.port}"}
    if token is not None:
        sent["X-Atlatl-Token"] = server.token if token == "auto" else token
    data = raw if raw is not None else (None if body is None else json.dumps(body).encode())
    if data is not None:
        sent["Content-Type"] = "application/json"
    sent.update(headers or {})
    connection.request(method, path, body=data, headers=sent)
    reply = connection.getresponse()
    payload = reply.read()
    connection.close()
    try:
        payload = json.loads(payload)
    except ValueError:
        pass
    return reply.status, payload, dict(reply.getheaders())


@pytest.fixture
def served(tmp_path):
    live = LiveGame(ScenarioSource(size=3), "human", "pass-agg", seed=0, records_dir=tmp_path)
    with serving(live) as server:
        yield live, server


def test_a_legal_decision_is_played_and_the_view_returned(served):
    live, server = served
    action = live.state.legal_actions()[-1]
    status, view, _ = call(server, "POST", "/api/decide", {"action": int(action), "step": 0})
    assert status == 200 and view["step"] == 1 == len(live.events)


BAD_REQUESTS = [
    ("no token", dict(token=None), 403),
    ("a wrong token", dict(token="guess"), 403),
    ("the token of another length", dict(token="x" * 200), 403),
    ("a foreign host", dict(headers={"Host": "evil.example:80"}), 403),
    ("not JSON", dict(raw=b"{action: 1"), 400),
    ("not an object", dict(raw=b"[1]"), 400),
    ("not UTF-8", dict(raw=b"\xff\xfe"), 400),
    ("an extra key", dict(body={"action": 0, "step": 0, "also": 1}), 400),
    ("no step", dict(body={"action": 0}), 400),
    ("a string action", dict(body={"action": "0", "step": 0}), 400),
    ("an illegal action", dict(body={"action": -1, "step": 0}), 400),
    ("a body too large", dict(raw=b" " * (MAX_BODY + 1)), 413),
    ("no content type", dict(body={"action": 0, "step": 0}, headers={"Content-Type": "text/plain"}), 400),
]


@pytest.mark.parametrize("case,kwargs,status", BAD_REQUESTS, ids=[c for c, _, _ in BAD_REQUESTS])
def test_bad_requests_are_refused_and_change_nothing(served, case, kwargs, status):
    live, server = served
    kwargs = dict(kwargs)
    kwargs.setdefault("body", {"action": 0, "step": 0})
    before = snapshot(live)
    got, reply, _ = call(server, "POST", "/api/decide", **kwargs)
    assert got == status and isinstance(reply, dict) and reply["error"]
    assert unchanged(live, before)


def test_other_paths_and_methods_are_refused(served):
    live, server = served
    before = snapshot(live)
    assert call(server, "GET", "/etc/passwd")[0] == 404
    assert call(server, "GET", "/api/../api/state")[0] == 404
    assert call(server, "PUT", "/api/decide", {"action": 0, "step": 0})[0] == 405
    assert call(server, "POST", "/api/new", {"seed": -5})[0] == 400
    assert call(server, "POST", "/api/advance", {"step": 0})[0] == 400  # a person is on move
    assert call(server, "GET", "/api/record")[0] == 404  # no finished game yet
    assert unchanged(live, before)


def test_the_page_needs_the_token_and_forbids_outside_content(served):
    live, server = served
    assert call(server, "GET", "/", token=None)[0] == 403
    status, page, headers = call(server, "GET", "/?token=" + server.token, token=None)
    assert status == 200 and b"AtlatlBoard" in page and server.token.encode() not in page
    assert "default-src 'none'" in headers["Content-Security-Policy"]
    assert headers["Referrer-Policy"] == "no-referrer"


def test_the_record_of_a_finished_game_is_served(served):
    live, server = served
    play_session(live, np.random.default_rng(3))
    status, record, headers = call(server, "GET", "/api/record")
    assert status == 200 and "attachment" in headers["Content-Disposition"]
    assert replay_record(record).score == live.state.score


def test_the_server_binds_to_this_machine_by_default(served):
    _, server = served
    assert server.host == "127.0.0.1" and server.url.startswith(f"http://127.0.0.1:{server.port}/?token=")


# --- a person in the browser ----------------------------------------------------------------------

def settle(browser, live: LiveGame) -> None:
    """Wait until the page shows the server's latest position and waits for a person (or the
    game is over): no request in flight, no policy decision due. The server's count is read
    before and after the page's, so that a decision made in between is never missed."""
    deadline = time.monotonic() + SETTLE_S
    while time.monotonic() < deadline:
        count, player = len(live.events), live.player_on_move()
        busy, step = browser.js("[document.body.dataset.busy, +document.body.dataset.step]")
        if busy == "0" and step == count == len(live.events) and player in (None, "human"):
            return
        time.sleep(0.02)
    raise TimeoutError(f"the page did not settle (server at decision {len(live.events)})")


def check_page_against_the_rules(browser, live: LiveGame) -> None:
    """The page's phase and score are the rules' own, replayed from the decisions so far."""
    state = replay_record(record_from_events(live.game, live.events))
    assert browser.text("phase") == phase_text(state)
    assert browser.text("score") == score_text(state.score)


def human_side(scenario_path: str | None) -> str:
    """The faction a person plays: one with artillery where the file has it (ring-2 targets)."""
    if scenario_path is None:
        return "blue"
    from atlatl_marl.engine.scenario import load_scenario

    units = load_scenario(scenario_path).units
    return next((rules.FACTIONS[u.faction] for u in units if u.type == rules.ARTILLERY), "blue")


@pytest.mark.parametrize("board", ["L3", "mobile-defense"])
def test_a_person_plays_a_whole_game_in_chromium(browser, samples, tmp_path, board):
    scenario = None if board == "L3" else os.path.join(samples, board + ".scn")
    source = ScenarioSource(size=3) if scenario is None else ScenarioSource.of(scenario=scenario)
    person = human_side(scenario)
    players = {"blue": "pass-agg", "red": "pass-agg", person: "human"}
    live = LiveGame(source, players["blue"], players["red"], seed=1, records_dir=tmp_path)
    rng = np.random.default_rng(0)
    ring2_shown = skips = keys = clicks = 0
    with serving(live, delay_ms=5) as server:
        browser.open(server.url)
        settle(browser, live)
        while live.player_on_move() == "human":
            check_page_against_the_rules(browser, live)
            targets = browser.js("Array.from(document.querySelectorAll('#board .target'))"
                                 ".map(function (t) { return +t.dataset.action; })")
            assert sorted(targets) == sorted(t["action"] for t in live.targets())  # exactly the mask, less skip
            ring2_shown += any(a > 6 for a in targets)
            before = len(live.events)
            choice = len(live.events) % 6
            if targets and choice < 4:
                action = int(rng.choice(targets))
                browser.click(f"#board .target[data-action='{action}']")
                clicks += 1
                expected = action
            elif choice == 4:
                browser.click("#skip")
                skips += 1
                expected = 0
            else:
                browser.press("s")
                keys += 1
                expected = 0
            deadline = time.monotonic() + SETTLE_S
            while len(live.events) == before and time.monotonic() < deadline:
                time.sleep(0.01)
            assert live.events[before].action == expected  # the click reached the server as that decision
            settle(browser, live)
        check_page_against_the_rules(browser, live)
        assert browser.js("document.body.dataset.over") == "1"
        assert live.result()["text"] in browser.text("result")
        score_at_end = live.state.score
        assert browser.js("document.getElementById('record').getAttribute('href')").startswith("/api/record?token=")
        browser.press("n")  # the next seed's game, on a reloaded page
        deadline = time.monotonic() + SETTLE_S
        while live.seed != 2 and time.monotonic() < deadline:
            time.sleep(0.01)
        browser.wait_for("Page.loadEventFired")
        settle(browser, live)
        assert browser.text("seed") == "2" and live.seed == 2
        check_page_against_the_rules(browser, live)
    assert clicks and skips and keys
    if scenario is not None:
        assert ring2_shown, "no ring-2 target was ever offered"
    finished = sorted(p for p in os.listdir(tmp_path) if p.endswith(".json"))
    assert len(finished) == 1 and finished[0].endswith("-seed1.json")
    record = load_record(os.path.join(tmp_path, finished[0]))
    assert record["players"][person] == "human" and record["info"]["seed"] == 1
    assert replay_record(record).score == score_at_end


def test_the_play_page_layout_and_key_at_a_small_and_a_large_window(browser, samples, tmp_path):
    from browser import check_page_layout

    live = LiveGame(ScenarioSource.of(scenario=os.path.join(samples, "mobile-defense.scn")), "pass-agg", "human",
                    seed=1, records_dir=tmp_path)
    key = ["blue unit, its strength below", "red unit, its strength below", "the unit on move (outlined)",
           "city held by blue", "city held by red", "city held by nobody", "click: move there",
           "click: fire at that enemy", "the last decision: move (dot where it came from)",
           "mechanised infantry", "armour", "artillery", "clear", "urban"]
    with serving(live) as server:
        def open_page(viewport):
            browser.open(server.url, viewport)
            settle(browser, live)
            assert browser.js("document.querySelectorAll('#board .target').length") > 0  # red's move, marked

        check_page_layout(browser, open_page, "play", key)
        for width, height in ((640, 400), (1200, 900), (1600, 1000)):  # the key beside the board, all in view
            open_page((width, height))
            board, shown_key = browser.rect("#board"), browser.rect("#key")
            assert shown_key["x"] >= board["x"] + board["width"] - 0.5, f"the key is not beside the board at {width}"
            assert shown_key["y"] + shown_key["height"] <= height + 0.5, f"the key is cut at {width} x {height}"
            assert shown_key["x"] + shown_key["width"] <= width + 0.5
            if height >= 900:  # the score's sources and the decisions too
                for part in ("#breakdown", "#log"):
                    r = browser.rect(part)
                    assert r["x"] >= board["x"] + board["width"] - 0.5 and r["y"] + r["height"] <= height + 0.5, part


def test_atlatl_play_serves_until_interrupted(tmp_path):
    """The command prints the address, serves the game there, and stops on Ctrl-C."""
    import signal
    import subprocess
    import sys
    import urllib.request

    proc = subprocess.Popen([sys.executable, "-m", "atlatl_marl", "play", "--size", "3", "--no-browser",
                             "--records", str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = [proc.stdout.readline() for _ in range(3)]
        url = next(line.split()[1] for line in lines if line.startswith("open "))
        assert url.startswith("http://127.0.0.1:") and "?token=" in url
        base, token = url.split("?token=")
        request = urllib.request.Request(base + "api/state", headers={"X-Atlatl-Token": token})
        view = json.load(urllib.request.urlopen(request, timeout=10))
        assert view["player_on_move"] == "human" and view["step"] == 0
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_a_placeholder_in_a_scenario_name_stays_text(tmp_path):
    import dataclasses
    import re

    from atlatl_marl.engine.scenario import generate
    from atlatl_marl.live.server import page_html

    scenario = dataclasses.replace(generate(3, 0), name="@DATA@ and @TITLE@")
    page = page_html(LiveGame(ScenarioSource(scenario=scenario), "human", "pass-agg", records_dir=tmp_path), 10)
    data = json.loads(re.search(r'<script id="board-data" type="application/json">(.*?)</script>', page, re.S).group(1))
    assert data["title"] == "@DATA@ and @TITLE@" and "<title>@DATA@ and @TITLE@:" in page


@pytest.mark.slow
def test_every_request_is_answered_while_a_search_thinks(tmp_path):
    """While an ``mcts:ms=3000`` policy searches, ``GET /api/state`` and the page answer at once
    (under 200 ms), a second advance is refused with 409, and the search's decision is played."""
    live = LiveGame(ScenarioSource(size=5), "mcts:ms=3000", "human", seed=0, records_dir=tmp_path)
    with serving(live) as server:
        replies = []
        asking = threading.Thread(target=lambda: replies.append(  # the first search compiles its kernels
            call(server, "POST", "/api/advance", {"step": 0}, timeout=300)))
        asking.start()
        for _ in range(2000):  # until the server says the search has started (at most about 20 s)
            status, view, _ = call(server, "GET", "/api/state")
            if view["thinking"] is not None:
                break
            time.sleep(0.01)
        assert view["thinking"]["player"] == "mcts:ms=3000" and view["step"] == 0
        for path in ("/api/state", "/?token=" + server.token):
            started = time.monotonic()
            status, _, _ = call(server, "GET", path)
            assert status == 200 and time.monotonic() - started < 0.2, path
        status, reply, _ = call(server, "POST", "/api/advance", {"step": 0})
        assert status == 409 and "already choosing" in reply["error"]
        asking.join(timeout=300)
        assert replies and replies[0][0] == 200 and replies[0][1]["step"] == 1
        assert replies[0][1]["thinking"] is None and len(live.events) == 1


def test_atlatl_policies_lists_the_human_player(capsys):
    from atlatl_marl import cli
    from atlatl_marl.live.session import HUMAN

    assert cli.main(["policies"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert HUMAN in lines and "atlatl play" in lines[lines.index(HUMAN) + 1]
