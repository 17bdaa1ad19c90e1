"""Atlatl as an OpenSpiel game: ``pyspiel.load_game("python_atlatl(size=5)")``.

Written after OpenSpiel's own ``open_spiel/python/games/tic_tac_toe.py``: a ``pyspiel.GameType``
and ``pyspiel.GameInfo``, subclasses of ``pyspiel.Game`` and ``pyspiel.State``, an observer,
and ``pyspiel.register_game``. The rules are the engine's (:mod:`atlatl_marl.engine`): an
OpenSpiel state holds one engine ``GameState`` and asks it everything.

* **Players**: 0 is blue, 1 red; the player on move is the faction on move.
* **Actions** (``actions=unit``, the default): the engine's one decision about the unit on move
  (the env's interface): 0 skips it, 1..6 act on a neighbour, 7..18 on a ring-2 hex where the
  scenario has units that reach that far. A faction's turn is thus several OpenSpiel moves in a
  row by the same player. ``actions=faction``: Atlatl's faction-level actions, the pass or one
  unit's move or shot, played as the engine's skips up to that unit and its decision.
* **No chance node**: a generated board is a game parameter (``size``, ``seed``,
  ``game_index``: the board ``atlatl pit --seed S`` plays as its game ``i``). The generator's
  draws are a variable number of integers from ranges that depend on earlier draws (the sides,
  the two unit counts, a partial shuffle of each zone, the city), so as one chance node the
  boards would have to be listed (far too many at L = 12), and as a chain of chance nodes
  every board would be a tree of its own; with the board fixed the game is deterministic, so
  OpenSpiel's exact algorithms (alpha-beta, minimax solvers) apply as they are.
* **Returns**: blue's score and its negative, the score so far before the end, and ``rewards()``
  the change of the last decision, so that the rewards add up to the returns as OpenSpiel asks.
  The reward model is declared terminal: the game's utility is its final score, and OpenSpiel's
  ``MCTSBot`` takes terminal-reward games only. The utility bounds are the scenario's score
  limit, ``max_game_length`` the most decisions its phases allow.

``clone()`` is OpenSpiel's for Python states: a fresh initial state (free here: it shares the
game's first position until it moves) and a ``copy.deepcopy`` of the state's attributes, of
which the one here is the engine's position; its ``__deepcopy__`` copies the engine's named
arrays (``GameState.clone``), never replaying the history.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pyspiel

from atlatl_marl.engine import rules
from atlatl_marl.engine.game import Game, GameState
from atlatl_marl.engine.rules import new_scratch, unit_action_mask
from atlatl_marl.engine.scenario import Scenario, generate, load_scenario
from atlatl_marl.observations import global_observation, local_observation
from atlatl_marl.play.games import game_rng
from atlatl_marl.render import ansi

SHORT_NAME = "python_atlatl"
#: The generator's side when neither ``size`` nor ``scenario`` is given.
DEFAULT_SIZE = 5
#: The largest ``seed`` and ``game_index``: OpenSpiel's integer parameters are C++ ints.
MAX_PARAMETER = 2**31 - 1
PARAMETERS = {"size": 0, "scenario": "", "seed": 0, "game_index": 0, "actions": "unit"}
#: The action interfaces: the env's decision about the unit on move, or Atlatl's faction-level
#: actions (pass, or one unit's move or shot).
ACTION_INTERFACES = ("unit", "faction")

GAME_TYPE = pyspiel.GameType(
    short_name=SHORT_NAME,
    long_name="Python Atlatl",
    dynamics=pyspiel.GameType.Dynamics.SEQUENTIAL,
    chance_mode=pyspiel.GameType.ChanceMode.DETERMINISTIC,
    information=pyspiel.GameType.Information.PERFECT_INFORMATION,
    utility=pyspiel.GameType.Utility.ZERO_SUM,
    reward_model=pyspiel.GameType.RewardModel.TERMINAL,
    max_num_players=2,
    min_num_players=2,
    provides_information_state_string=True,
    provides_information_state_tensor=False,
    provides_observation_string=True,
    provides_observation_tensor=True,
    parameter_specification=PARAMETERS)


def max_decisions(game: Game, faction_level: bool = False) -> int:
    """The most decisions a game of ``game`` can take: in a phase of a faction of ``k`` units,
    each action finishes a unit and between two actions each unfinished unit is skipped at most
    once, so at most ``k`` actions and ``k + (k-1) + ... + 1`` skips (faction-level: ``k``
    actions and a pass); blue has the odd phases."""
    counts = [int(np.count_nonzero(game.unit_faction == f)) for f in (rules.BLUE, rules.RED)]
    per_phase = [k + 1 if faction_level else k + k * (k + 1) // 2 for k in counts]
    phases = int(game.max_phases)
    return max(1, (phases + 1) // 2 * per_phase[0] + phases // 2 * per_phase[1])


def _int_parameter(params, name: str, low: int, high: int) -> int:
    value = params.get(name, PARAMETERS[name])
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= value <= high:
        raise ValueError(f"{SHORT_NAME}: {name} must be an integer in {low}..{high:,}, got {value!r}")
    return int(value)


def scenario_of(params) -> tuple[Scenario, dict]:
    """The scenario the parameters name and the parameters as the game keeps them (an unused
    ``size`` or ``scenario`` left out). Raises ValueError in one line."""
    unknown = sorted(set(params) - set(PARAMETERS))
    if unknown:
        raise ValueError(f"{SHORT_NAME}: unknown parameter {unknown[0]!r}; its parameters: "
                         f"{', '.join(PARAMETERS)}")
    size = _int_parameter(params, "size", 0, 32)
    seed = _int_parameter(params, "seed", 0, MAX_PARAMETER)
    index = _int_parameter(params, "game_index", 0, MAX_PARAMETER)
    path = params.get("scenario", "")
    if not isinstance(path, str):
        raise ValueError(f"{SHORT_NAME}: scenario must be a .scn file's path, got {path!r}")
    actions = params.get("actions", "unit")
    if actions not in ACTION_INTERFACES:
        raise ValueError(f"{SHORT_NAME}: actions must be one of {', '.join(ACTION_INTERFACES)}, got {actions!r}")
    kept = {"seed": seed, "game_index": index}
    if actions != "unit":
        kept["actions"] = actions
    if path:
        if size:
            raise ValueError(f"{SHORT_NAME}: give size=L or scenario=PATH, not both")
        kept["scenario"] = path
        return load_scenario(os.path.expanduser(path)), kept
    size = size or DEFAULT_SIZE
    if size < 3:
        raise ValueError(f"{SHORT_NAME}: size must be a board side in 3..32, got {size}")
    kept["size"] = size
    return generate(size, game_rng(seed, index)), kept


class AtlatlGame(pyspiel.Game):
    """One Atlatl scenario as an OpenSpiel game; ``engine`` is its engine :class:`Game`."""

    def __init__(self, params=None, engine: Game | None = None, actions: str = "unit"):
        params = dict(params or {})
        if engine is None:
            scenario, kept = scenario_of(params)
            engine = Game(scenario)
            actions = kept.get("actions", "unit")
        else:  # a game for positions of an engine game already built (OpenSpiel's bots as policies)
            kept = {}
        faction_level = actions == "faction"
        limit = float(engine.score_limit())
        count = 1 + engine.num_units * (engine.num_actions - 1) if faction_level else engine.num_actions
        info = pyspiel.GameInfo(num_distinct_actions=int(count), max_chance_outcomes=0, num_players=2,
                                min_utility=-limit, max_utility=limit, utility_sum=0.0,
                                max_game_length=max_decisions(engine, faction_level))
        super().__init__(GAME_TYPE, info, kept)
        self.engine = engine
        self.parameters = kept
        self.faction_level = faction_level
        self.first_position = engine.new_initial_state()

    def new_initial_state(self):
        return AtlatlState(self)

    def __reduce__(self):
        """Pickled as its parameters (a game loaded again), or as its scenario (a game made for an
        engine game): pyspiel's own pickling would skip ``__init__``."""
        if self.parameters:
            return _load_game, (dict(self.parameters),)
        return _game_of_scenario, (self.engine.scenario, int(self.engine.num_actions),
                                   "faction" if self.faction_level else "unit")

    def state_at(self, position: GameState) -> "AtlatlState":
        """An OpenSpiel state at a copy of the engine's ``position`` (of this game's engine game),
        with an empty OpenSpiel history: for a bot asked to play from it."""
        if position.game is not self.engine:
            raise ValueError("the position is of another game")
        state = AtlatlState(self)
        state._position = _Position(position.clone())
        return state

    def policy_rng(self) -> np.random.Generator:
        """The generator ``atlatl pit --seed S`` hands both policies in game ``game_index``: the
        game's ``default_rng([S, i])`` after the board's draws (none for a scenario file)."""
        rng = game_rng(self.parameters.get("seed", 0), self.parameters.get("game_index", 0))
        if "size" in self.parameters:
            generate(self.parameters["size"], rng)
        return rng

    def make_py_observer(self, iig_obs_type=None, params=None):
        """The board (``params`` ``view=global``, the default, or ``view=local``) for observations;
        the history for the information state, as tic_tac_toe does (perfect information)."""
        if iig_obs_type is None or (iig_obs_type.public_info and not iig_obs_type.perfect_recall):
            return AtlatlObserver(self.engine, params)
        from open_spiel.python.observation import IIGObserverForPublicInfoGame

        return IIGObserverForPublicInfoGame(iig_obs_type, params)


def _load_game(parameters: dict) -> "AtlatlGame":
    return pyspiel.load_game(SHORT_NAME, parameters)


def _game_of_scenario(scenario: Scenario, num_actions: int, actions: str) -> "AtlatlGame":
    return AtlatlGame(engine=Game(scenario, num_actions), actions=actions)


class _Position:
    """The engine position of an OpenSpiel state. ``shared`` marks a position other states may
    hold too (a clone's, the game's first): it is copied before it first changes, so a clone costs
    one copy of the engine's arrays only when it moves."""

    __slots__ = ("state", "shared")

    def __init__(self, state: GameState, shared: bool = False):
        self.state = state
        self.shared = shared

    def own(self) -> GameState:
        if self.shared:
            self.state = self.state.clone()
            self.shared = False
        return self.state

    def __deepcopy__(self, memo):
        self.shared = True
        return _Position(self.state, shared=True)

    def __reduce__(self):
        return _restore, (self.state.game.scenario, int(self.state.game.num_actions),
                          tuple(np.array(a) for a in self.state.dynamic))


_RESTORED: dict = {}


def _restore(scenario: Scenario, num_actions: int, arrays) -> _Position:
    """A pickled position (OpenSpiel's ``serialize``) on an engine game of its scenario."""
    key = (scenario, num_actions)
    game = _RESTORED.get(key)
    if game is None:
        if len(_RESTORED) >= 8:
            _RESTORED.clear()
        game = _RESTORED[key] = Game(scenario, num_actions)
    state = game.new_initial_state()
    for target, source in zip(state.dynamic, arrays):
        target[...] = source
    return _Position(state)


def unit_label(game: Game, unit: int) -> str:
    name = game.scenario.units[unit].name
    return name if name else f"{rules.FACTIONS[game.unit_faction[unit]]} unit {unit}"


class AtlatlState(pyspiel.State):
    """A position of the game; ``engine_state`` is the engine's (read it, never change it)."""

    def __init__(self, game: AtlatlGame):
        super().__init__(game)
        self._position = _Position(game.first_position, shared=True)
        self._reward = 0.0  # blue's score change by the last decision
        self._faction_level = game.faction_level

    @property
    def engine_state(self) -> GameState:
        return self._position.state

    def current_player(self):
        state = self._position.state
        return pyspiel.PlayerId.TERMINAL if state.unit_on_move < 0 else state.faction_on_move

    def _legal_actions(self, player):
        state = self._position.state
        if state.unit_on_move < 0 or player != state.faction_on_move:
            return []
        return faction_actions(state) if self._faction_level else state.legal_actions()

    def _apply_action(self, action):
        state = self._position.own()
        before = state.score
        if self._faction_level:
            apply_faction_action(state, int(action))
        else:
            state.apply_action(int(action))
        self._reward = state.score - before

    def _action_to_string(self, player, action):
        state = self._position.state
        if state.unit_on_move < 0:
            return f"action {action}"
        if not self._faction_level:
            return decision_text(state, state.unit_on_move, int(action))
        if action == PASS:
            return f"{rules.FACTIONS[state.faction_on_move]} passes"
        u, a = divmod(int(action) - 1, state.game.num_actions - 1)
        return decision_text(state, u, a + 1) if u < state.game.num_units else f"action {action}"

    def is_terminal(self):
        return self._position.state.unit_on_move < 0

    def returns(self):
        score = self._position.state.score
        return [score, -score]

    def rewards(self):
        return [self._reward, -self._reward]

    def __str__(self):
        return state_text(self._position.state)


def decision_text(state: GameState, u: int, action: int) -> str:
    """What unit ``u``'s ``action`` (0..num_actions-1) does in ``state``, in words."""
    who = unit_label(state.game, u)
    if action == rules.SKIP:
        return f"{who} skips"
    there = state.action_hex(u, action) if 0 < action < state.game.num_actions else -1
    if there < 0:
        return f"{who} action {action}"
    name = state.game.grid.name(there)
    target = int(state.occupant[there])
    if target >= 0 and state.game.unit_faction[target] != state.game.unit_faction[u]:
        return f"{who} fires at {name}"
    return f"{who} moves to {name}"


#: The faction-level pass: every unit left is skipped and the phase ends.
PASS = 0


def faction_actions(state: GameState) -> list[int]:
    """The faction-level actions of ``state`` (sorted): the pass, and ``1 + u (A - 1) + a - 1``
    for each move or shot ``a`` in 1..A-1 of each unit ``u`` the faction can still reach by
    skipping (``A`` the engine's action count): able to act and not skipped since it last acted."""
    game = state.game
    actions = [PASS]
    mask = np.zeros(game.num_actions, np.int8)
    scratch = new_scratch(game.grid.size)
    for u in range(game.num_units):
        if state.unit_skipped[u] or not state.can_act(u):
            continue
        state.run(unit_action_mask, int(u), game.static, state.dynamic, mask, scratch)
        actions.extend(1 + u * (game.num_actions - 1) + int(a) for a in np.flatnonzero(mask[1:]))
    return actions


def apply_faction_action(state: GameState, action: int) -> None:
    """A faction-level action as the engine's decisions: skip the units on move before the chosen
    one, then act with it; the pass skips every unit left, which ends the phase."""
    if action == PASS:
        phase = state.phases_complete
        while state.unit_on_move >= 0 and state.phases_complete == phase:
            state.apply_action(rules.SKIP)
        return
    u, a = divmod(action - 1, state.game.num_actions - 1)
    faction, phase = state.faction_on_move, state.phases_complete
    if not 0 <= u < state.game.num_units or state.unit_skipped[u] or not state.can_act(u):
        raise ValueError(f"faction-level action {action} is illegal: unit {u} cannot act now")
    mask = np.zeros(state.game.num_actions, np.int8)
    state.run(unit_action_mask, int(u), state.game.static, state.dynamic, mask, new_scratch(state.game.grid.size))
    if not mask[a + 1]:
        raise ValueError(f"faction-level action {action} is illegal: unit {u} has no action {a + 1}")
    while state.unit_on_move != u:
        state.apply_action(rules.SKIP)
        if state.faction_on_move != faction or state.phases_complete != phase:  # pragma: no cover - can_act above
            raise ValueError(f"faction-level action {action}: unit {u} was never on move")
    state.apply_action(a + 1)


def state_text(state: GameState) -> str:
    """The whole position as text (perfect information): the board, then every unit exactly."""
    game = state.game
    board = ansi(state).split("\nkey:")[0]
    lines = [board, f"score {state.score!r}"]
    for u in range(game.num_units):
        flags = [f for f, on in (("done", state.unit_done[u]), ("skipped", state.unit_skipped[u])) if on]
        where = game.grid.name(int(state.unit_hex[u])) if state.unit_alive[u] else "off the map"
        lines.append(f"{unit_label(game, u)}: {rules.UNIT_TYPES[game.unit_type[u]]} "
                     f"{float(state.unit_strength[u])!r} {where}" + (f" ({', '.join(flags)})" if flags else "")
                     + (" on move" if u == state.unit_on_move else ""))
    return "\n".join(lines)


class AtlatlObserver:
    """OpenSpiel's observer (its ``PyObserver`` interface) of the project's observations, from
    the observing player's side: ``view=global`` the 18 planes of the board (``18 x H x W``),
    ``view=local`` the paper's local window (``18 x 7 x 7``, around the observer's default unit).
    The string is the whole position (:func:`state_text`) for either."""

    VIEWS = ("global", "local")

    def __init__(self, engine: Game, params=None):
        params = {k: str(v) for k, v in dict(params or {}).items()}
        unknown = sorted(set(params) - {"view"})
        if unknown:
            raise ValueError(f"{SHORT_NAME} observer: unknown parameter {unknown[0]!r}; its parameter: view")
        self.view = params.get("view", "global")
        if self.view not in self.VIEWS:
            raise ValueError(f"{SHORT_NAME} observer: view must be one of {', '.join(self.VIEWS)}, got {self.view!r}")
        self._observe = global_observation if self.view == "global" else local_observation
        shape = self._observe(engine.new_initial_state(), rules.BLUE).shape
        self.tensor = np.zeros(math.prod(shape), np.float32)
        self.dict = {"observation": self.tensor.reshape(shape)}

    def set_from(self, state: AtlatlState, player: int) -> None:
        self.dict["observation"][...] = self._observe(state.engine_state, int(player))

    def string_from(self, state: AtlatlState, player: int) -> str:
        del player  # perfect information: both sides see the whole position
        return state_text(state.engine_state)


pyspiel.register_game(GAME_TYPE, AtlatlGame)
