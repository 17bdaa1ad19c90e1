"""``atlatl play``: play in the browser against any policy, with a friend, or watch two policies."""

from __future__ import annotations

import sys

from atlatl_marl.cli.options import add_scenario_group, scenario_source, within
from atlatl_marl.errors import UsageError
from policies import policy_names

HELP = "play in the browser: a person against any policy, two people, or two policies watched live"
DESCRIPTION = ("Start a local web server for one game and print the address to open (opened in a "
               "browser where one exists, unless --no-browser). Either side is a policy name or "
               "'human'; a person decides for the unit on move by clicking a marked hex (move or "
               "fire) or skipping it; the policies' decisions are shown one by one at a speed the "
               "page lets one change. Every decision is checked by the rules on the server. Each "
               "finished game is saved as a game record in --records (see `atlatl replay`). The "
               "server answers only on 127.0.0.1 by default, and only requests carrying the token "
               "in the printed address. Players (`atlatl policies` lists the policies' options): human, "
               + ", ".join(policy_names()))


#: Milliseconds the page may wait between two decisions of a policy.
MAX_DELAY_MS = 60_000


def add_options(p) -> None:
    p.add_argument("--blue", default="human", help="blue's player: 'human' or a policy spec")
    p.add_argument("--red", default="pass-agg", help="red's player: 'human' or a policy spec, e.g. flat-mc:rollouts=16 (a strong search)")
    add_scenario_group(p, size_help="play a board of the paper's generator at size L",
                       scenario_help="play an Atlatl .scn scenario file")
    p.add_argument("--seed", type=within(int, 0), default=0, help="the game: game 0 of `atlatl pit --seed S`")
    p.add_argument("--records", default="runs/play", metavar="DIR",
                   help="where finished games are saved as records")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (127.0.0.1: this machine only)")
    p.add_argument("--port", type=within(int, 0, 65535), default=0, help="port to listen on (0: any free port)")
    p.add_argument("--delay-ms", type=within(int, 0, MAX_DELAY_MS), default=500,
                   help="milliseconds between two decisions of a policy, as the page starts")
    p.add_argument("--no-browser", action="store_true", help="print the address only; open no browser")


def run(args) -> int:
    from atlatl_marl.live.server import LiveServer
    from atlatl_marl.live.session import LiveGame

    try:
        live = LiveGame(scenario_source(args), args.blue, args.red, seed=args.seed, records_dir=args.records)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    try:
        server = LiveServer(live, host=args.host, port=args.port, delay_ms=args.delay_ms)
    except OSError as exc:
        raise UsageError(f"cannot listen on {args.host}:{args.port}: {exc.strerror or exc}") from None
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(f"atlatl play: warning: listening on {args.host}: anyone who can reach it and has the "
              "address below can play", file=sys.stderr)
    print(f"{live.players['blue']} (blue) vs {live.players['red']} (red) on {live.source.describe()}, seed {live.seed}")
    print(f"open {server.url}")
    print(f"finished games are saved in {args.records}/; Ctrl-C stops the server", flush=True)
    if not args.no_browser:
        import webbrowser

        try:
            webbrowser.open(server.url)
        except webbrowser.Error:
            pass
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.shutdown()
    if live.record_path:
        print(f"last finished game: {live.record_path}")
    return 0
