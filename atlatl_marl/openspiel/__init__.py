"""Atlatl in OpenSpiel, and OpenSpiel in Atlatl (the ``openspiel`` extra:
``pip install -e ".[openspiel]"``).

Importing this package registers the game ``python_atlatl`` with OpenSpiel
(:mod:`.game`); :mod:`.bots` makes this project's policies OpenSpiel bots and OpenSpiel's bots
policies here (``openspiel:mcts,...``); :mod:`.ratings` gives OpenSpiel's Elo and alpha-rank of a
league's win matrix. ``docs/openspiel.md`` says what is what.

Without OpenSpiel installed the package still imports, so that a policy spec ``openspiel:...``
can be refused in one line, and every name here raises ImportError saying how to install it.
"""

from __future__ import annotations

INSTALL_HINT = "OpenSpiel is not installed: pip install -e \".[openspiel]\" (or pip install open_spiel)"

try:
    import pyspiel  # noqa: F401
except ImportError:
    pyspiel = None

if pyspiel is None:
    def make_openspiel_policy(argument: str, seed=None):
        """The ``openspiel:...`` specs need the extra: refused in one line."""
        raise ValueError(f"openspiel:{argument}: {INSTALL_HINT}")

    def __getattr__(name: str):
        raise ImportError(f"atlatl_marl.openspiel.{name}: {INSTALL_HINT}")
else:
    from atlatl_marl.openspiel.game import (GAME_TYPE, SHORT_NAME, AtlatlGame, AtlatlObserver, AtlatlState,
                                            max_decisions, state_text)
    from atlatl_marl.openspiel.bots import (BOT_NAMES, AtlatlBot, OpenSpielPolicy, make_openspiel_policy,
                                            openspiel_bot, play_bots, policy_bots)

__all__ = ["INSTALL_HINT", "GAME_TYPE", "SHORT_NAME", "AtlatlGame", "AtlatlObserver", "AtlatlState",
           "max_decisions", "state_text", "BOT_NAMES", "AtlatlBot", "OpenSpielPolicy", "make_openspiel_policy",
           "openspiel_bot", "play_bots", "policy_bots"]
