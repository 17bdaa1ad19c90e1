"""The ``atlatl`` command line.

Each subcommand lives in its own module, which provides ``add_parser(subparsers)`` and keeps
heavy imports (torch, matplotlib) inside its handler, so ``atlatl pit`` starts quickly.
A handler returns the process exit status.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys

from atlatl_marl import __version__
from atlatl_marl.engine.scenario import ScenarioError
from atlatl_marl.cli.help_format import DefaultsHelpFormatter
from policies import is_model_name

#: Modules contributing subcommands, in the order ``--help`` lists them.
SUBCOMMAND_MODULES = (
    "atlatl_marl.cli",  # pit (below)
    "atlatl_marl.replay.record",
    "atlatl_marl.learn.train",
    "atlatl_marl.sweep",
)


class CommandError(Exception):
    """A user error: printed as one line, exit status 2."""


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _board_size(text: str) -> int:
    value = int(text)
    if value < 3:
        raise argparse.ArgumentTypeError(f"the generator needs L >= 3, got {value}")
    return value


def add_scenario_arguments(parser: argparse.ArgumentParser, required: bool = True) -> None:
    """``--size L`` (the paper's generated boards) or ``--scenario FILE`` (an Atlatl .scn)."""
    group = parser.add_mutually_exclusive_group(required=required)
    group.add_argument("--size", "-L", type=_board_size, metavar="L",
                       help="play the paper's generated L x L scenarios (a fresh one each game)")
    group.add_argument("--scenario", metavar="FILE", help="play one Atlatl .scn scenario file")


def scenario_source(args):
    from atlatl_marl.play import ScenarioSource
    from atlatl_marl.engine.scenario import load_scenario

    if args.scenario is not None:
        return ScenarioSource(scenario=load_scenario(args.scenario))
    return ScenarioSource(size=args.size)


def add_parser(subparsers) -> None:
    from policies import policy_names

    names = ", ".join(policy_names())
    p = subparsers.add_parser(
        "pit", help="play two policies head-to-head and report blue's mean score",
        description="Play N games of BLUE against RED and print blue's mean score, its standard "
                    "error and spread, wins/draws/losses and speed. Game i of seed S is the same "
                    "game whatever the worker count. Policies: " + names,
        formatter_class=DefaultsHelpFormatter)
    p.add_argument("--blue", default="pass-agg", help="blue's policy")
    p.add_argument("--red", default="pass-agg", help="red's policy")
    add_scenario_arguments(p)
    p.add_argument("--games", "-n", type=_positive_int, default=1000, help="number of games")
    p.add_argument("--seed", type=int, default=0, help="seed of the whole run")
    p.add_argument("--workers", "-j", type=_positive_int, default=1, help="processes to play in")
    p.add_argument("--batch", type=_positive_int, default=256,
                   help="games played in lockstep when a policy answers in batches (dqn:PATH): one "
                        "forward pass for all of them; such runs use one process")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument("--no-progress", action="store_true", help="no progress bar even on a terminal")
    p.add_argument("--record", metavar="DIR",
                   help="also save every game as DIR/game-NNNNNN.json (see `atlatl replay`)")
    p.set_defaults(func=run_pit)


def run_pit(args) -> int:
    from atlatl_marl.play import pit

    source = scenario_source(args)
    progress = False if args.no_progress or args.json else None
    try:
        if is_model_name(args.blue) or is_model_name(args.red):
            from atlatl_marl.play.batched import pit_batched

            result = pit_batched(args.blue, args.red, source, args.games, seed=args.seed, batch=args.batch,
                                 progress=progress)
        else:
            result = pit(args.blue, args.red, source, args.games, seed=args.seed, workers=args.workers,
                         progress=progress)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    if args.record:
        from atlatl_marl.replay.record import record_pit_games

        try:
            record_pit_games(args.record, args.blue, args.red, source, args.games, seed=args.seed)
        except OSError as exc:
            raise CommandError(f"cannot record games in {args.record}: {exc.strerror or exc}") from None
    summary = result.summary()
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"{summary['blue']} (blue) vs {summary['red']} (red) on {summary['scenario']}, "
          f"{summary['games']} games, seed {summary['seed']}")
    print(f"  mean score (blue's side) {summary['mean']:+.3f}  sem {summary['sem']:.3f}  "
          f"std {summary['std']:.3f}  min {summary['min']:+.3f}  max {summary['max']:+.3f}")
    print(f"  blue wins {summary['blue_wins']}  draws {summary['draws']}  red wins {summary['red_wins']}")
    print(f"  {summary['games_per_s']:.1f} games/s, {summary['decisions_per_s']:.0f} decisions/s "
          f"on {summary['workers']} worker(s), {summary['seconds']:.2f} s")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="atlatl",
        description="Atlatl hex wargame toolkit: pit policies head-to-head, train agents, replay games.")
    parser.add_argument("--version", action="version", version=f"atlatl-marl {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.startswith("atlatl_marl"):
                continue  # a subcommand this checkout does not have
            raise
        adder = getattr(module, "add_parser", None)
        if adder is not None:
            adder(subparsers)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (CommandError, ScenarioError) as exc:
        print(f"atlatl {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"atlatl {args.command}: interrupted", file=sys.stderr)
        return 130
