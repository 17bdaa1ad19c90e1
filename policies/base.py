"""The policy protocol: a policy is asked for the decision of the faction on move.

A policy sees the rules' :class:`~atlatl_marl.engine.game.GameState` (from the env:
``env.unwrapped.game_state``) and returns an action index for the state's unit on move. Policies
that need an observation build it themselves from the state, so any two policies can meet.
Each policy owns its random generator, reseeded by :meth:`Policy.reset`.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from atlatl_marl.engine.game import GameState

from .kinds import BUILTIN_KINDS


@runtime_checkable
class Policy(Protocol):
    name: str

    def reset(self, seed: int | np.random.SeedSequence | None = None) -> None:
        """Start a new game; ``seed`` drives every random draw the policy makes."""

    def act(self, state: GameState) -> int:
        """The action for ``state.unit_on_move`` (``state`` is not modified)."""


class SeededPolicy:
    """Base for policies with their own ``numpy`` generator."""

    name = "policy"

    def __init__(self, seed: int | np.random.SeedSequence | None = None):
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | np.random.SeedSequence | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def act(self, state: GameState) -> int:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def fast_kind(self) -> int | None:
        """The compiled loops' number for this policy (``policies.kinds``, by its name), None
        when no kernel plays it."""
        return BUILTIN_KINDS.get(self.name)

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"
