"""``atlatl sweep``: the paper's tables, figures and HSD test in one command.

The options are :class:`atlatl_marl.sweep.config.SweepConfig`'s fields (built by
:func:`atlatl_marl.cli.options.add_config_options`), plus ``--no-progress``.
"""

from __future__ import annotations

import os

from atlatl_marl.cli.options import add_config_options, config_kwargs
from atlatl_marl.sweep.config import SweepConfig

#: The config class the options come from (errors name its settings by their flags).
CONFIG = SweepConfig
HELP = "regenerate the paper's tables, figures and HSD test"
DESCRIPTION = ("Train what needs training and evaluate every model against Pass-Agg at every level; "
               "writes tables (Markdown, CSV, the paper's numbers beside ours), figures, the HSD "
               "test and a report to --out. Re-running continues a killed sweep; cells already "
               "in --out are reused only when they were made with the same settings.")


def add_options(p) -> None:
    add_config_options(p, SweepConfig)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--force", action="store_true",
                   help="compute again the cells in --out that were made with other settings (without it "
                        "such cells are refused)")


def run(args) -> int:
    from atlatl_marl.sweep.report import crossover_level
    from atlatl_marl.sweep.run import run_sweep

    config = SweepConfig(**config_kwargs(args, SweepConfig))
    cells = run_sweep(config, progress=False if args.no_progress else None, force=args.force)
    with open(os.path.join(config.out, "table1.md")) as f:
        print(f.read())
    crossover = crossover_level(config, cells)
    if crossover is not None:
        print(f"Rule-Based first overtakes Local at level {crossover}")
    print(f"outputs in {config.out}: table1/2 (.md, .csv), hsd.md, fig7.png, fig8.png, report.md")
    return 0
