"""The paper's interface: each unit is put to the decider once per phase, in unit order.

The env asks a faction about its unit on move again after every action (see
:mod:`atlatl_marl.engine.rules`); a decider that plays the paper's interface skips, without
asking, any unit it has already decided this phase. Its memory is two numbers,
``[phase, last unit decided]``: a unit at or before the last one decided in the same phase
has had its turn. This module is the one home of that bookkeeping, for the random-uniform
policy, trained models, the single-agent env and the lockstep vector env alike.
"""

from __future__ import annotations

import numpy as np

from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.rules import CLOCK_ON_MOVE, CLOCK_PHASES

#: Both entries of a memory before any decision: no phase, no unit.
NO_TURN = -1
MEMORY_PHASE, MEMORY_LAST_DECIDED = 0, 1


@kernel(allocates=False)
def had_turn(dynamic, memory):
    """Whether the unit on move was already decided in this phase."""
    clock = dynamic.clock
    return memory[MEMORY_PHASE] == clock[CLOCK_PHASES] and clock[CLOCK_ON_MOVE] <= memory[MEMORY_LAST_DECIDED]


@kernel(allocates=False)
def mark_turn(dynamic, memory):
    """Record that the unit on move is being decided now."""
    clock = dynamic.clock
    memory[MEMORY_PHASE] = clock[CLOCK_PHASES]
    memory[MEMORY_LAST_DECIDED] = clock[CLOCK_ON_MOVE]


@kernel(allocates=False)
def take_turn(dynamic, memory):
    """True, and the turn is used, when the unit on move has not been decided this phase."""
    if had_turn(dynamic, memory):
        return False
    mark_turn(dynamic, memory)
    return True


def new_turn_memory() -> np.ndarray:
    """A memory for the start of a game."""
    return np.full(2, NO_TURN, dtype=np.int64)


class TurnMemory:
    """Python face of the kernels, for one decider in one game."""

    def __init__(self):
        self.memory = new_turn_memory()

    def had_turn(self, state) -> bool:
        return bool(state.run(had_turn, state.dynamic, self.memory))

    def mark(self, state) -> None:
        state.run(mark_turn, state.dynamic, self.memory)

    def take_turn(self, state) -> bool:
        return bool(state.run(take_turn, state.dynamic, self.memory))
