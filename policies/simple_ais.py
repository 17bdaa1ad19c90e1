"""Atlatl's two simplest AIs, ``passive`` and ``shootback``, as Atlatl runs them.

``passive`` passes every phase. ``shootback`` goes through its faction's units in unit order and
the first effective unit that has not acted this phase and has an enemy in range fires at one of
them, chosen uniformly at random; when no unit can fire it passes. Neither ever moves.

Through the env's skip semantics both are per-unit rules: ``passive`` skips every unit (the
phase ends once all are skipped); ``shootback`` fires with the unit on move when it has a fire
target and skips it otherwise. Skipping a unit without targets changes nothing that could give
it one later in the phase (the enemy does not move during it, and a shot only removes units),
so the skips reproduce Atlatl's scan over the units exactly.
"""

from __future__ import annotations

from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.game import GameState
from atlatl_marl.engine.rules import CLOCK_ON_MOVE, SKIP, action_towards, draw_integer, fire_targets

from .base import SeededPolicy


@kernel(allocates=False)
def shootback_decision(static, dynamic, rng, scratch):
    """Shootback's action: fire at an enemy in range (``rng`` picks among several), else skip."""
    unit_hex = dynamic.unit_hex
    u = dynamic.clock[CLOCK_ON_MOVE]
    n = fire_targets(u, static.unit_type, static.unit_faction, unit_hex, static.action_hexes, dynamic.occupant,
                     static.distance, scratch[0])
    if n == 0:
        return SKIP
    pick = draw_integer(rng, 0, n) if n > 1 else 0
    return action_towards(unit_hex[u], unit_hex[scratch[0, pick]], static.action_hexes, static.num_actions)


class Passive(SeededPolicy):
    name = "passive"

    def act(self, state: GameState) -> int:
        return SKIP


class Shootback(SeededPolicy):
    name = "shootback"

    def act(self, state: GameState) -> int:
        return int(state.run(shootback_decision, state.game.static, state.dynamic, self.rng, state._scratch))


__all__ = ["Passive", "Shootback", "shootback_decision"]
