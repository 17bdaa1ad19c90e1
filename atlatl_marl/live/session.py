"""One live game between people and policies: the rules decide, the page only asks.

A :class:`LiveGame` holds the position and the decisions made so far. A person's decision comes
in through :meth:`LiveGame.decide` and is checked against the rules' legal actions for the unit
on move (the AEC env's interface: one decision for that unit, exactly the actions of its mask);
a policy's decision is made by :meth:`LiveGame.advance`, one at a time, so that the page can show
each as it happens. A decision may name the step it was chosen at (the view's ``step``); one
chosen at another step is refused (:class:`StaleDecision`), so a second tab's or a retried click
never lands on another unit. A refused request raises :class:`LiveError` and changes nothing; a
new game that cannot start (a model file gone bad) leaves the game before it as it was.

A policy's decision can take a while (a search given seconds). So that a server can answer
every other request meanwhile, :meth:`LiveGame.begin_advance` hands out what the policy needs
(a :class:`Thinking`), the caller runs ``thinking.policy.act(thinking.state)`` without holding
the game, and :meth:`LiveGame.finish_advance` plays the decision only if the game is still at
the position it was asked for (a new game or another request meanwhile makes it stale). One
policy thinks at a time; the view says who thinks and for how long.

The records folder is checked for writing when the game is made. When the game ends it is kept
as an ordinary game record (``atlatl replay`` opens and checks it), in memory for the page's
download, and saved in the records folder; if saving fails the game is still kept and served,
and the view says why it is not saved.
"""

from __future__ import annotations

import os
import tempfile
import time
from typing import Any, NamedTuple

import numpy as np

from atlatl_marl.engine import rules
from atlatl_marl.engine.game import Event
from atlatl_marl.engine.source import ScenarioSource
from atlatl_marl.errors import AtlatlError
from atlatl_marl.files import shown
from atlatl_marl.play.games import start_game
from atlatl_marl.replay.record import record_from_events, save_record
from atlatl_marl.replay.viewer import describe, frame, on_move_text, phase_text, score_text
from policies import make_policy

#: The player name of a person at the page.
HUMAN = "human"
#: Decisions listed in a view's log, newest last.
LOG_LINES = 12
#: The largest seed a request may ask for (seeds are numpy SeedSequence entropy: any size works,
#: this keeps requests and file names short).
MAX_SEED = 2**63 - 1


class LiveError(AtlatlError):
    """A request the game refuses (not this side's turn, an illegal action, a bad value)."""


class StaleDecision(LiveError):
    """A decision chosen at another step than the game's (another tab or a retry moved it on)."""


class PolicyThinking(StaleDecision):
    """An advance asked while the policy on move is still choosing (another tab asked first)."""


class Thinking(NamedTuple):
    """A policy's decision in progress: what it decides on and how to match it back."""

    policy: Any
    state: Any
    step: int
    generation: int
    started: float


class LiveGame:
    """Game ``0`` of seed ``seed`` from ``source`` (the game ``atlatl pit --seed S`` plays first),
    with ``blue`` and ``red`` each a policy name or ``"human"``; finished games are saved in
    ``records_dir``."""

    def __init__(self, source: ScenarioSource, blue: str, red: str, seed: int = 0,
                 records_dir: str | os.PathLike = os.path.join("runs", "play")):
        self.source = source
        self.players = {"blue": str(blue), "red": str(red)}
        for name in self.players.values():
            if name != HUMAN:
                make_policy(name)  # a bad name fails here, before any page is served
        self.records_dir = os.fspath(records_dir)
        _check_writable(self.records_dir)
        self.record: dict | None = None
        self.record_error: str | None = None
        self.thinking: Thinking | None = None
        self.generation = 0
        self.new_game(seed)

    # -- requests ----------------------------------------------------------------------------

    def new_game(self, seed: int) -> None:
        """Start game 0 of ``seed`` afresh (the last game stays saved if it was finished)."""
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
            raise LiveError(f"seed must be an integer in 0..{MAX_SEED}")
        # Everything is made before anything is replaced: a failure leaves the old game whole.
        game, rng = start_game(self.source, seed, 0)
        state = game.new_initial_state()
        policies = {}
        for faction, name in self.players.items():
            if name != HUMAN:
                policy = make_policy(name)
                policy.reset(rng)
                check = getattr(policy, "check_fits", None)
                if check is not None:
                    check(state)  # a model that cannot play this board: one line, before any turn
                policies[faction] = policy
        self.seed, self.game, self.state, self.policies = seed, game, state, policies
        self.generation += 1  # a decision still being chosen for the game before is stale now
        self.thinking = None
        self.events: list[Event] = []
        self._sources = {"cities": 0.0, "red_lost": 0.0, "red_destroyed": 0, "blue_lost": 0.0, "blue_destroyed": 0}
        self.record_path: str | None = None
        self.record = None
        self.record_error = None
        self._finish_if_over()

    def decide(self, action, step: int | None = None) -> Event:
        """A person's decision about the unit on move; refused unless a person is on move,
        ``action`` is one of the unit's legal actions and ``step`` (when given) is the game's."""
        self._check_step(step)
        if self.player_on_move() != HUMAN:
            raise LiveError("it is not a person's turn" if not self.state.is_terminal() else "the game is over")
        if isinstance(action, bool) or not isinstance(action, int):
            raise LiveError(f"action must be an integer, got {type(action).__name__}")
        if not 0 <= action < self.game.num_actions or not self.state.legal_action_mask()[action]:
            raise LiveError(f"action {action} is not legal for the unit on move")
        return self._apply(action)

    def advance(self, step: int | None = None) -> Event:
        """One decision of the policy on move; refused when a person (or nobody) is on move, or
        when ``step`` (when given) is not the game's."""
        thinking = self.begin_advance(step)
        try:
            action = thinking.policy.act(thinking.state)
        except BaseException:
            self.abandon(thinking)
            raise
        return self.finish_advance(thinking, action)

    def begin_advance(self, step: int | None = None) -> Thinking:
        """Start the policy on move's decision: the caller runs ``policy.act(state)`` of the
        returned :class:`Thinking` and hands the action to :meth:`finish_advance`. Refused as
        :meth:`advance` is, and with :class:`PolicyThinking` while a decision is in progress."""
        self._check_step(step)
        if self.player_on_move() in (None, HUMAN):
            raise LiveError("no policy is on move")
        if self.thinking is not None:
            raise PolicyThinking(f"the {self.player_on_move()} policy is already choosing its decision")
        faction = rules.FACTIONS[self.state.faction_on_move]
        self.thinking = Thinking(self.policies[faction], self.state, len(self.events), self.generation,
                                 time.monotonic())
        return self.thinking

    def finish_advance(self, thinking: Thinking, action) -> Event:
        """Play ``action``, the decision ``thinking`` asked for, unless the game moved on since."""
        self.abandon(thinking)
        if thinking.generation != self.generation or thinking.step != len(self.events):
            raise StaleDecision("the game moved on while the policy chose its decision")
        if isinstance(action, bool) or not isinstance(action, (int, np.integer)):
            player = self.players[rules.FACTIONS[self.state.faction_on_move]]
            raise LiveError(f"the {player} policy gave {type(action).__name__} {shown(action)}, "
                            "not an integer action")
        return self._apply(int(action))

    def abandon(self, thinking: Thinking) -> None:
        """Forget ``thinking`` (its policy failed, or its decision was played or refused)."""
        if self.thinking is thinking:
            self.thinking = None

    def _check_step(self, step) -> None:
        if step is None:
            return
        if isinstance(step, bool) or not isinstance(step, int):
            raise LiveError(f"step must be an integer, got {type(step).__name__}")
        if step != len(self.events):
            raise StaleDecision(f"chosen at decision {shown(step)}, but the game is at decision "
                                f"{len(self.events)}: it has moved on")

    def record_name(self) -> str:
        """The finished game's file name (its saved one, or the one it would have had)."""
        if self.record_path is not None:
            return os.path.basename(self.record_path)
        return f"live-seed{self.seed}.json"

    # -- what the page shows -----------------------------------------------------------------

    def player_on_move(self) -> str | None:
        """The player name of the side on move, or None once the game is over."""
        if self.state.is_terminal():
            return None
        return self.players[rules.FACTIONS[self.state.faction_on_move]]

    def targets(self) -> list[dict]:
        """The legal actions of the unit on move other than skipping: ``{action, hex, kind}``,
        ``kind`` being ``"fire"`` (an enemy stands there) or ``"move"``."""
        state = self.state
        unit = state.unit_on_move
        if unit < 0:
            return []
        out = []
        for action in state.legal_actions():
            if action == 0:
                continue
            hex_index = state.action_hex(unit, action)
            kind = "fire" if state.occupant[hex_index] >= 0 else "move"
            out.append({"action": int(action), "hex": int(hex_index), "kind": kind,
                        "name": self.game.grid.name(hex_index)})
        return out

    def result(self) -> dict | None:
        """Who won and by how much, once the game is over (blue's score decides)."""
        if not self.state.is_terminal():
            return None
        score = self.state.score
        winner = "blue" if score > 0 else "red" if score < 0 else None
        text = f"{winner} wins by {abs(score):g}" if winner else "a draw"
        return {"winner": winner, "margin": abs(score), "text": text, "score": score}

    def score_breakdown(self) -> dict:
        """Where blue's score came from, by the rules' three sources: the cities each faction
        held at every phase end, the strength blue's fire took from red (each point adds one),
        and the strength red's fire took from blue (each point adds the loss penalty). Kept as
        running sums, so that a reply costs the same at any point of a long game."""
        static = self.game.static
        sums = self._sources
        penalty = float(static.loss_penalty)
        return {"cities": sums["cities"], "city_points_each": float(static.city_score_each),
                "red_strength_lost": sums["red_lost"], "red_units_destroyed": sums["red_destroyed"],
                "blue_strength_lost": sums["blue_lost"], "blue_units_destroyed": sums["blue_destroyed"],
                "loss_penalty": penalty, "blue_loss_points": penalty * sums["blue_lost"],
                "score": float(self.state.score)}

    def _count_sources(self, event: Event) -> None:
        """Add one decision to :meth:`score_breakdown`'s sums."""
        sums = self._sources
        fire_points = 0.0
        if event.kind == "fire":
            if self.game.unit_faction[event.target] == rules.RED:
                sums["red_lost"] += event.damage
                sums["red_destroyed"] += int(event.killed)
                fire_points = event.damage
            else:
                sums["blue_lost"] += event.damage
                sums["blue_destroyed"] += int(event.killed)
                fire_points = float(self.game.static.loss_penalty) * event.damage
        sums["cities"] += event.score_delta - fire_points

    def view(self) -> dict:
        """Everything the page shows now, as JSON-ready values."""
        state, step = self.state, len(self.events)
        last = self.events[-1] if self.events else None
        on_move = self.player_on_move()
        human = on_move == HUMAN
        return {
            "frame": frame(state, last, step),
            "step": step, "seed": self.seed,
            "phase": phase_text(state), "score": score_text(state.score), "on_move": on_move_text(state),
            "player_on_move": None if on_move is None else ("human" if human else "ai"),
            "targets": self.targets() if human else [],
            "can_skip": human,
            "log": [f"{describe(self.game, self.events[k], k + 1)} [blue's score {self.events[k].score_delta:+g}]"
                    if self.events[k].score_delta else describe(self.game, self.events[k], k + 1)
                    for k in range(max(0, step - LOG_LINES), step)],  # the last lines only: each reply stays small
            "breakdown": self.score_breakdown(),
            "result": self.result(),
            "record": None if self.record_path is None else os.path.basename(self.record_path),
            "record_error": self.record_error,
            "thinking": None if self.thinking is None else {
                "player": on_move, "seconds": round(time.monotonic() - self.thinking.started, 1)},
        }

    # -- internals -------------------------------------------------------------------------------

    def _apply(self, action: int) -> Event:
        event = self.state.apply_action(action)
        self.events.append(event)
        self._count_sources(event)
        self._finish_if_over()
        return event

    def _finish_if_over(self) -> None:
        if self.state.is_terminal() and self.record is None:
            self.record = record_from_events(self.game, self.events, players=dict(self.players),
                                             info={"seed": self.seed, "game": 0, "source": self.source.describe(),
                                                   "played": "live"})
            try:
                path = self._new_record_path()
                save_record(self.record, path)
            except OSError as exc:  # kept in memory all the same: the page can still download it
                self.record_error = (f"the game could not be saved in {shown(self.records_dir)}: "
                                     f"{exc.strerror or type(exc).__name__}; download it from the page")
            else:
                self.record_path = path

    def _new_record_path(self) -> str:
        """A file name no earlier game has taken: ``live-DATE-TIME-seedS[-k].json``."""
        os.makedirs(self.records_dir, exist_ok=True)
        stem = f"live-{time.strftime('%Y%m%d-%H%M%S')}-seed{self.seed}"
        path, k = os.path.join(self.records_dir, stem + ".json"), 1
        while os.path.exists(path):
            k += 1
            path = os.path.join(self.records_dir, f"{stem}-{k}.json")
        return path


def _check_writable(folder: str) -> None:
    """LiveError (one line) unless a file can be made in ``folder`` (made if missing)."""
    try:
        os.makedirs(folder, exist_ok=True)
        handle, probe = tempfile.mkstemp(prefix=".atlatl-write-check-", dir=folder)
        os.close(handle)
        os.unlink(probe)
    except OSError as exc:
        raise LiveError(f"cannot save games in {shown(folder)}: {exc.strerror or type(exc).__name__}") from None


__all__ = ["HUMAN", "LiveError", "LiveGame", "PolicyThinking", "StaleDecision", "Thinking"]
