"""How soon the searches stop: seconds from Ctrl-C (SIGINT) to exit of long commands whose
work is a compiled search, and the seconds one ``mcts:ms=T`` search takes on the largest
scenario the loader accepts (32 x 32, 512 units, 1,000 phases).

Each command is started, left to run until it has used ``--into`` CPU seconds (past its imports,
inside its first search), sent SIGINT, and waited for at most ``--guard`` seconds (then killed:
the figure is printed as ``> guard``). The timed searches run in this process, on one thread,
after a warm-up search on a small board compiles the kernels.

    python benchmarks/bench_stopping.py                 # both parts
    python benchmarks/bench_stopping.py --part signal --guard 30
    python benchmarks/bench_stopping.py --part ms --ms 1 1000
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

COMMANDS = {
    "pit mcts:rollouts=1000000": ["pit", "--size", "8", "--blue", "mcts:rollouts=1000000", "--red", "pass-agg",
                                  "--games", "4", "--no-progress"],
    "pit flat-mc:rollouts=1000000": ["pit", "--size", "8", "--blue", "flat-mc:rollouts=1000000", "--red",
                                     "pass-agg", "--games", "4", "--no-progress"],
    "pit mcts:ms=600000": ["pit", "--size", "8", "--blue", "mcts:ms=600000", "--red", "pass-agg", "--games", "4",
                           "--no-progress"],
    "league --workers 1": ["league", "--size", "8", "--policies", "mcts:rollouts=1000000,flat-mc:rollouts=1000000",
                           "--games", "2",
                           "--workers", "1", "--no-progress", "--out", "{tmp}/league"],
    "train --teacher flat-mc": ["train", "--size", "8", "--teacher", "flat-mc:rollouts=1000000",
                                "--teacher-workers", "1", "--no-progress", "--no-tensorboard", "--threads", "1",
                                "--out", "{tmp}/run"],
}


def cpu_seconds(pid: int) -> float:
    """CPU seconds of ``pid`` and its children (from /proc)."""
    total = 0.0
    pids = [pid]
    try:
        pids += [int(p) for p in open(f"/proc/{pid}/task/{pid}/children").read().split()]
    except OSError:
        pass
    for p in pids:
        try:
            fields = open(f"/proc/{p}/stat").read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return total


def seconds_to_stop(argv: list[str], into: float, guard: float) -> tuple[float | None, int | None, str]:
    with tempfile.TemporaryDirectory() as tmp:
        argv = [a.replace("{tmp}", tmp) for a in argv]
        proc = subprocess.Popen([sys.executable, "-m", "atlatl_marl", *argv], stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True, cwd=tmp, env=dict(os.environ, PYTHONPATH=ROOT))
        try:
            while proc.poll() is None and cpu_seconds(proc.pid) < into:
                time.sleep(0.05)
            if proc.poll() is not None:
                return None, proc.returncode, proc.stderr.read()[-300:]
            proc.send_signal(signal.SIGINT)
            sent = time.monotonic()
            try:
                proc.wait(guard)
                return time.monotonic() - sent, proc.returncode, proc.stderr.read()[-200:]
            except subprocess.TimeoutExpired:
                return None, None, f"still running {guard:g} s after SIGINT"
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


def largest_scenario():
    """32 x 32 clear hexes, 256 infantry a side in the top and bottom eight rows, 1,000 phases."""
    from atlatl_marl.engine import rules
    from atlatl_marl.engine.scenario import MAX_MAP_SIDE, MAX_PHASES, Scenario, UnitSpec

    side = MAX_MAP_SIDE
    units = []
    for k in range(side * 8):
        units.append(UnitSpec(rules.INFANTRY, rules.BLUE, rules.FULL_STRENGTH, k, f"blue {k}"))
    for k in range(side * 8):
        units.append(UnitSpec(rules.INFANTRY, rules.RED, rules.FULL_STRENGTH, side * side - 1 - k, f"red {k}"))
    terrain = [rules.CLEAR] * (side * side)
    terrain[side * side // 2 + side // 2] = rules.URBAN
    return Scenario(side, side, tuple(terrain), tuple(units), max_phases=MAX_PHASES, name="largest")


def time_searches(budgets_ms: list[float], repeats: int) -> list[dict]:
    from atlatl_marl.engine.game import Game
    from atlatl_marl.engine.scenario import generate
    from policies import make_policy

    warm = Game(generate(4, 0)).new_initial_state()
    make_policy("mcts:ms=5", seed=0).search(warm)
    make_policy("mcts:rollouts=20", seed=0).search(warm)
    state = Game(largest_scenario()).new_initial_state()
    rows = []
    for ms in budgets_ms:
        policy = make_policy(f"mcts:ms={ms:g}", seed=0)
        for _ in range(repeats):
            started = time.perf_counter()
            policy.search(state)
            rows.append({"ms": ms, "seconds": time.perf_counter() - started, "rollouts": policy.rollouts_run})
            print(f"mcts:ms={ms:g} on 32 x 32, 512 units, 1,000 phases: {rows[-1]['seconds']:.3f} s "
                  f"({policy.rollouts_run} play-outs finished so far)", flush=True)
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--part", choices=["signal", "ms", "both"], default="both")
    parser.add_argument("--commands", nargs="*", default=list(COMMANDS), help="which commands (their names)")
    parser.add_argument("--into", type=float, default=6.0, help="CPU seconds before SIGINT")
    parser.add_argument("--guard", type=float, default=30.0, help="seconds to wait after SIGINT")
    parser.add_argument("--ms", type=float, nargs="*", default=[1, 1000])
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--json", help="write the figures here")
    args = parser.parse_args(argv)
    out = {"load_before": os.getloadavg()[0]}
    if args.part in ("signal", "both"):
        out["signal"] = []
        for name in args.commands:
            seconds, rc, tail = seconds_to_stop(COMMANDS[name], args.into, args.guard)
            shown = f"> {args.guard:g}" if seconds is None else f"{seconds:.2f}"
            print(f"{name}: {shown} s from SIGINT to exit (exit {rc}) {tail.strip().splitlines()[-1:] if tail else ''}",
                  flush=True)
            out["signal"].append({"command": name, "seconds": seconds, "rc": rc})
    if args.part in ("ms", "both"):
        out["ms"] = time_searches(args.ms, args.repeats)
    out["load_after"] = os.getloadavg()[0]
    print(f"load average (1 min): {out['load_before']:.2f} before, {out['load_after']:.2f} after")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
