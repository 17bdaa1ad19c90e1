"""The local web server of ``atlatl play``: one page and a small JSON API over a :class:`LiveGame`.

Standard library only (``http.server``). The server is the single source of truth: the page
asks for the view and sends decisions; every decision is checked by the rules
(:mod:`atlatl_marl.live.session`). It binds to 127.0.0.1 by default and answers only requests
that carry the session token it puts in the address it prints (as ``?token=`` or the
``X-Atlatl-Token`` header), whose ``Host`` is the server's own (no DNS rebinding), and only on
its own paths:

==========================  ======================================================================
``GET  /``                  the page
``GET  /api/state``         the view (:meth:`LiveGame.view`)
``GET  /api/record``        the finished game's record (a download)
``POST /api/decide``        ``{"action": N, "step": S}``: a person's decision for the unit on move,
                            chosen when the game was at decision ``S`` (the view's ``step``)
``POST /api/advance``       ``{"step": S}``: the policy on move makes one decision
``POST /api/new``           ``{"seed": N}``: a new game
==========================  ======================================================================

Every request is answered with JSON (the page aside). A refused request gets ``{"error": ...}``
with status 400 (a bad or illegal request), 403 (no or a wrong token, a foreign host), 404, 405,
408 (a request not read whole within :data:`REQUEST_DEADLINE_S`), 409 (a decision chosen at an
earlier step: another tab or a retry moved the game on), 411, 413 (a body over :data:`MAX_BODY`
bytes) or 503 (more than :data:`MAX_CONNECTIONS` connections open), and changes nothing; a
failure of the game itself (a model that cannot play this board) is a 500 with its one line.

Each connection has its own thread, and the one game is behind a lock that is taken only once a
request has been read whole and checked, so an idle or slow client delays nobody else. A
policy's decision is made outside the lock (the lock is held only to start it and to play it,
if the game is still where it was asked), so every request from any tab is answered while a
search thinks; the view's ``thinking`` says who thinks and for how long. Each
request must arrive whole within :data:`REQUEST_DEADLINE_S` seconds of its connection (or of the
previous reply), or the connection is closed.
"""

from __future__ import annotations

import functools
import hmac
import importlib.resources
import ipaddress
import json
import re
import secrets
import socket
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import parse_qs, urlsplit

from atlatl_marl.errors import AtlatlError
from atlatl_marl.files import shown
from atlatl_marl.live.session import LiveError, LiveGame, StaleDecision
from atlatl_marl.replay.viewer import board_data, fill_page, versus_text, with_board_script

PAGE_FILE = "live.html"
#: The largest request body accepted: a decision is a few bytes.
MAX_BODY = 4096
#: Seconds within which a request must arrive whole (request line, headers and body), counted
#: from its connection or the previous reply: a stalled or trickling client is cut off then.
REQUEST_DEADLINE_S = 10.0
#: Connections served at once (one thread each); one more is answered 503 at once. A browser
#: opens about six per server.
MAX_CONNECTIONS = 64
#: Deepest nesting of a request body's JSON (a decision is flat; 2,048 deep was a RecursionError).
MAX_JSON_DEPTH = 8
_CONTENT_LENGTH = re.compile(r"[0-9]{1,16}\Z")
#: Milliseconds between two decisions of a policy as the page first shows them.
DEFAULT_DELAY_MS = 500
TOKEN_HEADER = "X-Atlatl-Token"
PAGE_POLICY = ("default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; "
               "connect-src 'self'; img-src 'self'; form-action 'none'; frame-ancestors 'none'")


@functools.cache
def page_template() -> str:
    return with_board_script(importlib.resources.files(__package__).joinpath(PAGE_FILE).read_text(encoding="utf-8"))


def page_html(live: LiveGame, delay_ms: int) -> str:
    """The page for ``live``'s board (the same board whatever the seed for a fixed scenario; a
    generated board's layout is the same for every draw of its size)."""
    data = board_data(live.game, live.source.describe(), versus_text(live.players))
    data["delay"] = int(delay_ms)
    return fill_page(page_template(), data)


class LiveServer:
    """Serve ``live`` at ``http://HOST:PORT/?token=...`` (:attr:`url`); ``port=0`` picks a free one."""

    def __init__(self, live: LiveGame, host: str = "127.0.0.1", port: int = 0,
                 delay_ms: int = DEFAULT_DELAY_MS, token: str | None = None):
        self.live = live
        self.delay_ms = int(delay_ms)
        self.token = token or secrets.token_urlsafe(18)
        #: Held while the game is read or changed: requests are read and checked without it.
        self.lock = threading.Lock()
        handler = functools.partial(_Handler, self)
        self.httpd = _Server((host, int(port)), handler)
        self.host, self.port = self.httpd.server_address[:2]
        name = f"[{self.host}]" if ":" in self.host else self.host
        self.url = f"http://{name}:{self.port}/?token={self.token}"
        self.allowed_hosts = {f"{name}:{self.port}" for name in (name, "127.0.0.1", "localhost", "[::1]")}
        if _is_wildcard(self.host):  # 0.0.0.0 or ::: the machine's own names as well
            for name in {socket.gethostname(), socket.getfqdn()}:
                self.allowed_hosts.add(f"{name.lower()}:{self.port}")

    def host_allowed(self, host: str, local_address: str) -> bool:
        """Whether a request's ``Host`` names this server: a loopback name, the address it
        listens on, or the address the connection reached (what a wildcard bind is reached by).
        A name that DNS turned into this address (DNS rebinding) is not among them."""
        if host.lower() in self.allowed_hosts:
            return True
        try:
            local = ipaddress.ip_address(local_address.split("%", 1)[0])
        except ValueError:
            return False
        if getattr(local, "ipv4_mapped", None):
            local = local.ipv4_mapped
        literal = f"[{local}]" if local.version == 6 else str(local)
        return host.lower() == f"{literal}:{self.port}"

    def serve_forever(self) -> None:
        self.httpd.serve_forever(poll_interval=0.2)

    def shutdown(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


def _is_wildcard(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_unspecified
    except ValueError:
        return False


class _Server(ThreadingHTTPServer):
    """One thread a connection, at most :data:`MAX_CONNECTIONS` at once; IPv6 addresses listen
    on IPv6 (``--host ::1``)."""

    daemon_threads = True
    block_on_close = False

    def __init__(self, address, handler):
        if ":" in address[0]:
            self.address_family = socket.AF_INET6
        self.slots = threading.BoundedSemaphore(MAX_CONNECTIONS)
        super().__init__(address, handler)

    def process_request(self, request, client_address):
        if not self.slots.acquire(blocking=False):
            _busy_reply(request)
            self.shutdown_request(request)
            return
        try:
            super().process_request(request, client_address)
        except BaseException:
            self.slots.release()
            raise

    def process_request_thread(self, request, client_address):
        try:
            super().process_request_thread(request, client_address)
        finally:
            self.slots.release()

    def handle_error(self, request, client_address):
        pass  # a client that went away mid-reply: nothing to answer, nothing to report


def _busy_reply(request) -> None:
    body = json.dumps({"error": f"the server is busy: more than {MAX_CONNECTIONS} connections"}).encode()
    head = (f"HTTP/1.0 503 Service Unavailable\r\nContent-Type: application/json\r\n"
            f"Content-Length: {len(body)}\r\nConnection: close\r\n\r\n").encode()
    try:
        request.settimeout(1.0)
        request.sendall(head + body)
    except OSError:
        pass


def _nesting(raw: bytes) -> int:
    """The deepest bracket nesting of raw JSON text, outside strings (before it is parsed)."""
    deepest = level = 0
    in_string = escaped = False
    for byte in raw:
        if in_string:
            if escaped:
                escaped = False
            elif byte == 0x5C:
                escaped = True
            elif byte == 0x22:
                in_string = False
        elif byte == 0x22:
            in_string = True
        elif byte in (0x5B, 0x7B):
            level += 1
            deepest = max(deepest, level)
        elif byte in (0x5D, 0x7D):
            level -= 1
    return deepest


class _Refused(Exception):
    def __init__(self, status: HTTPStatus, message: str):
        super().__init__(message)
        self.status = status


class _Handler(BaseHTTPRequestHandler):
    server_version = "atlatl-play"
    sys_version = ""
    default_request_version = "HTTP/1.0"  # a refusal of a garbled request line still has a status line
    timeout = REQUEST_DEADLINE_S  # one read; the whole request has its deadline as well (below)

    def __init__(self, owner: LiveServer, *args, **kwargs):
        self.owner = owner
        super().__init__(*args, **kwargs)

    def log_message(self, format, *args):  # noqa: A002 - the base class's name
        pass  # the terminal shows the address and the games; a request log would bury them

    # -- the whole-request deadline ----------------------------------------------------------------

    def setup(self):
        super().setup()
        self._timer = None
        self._timer_lock = threading.Lock()
        self._arm()

    def _arm(self) -> None:
        """Close the connection unless a request has arrived whole within the deadline."""
        self._disarm()
        with self._timer_lock:
            self._timer = threading.Timer(REQUEST_DEADLINE_S, self._cut)
            self._timer.daemon = True
            self._timer.start()

    def _disarm(self) -> None:
        with self._timer_lock:
            if self._timer is not None:
                self._timer.cancel()
                self._timer = None

    def _cut(self) -> None:
        """The deadline passed with the request still arriving: a 408, and the connection closed."""
        with self._timer_lock:
            if self._timer is None or self._timer is not threading.current_thread():
                return  # disarmed (the request was read whole) or re-armed meanwhile
            self._timer = None
            body = json.dumps({"error": f"the request did not arrive whole within {REQUEST_DEADLINE_S:g} s"}).encode()
            head = (f"HTTP/1.0 408 Request Timeout\r\nContent-Type: application/json\r\n"
                    f"Content-Length: {len(body)}\r\nConnection: close\r\n\r\n").encode()
            try:
                self.connection.sendall(head + body)
            except OSError:
                pass
            try:
                self.connection.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    def handle_one_request(self):
        try:
            super().handle_one_request()
        except OSError:  # the client went away, or was cut off: nothing to answer
            self.close_connection = True
        if not self.close_connection:
            self._arm()

    def finish(self):
        self._disarm()
        try:
            super().finish()
        except OSError:
            pass

    # -- dispatch --------------------------------------------------------------------------------

    def do_GET(self):  # noqa: N802 - http.server's naming
        self._serve({"/": self._page, "/api/state": self._state, "/api/record": self._record}, body=False)

    def do_POST(self):  # noqa: N802
        self._serve({"/api/decide": self._decide, "/api/advance": self._advance, "/api/new": self._new}, body=True)

    def _other(self):
        self._disarm()
        self._send_json(HTTPStatus.METHOD_NOT_ALLOWED, {"error": "only GET and POST are served"})

    do_PUT = do_DELETE = do_PATCH = do_HEAD = do_OPTIONS = _other

    def _serve(self, routes: dict, body: bool) -> None:
        try:
            try:
                url = urlsplit(self.path)
                self._check_host()
                self._check_token(url.query)
                route = routes.get(url.path)
                if route is None:
                    raise _Refused(HTTPStatus.NOT_FOUND, f"no such path: {shown(url.path)}")
                data = self._read_json() if body else None
                self._disarm()  # read whole: what follows is the server's time, not the client's
                if route in self._own_locking():
                    reply = route(data)
                else:
                    with self.owner.lock:
                        reply = route(data) if body else route()
            except _Refused as exc:
                reply = (exc.status, {"error": str(exc)})
            except StaleDecision as exc:
                reply = (HTTPStatus.CONFLICT, {"error": str(exc)})
            except LiveError as exc:
                reply = (HTTPStatus.BAD_REQUEST, {"error": str(exc)})
            except AtlatlError as exc:  # the game could not do it (a model that cannot play this board)
                reply = (HTTPStatus.INTERNAL_SERVER_ERROR, {"error": str(exc).splitlines()[0] if str(exc) else "error"})
            except Exception as exc:  # a bug: still one JSON line, never a dropped connection
                reply = (HTTPStatus.INTERNAL_SERVER_ERROR, {"error": f"internal error: {type(exc).__name__}"})
            self._disarm()
            if len(reply) == 2:
                self._send_json(*reply)
            else:
                self._send(*reply)
        except OSError:  # the client left before its reply
            self.close_connection = True

    def send_error(self, code, message=None, explain=None):
        """http.server's own refusals (a bad request line, headers too long) as JSON too."""
        self._disarm()
        try:
            phrase = HTTPStatus(code).phrase
        except ValueError:
            phrase = "error"
        self.close_connection = True
        try:
            text = "".join(c if c.isprintable() else "?" for c in str(message or phrase))[:200]
            self._send_json(code, {"error": text})
        except OSError:
            pass

    # -- checks ----------------------------------------------------------------------------------

    def _check_host(self) -> None:
        hosts = self.headers.get_all("Host") or []
        local = self.connection.getsockname()[0]
        if len(hosts) != 1 or not self.owner.host_allowed(hosts[0], local):
            raise _Refused(HTTPStatus.FORBIDDEN, "this server answers only for its own address")

    def _check_token(self, query: str) -> None:
        given = self.headers.get(TOKEN_HEADER) or (parse_qs(query).get("token") or [""])[0]
        if not hmac.compare_digest(given.encode("utf-8", "replace"), self.owner.token.encode()):
            raise _Refused(HTTPStatus.FORBIDDEN, "missing or wrong session token: open the address atlatl play printed")

    def _read_json(self) -> dict:
        length = self.headers.get("Content-Length")
        if length is None or not _CONTENT_LENGTH.match(length.strip()):
            raise _Refused(HTTPStatus.LENGTH_REQUIRED, "a request body needs its Content-Length (ASCII digits)")
        if int(length) > MAX_BODY:
            raise _Refused(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, f"request bodies are at most {MAX_BODY} bytes")
        if self.headers.get_content_type() != "application/json":
            raise _Refused(HTTPStatus.BAD_REQUEST, "the body must be application/json")
        raw = self.rfile.read(int(length))
        if len(raw) != int(length):
            raise _Refused(HTTPStatus.BAD_REQUEST, "the body is shorter than its Content-Length")
        if _nesting(raw) > MAX_JSON_DEPTH:
            raise _Refused(HTTPStatus.BAD_REQUEST, f"the body nests deeper than {MAX_JSON_DEPTH}")
        try:
            data = json.loads(raw.decode("utf-8")) if raw else {}
        except (UnicodeDecodeError, ValueError, RecursionError):
            raise _Refused(HTTPStatus.BAD_REQUEST, "the body is not JSON") from None
        if not isinstance(data, dict):
            raise _Refused(HTTPStatus.BAD_REQUEST, "the body must be a JSON object")
        return data

    # -- routes (each called with the game's lock held; each returns its reply) ----------------------

    def _page(self):
        html = page_html(self.owner.live, self.owner.delay_ms).encode("utf-8")
        return HTTPStatus.OK, "text/html; charset=utf-8", html, {"Content-Security-Policy": PAGE_POLICY}

    def _state(self):
        return HTTPStatus.OK, self.owner.live.view()

    def _record(self):
        live = self.owner.live
        if live.record is None:
            raise _Refused(HTTPStatus.NOT_FOUND, "the game is not over yet: no record")
        record = json.dumps(live.record, allow_nan=False).encode("utf-8")
        name = live.record_name()
        return (HTTPStatus.OK, "application/json", record,
                {"Content-Disposition": f'attachment; filename="{name}"'})

    def _decide(self, body: dict):
        if set(body) != {"action", "step"}:
            raise _Refused(HTTPStatus.BAD_REQUEST, 'a decision is {"action": N, "step": S}')
        self.owner.live.decide(body["action"], step=body["step"])
        return self._state()

    def _own_locking(self) -> tuple:
        """The routes that take the game's lock themselves, for part of their work only."""
        return (self._advance,)

    def _advance(self, body: dict):
        if set(body) != {"step"}:
            raise _Refused(HTTPStatus.BAD_REQUEST, 'advance is {"step": S}')
        live, lock = self.owner.live, self.owner.lock
        with lock:
            thinking = live.begin_advance(step=body["step"])
        try:
            action = thinking.policy.act(thinking.state)  # without the lock: other requests go on
        except BaseException:
            with lock:
                live.abandon(thinking)
            raise
        with lock:
            live.finish_advance(thinking, action)
            return self._state()

    def _new(self, body: dict):
        if set(body) != {"seed"}:
            raise _Refused(HTTPStatus.BAD_REQUEST, 'a new game is {"seed": N}')
        self.owner.live.new_game(body["seed"])
        return self._state()

    # -- replies ---------------------------------------------------------------------------------

    def _send_json(self, status: HTTPStatus, data: dict) -> None:
        self._send(status, "application/json", json.dumps(data, allow_nan=False).encode("utf-8"))

    def _send(self, status: HTTPStatus, content_type: str, body: bytes, headers: dict | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Referrer-Policy", "no-referrer")  # the token is in the address
        for key, value in (headers or {}).items():
            self.send_header(key, value)
        self.end_headers()
        self.wfile.write(body)


__all__ = ["DEFAULT_DELAY_MS", "LiveServer", "MAX_BODY", "MAX_CONNECTIONS", "REQUEST_DEADLINE_S", "page_html"]
