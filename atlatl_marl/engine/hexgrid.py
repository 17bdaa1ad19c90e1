"""Hex geometry of an Atlatl map: offsets, neighbour tables, centres and distance.

The map is ``width`` columns by ``height`` rows of flat-topped hexes; odd columns sit half a
hex lower than even ones. A hex is addressed by ``(col, row)`` and stored at the flat index
``row * width + col``, so any per-hex array reshapes to ``(height, width)`` for observations.

Directions, as Atlatl numbers them (flat-topped hexes)::

              0 (N)
        5 (NW)     1 (NE)
              hex
        4 (SW)     2 (SE)
              3 (S)

Tables hold ``-1`` for a neighbour that is off the map.
"""

from __future__ import annotations

import math
import re

import numpy as np

#: Neighbour offsets ``(dcol, drow)`` in direction order 0..5, indexed by column parity.
NEIGHBOUR_OFFSETS: tuple[tuple[tuple[int, int], ...], tuple[tuple[int, int], ...]] = (
    ((0, -1), (1, -1), (1, 0), (0, 1), (-1, 0), (-1, -1)),  # even column
    ((0, -1), (1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0)),  # odd column
)

#: The twelve hexes two steps away, in Atlatl's order (actions 7..18), indexed by column parity.
RING2_OFFSETS: tuple[tuple[tuple[int, int], ...], tuple[tuple[int, int], ...]] = (
    ((0, -2), (1, -2), (2, -1), (2, 0), (2, 1), (1, 1),
     (0, 2), (-1, 1), (-2, 1), (-2, 0), (-2, -1), (-1, -2)),  # even column
    ((0, -2), (1, -1), (2, -1), (2, 0), (2, 1), (1, 2),
     (0, 2), (-1, 2), (-2, 1), (-2, 0), (-2, -1), (-1, -1)),  # odd column
)

SQRT3 = math.sqrt(3.0)

#: Largest map side: the paper plays L up to 12 and Atlatl's scenarios are smaller; at 32 the
#: grid's all-pairs distance table (8 bytes per pair of hexes) stays at 8 MiB, where a side of
#: 256 would ask for 32 GiB.
MAX_MAP_SIDE = 32

#: Atlatl's name of a hex, ``hex-COL-ROW`` (ASCII digits, at most four each).
_HEX_NAME = re.compile(r"hex-([0-9]{1,4})-([0-9]{1,4})")


def hex_name(col: int, row: int) -> str:
    """Atlatl's name of the hex at ``(col, row)``: ``"hex-COL-ROW"``."""
    return f"hex-{col}-{row}"


def parse_hex_name(value) -> tuple[int, int]:
    """``(col, row)`` of an Atlatl hex name; ValueError with one line for anything else."""
    match = _HEX_NAME.fullmatch(value) if isinstance(value, str) else None
    if match is None:
        shown = repr(value) if len(repr(value)) <= 40 else repr(value)[:37] + "..."
        raise ValueError(f"malformed hex name {shown} (expected 'hex-COL-ROW')")
    return int(match.group(1)), int(match.group(2))


def hex_centre(col: int, row: int) -> tuple[int, int]:
    """Atlatl's drawing coordinates of a hex centre (integers; see :func:`hex_distance`)."""
    return 2 + 3 * col, 2 + 2 * row + (col % 2)


def hex_distance(xa: float, ya: float, xb: float, yb: float) -> float:
    """Euclidean distance in hex widths between two hex centres.

    Evaluated in IEEE doubles in exactly Atlatl's order: Pass-Agg's ties are decided by the
    last bit of this value (a diagonal neighbour comes out as 0.9999999999999999), so neither
    ``math.hypot`` nor a pre-folded ``sqrt(3) / 6`` may be used.
    """
    dx = (xb - xa) / 6 * SQRT3
    dy = (yb - ya) / 2
    return math.sqrt(dx * dx + dy * dy)


class HexGrid:
    """Static geometry of a ``width`` x ``height`` map, as flat arrays."""

    def __init__(self, width: int, height: int):
        if width < 1 or height < 1:
            raise ValueError(f"a map needs at least one column and one row, got {width} x {height}")
        if width > MAX_MAP_SIDE or height > MAX_MAP_SIDE:
            raise ValueError(f"a map is at most {MAX_MAP_SIDE} x {MAX_MAP_SIDE} hexes, got {width} x {height}")
        self.width = int(width)
        self.height = int(height)
        self.size = self.width * self.height
        index = np.arange(self.size)
        self.col = (index % self.width).astype(np.int32)
        self.row = (index // self.width).astype(np.int32)
        centre_x = 2 + 3 * self.col
        centre_y = 2 + 2 * self.row + (self.col % 2)
        self.centre_x = centre_x.astype(np.float64)
        self.centre_y = centre_y.astype(np.float64)
        self.neighbours = self._offset_table(NEIGHBOUR_OFFSETS)
        self.ring2 = self._offset_table(RING2_OFFSETS)
        # Hexes up to two steps away in action order: index k is action k + 1.
        self.action_hexes = np.concatenate([self.neighbours, self.ring2], axis=1)
        self._distance: np.ndarray | None = None

    def index(self, col: int, row: int) -> int:
        """Flat index of ``(col, row)``, or -1 when it is off the map."""
        if 0 <= col < self.width and 0 <= row < self.height:
            return row * self.width + col
        return -1

    def coords(self, hex_index: int) -> tuple[int, int]:
        return int(self.col[hex_index]), int(self.row[hex_index])

    def name(self, hex_index: int) -> str:
        """Atlatl's name of the hex at flat index ``hex_index``."""
        return hex_name(*self.coords(hex_index))

    def _offset_table(self, offsets) -> np.ndarray:
        table = np.full((self.size, len(offsets[0])), -1, dtype=np.int32)
        for h in range(self.size):
            col, row = int(self.col[h]), int(self.row[h])
            for k, (dc, dr) in enumerate(offsets[col % 2]):
                table[h, k] = self.index(col + dc, row + dr)
        return table

    @property
    def distance(self) -> np.ndarray:
        """``distance[a, b]``: :func:`hex_distance` between every pair of hexes (built once).

        numpy's elementwise float64 arithmetic is IEEE-exact, so every entry has the same bits
        as the scalar formula (a test checks this).
        """
        if self._distance is None:
            dx = (self.centre_x[None, :] - self.centre_x[:, None]) / 6 * SQRT3
            dy = (self.centre_y[None, :] - self.centre_y[:, None]) / 2
            self._distance = np.sqrt(dx * dx + dy * dy)
        return self._distance
