"""Drawings of a game state: a text board (``ansi``) and a picture (``rgb_array``).

Both show terrain, cities and their owners, units (faction, type, strength) and the unit on
move, with the phase and the score.
"""

from __future__ import annotations

import math

import numpy as np

from . import rules
from .rules import GameState

TERRAIN_LETTER = {"clear": ".", "water": "~", "rough": "^", "marsh": ",", "urban": "#", "unused": " "}
TYPE_LETTER = {"infantry": "i", "mechinf": "m", "armor": "a", "artillery": "r"}
TERRAIN_RGB = {
    "clear": (214, 230, 178), "water": (96, 150, 214), "rough": (176, 140, 96),
    "marsh": (150, 190, 160), "urban": (160, 160, 160), "unused": (40, 40, 40),
}
FACTION_RGB = ((40, 90, 220), (210, 40, 40))
OWNER_RGB = {rules.BLUE: (40, 90, 220), rules.RED: (210, 40, 40), rules.NEUTRAL: (250, 250, 250)}


def status_line(state: GameState) -> str:
    game = state.game
    on_move = "game over" if state.is_terminal() else f"{rules.FACTIONS[state.faction_on_move]} on move"
    return (f"phase {state.phases_complete + (0 if state.is_terminal() else 1)}/{game.max_phases}  "
            f"score {state.score:+.3f}  {on_move}")


def ansi(state: GameState) -> str:
    """A text board: one cell per hex, odd columns printed half a line lower.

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
    return status_line(state) + "\n" + "\n".join(lines) + "\n"


def hex_layout(width: int, height: int, radius: float, margin: float, top: float = 0.0):
    """Pixel centres of flat-topped hexes, and the picture size."""
    dx = 1.5 * radius
    dy = math.sqrt(3) * radius

    def centre(col, row):
        return margin + radius + col * dx, top + margin + dy / 2 + row * dy + (dy / 2 if col % 2 else 0)

    size = (int(2 * margin + 2 * radius + (width - 1) * dx + 1),
            int(top + 2 * margin + dy * (height + 0.5) + 1))
    return centre, size


def rgb_array(state: GameState, radius: float = 28.0) -> np.ndarray:
    """A picture of the board as an ``(H, W, 3)`` uint8 array (drawn with Pillow)."""
    from PIL import Image, ImageDraw

    game = state.game
    centre, size = hex_layout(game.width, game.height, radius, margin=6, top=20)
    image = Image.new("RGB", size, (255, 255, 255))
    draw = ImageDraw.Draw(image)
    corners = [(radius * math.cos(math.radians(60 * k)), radius * math.sin(math.radians(60 * k))) for k in range(6)]
    for h in range(game.grid.size):
        col, row = game.grid.coords(h)
        cx, cy = centre(col, row)
        terrain = rules.TERRAINS[game.terrain[h]]
        draw.polygon([(cx + x, cy + y) for x, y in corners], fill=TERRAIN_RGB[terrain], outline=(90, 90, 90))
        if terrain == "urban":
            r = radius * 0.35
            draw.rectangle([cx - r, cy - r, cx + r, cy + r], fill=OWNER_RGB[int(state.city_owner[h])],
                           outline=(0, 0, 0))
    for u in range(game.num_units):
        if not state.unit_alive[u]:
            continue
        col, row = game.grid.coords(int(state.unit_hex[u]))
        cx, cy = centre(col, row)
        w, hgt = radius * 0.75, radius * 0.5
        outline = (255, 215, 0) if u == state.unit_on_move else (0, 0, 0)
        draw.rectangle([cx - w, cy - hgt, cx + w, cy + hgt], fill=FACTION_RGB[game.unit_faction[u]],
                       outline=outline, width=3 if u == state.unit_on_move else 1)
        label = f"{TYPE_LETTER[rules.UNIT_TYPES[game.unit_type[u]]]}{state.unit_strength[u]:.0f}"
        draw.text((cx - w + 3, cy - hgt + 2), label, fill=(255, 255, 255))
    draw.text((6, 4), status_line(state), fill=(0, 0, 0))
    return np.asarray(image, dtype=np.uint8)
