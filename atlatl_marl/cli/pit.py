"""``atlatl pit``: play two policies head-to-head and report blue's mean score."""

from __future__ import annotations

import json
import os
import sys

from atlatl_marl.cli.options import add_scenario_group, positive_int, scenario_source, within
from atlatl_marl.errors import UsageError
from atlatl_marl.play.pit import MAX_GAMES, MAX_WORKERS
from policies import policy_names

#: Largest --seed: a 256-bit seed (78 digits) fits the records, which hold at most
#: MAX_JSON_INT_DIGITS (100) digits an integer; a longer seed wrote records replay refused.
MAX_SEED = 2**256 - 1

HELP = "play two policies head-to-head and report blue's mean score"


DESCRIPTION = ("Play N games of BLUE against RED and print blue's mean score, its standard "
               "error and spread, wins/draws/losses and speed. Game i of seed S is the same "
               "game whatever the worker count. Policies (`atlatl policies` lists their options): "
               + ", ".join(policy_names()))


def add_options(p) -> None:
    p.add_argument("--blue", default="pass-agg", help="blue's policy spec, e.g. flat-mc:rollouts=16 (a strong search) or model:PATH")
    p.add_argument("--red", default="pass-agg", help="red's policy spec")
    add_scenario_group(p)
    p.add_argument("--games", "-n", type=within(int, 1, MAX_GAMES), default=1000,
                   help=f"number of games (at most {MAX_GAMES:,}: their scores are kept in memory)")
    p.add_argument("--seed", type=within(int, None, MAX_SEED), default=0, help="seed of the whole run")
    p.add_argument("--workers", "-j", type=within(int, 1, MAX_WORKERS), default=1,
                   help=f"processes to play in, at most {MAX_WORKERS} (the same scores whatever it is); with a model, each "
                        "process loads its own copy and plays its share of the games in batches")
    p.add_argument("--batch", type=positive_int, default=256,
                   help="games played in lockstep when a policy answers in batches (dqn:PATH): one "
                        "forward pass for all of them, in each of the --workers processes")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument("--no-progress", action="store_true", help="no progress bar even on a terminal")
    p.add_argument("--record", metavar="DIR",
                   help="also save every game as DIR/game-NNNNNN.json (see `atlatl replay`); a folder "
                        "that already holds game records is refused")
    p.add_argument("--scores", metavar="FILE",
                   help="also write the summary with blue's score in every game, in game order, as JSON "
                        "(two players scored on the same games and seed can then be compared game by game, "
                        "paired); an existing FILE is refused")
    p.add_argument("--overwrite", action="store_true",
                   help="with --record: remove the game records already in DIR first; with --scores: replace FILE")


def run(args) -> int:
    from atlatl_marl.play.batched import pit_specs

    source = scenario_source(args)
    if args.record and not args.overwrite:  # before the games are played, not after
        from atlatl_marl.replay.recording import refuse_used_folder

        try:
            refuse_used_folder(args.record)
        except FileExistsError as exc:
            raise UsageError(f"{exc}: choose another --record folder, or add --overwrite to replace them") from None
    if args.record:  # a folder that cannot be written, or too small, before any game is played
        from atlatl_marl.replay.recording import check_room

        try:
            check_room(args.record, args.blue, args.red, source, args.games, seed=args.seed)
        except OSError as exc:
            raise UsageError(f"cannot record games in {args.record}: {exc.strerror or exc}") from None
        except ValueError as exc:  # a bad policy name
            raise UsageError(str(exc)) from None
    if args.scores and not args.overwrite and os.path.lexists(args.scores):  # before the games, not after
        raise UsageError(f"{args.scores} exists: choose another --scores file, or add --overwrite to replace it")
    progress = False if args.no_progress or args.json else None
    try:
        result = pit_specs(args.blue, args.red, source, args.games, seed=args.seed, workers=args.workers,
                           batch=args.batch, progress=progress)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.record:
        from atlatl_marl.replay.recording import record_pit_games

        try:
            paths = record_pit_games(args.record, args.blue, args.red, source, args.games, seed=args.seed,
                                     overwrite=args.overwrite)
        except OSError as exc:
            raise UsageError(f"cannot record games in {args.record}: {exc.strerror or exc}") from None
        # on stderr, so that --json's stdout stays one JSON object
        print(f"atlatl pit: recorded {len(paths)} game(s) in {args.record} ({paths[0].name} .. {paths[-1].name}; "
              f"atlatl replay {paths[0]} -o game.html draws one)", file=sys.stderr)
    summary = result.summary()
    if args.scores:
        from atlatl_marl.files import atomic_write_json

        try:
            atomic_write_json(args.scores, {**summary, "scores": result.scores.tolist()}, indent=None)
        except (OSError, ValueError) as exc:
            raise UsageError(f"cannot write the scores to {args.scores}: {getattr(exc, 'strerror', None) or exc}") \
                from None
    if args.json:
        try:
            print(json.dumps(summary, allow_nan=False))  # strict JSON: no Infinity or NaN
        except ValueError:
            raise UsageError("the result is not finite (a score overflowed): nothing to print as JSON") from None
        return 0
    print(f"{summary['blue']} (blue) vs {summary['red']} (red) on {summary['scenario']}, "
          f"{summary['games']} games, seed {summary['seed']}")
    print(f"  mean score (blue's side) {summary['mean']:+.3f}  standard error {summary['sem']:.3f}  "
          f"std {summary['std']:.3f}  min {summary['min']:+.3f}  max {summary['max']:+.3f}")
    print(f"  blue wins {summary['blue_wins']}  draws {summary['draws']}  red wins {summary['red_wins']}")
    print(f"  {summary['games_per_s']:.1f} games/s, {summary['decisions_per_s']:.0f} decisions/s "
          f"on {summary['workers']} worker(s), {summary['seconds']:.2f} s")
    return 0
