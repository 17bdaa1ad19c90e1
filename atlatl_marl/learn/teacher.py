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

Collection runs in worker processes over the compiled engine while the main process trains on
the labels it has (round ``r``'s collection plays the network of round ``r - 1``), so the two
cores both work. A round's labels are split into a fixed number of chunks, each seeded on its
own, so the labels do not depend on the number of workers. The teacher's time is the run's
time: ``--max-minutes`` bounds the whole of it, and ``model.json`` records labels/s. Pass-Agg
as teacher over one round is the warm start of :mod:`atlatl_marl.learn.warm_start`.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np

from atlatl_marl.learn.config import TEACHER_LOSSES, TrainConfig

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


class Labels(NamedTuple):
    """The teacher's labels of some of the learner's decisions (only those with a choice: more
    than one legal action). Observations are kept as float16, half the memory of the pool."""

    observations: np.ndarray  # float16 (n, *obs_shape)
    masks: np.ndarray  # bool (n, actions)
    actions: np.ndarray  # int64 (n,)
    values: np.ndarray  # float32 (n, actions): the teacher's value per legal action, NaN elsewhere or unknown

    @classmethod
    def empty(cls, obs_shape, actions: int) -> "Labels":
        return cls(np.empty((0, *obs_shape), np.float16), np.empty((0, actions), bool), np.empty(0, np.int64),
                   np.empty((0, actions), np.float32))

    @property
    def rows(self) -> int:
        return len(self.actions)

    def joined(self, other: "Labels", limit: int) -> "Labels":
        """These labels and ``other``'s, keeping the newest ``limit``."""
        return Labels(*(np.concatenate([a, b])[-limit:] for a, b in zip(self, other)))


@dataclass(frozen=True)
class LabelTask:
    """One chunk of collection, as a worker process receives it (plain data, no torch objects)."""

    env_kwargs: dict
    teacher: str
    labels: int
    seed: int
    network: dict | None  # the model-file config of the learner's network; None: the teacher plays
    weights: dict | None  # its state dict as numpy arrays


def _teacher_decision(teacher, state):
    """The teacher's action and per-action values (NaN where it has none)."""
    if hasattr(teacher, "act_with_values"):
        action, values = teacher.act_with_values(state)
        return int(action), np.where(np.isfinite(values), values, np.nan).astype(np.float32)
    return int(teacher.act(state)), None


def label_games(task: LabelTask) -> Labels:
    """Play the learner's env from ``task.seed`` until ``task.labels`` decisions with a choice are
    labelled by the teacher; the decisions played are the learner network's greedy ones, or the
    teacher's when there is no network yet.

    :data:`GAMES_AT_ONCE` games are played side by side (game ``g`` seeded ``task.seed + g``), so
    the network decides for all of them in one forward pass: one position at a time, its forward
    pass cost as much as the teacher's search at L = 3."""
    from atlatl_marl.envs.single_agent import SingleAgentEnv
    from policies import make_policy

    net = None
    if task.network is not None:
        import torch

        from atlatl_marl.learn.model_file import build_network

        net = build_network(task.network)
        net.load_state_dict({k: torch.as_tensor(v) for k, v in task.weights.items()})
        net.eval()
    envs = [SingleAgentEnv(**task.env_kwargs) for _ in range(GAMES_AT_ONCE)]
    teachers = [make_policy(task.teacher, seed=task.seed + g) for g in range(GAMES_AT_ONCE)]
    n_actions = envs[0].action_space.n
    observations = np.empty((task.labels, *envs[0].observation_space.shape), np.float16)
    masks = np.empty((task.labels, n_actions), bool)
    actions = np.empty(task.labels, np.int64)
    values = np.full((task.labels, n_actions), np.nan, np.float32)
    current = []  # (observation, info) of each side-by-side game
    for g, (env, teacher) in enumerate(zip(envs, teachers)):
        current.append(env.reset(seed=task.seed + g))
        teacher.reset(task.seed + g)
    games = GAMES_AT_ONCE  # games started
    k = 0
    while k < task.labels:
        played = np.empty(GAMES_AT_ONCE, np.int64)
        asked = []  # games whose decision is the network's
        for g, (env, teacher) in enumerate(zip(envs, teachers)):
            obs, info = current[g]
            mask = info["action_mask"]
            if mask.sum() == 1 or k >= task.labels:  # no choice: nothing to learn, nothing to ask
                played[g] = int(np.argmax(mask))
                continue
            action, teacher_values = _teacher_decision(teacher, env.game_state)
            observations[k], masks[k], actions[k] = obs, mask, action
            if teacher_values is not None:
                values[k] = teacher_values
            k += 1
            played[g] = action
            asked.append(g)
        if net is not None and asked:
            played[asked] = _greedy(net, np.stack([current[g][0] for g in asked]),
                                    np.stack([current[g][1]["action_mask"] for g in asked]))
        for g, (env, teacher) in enumerate(zip(envs, teachers)):
            obs, _, terminated, truncated, info = env.step(int(played[g]))
            if terminated or truncated:
                obs, info = env.reset(seed=task.seed + games)
                teacher.reset(task.seed + games)
                games += 1
            current[g] = (obs, info)
    return Labels(observations, masks, actions, values)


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
    """The collection workers of a run: ``submit`` a round, get a future of its labels."""

    def __init__(self, workers: int):
        import multiprocessing

        self.workers = workers
        self.pool = None if workers == 0 else ProcessPoolExecutor(
            workers, mp_context=multiprocessing.get_context("spawn"), initializer=_worker_setup,
            initargs=(os.getpid(),))

    def submit(self, tasks: list[LabelTask]) -> Callable[[], tuple[Labels, float]]:
        """Start the tasks; the returned function waits for them and gives their labels, joined in
        order, and the seconds the workers spent on them (all of them together)."""
        if self.pool is None:  # in this process, when called
            return lambda: _join([timed_label_games(t) for t in tasks])
        futures: list[Future] = [self.pool.submit(timed_label_games, t) for t in tasks]
        return lambda: _join([f.result() for f in futures])

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=False, cancel_futures=True)


def timed_label_games(task: LabelTask) -> tuple[Labels, float]:
    """:func:`label_games` and the seconds it took."""
    started = time.perf_counter()
    labels = label_games(task)
    return labels, time.perf_counter() - started


def _join(parts: list[tuple[Labels, float]]) -> tuple[Labels, float]:
    return Labels(*(np.concatenate(arrays) for arrays in zip(*(p[0] for p in parts)))), sum(p[1] for p in parts)


def round_tasks(config: TrainConfig, env_kwargs: dict, round_index: int, labels: int, network, weights) -> list[LabelTask]:
    """The chunks of one round of collection (their seeds depend only on the run and round); with
    mixed sizes, the chunks take the sizes in turn, as many labels of each."""
    from atlatl_marl.envs.vector import split_evenly

    sizes = tuple(config.sizes or ())
    chunks = -(-CHUNKS_PER_ROUND // len(sizes)) * len(sizes) if sizes else CHUNKS_PER_ROUND
    base = config.seed + LABEL_SEED_OFFSET + ROUND_SEED_STRIDE * chunks * round_index
    tasks = []
    for i, n in enumerate(split_evenly(labels, chunks)):
        kwargs = env_kwargs if not sizes else {**env_kwargs, "size": sizes[i % len(sizes)]}
        if n:
            tasks.append(LabelTask(kwargs, config.teacher, n, base + ROUND_SEED_STRIDE * i, network, weights))
    return tasks


# --- the fit ------------------------------------------------------------------------------------

def value_spread(labels: Labels) -> float:
    """The standard deviation of the teacher's values centred on each state's mean over its legal
    actions: the regression's unit (1.0 when the teacher gives no values)."""
    valued = labels.values[np.isfinite(labels.values).any(axis=1)]  # NaN: illegal, or no value given
    if not len(valued):
        return 1.0
    return max(float(np.nanstd(valued - np.nanmean(valued, axis=1, keepdims=True))), MIN_VALUE_SPREAD)


def teacher_loss(q, actions, masks, values, loss: str, spread: float, temperature: float = 1.0):
    """The fit's loss on one minibatch of Q-network outputs ``q``: ``action`` is cross-entropy onto
    the teacher's action among the legal ones; ``values`` regresses each legal output, centred
    on the state's mean, onto the teacher's centred value (in units of ``spread``); ``both`` adds
    them; ``soft`` is cross-entropy onto the softmax of the teacher's values at ``temperature``
    times ``spread``. States without values contribute cross-entropy onto the action only.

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
        return -(target * log_p).sum(dim=1).mean()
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


class Fitter:
    """The Q-network's optimiser over the label pool."""

    def __init__(self, q_net, device, seed: int, loss: str, temperature: float = 1.0):
        import torch

        self.q_net, self.device, self.loss, self.temperature = q_net, device, loss, temperature
        self.optimizer = torch.optim.Adam(q_net.parameters(), lr=TEACHER_LEARNING_RATE)
        self.rng = np.random.default_rng(seed)
        self.spread: float | None = None
        self.updates = 0
        self.seconds = 0.0

    def fit(self, pool: Labels, updates: int, stop: Callable[[], bool] = lambda: False) -> float:
        """``updates`` minibatches drawn from the pool (fewer if ``stop()`` turns true: it is asked
        every 100); the mean loss."""
        import torch

        if not pool.rows or not updates:
            return float("nan")
        if self.spread is None:
            self.spread = value_spread(pool)
        started = time.perf_counter()
        self.q_net.train()
        losses = []
        for k in range(int(updates)):
            if k % 100 == 99 and stop():
                break
            index = self.rng.integers(0, pool.rows, size=TEACHER_BATCH)
            obs = torch.as_tensor(pool.observations[index], device=self.device).float()
            q = self.q_net(obs)
            loss = teacher_loss(q, torch.as_tensor(pool.actions[index], device=self.device),
                                torch.as_tensor(pool.masks[index], device=self.device),
                                torch.as_tensor(pool.values[index], device=self.device), self.loss, self.spread,
                                self.temperature)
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
        values = labels.values[valued]
        chosen = self.greedy(Labels(*(a[valued] for a in labels))) if chosen is None else chosen[valued]
        return float(np.mean(np.nanmax(values, axis=1) - values[np.arange(len(chosen)), chosen]))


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


def averaged_rounds(config: TrainConfig, rounds_done: int) -> int:
    """How many rounds' weights the network is the mean of, once ``rounds_done`` rounds are done
    (0: averaging is off, or has not begun)."""
    return max(0, min(config.teacher_average, rounds_done - (config.teacher_rounds - config.teacher_average)))


def learn_from_teacher(config: TrainConfig, model, state, env_kwargs: dict, evaluate: Callable[[], dict] | None,
                       checkpoint: Callable[[], None] | None, log: Callable[[str], None],
                       record: Callable[[int, dict], None] | None = None) -> dict:
    """Fit ``model``'s Q-network to ``config.teacher`` over ``config.teacher_rounds`` rounds (see the
    module's docstring), from the round after ``state.teacher_round`` (a resumed run's: its
    earlier labels are not kept, and collection goes on with the network as it was saved).

    ``state`` is the run's :class:`~atlatl_marl.learn.run_loop.RunState` (its clock and deadline,
    the rounds done; each round's evaluation is appended to its evaluations); ``evaluate()`` plays
    the current network; ``checkpoint()`` saves the run after a round; ``record(labels, scalars)``
    keeps each round's figures (TensorBoard). Returns the phase's summary for ``model.json``.

    With ``config.teacher_average`` = K, the network the phase ends with is the mean of its
    weights after each of the last K rounds (stochastic weight averaging, Izmailov et al. 2018):
    one round's fit moves the greedy policy by more than the noise of a 200-game evaluation, and
    the mean of the late rounds is one of them less the wander. The running mean lives in the
    target network, which learning from labels does not use and every checkpoint keeps, so a
    resumed run goes on with it; the last round's evaluation and checkpoint are of the mean, and
    the last round's own network is kept as ``last-round.pt`` beside the model."""
    from atlatl_marl.envs.vector import split_evenly
    from atlatl_marl.learn.checkpoints import LAST_ROUND_MODEL_FILE
    from atlatl_marl.learn.model_file import inference_state_dict, model_config, save_model
    from atlatl_marl.learn.run_loop import elapsed

    start_round = state.teacher_round
    q_net = model.q_net
    network = model_config(config, model)
    obs_shape, n_actions = tuple(model.observation_space.shape), int(model.action_space.n)
    per_round = split_evenly(config.teacher_labels, config.teacher_rounds)
    fitter = Fitter(q_net, model.device, config.seed + ROUND_SEED_STRIDE * start_round, config.teacher_loss,
                     config.teacher_temperature)
    collector = Collector(config.teacher_workers)
    pool = Labels.empty(obs_shape, n_actions)
    labelled = 0
    label_seconds = 0.0  # the workers' time collecting, all of them together
    fitted_once = start_round > 0

    def weights():
        if not fitted_once:
            return None, None  # the teacher plays until the network has been fitted once
        return network, {k: v.detach().cpu().numpy() for k, v in inference_state_dict(model).items()}

    def end_with_mean():
        """The network becomes the mean; its own last weights are kept beside the model, so the
        two can be compared on the same games."""
        save_model(os.path.join(config.out, LAST_ROUND_MODEL_FILE), inference_state_dict(model), network)
        q_net.load_state_dict(model.q_net_target.state_dict())

    def submit(r: int):
        net_cfg, net_weights = weights()
        return collector.submit(round_tasks(config, env_kwargs, r, per_round[r], net_cfg, net_weights))

    try:
        pending = submit(start_round)
        for r in range(start_round, config.teacher_rounds):
            labels, seconds = pending()
            label_seconds += seconds
            labelled += labels.rows
            agreement = regret = None
            if fitted_once:  # one forward pass over the new labels serves both
                chosen = fitter.greedy(labels)
                agreement, regret = fitter.agreement(labels, chosen), fitter.regret(labels, chosen)
            pool = pool.joined(labels, config.teacher_pool)
            if r + 1 < config.teacher_rounds and not state.out_of_time():
                pending = submit(r + 1)
            loss = fitter.fit(pool, config.teacher_updates, state.out_of_time)
            fitted_once = True
            state.teacher_round = r + 1
            averaged = averaged_rounds(config, state.teacher_round)
            if averaged:
                average_into(model.q_net_target, q_net, averaged)
            last_round = state.teacher_round == config.teacher_rounds
            if last_round and averaged:
                end_with_mean()
            line = (f"teacher round {r + 1}/{config.teacher_rounds}: {labelled:,} labels, pool {pool.rows:,}, "
                    f"loss {loss:.3f}")
            if agreement is not None:
                line += f", agreement on new labels {agreement:.2f}"
            if regret is not None:
                line += f", regret {regret:.1f}"
            if last_round and averaged:
                line += f", the mean of the last {averaged} rounds' weights"
            result = None
            if evaluate is not None:
                result = {**evaluate(), "round": r + 1, "labels": labelled, "phase": "teacher",
                          "elapsed": round(state.wall_seconds(), 1)}
                state.evaluations.append(result)
                line += f", score {result['mean']:+.1f} +- {result['sem']:.1f} ({result['games']} games)"
            log(f"{line}, {elapsed(state.wall_seconds())}")
            if record is not None:
                scalars = {"teacher/loss": loss, "teacher/pool": pool.rows}
                if agreement is not None:
                    scalars["teacher/agreement"] = agreement
                if regret is not None:
                    scalars["teacher/regret"] = regret
                if result is not None:
                    scalars.update({"eval/mean_score": result["mean"], "eval/sem": result["sem"]})
                record(labelled, scalars)
            if checkpoint is not None:
                checkpoint()
            if state.out_of_time() and not last_round:
                state.stopped_at_time_limit = True
                break
    finally:
        collector.close()
    averaged = averaged_rounds(config, state.teacher_round)
    if state.stopped_at_time_limit and averaged:
        # the checkpoint keeps the network and its mean apart, for --resume; the model is the mean
        end_with_mean()
        log(f"teacher: stopped at the time limit; the model is the mean of the last {averaged} rounds' weights")
        if evaluate is not None:
            state.evaluations.append({**evaluate(), "round": state.teacher_round, "labels": labelled,
                                      "phase": "teacher-average", "elapsed": round(state.wall_seconds(), 1)})
    model.q_net_target.load_state_dict(q_net.state_dict())
    return {"teacher": config.teacher, "rounds": state.teacher_round, "labels": labelled, "updates": fitter.updates,
            "loss": config.teacher_loss, "pool": pool.rows, "workers": config.teacher_workers,
            "averaged_rounds": averaged,
            "value_spread": fitter.spread,
            "labels_per_second": round(labelled / label_seconds, 1) if label_seconds > 0 else None,
            "label_worker_seconds": round(label_seconds, 1), "fit_seconds": round(fitter.seconds, 1)}


__all__ = ["Collector", "Fitter", "LabelTask", "Labels", "average_into", "averaged_rounds", "label_games",
           "learn_from_teacher", "round_tasks", "teacher_loss", "value_spread"]
