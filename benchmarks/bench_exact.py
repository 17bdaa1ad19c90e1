"""The exact solver's figures: the optimum against Pass-Agg, its played mean, time and memory.

``generated``: the games of ``atlatl pit --size L --games N --seed S`` (game ``i`` is
``start_game``'s, its board and generator). Each board is solved exactly (the expected final
score of blue's best response to Pass-Agg), then the game is played by ``best-response`` against
Pass-Agg from the game's generator, as ``atlatl pit --blue best-response --red pass-agg`` plays
it. The games are taken grouped by the board's static part (map, roster, scoring) so that one
table serves every board of a group (their positions mean the same); the figures do not depend
on the order. ``--cold`` gives each board its own empty table instead: the per-board time and
memory. While it runs, ``--out`` holds the boards solved so far (``"partial": true``), so a
killed run keeps them.

``files``: each scenario file solved from a cold table within ``--seconds``; the optimum and,
where it solved, its played mean over ``--games`` games of seed ``--seed``.

``gaps``: each side's Pass-Agg against the minimax value (both best responses and the value).

``players``: other players' gaps to the optimum on the same games, paired game by game: each
``atlatl pit --blue SPEC --red pass-agg --size L --games N --seed S --scores FILE`` beside a
``generated`` file of the same games (their size, seed and count are checked).

``minimax``: the minimax value of each file by this solver (``opponent=optimal``) and by the
Atlatl engine's own ``server/solver.py`` (``minimax(game, alphaBeta=True)``, run in a
subprocess with a time limit), with the time of both.

Seconds are wall time of the solve alone; memory is the table's bound, the bytes of the
positions it holds, and the process's peak resident memory (``ru_maxrss``).

    python benchmarks/bench_exact.py generated --size 3 --games 10000 --seed 2026 --out FILE
    python benchmarks/bench_exact.py generated --size 4 --games 100 --seed 2026 --cold --seconds 3600 --out FILE
    python benchmarks/bench_exact.py files --dir tests/data/scenarios --seconds 600 --games 1000 --out FILE
    python benchmarks/bench_exact.py minimax --atlatl ATLATL_DIR --seconds 600 FILE.scn ... --out FILE
    python benchmarks/bench_exact.py gaps --cpu-seconds 120 FILE.scn ... --out FILE
    python benchmarks/bench_exact.py players --optimum GENERATED.json SCORES.json ... --out FILE
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from atlatl_marl.engine.game import Game  # noqa: E402
from atlatl_marl.engine.scenario import load_scenario  # noqa: E402
from atlatl_marl.engine.source import ScenarioSource  # noqa: E402
from atlatl_marl.files import atomic_write_json, read_json_file  # noqa: E402
from atlatl_marl.play.games import play_game, start_game  # noqa: E402
from policies.search.exact import BestResponse, ExactSolver, entry_bytes  # noqa: E402
from policies.pass_agg import PassAgg  # noqa: E402


def peak_mib() -> float:
    """This process's peak resident memory (VmHWM: unlike ``ru_maxrss`` it starts afresh at exec)."""
    try:
        with open("/proc/self/status") as handle:
            for line in handle:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def warm_up(game: Game, opponent: str) -> None:
    """Load the solver's compiled code for this game's types (from numba's cache, or compiled
    now): seconds the first time, which no solve's time should count."""
    ExactSolver(game, opponent=opponent, memory_mb=1).solve(game.new_initial_state(), nodes=1)


def static_key(game: Game) -> tuple:
    return tuple(x.tobytes() if isinstance(x, np.ndarray) else x for x in game.static)


def summary(values) -> dict:
    a = np.asarray(values, dtype=float)
    return {"mean": float(a.mean()), "sem": float(a.std(ddof=1) / math.sqrt(a.size)) if a.size > 1 else 0.0,
            "games": int(a.size)}


def board_row(i: int, game: Game, sol, stored_before: int) -> dict:
    per_entry = entry_bytes(game.num_units, int(game.city_hexes.shape[0]))
    return {"game": i, "units": game.num_units, "exact": sol.exact, "value": sol.value, "low": sol.low,
            "high": sol.high, "seconds": sol.seconds, "cpu_seconds": sol.cpu_seconds, "nodes": sol.nodes, "positions": sol.stored - stored_before,
            "positions_bytes": (sol.stored - stored_before) * per_entry, "evictions": sol.evictions,
            "table_bytes": sol.table_bytes, "peak_mib": peak_mib()}


def run_generated(args) -> dict:
    source = ScenarioSource.of(size=args.size)
    indices = [int(i) for i in args.indices.split(",")] if args.indices else \
        list(range(args.first, args.first + args.games))
    groups: dict = {}
    boards = set()
    for i in indices:  # drawing a board costs microseconds: group first, play in groups
        game, _ = start_game(source, args.seed, i)
        groups.setdefault(static_key(game), []).append(i)
        boards.add((static_key(game), tuple(u.hex for u in game.scenario.units)))
    rows = {}
    warm_up(start_game(source, args.seed, indices[0])[0], "pass-agg")
    started = time.perf_counter()
    for members in groups.values():
        blue = BestResponse(memory=args.memory, seconds=None)
        red = PassAgg()
        for i in members:
            game, rng = start_game(source, args.seed, i)
            state = game.new_initial_state()
            if args.cold:
                blue._solver = None
            solver = blue.solver_for(state)
            before = solver.table.stats[1] if not args.cold else 0
            sol = solver.solve(state, seconds=args.seconds, cpu_seconds=args.cpu_seconds)
            row = board_row(i, game, sol, int(before))
            if sol.exact and not args.no_play:
                blue.reset(rng)
                red.reset(rng)
                row["played"] = play_game(game.new_initial_state(), blue, red).score
            rows[i] = row
            if args.verbose:
                print(json.dumps(row), flush=True)
            if args.out:  # the boards so far, so that a killed run keeps them
                atomic_write_json(args.out, {"command": "generated", "partial": True, "size": args.size,
                                             "seed": args.seed, "cold": args.cold, "memory_mb": args.memory,
                                             "cpu_seconds_limit": args.cpu_seconds, "rows": list(rows.values())})
    ordered = [rows[i] for i in indices]
    solved = [r for r in ordered if r["exact"]]
    out = {"command": "generated", "size": args.size, "seed": args.seed, "first": args.first, "games": len(indices),
           "cold": args.cold, "memory_mb": args.memory, "seconds_limit": args.seconds,
           "cpu_seconds_limit": args.cpu_seconds,
           "boards": len(boards), "static_groups": len(groups),
           "solved": len(solved), "wall_s": time.perf_counter() - started, "peak_mib": peak_mib()}
    if solved:
        out["optimum"] = summary([r["value"] for r in solved])
        if "played" in solved[0]:
            out["played"] = summary([r["played"] for r in solved])
            diff = np.array([r["played"] - r["value"] for r in solved])
            out["played_minus_optimum"] = summary(diff)
        for field in ("seconds", "cpu_seconds"):
            secs = np.array([r[field] for r in solved])
            out[field + "_per_board"] = {"mean": float(secs.mean()), "median": float(np.median(secs)),
                                         "max": float(secs.max()), "total": float(secs.sum())}
        pos = np.array([r["positions_bytes"] for r in solved])
        out["positions_mib_per_board"] = {"mean": float(pos.mean()) / 2 ** 20, "max": float(pos.max()) / 2 ** 20}
    out["rows"] = ordered
    return out


def run_files(args) -> dict:
    names = sorted(f for f in os.listdir(args.dir) if f.endswith(".scn"))
    results = []
    for name in names:
        path = os.path.join(args.dir, name)
        try:
            game = Game(load_scenario(path))
        except ValueError as exc:  # a file this engine does not model (say, a terrain it lacks)
            results.append({"file": name, "error": str(exc)})
            print(json.dumps(results[-1]), flush=True)
            continue
        warm_up(game, args.opponent)
        solver = ExactSolver(game, opponent=args.opponent, memory_mb=args.memory)
        sol = solver.solve(game.new_initial_state(), seconds=args.seconds, cpu_seconds=args.cpu_seconds)
        row = {"file": name, "units": game.num_units, "hexes": game.grid.size, "max_phases": game.max_phases,
               **{k: v for k, v in board_row(0, game, sol, 0).items() if k != "game"}}
        if sol.exact and args.games and args.opponent != "optimal":
            blue = BestResponse(opponent=args.opponent, memory=args.memory)
            blue._solver = solver
            red = PassAgg()
            scores = []
            source = ScenarioSource.of(scenario=path)
            for i in range(args.games):
                g, rng = start_game(source, args.seed, i)
                blue.reset(rng)
                red.reset(rng)
                scores.append(play_game(g.new_initial_state(), blue, red).score)
            row["played"] = summary(scores)
        results.append(row)
        print(json.dumps(row), flush=True)
    return {"command": "files", "opponent": args.opponent, "seconds_limit": args.seconds,
            "cpu_seconds_limit": args.cpu_seconds, "memory_mb": args.memory,
            "games": args.games, "seed": args.seed, "results": results}


ATLATL_SOLVE = r"""
import json, os, sys, time
server = os.path.join(sys.argv[1], "server")
sys.path.insert(0, server)
import solver as atlatl_solver
from game import Game, statePlusParamHashKey
scenario = json.load(open(sys.argv[2]))
game = Game(scenario)
out = sys.stdout
sys.stdout = open(os.devnull, "w")  # its progress lines
start = time.perf_counter()
cpu = time.process_time()
memo = atlatl_solver.minimax(game, alphaBeta=True)
seconds = time.perf_counter() - start
cpu = time.process_time() - cpu
value = memo[statePlusParamHashKey(game.initial_state(), scenario)]
sys.stdout = out
peak = [int(line.split()[1]) / 1024 for line in open("/proc/self/status") if line.startswith("VmHWM:")]
print(json.dumps({"value": value, "seconds": seconds, "cpu_seconds": cpu, "positions": len(memo), "peak_mib": peak[0]}))
"""


def run_minimax(args) -> dict:
    results = []
    for path in args.files:
        game = Game(load_scenario(path))
        warm_up(game, "optimal")
        solver = ExactSolver(game, opponent="optimal", memory_mb=args.memory)
        sol = solver.solve(game.new_initial_state(), seconds=args.seconds, cpu_seconds=args.cpu_seconds)
        row = {"file": os.path.basename(path), "units": game.num_units,
               "ours": {k: v for k, v in board_row(0, game, sol, 0).items() if k != "game"}}
        if args.atlatl:
            try:
                done = subprocess.run([sys.executable, "-c", ATLATL_SOLVE, args.atlatl, path], capture_output=True,
                                      text=True, timeout=args.atlatl_seconds)
                lines = done.stdout.strip().splitlines()
                row["atlatl"] = json.loads(lines[-1]) if done.returncode == 0 and lines else \
                    {"error": (done.stderr.strip().splitlines() or ["?"])[-1]}
            except subprocess.TimeoutExpired:
                row["atlatl"] = {"timeout_s": args.atlatl_seconds}
            a = row["atlatl"]
            if "value" in a and sol.exact:
                row["equal"] = a["value"] == sol.value
                row["speed_ratio"] = a["seconds"] / max(sol.seconds, 1e-9)
                row["cpu_speed_ratio"] = a["cpu_seconds"] / max(sol.cpu_seconds, 1e-9)
        results.append(row)
        print(json.dumps(row), flush=True)
    return {"command": "minimax", "seconds_limit": args.seconds, "cpu_seconds_limit": args.cpu_seconds, "atlatl_seconds_limit": args.atlatl_seconds,
            "results": results}


def run_gaps(args) -> dict:
    """Each side's Pass-Agg against the minimax value: the value, blue's best response to red's
    Pass-Agg (what red's Pass-Agg concedes) and red's best response to blue's Pass-Agg (the
    least blue's Pass-Agg can be held to)."""
    from atlatl_marl.engine.rules import BLUE, RED

    results = []
    for path in args.files:
        game = Game(load_scenario(path))
        state = game.new_initial_state()
        row = {"file": os.path.basename(path)}
        for name, opponent, me in (("minimax", "optimal", BLUE), ("blue_best_vs_red_pass_agg", "pass-agg", BLUE),
                                   ("red_best_vs_blue_pass_agg", "pass-agg", RED)):
            warm_up(game, opponent)
            sol = ExactSolver(game, me=me, opponent=opponent, memory_mb=args.memory).solve(
                state, seconds=args.seconds, cpu_seconds=args.cpu_seconds)
            row[name] = sol.value if sol.exact else [sol.low, sol.high]
            row[name + "_cpu_s"] = sol.cpu_seconds
        results.append(row)
        print(json.dumps(row), flush=True)
    return {"command": "gaps", "results": results}


#: The largest JSON file ``players`` reads (a 10,000-game ``generated`` file is about 1 MB).
MAX_RESULT_BYTES = 256 << 20


def _games_of(path: str, what: str) -> dict:
    data = read_json_file(path, MAX_RESULT_BYTES, what, SystemExit)
    if not isinstance(data, dict):
        raise SystemExit(f"{path}: not a JSON {what}")
    return data


def run_players(args) -> dict:
    """Each ``--scores`` file's mean and its gap to the optimum of the same games, paired."""
    exact = _games_of(args.optimum, "generated result")
    try:  # rows as objects, or (in the committed files) as lists under "columns"
        columns = exact.get("columns")
        rows = [dict(zip(columns, row)) if columns else row for row in exact["rows"]]
        games = [int(row["game"]) for row in rows]
        solved = all(row["exact"] for row in rows)
        size, seed = int(exact["size"]), int(exact["seed"])
    except (KeyError, ValueError, TypeError, IndexError, AttributeError):
        raise SystemExit(f"{args.optimum}: not a result of bench_exact.py generated") from None
    if exact.get("partial") or not solved or games != list(range(len(games))) or len(games) < 2:
        raise SystemExit(f"{args.optimum}: its games, from the first on, must all be solved exactly to pair with them")
    optimum = np.array([row["value"] for row in rows], np.float64)  # an exact row's value is its number
    results = []
    for path in args.scores:
        played = _games_of(path, "scores file")
        try:
            scores = np.array(played["scores"], np.float64)
            same = played["scenario"] == f"L={size}" and int(played["seed"]) == seed and played["red"] == "pass-agg"
            blue = str(played["blue"])
        except (KeyError, ValueError, TypeError):
            raise SystemExit(f"{path}: not a file of atlatl pit --scores") from None
        if not same or scores.shape != optimum.shape:
            raise SystemExit(f"{path}: not the games of {args.optimum} (L = {size}, seed {seed}, {len(optimum)} "
                             f"games, red pass-agg)")
        gap = scores - optimum
        n = len(gap)
        row = {"blue": blue, "games": n, "mean": float(scores.mean()), "sem": float(scores.std(ddof=1) / math.sqrt(n)),
               "gap": float(gap.mean()), "gap_sem": float(gap.std(ddof=1) / math.sqrt(n)),
               "gap_share": float(gap.mean() / optimum.mean()), "scores_file": os.path.basename(path)}
        results.append(row)
        print(f"{blue}: {row['mean']:+.2f} +- {row['sem']:.2f}, gap {row['gap']:+.2f} +- {row['gap_sem']:.2f} "
              f"(paired, {100 * row['gap_share']:+.1f}%)", flush=True)
    return {"command": "players", "optimum_file": os.path.basename(args.optimum), "size": size, "seed": seed,
            "games": len(optimum), "optimum": float(optimum.mean()),
            "optimum_sem": float(optimum.std(ddof=1) / math.sqrt(len(optimum))), "players": results}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    g = sub.add_parser("generated")
    g.add_argument("--size", type=int, default=3)
    g.add_argument("--games", type=int, default=10000)
    g.add_argument("--first", type=int, default=0)
    g.add_argument("--indices", default=None, help="these games only (comma-separated), instead of --first/--games")
    g.add_argument("--seed", type=int, default=2026)
    g.add_argument("--memory", type=float, default=1024.0, help="the table's bound in MiB")
    g.add_argument("--seconds", type=float, default=None, help="a time limit per board")
    g.add_argument("--cold", action="store_true", help="an empty table for every board")
    g.add_argument("--no-play", action="store_true", help="solve only")
    g.add_argument("--verbose", action="store_true")
    f = sub.add_parser("files")
    f.add_argument("--dir", default="tests/data/scenarios")
    f.add_argument("--opponent", default="pass-agg")
    f.add_argument("--seconds", type=float, default=600.0)
    f.add_argument("--memory", type=float, default=2048.0)
    f.add_argument("--games", type=int, default=1000)
    f.add_argument("--seed", type=int, default=2026)
    m = sub.add_parser("minimax")
    m.add_argument("files", nargs="+")
    m.add_argument("--atlatl", default=None, help="an Atlatl checkout (its server/ folder is imported)")
    m.add_argument("--seconds", type=float, default=600.0)
    m.add_argument("--atlatl-seconds", type=float, default=600.0)
    m.add_argument("--memory", type=float, default=2048.0)
    gp = sub.add_parser("gaps")
    gp.add_argument("files", nargs="+")
    gp.add_argument("--seconds", type=float, default=None)
    gp.add_argument("--memory", type=float, default=512.0)
    pl = sub.add_parser("players")
    pl.add_argument("scores", nargs="+", help="files of atlatl pit --scores on the optimum's games")
    pl.add_argument("--optimum", required=True, help="a bench_exact.py generated result of the same games")
    for p in (g, f, m, gp, pl):
        p.add_argument("--out", default=None)
        p.add_argument("--cpu-seconds", type=float, default=None,
                       help="a limit in this process's CPU time per board (the machine's load left out)")
    args = parser.parse_args(argv)
    result = {"generated": run_generated, "files": run_files, "minimax": run_minimax,
              "gaps": run_gaps, "players": run_players}[args.command](args)
    if args.out:
        atomic_write_json(args.out, result)
    else:
        print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
