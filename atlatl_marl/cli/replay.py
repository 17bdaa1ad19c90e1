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
               "this engine's rules, and the first difference is reported. GAME may also be a "
               "folder of records (what `atlatl pit --record DIR` writes): every game in it is "
               "checked, each gets its page, and index.html lists them with their scores.")
#: The most game files one folder may hold for ``atlatl replay DIR`` (each is checked in turn).
MAX_FOLDER_GAMES = 100_000


def add_options(p) -> None:
    p.add_argument("record", metavar="GAME", help="a recorded game (.json), an Atlatl game log, or a folder of records")
    p.add_argument("-o", "--output", metavar="HTML",
                   help="the page to write (default: GAME.html); for a folder, the folder of the pages "
                        "(default: the records' own folder)")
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

    if os.path.isdir(args.record):
        return _run_folder(args)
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


def _run_folder(args) -> int:
    """Every ``*.json`` record of a folder: checked, a page each, and an index (exit 1 if any
    game did not replay; each such game is one line naming it)."""
    from atlatl_marl.files import atomic_write_text
    from atlatl_marl.replay.record import ReplayError, load_record, replay_record
    from atlatl_marl.replay.viewer import folder_index_html, write_html

    folder = args.record
    if args.save_record or args.game:
        raise UsageError("--save-record and --game are for one Atlatl log, not a folder of records")
    try:
        names = sorted(n for n in os.listdir(folder) if n.endswith(".json"))
    except OSError as exc:
        raise UsageError(f"cannot read the folder {folder}: {exc.strerror or exc}") from None
    if not names:
        raise UsageError(f"{folder} holds no game records (*.json)")
    if len(names) > MAX_FOLDER_GAMES:
        raise UsageError(f"{folder} holds {len(names)} records; at most {MAX_FOLDER_GAMES} are replayed at once")
    output = args.output or folder
    if not args.check:
        try:
            os.makedirs(output, exist_ok=True)
        except OSError as exc:
            raise UsageError(f"cannot make the folder {output}: {exc.strerror or exc}") from None
    rows, failed = [], 0
    for name in names:
        path = os.path.join(folder, name)
        try:
            record = load_record(path)
            state = replay_record(record, name)
        except ReplayError as exc:
            failed += 1
            print(str(exc).splitlines()[0])
            rows.append({"file": name, "error": str(exc).splitlines()[0]})
            continue
        page = os.path.splitext(name)[0] + ".html"
        if not args.check:
            target = os.path.join(output, page)
            try:
                write_html(record, target, name)
            except OSError as exc:
                raise UsageError(f"cannot write {target}: {exc.strerror or exc}") from None
        rows.append({"file": name, "page": page, "players": record.get("players", {}),
                     "score": float(state.score), "decisions": len(record["decisions"])})
    replayed = len(rows) - failed
    if not args.check:
        index = os.path.join(output, "index.html")
        title = f"{os.path.basename(os.path.normpath(folder))}: {len(rows)} recorded games"
        _write(lambda: atomic_write_text(index, folder_index_html(title, rows)), index,
               f" (and {replayed} game pages beside it)")
    print(f"{folder}: {replayed} of {len(rows)} games replay exactly" + (f"; {failed} did not" if failed else ""))
    return 1 if failed else 0


__all__ = ["add_options", "run"]
