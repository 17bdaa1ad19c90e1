"""``atlatl replay GAME -o game.html``: check a recorded game (or an Atlatl log) and write its viewer."""

from __future__ import annotations

import os

from atlatl_marl.errors import UsageError

HELP = "check a recorded game against the rules and write a browser viewer"
DESCRIPTION = ("Replay a recorded game (from `atlatl pit --record DIR`) through the rules, "
               "checking every decision, and write one self-contained HTML file that shows "
               "it: arrows step, Home/End, space plays; open GAME.html#step=N for step N. "
               "GAME may also be a game log written by the Atlatl engine's server "
               "(--blueReplay/--redReplay FILE): every observation in it is checked against "
               "this engine's rules, and the first difference is reported.")


def add_options(p) -> None:
    p.add_argument("record", metavar="GAME", help="a recorded game (.json), or an Atlatl game log")
    p.add_argument("-o", "--output", metavar="HTML", help="the page to write (default: GAME.html)")
    p.add_argument("--check", action="store_true", help="only check the game; write no page")
    p.add_argument("--game", type=int, default=0, help="which game of an Atlatl log (0 = its first)")
    p.add_argument("--save-record", metavar="JSON",
                   help="with an Atlatl log: also save the game as this project's record")


def _write(what, path: str, note: str = "") -> None:
    """``what()`` writes ``path``; a failure is the user's one-line error naming the file."""
    try:
        what()
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror or exc}") from None
    print(f"wrote {path}{note}")


def run(args) -> int:
    """A game that cannot be read or does not replay raises
    :class:`~atlatl_marl.replay.record.ReplayError`; a file that cannot be written,
    :class:`~atlatl_marl.errors.UsageError` (both one-line :class:`~atlatl_marl.errors.AtlatlError`)."""
    from atlatl_marl.replay.atlatl_log import import_log, is_atlatl_log
    from atlatl_marl.replay.record import load_record, replay_record, save_record
    from atlatl_marl.replay.viewer import score_text, write_html

    name = os.path.basename(args.record)
    if is_atlatl_log(args.record):
        record, checked = import_log(args.record, args.game)
        print(f"{name} game {args.game}: {checked} observations match this engine "
              f"({len(record['decisions'])} decisions); final score {score_text(record['final']['score'])}")
        if args.save_record:
            _write(lambda: save_record(record, args.save_record), args.save_record)
        if args.check:
            return 0
    else:
        record = load_record(args.record)
        if args.check:
            state = replay_record(record, name)
            print(f"{name}: {len(record['decisions'])} decisions replay exactly; "
                  f"final score {score_text(state.score)}")
            return 0
    output = args.output or (os.path.splitext(args.record)[0] + ".html")
    if os.path.exists(output) and os.path.samefile(output, args.record):
        raise UsageError(f"the page would overwrite the game file {args.record} itself: give -o another name")
    _write(lambda: write_html(record, output, name), output, f" ({len(record['decisions'])} decisions)")
    return 0


__all__ = ["add_options", "run"]
