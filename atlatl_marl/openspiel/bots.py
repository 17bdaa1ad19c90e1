"""Bots both ways: this project's policies as OpenSpiel bots (:class:`AtlatlBot`, so that
OpenSpiel's ``evaluate_bots`` plays them), and OpenSpiel's bots as policies here
(:class:`OpenSpielPolicy`, the specs ``openspiel:mcts,...``, so that ``atlatl pit`` and
``atlatl league`` play them).

Randomness follows the pit's rule: game ``i`` of seed ``S`` draws its board and every random
decision of both sides from one generator, ``default_rng([S, i])``. An OpenSpiel bot adapted
here draws from a ``numpy.random.RandomState`` wrapped around that generator's own bit
generator (the same stream, not a copy), so its draws are the game's and a game repeats.
"""

from __future__ import annotations


import numpy as np
import pyspiel

from atlatl_marl.engine.game import Game, GameState
from atlatl_marl.engine.rules import SKIP
from atlatl_marl.openspiel.game import ACTION_INTERFACES, PASS, AtlatlGame
from policies import Option, make_policy
from policies.search import merit_constant
from policies.registry import echo, parse_options

#: How a bot sees the game: the env's decision about the unit on move, or Atlatl's faction-level
#: actions (``python_atlatl``'s ``actions`` parameter).
ACTIONS = Option("actions", str, "unit", "the game's action interface the bot searches: unit = the env's decision "
                                         "about the unit on move, faction = Atlatl's pass or one unit's move",
                 choices=ACTION_INTERFACES)

#: OpenSpiel's bots by name, with their options (parsed and refused as the other specs are).
BOT_OPTIONS: dict[str, tuple[Option, ...]] = {
    "mcts": (
        Option("simulations", int, 1000, "MCTSBot's max_simulations: tree iterations per decision", 1, 1_000_000),
        Option("rollouts", int, 1, "random rollouts per leaf (RandomRolloutEvaluator's n_rollouts)", 1, 10_000),
        Option("c", float, None, "the UCT constant (default: the scenario's score range / sqrt(2), as this "
                                 "project's mcts)", 0, 1e12),
        Option("solve", int, 1, "1: back up proven wins and losses (MCTSBot's solve), 0: not", 0, 1),
        ACTIONS,
    ),
    "alphabeta": (
        Option("depth", int, 3, "decisions searched; the score so far values the positions at that depth", 1, 64),
        ACTIONS,
    ),
    "random": (ACTIONS,),
}
BOT_NAMES = tuple(BOT_OPTIONS)


def parse_bot(argument: str) -> tuple[str, dict]:
    """``mcts,simulations=100`` as ``("mcts", {options with defaults})``; ValueError in one line."""
    name, _, rest = str(argument).partition(",")
    name = name.strip()
    if name not in BOT_OPTIONS:
        raise ValueError(f"openspiel: unknown bot {echo(name)}; choose one of: "
                         + ", ".join(f"{b}[,{','.join(o.name + '=...' for o in BOT_OPTIONS[b])}]"
                                     if BOT_OPTIONS[b] else b for b in BOT_NAMES))
    values, _ = parse_options(f"openspiel:{name}", BOT_OPTIONS[name], rest)
    return name, values


class AlphaBetaBot(pyspiel.Bot):
    """OpenSpiel's ``alpha_beta_search`` to ``depth`` decisions as a bot; positions at the depth
    are valued by the score so far from the bot's side."""

    def __init__(self, game, player: int, depth: int):
        pyspiel.Bot.__init__(self)
        self._game, self._player, self._depth = game, int(player), int(depth)

    def restart_at(self, state):
        pass

    def step(self, state):
        from open_spiel.python.algorithms.minimax import alpha_beta_search

        player = state.current_player()
        _, action = alpha_beta_search(self._game, state.clone(), value_function=lambda s: s.returns()[player],
                                      maximum_depth=self._depth, maximizing_player_id=player)
        return int(action)


def openspiel_bot(name: str, options: dict, game, player: int, random_state: np.random.RandomState):
    """OpenSpiel's bot ``name`` for ``player`` of ``game``, drawing from ``random_state``."""
    if name == "mcts":
        from open_spiel.python.algorithms.mcts import MCTSBot, RandomRolloutEvaluator

        c = options["c"] if options["c"] is not None else merit_constant(game.engine)
        evaluator = RandomRolloutEvaluator(n_rollouts=options["rollouts"], random_state=random_state)
        return MCTSBot(game, uct_c=c, max_simulations=options["simulations"], evaluator=evaluator,
                       solve=bool(options["solve"]), random_state=random_state)
    if name == "alphabeta":
        return AlphaBetaBot(game, player, options["depth"])
    if name == "random":
        from open_spiel.python.bots.uniform_random import UniformRandomBot

        return UniformRandomBot(player, random_state)
    raise ValueError(f"openspiel: unknown bot {echo(name)}; choose one of: {', '.join(BOT_NAMES)}")


class OpenSpielPolicy:
    """An OpenSpiel bot as a policy of this project (``openspiel:mcts,simulations=100``).

    Each decision makes an OpenSpiel state at a copy of the engine's position and asks the bot;
    the bot is built once per game (engine game) and side, with a ``RandomState`` on the
    generator :meth:`reset` hands it. With ``actions=faction`` the bot's choice (pass, or one
    unit's move) is played out as the engine's decisions: the units on move before the chosen one
    are skipped, without asking the bot again while only skips happen."""

    def __init__(self, bot: str, options: dict, seed=None, label: str | None = None):
        self.bot_name, self.options = bot, dict(options)
        self.name = label or f"openspiel:{bot}"
        self._games: dict[int, AtlatlGame] = {}
        self.reset(seed)

    def reset(self, seed=None) -> None:
        if seed is not None or not hasattr(self, "rng"):
            self.rng = np.random.default_rng(seed)
            # the generator's own bit generator: the bot's draws advance the game's one stream
            self.random_state = np.random.RandomState(self.rng.bit_generator)
        self._bots: dict = {}
        self._plan: tuple | None = None  # (the position's key, the faction-level action being played)

    def game_for(self, engine: Game) -> AtlatlGame:
        game = self._games.get(id(engine))
        if game is None or game.engine is not engine:
            self._games = {id(engine): AtlatlGame(engine=engine, actions=self.options.get("actions", "unit"))}
            self._bots = {}
            game = self._games[id(engine)]
        return game

    def act(self, state: GameState) -> int:
        game = self.game_for(state.game)
        player = state.faction_on_move
        key = _skips_apart(state)
        if self._plan is not None and self._plan[0] == key:
            action = self._plan[1]
        else:
            bot = self._bots.get(player)
            if bot is None:
                bot = self._bots[player] = openspiel_bot(self.bot_name, self.options, game, player,
                                                         self.random_state)
            action = int(bot.step(game.state_at(state)))
            if not game.faction_level:
                return action
            self._plan = (key, action)
        if action == PASS:
            return SKIP
        u, a = divmod(action - 1, state.game.num_actions - 1)
        return a + 1 if u == state.unit_on_move else SKIP

    def __repr__(self) -> str:
        return f"OpenSpielPolicy({self.name!r})"


def _skips_apart(state: GameState) -> tuple:
    """What two positions share when only skips lie between them: the game, the phase, and every
    unit's strength, hex and done flag."""
    return (id(state.game), state.phases_complete, state.faction_on_move, state.unit_strength.tobytes(),
            state.unit_hex.tobytes(), state.unit_done.tobytes())


def make_openspiel_policy(argument: str, seed=None) -> OpenSpielPolicy:
    """The policy of a spec ``openspiel:BOT[,key=value,...]`` (the registry's factory)."""
    name, options = parse_bot(argument)
    return OpenSpielPolicy(name, options, seed=seed, label=f"openspiel:{argument}")


class AtlatlBot(pyspiel.Bot):
    """This project's policy (a spec such as ``pass-agg`` or ``mcts:rollouts=100``, or a built
    policy) as an OpenSpiel bot of the game ``python_atlatl``.

    ``restart_at`` resets the policy with ``rng``: give both bots of a game the same generator,
    the game's :meth:`AtlatlGame.policy_rng` (:func:`policy_bots` does), and the game is the one
    ``atlatl pit`` plays with the same seed."""

    def __init__(self, policy, rng: np.random.Generator | None = None):
        pyspiel.Bot.__init__(self)
        self.policy = make_policy(policy) if isinstance(policy, str) else policy
        self.rng = rng

    def restart_at(self, state):
        self.policy.reset(self.rng)

    def inform_action(self, state, player, action):
        pass  # the policies read the position itself

    def step(self, state):
        return int(self.policy.act(state.engine_state))

    def provides_policy(self):
        return False


def policy_bots(game: AtlatlGame, blue, red) -> list[AtlatlBot]:
    """Blue's and red's bots for one game, both drawing from the game's one generator."""
    rng = game.policy_rng()
    return [AtlatlBot(blue, rng), AtlatlBot(red, rng)]


def play_bots(game: AtlatlGame, bots) -> list[float]:
    """One game of ``bots`` (blue's, red's) played by OpenSpiel's ``evaluate_bots``: the returns."""
    from open_spiel.python.algorithms.evaluate_bots import evaluate_bots

    return [float(r) for r in evaluate_bots(game.new_initial_state(), list(bots), np.random.RandomState(0))]


__all__ = ["BOT_NAMES", "BOT_OPTIONS", "AlphaBetaBot", "AtlatlBot", "OpenSpielPolicy",
           "make_openspiel_policy", "openspiel_bot", "parse_bot", "play_bots", "policy_bots"]
