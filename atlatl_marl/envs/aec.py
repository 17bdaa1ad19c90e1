"""The Atlatl PettingZoo AEC env: blue and red alternate decisions about their units on move.

Agents
    ``"blue"`` and ``"red"``. ``agent_selection`` is the faction whose phase it is.

Actions
    ``Discrete(7)``, or ``Discrete(19)`` when the scenario has a unit that can act two hexes
    away (armour and mechanised infantry moves, artillery range) or when ``num_actions=19`` is
    asked for. Each step is one decision about the faction's *unit on move* (the first unit in
    unit order that can still act and has not been skipped since the faction last acted):
    0 skips it; 1..6 act on the neighbour in direction 0..5 (move there, or fire at the enemy
    there); 7..18 act on the ring-2 hexes in Atlatl's order. When every unit that can still act
    has been skipped since the faction's last action, the phase ends. Faction-level policies
    (Pass-Agg, Atlatl's random actor) are exactly expressible; the paper's one decision per
    unit is the special case of never revisiting a unit.

Observations
    ``{"observation": float32 array, "action_mask": int8 array}``. The mask is never empty for
    the agent on move (skip is always legal) and all zeros for the other agent. Channels are
    from the observing faction's side (see :mod:`atlatl_marl.observations`); pick the function
    with ``observation="local"`` (the default, the paper's 18 x 7 x 7 window around the unit on
    move), ``"global"`` (18 x H x W) or any name in ``OBSERVATIONS``, or pass a callable
    ``f(state, faction)`` together with ``observation_shape``. The named observations
    have finite bounds (every plane in [0, 1] but the score's, bounded by the scenario's largest
    reachable score); a custom one is unbounded.

State
    ``state()`` is PettingZoo's global view: blue's global observation followed by red's
    (``36 x H x W``, both factions' channels 0-2 are filled while that faction is on move), in
    ``state_space``. The game position itself is ``env.unwrapped.game_state``, a
    :class:`~atlatl_marl.engine.game.GameState` (what policies read).

Rewards
    Zero-sum score deltas: blue gets each change of Atlatl's score (which is from blue's side),
    red its negative, including the city score at the end of each phase and whatever is scored
    while ``reset()`` sets up the start (``last()`` gives it on each agent's first turn), so the
    rewards always sum to the engine's final score. When one faction's
    move ends the game, the other receives its last reward through ``last()`` on its dead step.

Termination
    When ``maxPhases`` phases are complete; there is no truncation.

Infos
    ``{}`` for every agent on every step (so clients that stack infos see one shape); what the
    last decision did is ``env.unwrapped.last_event``, an :class:`~atlatl_marl.engine.game.Event`.

Illegal actions
    As in PettingZoo's classic games, ``env()`` ends the game on an illegal action, with a
    logged warning and reward 0 for the other agent; ``raw_env`` raises ``ValueError``. The
    offender's reward is chosen so that an illegal move never pays: it is the lowest final score
    any legal continuation could still reach from the offender's side (both factions playing
    anything), minus its score now, minus 1 (see :meth:`raw_env.illegal_move_reward`). A fixed
    -1 would let a faction that is ahead lock in its lead.

Seeding
    ``reset(seed=S)`` seeds the scenario generator; the game itself draws no random numbers
    (policies carry their own generators). Without a seed each reset draws a fresh scenario
    from the env's generator.

Rendering
    ``render_mode="human"`` prints the text board; ``"ansi"`` returns it; ``"rgb_array"``
    returns a picture (H x W x 3 uint8). ``metadata["render_fps"]`` paces video recorders.

Version history
    v0: first release.
"""

from __future__ import annotations

import os

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import AECEnv
from pettingzoo.utils import wrappers

from atlatl_marl import observations as obs_module
from atlatl_marl.engine.game import Event, Game, GameState
from atlatl_marl.engine.rules import BLUE, FACTIONS, NUM_ACTIONS_RING1, NUM_ACTIONS_RING2, RED
from atlatl_marl.engine.scenario import Scenario, generate
from atlatl_marl.envs.common import DEFAULT_OBSERVATION, observation_box, scenario_source
from atlatl_marl.files import shown


def env(**kwargs) -> AECEnv:
    """The Atlatl AEC env wrapped the PettingZoo way (illegal-move handling, order enforcing)."""
    e = raw_env(**kwargs)
    e = IllegalMoveEndsGame(e)
    e = wrappers.AssertOutOfBoundsWrapper(e)
    e = wrappers.OrderEnforcingWrapper(e)
    return e


class IllegalMoveEndsGame(wrappers.TerminateIllegalWrapper):
    """PettingZoo's ``TerminateIllegalWrapper`` with the offender's reward taken from the
    position, :meth:`raw_env.illegal_move_reward`, instead of a constant."""

    def __init__(self, env: "raw_env"):
        super().__init__(env, illegal_reward=-1.0)

    @property
    def _illegal_value(self) -> float:
        # read by the parent's step, only on an illegal move, before the game state changes
        return self.env.unwrapped.illegal_move_reward(self.env.unwrapped.agent_selection)

    @_illegal_value.setter
    def _illegal_value(self, value) -> None:
        pass


class raw_env(AECEnv):  # noqa: N801 - PettingZoo's naming convention
    metadata = {"render_modes": ["human", "ansi", "rgb_array"], "name": "atlatl_v0", "is_parallelizable": False,
                "render_fps": 4}

    def __init__(self, size: int | None = None, scenario: str | os.PathLike | Scenario | None = None,
                 observation=DEFAULT_OBSERVATION, observation_shape=None, num_actions: int | None = None,
                 render_mode: str | None = None):
        """``size=L`` plays the paper's generated L x L scenarios (a fresh one each reset);
        ``scenario=`` a ``.scn`` path or a :class:`Scenario` plays that one every time; with
        neither, the generated 5 x 5 board."""
        super().__init__()
        source = scenario_source(size, scenario)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.size = source.size
        self.fixed_scenario: Scenario | None = source.scenario
        if callable(observation):
            if observation_shape is None:
                raise ValueError("a custom observation function needs observation_shape=(C, H, W) or a callable of the game")
            self._observe_fn = observation
            self._shape_fn = observation_shape if callable(observation_shape) else (lambda game: tuple(observation_shape))
            self.observation_name = getattr(observation, "__name__", "custom")
        else:
            if observation not in obs_module.OBSERVATIONS:
                raise ValueError(f"unknown observation {observation!r}; choose one of {sorted(obs_module.OBSERVATIONS)}")
            self._observe_fn, self._shape_fn = obs_module.OBSERVATIONS[observation]
            self.observation_name = observation
        self.render_mode = render_mode
        self.possible_agents = list(FACTIONS)
        self.agents = []
        self._np_random, _ = gymnasium.utils.seeding.np_random(None)
        # Spaces are fixed per env: a generated board has size L whatever the draw.
        probe = Game(self.fixed_scenario if self.fixed_scenario is not None else generate(self.size, 0),
                     num_actions=self._requested_actions(num_actions))
        self.num_actions = probe.num_actions
        self._num_actions_request = num_actions
        shape = tuple(self._shape_fn(probe))
        limit, strongest = source.score_limit(), source.strength_limit()
        bounds = obs_module.OBSERVATION_BOUNDS.get(None if callable(observation) else observation)
        low, high = bounds(probe, limit, strongest) if bounds else (-np.inf, np.inf)
        self.observation_spaces = {
            a: spaces.Dict({
                "observation": observation_box(low, high, shape=shape, dtype=np.float32),
                "action_mask": spaces.Box(0, 1, shape=(self.num_actions,), dtype=np.int8),
            })
            for a in self.possible_agents
        }
        self.action_spaces = {a: spaces.Discrete(self.num_actions) for a in self.possible_agents}
        low, high = obs_module.global_bounds(probe, limit, strongest)
        self.state_space = observation_box(np.concatenate([low, low]), np.concatenate([high, high]), dtype=np.float32)
        self.game_state: GameState | None = None
        self.game: Game | None = None
        self.last_event: Event | None = None

    def _requested_actions(self, num_actions):
        if num_actions not in (None, NUM_ACTIONS_RING1, NUM_ACTIONS_RING2):
            raise ValueError(f"num_actions must be 7 or 19, got {num_actions}")
        return num_actions

    def observation_space(self, agent):
        return self.observation_spaces[agent]

    def action_space(self, agent):
        return self.action_spaces[agent]

    # -- AEC API -------------------------------------------------------------------------------

    def reset(self, seed=None, options=None):
        if seed is not None:
            self._np_random, _ = gymnasium.utils.seeding.np_random(seed)
        if self.fixed_scenario is not None:
            scenario = self.fixed_scenario
            if self.game is None:
                self.game = Game(scenario, num_actions=self.num_actions)
        else:
            scenario = generate(self.size, self._np_random)
            self.game = Game(scenario, num_actions=self.num_actions)
        self.game_state = self.game.new_initial_state()
        self.last_event = None
        self.agents = list(self.possible_agents)
        self.rewards = {a: 0.0 for a in self.agents}
        self._cumulative_rewards = {a: 0.0 for a in self.agents}
        self.terminations = {a: False for a in self.agents}
        self.truncations = {a: False for a in self.agents}
        self.infos = {a: {} for a in self.agents}
        # points scored while the start position is set up (a faction that cannot act ends its
        # phase at once, and the cities score) are the first rewards, so that the rewards sum
        # to the engine's score
        self._sync_after_transition(self.game_state.score)
        self._cumulative_rewards = dict(self.rewards)

    def _faction(self, agent) -> int:
        """The faction index of ``agent``; one-line errors for another name or before reset()."""
        if agent not in FACTIONS:
            raise ValueError(f"no agent {shown(agent)}: the agents are {' and '.join(FACTIONS)}")
        if getattr(self, "game_state", None) is None:
            raise RuntimeError("call reset() first: no game has started")
        return FACTIONS.index(agent)

    def observe(self, agent):
        faction = self._faction(agent)
        state = self.game_state
        observation = self._observe_fn(state, faction)
        if state.faction_on_move == faction and state.unit_on_move >= 0:
            mask = state.legal_action_mask()
        else:
            mask = np.zeros(self.num_actions, dtype=np.int8)
        return {"observation": observation, "action_mask": mask}

    def state(self) -> np.ndarray:
        """PettingZoo's global state: blue's global observation, then red's (``36 x H x W``)."""
        self._faction(FACTIONS[0])
        return np.concatenate([obs_module.global_observation(self.game_state, BLUE),
                               obs_module.global_observation(self.game_state, RED)])

    def illegal_move_reward(self, agent: str) -> float:
        """The reward for an illegal move by ``agent`` that ends the game: 1 below the lowest
        change of its score that any legal continuation could still bring (so its return is
        lower than any legal continuation's)."""
        faction = self._faction(agent)
        state = self.game_state
        lowest, _ = state.final_score_range(faction)
        now = state.score if faction == BLUE else -state.score
        return float(lowest - now - 1.0)

    def step(self, action):
        if getattr(self, "game_state", None) is None:
            raise RuntimeError("call reset() first: no game has started")
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            self._was_dead_step(action)
            return
        # An action is an integer (Python's, numpy's, or a one-element integer array) of the
        # action space; a string, float or boolean is a TypeError, one out of range a ValueError.
        if isinstance(action, np.ndarray) and action.size == 1 and np.issubdtype(action.dtype, np.integer):
            action = action.reshape(()).item()
        if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
            raise TypeError(f"an action is an integer in 0..{self.num_actions - 1}, got {type(action).__name__} "
                            f"{shown(action)}")
        if not 0 <= action < self.num_actions:
            raise ValueError(f"action {shown(int(action))} is outside the action space 0..{self.num_actions - 1}")
        action = int(action)
        self._cumulative_rewards[agent] = 0.0
        event = self.game_state.apply_action(action)
        self.last_event = event
        self._sync_after_transition(event.score_delta)
        self._accumulate_rewards()

    def _sync_after_transition(self, blue_delta: float) -> None:
        self.rewards = {"blue": float(blue_delta), "red": float(-blue_delta)}
        if self.game_state.is_terminal():
            self.terminations = {a: True for a in self.agents}
            # dead steps follow from whoever is selected (blue if the game ended at reset)
            if getattr(self, "agent_selection", None) not in self.agents:
                self.agent_selection = self.agents[0]
        else:
            self.agent_selection = FACTIONS[self.game_state.faction_on_move]

    def render(self):
        from atlatl_marl.render import render_frame

        return render_frame(self.render_mode, self.game_state, event=self.last_event)

    def close(self):
        pass
