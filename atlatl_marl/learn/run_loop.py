"""What a training run keeps while SB3 trains: :class:`RunState`, and the callback that works it.

:class:`TrainingCallback` is the one SB3 callback of a run: the progress bar, the logged score,
the periodic evaluation and checkpoints, the wall-time limit, and returning freed memory to the
system. It reads and writes the run's :class:`RunState`, whose saved part goes into each
checkpoint and comes back on ``--resume``. Imports Stable-Baselines3: load it only to train.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import platform
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback


#: Episodes over which the logged training score is averaged.
SCORE_WINDOW = 100
#: Above any count or second a run can reach (2**53, the last integer a float holds exactly).
MAX_COUNTER = 2**53
#: Steps between returns of freed memory to the system (see :func:`release_free_memory`).
MALLOC_TRIM_EVERY = 250


@dataclass
class RunState:
    """The run's progress beside SB3's own counters.

    ``evaluations`` (each a dict of :func:`atlatl_marl.learn.train.evaluate`), ``next_eval`` and
    ``next_checkpoint`` (the steps at which the next ones are due), ``wall_before`` (the seconds
    of the run's earlier parts), ``resumes``, ``teacher_round``, ``teacher_labels``,
    ``teacher_label_seconds``, ``teacher_updates`` and ``teacher_fit_seconds`` (the teacher's
    rounds, labels, collecting time, minibatches and fitting time so far, all parts together)
    are saved in every checkpoint; ``started`` (``time.perf_counter()`` when this part's clock
    started), ``deadline`` (that clock's value at which training stops, None for no limit) and
    ``stopped_at_time_limit`` belong to this part.
    """

    next_eval: int
    next_checkpoint: int
    evaluations: list = field(default_factory=list)
    wall_before: float = 0.0
    resumes: int = 0
    teacher_round: int = 0
    teacher_labels: int = 0
    teacher_label_seconds: float = 0.0
    teacher_updates: int = 0
    teacher_fit_seconds: float = 0.0
    started: float = 0.0
    deadline: float | None = None
    stopped_at_time_limit: bool = False

    #: The fields a checkpoint keeps.
    SAVED = ("evaluations", "next_eval", "next_checkpoint", "wall_before", "resumes", "teacher_round",
             "teacher_labels", "teacher_label_seconds", "teacher_updates", "teacher_fit_seconds")

    #: The saved counters and their kinds; a checkpoint is a file, so each is checked on resume.
    COUNTERS = {"next_eval": int, "next_checkpoint": int, "resumes": int, "teacher_round": int,
                "teacher_labels": int, "teacher_updates": int, "wall_seconds": float,
                "teacher_label_seconds": float, "teacher_fit_seconds": float}

    @classmethod
    def checked_saved(cls, saved) -> dict:
        """``saved`` if :meth:`saved` could have written it; ValueError otherwise (a counter that
        is not a number, below 0, past any run's, or a fraction where a count belongs)."""
        if not isinstance(saved, dict) or not isinstance(saved.get("evaluations", []), list):
            raise ValueError("its saved state is not a run's")
        for name, kind in cls.COUNTERS.items():
            value = saved.get(name, 0)
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not number or not 0 <= value <= MAX_COUNTER or (kind is int and value != int(value)):
                raise ValueError(f"its {name} is {str(value)[:40]!r}, not a count")
        return saved

    def wall_seconds(self) -> float:
        """The run's wall time so far, its earlier parts included."""
        return self.wall_before + time.perf_counter() - self.started

    def out_of_time(self) -> bool:
        """Whether this part's deadline has passed."""
        return self.deadline is not None and time.perf_counter() >= self.deadline

    def saved(self) -> dict:
        """What a checkpoint keeps of the state (with the wall time so far)."""
        return {**{name: getattr(self, name) for name in self.SAVED}, "wall_seconds": self.wall_seconds()}

    def resume_from(self, saved: dict) -> None:
        """Take a checkpoint's :meth:`saved` state, as the next part of the run: every saved field
        but the two that a new part counts on from (its wall time before, its resumes)."""
        for name in self.SAVED:
            if name not in ("wall_before", "resumes") and name in saved:
                setattr(self, name, saved[name])
        self.wall_before = float(saved.get("wall_seconds", 0.0))
        self.resumes = int(saved.get("resumes", 0)) + 1

    def start_clock(self, started: float, max_minutes: float | None) -> None:
        """This part's clock starts at ``started``; ``max_minutes`` bounds the whole run, so a
        resumed run has what its first parts left."""
        self.started = started
        self.deadline = None if max_minutes is None else started + 60.0 * max_minutes - self.wall_before


def log(line: str) -> None:
    """A line of the run's story on stderr (flushed, so a log file shows it as it happens)."""
    print(line, file=sys.stderr, flush=True)


def elapsed(seconds: float) -> str:
    """``12m05s``: a run's wall time in its log lines."""
    return f"{int(seconds // 60)}m{int(seconds % 60):02d}s"


def release_free_memory() -> None:
    """Hand memory that torch has freed back to the operating system (glibc only).

    Training allocates and frees multi-megabyte activations at every gradient step; glibc keeps
    the freed blocks in its heap, and a run's resident memory grew without bound (4.3 GB after
    8,000 steps of the small net at L = 7, 14 GB later on). ``malloc_trim`` releases them.
    """
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.malloc_trim(0)
    except (OSError, AttributeError):  # not glibc: nothing to do
        pass


def versions() -> dict:
    """The versions of what a run depends on, for its metadata."""
    import gymnasium
    import pettingzoo
    import stable_baselines3
    import torch

    from atlatl_marl import __version__

    out = {"atlatl_marl": __version__, "python": platform.python_version(), "numpy": np.__version__,
           "torch": torch.__version__, "stable_baselines3": stable_baselines3.__version__,
           "gymnasium": gymnasium.__version__, "pettingzoo": pettingzoo.__version__}
    try:
        import sb3_contrib

        out["sb3_contrib"] = sb3_contrib.__version__
    except ImportError:  # pragma: no cover - optional
        pass
    return out


class TrainingCallback(BaseCallback):
    """Progress bar, score logging, periodic evaluation and checkpoints, the time limit.

    Evaluation and checkpoints happen at the end of a rollout, when the counters, the buffer and
    the networks agree with each other. ``evaluate(model)`` gives one evaluation's dict.
    """

    def __init__(self, config, checkpointer, state: RunState,
                 evaluate: Callable[[object], dict]):
        super().__init__()
        self.config, self.checkpointer, self.state, self.evaluate = config, checkpointer, state, evaluate

    def _on_training_start(self) -> None:
        self.scores = deque(maxlen=SCORE_WINDOW)
        self.bar = None
        if self.config.progress and sys.stderr.isatty():  # a bar in a log file is noise
            from tqdm import tqdm

            self.bar = tqdm(total=self.config.steps, initial=self.model.num_timesteps, unit="step",
                            desc="train", file=sys.stderr, dynamic_ncols=True)
        self.last_seen = self.model.num_timesteps
        self.next_trim = self.model.num_timesteps + MALLOC_TRIM_EVERY

    def _on_step(self) -> bool:
        state = self.state
        for done, info in zip(self.locals["dones"], self.locals["infos"]):
            if done and "final_score" in info:
                self.scores.append(float(info["final_score"]))
        if self.scores:
            self.logger.record("atlatl/score", float(np.mean(self.scores)))
        if self.bar is not None:
            now = self.model.num_timesteps
            self.bar.update(now - self.last_seen)
            self.last_seen = now
            if now % 500 == 0 and self.scores:
                post = {"score": f"{np.mean(self.scores):+.1f}"}
                if hasattr(self.model, "exploration_rate"):
                    post["eps"] = f"{self.model.exploration_rate:.2f}"
                if state.evaluations:
                    post["eval"] = f"{state.evaluations[-1]['mean']:+.1f}"
                self.bar.set_postfix(post, refresh=False)
        if state.deadline is not None and time.perf_counter() >= state.deadline:
            state.stopped_at_time_limit = True
            return False
        return True

    def _on_rollout_end(self) -> None:
        config, state = self.config, self.state
        now = self.model.num_timesteps
        if now >= self.next_trim:
            self.next_trim = now + MALLOC_TRIM_EVERY
            release_free_memory()
        if config.eval_every and config.eval_games and now >= state.next_eval:
            result = self.evaluate(self.model)
            state.evaluations.append(result)
            state.next_eval = now + config.eval_every
            self.logger.record("eval/mean_score", result["mean"])
            self.logger.record("eval/sem", result["sem"])
            log(f"step {now:,}/{config.steps:,}: score {result['mean']:+.1f} +- {result['sem']:.1f} "
                f"({result['games']} games), {elapsed(state.wall_seconds())}")
        if config.checkpoint_every and now >= state.next_checkpoint:
            state.next_checkpoint = now + config.checkpoint_every
            self.checkpointer.save(self.model, state.saved())

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.close()


def learn_steps(run, tb_name: str) -> None:
    """SB3's loop for the steps the run has left, with the run's callback (evaluations,
    checkpoints, the clock); a run out of time before its first step is marked so."""
    remaining = run.config.steps - int(run.model.num_timesteps)
    if remaining > 0 and run.state.out_of_time():
        run.state.stopped_at_time_limit = True
    elif remaining > 0:
        run.model.learn(total_timesteps=remaining,
                        callback=TrainingCallback(run.config, run.checkpointer, run.state, run.evaluate),
                        reset_num_timesteps=run.latest is None, tb_log_name=tb_name)


__all__ = ["RunState", "TrainingCallback", "elapsed", "learn_steps", "log", "release_free_memory", "versions"]
