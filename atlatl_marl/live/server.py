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
``POST /api/decide``        ``{"action": N}``: a person's decision for the unit on move
``POST /api/advance``       ``{}``: the policy on move makes one decision
``POST /api/new``           ``{"seed": N}``: a new game
==========================  ======================================================================

A refused request gets a JSON ``{"error": ...}`` with status 400 (a bad or illegal request), 403
(no or a wrong token, a foreign host), 404, 405, 411 or 413 (a body over :data:`MAX_BODY`
bytes), and changes nothing. Requests are served one at a time.
"""

from __future__ import annotations

import functools
import hmac
import importlib.resources
import json
import secrets
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, HTTPServer
from urllib.parse import parse_qs, urlsplit

from atlatl_marl.live.session import LiveError, LiveGame
from atlatl_marl.replay.record import load_record
from atlatl_marl.replay.viewer import board_data, fill_page, versus_text, with_board_script

PAGE_FILE = "live.html"
#: The largest request body accepted: a decision is a few bytes.
MAX_BODY = 4096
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
        handler = functools.partial(_Handler, self)
        self.httpd = HTTPServer((host, int(port)), handler)
        self.host, self.port = self.httpd.server_address[:2]
        shown = f"[{self.host}]" if ":" in self.host else self.host
        self.url = f"http://{shown}:{self.port}/?token={self.token}"
        self.allowed_hosts = {f"{name}:{self.port}" for name in (shown, "127.0.0.1", "localhost", "[::1]")}

    def serve_forever(self) -> None:
        self.httpd.serve_forever(poll_interval=0.2)

    def shutdown(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


class _Refused(Exception):
    def __init__(self, status: HTTPStatus, message: str):
        super().__init__(message)
        self.status = status


class _Handler(BaseHTTPRequestHandler):
    server_version = "atlatl-play"
    sys_version = ""
    timeout = 10  # seconds a connection may stall before it is dropped (requests are served one at a time)

    def __init__(self, owner: LiveServer, *args, **kwargs):
        self.owner = owner
        super().__init__(*args, **kwargs)

    def log_message(self, format, *args):  # noqa: A002 - the base class's name
        pass  # the terminal shows the address and the games; a request log would bury them

    # -- dispatch --------------------------------------------------------------------------------

    def do_GET(self):  # noqa: N802 - http.server's naming
        self._serve({"/": self._page, "/api/state": self._state, "/api/record": self._record}, body=False)

    def do_POST(self):  # noqa: N802
        self._serve({"/api/decide": self._decide, "/api/advance": self._advance, "/api/new": self._new}, body=True)

    def _other(self):
        self._send_json(HTTPStatus.METHOD_NOT_ALLOWED, {"error": "only GET and POST are served"})

    do_PUT = do_DELETE = do_PATCH = do_HEAD = do_OPTIONS = _other

    def _serve(self, routes: dict, body: bool) -> None:
        try:
            url = urlsplit(self.path)
            self._check_host()
            self._check_token(url.query)
            route = routes.get(url.path)
            if route is None:
                raise _Refused(HTTPStatus.NOT_FOUND, f"no such path: {url.path[:80]}")
            route(self._read_json()) if body else route()
        except _Refused as exc:
            self._send_json(exc.status, {"error": str(exc)})
        except LiveError as exc:
            self._send_json(HTTPStatus.BAD_REQUEST, {"error": str(exc)})

    # -- checks ----------------------------------------------------------------------------------

    def _check_host(self) -> None:
        if self.headers.get("Host", "") not in self.owner.allowed_hosts:
            raise _Refused(HTTPStatus.FORBIDDEN, "this server answers only for its own address")

    def _check_token(self, query: str) -> None:
        given = self.headers.get(TOKEN_HEADER) or (parse_qs(query).get("token") or [""])[0]
        if not hmac.compare_digest(given.encode("utf-8", "replace"), self.owner.token.encode()):
            raise _Refused(HTTPStatus.FORBIDDEN, "missing or wrong session token: open the address atlatl play printed")

    def _read_json(self) -> dict:
        length = self.headers.get("Content-Length")
        if length is None or not length.isdigit():
            raise _Refused(HTTPStatus.LENGTH_REQUIRED, "a request body needs its Content-Length")
        if int(length) > MAX_BODY:
            raise _Refused(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, f"request bodies are at most {MAX_BODY} bytes")
        if self.headers.get_content_type() != "application/json":
            raise _Refused(HTTPStatus.BAD_REQUEST, "the body must be application/json")
        raw = self.rfile.read(int(length))
        try:
            data = json.loads(raw.decode("utf-8")) if raw else {}
        except (UnicodeDecodeError, ValueError):
            raise _Refused(HTTPStatus.BAD_REQUEST, "the body is not JSON") from None
        if not isinstance(data, dict):
            raise _Refused(HTTPStatus.BAD_REQUEST, "the body must be a JSON object")
        return data

    # -- routes ----------------------------------------------------------------------------------

    def _page(self) -> None:
        html = page_html(self.owner.live, self.owner.delay_ms).encode("utf-8")
        self._send(HTTPStatus.OK, "text/html; charset=utf-8", html, {"Content-Security-Policy": PAGE_POLICY})

    def _state(self) -> None:
        self._send_json(HTTPStatus.OK, self.owner.live.view())

    def _record(self) -> None:
        live = self.owner.live
        if live.record_path is None:
            raise _Refused(HTTPStatus.NOT_FOUND, "the game is not over yet: no record")
        record = json.dumps(load_record(live.record_path), allow_nan=False).encode("utf-8")
        name = live.record_path.replace("\\", "/").rsplit("/", 1)[-1]
        self._send(HTTPStatus.OK, "application/json", record, {"Content-Disposition": f'attachment; filename="{name}"'})

    def _decide(self, body: dict) -> None:
        if set(body) != {"action"}:
            raise _Refused(HTTPStatus.BAD_REQUEST, 'a decision is {"action": N}')
        self.owner.live.decide(body["action"])
        self._state()

    def _advance(self, body: dict) -> None:
        if body:
            raise _Refused(HTTPStatus.BAD_REQUEST, "advance takes an empty object")
        self.owner.live.advance()
        self._state()

    def _new(self, body: dict) -> None:
        if set(body) != {"seed"}:
            raise _Refused(HTTPStatus.BAD_REQUEST, 'a new game is {"seed": N}')
        self.owner.live.new_game(body["seed"])
        self._state()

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


__all__ = ["DEFAULT_DELAY_MS", "LiveServer", "MAX_BODY", "page_html"]
