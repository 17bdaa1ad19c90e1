"""Learning from a teacher: expert iteration (DAgger-style) onto the learner's Q-network.

Any policy spec can teach: a search (``flat-mc:...``, ``mcts:...``), ``pass-agg``, a model. The
run alternates rounds:

1. **collect**: games of the learner's env are played, and at every decision of the learner's
   units the teacher is asked for its action (and, where it has them, its value for each legal
   action: flat Monte Carlo's per-action means). The decision played is the teacher's in the
   first round (there is no learner yet) and the learner's own greedy one after that, so the
   labels come from the states the learner visits (DAgger, Ross et al. 2011);
2. **train**: the Q-network is fitted to every label kept so far (a bounded pool, oldest
   dropped first): cross-entropy onto the teacher's action over the legal ones, and/or
   regression of the legal actions' centred outputs onto the teacher's centred values.

As an algorithm of the registry (:mod:`atlatl_marl.learn.algorithms`) this module is
``teacher``: its settings section is :class:`TeacherSettings`, its network an SB3 masked DQN's
Q-network (built as masked DQN builds it, so a run with ``--steps`` goes on to learn by masked
DQN from the fitted network), and :func:`run` is the rounds, top to bottom.

Collection runs in worker processes over the compiled engine while the main process trains on
the labels it has (round ``r``'s collection plays the network of round ``r - 1``), so the two
cores both work. A round's labels are split into a fixed number of chunks, each seeded on its
own, so the labels do not depend on the number of workers. The teacher's time is the run's
time: ``--max-minutes`` bounds the whole of it, and ``model.json`` records labels/s. Pass-Agg
as teacher over one round is the warm start of :mod:`atlatl_marl.learn.warm_start`.
"""

from __future__ import annotations

import copy
import math
import os
import time
from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np

from atlatl_marl.engine.rules import BLUE
from atlatl_marl.learn import dqn
from atlatl_marl.learn.algorithms import MAX_STEPS, Algorithm, ReturnSettings, register_algorithm
from atlatl_marl.errors import AtlatlError
from atlatl_marl.settings import SettingError, setting
from atlatl_marl.split import split_evenly

TEACHER_ALGORITHM = "teacher"
#: The algorithms whose rounds are these (expert iteration's module adds itself).
ALGORITHMS_WITH_A_TEACHER = {TEACHER_ALGORITHM}
#: A collection task's teacher that is the learner network's own guided search (expert
#: iteration, :mod:`atlatl_marl.learn.expert_iteration`), its ``az`` options after the prefix.
SELF_GUIDED = "az-self:"
#: The teacher setting that means none.
NO_TEACHER = "none"
#: How learning from a teacher fits the network (see :func:`teacher_loss`).
TEACHER_LOSSES = ("action", "values", "both", "soft")
#: How the fit weighs its labels (``--teacher-weights``): all alike, or each by its stakes.
TEACHER_WEIGHTS = ("equal", "stakes")
#: Most labels a run collects, rounds it makes and labels it keeps: a pool of 2M local
#: observations is 3.5 GB of float16.
MAX_TEACHER_LABELS = 10**8
MAX_TEACHER_ROUNDS = 10_000
MAX_TEACHER_POOL = 2_000_000
#: With --teacher-average, the last round's own network, kept beside the model's mean.
LAST_ROUND_MODEL_FILE = "last-round.pt"
#: With --keep-rounds, the folder (in the run's) of each round's own network, ``round-NN.pt``.
ROUND_MODELS_DIR = "rounds"
#: The TensorBoard run of the teacher's rounds (its x axis: labels collected), beside SB3's.
TEACHER_LOG = "TEACHER"
#: The checkpoint's tensors that hold the running mean of the networks (--teacher-average).
AVERAGE_TENSORS = "teacher_average"
#: The checkpoint's tensor of a policy-value network's value unit (``value_scale_of``).
VALUE_SCALE_TENSORS = "value_scale"
#: The checkpoint's tensor of the soft loss's unit (``value_spread`` of the first fit's pool).
VALUE_SPREAD_TENSORS = "value_spread"
#: The earliest round a network-guided search can label (expert iteration): round 2 is collected
#: while round 1 fits.
FIRST_GUIDED_ROUND = 3

#: How often a collection worker checks that the run's process is still there.
PARENT_POLL_SECONDS = 1.0
#: Games a collection task plays side by side (their network decisions in one forward pass).
GAMES_AT_ONCE = 16
#: Label chunks per round, each seeded apart, spread over the workers.
CHUNKS_PER_ROUND = 8
#: Seeds of the collection games: the run's seed plus this, plus a stride per round and chunk.
LABEL_SEED_OFFSET = 30_000
ROUND_SEED_STRIDE = 1_000
TEACHER_BATCH = 256
TEACHER_LEARNING_RATE = 1e-3
#: The regression's unit: the spread of the teacher's centred values over the first round.
MIN_VALUE_SPREAD = 1e-3
#: Minibatches between the fit's checks of the time limit (100 at L = 5 took 5.6 s on 2 cores).
STOP_CHECK_EVERY = 10


@dataclass(kw_only=True)
class TeacherSettings:
    """The teacher's settings: who teaches, how many labels in how many rounds, how the network
    is fitted to them."""

    TITLE = "the teacher (expert iteration)"

    teacher: str = setting("--teacher", preset=True, sweep=True, metavar="SPEC", hyperparameter=True,
                           help="first learn from this policy's decisions, rounds of collect-label-fit "
                                "(expert iteration): any policy spec, e.g. flat-mc:rollouts=32, pass-agg, "
                                "model:PATH; none: no teacher (see learn/teacher.py)")
    teacher_labels: int = setting("--teacher-labels", preset=True, sweep=True, minimum=0, maximum=MAX_TEACHER_LABELS,
                                  hyperparameter=True, help="decisions the teacher labels over all rounds")
    teacher_rounds: int = setting("--teacher-rounds", preset=True, sweep=True, minimum=1, maximum=MAX_TEACHER_ROUNDS,
                                  hyperparameter=True,
                                  help="collect-label-fit rounds; the teacher plays the first, the learner the others")
    teacher_updates: int = setting("--teacher-updates", preset=True, sweep=True, minimum=0, maximum=MAX_STEPS, hyperparameter=True,
                                   help="minibatches fitted to the labels in each round")
    teacher_loss: str = setting("--teacher-loss", sweep=True, default="soft", choices=TEACHER_LOSSES, hyperparameter=True,
                                help="fit the teacher's action (cross-entropy), its per-action values where it has "
                                     "them (flat-mc: regression of centred values), both, or soft: cross-entropy "
                                     "onto the softmax of its values, so near-ties count as ties")
    teacher_temperature: float = setting("--teacher-temperature", sweep=True, default=0.3, minimum=0.001, maximum=1000.0, metavar="T",
                                         hyperparameter=True,
                                         help="soft loss: the softmax's temperature, in units of the spread of "
                                              "the teacher's centred values")
    teacher_weights: str = setting("--teacher-weights", default="equal", choices=TEACHER_WEIGHTS, hyperparameter=True,
                                   help="weigh each label's part of the fit alike (equal) or by its stakes: what a "
                                        "uniform pick among its legal actions loses against the teacher's best, by "
                                        "the teacher's values (a minibatch's weights average 1; a label without "
                                        "values weighs 1)")
    teacher_lr_decay: float = setting("--teacher-lr-decay", default=1.0, minimum=1e-6, maximum=1.0, metavar="F",
                                      hyperparameter=True,
                                      help=f"the last round's learning rate as a share of the first's "
                                           f"({TEACHER_LEARNING_RATE:g}), reached along a half cosine over the "
                                           "rounds (1: the same in every round)")
    teacher_pool: int = setting("--teacher-pool", preset=True, sweep=True, minimum=1, maximum=MAX_TEACHER_POOL,
                                hyperparameter=True, help="labels kept to fit on (the newest)")
    teacher_average: int = setting("--teacher-average", preset=True, sweep=True, minimum=0, maximum=MAX_TEACHER_ROUNDS,
                                   metavar="ROUNDS", hyperparameter=True,
                                   help="end with the mean of the network's weights after each of the last ROUNDS "
                                        "rounds, not the last round's own network (0: the last round's); the "
                                        "rounds are played and labelled as without it")
    teacher_workers: int = setting("--teacher-workers", default_factory=lambda: max(1, (os.cpu_count() or 1) - 1),
                                   minimum=0, maximum=256, invocation=True,
                                   help="processes that collect labels while the network fits (0: in this "
                                        "process, in turn); the labels do not depend on it")
    keep_rounds: bool = setting("--keep-rounds", default=False, invocation=True,
                                help=f"keep each round's own network as {ROUND_MODELS_DIR}/round-NN.pt in the run's "
                                     "folder (about 1 MB each for the small network), to score the run round by "
                                     "round afterwards (benchmarks/bench_rounds.py)")

    @staticmethod
    def learns_from_a_teacher(config) -> bool:
        return config.algo in ALGORITHMS_WITH_A_TEACHER

    @staticmethod
    def check_section(config) -> None:
        """SettingError for teacher settings that cannot work: a teacher given to an algorithm
        that learns without one, and an average of more rounds than the run has."""
        learns = TeacherSettings.learns_from_a_teacher(config)
        if config.teacher != NO_TEACHER and not learns:
            raise SettingError(lambda n: f"{n('teacher')} fits a DQN's Q-network to labels: it needs "
                                         f"{n('algo', TEACHER_ALGORITHM)}")
        if config.teacher_average > (config.teacher_rounds if learns and config.teacher != NO_TEACHER else 0):
            raise SettingError(lambda n: f"{n('teacher_average')} averages the teacher's last rounds: it needs a "
                                         f"{n('teacher')} and at most {n('teacher_rounds')} rounds")


class Labels(NamedTuple):
    """The teacher's labels of some of the learner's decisions (only those with a choice: more
    than one legal action). Observations are kept as float16, half the memory of the pool."""

    observations: np.ndarray  # float16 (n, *obs_shape)
    masks: np.ndarray  # bool (n, actions)
    actions: np.ndarray  # int64 (n,)
    values: np.ndarray  # float32 (n, actions): the teacher's value per legal action, NaN elsewhere or unknown
    scores: np.ndarray  # float32 (n,): the score so far from the learner's side, where the value head's target starts
    #: float32 (n,): the final score of the label's game from the learner's side (the game as
    #: collection played it); NaN where the game was still going when its chunk ended
    finals: np.ndarray

    @classmethod
    def empty(cls, obs_shape, actions: int) -> "Labels":
        return cls(np.empty((0, *obs_shape), np.float16), np.empty((0, actions), bool), np.empty(0, np.int64),
                   np.empty((0, actions), np.float32), np.empty(0, np.float32), np.empty(0, np.float32))

    def value_targets(self, target: str = "search") -> np.ndarray:
        """The value head's target of each label (:func:`value_targets`)."""
        return value_targets(self.values, self.scores, self.finals, target)

    @property
    def rows(self) -> int:
        return len(self.actions)

    def joined(self, other: "Labels", limit: int) -> "Labels":
        """These labels and ``other``'s, keeping the newest ``limit``."""
        return Labels(*(np.concatenate([a, b])[-limit:] for a, b in zip(self, other)))

    def arrays(self) -> dict:
        """The labels as arrays by field name (a checkpoint's chunk of them)."""
        return dict(zip(self._fields, self))

    @classmethod
    def checked(cls, arrays: dict, obs_shape, actions: int) -> "Labels":
        """Labels read back from a file, refused (ValueError, one line) unless every array has
        the dtype and shape the pool's have, and every action is legal under its mask."""
        n = len(arrays["actions"])
        expected = {"observations": (np.float16, (n, *obs_shape)), "masks": (np.bool_, (n, actions)),
                    "actions": (np.int64, (n,)), "values": (np.float32, (n, actions)), "scores": (np.float32, (n,)),
                    "finals": (np.float32, (n,))}
        for name, (dtype, shape) in expected.items():
            array = arrays[name]
            if array.dtype != dtype or array.shape != shape:
                raise ValueError(f"labels' {name} are {array.dtype} {array.shape}, not {np.dtype(dtype)} {shape}")
        labels = cls(**{name: arrays[name] for name in cls._fields})
        if n and ((labels.actions < 0).any() or (labels.actions >= actions).any()
                  or not labels.masks[np.arange(n), labels.actions].all()):
            raise ValueError("labels with an action outside its mask")
        return labels


@dataclass(frozen=True)
class LabelTask:
    """One chunk of collection, as a worker process receives it (plain data, no torch objects)."""

    env_kwargs: dict
    teacher: str
    labels: int
    seed: int
    network: dict | None  # the model-file config of the learner's network; None: the teacher plays
    weights: dict | None  # its state dict as numpy arrays
    #: ``time.time()`` (a clock spawned workers share) at which collection stops and keeps the
    #: labels it has (None: no limit); it changes nothing in a chunk that ends before it
    deadline: float | None = None

    def past_deadline(self) -> bool:
        return self.deadline is not None and time.time() >= self.deadline


def _label_values(values: np.ndarray) -> np.ndarray:
    """A teacher's per-action values as a label keeps them: float32, NaN where it has none."""
    return np.where(np.isfinite(values), values, np.nan).astype(np.float32)


def _shared_decisions(teacher, states) -> list:
    """A guided search's decisions and per-action values for many states, in one lockstep search."""
    return [(action, _label_values(values)) for action, values in teacher.act_with_values_batch(states)]


def _teacher_decision(teacher, state):
    """The teacher's action and per-action values (NaN where it has none)."""
    if hasattr(teacher, "act_with_values"):
        action, values = teacher.act_with_values(state)
        return int(action), _label_values(values)
    return int(teacher.act(state)), None


def label_games(task: LabelTask) -> Labels:
    """Play the learner's env from ``task.seed`` until ``task.labels`` decisions with a choice are
    labelled by the teacher; the decisions played are the learner network's greedy ones, or the
    teacher's when there is no network yet. Past ``task.deadline`` (checked before each of the
    teacher's decisions) it stops and returns the labels it has, fewer than ``task.labels``: the
    first of those an uncut chunk of the same seed gives (but for the final scores of the games
    the cut stopped, which are unknown: NaN, as for every game still going when a chunk ends).

    :data:`GAMES_AT_ONCE` games are played side by side (game ``g`` seeded ``task.seed + g``), so
    the network decides for all of them in one forward pass: one position at a time, its forward
    pass cost as much as the teacher's search at L = 3."""
    from atlatl_marl.envs.single_agent import SingleAgentEnv
    from policies import make_policy

    envs = [SingleAgentEnv(**task.env_kwargs) for _ in range(GAMES_AT_ONCE)]
    if task.past_deadline():  # a chunk that starts after the limit (a worker slow to start)
        return Labels.empty(envs[0].observation_space.shape, envs[0].action_space.n)
    net = None
    if task.network is not None:
        import torch

        from atlatl_marl.learn.model_file import build_network

        net = build_network(task.network)
        net.load_state_dict({k: torch.as_tensor(v) for k, v in task.weights.items()})
        net.eval()
    if task.teacher.startswith(SELF_GUIDED):  # expert iteration: the network's own search, one for all games
        from atlatl_marl.learn.network_evaluator import guided_options, guided_search

        options = task.teacher[len(SELF_GUIDED):]
        shared = guided_search(net, task.network, guided_options(options), seed=task.seed,
                               name="az:model=self," + options)
        teachers = [shared] * GAMES_AT_ONCE
    else:
        shared = None
        teachers = [make_policy(task.teacher, seed=task.seed + g) for g in range(GAMES_AT_ONCE)]
    n_actions = envs[0].action_space.n
    observations = np.empty((task.labels, *envs[0].observation_space.shape), np.float16)
    masks = np.empty((task.labels, n_actions), bool)
    actions = np.empty(task.labels, np.int64)
    values = np.full((task.labels, n_actions), np.nan, np.float32)
    scores = np.empty(task.labels, np.float32)
    finals = np.full(task.labels, np.nan, np.float32)
    rows_of: list[list[int]] = [[] for _ in range(GAMES_AT_ONCE)]  # each game's labels so far
    current = []  # (observation, info) of each side-by-side game
    for g, (env, teacher) in enumerate(zip(envs, teachers)):
        current.append(env.reset(seed=task.seed + g))
        if shared is None:
            teacher.reset(task.seed + g)
    games = GAMES_AT_ONCE  # games started
    k = 0
    cut = False
    while k < task.labels and not cut:
        played = np.empty(GAMES_AT_ONCE, np.int64)
        asked = []  # games whose decision is the network's
        for g, (env, teacher) in enumerate(zip(envs, teachers)):
            obs, info = current[g]
            mask = info["action_mask"]
            if mask.sum() == 1 or k >= task.labels:  # no choice: nothing to learn, nothing to ask
                played[g] = int(np.argmax(mask))
                continue
            if task.past_deadline():
                cut = True
                break
            observations[k], masks[k] = obs, mask
            state = envs[g].game_state
            scores[k] = state.score if state.faction_on_move == BLUE else -state.score
            rows_of[g].append(k)
            k += 1
            asked.append(g)
        # the teacher's decisions: one batched search for all the games, or each game's own teacher
        decided = _shared_decisions(shared, [envs[g].game_state for g in asked]) if shared is not None else \
            [_teacher_decision(teachers[g], envs[g].game_state) for g in asked]
        for j, (g, (action, teacher_values)) in enumerate(zip(asked, decided)):
            row = k - len(asked) + j
            actions[row] = action
            if teacher_values is not None:
                values[row] = teacher_values
            played[g] = action
        if cut:
            break
        if net is not None and asked:
            played[asked] = _greedy(net, np.stack([current[g][0] for g in asked]),
                                    np.stack([current[g][1]["action_mask"] for g in asked]))
        for g, (env, teacher) in enumerate(zip(envs, teachers)):
            obs, _, terminated, truncated, info = env.step(int(played[g]))
            if terminated or truncated:
                finals[rows_of[g]] = info["final_score"]
                rows_of[g] = []
                obs, info = env.reset(seed=task.seed + games)
                if shared is None:
                    teacher.reset(task.seed + games)
                games += 1
            current[g] = (obs, info)
    if k < task.labels:
        return Labels(observations[:k], masks[:k], actions[:k], values[:k], scores[:k], finals[:k])
    return Labels(observations, masks, actions, values, scores, finals)


def round_model_path(out: str, round_number: int) -> str:
    """Where ``--keep-rounds`` keeps round ``round_number``'s (counted from 1) own network."""
    return os.path.join(out, ROUND_MODELS_DIR, f"round-{round_number:02d}.pt")


def wall_deadline(state) -> float | None:
    """The run's deadline (``state.deadline``, on ``time.perf_counter()``'s clock) as a
    ``time.time()``, which means the same in spawned workers; None: no limit."""
    return None if state.deadline is None else time.time() + (state.deadline - time.perf_counter())


def _greedy(net, obs, masks, device="cpu") -> np.ndarray:
    """The network's legal argmax for a batch of observations."""
    import torch

    with torch.no_grad():
        q = net(torch.as_tensor(obs, dtype=torch.float32, device=device)).cpu().numpy()
    return np.argmax(np.where(masks, q, -np.inf), axis=1)


def _worker_setup(parent: int) -> None:
    """Each collection worker: one torch thread (the cores are the workers'), and an exit of its
    own once the run's process is gone (killed, SIGKILL included, the pool cannot stop it)."""
    import threading

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_SECONDS)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - the learn extra is installed wherever this runs
        pass


class Collector:
    """The collection workers of a run: ``submit`` a round, get a function that waits for its
    labels. A pool of spawned processes, which :meth:`close` terminates: a worker caught in a
    task by Ctrl-C would otherwise go on to the next one queued, and the run would wait for it."""

    def __init__(self, workers: int):
        import multiprocessing

        self.workers = workers
        self.pool = None if workers == 0 else multiprocessing.get_context("spawn").Pool(
            workers, initializer=_worker_setup, initargs=(os.getpid(),))

    def submit(self, tasks: list[LabelTask]) -> Callable[[], tuple[Labels, float]]:
        """Start the tasks; the returned function waits for them and gives their labels, joined in
        order, and the seconds the workers spent on them (all of them together)."""
        if self.pool is None:  # in this process, when called
            return lambda: _join([timed_label_games(t) for t in tasks])
        pending = [self.pool.apply_async(timed_label_games, (t,)) for t in tasks]
        return lambda: _join([p.get() for p in pending])

    def close(self) -> None:
        """Stop the workers at once: what they still hold is a round the run no longer needs."""
        if self.pool is not None:
            self.pool.terminate()
            self.pool.join()


def timed_label_games(task: LabelTask) -> tuple[Labels, float]:
    """:func:`label_games` and the seconds it took."""
    started = time.perf_counter()
    labels = label_games(task)
    return labels, time.perf_counter() - started


def _join(parts: list[tuple[Labels, float]]) -> tuple[Labels, float]:
    return Labels(*(np.concatenate(arrays) for arrays in zip(*(p[0] for p in parts)))), sum(p[1] for p in parts)


def round_tasks(config, env_kwargs: dict, round_index: int, labels: int, network, weights,
                deadline: float | None = None, teacher: str | None = None) -> list[LabelTask]:
    """The chunks of one round of collection (their seeds depend only on the run and round, not
    on ``deadline``, the ``time.time()`` at which they stop); with mixed sizes, the chunks take
    the sizes in turn, as many labels of each."""

    sizes = tuple(config.sizes or ())
    chunks = -(-CHUNKS_PER_ROUND // len(sizes)) * len(sizes) if sizes else CHUNKS_PER_ROUND
    base = config.seed + LABEL_SEED_OFFSET + ROUND_SEED_STRIDE * chunks * round_index
    tasks = []
    for i, n in enumerate(split_evenly(labels, chunks)):
        kwargs = env_kwargs if not sizes else {**env_kwargs, "size": sizes[i % len(sizes)]}
        if n:
            tasks.append(LabelTask(kwargs, teacher or config.teacher, n, base + ROUND_SEED_STRIDE * i, network,
                                   weights, deadline))
    return tasks


# --- the fit ------------------------------------------------------------------------------------

def value_spread(labels: Labels) -> float:
    """The standard deviation of the teacher's values centred on each state's mean over its legal
    actions: the regression's unit (1.0 when the teacher gives no values)."""
    valued = labels.values[np.isfinite(labels.values).any(axis=1)]  # NaN: illegal, or no value given
    if not len(valued):
        return 1.0
    return max(float(np.nanstd(valued - np.nanmean(valued, axis=1, keepdims=True))), MIN_VALUE_SPREAD)


def label_stakes(values: np.ndarray) -> np.ndarray:
    """Each label's stakes, in the teacher's points: its best value less the mean of its legal
    actions' values (what a uniform pick among them loses); NaN for a label without values."""
    known = np.isfinite(values)
    valued = known.any(axis=1)
    stakes = np.full(len(values), np.nan, np.float32)
    rows = values[valued]
    stakes[valued] = np.nanmax(rows, axis=1) - np.nanmean(rows, axis=1)
    return stakes


def stake_weights(values: np.ndarray) -> np.ndarray:
    """A minibatch's label weights for ``--teacher-weights stakes``: the labels' stakes over
    their mean, so that they average 1 (a label without values weighs 1, as do all when no label
    has stakes). Why: at L = 4 most of the student's regret is in one label in twelve (regret
    above 50 points: 8.5% of the labels, 78% of the regret), while near-ties, where any choice
    is as good, take the same part of an unweighted fit."""
    stakes = label_stakes(values)
    valued = np.isfinite(stakes)
    mean = float(stakes[valued].mean()) if valued.any() else 0.0
    if mean <= 0.0:
        return np.ones(len(values), np.float32)
    return np.where(valued, stakes / mean, 1.0).astype(np.float32)


def teacher_loss(q, actions, masks, values, loss: str, spread: float, temperature: float = 1.0, weights=None):
    """The fit's loss on one minibatch of Q-network outputs ``q``: ``action`` is cross-entropy onto
    the teacher's action among the legal ones; ``values`` regresses each legal output, centred
    on the state's mean, onto the teacher's centred value (in units of ``spread``); ``both`` adds
    them; ``soft`` is cross-entropy onto the softmax of the teacher's values at ``temperature``
    times ``spread``. States without values contribute cross-entropy onto the action only.
    ``weights`` (soft only; one a label, averaging 1) weighs each label's cross-entropy.

    Why ``soft``: at L = 5, 43% of flat-mc's labels (5,000 held out) are exact ties, where its
    argmax is its first best action, and the median gap between its two best values is 2 points;
    fitting that argmax spends the network on tie-breaks, while the softmax asks only for the
    order the values give, and asks it hardest where the gap is large."""
    import torch

    if loss not in TEACHER_LOSSES:
        raise ValueError(f"loss must be one of {', '.join(TEACHER_LOSSES)}, got {loss!r}")
    if loss == "soft":
        known = masks & torch.isfinite(values)
        valued = known.any(dim=1, keepdim=True)
        scaled = torch.where(known, values / (temperature * spread), torch.full_like(q, -1e9))
        one_hot = torch.nn.functional.one_hot(actions, q.shape[1]).to(q.dtype)
        target = torch.where(valued, torch.softmax(scaled, dim=1), one_hot)
        log_p = torch.log_softmax(q.masked_fill(~masks, -1e9), dim=1)
        each = -(target * log_p).sum(dim=1)
        return (each if weights is None else each * weights).mean()
    if weights is not None:
        raise ValueError(f"label weights are for the soft loss, not {loss!r}")
    total = q.new_zeros(())
    if loss in ("action", "both"):
        total = total + torch.nn.functional.cross_entropy(q.masked_fill(~masks, -1e9), actions)
    if loss in ("values", "both"):
        known = masks & torch.isfinite(values)
        rows = known.any(dim=1)
        if bool(rows.any()):
            count = known.sum(dim=1, keepdim=True).clamp(min=1)
            q_known = torch.where(known, q, torch.zeros_like(q))
            v_known = torch.where(known, values, torch.zeros_like(values))
            q_centred = q_known - q_known.sum(dim=1, keepdim=True) / count
            v_centred = (v_known - v_known.sum(dim=1, keepdim=True) / count) / spread
            error = torch.where(known, q_centred - v_centred, torch.zeros_like(q))
            total = total + (error ** 2).sum() / known.sum()
        elif loss == "values":  # no values to regress on: the teacher's action
            total = total + torch.nn.functional.cross_entropy(q.masked_fill(~masks, -1e9), actions)
    return total


#: What the value head is fitted onto (``--value-target``), each less the score so far: the
#: teacher's value of its best action (what the rest of the game adds by the teacher's
#: reckoning), the game's final score as collection played it (the outcome), or their mean.
VALUE_TARGETS = ("search", "outcome", "mean")


def value_targets(values: np.ndarray, scores: np.ndarray, finals: np.ndarray | None = None,
                  target: str = "search") -> np.ndarray:
    """The value head's target of each row, from the side on move (``target``, one of
    :data:`VALUE_TARGETS`): NaN where the teacher gave no values (``search``), where the game
    did not end in its chunk (``outcome``), or where either is missing (``mean``)."""
    if target not in VALUE_TARGETS:
        raise ValueError(f"value target must be one of {VALUE_TARGETS}, got {target!r}")
    if target != "search" and finals is None:
        raise ValueError(f"the {target} value target needs the games' final scores")
    if target == "outcome":  # the fit asks this every minibatch: no teacher's values to reduce
        return finals - scores
    valued = np.isfinite(values).any(axis=1)
    best = np.full(len(scores), np.nan, np.float32)
    best[valued] = np.nanmax(values[valued], axis=1)
    return (best if target == "search" else (best + finals) / 2) - scores


def value_scale_of(labels: Labels, target: str = VALUE_TARGETS[0]) -> float:
    """The value head's unit: the standard deviation of the first fit's value targets (at least 1
    point), so that the head's outputs are about -1..1; the model file keeps it."""
    targets = labels.value_targets(target)
    targets = targets[np.isfinite(targets)]
    return max(float(np.std(targets)), 1.0) if len(targets) else 1.0


def value_loss(estimates, targets):
    """Mean squared error of the value head over the rows with a target (0 with none)."""
    import torch

    known = torch.isfinite(targets)
    if not bool(known.any()):
        return estimates.sum() * 0.0
    return ((estimates[known] - targets[known]) ** 2).mean()


def round_learning_rate(rounds: int, r: int, decay: float = 1.0) -> float:
    """The fit's learning rate in round ``r`` (from 0) of ``rounds``: :data:`TEACHER_LEARNING_RATE`
    in the first, ``decay`` times it in the last, along a half cosine between. A function of the
    round alone, so that a resumed run fits each round as the run it continues would have."""
    if rounds <= 1 or decay == 1.0:
        return TEACHER_LEARNING_RATE
    progress = min(max(r / (rounds - 1), 0.0), 1.0)
    return TEACHER_LEARNING_RATE * (decay + (1.0 - decay) * 0.5 * (1.0 + math.cos(math.pi * progress)))


def label_regrets(values: np.ndarray, chosen: np.ndarray) -> np.ndarray:
    """Each label's regret of the action ``chosen`` for it: the teacher's best value less its
    value of that action, in the teacher's points (NaN for a label without values)."""
    valued = np.isfinite(values).any(axis=1)
    regrets = np.full(len(values), np.nan, np.float64)
    rows = np.flatnonzero(valued)
    regrets[rows] = np.nanmax(values[rows], axis=1) - values[rows, chosen[rows]]
    return regrets


class Fitter:
    """The Q-network's optimiser over the label pool."""

    def __init__(self, q_net, device, seed: int, loss: str, temperature: float = 1.0, weights: str = "equal"):
        import torch

        if weights not in TEACHER_WEIGHTS:
            raise ValueError(f"weights must be one of {', '.join(TEACHER_WEIGHTS)}, got {weights!r}")
        self.q_net, self.device, self.loss, self.temperature = q_net, device, loss, temperature
        self.weights = weights
        self.optimizer = torch.optim.Adam(q_net.parameters(), lr=TEACHER_LEARNING_RATE)
        self.rng = np.random.default_rng(seed)
        self.spread: float | None = None
        # a policy-value network (expert iteration's): its value head, fitted beside the policy
        self.value_net = getattr(q_net, "v_net", None)
        self.value_weight = float(getattr(q_net, "value_weight", 1.0))
        self.value_target = str(getattr(q_net, "value_target", VALUE_TARGETS[0]))
        self.updates = 0
        self.seconds = 0.0

    def fit(self, pool: Labels, updates: int, stop: Callable[[], bool] = lambda: False,
            learning_rate: float = TEACHER_LEARNING_RATE) -> float:
        """``updates`` minibatches drawn from the pool at ``learning_rate`` (fewer if ``stop()``
        turns true: it is asked every :data:`STOP_CHECK_EVERY`); the mean loss."""
        import torch

        if not pool.rows or not updates:
            return float("nan")
        for group in self.optimizer.param_groups:
            group["lr"] = learning_rate
        if self.spread is None:
            self.spread = value_spread(pool)
        if self.value_net is not None and getattr(self.q_net, "value_scale", None) is None:
            self.q_net.value_scale = value_scale_of(pool, self.value_target)
        started = time.perf_counter()
        self.q_net.train()
        losses = []
        for k in range(int(updates)):
            if k % STOP_CHECK_EVERY == STOP_CHECK_EVERY - 1 and stop():
                break
            index = self.rng.integers(0, pool.rows, size=TEACHER_BATCH)
            obs = torch.as_tensor(pool.observations[index], device=self.device).float()
            if self.value_net is None:
                q = self.q_net(obs)
            else:
                features = self.q_net.extract_features(obs, self.q_net.features_extractor)
                q = self.q_net.q_net(features)
            weights = None
            if self.weights == "stakes":
                weights = torch.as_tensor(stake_weights(pool.values[index]), device=self.device)
            loss = teacher_loss(q, torch.as_tensor(pool.actions[index], device=self.device),
                                torch.as_tensor(pool.masks[index], device=self.device),
                                torch.as_tensor(pool.values[index], device=self.device), self.loss, self.spread,
                                self.temperature, weights)
            if self.value_net is not None:
                target = torch.as_tensor(value_targets(pool.values[index], pool.scores[index], pool.finals[index],
                                                       self.value_target) / self.q_net.value_scale, device=self.device)
                loss = loss + self.value_weight * value_loss(self.value_net(features).squeeze(-1), target)
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
            losses.append(float(loss.detach()))
            self.updates += 1
        self.q_net.eval()
        self.seconds += time.perf_counter() - started
        return float(np.mean(losses))

    def greedy(self, labels: Labels) -> np.ndarray:
        """The network's legal argmax for each of ``labels``' observations."""
        chosen = np.empty(labels.rows, np.int64)
        for start in range(0, labels.rows, 4096):
            part = slice(start, start + 4096)
            chosen[part] = _greedy(self.q_net, labels.observations[part], labels.masks[part], self.device)
        return chosen

    def agreement(self, labels: Labels, chosen: np.ndarray | None = None) -> float:
        """The share of ``labels`` whose teacher action is the network's greedy one (``chosen``:
        that greedy choice, when the caller has it already)."""
        if not labels.rows:
            return float("nan")
        chosen = self.greedy(labels) if chosen is None else chosen
        return float(np.mean(chosen == labels.actions))

    def regret(self, labels: Labels, chosen: np.ndarray | None = None) -> float | None:
        """The teacher's value of its best action less that of the network's greedy one (or of
        ``chosen``), in its points, over the labels that have values (None: none have): what the
        network's choices cost by the teacher's reckoning. Unlike the agreement it does not count
        a tie broken the other way, or a near-tie, as a miss."""
        valued = np.isfinite(labels.values).any(axis=1)
        if not valued.any():
            return None
        chosen = self.greedy(Labels(*(a[valued] for a in labels))) if chosen is None else chosen[valued]
        return float(np.mean(label_regrets(labels.values[valued], chosen)))


# --- the rounds ---------------------------------------------------------------------------------

def average_into(average, net, count: int) -> None:
    """Make ``average``'s weights the running mean of ``count`` networks, ``net``'s the newest:
    ``average += (net - average) / count`` (``count`` 1: a copy of ``net``)."""
    import torch

    with torch.no_grad():
        newest = net.state_dict()
        for name, kept in average.state_dict().items():
            if kept.is_floating_point():
                kept.add_(newest[name] - kept, alpha=1.0 / count)
            else:
                kept.copy_(newest[name])


def averaged_rounds(config, rounds_done: int) -> int:
    """How many rounds' weights the network is the mean of, once ``rounds_done`` rounds are done
    (0: averaging is off, or has not begun)."""
    return max(0, min(config.teacher_average, rounds_done - (config.teacher_rounds - config.teacher_average)))


def check(config) -> None:
    """SettingError for a teacher run that cannot work."""
    if config.teacher == NO_TEACHER:
        if config.steps == 0:
            raise SettingError(lambda n: f"{n('steps', 0)} trains nothing without a {n('teacher')}")
        raise SettingError(lambda n: f"{n('algo', TEACHER_ALGORITHM)} needs a {n('teacher')}")
    if config.frame_stack != 1 or not config.teacher_labels:
        raise SettingError(lambda n: f"{n('teacher')} fits a DQN's Q-network to labels: it needs "
                                     f"{n('frame_stack', 1)} and {n('teacher_labels')} above 0")
    try:
        need = label_memory(config)
    except AtlatlError:  # a scenario file that cannot be read: the run says so when it loads it
        need = 0
    machine = physical_memory()
    if machine and need > machine:
        raise SettingError(lambda n: f"the teacher's labels would take about {need / 2**30:.1f} GiB (the pool of "
                                     f"{n('teacher_pool', config.teacher_pool)} and a round's new labels), more than "
                                     f"this machine's {machine / 2**30:.1f} GiB: lower {n('teacher_pool')} or "
                                     f"{n('teacher_labels')}")
    if config.teacher_weights != "equal" and config.teacher_loss != "soft":
        raise SettingError(lambda n: f"{n('teacher_weights', config.teacher_weights)} weighs the soft loss's labels: "
                                     f"it needs {n('teacher_loss', 'soft')}")
    if config.teacher_labels < config.teacher_rounds:
        raise SettingError(lambda n: f"{n('teacher_labels', config.teacher_labels)} is fewer than one label a round "
                                     f"for {n('teacher_rounds', config.teacher_rounds)}: give at least as many "
                                     "labels as rounds")


def label_memory(config) -> int:
    """Bytes the labels hold at their most, before any is made: the pool, a round's new labels
    and the two joined, at :class:`Labels`' own types (float16 observations, a mask byte and a
    float32 value an action, the action), for the largest observation of the run's boards."""
    import numpy as np

    from atlatl_marl import observations as obs_module
    from atlatl_marl.engine.rules import NUM_ACTIONS_RING2
    from atlatl_marl.engine.source import ScenarioSource

    sources = ([ScenarioSource.of(scenario=config.scenario)] if config.scenario is not None else
               [ScenarioSource.of(size=side) for side in (config.sizes or (config.size,))])
    shape = obs_module.OBSERVATIONS[config.obs][1]
    numbers = max(int(np.prod(shape(source.game_for(np.random.default_rng(0))))) for source in sources)
    row = 2 * numbers + NUM_ACTIONS_RING2 * (1 + 4) + 8 + 4
    per_round = -(-config.teacher_labels // max(1, config.teacher_rounds))
    return (2 * min(config.teacher_pool, config.teacher_labels) + 2 * per_round) * row


def physical_memory() -> int | None:
    """This machine's memory in bytes (None where the system does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def sections(config) -> tuple:
    """The teacher's settings, and masked DQN's when the run goes on with ``--steps``."""
    return (TeacherSettings, ReturnSettings, dqn.DQNSettings) if config.steps else (TeacherSettings,)


def build(config, env, device: str, tensorboard: str | None = None):
    """The network to fit: a masked DQN's, so that ``--steps`` can go on from it."""
    return dqn.build(config, env, device, tensorboard, masked=True)


def run(run) -> dict:
    """The teacher's rounds (:func:`learn_from_teacher`), then masked DQN for ``--steps``."""
    from atlatl_marl.learn.run_loop import learn_steps

    config, model, state = run.config, run.model, run.state
    warm_start = None
    if config.steps and run.latest is None and config.demonstrations:
        warm_start = dqn.warm_start_model(config, model)
    elif config.steps and run.latest is not None:
        dqn.keep_demonstrations(config, model)
    summary = None
    if state.teacher_round < config.teacher_rounds and not state.out_of_time():
        summary = learn_from_teacher(run)
    if config.steps:
        learn_steps(run, dqn.MASKED_DQN.upper().replace("-", "_"))
    return {"warm_start": warm_start, "teacher": summary} if config.steps else {"teacher": summary}


def learn_from_teacher(run, guided: str | None = None, guided_from_round: int = FIRST_GUIDED_ROUND) -> dict:
    """Fit the run's Q-network to ``config.teacher`` over ``config.teacher_rounds`` rounds (see
    the module's docstring), from the round after ``run.state.teacher_round`` (a resumed run's:
    its pool of labels and the loss's unit come back from the checkpoint, and collection goes
    on with the network as it was saved).
    Each round is evaluated (``run.evaluate``), logged, recorded (TensorBoard) and checkpointed.
    Returns the rounds' summary for ``model.json``. With ``guided`` (expert iteration's
    network-guided search), the rounds from ``guided_from_round`` (counted from 1) on learn from
    it instead of ``config.teacher``.

    With ``config.teacher_average`` = K, the network the run ends with is the mean of its
    weights after each of the last K rounds (stochastic weight averaging, Izmailov et al. 2018):
    one round's fit moves the greedy policy by more than the noise of a 200-game evaluation, and
    the mean of the late rounds is one of them less the wander. The mean is kept here, beside
    the network, and saved in each checkpoint, so a resumed run goes on with it; the last
    round's evaluation and checkpoint are of the mean, and the last round's own network is kept
    as ``last-round.pt`` beside the model."""
    from atlatl_marl.learn.model_file import inference_state_dict, model_config, save_model
    from atlatl_marl.learn.run_loop import elapsed

    config, model, state, log = run.config, run.model, run.state, run.log
    evaluate = run.evaluate if config.eval_games else None
    start_round = state.teacher_round
    q_net = model.q_net
    per_round = split_evenly(config.teacher_labels, config.teacher_rounds)
    fitter = Fitter(q_net, model.device, config.seed + ROUND_SEED_STRIDE * start_round, config.teacher_loss,
                    config.teacher_temperature, config.teacher_weights)
    fitter.updates, fitter.seconds = state.teacher_updates, state.teacher_fit_seconds  # a resumed run's earlier parts
    # the running mean of the networks starts as a copy of the untrained one (only its count-1
    # step, a copy of the first averaged round, reads it); a checkpoint brings its own back
    average = copy.deepcopy(model.q_net_target)
    saved = (run.checkpointer.tensors or {}) if run.latest is not None else {}
    if saved.get(AVERAGE_TENSORS):
        average.load_state_dict(saved[AVERAGE_TENSORS])
    if saved.get(VALUE_SCALE_TENSORS) and getattr(q_net, "v_net", None) is not None:
        q_net.value_scale = float(saved[VALUE_SCALE_TENSORS]["scale"])
    if saved.get(VALUE_SPREAD_TENSORS):  # the loss's unit stays the first fit's
        fitter.spread = float(saved[VALUE_SPREAD_TENSORS]["spread"])
    writer = None
    if run.tensorboard is not None:
        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(os.path.join(run.tensorboard, TEACHER_LOG))
    collector = Collector(config.teacher_workers)
    obs_shape, n_actions = tuple(model.observation_space.shape), int(model.action_space.n)
    pool = Labels.empty(obs_shape, n_actions)
    if run.latest is not None:  # a resumed run fits on the pool it had
        kept = run.checkpointer.restored_labels(Labels._fields, lambda a: Labels.checked(a, obs_shape, n_actions),
                                                optional=("finals",))
        if kept is not None:
            pool = pool.joined(kept, config.teacher_pool)
    labelled = state.teacher_labels  # a resumed run counts its earlier parts' labels too
    label_seconds = state.teacher_label_seconds  # the workers' time collecting, all of them together
    fitted_once = start_round > 0  # the teacher plays until the network has been fitted once

    def submit(r: int):
        """Start round ``r``'s collection (the next round's starts before this round's fit); it
        stops at the run's deadline."""
        deadline = wall_deadline(state)
        if not fitted_once:
            return collector.submit(round_tasks(config, run.env_kwargs, r, per_round[r], None, None, deadline))
        weights = {k: v.detach().cpu().numpy() for k, v in inference_state_dict(model).items()}
        search = guided if guided is not None and r + 1 >= guided_from_round else None
        return collector.submit(round_tasks(config, run.env_kwargs, r, per_round[r], model_config(config, model),
                                            weights, deadline, teacher=search))

    def checkpoint(new_labels: Labels | None = None) -> None:
        """Save the run, with the round's new labels (the pool is the newest of them)."""
        import torch

        tensors = {AVERAGE_TENSORS: average.state_dict()}
        if getattr(q_net, "value_scale", None) is not None:
            tensors[VALUE_SCALE_TENSORS] = {"scale": torch.tensor(float(q_net.value_scale), dtype=torch.float64)}
        if fitter.spread is not None:
            tensors[VALUE_SPREAD_TENSORS] = {"spread": torch.tensor(float(fitter.spread), dtype=torch.float64)}
        run.checkpointer.save(model, state.saved(), tensors=tensors,
                              labels=None if new_labels is None else new_labels.arrays(),
                              labels_kept=config.teacher_pool)

    def end_with_mean() -> None:
        """The network becomes the mean; its own last weights are kept beside the model, so the
        two can be compared on the same games."""
        save_model(os.path.join(config.out, LAST_ROUND_MODEL_FILE), inference_state_dict(model),
                   model_config(config, model))
        q_net.load_state_dict(average.state_dict())

    try:
        pending = submit(start_round)
        for r in range(start_round, config.teacher_rounds):
            # collect: the round's labels, while the next round's collection starts
            labels, seconds = pending()
            pending = None
            label_seconds += seconds
            cut = labels.rows < per_round[r]  # the time limit came while it collected
            if cut and not labels.rows:  # nothing to fit: not counted, and a resume collects it whole
                state.teacher_label_seconds = label_seconds
                state.stopped_at_time_limit = True
                log(f"teacher round {r + 1}/{config.teacher_rounds}: cut at the --max-minutes limit before its "
                    f"first label, not counted (a --resume collects it whole), {elapsed(state.wall_seconds())}")
                checkpoint()  # the time spent, so that a resume knows it
                break
            labelled += labels.rows
            agreement = regret = None
            if fitted_once:  # one forward pass over the new labels serves both
                chosen = fitter.greedy(labels)
                agreement, regret = fitter.agreement(labels, chosen), fitter.regret(labels, chosen)
            pool = pool.joined(labels, config.teacher_pool)
            if r + 1 < config.teacher_rounds and not cut and not state.out_of_time():
                pending = submit(r + 1)
            # fit, and average the last rounds' networks
            learning_rate = round_learning_rate(config.teacher_rounds, r, config.teacher_lr_decay)
            loss = fitter.fit(pool, config.teacher_updates, state.out_of_time, learning_rate)
            fitted_once = True
            state.teacher_round = r + 1
            if config.keep_rounds:
                kept = round_model_path(config.out, r + 1)
                os.makedirs(os.path.dirname(kept), exist_ok=True)
                save_model(kept, inference_state_dict(model), model_config(config, model))
            state.teacher_labels, state.teacher_label_seconds = labelled, label_seconds
            state.teacher_updates, state.teacher_fit_seconds = fitter.updates, fitter.seconds
            averaged = averaged_rounds(config, state.teacher_round)
            if averaged:
                average_into(average, q_net, averaged)
            last_round = state.teacher_round == config.teacher_rounds
            if last_round and averaged:
                end_with_mean()
            # evaluate, log, record, checkpoint
            line = (f"teacher round {r + 1}/{config.teacher_rounds}: {labelled:,} labels, pool {pool.rows:,}, "
                    f"loss {loss:.3f}")
            if config.teacher_lr_decay != 1.0:
                line += f", learning rate {learning_rate:.2g}"
            if cut:
                line += f", cut at the --max-minutes limit with {labels.rows:,} of its {per_round[r]:,} labels"
            if agreement is not None:
                line += f", agreement on new labels {agreement:.2f}"
            if regret is not None:
                line += f", regret {regret:.1f}"
            if last_round and averaged:
                line += f", the mean of the last {averaged} rounds' weights"
            scalars = {"teacher/loss": loss, "teacher/pool": pool.rows, "teacher/agreement": agreement,
                       "teacher/regret": regret}
            if evaluate is not None:
                result = {**evaluate(model), "round": r + 1, "labels": labelled, "phase": "teacher",
                          "elapsed": round(state.wall_seconds(), 1)}
                state.evaluations.append(result)
                line += f", score {result['mean']:+.1f} +- {result['sem']:.1f} ({result['games']} games)"
                scalars.update({"eval/mean_score": result["mean"], "eval/sem": result["sem"]})
            log(f"{line}, {elapsed(state.wall_seconds())}")
            if writer is not None:
                for name, value in scalars.items():
                    if value is not None:
                        writer.add_scalar(name, value, labelled)
                writer.flush()
            checkpoint(labels)
            if cut or (state.out_of_time() and not last_round):
                state.stopped_at_time_limit = True
                if pending is not None:  # the next round's collection, cut at the limit: dropped
                    try:
                        dropped = pending()[0].rows
                    except Exception:  # noqa: BLE001 - its labels are dropped whatever became of them
                        dropped = None
                    if dropped != 0:
                        log(f"teacher: the {'' if dropped is None else f'{dropped:,} '}labels of round {r + 2} "
                            "collected before the limit are dropped (a --resume collects that round whole)")
                break
    finally:
        collector.close()
        if writer is not None:
            writer.close()
    averaged = averaged_rounds(config, state.teacher_round)
    if state.stopped_at_time_limit:
        log(f"teacher: stopped at the --max-minutes limit after {state.teacher_round} of {config.teacher_rounds} "
            f"rounds, {labelled:,} labels in all, {elapsed(state.wall_seconds())}")
    if state.stopped_at_time_limit and averaged and state.teacher_round < config.teacher_rounds:
        # the checkpoint keeps the network and its mean apart, for --resume; the model is the mean
        # (a cut last round ended with it already)
        end_with_mean()
        log(f"teacher: stopped at the time limit; the model is the mean of the last {averaged} rounds' weights")
        if evaluate is not None:
            state.evaluations.append({**evaluate(model), "round": state.teacher_round, "labels": labelled,
                                      "phase": "teacher-average", "elapsed": round(state.wall_seconds(), 1)})
    model.q_net_target.load_state_dict(q_net.state_dict())  # masked DQN's steps, if any, start from it
    return {"teacher": config.teacher, "rounds": state.teacher_round, "labels": labelled, "updates": fitter.updates,
            "loss": config.teacher_loss, "pool": pool.rows, "workers": config.teacher_workers,
            "averaged_rounds": averaged,
            "value_spread": fitter.spread,
            "labels_per_second": round(labelled / label_seconds, 1) if label_seconds > 0 else None,
            "label_worker_seconds": round(label_seconds, 1), "fit_seconds": round(fitter.seconds, 1)}


def describe(config) -> str:
    text = (f"teacher {config.teacher}: {config.teacher_labels:,} labels in {config.teacher_rounds} rounds"
            + (f", the last {config.teacher_average} averaged" if config.teacher_average else ""))
    return text + (f", then {dqn.MASKED_DQN} {config.steps:,} steps" if config.steps else "")


def summary(meta: dict) -> list:
    """What ``atlatl train`` prints of a teacher run."""
    lines = []
    teacher = meta.get("teacher")
    if teacher:
        lines.append(f"trained {TEACHER_ALGORITHM} ({meta['net']} net, {meta['obs']} obs), learning from {teacher['teacher']}: "
                     f"{teacher['labels']:,} labels ({teacher['labels_per_second']} labels/s) in {teacher['rounds']} "
                     f"rounds, {teacher['updates']:,} minibatches")
    if meta["steps"]:
        lines.append(f"then trained {dqn.MASKED_DQN} for {meta['steps']} steps ({meta['steps_per_second']} steps/s)")
    return lines


register_algorithm(Algorithm(TEACHER_ALGORITHM, "fit the network to a teacher's decisions in rounds (expert "
                             "iteration), then masked DQN for --steps", build=build, run=run,
                             settings=TeacherSettings, sections=sections, check=check,
                             preflight=lambda config: dqn.preflight(config) if config.steps else None,
                             describe=describe, summary=summary, masked=True))


__all__ = ["Collector", "Fitter", "LabelTask", "Labels", "TeacherSettings", "average_into", "averaged_rounds",
           "label_games", "learn_from_teacher", "round_tasks", "run", "teacher_loss", "value_spread"]
