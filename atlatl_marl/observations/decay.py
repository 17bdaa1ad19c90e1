"""The decay profiles ``w(d)`` that weight the far hexes folded into the local window."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# --- The decay profile ----------------------------------------------------------------------

@dataclass(frozen=True)
class DecayProfile:
    """A piecewise-linear weight ``w(d)`` of Euclidean distance ``d`` (in hex widths).

    ``breakpoints`` ``b_0 < ... < b_{n-1}`` cut the distances into ``n + 1`` pieces; piece
    ``i`` runs linearly from ``pieces[i][0]`` at its start to ``pieces[i][1]`` at its end. The
    first piece (``d < b_0``) and the last (``d >= b_{n-1}``) are unbounded and so constant. A
    breakpoint belongs to the piece that starts there, which is how the paper's formula treats
    its one jump (``d >= 100``). ``floor``, when set, is a lower bound on every weight.
    """

    name: str
    breakpoints: tuple[float, ...]
    pieces: tuple[tuple[float, float], ...]
    floor: float | None = None

    def __post_init__(self):
        # plain tuples of floats, so that a profile can key the frame cache
        object.__setattr__(self, "breakpoints", tuple(float(x) for x in self.breakpoints))
        object.__setattr__(self, "pieces", tuple((float(a), float(z)) for a, z in self.pieces))
        b = self.breakpoints
        if len(self.pieces) != len(b) + 1:
            raise ValueError(f"{self.name}: {len(b)} breakpoints need {len(b) + 1} pieces, got {len(self.pieces)}")
        if any(hi <= lo for lo, hi in zip(b, b[1:])):
            raise ValueError(f"{self.name}: breakpoints must increase strictly, got {b}")
        for end in (self.pieces[0], self.pieces[-1]):
            if end[0] != end[1]:
                raise ValueError(f"{self.name}: the first and last pieces are unbounded and must be constant")

    def __call__(self, d):
        """``w(d)`` for a number or an array of distances (float64)."""
        d = np.asarray(d, dtype=np.float64)
        b = np.asarray(self.breakpoints, dtype=np.float64)
        start = np.array([p[0] for p in self.pieces])
        end = np.array([p[1] for p in self.pieces])
        piece = np.searchsorted(b, d, side="right")
        # Bounds of each piece; the unbounded ends get a dummy span (their slope is zero).
        lo = np.concatenate([[0.0], b])[piece]
        hi = np.concatenate([b, [b[-1] + 1.0 if b.size else 1.0]])[piece]
        inner = (piece > 0) & (piece < len(b))
        t = np.where(inner, (d - lo) / np.where(inner, hi - lo, 1.0), 0.0)
        w = start[piece] + (end[piece] - start[piece]) * t
        if self.floor is not None:
            w = np.maximum(w, self.floor)
        return float(w) if w.ndim == 0 else w


#: The paper's w(d) as printed: 1 up to 3; down to 0.1 at 7; then ``0.1 - 0.9 (d - 7) / 93``,
#: which crosses zero at d = 17.3 and would reach -0.8 at 100; 0.01 from 100 on. The floor of
#: 0.01 keeps far hexes from subtracting.
PAPER_DECAY = DecayProfile(
    name="paper",
    breakpoints=(3.0, 7.0, 100.0),
    pieces=((1.0, 1.0), (1.0, 0.1), (0.1, 0.1 - 0.9), (0.01, 0.01)),
    floor=0.01,
)
#: The other reading of the third piece, ``0.1 - 0.09 (d - 7) / 93``: continuous, 0.01 at 100.
CONTINUOUS_DECAY = DecayProfile(
    name="continuous",
    breakpoints=(3.0, 7.0, 100.0),
    pieces=((1.0, 1.0), (1.0, 0.1), (0.1, 0.01), (0.01, 0.01)),
)
DECAY_PROFILES = {p.name: p for p in (PAPER_DECAY, CONTINUOUS_DECAY)}
