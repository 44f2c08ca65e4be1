"""Look inside a trained run: what the hypernetwork generates for each task, and how it moves in a trial.

    run = load_run("runs/grid_bias")            # config.json + the latest orbax checkpoint of the run
    roll = rollout(run, task_set(run))          # one trial per task, every step recorded
    roll.embedding                              # (T, B, dz) the hypernetwork's input e at every step
    roll.params                                 # the generated base pytree, leaves (T, B, *shape)
    roll.summary                                # or, for big bases, per layer (T, B): norm, distance and
                                                #   cosine to the trial's last-step parameters
    cosine_matrix(flatten(generated(run, roll.embedding[-1])))      # similarity across tasks
    layer_distance(roll.params, last_step(roll.params), lead=2)     # distance per layer, (T, B) each
    pca(roll.embedding)                                             # projection of the embeddings

The generated parameters are a pure function of the embedding (`generated`), so a rollout keeps only
the embeddings and builds parameters from them afterwards: in full when they fit (`params="full"`),
else as a per-layer summary computed one time step at a time (`params="summary"`), which stays small
for any base size. Nothing here writes to the run directory.

Base pytrees are `{layer: {"kernel": (in, out), "bias": (out,)}}` (networks/base.py), with any number of
leading batch axes (`lead`) in front of every leaf.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from hyperjax.agent import Agent, init_params, latent_size
from hyperjax.config import SCHEMES, Config, ConfigError
from hyperjax.networks.base import BASE_SIZES, base_shapes, layer_names
from hyperjax.networks.film import film_generate
from hyperjax.networks.hypernetwork import generate
from hyperjax.rundir import Members, RunDirError, read_metrics
from hyperjax.train import Trainer, TrainState, make_train, make_trial

FULL_PARAMS_LIMIT = 2**26  # floats (256 MB): `params="auto"` keeps full parameters up to this, else a summary


class AnalysisError(RunDirError):
    """A run directory that cannot be analysed; the message is one line for the user."""


def _one_line(e: BaseException, limit: int = 160) -> str:
    text = " ".join(str(e).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


# --- loading a run ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Run:
    """A run directory, loaded: its config, the trainer built from it and the restored state."""

    path: Path
    experiment: str
    config: Config
    members: Members
    trainer: Trainer
    state: TrainState  # the whole vmapped state; leading axis = member (seed x learning rate)
    step: int  # the checkpoint's step: chunks trained

    @property
    def labels(self) -> list[str]:
        return self.members.labels

    def member(self, i: int = 0) -> TrainState:
        """The state of member `i` alone (no leading axis)."""
        if not 0 <= i < self.members.size:
            raise AnalysisError(f"member {i} out of range: {self.path} has {self.members.size} "
                                f"({', '.join(self.labels)})")
        return jax.tree.map(lambda x: x[i], self.state)


def load_run(path, step: int | None = None) -> Run:
    """Load the run in directory `path` (what `hyperjax run --out` wrote): its config.json and the checkpoint
    at `step` (default: the newest intact one), restored by `rundir` as `hyperjax run --resume` does."""
    from hyperjax.rundir import RunDirError, load

    path = Path(path)
    try:
        rd = load(path)
        trainer = make_train(rd.config, rd.members.inits)
        state, step = rd.restore(step=step)
    except RunDirError as e:
        raise AnalysisError(str(e)) from None
    except (ConfigError, ValueError) as e:
        raise AnalysisError(f"{path / 'config.json'} cannot be built into a trainer: {_one_line(e)}") from None
    return Run(path, rd.experiment, rd.config, rd.members, trainer, state, step)


def learning_curve(path) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(frames (C,), trial return per member (C, members), member labels) from a run's metrics.csv."""
    path = Path(path)
    if not (path / "metrics.csv").exists():
        raise AnalysisError(f"{path} has no metrics.csv; is it a run directory?")
    try:
        return read_metrics(path)
    except (RunDirError, KeyError, ValueError) as e:
        raise AnalysisError(f"{path / 'metrics.csv'} is unreadable: {_one_line(e)}") from None


# --- tasks -----------------------------------------------------------------------------------


def task_set(run: Run, n: int = 8, key: jax.Array | None = None):
    """Tasks worth comparing, batched (leaves (B, ...)): every Grid-World goal; both directions of
    Cheetah-Dir and Ant-Dir (its two angles); else `n` tasks drawn from the task distribution. A mixture of task
    classes (ML10) draws its own tasks per class and has none to give (AnalysisError)."""
    from hyperjax_envs import MixtureTrial

    env = run.trainer.trial.env
    name = run.config.env
    if isinstance(run.trainer.trial, MixtureTrial):
        raise AnalysisError(f"{name} is a mixture of task classes, which draws its tasks itself: analyse one class's "
                            "trial with hyperjax.playback.play_trial (task = the class's index)")
    if name == "grid_world":
        from hyperjax_envs.grid_world import GridTask, goal_cells

        return GridTask(goal=jnp.asarray(goal_cells(env.size)))
    if name == "cheetah_dir":
        from hyperjax_envs.mujoco.cheetah_dir import CheetahDirTask

        return CheetahDirTask(direction=jnp.asarray([1.0, -1.0]))
    if name == "ant_dir":
        from hyperjax_envs.mujoco.ant_dir import AntDirTask

        return AntDirTask(angle=jnp.asarray([0.0, jnp.pi] if env.forward_backward else [1.0, -1.0]))
    key = jax.random.PRNGKey(0) if key is None else key
    return jax.vmap(env.sample_task)(jax.random.split(key, n))


def task_labels(tasks) -> list[str]:
    """A short label per task: the goal cell, the direction, or the task's index."""
    if hasattr(tasks, "goal"):
        return [f"({x}, {y})" for x, y in np.asarray(tasks.goal)]
    if hasattr(tasks, "direction"):
        return [f"{d:+g}" for d in np.asarray(tasks.direction)]
    if hasattr(tasks, "angle"):
        return [f"{a:.2f} rad" for a in np.asarray(tasks.angle)]
    return [f"task {i}" for i in range(_batch_size(tasks))]


def _batch_size(tasks) -> int:
    return int(jax.tree.leaves(tasks)[0].shape[0])


# --- generated parameters --------------------------------------------------------------------


def _generate(architecture: str, theta, e: jax.Array):
    """Base parameters from embeddings `e (..., dz)`: leaves (..., *shape)."""
    lead = e.shape[:-1]
    flat = e.reshape(-1, e.shape[-1])
    tree = generate(theta, flat) if architecture == "hypernetwork" else film_generate(theta, flat)
    return jax.tree.map(lambda x: x.reshape(*lead, *x.shape[1:]), tree)


def _theta(config: Config, params, net: str):
    if config.architecture == "standard":
        raise AnalysisError("this run uses the standard architecture: its policy parameters are not generated "
                            "from the embedding (analyse a hypernetwork or FiLM run)")
    if net not in ("actor", "critic"):
        raise AnalysisError(f"unknown net {net!r}: choose actor or critic")
    return params["params"]["policy"][net]


def generated(run: Run, embedding, member: int = 0, net: str = "actor"):
    """The base parameters the hypernetwork of member `member` generates from `embedding (..., dz)`:
    `{layer: {"kernel": (..., in, out), "bias": (..., out)}}`. FiLM: the equivalent base parameters
    (kernel * scale, bias)."""
    theta = _theta(run.config, run.member(member).params, net)
    return _generate(run.config.architecture, theta, jnp.asarray(embedding))


def generated_size(config: Config, net: str = "actor") -> int:
    """Number of generated base parameters per step and task (the actor's or the critic's)."""
    out = make_trial(config).action_dim if net == "actor" else 1
    return int(sum(np.prod(s) for layer in base_shapes(BASE_SIZES[config.base_size], out).values()
                   for s in layer.values()))


def summarise(architecture: str, theta, embedding: jax.Array):
    """Per layer and step, without holding more than one step's parameters: for `embedding (T, B, dz)`,
    `{"norm" | "distance_to_last" | "cosine_to_last": {layer: (T, B)}}` against the parameters of the
    last step T - 1 of the same task."""
    last = flatten_layers(_generate(architecture, theta, embedding[-1]))

    def one_step(e_t):
        now = flatten_layers(_generate(architecture, theta, e_t))
        return {"norm": {k: jnp.linalg.norm(v, axis=-1) for k, v in now.items()},
                "distance_to_last": {k: distance(v, last[k]) for k, v in now.items()},
                "cosine_to_last": {k: cosine(v, last[k]) for k, v in now.items()}}

    return jax.lax.map(one_step, embedding)


# --- rollouts --------------------------------------------------------------------------------


class Rollout(NamedTuple):
    """One trial per task, `T = max_trial_length` steps, tasks on axis 1: leaves (T, B, ...)."""

    tasks: Any  # the task pytree, leaves (B, ...)
    obs: np.ndarray  # (T, B, obs_dim) s_t the agent acted on (raw, with the episode-done flag)
    next_obs: np.ndarray  # (T, B, obs_dim) the state the step reached (before any episode reset)
    action: np.ndarray  # (T, B) int or (T, B, A), what the env received (Gaussian: the unclipped sample)
    reward: np.ndarray  # (T, B)
    episode_done: np.ndarray  # (T, B) bool
    in_trial: np.ndarray  # (T, B) bool: the step belongs to the first trial (MuJoCo terminations end it early)
    trial_return: np.ndarray  # (B,) return of the first trial
    latent: np.ndarray  # (T, B, L) the encoder's latent (VariBAD: raw (mean, logvar); RL2: GRU state)
    embedding: np.ndarray  # (T, B, dz) e, the hypernetwork's input (the latent encoder's output)
    params: Any = None  # the generated base pytree, leaves (T, B, *shape) (params="full")
    summary: Any = None  # see `summarise` (params="summary")


def _play(trainer: Trainer, state: TrainState, tasks, key: jax.Array, steps: int, greedy: bool):
    """`steps` steps of one trial per task with the trainer's own `play` (tasks never resampled), plus the
    policy's latent embedding at every step."""
    k_reset, k_steps = jax.random.split(key)
    env = trainer.reset_envs(k_reset, _batch_size(tasks), tasks)
    transition, ts, _ = trainer.play(state, env, k_steps, steps, greedy)
    in_trial = jnp.cumsum(ts.done, axis=0) - ts.done == 0  # up to and including the step that ends the first trial
    return {"obs": transition.x.obs, "next_obs": ts.next_obs, "action": transition.action, "reward": ts.reward,
            "episode_done": ts.episode_done, "in_trial": in_trial, "latent": transition.latent,
            "embedding": trainer.embedding(state, transition.x.obs, transition.latent)}


def rollout(run: Run, tasks=None, key: jax.Array | None = None, member: int = 0, greedy: bool = False,
            params: str = "auto", net: str = "actor") -> Rollout:
    """Play one trial of every task in `tasks` (default `task_set(run)`) with member `member`'s policy.

    `greedy`: the most likely action (the mean for Gaussian policies) instead of a sample.
    `params`: "full" keeps the generated base pytree of every step (`Rollout.params`); "summary" keeps
    per-layer norms and distances to the last step (`Rollout.summary`, see `summarise`); "auto" takes
    "full" up to FULL_PARAMS_LIMIT floats, else "summary"; "none" keeps neither. Standard-architecture
    runs generate nothing: both stay None. `net`: the actor's or the critic's base network."""
    if params not in ("auto", "full", "summary", "none"):
        raise AnalysisError(f"unknown params={params!r}: choose auto, full, summary or none")
    tasks = task_set(run) if tasks is None else tasks
    key = jax.random.PRNGKey(0) if key is None else key
    state = run.member(member)
    steps = run.trainer.trial.max_trial_length
    play = jax.jit(partial(_play, run.trainer, steps=steps, greedy=greedy))
    record = play(state, tasks, key)
    in_trial = record["in_trial"]
    trial_return = jnp.sum(jnp.where(in_trial, record["reward"], 0.0), axis=0)  # steps of the first trial only
    full = summary = None
    if run.config.architecture != "standard" and params != "none":
        theta = _theta(run.config, state.params, net)
        if params == "auto":
            size = steps * _batch_size(tasks) * generated_size(run.config, net)
            params = "full" if size <= FULL_PARAMS_LIMIT else "summary"
        if params == "full":
            full = jax.jit(partial(_generate, run.config.architecture))(theta, record["embedding"])
        else:
            summary = jax.jit(partial(summarise, run.config.architecture))(theta, record["embedding"])
    record, full, summary, trial_return = jax.device_get((record, full, summary, trial_return))
    return Rollout(tasks=tasks, trial_return=trial_return, params=full, summary=summary, **record)


# --- comparing parameter pytrees -------------------------------------------------------------


def flatten(tree, lead: int = 1) -> jax.Array:
    """A pytree whose leaves share `lead` leading axes -> one array `(*lead_shape, P)` (leaves in pytree order)."""
    leaves = jax.tree.leaves(tree)
    if not leaves:
        raise ValueError("cannot flatten an empty pytree")
    shape = leaves[0].shape[:lead]
    for x in leaves:
        if x.shape[:lead] != shape:
            raise ValueError(f"leaves disagree on the {lead} leading axes: {shape} vs {x.shape[:lead]}")
    return jnp.concatenate([jnp.reshape(x, (*shape, -1)) for x in leaves], axis=-1)


def ordered_layers(tree) -> list[str]:
    """The layers of a base pytree in network order (hidden_0, hidden_1, ..., head)."""
    names = layer_names(len(tree))
    return names if set(names) == set(tree) else sorted(tree)


def flatten_layers(tree, lead: int = 1) -> dict[str, jax.Array]:
    """A base pytree -> `{layer: (*lead_shape, P_layer)}`, kernel and bias of each layer together, in network order."""
    return {name: flatten(tree[name], lead) for name in ordered_layers(tree)}


def last_step(tree):
    """The last time step of a pytree with time on axis 0, kept as a length-1 axis (broadcasts against it)."""
    return jax.tree.map(lambda x: x[-1:], tree)


def cosine(x, y, eps: float = 1e-12) -> jax.Array:
    """Cosine similarity of matching vectors (last axis), broadcast over leading axes."""
    x, y = jnp.asarray(x), jnp.asarray(y)
    dot = jnp.sum(x * y, axis=-1)
    return dot / jnp.maximum(jnp.linalg.norm(x, axis=-1) * jnp.linalg.norm(y, axis=-1), eps)


def distance(x, y) -> jax.Array:
    """Euclidean distance of matching vectors (last axis), broadcast over leading axes."""
    return jnp.linalg.norm(jnp.asarray(x) - jnp.asarray(y), axis=-1)


def cosine_matrix(x, y=None) -> np.ndarray:
    """Cosine similarity of every row of `x (N, P)` with every row of `y (M, P)` (default x) -> (N, M)."""
    x = jnp.asarray(x)
    y = x if y is None else jnp.asarray(y)
    return np.asarray(jax.lax.map(lambda row: cosine(row[None], y), x))


def distance_matrix(x, y=None) -> np.ndarray:
    """Euclidean distance of every row of `x (N, P)` to every row of `y (M, P)` (default x) -> (N, M).
    Computed one row at a time (exact zeros for equal rows, memory M * P)."""
    x = jnp.asarray(x)
    y = x if y is None else jnp.asarray(y)
    return np.asarray(jax.lax.map(lambda row: distance(row[None], y), x))


def layer_distance(a, b, lead: int = 1) -> dict[str, np.ndarray]:
    """Distance per layer between base pytrees `a` and `b` (leading axes broadcast) -> {layer: (...)}."""
    fb = flatten_layers(b, lead)
    return {k: np.asarray(distance(v, fb[k])) for k, v in flatten_layers(a, lead).items()}


def layer_cosine(a, b, lead: int = 1) -> dict[str, np.ndarray]:
    """Cosine similarity per layer between base pytrees `a` and `b` -> {layer: (...)}."""
    fb = flatten_layers(b, lead)
    return {k: np.asarray(cosine(v, fb[k])) for k, v in flatten_layers(a, lead).items()}


def mean_off_diagonal(m) -> float:
    """Mean of a square matrix without its diagonal (e.g. the mean similarity between different tasks)."""
    m = np.asarray(m)
    n = m.shape[0]
    return float((m.sum() - np.trace(m)) / max(n * n - n, 1))


class PCA(NamedTuple):
    scores: np.ndarray  # (..., k) the data projected on the components
    components: np.ndarray  # (k, D) unit principal directions, largest variance first
    explained: np.ndarray  # (k,) fraction of the total variance along each component
    mean: np.ndarray  # (D,)

    def project(self, x) -> np.ndarray:
        """Other points `(..., D)` on the same components -> (..., k)."""
        return (np.asarray(x, np.float64) - self.mean) @ self.components.T


def pca(x, k: int = 2) -> PCA:
    """Principal components of the vectors `x (..., D)` (all leading axes pooled), by numpy's SVD.
    Each component's sign makes its largest loading positive, so results are reproducible."""
    x = np.asarray(x, np.float64)
    flat = x.reshape(-1, x.shape[-1])
    k = min(k, *flat.shape)
    mean = flat.mean(axis=0)
    _, s, vt = np.linalg.svd(flat - mean, full_matrices=False)
    components = vt[:k]
    components = components * np.sign(components[np.arange(k), np.argmax(np.abs(components), axis=1)])[:, None]
    variance = s**2
    explained = variance[:k] / variance.sum() if variance.sum() > 0 else np.zeros(k)
    return PCA(((flat - mean) @ components.T).reshape(*x.shape[:-1], k), components, explained, mean)


# --- parameters at initialisation ------------------------------------------------------------


def init_generated(config: Config, key: jax.Array, n: int = 16, net: str = "actor"):
    """A freshly initialised policy of `config`: `n` embeddings from latents ~ N(0, I) (what the running
    normalisation gives the latent encoder) and the base parameters generated from them, leaves (n, ...)."""
    trainer = make_train(config)
    agent, trial = trainer.agent, trainer.trial

    @jax.jit
    def draw(key):
        k_params, k_latent = jax.random.split(key)
        params = init_params(agent, k_params, trial.obs_dim)
        latent = jax.random.normal(k_latent, (n, latent_size(agent.encoder_config)))
        _, sown = agent.apply(params, jnp.zeros((n, trial.obs_dim)), latent, method=Agent.act, mutable="intermediates")
        e = sown["intermediates"]["policy"]["embedding"][0]
        return e, _generate(config.architecture, _theta(config, params, net), e)

    return draw(key)


def init_comparison(config: Config, schemes=None, key: jax.Array | None = None, n: int = 16,
                    net: str = "actor") -> list[dict]:
    """Statistics of the generated base parameters at initialisation, one row per (scheme, layer):
    `kernel_std`, `gain` = sqrt(fan_in) * kernel_std (normc's own gain for a base layer: 5/3 hidden),
    `bias_std`, and `cosine`: the mean similarity of the layer's parameters between different embeddings
    (1: every task gets the same network). `config` supplies the task and base size; `schemes` default
    to every hypernetwork scheme."""
    key = jax.random.PRNGKey(0) if key is None else key
    rows = []
    for scheme in schemes or SCHEMES["hypernetwork"]:
        cfg = config.replace(architecture="hypernetwork", init=scheme)
        _, tree = init_generated(cfg, key, n, net)
        for name in ordered_layers(tree):
            kernel, bias = np.asarray(tree[name]["kernel"]), np.asarray(tree[name]["bias"])
            std = float(kernel.std())
            rows.append({"scheme": scheme, "layer": name, "kernel_std": std,
                         "gain": float(np.sqrt(kernel.shape[1]) * std), "bias_std": float(bias.std()),
                         "cosine": mean_off_diagonal(cosine_matrix(flatten(tree[name])))})
    return rows
