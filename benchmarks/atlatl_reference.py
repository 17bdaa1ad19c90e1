"""Reference figures from the public Atlatl engine, played by its own AIs.

Drives a checkout of the Atlatl engine (its ``server/`` folder) without its websocket server:
each game is a ``game.Game`` of Atlatl, and the two players are Atlatl's AI objects, fed the
same JSON messages its game server sends (the scenario's parameters, then after every action an
observation to blue and one to red; the player on move answers with an action). All randomness
is Atlatl's (Python's ``random`` module), seeded once a game from ``(seed, cell, game index)``,
so a cell is reproducible and can be resumed game by game.

Players: ``passive``, ``shootback``, ``pass-agg``, ``random`` (Atlatl's random actor) and
``mcts:N`` (Atlatl's ``ai/mcts.py`` with ``max_rollouts = N``). As published, that AI stores
``uct_search``'s result in an attribute and then pops from an action queue it never filled, so it
raises on its first move. ``mcts:N`` plays its evident intent: the merit constant is the one the
AI computes from the scenario's score range (it reads the parameters message itself); when the
faction is on move with an empty queue, ``mctsearch.uct_search`` is run from the observation and
its best action sequence is queued; the faction plays from the queue while it is on move, and
the queue is cleared whenever the other faction is on move.

Boards: ``L3``..``L12`` are the paper's generated L x L boards (one city, Pass-Agg's paper
settings: ``maxPhases = 4 L``, ``cityScore = 24``, ``lossPenalty = -1``, unit counts drawn from
``[round_half_up(L/2), L]``). Atlatl's own generator (``scenario.clear_square_factory``) refuses
boards under 4 x 4, so the boards are drawn here with the same calls in the same order;
``check-generator`` shows that they are Atlatl's boards, draw for draw, at L = 4..12. Any other
board name is a ``.scn`` file (a path, or a name looked up in ``--scenarios`` and in the
checkout's ``server/scenarios``).

A cell is ``BLUE/RED@BOARD`` (``passive/pass-agg@L5``, ``mcts:100/pass-agg@2v1-5x5``). Figures
are blue's final score: mean, standard deviation, standard error and games. They are written to
``--out`` (JSON) after every ``--save-every`` games; a rerun with the same seed continues each
cell from where it stopped (or, given more ``--games``, plays on) and reuses finished cells.

Needs a Python with the packages Atlatl's modules import at load time (``psutil``,
``websockets``); the project itself is not imported.

    python benchmarks/atlatl_reference.py --atlatl ATLATL_DIR play --games 3000 \\
        --out benchmarks/atlatl_reference.json passive/pass-agg@L5 pass-agg/shootback@L5
    python benchmarks/atlatl_reference.py --atlatl ATLATL_DIR play --preset ais --only '*@L5' --games 3000 --out FILE
    python benchmarks/atlatl_reference.py --atlatl ATLATL_DIR time-search --size 5 --rollouts 1000
    python benchmarks/atlatl_reference.py --atlatl ATLATL_DIR check-generator
"""

from __future__ import annotations

import argparse
import fnmatch
import hashlib
import importlib
import json
import math
import os
import random
import sys
import time

#: Atlatl's files whose behaviour the figures depend on (hashed into the output).
ATLATL_FILES = ("game.py", "map.py", "unit.py", "status.py", "combat.py", "mobility.py",
                "mctsearch.py", "scenario.py", "ai/passive.py", "ai/shootback.py", "ai/pass_agg.py",
                "ai/random_actor.py", "ai/mcts.py")
PLAYERS = ("passive", "shootback", "pass-agg", "random", "mcts:N")
#: Atlatl's (blue side, red side) pairs, drawn uniformly.
SIDES = (("north", "south"), ("south", "north"), ("east", "west"), ("west", "east"))


def preset_cells(name: str) -> list[str]:
    """Named cell lists: ``ais`` is passive and shootback against Pass-Agg and the random actor."""
    if name == "ais":
        cells = []
        for level in (3, 5, 8):
            for ai in ("passive", "shootback"):
                for other in ("pass-agg", "random"):
                    cells.append(f"{ai}/{other}@L{level}")
                    cells.append(f"{other}/{ai}@L{level}")
        return cells
    if name == "check":
        return ["pass-agg/pass-agg@L5", "random/pass-agg@L5"]
    raise SystemExit(f"error: unknown preset {name!r} (known: ais, check)")


class Atlatl:
    """The modules of one Atlatl checkout, imported from its ``server/`` folder."""

    def __init__(self, root: str):
        server = os.path.join(root, "server")
        if not os.path.isfile(os.path.join(server, "game.py")):
            raise SystemExit(f"error: {root!r} is not an Atlatl checkout (no server/game.py)")
        self.root = root
        self.server = server
        sys.path.insert(0, server)
        try:
            self.game = importlib.import_module("game")
            self.map = importlib.import_module("map")
            self.unit = importlib.import_module("unit")
            self.mctsearch = importlib.import_module("mctsearch")
            self.ais = {name: importlib.import_module(module).AI for name, module in (
                ("passive", "ai.passive"), ("shootback", "ai.shootback"), ("pass-agg", "ai.pass_agg"),
                ("random", "ai.random_actor"), ("mcts", "ai.mcts"))}
        except ImportError as exc:
            raise SystemExit(f"error: cannot import Atlatl's modules ({exc}); "
                             "this Python needs the packages they import (psutil, websockets)") from None

    def skip_forced_passes(self) -> None:
        """A variant, not Atlatl as published: wherever a pass is the only legal action (units
        that may still act but have no move or fire target), apply it at once, as this project's
        engine ends such a phase itself. Games play out alike; only the search's tree loses the
        one-action nodes. For explaining a difference in the search, not as a reference."""
        base = self.game.Game

        class SkipForcedPasses(base):
            def transition(self, state, action):
                state = base.transition(self, state, action)
                while not state["status"]["isTerminal"] and len(base.legal_actions(self, state)) == 1:
                    state = base.transition(self, state, {"type": "pass"})
                return state

        self.game.Game = SkipForcedPasses

    def fingerprint(self) -> str:
        digest = hashlib.sha256()
        for name in ATLATL_FILES:
            with open(os.path.join(self.server, name), "rb") as handle:
                digest.update(name.encode() + b"\0" + handle.read() + b"\0")
        return digest.hexdigest()[:16]


# --- boards ---------------------------------------------------------------------------------

def zone_hex_ids(size: int, zone: str) -> list[str]:
    """A start zone's hexes in Atlatl's order (columns outer, rows inner)."""
    lo, hi = size // 2 - 1, size // 2 + 1
    cols, rows = range(size), range(size)
    if zone == "north":
        rows = range(0, lo + 1)
    elif zone == "south":
        rows = range(hi, size)
    elif zone == "west":
        cols = range(0, lo + 1)
    elif zone == "east":
        cols = range(hi, size)
    elif zone == "ns-middle":
        rows = range(size // 2, size // 2 + 1)
    elif zone == "ew-middle":
        cols = range(size // 2, size // 2 + 1)
    else:
        raise ValueError(zone)
    return [f"hex-{c}-{r}" for c in cols for r in rows]


def generated_board(atlatl: Atlatl, size: int) -> dict:
    """The paper's L x L board, drawn from ``random`` with the calls of Atlatl's generator."""
    map_data = atlatl.map.MapData()
    map_data.createHexGrid(size, size)
    unit_data = atlatl.unit.UnitData()
    low = int(math.floor(size / 2 + 0.5))
    blue_side, red_side = random.choice(SIDES)
    counts = {}
    for faction, side in (("blue", blue_side), ("red", red_side)):
        zone = zone_hex_ids(size, side)
        counts[faction] = random.randint(low, size)
        for k in range(counts[faction]):
            hex_id = random.choice(zone)
            zone.remove(hex_id)
            atlatl.unit.Unit({"hex": hex_id, "type": "infantry", "longName": str(k), "faction": faction,
                              "currentStrength": 100}, unit_data, map_data)
    if counts["blue"] < counts["red"]:
        city_zone = blue_side
    elif counts["red"] < counts["blue"]:
        city_zone = red_side
    else:
        city_zone = "ns-middle" if blue_side in ("north", "south") else "ew-middle"
    map_data.hexIndex[random.choice(zone_hex_ids(size, city_zone))].terrain = "urban"
    scenario = {"map": map_data.toPortable(), "units": unit_data.toPortable(),
                "score": {"maxPhases": 4 * size, "lossPenalty": -1, "cityScore": 24}}
    scenario["map"]["fogOfWar"] = False
    return scenario


def board_source(atlatl: Atlatl, board: str, scenario_dirs: list[str]):
    """A function returning the scenario of the next game (drawing from ``random`` if generated)."""
    if board.startswith("L") and board[1:].isdigit():
        size = int(board[1:])
        if not 3 <= size <= 25:
            raise SystemExit(f"error: generated boards are L3..L25, got {board!r}")
        return lambda: generated_board(atlatl, size)
    candidates = [board] + [os.path.join(d, board + ext) for d in scenario_dirs for ext in ("", ".scn")]
    for path in candidates:
        if os.path.isfile(path):
            with open(path) as handle:
                scenario = json.load(handle)
            return lambda: scenario
    raise SystemExit(f"error: no board {board!r} (neither L<size> nor a .scn file in {scenario_dirs})")


# --- players --------------------------------------------------------------------------------

class MctsPlayer:
    """Atlatl's ``ai/mcts.py`` as it evidently means to play (see the module's docstring)."""

    def __init__(self, atlatl: Atlatl, role: str, rollouts: int, game_ref: list):
        self.atlatl = atlatl
        self.role = role
        self.rollouts = rollouts
        self.ai = atlatl.ais["mcts"](role, {"max_rollouts": rollouts, "debug": False})
        self.game_ref = game_ref
        self.queue: list = []
        self.searches = 0
        self.search_seconds = 0.0

    def process(self, message: str):
        msg = json.loads(message)
        if msg["type"] == "parameters":
            return self.ai.process(message)  # the AI's own merit constant from the score range
        if msg["type"] != "observation":
            return None
        obs = msg["observation"]
        if obs["status"]["onMove"] != self.role:
            self.queue = []
        if obs["status"]["isTerminal"] or obs["status"]["onMove"] != self.role:
            return None
        if not self.queue:
            start = time.process_time()
            self.queue = self.atlatl.mctsearch.uct_search(
                self.game_ref[0], merit_const=self.ai.merit_constant, max_rollouts=self.rollouts,
                init_state=obs, debug=False)
            self.search_seconds += time.process_time() - start
            self.searches += 1
        return json.dumps({"type": "action", "action": self.queue.pop(0)})


def parse_player(name: str) -> tuple[str, int]:
    if name.startswith("mcts:"):
        count = name[5:]
        if not count.isdigit() or int(count) < 1:
            raise SystemExit(f"error: mcts needs a rollout count >= 1 (mcts:N), got {name!r}")
        return "mcts", int(count)
    if name not in PLAYERS:
        raise SystemExit(f"error: unknown player {name!r} (known: {', '.join(PLAYERS)})")
    return name, 0


def make_player(atlatl: Atlatl, name: str, role: str, game_ref: list):
    kind, rollouts = parse_player(name)
    if kind == "mcts":
        return MctsPlayer(atlatl, role, rollouts, game_ref)
    return atlatl.ais[kind](role, {})


def play_game(atlatl: Atlatl, scenario: dict, blue: str, red: str) -> tuple[float, dict]:
    """One game as Atlatl's game server runs it; returns blue's final score and counters."""
    game = atlatl.game.Game(scenario)
    game_ref = [game]
    players = {"blue": make_player(atlatl, blue, "blue", game_ref),
               "red": make_player(atlatl, red, "red", game_ref)}
    parameters = json.dumps({"type": "parameters", "parameters": game.parameters()})
    for role, player in players.items():
        answer = json.loads(player.process(parameters))
        if answer != {"type": "role-request", "role": role}:
            raise RuntimeError(f"{role} answered the parameters with {answer}")
    state = game.initial_state()
    decisions = 0
    while True:
        action = None
        for role in ("blue", "red"):
            answer = players[role].process(json.dumps(
                {"type": "observation", "observation": game.observation(state, role)}))
            if answer is not None:
                if role != game.on_move(state) or action is not None:
                    raise RuntimeError(f"{role} answered out of turn")
                action = json.loads(answer)["action"]
        if game.is_terminal(state):
            break
        if action is None:
            raise RuntimeError(f"{game.on_move(state)} did not answer")
        state = game.transition(state, action)
        decisions += 1
    info = {"decisions": decisions}
    for role, player in players.items():
        if isinstance(player, MctsPlayer):
            info[f"{role}_searches"] = player.searches
            info[f"{role}_search_s"] = player.search_seconds
    return float(game.score(state)), info


def game_seed(seed: int, cell: str, index: int) -> str:
    return f"{seed}:{cell}:{index}"


def parse_cell(cell: str) -> tuple[str, str, str]:
    try:
        pair, board = cell.split("@")
        blue, red = pair.split("/")
    except ValueError:
        raise SystemExit(f"error: a cell is BLUE/RED@BOARD (e.g. passive/pass-agg@L5), got {cell!r}") from None
    parse_player(blue)
    parse_player(red)
    return blue, red, board


# --- results --------------------------------------------------------------------------------

def summary(entry: dict) -> dict:
    n, total, squares = entry["games"], entry["sum"], entry["sum_sq"]
    mean = total / n if n else float("nan")
    var = max(squares - n * mean * mean, 0.0) / (n - 1) if n > 1 else float("nan")
    sd = math.sqrt(var) if n > 1 else float("nan")
    return {"mean": mean, "sd": sd, "sem": sd / math.sqrt(n) if n > 1 else float("nan")}


def load_results(path: str) -> dict:
    if not os.path.exists(path):
        return {"cells": {}}
    with open(path) as handle:
        data = json.load(handle)
    if "cells" not in data:
        raise SystemExit(f"error: {path} is not a results file of this script (no 'cells')")
    return data


def save_results(path: str, data: dict) -> None:
    tmp = path + ".part"
    with open(tmp, "w") as handle:
        json.dump(data, handle, indent=1, sort_keys=True)
        handle.write("\n")
    os.replace(tmp, path)


def run_cells(atlatl: Atlatl, cells: list[str], games: int, seed: int, out: str | None,
              scenario_dirs: list[str], save_every: int, overwrite: bool, variant: str | None = None) -> dict:
    data = load_results(out) if out else {"cells": {}}
    if data["cells"] and data.get("variant") != variant:
        raise SystemExit(f"error: {out} holds games of variant {data.get('variant')}, not {variant}: "
                         "use another --out")
    if variant:
        data["variant"] = variant
    data["atlatl_fingerprint"] = atlatl.fingerprint()
    for cell in cells:
        blue, red, board = parse_cell(cell)
        source = board_source(atlatl, board, scenario_dirs)
        entry = data["cells"].get(cell)
        if entry is not None and entry["seed"] != seed:
            if not overwrite:
                raise SystemExit(f"error: {out} has {cell} with seed {entry['seed']}, not {seed}; "
                                 "pass --overwrite to replace it")
            entry = None
        if entry is None:
            entry = {"seed": seed, "target_games": games, "games": 0, "sum": 0.0, "sum_sq": 0.0,
                     "min": None, "max": None, "cpu_s": 0.0, "decisions": 0}
            data["cells"][cell] = entry
        # game i of a cell is the same game whatever the count asked for: a larger --games goes on
        entry["target_games"] = max(entry["target_games"], games)
        if entry["games"] >= games:
            print(f"{cell}: done ({entry['games']} games), mean {entry['mean']:.2f} +- {entry['sem']:.2f}",
                  flush=True)
            continue
        start = time.process_time()
        last_print = time.monotonic()
        for index in range(entry["games"], games):
            random.seed(game_seed(seed, cell, index))
            score, info = play_game(atlatl, source(), blue, red)
            entry["games"] += 1
            entry["sum"] += score
            entry["sum_sq"] += score * score
            entry["min"] = score if entry["min"] is None else min(entry["min"], score)
            entry["max"] = score if entry["max"] is None else max(entry["max"], score)
            entry["decisions"] += info["decisions"]
            for key in ("blue_searches", "blue_search_s", "red_searches", "red_search_s"):
                if key in info:
                    entry[key] = entry.get(key, 0) + info[key]
            done = entry["games"]
            if done % save_every == 0 or done == games:
                entry["cpu_s"] += time.process_time() - start
                start = time.process_time()
                entry.update(summary(entry))
                if out:
                    save_results(out, data)
            if time.monotonic() - last_print > 30 or done == games:
                last_print = time.monotonic()
                s = summary(entry)
                print(f"{cell}: {done}/{games} games, mean {s['mean']:.2f} +- {s['sem']:.2f}", flush=True)
    return data


# --- search timing --------------------------------------------------------------------------

def merit_constant(scenario: dict) -> float:
    """The merit constant Atlatl's mcts AI derives from a scenario's score range."""
    cities = sum(1 for h in scenario["map"]["hexes"] if h["terrain"] == "urban")
    score = scenario["score"]
    city_term = (cities > 0) * score["cityScore"] * score["maxPhases"]
    red = sum(u["currentStrength"] for u in scenario["units"] if u["faction"] == "red")
    blue = sum(u["currentStrength"] for u in scenario["units"] if u["faction"] == "blue")
    return ((red + city_term) - (score["lossPenalty"] * blue - city_term)) / math.sqrt(2)


def time_uct_search(atlatl_dir: str, size: int = 5, rollouts: int = 1000, boards: int = 5,
                    seed: int = 2024) -> dict:
    """Atlatl's ``uct_search`` from the start of generated boards: rollouts per CPU second.

    Board ``k`` is drawn after ``random.seed(f"{seed}:time:{k}")``; the search runs ``rollouts``
    random rollouts at the root with the mcts AI's merit constant, timed with
    ``time.process_time`` (the clock Atlatl's mcts AI reports with). Returns the total and each
    board's rollouts/s.
    """
    atlatl = Atlatl(atlatl_dir)
    per_board, total_s = [], 0.0
    for k in range(boards):
        random.seed(f"{seed}:time:{k}")
        scenario = generated_board(atlatl, size)
        game = atlatl.game.Game(scenario)
        state = game.initial_state()
        start = time.process_time()
        seq = atlatl.mctsearch.uct_search(game, merit_const=merit_constant(scenario), max_rollouts=rollouts,
                                          init_state=state, debug=False)
        seconds = time.process_time() - start
        if not seq:
            raise RuntimeError("uct_search returned no action")
        total_s += seconds
        per_board.append(rollouts / seconds)
    return {"size": size, "rollouts": rollouts, "boards": boards, "seed": seed,
            "rollouts_per_s": boards * rollouts / total_s, "per_board": per_board, "cpu_s": total_s}


# --- generator check ------------------------------------------------------------------------

def check_generator(atlatl: Atlatl, levels, boards: int) -> int:
    """Compare ``generated_board`` with Atlatl's ``clear_square_factory`` board for board."""
    scenario_mod = importlib.import_module("scenario")
    bad = 0
    for size in levels:
        for k in range(boards):
            seed = f"check:{size}:{k}"
            theirs = scenario_mod.clear_square_factory(size=size, min_units=int(math.floor(size / 2 + 0.5)),
                                                       max_units=size, num_cities=1, scenarioSeed=seed,
                                                       max_phases=4 * size)()
            random.seed(seed)
            ours = generated_board(atlatl, size)
            if json.dumps(ours, sort_keys=True) != json.dumps(theirs, sort_keys=True):
                bad += 1
                print(f"L{size} board {k}: differs")
        print(f"L{size}: {boards} boards compared", flush=True)
    print("generator: identical to Atlatl's" if not bad else f"generator: {bad} boards differ")
    return 1 if bad else 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--atlatl", required=True, metavar="DIR", help="root of an Atlatl checkout (holds server/)")
    sub = parser.add_subparsers(dest="command", required=True)
    play = sub.add_parser("play", help="play cells and write their figures")
    play.add_argument("cells", nargs="*", help="BLUE/RED@BOARD, e.g. shootback/pass-agg@L5")
    play.add_argument("--preset", action="append", default=[], help="named cell list: ais, check")
    play.add_argument("--only", nargs="+", metavar="PATTERN", help="keep only the cells matching these shell patterns")
    play.add_argument("--games", type=int, default=3000, help="games a cell (default 3000)")
    play.add_argument("--seed", type=int, default=2024)
    play.add_argument("--out", help="JSON results file (resumed if it exists)")
    play.add_argument("--scenarios", action="append", default=[], help="folder of .scn files")
    play.add_argument("--save-every", type=int, default=50, help="write the results every N games")
    play.add_argument("--overwrite", action="store_true", help="replace cells played with another seed")
    play.add_argument("--skip-forced-passes", action="store_true",
                      help="a variant, not Atlatl as published: apply a pass at once where it is the only legal "
                           "action (as this project's engine does); recorded in --out")
    timing = sub.add_parser("time-search", help="uct_search rollouts/s from the start of generated boards")
    timing.add_argument("--size", type=int, default=5)
    timing.add_argument("--rollouts", type=int, default=1000)
    timing.add_argument("--boards", type=int, default=5)
    timing.add_argument("--seed", type=int, default=2024)
    check = sub.add_parser("check-generator", help="compare the boards with Atlatl's own generator")
    check.add_argument("--levels", type=int, nargs="+", default=list(range(4, 13)))
    check.add_argument("--boards", type=int, default=200)
    args = parser.parse_args(argv)

    if args.command == "time-search":
        print(json.dumps(time_uct_search(args.atlatl, args.size, args.rollouts, args.boards, args.seed)))
        return 0
    atlatl = Atlatl(args.atlatl)
    if args.command == "check-generator":
        return check_generator(atlatl, args.levels, args.boards)
    cells = list(args.cells)
    for name in args.preset:
        cells += preset_cells(name)
    if args.only:
        cells = [c for c in cells if any(fnmatch.fnmatchcase(c, p) for p in args.only)]
    if not cells:
        parser.error("play needs cells or --preset (and --only patterns that match some)")
    if args.games < 2 or args.save_every < 1:
        parser.error("--games must be at least 2 and --save-every at least 1")
    dirs = args.scenarios + [os.path.join(atlatl.server, "scenarios")]
    variant = None
    if args.skip_forced_passes:
        atlatl.skip_forced_passes()
        variant = "skip-forced-passes"
    data = run_cells(atlatl, cells, args.games, args.seed, args.out, dirs, args.save_every, args.overwrite,
                     variant)
    print("\n| cell | games | mean | sd | sem |\n|---|---|---|---|---|")
    for cell in cells:
        e = data["cells"][cell]
        print(f"| {cell} | {e['games']} | {e['mean']:.2f} | {e['sd']:.2f} | {e['sem']:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
