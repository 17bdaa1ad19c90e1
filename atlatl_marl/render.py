"""Drawings of a game state: a text board (``ansi``) and a picture (``rgb_array``).

Both show terrain, cities and their owners, units (faction, type, strength) and the unit on
move, with the phase and the score.
"""

from __future__ import annotations

import math

import numpy as np

from atlatl_marl.engine import rules
from atlatl_marl.engine.game import Event, GameState

TERRAIN_LETTER = {"clear": ".", "water": "~", "rough": "^", "marsh": ",", "urban": "#", "unused": " "}
TYPE_LETTER = {"infantry": "i", "mechinf": "m", "armor": "a", "artillery": "r"}
TERRAIN_RGB = {
    "clear": (214, 230, 178), "water": (96, 150, 214), "rough": (176, 140, 96),
    "marsh": (150, 190, 160), "urban": (160, 160, 160), "unused": (40, 40, 40),
}
FACTION_RGB = ((40, 90, 220), (210, 40, 40))


def status_line(state: GameState) -> str:
    game = state.game
    on_move = "game over" if state.is_terminal() else f"{rules.FACTIONS[state.faction_on_move]} on move"
    return (f"phase {state.phases_complete + (0 if state.is_terminal() else 1)}/{game.max_phases}  "
            f"score {state.score:+.3f}  {on_move}")


def ansi_key() -> str:
    """The text board's key, two lines under it."""
    types = ", ".join(f"{letter} {name}" for name, letter in TYPE_LETTER.items())
    terrain = "  ".join(f"{TERRAIN_LETTER[name]} {name}" for name in rules.TERRAINS if TERRAIN_LETTER.get(name, " ") != " ")
    return ("key: Bi100 a blue infantry unit of strength 100, Rm50 a red mechinf of 50; a capital, BI100: on move\n"
            f"     unit types: {types}; a city's holder: [b] blue, [r] red, [-] nobody\n"
            f"     terrain: {terrain}\n")


def ansi(state: GameState) -> str:
    """A text board: one cell per hex, odd columns printed half a line lower, and its key.

    A cell is ``B`` or ``R`` plus the unit type letter (upper case for the unit on move) and its
    strength, or the terrain letter; a city shows its owner in brackets.
    """
    game = state.game
    cell_w = 8
    lines = []
    for line in range(2 * game.height + 1):
        chars = []
        for col in range(game.width):
            row, half = divmod(line - (col % 2), 2)
            text = ""
            if 0 <= row < game.height and half == 0:
                h = row * game.width + col
                u = state.occupant[h]
                terrain = rules.TERRAINS[game.terrain[h]]
                if u >= 0:
                    letter = TYPE_LETTER[rules.UNIT_TYPES[game.unit_type[u]]]
                    if u == state.unit_on_move:
                        letter = letter.upper()
                    text = f"{'BR'[game.unit_faction[u]]}{letter}{state.unit_strength[u]:.0f}"
                else:
                    text = TERRAIN_LETTER[terrain] * 3
                if terrain == "urban":
                    owner = state.city_owner[h]
                    text += "[" + ("-" if owner == rules.NEUTRAL else "br"[owner]) + "]"
            chars.append(text.center(cell_w))
        lines.append("".join(chars).rstrip())
    return status_line(state) + "\n" + "\n".join(lines) + "\n" + ansi_key()


def hex_layout(width: int, height: int, radius: float, margin: float, top: float = 0.0):
    """Pixel centres of flat-topped hexes, and the picture size."""
    dx = 1.5 * radius
    dy = math.sqrt(3) * radius

    def centre(col, row):
        return margin + radius + col * dx, top + margin + dy / 2 + row * dy + (dy / 2 if col % 2 else 0)

    size = (int(2 * margin + 2 * radius + (width - 1) * dx + 1),
            int(top + 2 * margin + dy * (height + 0.5) + 1))
    return centre, size


# --- The picture, shared with the browser viewer ------------------------------------------
#
# The replay viewer (:mod:`atlatl_marl.replay`) draws the same picture in SVG: it takes the hex
# centres from :func:`board_layout` and every size and colour from :data:`STYLE`, so a frame of
# ``rgb_array`` and the viewer at the same step match pixel for pixel up to anti-aliasing and
# font rasterisation (a test compares them).

#: Sizes (pixels, or fractions of the hex radius ``r``) and colours of the drawing.
STYLE = {
    "radius": 28.0,            # hex circumradius, pixels
    "margin": 6.0,             # blank border around the board
    "header": 24.0,            # status line band above the board
    "min_width": 340,          # the picture is at least this wide, so the status line always fits
    "status_font": 13,         # status line font size, pixels
    "label_font": 11,          # unit strength font size, pixels
    "font_family": "DejaVu Sans, Verdana, sans-serif",
    "background": (255, 255, 255),
    "text": (20, 20, 20),
    "hex_edge": (90, 90, 90),
    "terrain": [TERRAIN_RGB[t] for t in rules.TERRAINS],
    "faction": [list(c) for c in FACTION_RGB],
    "owner_neutral": (250, 250, 250),
    "city_ring": 0.86,         # city ring: the hex outline scaled by this, drawn in the owner's colour
    "city_ring_width": 3,
    "box_half_w": 0.62,        # unit box half width / r
    "box_half_h": 0.36,        # unit box half height / r
    "box_dy": -0.16,           # unit box centre below the hex centre / r (negative: above)
    "label_dy": 0.52,          # strength label centre below the hex centre / r
    "symbol": (255, 255, 255),  # NATO-style type symbol drawn inside the box
    "symbol_width": 2,
    "ellipse_rx": 0.55,        # armour ellipse, fractions of the box half sizes
    "ellipse_ry": 0.55,
    "dot": 0.12,               # artillery dot radius / r
    "unit_edge": (20, 20, 20),
    "on_move": (255, 200, 0),  # outline of the unit on move
    "on_move_width": 3,
    "fire": (255, 110, 0),     # line from shooter to target of the last decision
    "fire_width": 3,
    "fire_ring": 0.22,         # ring around the target hex centre / r
    "move": (40, 40, 40),      # line from origin to destination of the last move
    "move_width": 2,
    "target_move": (40, 170, 60),   # the live page's marks on a unit's legal moves
    "target_fire": (230, 60, 40),   # ... and on the enemies it can fire at
    "move_dot": 0.08,          # dot on the origin / r
}


def board_layout(width: int, height: int) -> tuple[np.ndarray, tuple[int, int]]:
    """Pixel centres ``(num_hexes, 2)`` of the hexes, in flat index order, and the picture size."""
    centre, size = hex_layout(width, height, STYLE["radius"], STYLE["margin"], STYLE["header"])
    centres = np.array([centre(h % width, h // width) for h in range(width * height)], dtype=np.float64)
    return centres, (max(size[0], int(STYLE["min_width"])), size[1])


def hex_corners(scale: float = 1.0) -> list[tuple[float, float]]:
    """Corner offsets of a flat-topped hex of radius ``STYLE['radius'] * scale``."""
    r = STYLE["radius"] * scale
    return [(r * math.cos(math.radians(60 * k)), r * math.sin(math.radians(60 * k))) for k in range(6)]


def strength_label(strength: float) -> str:
    """Strength as the picture shows it: whole points, rounded down (the same in the viewer)."""
    return str(int(math.floor(strength)))


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.truetype("DejaVuSans.ttf", size)
    except OSError:
        return ImageFont.load_default(size=size)


def rgb_array(state: GameState, event: Event | None = None) -> np.ndarray:
    """A picture of the board as an ``(H, W, 3)`` uint8 array (drawn with Pillow).

    ``event``, the decision that led to ``state``, adds its line: shooter to target for fire,
    origin to destination for a move.
    """
    from PIL import Image, ImageDraw

    game = state.game
    s = STYLE
    r = s["radius"]
    centres, size = board_layout(game.width, game.height)
    image = Image.new("RGB", size, tuple(s["background"]))
    draw = ImageDraw.Draw(image)
    corners = hex_corners()
    ring = hex_corners(s["city_ring"])
    for h in range(game.grid.size):
        cx, cy = centres[h]
        draw.polygon([(cx + x, cy + y) for x, y in corners], fill=tuple(s["terrain"][game.terrain[h]]),
                     outline=tuple(s["hex_edge"]))
    for h in game.city_hexes:
        cx, cy = centres[h]
        owner = int(state.city_owner[h])
        colour = tuple(s["owner_neutral"]) if owner == rules.NEUTRAL else tuple(s["faction"][owner])
        points = [(cx + x, cy + y) for x, y in ring]
        draw.line(points + points[:1], fill=colour, width=s["city_ring_width"], joint="curve")
    label_font = _font(s["label_font"])
    for u in range(game.num_units):
        if state.unit_alive[u]:
            _draw_unit(draw, state, u, centres[int(state.unit_hex[u])], label_font)
    if event is not None and event.kind in ("fire", "move"):
        (x0, y0), (x1, y1) = centres[event.from_hex], centres[event.to_hex]
        if event.kind == "fire":
            draw.line([(x0, y0), (x1, y1)], fill=tuple(s["fire"]), width=s["fire_width"])
            rr = s["fire_ring"] * r
            draw.ellipse([x1 - rr, y1 - rr, x1 + rr, y1 + rr], outline=tuple(s["fire"]), width=s["fire_width"])
        else:
            draw.line([(x0, y0), (x1, y1)], fill=tuple(s["move"]), width=s["move_width"])
            rd = s["move_dot"] * r
            draw.ellipse([x0 - rd, y0 - rd, x0 + rd, y0 + rd], fill=tuple(s["move"]))
    draw.text((s["margin"], s["header"] / 2), status_line(state), fill=tuple(s["text"]),
              font=_font(s["status_font"]), anchor="lm")
    return np.asarray(image, dtype=np.uint8)


def _draw_unit(draw, state: GameState, u: int, centre, font) -> None:
    """Faction-coloured box with the type symbol, outline marking the unit on move, strength below."""
    s = STYLE
    game = state.game
    r = s["radius"]
    cx, cy = centre
    bw, bh = s["box_half_w"] * r, s["box_half_h"] * r
    by = cy + s["box_dy"] * r
    left, top, right, bottom = cx - bw, by - bh, cx + bw, by + bh
    on_move = u == state.unit_on_move
    draw.rectangle([left, top, right, bottom], fill=tuple(s["faction"][game.unit_faction[u]]),
                   outline=tuple(s["on_move"] if on_move else s["unit_edge"]),
                   width=s["on_move_width"] if on_move else 1)
    kind = int(game.unit_type[u])
    white, w = tuple(s["symbol"]), s["symbol_width"]
    if kind in (rules.INFANTRY, rules.MECHINF):
        draw.line([(left, top), (right, bottom)], fill=white, width=w)
        draw.line([(left, bottom), (right, top)], fill=white, width=w)
    if kind in (rules.ARMOR, rules.MECHINF):
        ex, ey = s["ellipse_rx"] * bw, s["ellipse_ry"] * bh
        draw.ellipse([cx - ex, by - ey, cx + ex, by + ey], outline=white, width=w)
    if kind == rules.ARTILLERY:
        rd = s["dot"] * r
        draw.ellipse([cx - rd, by - rd, cx + rd, by + rd], fill=white)
    draw.text((cx, cy + s["label_dy"] * r), strength_label(state.unit_strength[u]), fill=tuple(s["text"]),
              font=font, anchor="mm")


def render_frame(render_mode: str | None, state: GameState, event: Event | None = None):
    """What an env's ``render()`` returns for ``render_mode`` (shared by the AEC env and the
    wrapper); ``"human"`` prints the text board and returns None, as classic text games do."""
    if render_mode is None:
        import gymnasium

        gymnasium.logger.warn("render() called without a render_mode; pass render_mode='human', 'ansi' "
                              "or 'rgb_array'")
        return None
    if render_mode == "human":
        print(ansi(state), flush=True)
        return None
    if render_mode == "ansi":
        return ansi(state)
    return rgb_array(state, event=event)
