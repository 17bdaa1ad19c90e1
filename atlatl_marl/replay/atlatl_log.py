"""Games logged by the Atlatl engine: checked against this engine and turned into records.

Atlatl's server logs a game from one side with ``--blueReplay FILE`` (or ``--redReplay``). The
file is the text ``replayData = [``, then one message a line (a JSON object in single quotes,
then a comma), then ``]``. The first message of each game is ``{"type": "parameters"}`` with the
scenario. Every observation sent to that side follows, from the start of the game to its end,
one per transition. With ``--logActions`` each action message comes before the observation it
led to. An observation holds every unit (``currentStrength``, ``hex``, ``canMove``,
``ineffective``) and the status (``score``, ``phaseCount``, ``onMove``, ``cityOwner``,
``setupMode``, ``isTerminal``).

:func:`import_game` plays the logged game through this engine and compares what Atlatl observed
with what the rules give after every transition: positions, strengths, which units are out,
city owners and the score (as IEEE doubles). It raises
:class:`~atlatl_marl.replay.record.ReplayError` at the first difference, naming the observation.
When the log holds no action messages, each transition is read from what changed between two
observations: a unit on a new hex moved, a unit that lost strength was fired at, and a
transition that changed nothing was a pass.

Two things are read, not replayed:

* **Set-up phases.** Their moves are not replayed. The game starts from where the first
  observation after set-up puts the units.
* **Phase ends.** When the last of a faction's units able to act has acted, this engine ends
  the phase at once, while Atlatl waits for the faction to pass. Positions and strengths are
  still compared at every transition; the score is compared once both engines stand at the
  same phase.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os

from atlatl_marl.engine import Event, Game, GameState, rules
from atlatl_marl.engine.hexgrid import parse_hex_name
from atlatl_marl.engine.rules import FACTIONS, SKIP
from atlatl_marl.engine.scenario import MAX_PHASES, ScenarioError, scenario_from_dict
from atlatl_marl.files import StrictJSONError, display_name, flag_field, read_bytes, read_head, shown, strict_loads
from atlatl_marl.replay.record import ReplayError, record_from_events

#: First text of an Atlatl log file.
LOG_PREFIX = "replayData = ["
#: Largest log file read (logs are untrusted input): Atlatl logs every observation in full, a
#: few kB each, so a long game of a big map is tens of MB.
MAX_LOG_BYTES = 256 * 1024 * 1024


def is_atlatl_log(path: str | os.PathLike) -> bool:
    """Whether the file starts like an Atlatl game log (and not like a JSON record)."""
    head = read_head(path, len(LOG_PREFIX) + 64)  # b"" for a FIFO or a device: it never blocks
    return head.lstrip().startswith(LOG_PREFIX.encode())


def read_log(path: str | os.PathLike) -> list[dict]:
    """The messages of an Atlatl log file, in order; one-line :class:`ReplayError` on any problem."""
    name = display_name(path)
    try:
        text = read_bytes(path, MAX_LOG_BYTES, ReplayError).decode("utf-8")
    except UnicodeDecodeError:
        raise ReplayError(f"{name}: not an Atlatl game log (not UTF-8 text)") from None
    lines = text.splitlines()
    first = next((i for i, line in enumerate(lines) if line.strip()), None)
    if first is None or lines[first].strip() != LOG_PREFIX:
        raise ReplayError(f"{name}: not an Atlatl game log (expected it to start with '{LOG_PREFIX}')")
    messages = []
    for number, line in enumerate(lines[first + 1:], start=first + 2):
        line = line.strip()
        if not line:
            continue
        if line == "]":
            break
        if not (line.startswith("'") and line.endswith("',")):
            raise ReplayError(f"{name}: line {number} is not a quoted message followed by a comma")
        try:
            message = strict_loads(line[1:-2])
        except StrictJSONError as exc:
            raise ReplayError(f"{name}: line {number} is not a JSON message ({exc})") from None
        except (json.JSONDecodeError, RecursionError):
            raise ReplayError(f"{name}: line {number} is not a JSON message") from None
        if not isinstance(message, dict) or not isinstance(message.get("type"), str):
            raise ReplayError(f"{name}: line {number} is not a message (no 'type')")
        messages.append(message)
    else:
        raise ReplayError(f"{name}: the log ends without its closing ']' (cut short?)")
    return messages


def split_games(messages: list[dict], name: str = "log") -> list[tuple[dict, list[dict]]]:
    """``(scenario, messages)`` for each game of a log: everything after each parameters message."""
    games: list[tuple[dict, list[dict]]] = []
    for message in messages:
        if message["type"] == "parameters":
            scenario = message.get("parameters")
            if not isinstance(scenario, dict):
                raise ReplayError(f"{name}: a parameters message without a scenario")
            games.append((scenario, []))
        elif message["type"] in ("observation", "action"):
            if not games:
                raise ReplayError(f"{name}: a {message['type']} message before the game's parameters")
            games[-1][1].append(message)
    if not games:
        raise ReplayError(f"{name}: no game in the log (no parameters message)")
    return games


# --- Reading observations ---------------------------------------------------------------------

@dataclasses.dataclass
class _Seen:
    """One observation, reduced to what is compared (units by index into the unit list)."""

    number: int  # 1-based position among the game's observations
    hexes: list[int]  # -1 when out (ineffective) or off the map
    strength: list[float]
    can_move: list[bool]
    score: float
    phases: int
    on_move: int
    setup: bool
    over: bool
    owners: dict[int, int]


def _flag(value, where: str) -> bool:
    """A JSON boolean or null (false); a string such as ``"false"`` is refused."""
    return flag_field(value, where, ReplayError)


def _real(value, where: str, high: float) -> float:
    """A finite JSON number of at most ``high`` (Atlatl logs a destroyed unit's strength below 0)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value > high:
        raise ReplayError(f"{where}: expected a finite number of at most {high:g}, got {shown(value)}")
    return float(value)


def _observation(message: dict, number: int, unit_index: dict[str, int], game: Game, name: str) -> _Seen:
    where = f"{name}: observation {number}"
    obs = message.get("observation")
    if not isinstance(obs, dict) or not isinstance(obs.get("units"), list) or not isinstance(obs.get("status"), dict):
        raise ReplayError(f"{where} has no 'units' list and 'status' object")
    n = len(unit_index)
    hexes, strength, can_move = [-1] * n, [0.0] * n, [False] * n
    seen = set()
    for j, u in enumerate(obs["units"]):
        field = f"{where}: units[{j}]"
        if not isinstance(u, dict) or not isinstance(u.get("faction"), str) or not isinstance(u.get("longName"), str):
            raise ReplayError(f"{field}: a unit without a faction and longName")
        k = unit_index.get(f"{u['faction']} {u['longName']}")
        if k is None:
            raise ReplayError(f"{field}: {shown(u['faction'] + ' ' + u['longName'])} is not a unit of the scenario")
        if "currentStrength" not in u:
            raise ReplayError(f"{field}: the unit lacks currentStrength")
        value = _real(u["currentStrength"], f"{field}.currentStrength", rules.FULL_STRENGTH)
        out = _flag(u.get("ineffective"), f"{field}.ineffective")
        where_hex = u.get("hex")
        if where_hex == "fog":
            raise ReplayError(f"{where}: fog of war hides unit {k}; only logs without fog can be checked")
        if where_hex is not None and not isinstance(where_hex, str):
            raise ReplayError(f"{field}.hex: expected a hex name or null, got {shown(where_hex)}")
        seen.add(k)
        strength[k] = value
        can_move[k] = _flag(u.get("canMove"), f"{field}.canMove")
        if not out and where_hex is not None:
            hexes[k] = _hex_index(where_hex, game, where)
    if len(seen) != n:
        raise ReplayError(f"{where}: {n - len(seen)} unit(s) of the scenario are missing")
    status = obs["status"]
    for key in ("score", "phaseCount", "onMove"):
        if key not in status:
            raise ReplayError(f"{where}: the status lacks score, phaseCount or onMove")
    score = status["score"]
    if isinstance(score, bool) or not isinstance(score, (int, float)) or not math.isfinite(score):
        raise ReplayError(f"{where}: status.score: expected a number, got {shown(score)}")
    phases = status["phaseCount"]
    if isinstance(phases, bool) or not isinstance(phases, int) or not 0 <= phases <= MAX_PHASES:
        raise ReplayError(f"{where}: status.phaseCount: expected an integer in 0..{MAX_PHASES}, got {shown(phases)}")
    if status["onMove"] not in FACTIONS:
        raise ReplayError(f"{where}: status.onMove: expected blue or red, got {shown(status['onMove'])}")
    owners_doc = status.get("cityOwner") or {}
    if not isinstance(owners_doc, dict):
        raise ReplayError(f"{where}: status.cityOwner: expected an object, got {shown(owners_doc)}")
    owners = {_hex_index(h, game, where): _owner(o, where) for h, o in owners_doc.items()}
    return _Seen(number, hexes, strength, can_move, float(score), phases, FACTIONS.index(status["onMove"]),
                 _flag(status.get("setupMode"), f"{where}: status.setupMode"),
                 _flag(status.get("isTerminal"), f"{where}: status.isTerminal"), owners)


def _hex_index(name, game: Game, where: str) -> int:
    try:
        col, row = parse_hex_name(name)
    except ValueError as exc:
        raise ReplayError(f"{where}: {exc}") from None
    if not (0 <= col < game.width and 0 <= row < game.height):
        raise ReplayError(f"{where}: {shown(name)} is not on the map")
    return game.grid.index(col, row)


def _owner(owner, where: str) -> int:
    if owner == "neutral":
        return rules.NEUTRAL
    if owner in FACTIONS:
        return FACTIONS.index(owner)
    raise ReplayError(f"{where}: city owner {shown(owner)} is not blue, red or neutral")


# --- Replaying ----------------------------------------------------------------------------------

def import_game(scenario_doc: dict, messages: list[dict], name: str = "log", game_number: int = 0):
    """Play a logged game through the rules, checking every observation; return ``(record, checked)``.

    ``record`` is this project's game record (see :mod:`atlatl_marl.replay.record`), ready for the
    viewer; ``checked`` counts the observations compared.
    """
    label = f"{name} game {game_number}"
    try:
        scenario = scenario_from_dict(scenario_doc, name=label)
    except ScenarioError as exc:
        raise ReplayError(str(exc)) from None
    unit_index = {}
    for k, u in enumerate(scenario_doc.get("units") or []):
        unit_index[f"{u.get('faction')} {u.get('longName')}"] = k
    if len(unit_index) != len(scenario.units):
        raise ReplayError(f"{label}: two units share a faction and longName; Atlatl could not tell them apart")
    probe = Game(scenario)
    steps: list[tuple[dict | None, _Seen]] = []  # (action message before it, observation)
    pending = None
    for message in messages:
        if message["type"] == "action":
            pending = message.get("action")
        else:
            steps.append((pending, _observation(message, len(steps) + 1, unit_index, probe, label)))
            pending = None
    start = next((i for i, (_, seen) in enumerate(steps) if not seen.setup), None)
    if start is None:
        raise ReplayError(f"{label}: no observation after the set-up phases")
    first = steps[start][1]
    if first.phases != 0 or first.score != 0.0:
        raise ReplayError(f"{label}: the log starts in the middle of a game (observation {first.number})")
    # Set-up may have moved units: the game starts where the first observation after it has them,
    # checked as a scenario is (one unit a hex, on terrain it may stand on, effective strength).
    placed = dict(scenario_doc, units=[
        dict(u, hex=probe.grid.name(first.hexes[k]) if first.hexes[k] >= 0 else None, ineffective=first.hexes[k] < 0)
        for k, u in enumerate(scenario_doc["units"])])
    try:
        start_scenario = scenario_from_dict(placed, name=f"{label}: the start of observation {first.number}")
    except ScenarioError as exc:
        raise ReplayError(str(exc)) from None
    game = Game(dataclasses.replace(start_scenario, name=scenario.name))
    state = game.new_initial_state()
    events: list[Event] = []
    _compare(state, first, label, same_phase=True)
    for k in range(start + 1, len(steps)):
        action, seen = steps[k]
        before = steps[k - 1][1]
        kind, unit, target_hex = _transition(action, before, seen, state, unit_index, label)
        if kind == "pass":
            while not state.is_terminal() and state.phases_complete <= before.phases:
                events.append(state.apply_action(SKIP))
        else:
            _act(state, unit, target_hex, kind, before, events, label)
        _compare(state, seen, label, same_phase=state.phases_complete == seen.phases)
    last = steps[-1][1]
    if not last.over:
        raise ReplayError(f"{label}: the log ends before the game does (observation {last.number})")
    if not state.is_terminal() or state.score != last.score:
        raise ReplayError(f"{label}: the game ends with score {last.score!r} in Atlatl, {state.score!r} here")
    record = record_from_events(game, events, players={"blue": "atlatl log", "red": "atlatl log"},
                                info={"source": f"Atlatl log {name}", "game": game_number})
    return record, len(steps) - start


def _transition(action, before: _Seen, seen: _Seen, state: GameState, unit_index: dict[str, int], label: str):
    """``(kind, unit, target hex)`` of the transition from ``before`` to ``seen``."""
    where = f"{label}: observation {seen.number}"
    if isinstance(action, dict):
        try:
            if action["type"] == "pass":
                return "pass", -1, -1
            if action["type"] == "move":
                return "move", unit_index[action["mover"]], _hex_index(action["destination"], state.game, where)
            if action["type"] == "fire":
                target = unit_index[action["target"]]
                return "fire", unit_index[action["source"]], before.hexes[target]
        except (KeyError, TypeError):
            pass
        raise ReplayError(f"{where}: the action before it is not a pass, move or fire of known units")
    moved = [u for u in range(len(seen.hexes)) if before.hexes[u] >= 0 and seen.hexes[u] >= 0
             and seen.hexes[u] != before.hexes[u]]
    hit = [u for u in range(len(seen.hexes)) if before.hexes[u] >= 0 and seen.strength[u] != before.strength[u]]
    if len(moved) == 1 and not hit:
        return "move", moved[0], seen.hexes[moved[0]]
    if len(hit) == 1 and not moved:
        target = hit[0]
        return "fire", _shooter(target, before, seen, state, where), before.hexes[target]
    if not moved and not hit:
        return "pass", -1, -1
    raise ReplayError(f"{where}: cannot tell one move or fire from what changed "
                      f"({len(moved)} unit(s) moved, {len(hit)} lost strength)")


def _shooter(target: int, before: _Seen, seen: _Seen, state: GameState, where: str) -> int:
    """The unit that fired at ``target``: one that could, whose hit matches the strength lost.

    ``state`` stands where ``before`` does (compared at the last transition), so the rules'
    own ``fire_targets`` says who had ``target`` in range.
    """
    game = state.game
    candidates = []
    for u in range(len(before.hexes)):
        if before.hexes[u] < 0 or not before.can_move[u] or game.unit_faction[u] != before.on_move:
            continue
        if target not in state.fire_targets(u):
            continue
        hit = rules.fire_damage(before.strength[u], game.unit_type[u], game.unit_type[target],
                                game.terrain[before.hexes[target]])
        if before.strength[target] - hit == seen.strength[target]:
            candidates.append(u)
    if not candidates:
        raise ReplayError(f"{where}: no unit could have dealt the {before.strength[target] - seen.strength[target]!r} "
                          f"strength unit {target} lost")
    if seen.phases == before.phases:  # the phase goes on: the shooter is the one that may no longer act
        done = [u for u in candidates if not seen.can_move[u]]
        if done:
            return done[0]
    return candidates[0]  # the phase ended: every candidate leaves the same game


def _act(state: GameState, unit: int, target_hex: int, kind: str, before: _Seen, events: list, label: str):
    where = f"{label}: observation {before.number + 1}"
    who = f"{FACTIONS[state.game.unit_faction[unit]]} unit {unit}"
    while state.unit_on_move != unit:
        if state.is_terminal() or state.phases_complete > before.phases:
            raise ReplayError(f"{where}: Atlatl's {who} acts ({kind}), but this engine has no such "
                              f"action left in phase {before.phases + 1}")
        events.append(state.apply_action(SKIP))
    action = state.action_towards(unit, target_hex)
    mask = state.legal_action_mask()
    if action < 0 or not mask[action]:
        raise ReplayError(f"{where}: Atlatl's {who} does a {kind} this engine does not allow")
    event = state.apply_action(action)
    if event.kind != kind:
        raise ReplayError(f"{where}: Atlatl's {who} does a {kind}; the same hex gives a {event.kind} here")
    events.append(event)


def _compare(state: GameState, seen: _Seen, label: str, same_phase: bool) -> None:
    where = f"{label}: observation {seen.number}"
    if state.phases_complete < seen.phases:
        raise ReplayError(f"{where}: Atlatl has completed {seen.phases} phases, this engine {state.phases_complete}")
    for u in range(len(seen.hexes)):
        here = int(state.unit_hex[u]) if state.unit_alive[u] else -1
        if here != seen.hexes[u]:
            raise ReplayError(f"{where}: unit {u} is at {_place(state.game, seen.hexes[u])} in Atlatl, "
                              f"at {_place(state.game, here)} here")
        if here >= 0 and float(state.unit_strength[u]) != seen.strength[u]:
            raise ReplayError(f"{where}: unit {u} has strength {seen.strength[u]!r} in Atlatl, "
                              f"{float(state.unit_strength[u])!r} here")
    if same_phase:  # cities and score only once both engines stand at the same phase end
        for h, owner in seen.owners.items():
            if int(state.city_owner[h]) != owner:
                raise ReplayError(f"{where}: the city at {_place(state.game, h)} is "
                                  f"{_owner_name(owner)}'s in Atlatl, {_owner_name(int(state.city_owner[h]))}'s here")
        if state.score != seen.score:
            raise ReplayError(f"{where}: the score is {seen.score!r} in Atlatl, {state.score!r} here")


def _place(game: Game, hex_index: int) -> str:
    return "no hex (out)" if hex_index < 0 else game.grid.name(hex_index)


def _owner_name(owner: int) -> str:
    return "nobody" if owner == rules.NEUTRAL else FACTIONS[owner]


def import_log(path: str | os.PathLike, game_number: int = 0):
    """Read an Atlatl log file and check game ``game_number`` of it; return ``(record, checked)``."""
    name = display_name(path)
    games = split_games(read_log(path), name)
    if not 0 <= game_number < len(games):
        raise ReplayError(f"{name}: there is no game {game_number} (the log holds {len(games)})")
    scenario_doc, messages = games[game_number]
    return import_game(scenario_doc, messages, name, game_number)


__all__ = ["LOG_PREFIX", "is_atlatl_log", "read_log", "split_games", "import_game", "import_log"]
