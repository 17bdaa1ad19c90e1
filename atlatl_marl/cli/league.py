"""``atlatl league``: every policy against every other on both sides, a matrix and a ranking."""

from __future__ import annotations

from atlatl_marl.cli.options import add_scenario_group, within
from atlatl_marl.errors import UsageError
from atlatl_marl.cli.pit import MAX_SEED
from atlatl_marl.play.pit import MAX_GAMES, MAX_WORKERS

HELP = "play every ordered pair of policies and rank them (matrix, ratings, heatmap)"
DESCRIPTION = ("Play each policy as blue against each as red (itself included), every cell the games "
               "`atlatl pit` plays for that pair with the same --games and --seed. Writes to --out: "
               "matrix.csv / matrix.json (blue's mean and standard error per pair), ranking.csv and "
               "league.md (mean margin over the field with its SEM, Bradley-Terry ratings with 95% "
               "intervals) and heatmap.png. Re-running continues a killed league and reuses cells made "
               "with the same settings; adding a policy plays only the new pairs. Specs as for "
               "`atlatl pit` (`atlatl policies` lists them); options after a spec's colon continue "
               "it, e.g. --policies pass-agg,mcts:rollouts=300,rollout=pass-agg,random.")


def add_options(p) -> None:
    p.add_argument("--policies", metavar="SPECS",
                   help="comma-separated policy specs (at least two), e.g. pass-agg,random,flat-mc:rollouts=16")
    p.add_argument("--policy", action="append", default=[], metavar="SPEC",
                   help="one more policy spec (repeatable; for specs whose paths hold commas)")
    add_scenario_group(p)
    p.add_argument("--games", "-n", type=within(int, 1, MAX_GAMES), default=1000, help="games a pair")
    p.add_argument("--seed", type=within(int, 0, MAX_SEED), default=0, help="seed of every cell (as `atlatl pit --seed`)")
    p.add_argument("--out", required=True, help="the league's folder")
    p.add_argument("--workers", "-j", type=within(int, 1, MAX_WORKERS), default=1,
                   help=f"cells played at once (local processes), at most {MAX_WORKERS}")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="where cells run: local processes, or a Ray cluster (the 'ray' extra)")
    p.add_argument("--ray-address", default=None, help="with --backend ray: the cluster (default: start one here)")
    p.add_argument("--force", action="store_true",
                   help="play again the cells in --out that were made with other settings (refused without it)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (a line per cell still goes to stderr)")


def run(args) -> int:
    from atlatl_marl.sweep.league import LeagueConfig, run_league, split_policies

    specs = split_policies(args.policies or "") + list(args.policy)
    try:
        config = LeagueConfig(policies=tuple(specs), out=args.out, games=args.games, seed=args.seed, size=args.size,
                              scenario=args.scenario, workers=args.workers, backend=args.backend,
                              ray_address=args.ray_address)
    except ValueError as exc:
        raise UsageError(f"{exc} (--policies A,B,...)") from None
    summary = run_league(config, force=args.force, progress=False if args.no_progress else None)
    print(f"league of {len(config.policies)} policies on {summary['config']['source']}, {config.games} games a pair, "
          f"seed {config.seed}")
    width = max(len(row["policy"]) for row in summary["ranking"])
    for k, row in enumerate(summary["ranking"], 1):
        print(f"  {k:2d}. {row['policy']:<{width}}  margin {row['margin']:+8.1f} +- {row['margin_sem']:5.1f}   "
              f"rating {row['rating']:+6.0f} ({row['rating_low']:+.0f} .. {row['rating_high']:+.0f})"
              + (f"   openspiel elo {row['openspiel_elo']:+6.0f}  alpha-rank {row['alpharank']:.3f}"
                 if "openspiel_elo" in row else ""))
    print(f"outputs in {config.out}: matrix.csv, matrix.json, ranking.csv, league.md, heatmap.png")
    return 0
