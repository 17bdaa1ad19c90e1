"""OpenSpiel's ratings of a league's games: its Elo (Hunter's MM for Bradley-Terry, over a win
matrix and a draw matrix) and alpha-rank (the stationary distribution of its evolutionary
dynamics over the meta-game of win shares).

The outcome of a game is the sign of blue's final score: above 0 a win for blue, 0 a draw,
below 0 a win for red, whatever the margin (the league's own ratings count them so too).
"""

from __future__ import annotations

import numpy as np

from open_spiel.python.algorithms.elo import compute_ratings_from_matrices
from open_spiel.python.egt import alpharank

#: alpha-rank's population size and selection intensity: OpenSpiel's defaults.
ALPHARANK_M = 50
ALPHARANK_ALPHA = 100.0


def outcome_matrices(n: int, outcomes: dict) -> tuple[np.ndarray, np.ndarray]:
    """``(wins, draws)`` between ``n`` policies from ``outcomes[(blue, red)] = (blue wins, draws,
    red wins)`` (indices; both sides of a pairing added together): ``wins[i, j]`` the games ``i``
    won against ``j``, ``draws`` symmetric, as OpenSpiel's Elo takes them."""
    wins = np.zeros((n, n), dtype=np.int64)
    draws = np.zeros((n, n), dtype=np.int64)
    for (i, j), (blue_wins, drawn, red_wins) in outcomes.items():
        if i == j:
            continue
        wins[i, j] += blue_wins
        wins[j, i] += red_wins
        draws[i, j] += drawn
        draws[j, i] += drawn
    return wins, draws


def openspiel_elo(wins: np.ndarray, draws: np.ndarray) -> np.ndarray:
    """OpenSpiel's Elo ratings (its default smoothing of 0.01 game a pair), shifted to mean 0
    like the league's own ratings (OpenSpiel puts the lowest at 0)."""
    rating = compute_ratings_from_matrices(wins, draws)
    return rating - rating.mean()


def alpharank_masses(wins: np.ndarray, draws: np.ndarray) -> np.ndarray:
    """alpha-rank's mass of each policy, on the symmetric meta-game whose payoff is the share of
    games won (draws half) against each other policy; 0.5 against itself and where two never met."""
    games = wins + wins.T + draws
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.where(games > 0, (wins + draws / 2) / np.maximum(games, 1), 0.5)
    np.fill_diagonal(share, 0.5)
    with np.errstate(over="ignore"):  # its fixation probabilities overflow to their limits at this alpha
        _, _, pi, _, _ = alpharank.compute([share], m=ALPHARANK_M, alpha=ALPHARANK_ALPHA)
    masses = np.clip(np.asarray(pi, dtype=np.float64), 0.0, None)  # an eigen-solve's -1e-16 is a 0
    return masses / masses.sum()


def openspiel_ratings(n: int, outcomes: dict) -> dict:
    """``{"elo": [...], "alpharank": [...]}`` for ``n`` policies (see :func:`outcome_matrices`)."""
    wins, draws = outcome_matrices(n, outcomes)
    return {"elo": [float(x) for x in openspiel_elo(wins, draws)],
            "alpharank": [float(x) for x in alpharank_masses(wins, draws)]}


__all__ = ["ALPHARANK_ALPHA", "ALPHARANK_M", "alpharank_masses", "openspiel_elo", "openspiel_ratings",
           "outcome_matrices"]
