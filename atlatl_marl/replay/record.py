"""The game-record format: building a record from the rules' events, files, and exact replay.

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

Playing games to record them is :mod:`atlatl_marl.replay.recording`; the browser viewer is
:mod:`atlatl_marl.replay.viewer`. This module needs only the rules.
"""

from __future__ import annotations

import json
import os
from typing import Iterable, Iterator

from atlatl_marl.engine import Event, Game, GameState, rules
from atlatl_marl.engine.hexgrid import MAX_MAP_SIDE
from atlatl_marl.engine.scenario import MAX_NAME_CHARS, ScenarioError, scenario_from_dict, scenario_to_dict
from atlatl_marl.errors import AtlatlError
from atlatl_marl.files import atomic_write_text, display_name, read_json_file, shown, text_field

FORMAT = "atlatl-replay"
VERSION = 1
#: Largest record file read (records are untrusted input): a 1000-phase game of a full map
#: is a few MB, Atlatl-sized games a few kB.
MAX_RECORD_BYTES = 64 * 1024 * 1024
#: Longest player name: ``model:PATH`` with a path up to Linux's PATH_MAX (4096).
MAX_PLAYER_CHARS = 4096 + 64

#: A city owner as records write it.
OWNER_NAMES = {rules.NEUTRAL: "neutral", rules.BLUE: "blue", rules.RED: "red"}


class ReplayError(AtlatlError, ValueError):
    """A record that cannot be read or does not replay; the message is one line."""


# --- Building records -------------------------------------------------------------------------

def _cities(state: GameState) -> dict[str, str]:
    return {state.game.grid.name(h): OWNER_NAMES[int(state.city_owner[h])] for h in state.game.city_hexes}


def _entry(event: Event, after: GameState) -> dict:
    """The record of one decision, from the rules' event and the state right after it."""
    game = after.game
    entry = {"faction": rules.FACTIONS[event.faction], "unit": int(event.unit), "action": int(event.action),
             "kind": event.kind}
    if event.kind in ("move", "fire"):
        entry["from"] = game.grid.name(event.from_hex)
        entry["to"] = game.grid.name(event.to_hex)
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


def _start(state: GameState) -> dict:
    return {"score": float(state.score), "phases_complete": int(state.phases_complete),
            "cities": _cities(state)}


def _summary(state: GameState) -> dict:
    return {"score": float(state.score), "phases_complete": int(state.phases_complete),
            "over": bool(state.is_terminal())}


def record_from_events(game: Game, events: Iterable[Event], players: dict | None = None,
                       info: dict | None = None) -> dict:
    """A record of the game whose decisions produced ``events`` from ``game``'s initial state.

    The events may come from :func:`atlatl_marl.play.play_game` (``record=True``) or from an
    env's ``env.unwrapped.last_event`` after each step. Their actions are replayed here so that each score is the
    rules' own; a mismatch with an event raises :class:`ReplayError`.
    """
    state = game.new_initial_state()
    start = _start(state)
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
    """Write a record (atomically: :func:`atlatl_marl.files.atomic_write`)."""
    atomic_write_text(path, dumps_record(record))


def load_record(path: str | os.PathLike) -> dict:
    """Read a record file; raise :class:`ReplayError` with one line on any problem.

    Only the file's shape is checked here (every field's type, and the numbers against their
    bounds); :func:`replay_states` checks it against the rules.
    """
    name = display_name(path)
    record = read_json_file(path, MAX_RECORD_BYTES, "game record", ReplayError)
    _check_shape(record, name)
    return record


def _label(record, name: str | None) -> str:
    """What messages call a record: the file name given, else its (shortened) name field."""
    if name:
        return name
    value = record.get("name") if isinstance(record, dict) else None
    return shown(value)[1:-1] if isinstance(value, str) and value else "record"


def _text(value, where: str, limit: int) -> None:
    text_field(value, where, limit, ReplayError)


def _check_shape(record, name: str = "record") -> None:
    """Refuse, with one line naming the field, a record whose fields have the wrong type or are
    out of bounds: every decision's action must be an integer below ``num_actions``, and a
    record must end with its ``final`` summary (one cut short lacks it)."""
    if not isinstance(record, dict) or record.get("format") != FORMAT:
        raise ReplayError(f"{name}: not a game record (expected \"format\": \"{FORMAT}\")")
    if record.get("version") != VERSION or isinstance(record.get("version"), bool):
        raise ReplayError(f"{name}: record version {shown(record.get('version'))}; this build reads version {VERSION}")
    for key, kind in (("scenario", dict), ("decisions", list), ("width", int), ("height", int),
                      ("num_actions", int), ("start", dict), ("final", dict)):
        value = record.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            cut = " (a record cut short?)" if key == "final" else ""
            raise ReplayError(f"{name}: '{key}' is missing or not a {'object' if kind is dict else kind.__name__}{cut}")
    for key in ("width", "height"):
        if not 1 <= record[key] <= MAX_MAP_SIDE:
            raise ReplayError(f"{name}: '{key}' {shown(record[key])} is outside 1..{MAX_MAP_SIDE}")
    if record["num_actions"] not in (rules.NUM_ACTIONS_RING1, rules.NUM_ACTIONS_RING2):
        raise ReplayError(f"{name}: 'num_actions' must be {rules.NUM_ACTIONS_RING1} or {rules.NUM_ACTIONS_RING2}, "
                          f"got {shown(record['num_actions'])}")
    if "name" in record:
        _text(record["name"], f"{name}: 'name'", MAX_NAME_CHARS)
    players = record.get("players", {})
    if not isinstance(players, dict):
        raise ReplayError(f"{name}: 'players' must be an object (faction: player), got {shown(players)}")
    for faction, player in players.items():
        if faction not in rules.FACTIONS:
            raise ReplayError(f"{name}: 'players' has {shown(faction)}; its keys are blue and red")
        _text(player, f"{name}: players.{faction}", MAX_PLAYER_CHARS)
    if not isinstance(record.get("info", {}), dict):
        raise ReplayError(f"{name}: 'info' must be an object, got {shown(record.get('info'))}")
    top = record["num_actions"] - 1
    for i, d in enumerate(record["decisions"], start=1):
        if not isinstance(d, dict):
            raise ReplayError(f"{name}: decision {i} is not an object")
        action = d.get("action")
        if not isinstance(action, int) or isinstance(action, bool):
            raise ReplayError(f"{name}: decision {i} has no integer 'action' (got {shown(action)})")
        if not 0 <= action <= top:
            raise ReplayError(f"{name}: decision {i}: action {shown(action)} is outside 0..{top}")


# --- Replaying --------------------------------------------------------------------------------

def game_of(record: dict, name: str | None = None) -> Game:
    """The :class:`Game` a record was played on."""
    label = _label(record, name)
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
            return f"the rules give {key}={shown(ours[key])}, the record has none"
        if key not in ours:
            return f"the record has {shown(key)[1:-1] if isinstance(key, str) else key}={shown(recorded[key])}, " \
                   f"the rules give none"
        if recorded[key] != ours[key] or isinstance(recorded[key], bool) != isinstance(ours[key], bool):
            return f"recorded {key}={shown(recorded[key])}, the rules give {shown(ours[key])}"
    return None


def replay_states(record: dict, name: str | None = None) -> Iterator[tuple[GameState, Event | None]]:
    """Replay a record through the rules: yield ``(state, event)`` for step 0 (the start,
    event ``None``) and after each decision, checking every decision against the rules.

    The state yielded is the live one: clone it to keep it. Raises :class:`ReplayError` at the
    first decision the rules do not reproduce exactly, numbering decisions from 1 as the
    viewer's steps do.
    """
    label = _label(record, name)
    game = game_of(record, label)
    state = game.new_initial_state()
    problem = _mismatch(record["start"], _start(state))  # _check_shape: it is there
    if problem:
        raise ReplayError(f"{label}: start: {problem}")
    yield state, None
    for i, recorded in enumerate(record["decisions"], start=1):  # decision i leads to step i
        if state.unit_on_move < 0:
            raise ReplayError(f"{label}: decision {i}: the game is already over")
        on_move = {"faction": rules.FACTIONS[state.faction_on_move], "unit": int(state.unit_on_move)}
        for key, value in on_move.items():
            if recorded.get(key) != value:
                raise ReplayError(f"{label}: decision {i}: recorded {key}={shown(recorded.get(key))}, "
                                  f"but {key} {value!r} is on move")
        try:
            event = state.apply_action(recorded["action"])
        except ValueError as exc:
            raise ReplayError(f"{label}: decision {i}: {exc}") from None
        problem = _mismatch(recorded, _entry(event, state))
        if problem:
            raise ReplayError(f"{label}: decision {i}: {problem}")
        yield state, event
    problem = _mismatch(record["final"], _summary(state))  # _check_shape: it is there
    if problem:
        raise ReplayError(f"{label}: final: {problem}")


def replay_record(record: dict, name: str | None = None) -> GameState:
    """Check a whole record against the rules; return the final state."""
    state = None
    for state, _ in replay_states(record, name):
        pass
    return state


__all__ = ["FORMAT", "VERSION", "MAX_RECORD_BYTES", "OWNER_NAMES", "ReplayError", "record_from_events",
           "dumps_record", "save_record", "load_record", "game_of", "replay_states", "replay_record"]
