"""Recorded games: a small JSON format, exact replay through the rules, and a browser viewer.

A record holds the scenario (as an Atlatl ``.scn`` document), the players, and every decision
with what it did and blue's score after it. Replaying a record re-applies each action to a
fresh game and checks that the rules give back exactly what was recorded (scores compared as
IEEE doubles, which JSON round-trips), so a record is also a regression test of the rules.

Record format (``"format": "atlatl-replay"``, ``"version": 1``)::

    {"format": "atlatl-replay", "version": 1,
     "name": "generated-L5", "width": 5, "height": 5, "num_actions": 7,
     "players": {"blue": "pass-agg", "red": "random"},
     "info": {"seed": 0, "game": 3},                 # free-form provenance
     "scenario": {... Atlatl .scn document ...},
     "start": {"score": 0.0, "phases_complete": 0, "cities": {"hex-2-4": "neutral"}},
     "decisions": [
       {"faction": "blue", "unit": 0, "action": 3, "kind": "move",
        "from": "hex-1-0", "to": "hex-1-1", "score": 0.0},
       {"faction": "red", "unit": 5, "action": 1, "kind": "fire", "from": "hex-1-2",
        "to": "hex-1-1", "target": 0, "damage": 50.0, "killed": false, "score": -50.0},
       {"faction": "red", "unit": 6, "action": 0, "kind": "skip", "score": -26.0,
        "phases_ended": 1, "city_score": 24.0, "cities": {"hex-2-4": "blue"}}],
     "final": {"score": -26.0, "phases_complete": 20, "over": true}}

``unit`` and ``target`` index the scenario's unit list; ``damage`` is the strength scored (a
destroyed unit's remainder included, as Atlatl scores it); ``phases_ended`` is present when the
decision ended phases, with the points the cities scored at those phase ends and the owners.

The viewer (:func:`write_html`) is one HTML file with inline SVG and script and no network
access (its content security policy forbids any). It draws what :func:`render.rgb_array
<atlatl_marl.render.rgb_array>` draws, from the same layout and style. Every frame is computed
here by the rules; the page's script only draws. Keys: left/right arrows step (shift: ten
steps), Home/End, space plays and pauses; ``game.html#step=N`` opens at step N.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from atlatl_marl import render

from atlatl_marl.engine import rules
from atlatl_marl.files import read_json_file
from atlatl_marl.engine.rules import FACTIONS, Event, Game, GameState
from atlatl_marl.engine.scenario import Scenario, ScenarioError, scenario_from_dict, scenario_to_dict
from atlatl_marl.cli.help_format import DefaultsHelpFormatter

FORMAT = "atlatl-replay"
VERSION = 1
#: Largest record file read (records are untrusted input).
MAX_RECORD_BYTES = 64 * 1024 * 1024
#: File name of game ``index`` in a folder of recorded games.
GAME_FILE = "game-{index:06d}.json"
#: Milliseconds between steps when the viewer plays, as offered in its speed menu.
PLAY_INTERVALS_MS = (1000, 500, 200, 50)
DEFAULT_PLAY_INTERVAL_MS = 500
#: Steps taken by shift + arrow in the viewer.
BIG_STEP = 10

_OWNER_NAMES = {rules.NEUTRAL: "neutral", rules.BLUE: "blue", rules.RED: "red"}


class ReplayError(ValueError):
    """A record that cannot be read or does not replay; the message is one line."""


# --- Building records -------------------------------------------------------------------------

def hex_name(game: Game, hex_index: int) -> str:
    col, row = game.grid.coords(int(hex_index))
    return f"hex-{col}-{row}"


def _cities(state: GameState) -> dict[str, str]:
    return {hex_name(state.game, h): _OWNER_NAMES[int(state.city_owner[h])] for h in state.game.city_hexes}


def _entry(event: Event, after: GameState) -> dict:
    """The record of one decision, from the rules' event and the state right after it."""
    game = after.game
    entry = {"faction": FACTIONS[event.faction], "unit": int(event.unit), "action": int(event.action),
             "kind": event.kind}
    if event.kind in ("move", "fire"):
        entry["from"] = hex_name(game, event.from_hex)
        entry["to"] = hex_name(game, event.to_hex)
    if event.kind == "fire":
        entry["target"] = int(event.target)
        entry["damage"] = float(event.damage)
        entry["killed"] = bool(event.killed)
    if event.phases_ended:
        entry["phases_ended"] = int(event.phases_ended)
        # No unit moves between phase ends triggered by one decision, so each scored the same.
        entry["city_score"] = event.phases_ended * after.city_points()
        entry["cities"] = _cities(after)
    entry["score"] = float(after.score)
    return entry


def _summary(state: GameState) -> dict:
    return {"score": float(state.score), "phases_complete": int(state.phases_complete),
            "over": bool(state.is_terminal())}


def record_from_events(game: Game, events: Iterable[Event], players: dict | None = None,
                       info: dict | None = None) -> dict:
    """A record of the game whose decisions produced ``events`` from ``game``'s initial state.

    The events may come from :func:`atlatl_marl.play.play_game` (``record=True``) or from an
    env's ``infos[agent]["event"]``. Their actions are replayed here so that each score is the
    rules' own; a mismatch with an event raises :class:`ReplayError`.
    """
    state = game.new_initial_state()
    start = {"score": float(state.score), "phases_complete": int(state.phases_complete),
             "cities": _cities(state)}
    decisions = []
    for i, event in enumerate(events):
        if state.unit_on_move != event.unit or state.faction_on_move != event.faction:
            raise ReplayError(f"event {i} is about unit {event.unit} but unit {state.unit_on_move} is on move")
        again = state.apply_action(event.action)
        if _entry(again, state) != _entry(event, state):
            raise ReplayError(f"event {i} does not follow from the rules: {event} vs {again}")
        decisions.append(_entry(again, state))
    return {
        "format": FORMAT, "version": VERSION,
        "name": game.scenario.name, "width": game.width, "height": game.height,
        "num_actions": game.num_actions,
        "players": dict(players or {}), "info": dict(info or {}),
        "scenario": scenario_to_dict(game.scenario),
        "start": start, "decisions": decisions, "final": _summary(state),
    }


def record_game(scenario: Scenario | Game, blue, red, blue_seed=None, red_seed=None,
                num_actions: int | None = None, info: dict | None = None) -> dict:
    """Play one game and return its record.

    ``blue`` and ``red`` are policies (objects with ``reset``/``act``) or policy names;
    each is reset with its seed (a name is built with it).
    """
    from policies import make_policy

    from atlatl_marl.play import play_game

    game = scenario if isinstance(scenario, Game) else Game(scenario, num_actions=num_actions)
    players, names = [], {}
    for faction, policy, seed in (("blue", blue, blue_seed), ("red", red, red_seed)):
        if isinstance(policy, str):
            names[faction] = policy
            policy = make_policy(policy, seed=seed)
        else:
            names[faction] = getattr(policy, "name", type(policy).__name__)
        policy.reset(seed)
        players.append(policy)
    result = play_game(game.new_initial_state(), players[0], players[1], record=True)
    return record_from_events(game, result.events, players=names, info=info)


def record_pit_games(directory: str | os.PathLike, blue: str, red: str, source, games: int,
                     seed: int = 0) -> list[Path]:
    """Record games ``0..games-1`` of the pit run ``pit(blue, red, source, games, seed)``.

    Game ``i`` uses the pit's seeds (:func:`atlatl_marl.play.start_game`), so its record
    replays to the score that run reports for game ``i``. Files are ``game-000000.json``, ...
    in ``directory`` (created if missing). Returns their paths in game order.
    """
    from atlatl_marl.play import start_game

    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(int(games)):
        game, rng = start_game(source, seed, i)
        record = record_game(game, blue, red, rng, rng,
                             info={"seed": int(seed), "game": i, "source": source.describe()})
        path = out / GAME_FILE.format(index=i)
        save_record(record, path)
        paths.append(path)
    return paths


# --- Files ------------------------------------------------------------------------------------

def dumps_record(record: dict) -> str:
    """JSON text of a record: compact, one decision a line (small files that diff well)."""
    compact = {"separators": (",", ":"), "allow_nan": False}
    lines = ["{"]
    keys = [k for k in record if k != "decisions"]
    for k in keys:
        lines.append(f"{json.dumps(k)}:{json.dumps(record[k], **compact)},")
    decisions = [json.dumps(d, **compact) for d in record.get("decisions", [])]
    lines.append('"decisions":[')
    lines.append(",\n".join(decisions))
    lines.append("]}")
    return "\n".join(lines) + "\n"


def save_record(record: dict, path: str | os.PathLike) -> None:
    """Write a record (atomically: a temporary file, then a rename)."""
    path = os.fspath(path)
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(dumps_record(record))
    os.replace(tmp, path)


def load_record(path: str | os.PathLike) -> dict:
    """Read a record file; raise :class:`ReplayError` with one line on any problem.

    Only the file's shape is checked here; :func:`replay_states` checks it against the rules.
    """
    name = os.path.basename(os.fspath(path))
    record = read_json_file(path, MAX_RECORD_BYTES, "game record", ReplayError)
    _check_shape(record, name)
    return record


def _check_shape(record, name: str = "record") -> None:
    if not isinstance(record, dict) or record.get("format") != FORMAT:
        raise ReplayError(f"{name}: not a game record (expected \"format\": \"{FORMAT}\")")
    if record.get("version") != VERSION:
        raise ReplayError(f"{name}: record version {record.get('version')!r}; this build reads version {VERSION}")
    for key, kind in (("scenario", dict), ("decisions", list), ("width", int), ("height", int),
                      ("num_actions", int)):
        value = record.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise ReplayError(f"{name}: '{key}' is missing or not a {kind.__name__}")
    for i, d in enumerate(record["decisions"], start=1):
        if not isinstance(d, dict):
            raise ReplayError(f"{name}: decision {i} is not an object")
        action = d.get("action")
        if not isinstance(action, int) or isinstance(action, bool):
            raise ReplayError(f"{name}: decision {i} has no integer 'action'")


# --- Replaying --------------------------------------------------------------------------------

def game_of(record: dict, name: str | None = None) -> Game:
    """The :class:`Game` a record was played on."""
    label = name or str(record.get("name") or "record")
    _check_shape(record, label)
    try:
        scenario = scenario_from_dict(record["scenario"], name=str(record.get("name") or "scenario"))
        game = Game(scenario, num_actions=record["num_actions"])
    except (ScenarioError, ValueError) as exc:
        raise ReplayError(f"{label}: bad scenario in record: {exc}") from None
    if (game.width, game.height) != (record["width"], record["height"]):
        raise ReplayError(f"{label}: the scenario is {game.width} x {game.height}, "
                          f"the record says {record['width']} x {record['height']}")
    return game


def _mismatch(recorded: dict, ours: dict) -> str | None:
    for key in list(ours) + [k for k in recorded if k not in ours]:
        if key not in recorded:
            return f"the rules give {key}={ours[key]!r}, the record has none"
        if key not in ours:
            return f"the record has {key}={recorded[key]!r}, the rules give none"
        if recorded[key] != ours[key] or isinstance(recorded[key], bool) != isinstance(ours[key], bool):
            return f"recorded {key}={recorded[key]!r}, the rules give {ours[key]!r}"
    return None


def replay_states(record: dict, name: str | None = None) -> Iterator[tuple[GameState, Event | None]]:
    """Replay a record through the rules: yield ``(state, event)`` for step 0 (the start,
    event ``None``) and after each decision, checking every decision against the rules.

    The state yielded is the live one: clone it to keep it. Raises :class:`ReplayError` at the
    first decision the rules do not reproduce exactly, numbering decisions from 1 as the
    viewer's steps do.
    """
    label = name or str(record.get("name") or "record")
    game = game_of(record, label)
    state = game.new_initial_state()
    start = record.get("start")
    if isinstance(start, dict):
        ours = {"score": float(state.score), "phases_complete": int(state.phases_complete),
                "cities": _cities(state)}
        problem = _mismatch(start, ours)
        if problem:
            raise ReplayError(f"{label}: start: {problem}")
    yield state, None
    for i, recorded in enumerate(record["decisions"], start=1):  # decision i leads to step i
        if state.unit_on_move < 0:
            raise ReplayError(f"{label}: decision {i}: the game is already over")
        on_move = {"faction": FACTIONS[state.faction_on_move], "unit": int(state.unit_on_move)}
        for key, value in on_move.items():
            if recorded.get(key) != value:
                raise ReplayError(f"{label}: decision {i}: recorded {key}={recorded.get(key)!r}, "
                                  f"but {key} {value!r} is on move")
        try:
            event = state.apply_action(recorded["action"])
        except ValueError as exc:
            raise ReplayError(f"{label}: decision {i}: {exc}") from None
        problem = _mismatch(recorded, _entry(event, state))
        if problem:
            raise ReplayError(f"{label}: decision {i}: {problem}")
        yield state, event
    final = record.get("final")
    if isinstance(final, dict):
        problem = _mismatch(final, _summary(state))
        if problem:
            raise ReplayError(f"{label}: final: {problem}")


def replay_record(record: dict, name: str | None = None) -> GameState:
    """Check a whole record against the rules; return the final state."""
    state = None
    for state, _ in replay_states(record, name):
        pass
    return state


# --- The viewer -------------------------------------------------------------------------------

def phase_text(state: GameState) -> str:
    """The phase as the viewer shows it: the phase in progress, of ``maxPhases``."""
    game = state.game
    if state.is_terminal():
        return f"{game.max_phases}/{game.max_phases} (game over)"
    return f"{state.phases_complete + 1}/{game.max_phases}"


def score_text(score: float) -> str:
    return f"{score:+.3f}"


def _unit_label(game: Game, u: int) -> str:
    name = game.scenario.units[u].name or f"unit {u}"
    return f"{FACTIONS[game.unit_faction[u]]} {rules.UNIT_TYPES[game.unit_type[u]]} '{name}'"


def describe(game: Game, event: Event, step: int) -> str:
    """One line about a decision, for the viewer's log."""
    who = _unit_label(game, event.unit)
    if event.kind == "skip":
        text = f"{who} is skipped"
    elif event.kind == "move":
        text = f"{who} moves {hex_name(game, event.from_hex)} -> {hex_name(game, event.to_hex)}"
    else:
        text = (f"{who} fires at {_unit_label(game, event.target)} on {hex_name(game, event.to_hex)}: "
                f"{event.damage:g} scored" + (", destroyed" if event.killed else ""))
    if event.phases_ended:
        phases = "phase ends" if event.phases_ended == 1 else f"{event.phases_ended} phases end"
        text += f"; {phases}"
    return f"{step}. {text}"


def _frame(state: GameState, event: Event | None, step: int) -> dict:
    game = state.game
    frame = {
        "u": [int(h) if alive else -1 for h, alive in zip(state.unit_hex, state.unit_alive)],
        "l": [render.strength_label(s) for s in state.unit_strength],
        "c": [int(state.city_owner[h]) for h in game.city_hexes],
        "m": int(state.unit_on_move),
        "t": render.status_line(state),
        "p": phase_text(state),
        "s": score_text(state.score),
        "o": "game over" if state.is_terminal() else f"{FACTIONS[state.faction_on_move]} on move",
        "d": "start" if event is None else describe(game, event, step),
        "x": None,
    }
    if event is not None and event.kind in ("move", "fire"):
        frame["x"] = [event.kind, int(event.from_hex), int(event.to_hex)]
    return frame


def viewer_data(record: dict, name: str | None = None) -> dict:
    """Everything the viewer page draws: static board, style, and one frame per step."""
    frames, game = [], None
    for step, (state, event) in enumerate(replay_states(record, name)):
        game = state.game
        frames.append(_frame(state, event, step))
    centres, size = render.board_layout(game.width, game.height)
    players = record.get("players") or {}
    title = str(record.get("name") or "game")
    versus = f"{players.get('blue', '?')} (blue) vs {players.get('red', '?')} (red)"
    style = {k: (list(v) if isinstance(v, tuple) else v) for k, v in render.STYLE.items()}
    return {
        "title": title, "versus": versus, "size": list(size), "width": game.width,
        "centres": np.round(centres, 3).tolist(),
        "terrain": [int(t) for t in game.terrain],
        "terrain_names": list(rules.TERRAINS),
        "cities": [int(h) for h in game.city_hexes],
        "units": [{"faction": int(game.unit_faction[u]), "type": int(game.unit_type[u]),
                   "name": _unit_label(game, u)} for u in range(game.num_units)],
        "types": {"infantry": rules.INFANTRY, "mechinf": rules.MECHINF, "armor": rules.ARMOR,
                  "artillery": rules.ARTILLERY},
        "neutral": rules.NEUTRAL,
        "style": style,
        "corners": [list(c) for c in render.hex_corners()],
        "ring": [list(c) for c in render.hex_corners(render.STYLE["city_ring"])],
        "intervals": list(PLAY_INTERVALS_MS), "interval": DEFAULT_PLAY_INTERVAL_MS,
        "big_step": BIG_STEP,
        "frames": frames,
    }


def _script_json(data) -> str:
    """JSON safe inside a <script> element: no '<', '>' or '&' can close or confuse it."""
    text = json.dumps(data, separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def _html_text(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")


def replay_html(record: dict, name: str | None = None) -> str:
    """The self-contained viewer page of a record (checked against the rules first)."""
    data = viewer_data(record, name)
    return (_PAGE.replace("@TITLE@", _html_text(f"{data['title']}: {data['versus']}"))
            .replace("@DATA@", _script_json(data)))


def write_html(record: dict, path: str | os.PathLike, name: str | None = None) -> None:
    page = replay_html(record, name)
    path = os.fspath(path)
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(page)
    os.replace(tmp, path)


def frames_rgb(record: dict, name: str | None = None) -> Iterator[np.ndarray]:
    """``render.rgb_array`` pictures of every step of a record (the viewer's frames)."""
    for state, event in replay_states(record, name):
        yield render.rgb_array(state, event)


# --- Command line -----------------------------------------------------------------------------

def add_parser(subparsers) -> None:
    """``atlatl replay GAME.json -o game.html``."""
    p = subparsers.add_parser(
        "replay", help="check a recorded game against the rules and write a browser viewer",
        description="Replay a recorded game (from `atlatl pit --record DIR`) through the rules, "
                    "checking every decision, and write one self-contained HTML file that shows "
                    "it: arrows step, Home/End, space plays; open GAME.html#step=N for step N. "
                    "GAME may also be a game log written by the Atlatl engine's server "
                    "(--blueReplay/--redReplay FILE): every observation in it is checked against "
                    "this engine's rules, and the first difference is reported.",
        formatter_class=DefaultsHelpFormatter)
    p.add_argument("record", metavar="GAME", help="a recorded game (.json), or an Atlatl game log")
    p.add_argument("-o", "--output", metavar="HTML", help="the page to write (default: GAME.html)")
    p.add_argument("--check", action="store_true", help="only check the game; write no page")
    p.add_argument("--game", type=int, default=0, help="which game of an Atlatl log (0 = its first)")
    p.add_argument("--save-record", metavar="JSON",
                   help="with an Atlatl log: also save the game as this project's record")
    p.set_defaults(func=run_replay)


add_replay_parser = add_parser


def run_replay(args) -> int:
    from atlatl_marl.cli import CommandError

    try:
        name = os.path.basename(args.record)
        from atlatl_marl.replay.atlatl_log import import_log, is_atlatl_log

        if is_atlatl_log(args.record):
            record, checked = import_log(args.record, args.game)
            print(f"{name} game {args.game}: {checked} observations match this engine "
                  f"({len(record['decisions'])} decisions); final score {score_text(record['final']['score'])}")
            if args.save_record:
                save_record(record, args.save_record)
                print(f"wrote {args.save_record}")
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
        write_html(record, output, name)
    except ReplayError as exc:
        raise CommandError(str(exc)) from None
    except OSError as exc:
        raise CommandError(f"cannot write {args.output}: {exc.strerror or exc}") from None
    print(f"wrote {output} ({len(record['decisions'])} decisions)")
    return 0


# --- The page ---------------------------------------------------------------------------------
# Placeholders: @TITLE@ (HTML-escaped text) and @DATA@ (script-safe JSON from viewer_data).

_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta http-equiv="Content-Security-Policy" content="default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>@TITLE@</title>
<style>
body { font-family: DejaVu Sans, Verdana, sans-serif; font-size: 14px; margin: 8px; color: #141414; }
#board { display: block; margin: 6px 0; }
#controls button { font-size: 14px; min-width: 2.4em; }
#controls { display: flex; gap: 4px; align-items: center; flex-wrap: wrap; }
#slider { width: 320px; }
#status span { font-weight: bold; }
#event { margin-top: 4px; min-height: 1.3em; font-family: DejaVu Sans Mono, monospace; font-size: 12px; }
h1 { font-size: 16px; margin: 0 0 2px 0; }
.help { color: #666; font-size: 12px; }
</style>
</head>
<body>
<h1 id="title"></h1>
<div id="status">phase <span id="phase"></span> &middot; score <span id="score"></span> &middot;
<span id="onmove"></span> &middot; step <span id="step"></span> / <span id="steps"></span></div>
<svg id="board"></svg>
<div id="controls">
<button id="first" title="first step (Home)">|&lt;</button>
<button id="prev" title="step back (left arrow)">&lt;</button>
<button id="play" title="play / pause (space)">play</button>
<button id="next" title="step forward (right arrow)">&gt;</button>
<button id="last" title="last step (End)">&gt;|</button>
<input id="slider" type="range" min="0" value="0" step="1" aria-label="step">
<select id="speed" title="play speed"></select>
</div>
<div id="event"></div>
<div class="help">left/right: step (shift: 10) &middot; Home/End &middot; space: play/pause &middot; link to a step: #step=N</div>
<script id="replay-data" type="application/json">@DATA@</script>
<script>
"use strict";
(function () {
  const D = JSON.parse(document.getElementById("replay-data").textContent);
  const S = D.style;
  const R = S.radius;
  const board = document.getElementById("board");
  const NS = board.namespaceURI;
  const last = D.frames.length - 1;
  let step = 0, timer = null, interval = D.interval;

  function rgb(c) { return "rgb(" + c[0] + "," + c[1] + "," + c[2] + ")"; }
  function el(tag, attrs, parent) {
    const e = document.createElementNS(NS, tag);
    for (const k in attrs) e.setAttribute(k, attrs[k]);
    (parent || board).appendChild(e);
    return e;
  }
  function points(c, offsets) {
    return offsets.map(function (o) { return (c[0] + o[0]) + "," + (c[1] + o[1]); }).join(" ");
  }

  // Static layer: background, terrain, the city rings (recoloured per step).
  board.setAttribute("width", D.size[0]);
  board.setAttribute("height", D.size[1]);
  board.setAttribute("viewBox", "0 0 " + D.size[0] + " " + D.size[1]);
  el("rect", {x: 0, y: 0, width: D.size[0], height: D.size[1], fill: rgb(S.background)});
  const scene = el("g", {});
  D.centres.forEach(function (c, h) {
    const t = el("polygon", {points: points(c, D.corners), fill: rgb(S.terrain[D.terrain[h]]),
                             stroke: rgb(S.hex_edge), "stroke-width": 1}, scene);
    el("title", {}, t).textContent = "hex-" + (h % D.width) + "-" + Math.floor(h / D.width) + " " +
                                     D.terrain_names[D.terrain[h]];
  });
  const rings = D.cities.map(function (h) {
    return el("polygon", {points: points(D.centres[h], D.ring), fill: "none",
                          "stroke-width": S.city_ring_width, "stroke-linejoin": "round"}, scene);
  });
  const statusText = el("text", {x: S.margin, y: S.header / 2, "font-size": S.status_font,
                                 "font-family": S.font_family, "dominant-baseline": "central",
                                 fill: rgb(S.text), style: "white-space: pre"}, scene);
  const layer = el("g", {}, scene);

  function drawUnit(u, hex, label, onMove) {
    const c = D.centres[hex], unit = D.units[u];
    const bw = S.box_half_w * R, bh = S.box_half_h * R, by = c[1] + S.box_dy * R;
    const l = c[0] - bw, t = by - bh, r = c[0] + bw, b = by + bh;
    const g = el("g", {"data-unit": u}, layer);
    el("title", {}, g).textContent = unit.name;
    // Pillow draws an outline inside the box; SVG centres the stroke on the edge.
    const w = onMove ? S.on_move_width : 1, inset = (w - 1) / 2;
    el("rect", {x: l + inset, y: t + inset, width: 2 * bw - 2 * inset, height: 2 * bh - 2 * inset,
                fill: rgb(S.faction[unit.faction]), stroke: rgb(onMove ? S.on_move : S.unit_edge),
                "stroke-width": w}, g);
    const sym = {stroke: rgb(S.symbol), "stroke-width": S.symbol_width, fill: "none"};
    if (unit.type === D.types.infantry || unit.type === D.types.mechinf) {
      el("line", Object.assign({x1: l, y1: t, x2: r, y2: b}, sym), g);
      el("line", Object.assign({x1: l, y1: b, x2: r, y2: t}, sym), g);
    }
    if (unit.type === D.types.armor || unit.type === D.types.mechinf) {
      el("ellipse", Object.assign({cx: c[0], cy: by, rx: S.ellipse_rx * bw, ry: S.ellipse_ry * bh}, sym), g);
    }
    if (unit.type === D.types.artillery) {
      el("circle", {cx: c[0], cy: by, r: S.dot * R, fill: rgb(S.symbol)}, g);
    }
    const text = el("text", {x: c[0], y: c[1] + S.label_dy * R, "font-size": S.label_font,
                             "font-family": S.font_family, "text-anchor": "middle",
                             "dominant-baseline": "central", fill: rgb(S.text)}, g);
    text.textContent = label;
  }

  function drawLine(x) {
    const a = D.centres[x[1]], b = D.centres[x[2]];
    if (x[0] === "fire") {
      el("line", {x1: a[0], y1: a[1], x2: b[0], y2: b[1], stroke: rgb(S.fire),
                  "stroke-width": S.fire_width, class: "fire"}, layer);
      el("circle", {cx: b[0], cy: b[1], r: S.fire_ring * R, fill: "none", stroke: rgb(S.fire),
                    "stroke-width": S.fire_width}, layer);
    } else {
      el("line", {x1: a[0], y1: a[1], x2: b[0], y2: b[1], stroke: rgb(S.move),
                  "stroke-width": S.move_width, class: "move"}, layer);
      el("circle", {cx: a[0], cy: a[1], r: S.move_dot * R, fill: rgb(S.move)}, layer);
    }
  }

  function show(n) {
    step = Math.max(0, Math.min(last, n | 0));
    const f = D.frames[step];
    while (layer.firstChild) layer.removeChild(layer.firstChild);
    rings.forEach(function (ring, k) {
      const owner = f.c[k];
      ring.setAttribute("stroke", rgb(owner === D.neutral ? S.owner_neutral : S.faction[owner]));
    });
    f.u.forEach(function (hex, u) { if (hex >= 0) drawUnit(u, hex, f.l[u], u === f.m); });
    if (f.x) drawLine(f.x);
    statusText.textContent = f.t;
    document.getElementById("phase").textContent = f.p;
    document.getElementById("score").textContent = f.s;
    document.getElementById("onmove").textContent = f.o;
    document.getElementById("step").textContent = step;
    document.getElementById("event").textContent = f.d;
    document.getElementById("slider").value = step;
    document.body.setAttribute("data-step", step);
    if (step >= last) pause();
    try { history.replaceState(null, "", "#step=" + step); } catch (e) { /* file: pages may refuse */ }
  }

  function play() {
    if (timer !== null) return;
    if (step >= last) show(0);
    document.getElementById("play").textContent = "pause";
    document.body.setAttribute("data-playing", "1");
    timer = setInterval(function () { show(step + 1); }, interval);
  }
  function pause() {
    if (timer !== null) clearInterval(timer);
    timer = null;
    document.getElementById("play").textContent = "play";
    document.body.setAttribute("data-playing", "0");
  }
  function toggle() { if (timer === null) play(); else pause(); }

  document.getElementById("title").textContent = D.title + ": " + D.versus;
  document.getElementById("steps").textContent = last;
  const slider = document.getElementById("slider");
  slider.max = last;
  slider.addEventListener("input", function () { pause(); show(+slider.value); });
  const speed = document.getElementById("speed");
  D.intervals.forEach(function (ms) {
    const o = document.createElement("option");
    o.value = ms; o.textContent = (1000 / ms) + " steps/s";
    if (ms === interval) o.selected = true;
    speed.appendChild(o);
  });
  speed.addEventListener("change", function () {
    interval = +speed.value;
    if (timer !== null) { pause(); play(); }
  });
  const buttons = {first: function () { pause(); show(0); }, prev: function () { pause(); show(step - 1); },
                   play: toggle, next: function () { pause(); show(step + 1); },
                   last: function () { pause(); show(last); }};
  Object.keys(buttons).forEach(function (id) {
    const b = document.getElementById(id);
    b.addEventListener("click", buttons[id]);
    b.addEventListener("mousedown", function (e) { e.preventDefault(); });  // keep keys on the page
  });
  window.addEventListener("keydown", function (e) {
    if (e.altKey || e.ctrlKey || e.metaKey) return;
    const jump = e.shiftKey ? D.big_step : 1;
    if (e.key === "ArrowRight") { pause(); show(step + jump); }
    else if (e.key === "ArrowLeft") { pause(); show(step - jump); }
    else if (e.key === "Home") { pause(); show(0); }
    else if (e.key === "End") { pause(); show(last); }
    else if (e.key === " " || e.key === "k") toggle();
    else return;
    e.preventDefault();
  });
  function fromHash() {
    const m = /step=(\\d+)/.exec(location.hash);
    return m ? +m[1] : null;
  }
  window.addEventListener("hashchange", function () {
    const n = fromHash();
    if (n !== null && n !== step) { pause(); show(n); }
  });
  show(fromHash() || 0);
  document.body.setAttribute("data-ready", "1");
})();
</script>
</body>
</html>
"""
