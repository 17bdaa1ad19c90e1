"""``atlatl train``: a learner of any registered algorithm against a policy, with checkpoints,
resume and a metadata JSON.

The options are :class:`atlatl_marl.learn.config.TrainConfig`'s fields (built by
:func:`atlatl_marl.cli.options.add_config_options`, one group of options per algorithm), plus
``--resume``. The training itself is :mod:`atlatl_marl.learn.train`; torch is imported only
when a run starts.
"""

from __future__ import annotations

import os
import sys
from dataclasses import fields, replace

from atlatl_marl.cli.options import add_config_options, config_kwargs
from atlatl_marl.errors import UsageError
from atlatl_marl.learn.algorithms import algorithm
from atlatl_marl.learn.checkpoints import Checkpointer, has_run, read_run_config
from atlatl_marl.learn.config import TrainConfig, option_groups
from atlatl_marl.settings import field_default


def default_out(config: TrainConfig) -> str:
    """``runs/ALGO-OBS-NET-L{size}-seedS`` (or the scenario file's name instead of ``L{size}``, or
    ``L3+4+5`` for mixed sizes)."""
    where = f"L{config.size}" if config.scenario is None else os.path.splitext(os.path.basename(config.scenario))[0]
    if config.sizes:
        where = "L" + "+".join(map(str, config.sizes))
    return os.path.join("runs", f"{config.algo}-{config.obs}-{config.net}-{where}-seed{config.seed}")


#: The config class the options come from (errors name its settings by their flags).
CONFIG = TrainConfig
HELP = "train a learner (from a search teacher, masked DQN, the paper's DQN, MaskablePPO) against a policy"
DESCRIPTION = ("Train a learner against an opponent policy (Pass-Agg by default). The preset gives "
               "the settings left out: search (default) fits the small network to a search's "
               "decisions and values, in rounds where the learner plays and the search labels: at "
               "L = 3 and 5 by expert iteration (a value head beside the policy, and from round 3 "
               "the network's own guided search labels), elsewhere from flat Monte Carlo; lockstep trains masked DQN over 64 games stepped "
               "in one compiled call, one update per 16 decisions, the small network; paper is the "
               "paper's DQN exactly. Progress goes to stderr: a start line, a line per evaluation. "
               "Writes DIR/model.pt "
               "(play it with --blue model:DIR/model.pt), DIR/model.json, TensorBoard logs and "
               "checkpoints; --resume continues a killed run from its last checkpoint.")


def add_options(p) -> None:
    add_config_options(p, TrainConfig, groups=option_groups())
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")


#: Settings a ``--resume`` may give anew: where the run is now, and how long it may run in all
#: (a run stopped at its ``--max-minutes`` goes on when given more).
RESUME_MAY_CHANGE = ("out", "max_minutes")


def resume_conflicts(args, saved: TrainConfig) -> list[str]:
    """The run-defining options given with ``--resume`` that differ from the run's own settings
    (an option left at its default cannot be told from one not given, and is not counted)."""
    given = config_kwargs(args, TrainConfig)
    out = []
    for f in fields(TrainConfig):
        if f.name in RESUME_MAY_CHANGE or f.metadata.get("invocation") or f.name not in given:
            continue
        value = given[f.name]
        default = f.metadata.get("cli_default", field_default(TrainConfig, f.name))
        if value is None or value == default or value == getattr(saved, f.name):
            continue
        flag = next((x for x in f.metadata.get("flags", ()) if x.startswith("--")), f"--{f.name}")
        out.append(f"{flag} {value} was given (the run's: {getattr(saved, f.name)})")
    return out


def stop_reason(config: TrainConfig, meta: dict) -> str:
    """Why the run ended: its work done, or the time limit (with what it got through)."""
    teacher = meta.get("teacher")
    done = []
    if teacher:
        done.append(f"{teacher['rounds']} of {config.teacher_rounds} teacher rounds")
    if config.steps or not teacher:
        done.append(f"{meta['steps']:,} of {config.steps:,} steps")
    if meta.get("stopped_at_time_limit"):
        return (f"stopped at the --max-minutes limit ({config.max_minutes:g} min for the whole run) after "
                f"{' and '.join(done)}: atlatl train --resume --out {config.out} --max-minutes M, with M above "
                f"{config.max_minutes:g}, goes on")
    return f"stopped with its work done: {' and '.join(done)}"


def run(args) -> int:
    from atlatl_marl.learn.train import NothingToTrain, train

    if args.resume:
        if not args.out:
            raise UsageError("--resume needs --out DIR of the run to continue")
        # the run's settings are those it was started with; only this invocation's own
        # (threads, progress bar) come from the command line, and the run is the one in --out
        # (a copied or moved run folder resumes where it is now, not where it was made)
        saved = read_run_config(args.out)
        conflicts = resume_conflicts(args, saved)
        if conflicts:
            raise UsageError(f"--resume continues the run with its own settings, but {'; '.join(conflicts[:3])}: "
                             "drop those options, or start a new run in another --out")
        config = replace(saved, out=args.out, **config_kwargs(args, TrainConfig, invocation_only=True))
        if args.max_minutes is not None:
            config = replace(config, max_minutes=args.max_minutes)
        if not Checkpointer(config.out).latest():
            print(f"atlatl train: no checkpoint in {args.out} yet; starting the run again", file=sys.stderr)
    else:
        config = TrainConfig(**config_kwargs(args, TrainConfig))
        config.out = config.out or default_out(config)
        if os.path.exists(config.out) and not os.path.isdir(config.out):
            raise UsageError(f"--out {config.out} is a file, not a folder")
        if has_run(config.out):
            raise UsageError(f"{config.out} already holds a run: use --resume, or another --out")
    try:
        result = train(config, resume=args.resume)
    except NothingToTrain as done:
        print(f"atlatl train: {done}", file=sys.stderr)
        return 0
    meta = result.metadata
    summary = algorithm(config.algo).summary
    for line in summary(meta) if summary is not None else [
            f"trained {meta['algo']} ({meta['net']} net, {meta['obs']} obs) for {meta['steps']} steps "
            f"({meta['steps_per_second']} steps/s)"]:
        print(line)
    print(f"  wall time {meta['wall_seconds']:.0f} s")
    if meta["final_evaluation"]:
        ev = meta["final_evaluation"]
        print(f"  evaluation: mean score {ev['mean']:+.2f} (standard error {ev['sem']:.2f}) over {ev['games']} games "
              f"against {meta['opponent']}")
    print(f"  {stop_reason(config, meta)}")
    print(f"  model: {result.model_path}  (play it: atlatl pit --blue model:{result.model_path} ...)")
    return 0
