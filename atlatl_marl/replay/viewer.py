"""The browser viewer of a record, its text lines, and ``rgb_array`` frames of every step.

The viewer (:func:`write_html`) is one HTML file with inline SVG and script and no network
access (its content security policy forbids any). It draws what :func:`render.rgb_array
<atlatl_marl.render.rgb_array>` draws, from the same layout and style. Every frame is computed
here by the rules (:func:`viewer_data`); the page's script only draws. Keys: left/right arrows
step (shift: ten steps), Home/End, space plays and pauses; ``game.html#step=N`` opens at step N.

The page is the package file ``viewer.html`` with two placeholders: ``@TITLE@`` (HTML-escaped
text) and ``@DATA@`` (script-safe JSON of :func:`viewer_data`).
"""

from __future__ import annotations

import functools
import importlib.resources
import json
import os
import re
from typing import Iterator

import numpy as np

from atlatl_marl import render
from atlatl_marl.engine import Event, Game, GameState, rules
from atlatl_marl.files import atomic_write_text
from atlatl_marl.replay.record import replay_states

#: Milliseconds between steps when the viewer plays, as offered in its speed menu.
PLAY_INTERVALS_MS = (1000, 500, 200, 50)
DEFAULT_PLAY_INTERVAL_MS = 500
#: Steps taken by shift + arrow in the viewer.
BIG_STEP = 10
#: The page template, a file of this package.
PAGE_FILE = "viewer.html"
#: The drawing script shared by the pages that show a board (inlined: the pages load nothing).
BOARD_SCRIPT = "board.js"


# --- Text -------------------------------------------------------------------------------------

def phase_text(state: GameState) -> str:
    """The phase as the viewer shows it: the phase in progress, of ``maxPhases``."""
    game = state.game
    if state.is_terminal():
        return f"{game.max_phases}/{game.max_phases} (game over)"
    return f"{state.phases_complete + 1}/{game.max_phases}"


def score_text(score: float) -> str:
    return f"{score:+.3f}"


def on_move_text(state: GameState) -> str:
    return "game over" if state.is_terminal() else f"{rules.FACTIONS[state.faction_on_move]} on move"


def unit_label(game: Game, u: int) -> str:
    """A unit as the viewer names it: faction, type and scenario name."""
    name = game.scenario.units[u].name or f"unit {u}"
    return f"{rules.FACTIONS[game.unit_faction[u]]} {rules.UNIT_TYPES[game.unit_type[u]]} '{name}'"


def describe(game: Game, event: Event, step: int) -> str:
    """One line about a decision, for the viewer's log."""
    who = unit_label(game, event.unit)
    if event.kind == "skip":
        text = f"{who} is skipped"
    elif event.kind == "move":
        text = f"{who} moves {game.grid.name(event.from_hex)} -> {game.grid.name(event.to_hex)}"
    else:
        text = (f"{who} fires at {unit_label(game, event.target)} on {game.grid.name(event.to_hex)}: "
                f"{event.damage:g} scored" + (", destroyed" if event.killed else ""))
    if event.phases_ended:
        phases = "phase ends" if event.phases_ended == 1 else f"{event.phases_ended} phases end"
        text += f"; {phases}"
    return f"{step}. {text}"


# --- The page's data --------------------------------------------------------------------------

def frame(state: GameState, event: Event | None, step: int) -> dict:
    """What the page shows at one step (``event``: the decision that led to it, None at step 0).

    ``unit_hex``: each unit's hex, -1 when out; ``unit_label``: each unit's strength as drawn;
    ``city_owner``: each city's owner, in the order of the data's ``cities``; ``unit_on_move``:
    the unit outlined (-1 when the game is over); ``status_text``, ``phase_text``,
    ``score_text``, ``on_move_text``, ``event_text``: the lines shown; ``line``: the decision's
    fire or move line, ``{"kind", "from_hex", "to_hex"}``, or None.
    """
    game = state.game
    line = None
    if event is not None and event.kind in ("move", "fire"):
        line = {"kind": event.kind, "from_hex": int(event.from_hex), "to_hex": int(event.to_hex)}
    return {
        "unit_hex": [int(h) if alive else -1 for h, alive in zip(state.unit_hex, state.unit_alive)],
        "unit_label": [render.strength_label(s) for s in state.unit_strength],
        "city_owner": [int(state.city_owner[h]) for h in game.city_hexes],
        "unit_on_move": int(state.unit_on_move),
        "status_text": render.status_line(state),
        "phase_text": phase_text(state),
        "score_text": score_text(state.score),
        "on_move_text": on_move_text(state),
        "event_text": "start" if event is None else describe(game, event, step),
        "line": line,
    }


def board_data(game: Game, title: str, versus: str) -> dict:
    """The static part of a page's data (``board.js`` draws from it): the layout, the style, the
    terrain, the cities and the units of ``game``."""
    centres, size = render.board_layout(game.width, game.height)
    style = {k: (list(v) if isinstance(v, tuple) else v) for k, v in render.STYLE.items()}
    return {
        "title": title, "versus": versus, "size": list(size),
        "centres": np.round(centres, 3).tolist(),
        "hex_names": [game.grid.name(h) for h in range(game.grid.size)],
        "terrain": [int(t) for t in game.terrain],
        "terrain_names": list(rules.TERRAINS),
        "cities": [int(h) for h in game.city_hexes],
        "units": [{"faction": int(game.unit_faction[u]), "type": int(game.unit_type[u]),
                   "name": unit_label(game, u)} for u in range(game.num_units)],
        "types": {"infantry": rules.INFANTRY, "mechinf": rules.MECHINF, "armor": rules.ARMOR,
                  "artillery": rules.ARTILLERY},
        "neutral": rules.NEUTRAL,
        "style": style,
        "corners": [list(c) for c in render.hex_corners()],
        "ring": [list(c) for c in render.hex_corners(render.STYLE["city_ring"])],
        "intervals": list(PLAY_INTERVALS_MS), "interval": DEFAULT_PLAY_INTERVAL_MS,
    }


def versus_text(players: dict) -> str:
    return f"{players.get('blue', '?')} (blue) vs {players.get('red', '?')} (red)"


#: The per-unit and per-city lists of a frame, which a change lists as ``[index, value]`` pairs.
FRAME_ARRAYS = ("unit_hex", "unit_label", "city_owner")
#: Fewest steps between two whole frames of a page (see :func:`viewer_data`).
MIN_KEYFRAME_EVERY = 64


def frame_change(before: dict, after: dict) -> dict:
    """What changed from the frame ``before`` to ``after``: the fields that differ, and for the
    lists of :data:`FRAME_ARRAYS` only the ``[index, value]`` pairs that differ."""
    change = {k: v for k, v in after.items() if k not in FRAME_ARRAYS and before.get(k) != v}
    for key in FRAME_ARRAYS:
        pairs = [[i, b] for i, (a, b) in enumerate(zip(before[key], after[key])) if a != b]
        if pairs:
            change[key] = pairs
    return change


def apply_change(before: dict, change: dict) -> dict:
    """The frame after ``change`` (the page's ``applyChange`` does the same)."""
    after = {**before, **change}
    for key in FRAME_ARRAYS:
        if key in change:
            values = list(before[key])
            for i, value in change[key]:
                values[i] = value
            after[key] = values
    return after


def full_frames(data: dict) -> Iterator[dict]:
    """Every step's whole frame from a page's data (:func:`viewer_data`)."""
    current = None
    for step, entry in enumerate(data["frames"]):
        current = entry if step % data["keyframe_every"] == 0 else apply_change(current, entry)
        yield current


def viewer_data(record: dict, name: str | None = None) -> dict:
    """Everything the viewer page draws: :func:`board_data` and a frame per step, stored as
    changes so that a page grows with what happens, not with steps x board: step ``k`` is the
    whole frame when ``k`` is a multiple of ``keyframe_every``, else its :func:`frame_change`
    from step ``k - 1``. The whole frames are one every ``max(64, units + cities)`` steps, so
    together they are about the size of the changes, and the page reaches any step from the
    whole frame before it in at most that many changes. (A 32 x 32 game of 512 units and 1000
    phases was reported to make a 456 MB page, a whole frame per decision.)"""
    changes, game, previous, every = [], None, None, MIN_KEYFRAME_EVERY
    for step, (state, event) in enumerate(replay_states(record, name)):
        if game is None:
            game = state.game
            every = max(MIN_KEYFRAME_EVERY, game.num_units + len(game.city_hexes))
        current = frame(state, event, step)
        changes.append(current if step % every == 0 else frame_change(previous, current))
        previous = current
    players = record.get("players") or {}
    data = board_data(game, str(record.get("name") or "game"), versus_text(players))
    data.update({"big_step": BIG_STEP, "keyframe_every": every, "frames": changes})
    return data


# --- The page ---------------------------------------------------------------------------------

@functools.cache
def package_text(name: str) -> str:
    """A text file of this package (``viewer.html``, ``board.js``)."""
    return importlib.resources.files(__package__).joinpath(name).read_text(encoding="utf-8")


def with_board_script(page: str) -> str:
    """``page`` with its ``@BOARD_JS@`` placeholder replaced by the board script."""
    return page.replace("@BOARD_JS@", package_text(BOARD_SCRIPT))


def page_template() -> str:
    """The viewer with its ``@TITLE@`` and ``@DATA@`` placeholders."""
    return with_board_script(package_text(PAGE_FILE))


def script_json(data) -> str:
    """JSON safe inside a <script> element: no '<', '>' or '&' can close or confuse it."""
    text = json.dumps(data, separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def html_text(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")


def fill_page(template: str, data: dict) -> str:
    """``template`` with ``@TITLE@`` (the data's title and players, HTML-escaped) and ``@DATA@``
    (the data as script-safe JSON) filled in, in one pass, so that a name reading "@DATA@" stays
    text."""
    fill = {"TITLE": html_text(f"{data['title']}: {data['versus']}"), "DATA": script_json(data)}
    return re.sub("@(TITLE|DATA)@", lambda m: fill[m.group(1)], template)


def replay_html(record: dict, name: str | None = None) -> str:
    """The self-contained viewer page of a record (checked against the rules first)."""
    return fill_page(page_template(), viewer_data(record, name))


def write_html(record: dict, path: str | os.PathLike, name: str | None = None) -> None:
    """Write the viewer page of a record (atomically)."""
    atomic_write_text(path, replay_html(record, name))


def folder_index_html(title: str, rows: list[dict]) -> str:
    """A page listing a folder's games: ``rows`` of ``{file, page, players, score, decisions}``,
    or ``{file, error}`` for a game that did not replay (no script: plain links and text)."""
    lines = []
    for row in rows:
        if "error" in row:
            lines.append(f"<tr><td>{html_text(row['file'])}</td><td colspan=3>not replayed: "
                         f"{html_text(row['error'])}</td></tr>")
            continue
        players = row["players"]
        versus = f"{players.get('blue', '?')} (blue) vs {players.get('red', '?')} (red)"
        lines.append(f"<tr><td><a href=\"{html_text(row['page'])}\">{html_text(row['file'])}</a></td>"
                     f"<td>{html_text(versus)}</td><td class=n>{html_text(score_text(row['score']))}</td>"
                     f"<td class=n>{row['decisions']}</td></tr>")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; style-src 'unsafe-inline'\">"
            f"<title>{html_text(title)}</title><style>body {{ font-family: DejaVu Sans, Verdana, sans-serif; "
            "font-size: 14px; } td, th { padding: 2px 10px; text-align: left; } .n { text-align: right; }"
            f"</style></head><body><h1>{html_text(title)}</h1>\n<p>{len(rows)} games; blue's final score "
            "(positive: blue ahead). Each game opens in the viewer.</p>\n<table><tr><th>game</th><th>players</th>"
            "<th class=n>score</th><th class=n>decisions</th></tr>\n" + "\n".join(lines) + "\n</table></body></html>\n")


def frames_rgb(record: dict, name: str | None = None) -> Iterator[np.ndarray]:
    """``render.rgb_array`` pictures of every step of a record (the viewer's frames)."""
    for state, event in replay_states(record, name):
        yield render.rgb_array(state, event)


__all__ = ["PLAY_INTERVALS_MS", "DEFAULT_PLAY_INTERVAL_MS", "BIG_STEP", "phase_text", "score_text",
           "on_move_text", "unit_label", "describe", "frame", "board_data", "versus_text", "viewer_data",
           "page_template", "with_board_script", "frame_change", "apply_change", "full_frames", "script_json", "html_text", "fill_page", "replay_html", "write_html", "folder_index_html", "frames_rgb"]
