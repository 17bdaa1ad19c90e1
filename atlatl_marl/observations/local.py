"""The paper's localized observation: the 7 x 7 window around one unit, the board to scale in
its inner 5 x 5 and the rest folded into the 24 perimeter cells (``docs/observations.md``)."""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from atlatl_marl.engine import rules
from atlatl_marl.engine.compile import COMPILED, kernel
from atlatl_marl.engine.game import Game, GameState
from atlatl_marl.engine.hexgrid import NEIGHBOUR_OFFSETS, RING2_OFFSETS, SQRT3
from atlatl_marl.observations.decay import DECAY_PROFILES, PAPER_DECAY, DecayProfile
from atlatl_marl.observations.planes import CONSTANT_CHANNELS, NUM_CHANNELS, hex_planes

# --- The local frame ------------------------------------------------------------------------
#
# Cells of the 7 x 7 window are hexes of a small board of their own, with the board tensors'
# convention: tensor column 0 is an even column and odd columns sit half a hex lower. The
# centre cell (3, 3) is therefore in an odd column. A board hex maps into the window through
# doubled rows, y2 = 2 * row + col % 2, which do not depend on column parity: the hex at
# (dcol, dy2) from the centre goes to the window cell at the same (dcol, dy2) from (3, 3).

LOCAL_SIZE = 7
LOCAL_SHAPE = (NUM_CHANNELS, LOCAL_SIZE, LOCAL_SIZE)
LOCAL_CENTRE = (3, 3)  # (row, col)
INNER_LO, INNER_HI = 1, LOCAL_SIZE - 2  # rows and columns 1..5 are the inner 5 x 5
NUM_SECTORS = 24
SECTOR_DEGREES = 360.0 / NUM_SECTORS
_CENTRE_PARITY = LOCAL_CENTRE[1] % 2


def _perimeter_cells() -> tuple[tuple[int, int], ...]:
    """The 24 border cells clockwise, starting with the one straight north of the centre."""
    top, last = 0, LOCAL_SIZE - 1
    mid = LOCAL_CENTRE[1]
    ring = [(top, c) for c in range(mid, last + 1)]
    ring += [(r, last) for r in range(1, last + 1)]
    ring += [(last, c) for c in range(last - 1, -1, -1)]
    ring += [(r, 0) for r in range(last - 1, -1, -1)]
    ring += [(top, c) for c in range(1, mid)]
    return tuple(ring)


#: Perimeter cell ``k`` (row, col) holds sector ``k``; ``k`` walks the border clockwise from north.
PERIMETER_CELLS = _perimeter_cells()
#: The window cell (row, col) of the centre's neighbour in each direction 0..5 (N, NE, SE, S,
#: SW, NW): read ``obs[CH_LEGAL][LOCAL_NEIGHBOUR_CELLS[d]]`` against ``action_mask[d + 1]``.
LOCAL_NEIGHBOUR_CELLS = tuple((LOCAL_CENTRE[0] + dr, LOCAL_CENTRE[1] + dc)
                              for dc, dr in NEIGHBOUR_OFFSETS[_CENTRE_PARITY])
#: The window cell of the hex that action ``k + 1`` points at, k = 0..17 (ring 1, then ring 2).
LOCAL_ACTION_CELLS = LOCAL_NEIGHBOUR_CELLS + tuple(
    (LOCAL_CENTRE[0] + dr, LOCAL_CENTRE[1] + dc) for dc, dr in RING2_OFFSETS[_CENTRE_PARITY])

_PERIMETER_FLAT = np.array([r * LOCAL_SIZE + c for r, c in PERIMETER_CELLS], dtype=np.intp)

#: How the hexes outside the inner 5 x 5 are shared among the perimeter cells.
#: ``"equal"``: the paper's 24 equal sectors of 15 degrees, sector k centred on bearing 15 k
#: (clockwise from north) and folded into perimeter cell k. ``"nearest"``: each hex goes to the
#: perimeter cell whose own bearing from the centre (in true hex geometry) is nearest its bearing,
#: so unequal sectors, but a cell always points at what it sums.
SECTOR_RULES = ("equal", "nearest")
CONSTANT_CHANNEL_RULES = ("paper", "constant")


def bearing_degrees(dx, dy):
    """Compass bearing (clockwise from north, 0..360) of an offset ``(dx, dy)`` in hex widths,
    ``y`` growing southwards as board rows do."""
    return np.mod(np.degrees(np.arctan2(dx, -np.asarray(dy, dtype=np.float64))), 360.0)


def _cell_bearings() -> np.ndarray:
    """Bearings of the perimeter cells from the centre cell, with the cells taken as hexes."""
    rows = np.array([r for r, _ in PERIMETER_CELLS], dtype=np.float64)
    cols = np.array([c for _, c in PERIMETER_CELLS], dtype=np.float64)
    cr, cc = LOCAL_CENTRE
    dx = (3 * (cols - cc)) / 6 * SQRT3
    dy = (2 * (rows - cr) + (cols % 2) - (cc % 2)) / 2
    return bearing_degrees(dx, dy)


#: The true bearing of each perimeter cell; with ``sectors="equal"`` sector k is centred on 15 k.
PERIMETER_BEARINGS = _cell_bearings()


def sector_of(bearing, sectors: str = "equal"):
    """The perimeter index 0..23 for a bearing (degrees) under a :data:`SECTOR_RULES` rule."""
    bearing = np.asarray(bearing, dtype=np.float64)
    if sectors == "equal":
        k = np.floor((bearing + SECTOR_DEGREES / 2) / SECTOR_DEGREES).astype(np.intp) % NUM_SECTORS
    elif sectors == "nearest":
        gap = np.abs(np.mod(bearing[..., None] - PERIMETER_BEARINGS + 180.0, 360.0) - 180.0)
        k = np.argmin(gap, axis=-1)
    else:
        raise ValueError(f"sectors must be one of {SECTOR_RULES}, got {sectors!r}")
    return int(k) if np.ndim(k) == 0 else k


@dataclass(frozen=True)
class LocalFrame:
    """Where every hex of a ``width`` x ``height`` board goes in the window around ``centre``.

    ``cell`` is the flat window cell (``row * 7 + col``) for hexes of the inner 5 x 5 and -1
    for the rest; ``sector`` the perimeter index 0..23 for the rest and -1 for inner hexes;
    ``distance`` the rules' Euclidean distance from the centre; ``weight`` the decay weight of
    each outer hex (1 for inner ones). ``target`` (the flat cell every hex adds into, inner or
    perimeter) and ``weight32`` are what :func:`fold_window` reads.
    """

    centre: int
    cell: np.ndarray
    sector: np.ndarray
    distance: np.ndarray
    weight: np.ndarray
    target: np.ndarray
    weight32: np.ndarray

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.cell, self.sector, self.distance, self.weight, self.target,
                                      self.weight32))


def build_frame(width: int, height: int, centre: int, profile: DecayProfile = PAPER_DECAY,
                sectors: str = "equal") -> LocalFrame:
    """The :class:`LocalFrame` of one centre hex (uncached; see :func:`local_frame`)."""
    size = width * height
    if not 0 <= centre < size:
        raise ValueError(f"centre hex {centre} is off a {width} x {height} board")
    index = np.arange(size)
    col, row = index % width, index // width
    c_col, c_row = centre % width, centre // width
    # doubled rows: the same offset means the same neighbour whatever the column parity
    dcol = col - c_col
    dy2 = (2 * row + col % 2) - (2 * c_row + c_col % 2)
    w_col = LOCAL_CENTRE[1] + dcol
    w_y2 = 2 * LOCAL_CENTRE[0] + _CENTRE_PARITY + dy2
    w_row = (w_y2 - w_col % 2) // 2  # exact: w_y2 and w_col have the same parity
    inner = (w_row >= INNER_LO) & (w_row <= INNER_HI) & (w_col >= INNER_LO) & (w_col <= INNER_HI)
    cell = np.where(inner, w_row * LOCAL_SIZE + w_col, -1)
    # true geometry, in the rules' units and order (see hexgrid.hex_distance)
    x = (2 + 3 * col).astype(np.float64)
    y = (2 + 2 * row + col % 2).astype(np.float64)
    dx = (x - x[centre]) / 6 * SQRT3
    dy = (y - y[centre]) / 2
    distance = np.sqrt(dx * dx + dy * dy)
    sector = np.where(inner, -1, sector_of(bearing_degrees(dx, dy), sectors))
    weight = np.where(inner, 1.0, profile(distance))
    target = np.where(inner, cell, _PERIMETER_FLAT[np.maximum(sector, 0)]).astype(np.intp)
    frame = LocalFrame(int(centre), cell, sector, distance, weight, target, weight.astype(np.float32))
    for a in (frame.cell, frame.sector, frame.distance, frame.weight, frame.target, frame.weight32):
        a.setflags(write=False)
    return frame


class _FrameCache:
    """Least-recently-used frames, bounded by the bytes they hold."""

    def __init__(self, max_bytes: int = 256 * 2**20):
        self.max_bytes = max_bytes
        self._frames: OrderedDict = OrderedDict()
        self._bytes = 0

    def get(self, key) -> LocalFrame:
        frame = self._frames.get(key)
        if frame is not None:
            self._frames.move_to_end(key)
            return frame
        frame = build_frame(*key)
        self._frames[key] = frame
        self._bytes += frame.nbytes
        while self._bytes > self.max_bytes and len(self._frames) > 1:
            _, old = self._frames.popitem(last=False)
            self._bytes -= old.nbytes
        return frame

    def clear(self) -> None:
        self._frames.clear()
        self._bytes = 0


_FRAMES = _FrameCache()


def local_frame(width: int, height: int, centre: int, profile: DecayProfile = PAPER_DECAY,
                sectors: str = "equal") -> LocalFrame:
    """The cached :class:`LocalFrame`: built once per board size, centre, profile and rule."""
    return _FRAMES.get((width, height, centre, profile, sectors))


@kernel
def fold_window(planes, target, weight, out, keep_constant):
    """Add ``planes[c, h] * weight[h]`` into ``out[c, target[h]]``, then clip every cell at 1.0
    (or, with ``keep_constant``, set the phase and score channels to their board value)."""
    channels, num_hexes = planes.shape
    for c in range(channels):
        for h in range(num_hexes):
            out[c, target[h]] += planes[c, h] * weight[h]
        for k in range(out.shape[1]):
            if out[c, k] > 1.0:
                out[c, k] = 1.0
    if keep_constant:
        for c in CONSTANT_CHANNELS:
            for k in range(out.shape[1]):
                out[c, k] = planes[c, 0]


def _fold_numpy(planes, target, weight, out, keep_constant):
    """:func:`fold_window` in whole-array numpy, for when numba is not installed."""
    channels = planes.shape[0]
    cells = out.shape[1]
    flat = (np.arange(channels)[:, None] * cells + target[None, :]).ravel()
    sums = np.bincount(flat, weights=(planes * weight).ravel(), minlength=channels * cells)
    np.minimum(sums.reshape(channels, cells), 1.0, out=out, casting="same_kind")
    if keep_constant:
        for c in CONSTANT_CHANNELS:
            out[c] = planes[c, 0]


_FOLD = fold_window if COMPILED else _fold_numpy


def localize(planes: np.ndarray, width: int, height: int, centre: int,
             profile: DecayProfile = PAPER_DECAY, constant_channels: str = "paper",
             sectors: str = "equal") -> np.ndarray:
    """Fold per-hex planes ``(C, width * height)`` into the ``(C, 7, 7)`` window around ``centre``.

    Inner 5 x 5: the board to scale (cells off the board are zero). Perimeter cell k: the sum of
    ``value * w(d)`` over the hexes outside the inner window in sector k. Every cell is then
    clipped at 1.0 from above, as the paper does. With ``constant_channels="constant"`` the
    phase and score channels (when ``C`` is 18) instead hold their value on all 49 cells.
    """
    if constant_channels not in CONSTANT_CHANNEL_RULES:
        raise ValueError(f"constant_channels must be one of {CONSTANT_CHANNEL_RULES}, got {constant_channels!r}")
    planes = np.ascontiguousarray(planes, dtype=np.float32)
    if planes.ndim != 2 or planes.shape[1] != width * height:
        raise ValueError(f"planes must be (channels, {width * height}), got {planes.shape}")
    frame = local_frame(int(width), int(height), int(centre), profile, sectors)
    out = np.zeros((planes.shape[0], LOCAL_SIZE * LOCAL_SIZE), dtype=np.float32)
    keep = constant_channels == "constant" and planes.shape[0] == NUM_CHANNELS
    _FOLD(planes, frame.target, frame.weight32, out, keep)
    return out.reshape(planes.shape[0], LOCAL_SIZE, LOCAL_SIZE)


@kernel(allocates=False)
def centre_unit(faction, static, dynamic):
    """The unit a local observation centres on when none is named, or -1 for none.

    The unit on move while the observer is on move; otherwise (the other faction's phase, or
    the game is over) the observer's first effective unit in unit order, the one its next
    phase will usually put first.
    """
    clock = dynamic.clock
    u = clock[rules.CLOCK_ON_MOVE]
    if u >= 0 and clock[rules.CLOCK_FACTION] == faction:
        return u
    for v in range(static.unit_faction.shape[0]):
        if dynamic.unit_alive[v] and static.unit_faction[v] == faction:
            return v
    return -1


@kernel(allocates=False)
def centre_hex(faction, static, dynamic, width, height):
    """The hex of :func:`centre_unit`, or the board's middle hex when there is no such unit."""
    u = centre_unit(faction, static, dynamic)
    if u >= 0:
        return dynamic.unit_hex[u]
    return (height // 2) * width + width // 2


def default_centre_unit(state: GameState, faction: int) -> int:
    """:func:`centre_unit` of a game state."""
    return int(state.run(centre_unit, int(faction), state.game.static, state.dynamic))


def local_observation(state: GameState, faction: int, unit: int | None = None,
                      profile: DecayProfile = PAPER_DECAY, constant_channels: str = "paper",
                      sectors: str = "equal") -> np.ndarray:
    """The paper's localized observation, ``float32`` of shape ``(18, 7, 7)``, around ``unit``.

    ``unit`` defaults to :func:`default_centre_unit`; when the observer has no effective unit
    left the window centres on the middle hex of the board. Any effective unit of either
    faction may be named (an agent-centric view); channels 0-2 still describe the unit on move.
    """
    game = state.game
    if unit is None:
        centre = int(state.run(centre_hex, int(faction), game.static, state.dynamic, game.width, game.height))
    else:
        unit = int(unit)
        if not (0 <= unit < game.num_units and state.unit_alive[unit]):
            raise ValueError(f"unit {unit} is not an effective unit on the map")
        centre = int(state.unit_hex[unit])
    return localize(hex_planes(state, faction), game.width, game.height, centre, profile,
                    constant_channels, sectors)


def local_shape(game: Game) -> tuple[int, int, int]:
    return LOCAL_SHAPE


def local_observer(profile: DecayProfile | str = PAPER_DECAY, constant_channels: str = "paper",
                   sectors: str = "equal"):
    """``(function(state, faction), shape(game))`` for a local observation with other options,
    ready for the env: ``env(size=L, observation=fn, observation_shape=shape)``."""
    if isinstance(profile, str):
        if profile not in DECAY_PROFILES:
            raise ValueError(f"profile must be a DecayProfile or one of {sorted(DECAY_PROFILES)}, got {profile!r}")
        profile = DECAY_PROFILES[profile]
    if constant_channels not in CONSTANT_CHANNEL_RULES:
        raise ValueError(f"constant_channels must be one of {CONSTANT_CHANNEL_RULES}, got {constant_channels!r}")
    if sectors not in SECTOR_RULES:
        raise ValueError(f"sectors must be one of {SECTOR_RULES}, got {sectors!r}")

    def observe(state: GameState, faction: int) -> np.ndarray:
        return local_observation(state, faction, None, profile, constant_channels, sectors)

    observe.__name__ = f"local[{profile.name},{constant_channels},{sectors}]"
    return observe, local_shape
