"""The sweep: the paper's experiment (Tables 1 and 2, Figures 7 and 8, the HSD test) in one command.

For each complexity level and model, a *cell*: train what needs training (DQN blue against
Pass-Agg with the local or the global observation, one model per level as in the paper), then
evaluate every model against Pass-Agg on freshly generated games. All models of a level are
evaluated on the same boards (game ``i`` of the level's evaluation seed), never trained on.

Models:

* ``local``, ``global``: a model per level, trained as ``--preset`` and the training options say
  (a teacher's labels, then ``--train-steps`` DQN steps). ``--local-mixed 6-12`` makes local one
  model trained on all those levels at once; ``--models-from global=DIR`` takes the models an
  earlier sweep in ``DIR`` trained (its ``sweep.json`` says how) and only evaluates them.
* ``rule-based``: Pass-Agg against Pass-Agg.
* ``random``: Atlatl's random actor against Pass-Agg (``--random-policy`` picks the other reading).
* ``local-shared`` (beyond the paper): one local-observation DQN trained once, at
  ``--shared-size``, and evaluated at every level -- the local view is 7 x 7 whatever the board.

Every finished cell is one file written atomically (a temporary file, then a rename), so a sweep
killed at any point and run again picks up where it stopped, never repeating or losing a cell.
A training cell that was cut short starts again from scratch, so a restarted sweep gives the same
files as one run straight through; ``--resume-training`` continues it from its last checkpoint
instead (quicker on big budgets, not bit-identical). The tables, figures and report are rebuilt
from the cell files at the end of every run.

Layout of ``--out DIR``::

    models/MODEL-L{level}/      training runs (model.pt, model.json, checkpoints)
    models/local-L{a}-{b}/      the one mixed-size local model of --local-mixed a-b
    scores/MODEL-L{level}.npz   per-game scores of an evaluation cell, with its metadata
    table1.md/.csv, table2.md/.csv, hsd.md/.csv, fig7.png, fig8.png, report.md, sweep.json

Modules: :mod:`~atlatl_marl.sweep.config` (the configuration and its cells),
:mod:`~atlatl_marl.sweep.run` (running the cells), :mod:`~atlatl_marl.sweep.report` (tables,
HSD, figures, report); the ``atlatl sweep`` command lives with the other commands.
"""

from atlatl_marl.sweep.config import (DEFAULT_MODELS, MODELS, PAPER_LEVELS, TRAINED, SweepConfig, eval_cells,
                                      model_dir, scores_path, train_cells)
from atlatl_marl.sweep.report import crossover_level, hsd_tests, write_outputs
from atlatl_marl.sweep.run import run_eval_cell, run_sweep, run_train_cell

__all__ = ["DEFAULT_MODELS", "MODELS", "PAPER_LEVELS", "TRAINED", "SweepConfig", "crossover_level", "eval_cells",
           "hsd_tests", "model_dir", "run_eval_cell", "run_sweep", "run_train_cell", "scores_path", "train_cells",
           "write_outputs"]
