"""A single-agent Gymnasium view of Atlatl, for Stable-Baselines3 and other single-agent learners.

The learner plays one faction (blue by default) against any registered policy. Like the AEC env
(:mod:`atlatl_marl.envs.aec`) this is a thin adapter over the rules' :class:`~atlatl_marl.engine.game.GameState`:
between two of the learner's decisions, ``step`` plays the opponent's decisions itself.

Interface
    ``interface="paper"`` (default) is the paper's: in each of its phases every learner unit that
    can act is put to the learner once, in unit order. Units already decided this phase are
    skipped by the wrapper without asking (through the rules' skip semantics, the same way
    :class:`policies.turns.TurnMemory` does it), and after the last unit the phase ends.
    ``interface="free"`` asks the learner every time the rules put one of its units on move
    (skipping every unit ends the phase), which is what faction-level policies see.

Actions
    ``Discrete(7)``: 0 leaves the unit, 1..6 act on the neighbour in direction 0..5 (move there
    or fire at the enemy there); ``Discrete(19)`` adds the ring-2 hexes for scenarios that need
    them. An illegal action does nothing and uses up the unit's turn, as in the paper.
    :meth:`SingleAgentEnv.action_masks` gives the legal actions for maskable algorithms.

Observations
    Any entry of :data:`atlatl_marl.observations.OBSERVATIONS` (``"local"``, the default, or
    ``"global"``), from the learner's side, ``float32``.

Rewards (``reward=``), from the learner's side, per ``step`` (one learner decision plus every
decision played before the learner's next one, the opponent's replies included)
    ``"paper"``: ``max(delta, 0) * own_strength_now / own_strength_at_start``, plus 25 on the
    final step (the paper's formula); ``"atlatl"``: Atlatl's code, which scales the 25 by the
    same ratio; ``"raw"``: the score delta. The delta is the change of the learner's own score
    (red's score is minus blue's) -- never the opponent's, which is the bug PettingZoo's SB3
    tutorial had (PettingZoo issue 1147). The step that the opponent's move ends carries the
    learner's reward for it. A reset returns no reward, so what the opponent scores before the
    learner's first decision (red's case) is part of the learner's starting position.

Episodes end (``terminated``) when the game does; there is no truncation. ``info`` carries
``action_mask`` (for the returned observation), ``score`` (the learner's score so far) and, on
the final step, ``final_score``.
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from atlatl_marl import observations as obs_module
from atlatl_marl.engine.game import Game, GameState
from atlatl_marl.engine.random_stream import STREAM_SIZE
from atlatl_marl.engine.rules import BLUE, FACTIONS, SKIP, new_scratch
from atlatl_marl.engine.scenario import Scenario, generate
from atlatl_marl.envs.common import DEFAULT_OBSERVATION, observation_box, scenario_source
from atlatl_marl.envs.learner import (EXTERNAL_OPPONENT, MAX_RESET_DRAWS, REWARDS, SEED_BOUND, TERMINAL_BONUS,
                                      LearnerRules, learner_action, play_until_learner, step_reward,
                                      transition_reward)
from policies.turns import TurnMemory, new_turn_memory

INTERFACES = ("paper", "free")


def learner_sign(faction: int) -> float:
    """Multiplier that turns Atlatl's score (blue's side) into ``faction``'s."""
    return 1.0 if faction == BLUE else -1.0


def paper_reward(delta: float, strength_now: float, strength_start: float, terminal: bool,
                 kind: str = "paper") -> float:
    """The reward of one transition from the learner's side (see the module docstring); the
    kernel :func:`atlatl_marl.envs.learner.transition_reward` that both envs' steps call."""
    if kind not in REWARDS:
        raise ValueError(f"reward must be one of {REWARDS}, got {kind!r}")
    return float(transition_reward(float(delta), float(strength_now), float(strength_start), bool(terminal),
                                   REWARDS.index(kind)))


def _faction_index(faction) -> int:
    if isinstance(faction, str):
        if faction not in FACTIONS:
            raise ValueError(f"faction must be one of {FACTIONS}, got {faction!r}")
        return FACTIONS.index(faction)
    if faction not in (0, 1):
        raise ValueError(f"faction must be 0 (blue) or 1 (red), got {faction!r}")
    return int(faction)


class SingleAgentEnv(gymnasium.Env):
    """The learner's faction against an opponent policy, one learner decision per ``step``."""

    metadata = {"render_modes": ["human", "ansi", "rgb_array"], "render_fps": 4}

    def __init__(self, size: int | None = None, scenario: str | os.PathLike | Scenario | None = None,
                 learner="blue", opponent="pass-agg", observation: str = DEFAULT_OBSERVATION,
                 reward: str = "paper", interface: str = "paper", num_actions: int | None = None,
                 render_mode: str | None = None):
        """``size=L`` draws a fresh paper scenario each reset; ``scenario=`` plays one scenario;
        with neither, the generated 5 x 5 board.

        ``opponent`` is a policy name (see :func:`policies.make_policy`) or a policy object with
        ``act(state)`` and ``reset(seed)``.
        """
        super().__init__()
        source = scenario_source(size, scenario)
        if reward not in REWARDS:
            raise ValueError(f"reward must be one of {REWARDS}, got {reward!r}")
        if interface not in INTERFACES:
            raise ValueError(f"interface must be one of {INTERFACES}, got {interface!r}")
        if observation not in obs_module.OBSERVATIONS:
            raise ValueError(f"unknown observation {observation!r}; choose one of {sorted(obs_module.OBSERVATIONS)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.size = source.size
        self.fixed_scenario: Scenario | None = source.scenario
        self.learner = _faction_index(learner)
        self.sign = learner_sign(self.learner)
        self.reward_kind = reward
        self.interface = interface
        self.observation_name = observation
        self._observe, shape_fn = obs_module.OBSERVATIONS[observation]
        self.render_mode = render_mode
        if isinstance(opponent, str):
            from policies import make_policy  # policies import the rules, not the other way round

            self.opponent_name = opponent
            self.opponent = make_policy(opponent)
        else:
            self.opponent_name = getattr(opponent, "name", type(opponent).__name__)
            self.opponent = opponent
        probe = Game(self.fixed_scenario if self.fixed_scenario is not None else generate(self.size, 0),
                     num_actions=num_actions)
        self.num_actions = probe.num_actions
        low, high = obs_module.OBSERVATION_BOUNDS[observation](probe, source.score_limit(), source.strength_limit())
        self.observation_space = observation_box(low, high, shape=tuple(shape_fn(probe)), dtype=np.float32)
        self.action_space = spaces.Discrete(self.num_actions)
        self.game: Game | None = probe if scenario is not None else None
        self.game_state: GameState | None = None
        self._start_strength = 0.0
        self._turns = TurnMemory()
        # the kernels' view of the settings: the opponent is always played from Python here
        self._rules = LearnerRules(int(self.learner), interface == INTERFACES[0], EXTERNAL_OPPONENT,
                                   REWARDS.index(reward))
        self._no_stream = np.zeros(STREAM_SIZE, np.uint64)  # the kernels' opponent generator, unused here
        self._no_memory = new_turn_memory()  # and its turn memory
        self._mask = np.zeros(self.num_actions, np.int8)

    # -- Gymnasium API -------------------------------------------------------------------------

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        for _ in range(MAX_RESET_DRAWS):
            if self.fixed_scenario is None:
                self.game = Game(generate(self.size, self.np_random), num_actions=self.num_actions)
            self.game_state = self.game.new_initial_state()
            self.opponent.reset(int(self.np_random.integers(SEED_BOUND)))
            self._turns = TurnMemory()
            self._scratch = new_scratch(self.game.grid.size)
            self._start_strength = self.game_state.faction_strength(self.learner)
            self._play_until_learner()
            if not self.game_state.is_terminal():
                return self._observation(), self._info()
            if self.fixed_scenario is not None:
                break
        raise RuntimeError("the learner never gets a decision in this scenario "
                           f"({FACTIONS[self.learner]} against {self.opponent_name})")

    def step(self, action):
        state = self.game_state
        if state is None or state.is_terminal():
            raise RuntimeError("step() called on a finished episode: call reset() first")
        action = int(action)
        score_before = state.score
        static, dynamic = state.game.static, state.dynamic
        illegal = bool(state.run(learner_action, action if 0 <= action < self.num_actions else -1, static, dynamic,
                                 self._turns.memory, self._mask, self._scratch))
        self._play_until_learner()
        reward, delta = state.run(step_reward, static, dynamic, self._rules, score_before, self._start_strength)
        terminated = state.is_terminal()
        info = self._info()
        info["illegal"] = illegal
        info["score_delta"] = float(delta)
        if terminated:
            info["final_score"] = info["score"]
        return self._observation(), float(reward), terminated, False, info

    def action_masks(self) -> np.ndarray:
        """Legal actions of the learner's unit on move (bool; only skip once the game is over)."""
        if self.game_state is None or self.game_state.unit_on_move < 0:
            mask = np.zeros(self.num_actions, dtype=bool)
            mask[SKIP] = True
            return mask
        return self.game_state.legal_action_mask().astype(bool)

    def render(self):
        from atlatl_marl.render import render_frame

        return render_frame(self.render_mode, self.game_state)

    # -- internals -------------------------------------------------------------------------------

    def _observation(self) -> np.ndarray:
        return np.asarray(self._observe(self.game_state, self.learner), dtype=np.float32)

    def _info(self) -> dict[str, Any]:
        return {"action_mask": self.action_masks(), "score": self.sign * self.game_state.score}

    def _play_until_learner(self) -> None:
        """Play the opponent's decisions (and the learner's automatic skips) until the learner
        has a fresh decision or the game is over: the kernel plays the skips and hands each of
        the opponent's moves back to be asked of the policy object."""
        state = self.game_state
        static, dynamic = state.game.static, state.dynamic
        while state.run(play_until_learner, static, dynamic, self._rules, self._no_stream, self._no_memory,
                        self._turns.memory, self._mask, self._scratch, None):
            state.apply_action(self.opponent.act(state))


__all__ = ["INTERFACES", "REWARDS", "TERMINAL_BONUS", "SingleAgentEnv", "learner_sign", "paper_reward"]
