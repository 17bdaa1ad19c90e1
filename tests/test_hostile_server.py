"""Hostile and careless clients of the play server (``atlatl play``), and the live game's own
failures: an idle or slow client delays nobody, every request is answered with JSON, a stale
decision is refused, a finished game is never lost, a failed new game or a model that does not
fit changes nothing.

Each case here was a hang, a traceback with no reply, or a wrong game before its check.
"""

from __future__ import annotations

import http.client
import json
import os
import shutil
import socket
import threading
import time

import numpy as np
import pytest

from atlatl_marl.engine.source import ScenarioSource
from atlatl_marl.live import server as server_module
from atlatl_marl.live import session as session_module
from atlatl_marl.live.server import LiveServer
from atlatl_marl.live.session import LOG_LINES, LiveError, LiveGame
from atlatl_marl.replay.record import load_record, replay_record
from test_hostile_input import TINY_CONFIG, one_line, save_tiny
from test_live import call, play_session, serving, settle, snapshot, unchanged

#: The longest any reply may take while slow and idle clients are connected.
REPLY_S = 2.0


def raw_request(server, data: bytes, timeout: float = 10.0) -> tuple[int, dict]:
    """Send ``data`` as it is and read the reply: (status, parsed JSON body)."""
    with socket.create_connection((server.host, server.port), timeout=timeout) as s:
        s.sendall(data)
        reply = b""
        while True:
            chunk = s.recv(65536)
            if not chunk:
                break
            reply += chunk
    head, _, body = reply.partition(b"\r\n\r\n")
    return int(head.split()[1]), json.loads(body)


def post(server, path: str, body: bytes, headers: str = "") -> bytes:
    return (f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\nX-Atlatl-Token: {server.token}\r\n"
            f"Content-Type: application/json\r\n{headers}").encode("latin-1") + b"\r\n" + body


class Pest:
    """A client that holds a connection open and sends nothing (``every=None``) or one header byte
    every ``every`` seconds, for ever: when the server cuts it off it connects again at once."""

    def __init__(self, server, every: float | None = None):
        self.address = (server.host, server.port)
        self.request = f"GET /api/state HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\nX-Padding: ".encode()
        self.every = every
        self.connections = 0
        self.stop = threading.Event()
        self.connected = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()
        assert self.connected.wait(10)

    def _run(self):
        import select

        while not self.stop.is_set():
            with socket.create_connection(self.address) as sock:
                self.connections += 1
                self.connected.set()
                sent = 0
                while not self.stop.is_set():
                    if select.select([sock], [], [], self.every or 0.2)[0]:
                        try:
                            if not sock.recv(65536):
                                break  # cut off by the server: connect again
                        except OSError:
                            break
                    if self.every is not None:
                        try:
                            sock.send(self.request[sent:sent + 1] if sent < len(self.request) else b"x")
                        except OSError:
                            break
                        sent += 1

    def close(self):
        self.stop.set()
        self.thread.join(timeout=5)


@pytest.fixture
def served(tmp_path):
    live = LiveGame(ScenarioSource(size=3), "human", "pass-agg", seed=0, records_dir=tmp_path)
    with serving(live) as server:
        yield live, server


def timed_call(server, *args, **kwargs):
    started = time.monotonic()
    reply = call(server, *args, **kwargs)
    return reply, time.monotonic() - started


# --- 1. idle and slow clients ------------------------------------------------------------------------

def test_an_idle_and_a_trickling_client_delay_nobody(served):
    """Reported: one idle socket held every request 9.8 s; a byte every 5 s held them for ever."""
    live, server = served
    idle, trickle = Pest(server), Pest(server, every=0.5)
    try:
        for _ in range(5):
            (status, view, _), seconds = timed_call(server, "GET", "/api/state")
            assert status == 200 and seconds < REPLY_S
        step = live.state.legal_actions()[-1]
        (status, view, _), seconds = timed_call(server, "POST", "/api/decide", {"action": int(step), "step": 0})
        assert status == 200 and view["step"] == 1 and seconds < REPLY_S
    finally:
        trickle.close()
        idle.close()


def test_a_request_that_does_not_arrive_whole_in_time_gets_408(served, monkeypatch):
    """The deadline is for the whole request, not each read: a trickle is cut off at it."""
    monkeypatch.setattr(server_module, "REQUEST_DEADLINE_S", 1.0)
    _, server = served
    for sent in (b"", b"GET /api/state HTTP/1.1\r\nHost: 127"):
        with socket.create_connection((server.host, server.port), timeout=10) as s:
            s.sendall(sent)
            trickled, reply = 0, b""
            while b"\r\n\r\n" not in reply:  # one byte every 0.2 s: each read is quick, the whole is not
                try:
                    s.send(b"x")
                    trickled += 1
                except OSError:
                    pass
                s.settimeout(0.2)
                try:
                    chunk = s.recv(65536)
                    if not chunk:
                        break
                    reply += chunk
                except socket.timeout:
                    pass
                assert trickled < 200, "never cut off"
        assert reply.split()[1] == b"408"
        assert "did not arrive whole" in json.loads(reply.partition(b"\r\n\r\n")[2])["error"]


def test_more_connections_than_the_bound_get_503_not_a_hang(served, monkeypatch):
    monkeypatch.setattr(server_module, "MAX_CONNECTIONS", 3)
    live, server = served
    server.httpd.slots = threading.BoundedSemaphore(3)
    held = [socket.create_connection((server.host, server.port)) for _ in range(3)]
    try:
        time.sleep(0.2)  # the three are accepted (each takes a slot on accept)
        (status, reply, _), seconds = timed_call(server, "GET", "/api/state")
        assert status == 503 and "busy" in reply["error"] and seconds < REPLY_S
    finally:
        for s in held:
            s.close()
    deadline = time.monotonic() + 10
    while call(server, "GET", "/api/state")[0] != 200:  # the slots come back
        assert time.monotonic() < deadline
        time.sleep(0.05)


# --- 6. every request answered with JSON -------------------------------------------------------------

NO_TRACEBACKS = [
    ("JSON nested 2,048 deep", lambda s: post(s, "/api/decide", b"[" * 2048 + b"]" * 2048,
                                              f"Content-Length: {4096}\r\n"), 400, "nests deeper"),
    ("Content-Length: \u00b2", lambda s: post(s, "/api/decide", b"{}", "Content-Length: \u00b2\r\n"), 411,
     "Content-Length"),
    ("Content-Length of 5,000 zeros", lambda s: post(s, "/api/decide", b"", "Content-Length: " + "0" * 5000 + "\r\n"),
     411, "Content-Length"),
    ("a body that never comes whole", lambda s: post(s, "/api/decide", b"{}", "Content-Length: 40\r\n"),
     408, "did not arrive whole"),
    ("a request line too long", lambda s: b"GET /" + b"a" * 70000 + b" HTTP/1.1\r\n\r\n", 414, ""),
    ("a bad HTTP version", lambda s: b"GET / HTTP/x.y\r\n\r\n", 400, "version"),
    ("an unknown method", lambda s: b"\x00\x01 / HTTP/1.1\r\n\r\n", 501, ""),
]


@pytest.mark.parametrize("case,request_,status,expected", NO_TRACEBACKS, ids=[c[0] for c in NO_TRACEBACKS])
def test_every_request_is_answered_with_json(served, capfd, monkeypatch, case, request_, status, expected):
    monkeypatch.setattr(server_module, "REQUEST_DEADLINE_S", 3.0)
    live, server = served
    before = snapshot(live)
    got, reply = raw_request(server, request_(server))
    assert got == status and expected in reply["error"] and "\n" not in reply["error"]
    assert unchanged(live, before)
    assert call(server, "GET", "/api/state")[0] == 200
    assert "Traceback" not in capfd.readouterr().err


def test_a_client_that_leaves_before_its_reply_is_no_traceback(served, capfd):
    live, server = served
    for _ in range(5):
        s = socket.create_connection((server.host, server.port))
        s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00")  # reset on close
        s.sendall(f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\nX-Atlatl-Token: {server.token}\r\n\r\n".encode())
        s.close()
    time.sleep(0.3)
    assert call(server, "GET", "/api/state")[0] == 200
    assert "Traceback" not in capfd.readouterr().err


def test_the_record_is_served_after_its_file_was_removed(served):
    live, server = served
    play_session(live, np.random.default_rng(3))
    os.remove(live.record_path)
    status, record, _ = call(server, "GET", "/api/record")
    assert status == 200 and replay_record(record).score == live.state.score


# --- 5. stale decisions ------------------------------------------------------------------------------

def test_a_decision_chosen_at_an_earlier_step_is_refused(served):
    """A second tab's click for unit 0 at step 0 was applied to unit 1 at step 1."""
    live, server = served
    first, second = live.state.legal_actions()[-1], live.state.legal_actions()[0]
    assert call(server, "POST", "/api/decide", {"action": int(first), "step": 0})[0] == 200
    before = snapshot(live)
    status, reply, _ = call(server, "POST", "/api/decide", {"action": int(second), "step": 0})
    assert status == 409 and "moved on" in reply["error"]
    assert unchanged(live, before)
    with pytest.raises(LiveError, match="moved on"):
        live.decide(0, step=0)
    assert unchanged(live, before)


def test_a_stale_advance_is_refused(tmp_path):
    live = LiveGame(ScenarioSource(size=3), "pass-agg", "pass-agg", seed=0, records_dir=tmp_path)
    with serving(live) as server:
        assert call(server, "POST", "/api/advance", {"step": 0})[0] == 200
        before = snapshot(live)
        assert call(server, "POST", "/api/advance", {"step": 0})[0] == 409
        assert unchanged(live, before)


# --- 2. records ----------------------------------------------------------------------------------------

def test_a_records_folder_that_cannot_be_written_is_refused_at_start(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    with pytest.raises(LiveError) as info:
        LiveGame(ScenarioSource(size=3), "human", "pass-agg", records_dir=blocker / "records")
    assert "cannot save games in" in one_line(info.value)


@pytest.mark.slow  # a whole process; the check itself: test_a_records_folder_that_cannot_be_written_is_refused_at_start
def test_atlatl_play_refuses_an_unwritable_records_folder_in_one_line(tmp_path):
    import subprocess
    import sys

    blocker = tmp_path / "a-file"
    blocker.write_text("")
    try:  # before the check, the server started and served: the timeout ends it
        done = subprocess.run([sys.executable, "-m", "atlatl_marl", "play", "--size", "3", "--no-browser",
                               "--records", str(blocker / "records")], capture_output=True, text=True, timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail("atlatl play served with a records folder it cannot write")
    err = done.stderr.strip()
    assert done.returncode == 2 and "cannot save games in" in err and len(err.splitlines()) == 1


def test_a_finished_game_is_kept_when_saving_fails(tmp_path):
    """The last decision got no reply, and no record existed afterwards."""
    folder = tmp_path / "records"
    live = LiveGame(ScenarioSource(size=3), "human", "pass-agg", seed=2, records_dir=folder)
    with serving(live) as server:
        shutil.rmtree(folder)
        folder.write_text("")  # the folder is gone: saving fails
        rng = np.random.default_rng(0)
        while live.player_on_move() is not None:
            if live.player_on_move() == "human":
                body = {"action": int(rng.choice(live.state.legal_actions())), "step": len(live.events)}
                status, view, _ = call(server, "POST", "/api/decide", body)
            else:
                status, view, _ = call(server, "POST", "/api/advance", {"step": len(live.events)})
            assert status == 200
        assert view["result"] is not None and "could not be saved" in view["record_error"]
        status, record, headers = call(server, "GET", "/api/record")
        assert status == 200 and replay_record(record).score == live.state.score
        assert "attachment" in headers["Content-Disposition"]


# --- 3, 4. a failed new game; a model that does not fit -------------------------------------------------

@pytest.fixture
def tiny_model(tmp_path):
    import torch

    from atlatl_marl.learn.model_file import build_network

    torch.manual_seed(0)
    return save_tiny(tmp_path / "tiny.pt", build_network(TINY_CONFIG).state_dict())


def test_a_failed_new_game_leaves_the_old_one_playing(tmp_path, tiny_model):
    """The board was replaced but red's policy was gone: every later advance was a KeyError."""
    live = LiveGame(ScenarioSource(size=3), "human", "model:" + tiny_model, seed=0, records_dir=tmp_path / "r")
    with serving(live) as server:
        with open(tiny_model, "wb") as f:
            f.write(b"junk")
        before = snapshot(live)
        status, reply, _ = call(server, "POST", "/api/new", {"seed": 5})
        assert status == 500 and "tiny.pt" in reply["error"] and "\n" not in reply["error"]
        assert unchanged(live, before) and live.seed == 0
        rng = np.random.default_rng(0)
        while live.player_on_move() is not None:  # the old game plays on to its end
            if live.player_on_move() == "human":
                body = {"action": int(rng.choice(live.state.legal_actions())), "step": len(live.events)}
                assert call(server, "POST", "/api/decide", body)[0] == 200
            else:
                assert call(server, "POST", "/api/advance", {"step": len(live.events)})[0] == 200
        assert replay_record(load_record(live.record_path)).score == live.state.score


def test_a_model_that_does_not_fit_the_board_is_refused_at_start(tmp_path, tiny_model):
    """A 3 x 3 global model on a 5 x 5 board: the first advance raised out of the server."""
    from atlatl_marl.learn.model_file import ModelError

    with pytest.raises(ModelError) as info:
        LiveGame(ScenarioSource(size=5), "model:" + tiny_model, "human", records_dir=tmp_path / "r")
    assert "a model plays boards of the size it was trained on" in one_line(info.value)


def test_a_model_refused_on_its_turn_marks_no_turn(tmp_path, tiny_model):
    """The page's retries succeeded as skips: act_batch marked the turn before its shape check."""
    from atlatl_marl.engine.game import Game
    from atlatl_marl.engine.scenario import generate
    from atlatl_marl.learn.model_file import ModelError
    from atlatl_marl.learn.model_policy import ModelPolicy

    policy = ModelPolicy(tiny_model)
    state = Game(generate(5, 0)).new_initial_state()
    for _ in range(3):  # refused each time, never a skip
        with pytest.raises(ModelError, match="boards of the size"):
            policy.act(state)


def test_a_model_whose_q_values_overflow_is_refused_each_time(tmp_path):
    """All weights x1e37: finite weights, NaN Q-values; argmax picked skip and pit exited 0."""
    import torch

    from atlatl_marl.engine.game import Game
    from atlatl_marl.engine.scenario import generate
    from atlatl_marl.learn.model_file import ModelError, build_network
    from atlatl_marl.learn.model_policy import ModelPolicy

    torch.manual_seed(0)
    net = build_network(TINY_CONFIG)
    weights = {k: v * 1e37 if v.is_floating_point() else v for k, v in net.state_dict().items()}
    policy = ModelPolicy(network=build_network(TINY_CONFIG), config=dict(TINY_CONFIG))
    policy.net.load_state_dict(weights)
    state = Game(generate(3, 0)).new_initial_state()
    for _ in range(3):
        with pytest.raises(ModelError) as info:
            policy.act(state)
        assert "non-finite Q-values" in one_line(info.value)


# --- 7. --host ---------------------------------------------------------------------------------------

def test_a_wildcard_host_answers_for_the_address_it_was_reached_at(tmp_path):
    """--host 0.0.0.0 refused every request that named the machine's address."""
    live = LiveGame(ScenarioSource(size=3), "human", "pass-agg", records_dir=tmp_path)
    server = LiveServer(live, host="0.0.0.0")
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        for address, host, expected in [("127.0.0.2", f"127.0.0.2:{server.port}", 200),
                                        ("127.0.0.1", f"127.0.0.1:{server.port}", 200),
                                        ("127.0.0.2", f"127.0.0.3:{server.port}", 403),
                                        ("127.0.0.2", f"evil.example:{server.port}", 403)]:
            connection = http.client.HTTPConnection(address, server.port, timeout=10)
            connection.request("GET", "/api/state", headers={"Host": host, "X-Atlatl-Token": server.token})
            assert connection.getresponse().status == expected, (address, host)
            connection.close()
    finally:
        server.shutdown()
        thread.join(timeout=10)


def _ipv6_loopback() -> bool:
    try:
        with socket.socket(socket.AF_INET6) as s:
            s.bind(("::1", 0))
        return True
    except OSError:
        return False


@pytest.mark.skipif(not _ipv6_loopback(), reason="this machine has no IPv6 loopback")
def test_host_ipv6_loopback_listens(tmp_path):
    """--host ::1 was listed as local but could not listen."""
    live = LiveGame(ScenarioSource(size=3), "human", "pass-agg", records_dir=tmp_path)
    server = LiveServer(live, host="::1")
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        assert server.url.startswith(f"http://[::1]:{server.port}/")
        connection = http.client.HTTPConnection("::1", server.port, timeout=10)
        connection.request("GET", "/api/state", headers={"Host": f"[::1]:{server.port}", "X-Atlatl-Token": server.token})
        assert connection.getresponse().status == 200
        connection.close()
    finally:
        server.shutdown()
        thread.join(timeout=10)


# --- 8. the decision log ------------------------------------------------------------------------------

def test_a_view_describes_only_the_lines_it_shows(tmp_path, monkeypatch):
    """Every reply rebuilt the whole decision log (reported: 7 ms became 51 ms by 16k decisions)."""
    live = LiveGame(ScenarioSource(size=6), "human", "human", seed=0, records_dir=tmp_path)
    play_session(live, np.random.default_rng(0))
    assert len(live.events) > 3 * LOG_LINES
    described = []
    real = session_module.describe
    monkeypatch.setattr(session_module, "describe", lambda *a: described.append(a) or real(*a))
    view = live.view()
    assert len(described) == LOG_LINES == len(view["log"])
    assert view["log"][-1].startswith(real(live.game, live.events[-1], len(live.events)))  # then the score's change


# --- a person plays in Chromium while a slow and an idle client are connected --------------------------

def test_a_person_plays_a_whole_game_beside_a_slow_and_an_idle_client(browser, tmp_path):
    live = LiveGame(ScenarioSource(size=3), "human", "pass-agg", seed=4, records_dir=tmp_path)
    rng = np.random.default_rng(1)
    with serving(live, delay_ms=5) as server:
        idle, trickle = Pest(server), Pest(server, every=0.5)
        try:
            browser.open(server.url)
            settle(browser, live)
            decisions = 0
            while live.player_on_move() == "human":
                targets = browser.js("Array.from(document.querySelectorAll('#board .target'))"
                                     ".map(function (t) { return +t.dataset.action; })")
                before = len(live.events)
                if targets and decisions % 3:
                    browser.click(f"#board .target[data-action='{int(rng.choice(targets))}']")
                else:
                    browser.click("#skip")
                decisions += 1
                deadline = time.monotonic() + REPLY_S
                while len(live.events) == before:
                    assert time.monotonic() < deadline, "a decision was not answered within 2 s"
                    time.sleep(0.01)
                settle(browser, live)
            assert browser.js("document.body.dataset.over") == "1" and decisions > 3
            durations = browser.js("performance.getEntriesByType('resource')"
                                   ".filter(function (e) { return e.name.indexOf('/api/') >= 0; })"
                                   ".map(function (e) { return e.duration; })")
            assert len(durations) > decisions and max(durations) < REPLY_S * 1000, max(durations)
            assert trickle.thread.is_alive() and idle.thread.is_alive()  # both were there to the end
        finally:
            trickle.close()
            idle.close()
    assert replay_record(load_record(live.record_path)).score == live.state.score
