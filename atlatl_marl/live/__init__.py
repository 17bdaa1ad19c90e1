"""Playing in the browser (``atlatl play``): a person against any policy, two people at one
screen, or two policies watched move by move.

:mod:`.session` holds the game and checks every decision by the rules; :mod:`.server` serves
the page (``live.html``, which draws the board with the replay viewer's ``board.js``) and its
JSON API on 127.0.0.1, behind a session token.
"""

from atlatl_marl.live.session import HUMAN, LiveError, LiveGame

__all__ = ["HUMAN", "LiveError", "LiveGame"]
