"""A run folder: its layout, its run files, and atomic checkpoints of a learner.

A run directory holds::

    run.json            the run's configuration (``--resume`` reads it back)
    model.pt            the trained policy: weights only (``dqn:DIR/model.pt`` plays it)
    model.json          how it was trained: observation, board, network, steps, versions, evaluations
    last-round.pt       with --teacher-average: the last round's own network, beside model.pt's mean
    tb/                 TensorBoard logs (score, evaluation, loss, exploration)
    checkpoints/        latest.json, the latest checkpoint and the replay buffer in chunks
    .run.lock           held (``flock``) by the one process training in the folder, removed after

Every file is written with :func:`atlatl_marl.files.atomic_write` (a unique temporary name,
fsync, rename), and ``latest.json`` is pointed at a checkpoint only once the checkpoint and its
buffer chunks are in place, so a run killed at any moment, SIGKILL included, resumes from its
last checkpoint. One process at a time trains in a run folder (:func:`holding_run_folder`),
and every run file is read as the other loaders read theirs: only a regular file (a FIFO or a
device is refused without blocking), JSON strictly and size-capped, zip files (checkpoints)
checked before anything is inflated. torch and numpy are imported inside the functions.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import json
import os
from contextlib import contextmanager
from typing import Callable

from atlatl_marl.errors import UsageError
from atlatl_marl.files import (LockHeld, atomic_write, atomic_write_json, check_zip, exclusive_lock, open_regular,
                               read_json_file)
from atlatl_marl.learn.config import TrainConfig

RUN_FILE = "run.json"
MODEL_FILE = "model.pt"
METADATA_FILE = "model.json"
CHECKPOINT_DIR = "checkpoints"
LATEST_FILE = "latest.json"
TENSORBOARD_DIR = "tb"
CHECKPOINT_FORMAT = "atlatl-marl-checkpoint"
RUN_LOCK_FILE = ".run.lock"
#: Largest ``run.json`` or ``latest.json`` read: a run's settings or a list of buffer chunks are a
#: few kB (a chunk a checkpoint, and checkpoints are minutes apart).
MAX_RUN_JSON_BYTES = 16 * 1024 * 1024
#: Largest checkpoint inflated: the learner, its target and Adam's two moments, four times the
#: largest model file (``MAX_MODEL_BYTES``, 512 MiB).
MAX_CHECKPOINT_BYTES = 4 * 512 * 1024 * 1024
REPLAY_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts",
                 "next_action_masks")


# --- run files ------------------------------------------------------------------------------------

def _write_json(path: str, data) -> None:
    atomic_write_json(path, data, indent=2)


def has_run(out: str) -> bool:
    """Whether ``out`` holds a run (its ``run.json``)."""
    return os.path.exists(os.path.join(out, RUN_FILE))


#: Write failures that are the disk's, not the run's: a full disk, a quota, a read-only mount.
_FULL = (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG)


def holding_run_folder(train):
    """Decorate ``train(config, resume=False, ...)`` to hold an exclusive ``flock`` on
    ``config.out/.run.lock`` for the whole run, as ``atlatl sweep`` holds its folder: a second
    ``atlatl train`` (or ``--resume``) on the same folder is refused at once with one line. A
    fresh run checks again under the lock that the folder holds no run, so two started together
    cannot both pass the command line's check. The lock is the kernel's: a killed run holds it
    no longer."""
    @functools.wraps(train)
    def locked(config, resume: bool = False, *args, **kwargs):
        made = not os.path.exists(config.out)
        try:
            os.makedirs(config.out, exist_ok=True)
        except OSError as exc:
            raise UsageError(f"cannot make the run folder {config.out}: {exc.strerror or exc}") from None
        try:
            with contextlib.ExitStack() as held:
                try:
                    held.enter_context(exclusive_lock(os.path.join(config.out, RUN_LOCK_FILE)))
                except LockHeld:
                    raise UsageError(f"another atlatl train is running in {config.out}: wait for it, "
                                     "or use another --out") from None
                except OSError as exc:
                    raise UsageError(f"cannot make the run folder {config.out}: {exc.strerror or exc}") from None
                if not resume and has_run(config.out):
                    raise UsageError(f"{config.out} already holds a run: use --resume, or another --out")
                try:
                    return train(config, resume, *args, **kwargs)
                except OSError as exc:
                    if exc.errno not in _FULL:
                        raise
                    raise UsageError(f"cannot write in {config.out} ({exc.strerror}): the last checkpoint is whole; "
                                     "make room and continue with --resume") from None
        finally:
            if made and os.path.isdir(config.out) and not os.listdir(config.out):  # refused before it began
                try:
                    os.rmdir(config.out)
                except OSError:
                    pass

    return locked


def write_run_config(config: TrainConfig) -> None:
    """``run.json``: the configuration of the run in ``config.out``."""
    _write_json(os.path.join(config.out, RUN_FILE), config.saved())


@contextmanager
def reading_run_file(path: str):
    """Turn any failure to read one of a run's files (cut short, edited, not ours) into one
    UsageError line that names the file."""
    try:
        yield
    except UsageError:
        raise
    except Exception as exc:  # noqa: BLE001 - json, numpy, torch and zipfile each raise their own
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if len(reason) > 120:
            reason = reason[:117] + "..."
        raise UsageError(f"{path} is damaged ({type(exc).__name__}: {reason}): the run cannot be resumed "
                         "from it; start it again in another --out") from None


def read_run_config(out: str) -> TrainConfig:
    """The configuration saved in ``out``'s ``run.json``; UsageError when there is none."""
    path = os.path.join(out, RUN_FILE)
    if not os.path.exists(path):
        raise UsageError(f"{out} holds no {RUN_FILE}: nothing to resume")
    data = read_run_json(path, "run file")
    with reading_run_file(path):
        if not isinstance(data, dict):
            raise ValueError("not a JSON object")
        return TrainConfig.from_dict(data)


def read_run_json(path: str, kind: str):
    """A run's JSON file, read strictly (a regular file of at most MAX_RUN_JSON_BYTES); one
    UsageError line naming the file otherwise."""
    class _Damaged(Exception):
        pass

    try:
        return read_json_file(path, MAX_RUN_JSON_BYTES, kind, _Damaged)
    except _Damaged as exc:
        raise UsageError(f"{path} is damaged ({exc}): the run cannot be resumed from it; "
                         "start it again in another --out") from None


def write_metadata(out: str, metadata: dict) -> None:
    """``model.json``: how the run's model was trained."""
    _write_json(os.path.join(out, METADATA_FILE), metadata)


# --- checkpoints ----------------------------------------------------------------------------------

class Checkpointer:
    """Atomic checkpoints of the learner, the optimiser, the counters and the replay buffer.

    The buffer is saved in chunks: each checkpoint writes only the rows added since the last
    one, and names the chunks it depends on, so a chunk written after it is ignored on resume.
    An algorithm may keep tensors of its own in each checkpoint (``save(..., tensors=)``); the
    restored ones are :attr:`tensors`. It may also keep rows of its own (the teacher's pool of
    labels) the buffer's way: ``save(..., labels=, labels_kept=)`` writes the rows added since
    the last checkpoint as one chunk and names the chunks that hold the newest ``labels_kept``;
    :meth:`restored_labels` reads them back. Everything is read back with
    ``torch.load(weights_only=True)`` and ``np.load(allow_pickle=False)``, zips checked first.
    """

    def __init__(self, out: str):
        self.dir = os.path.join(out, CHECKPOINT_DIR)
        os.makedirs(self.dir, exist_ok=True)
        self.chunks: list[dict] = []  # {"file", "start", "stop"} rows of the buffer
        self.rows_saved = 0
        self.tensors: dict = {}  # name -> state dict, of the checkpoint restored
        self.label_chunks: list[dict] = []  # {"file", "start", "stop"} rows of an algorithm's labels

    def latest(self) -> dict | None:
        path = os.path.join(self.dir, LATEST_FILE)
        if not os.path.exists(path):
            return None
        latest = read_run_json(path, "checkpoint index")
        with reading_run_file(path):
            if not isinstance(latest, dict) or not isinstance(latest.get("checkpoint"), str) \
                    or not isinstance(latest.get("chunks"), list):
                raise ValueError("not a checkpoint index")
            if os.path.basename(latest["checkpoint"]) != latest["checkpoint"]:
                raise ValueError("a checkpoint name with a folder in it")
            return latest

    def save(self, model, extra: dict, tensors: dict | None = None, labels: dict | None = None,
             labels_kept: int = 0) -> str:
        """Checkpoint ``model``; ``labels`` (equal-length arrays by name) are the rows of labels
        added since the last save, of which the newest ``labels_kept`` in all are kept."""
        import numpy as np
        import torch

        buffer = getattr(model, "replay_buffer", None)
        if buffer is not None:
            rows = int(model.num_timesteps) // model.n_envs
            start = max(self.rows_saved, rows - buffer.buffer_size)
            if rows > start:
                index = np.arange(start, rows) % buffer.buffer_size
                arrays = {a: getattr(buffer, a)[index] for a in REPLAY_ARRAYS if hasattr(buffer, a)}
                self.chunks.append(self._write_chunk("replay", start, rows, arrays))
                self.rows_saved = rows
            # chunks wholly overwritten since are no longer needed
            self.chunks = [c for c in self.chunks if c["stop"] > rows - buffer.buffer_size]
        if labels is not None:
            self._save_labels(labels, labels_kept)
        step = int(model.num_timesteps)
        name = f"step-{step:010d}.pt"
        payload = {
            "format": CHECKPOINT_FORMAT, "num_timesteps": step,
            "n_calls": int(getattr(model, "_n_calls", 0)), "n_updates": int(getattr(model, "_n_updates", 0)),
            "episode_num": int(getattr(model, "_episode_num", 0)),
            "policy": model.policy.state_dict(), "optimizer": model.policy.optimizer.state_dict(),
            "extra": json.dumps(extra), "tensors": tensors or {},
        }
        atomic_write(os.path.join(self.dir, name), lambda f: torch.save(payload, f))
        latest = {"checkpoint": name, "step": step, "chunks": self.chunks, "rows": self.rows_saved}
        if self.label_chunks:
            latest["label_chunks"] = self.label_chunks
        _write_json(os.path.join(self.dir, LATEST_FILE), latest)
        self._prune(keep={name, *(c["file"] for c in self.chunks + self.label_chunks)})
        return name

    def _write_chunk(self, kind: str, start: int, stop: int, arrays: dict) -> dict:
        """Write rows ``start``..``stop`` of ``kind`` (replay, labels) as one compressed chunk;
        returns its entry for ``latest.json``."""
        import numpy as np

        name = f"{kind}-{start:010d}-{stop:010d}.npz"
        atomic_write(os.path.join(self.dir, name), lambda f: np.savez_compressed(f, **arrays))
        return {"file": name, "start": start, "stop": stop}

    @contextmanager
    def _reading_chunk(self, chunk: dict, max_inflated: int | None = None):
        """The arrays of one chunk ``latest.json`` names, read through the run files' guard (a
        name with a folder in it, a file that is not regular or not an npz: one line)."""
        import numpy as np

        if os.path.basename(chunk["file"]) != chunk["file"]:
            raise ValueError("a chunk name with a folder in it")
        path = os.path.join(self.dir, chunk["file"])
        with reading_run_file(path), open_regular(path, UsageError) as f:
            if max_inflated is not None:
                check_zip(f, path, max_inflated, UsageError)
            with np.load(f, allow_pickle=False) as data:
                yield data

    @property
    def label_rows(self) -> int:
        """Rows of labels saved so far (the newest chunk's end: a save keeps that chunk)."""
        return self.label_chunks[-1]["stop"] if self.label_chunks else 0

    def _save_labels(self, labels: dict, kept: int) -> None:
        added = len(next(iter(labels.values()))) if labels else 0
        if added:
            self.label_chunks.append(self._write_chunk("labels", self.label_rows, self.label_rows + added, labels))
        # the chunks that hold none of the newest ``kept`` rows are no longer needed
        self.label_chunks = [c for c in self.label_chunks if c["stop"] > self.label_rows - kept]

    def restored_labels(self, names: tuple, checked, optional: tuple = ()):
        """``checked(arrays)`` of the rows of labels the restored checkpoint names (each of
        ``names``, concatenated over the chunks, oldest first); None where it names none (a
        checkpoint of an earlier version, or of an algorithm that keeps none). ``checked``
        raises ValueError on arrays it refuses, which becomes one line that names the files.
        A name in ``optional`` that a chunk lacks (one written before the field existed) is
        read as float32 NaN rows."""
        import numpy as np

        if not self.label_chunks:
            return None
        parts: dict = {name: [] for name in names}
        for chunk in self.label_chunks:
            with self._reading_chunk(chunk, MAX_CHECKPOINT_BYTES) as data:
                missing = [name for name in names if name not in data.files and name not in optional]
                if missing:
                    raise ValueError(f"no {missing[0]} in a chunk of labels")
                rows = chunk["stop"] - chunk["start"]
                for name in names:
                    array = data[name] if name in data.files else np.full(rows, np.nan, np.float32)
                    if array.ndim < 1 or len(array) != rows:
                        raise ValueError(f"{name} has {len(array) if array.ndim else 0} rows, not {rows}")
                    parts[name].append(array)
        with reading_run_file(os.path.join(self.dir, "labels-*.npz")):  # chunks that do not fit together
            return checked({name: np.concatenate(arrays) for name, arrays in parts.items()})

    def _prune(self, keep: set) -> None:
        for entry in os.listdir(self.dir):
            if entry != LATEST_FILE and entry not in keep:
                try:
                    os.remove(os.path.join(self.dir, entry))
                except FileNotFoundError:  # pragma: no cover - raced with nothing we start
                    pass

    def restore(self, model, check: Callable[[dict], dict] | None = None) -> dict:
        """Load the latest checkpoint into ``model``; returns the extra state saved with it, passed
        through ``check`` (which raises on a state that cannot be the run's)."""
        import torch

        latest = self.latest()
        if latest is None:
            raise FileNotFoundError(f"no checkpoint in {self.dir}")
        checkpoint = os.path.join(self.dir, latest["checkpoint"])
        with reading_run_file(checkpoint), open_regular(checkpoint, UsageError) as f:
            check_zip(f, checkpoint, MAX_CHECKPOINT_BYTES, UsageError)
            payload = torch.load(f, map_location=model.device, weights_only=True)
            if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
                raise UsageError(f"{checkpoint} is not a checkpoint of this tool")
            extra = self._load_checkpoint(model, payload)
            if check is not None:
                extra = check(extra)
        with reading_run_file(os.path.join(self.dir, LATEST_FILE)):
            self._load_buffer(model, latest)
            self._restore_label_index(latest)
        return extra

    def _load_checkpoint(self, model, payload: dict) -> dict:
        model.policy.load_state_dict(payload["policy"])
        model.policy.optimizer.load_state_dict(payload["optimizer"])
        model.num_timesteps = int(payload["num_timesteps"])
        if hasattr(model, "_n_calls"):
            model._n_calls = int(payload["n_calls"])
        model._n_updates = int(payload["n_updates"])
        model._episode_num = int(payload["episode_num"])
        self.tensors = dict(payload.get("tensors") or {})  # none in a checkpoint of an earlier version
        return json.loads(payload["extra"])

    def _load_buffer(self, model, latest: dict) -> None:
        import numpy as np

        buffer = getattr(model, "replay_buffer", None)
        if buffer is None:
            return
        for chunk in latest["chunks"]:
            with self._reading_chunk(chunk) as data:
                index = np.arange(int(chunk["start"]), int(chunk["stop"])) % buffer.buffer_size
                for a in REPLAY_ARRAYS:
                    if a in data.files and hasattr(buffer, a):
                        getattr(buffer, a)[index] = data[a]
        rows = int(latest["rows"])
        buffer.pos = rows % buffer.buffer_size
        buffer.full = rows >= buffer.buffer_size
        self.chunks = list(latest["chunks"])
        self.rows_saved = rows

    def read_label_index(self) -> None:
        """Name the label chunks of the latest checkpoint, as :meth:`restore` does, without
        loading a model: to read a finished run's labels with :meth:`restored_labels`."""
        latest = self.latest()
        if latest is None:
            raise FileNotFoundError(f"no checkpoint in {self.dir}")
        with reading_run_file(os.path.join(self.dir, LATEST_FILE)):
            self._restore_label_index(latest)

    def _restore_label_index(self, latest: dict) -> None:
        chunks = latest.get("label_chunks") or []
        if not isinstance(chunks, list):
            raise ValueError("label_chunks is not a list")
        for chunk in chunks:
            if not isinstance(chunk, dict) or not isinstance(chunk.get("file"), str) \
                    or os.path.basename(chunk["file"]) != chunk["file"]:
                raise ValueError("a chunk of labels that is not a file of the checkpoint folder")
            if not all(isinstance(chunk.get(k), int) for k in ("start", "stop")) \
                    or not 0 <= chunk["start"] < chunk["stop"]:
                raise ValueError("a chunk of labels with rows out of order")
        self.label_chunks = list(chunks)
