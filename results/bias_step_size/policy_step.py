"""How far a hypernetwork's policy moves from its initialisation, for runs that differ in the init scheme.

    python results/bias_step_size/policy_step.py RUN_DIR [RUN_DIR ...] [--member I]

For each run (a `hyperjax run` directory of a hypernetwork experiment with checkpoints) it rebuilds the
run's initial state (the same keys as the runner), loads the checkpoints, and on fixed random inputs
(256 normalised observations and latents, the same for every run) prints, for member `--member`,

* the mean action's change from initialisation (rms over samples and action dims) and the Gaussian KL of
  that change (mean part, at the checkpoint's log-std), with the normalisation statistics held at their
  initial values so that only the parameters differ;
* per generated leaf of the actor's base network: how much the generated parameters moved (|d phi|,
  mean over samples) and how much the mean action moves when only that leaf is moved (d mu);
* the fraction of saturated tanh units (|h| > 0.95) in the base network at initialisation.

Printed only; nothing is written to the run directories.
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp

from hyperjax import analysis

LAYERS = ("hidden_0", "hidden_1", "head")


def base_forward(g, s):
    """The base MLP (networks/base.py) on state embeddings s (B, w0) with per-sample parameters g."""
    hidden = []
    x = s
    for name in LAYERS[:-1]:
        x = jnp.tanh(jnp.einsum("bi,bio->bo", x, g[name]["kernel"]) + g[name]["bias"])
        hidden.append(x)
    return jnp.einsum("bi,bio->bo", x, g["head"]["kernel"]) + g["head"]["bias"], hidden


def inputs(state, trainer, n=256):
    """Normalised observations through the state encoder, latents through `analysis.embed`."""
    p = state.params["params"]["policy"]
    k1, k2 = jax.random.split(jax.random.PRNGKey(3))
    obs = jax.random.normal(k1, (n, p["state_encoder"]["kernel"].shape[0]))
    latent = jax.random.normal(k2, (n, p["latent_encoder"]["kernel"].shape[0]))
    s = jnp.tanh(obs @ p["state_encoder"]["kernel"] + p["state_encoder"]["bias"])
    return s, analysis.embed(trainer, state, latent)


def rms(x):
    return float(jnp.sqrt(jnp.mean(x**2)))


def report(path: str, member: int = 0) -> None:
    run = analysis.load_run(path)
    if run.config.architecture != "hypernetwork":
        raise SystemExit(f"{path}: not a hypernetwork run ({run.config.architecture})")
    keys = run.members.keys_and_lrs(run.config.seed)
    init = jax.tree.map(lambda x: x[member], jax.jit(jax.vmap(run.trainer.init))(*keys))
    s, e = inputs(init, run.trainer)
    at_init = analysis.Run(run.path, run.experiment, run.config, run.members, run.trainer,
                           jax.tree.map(lambda x: x[None], init), 0)  # the member's initial state as a Run
    g0 = analysis.generated(at_init, e)
    mu0, hidden0 = base_forward(g0, s)
    lr = float(keys[1][member])
    print(f"{path} ({run.config.init}, lr {lr:g}, member {member}: {run.labels[member]})")
    scale = [f"{layer} fan-in x Var(kernel) {g0[layer]['kernel'].shape[1] * float(jnp.var(g0[layer]['kernel'])):.2f}"
             f" Var(bias) {float(jnp.var(g0[layer]['bias'])):.2f}" for layer in LAYERS]  # kernels (B, in, out)
    print(f"  init: rms mean action {rms(mu0):.3f}; saturated tanh units "
          f"{', '.join(f'{float(jnp.mean(jnp.abs(h) > 0.95)):.3f}' for h in hidden0)}; generated scale "
          + ", ".join(scale))
    from hyperjax.checkpoint import Checkpointer

    ckpt = Checkpointer(run.path / "checkpoints")
    steps = sorted(ckpt.manager.all_steps())
    ckpt.close()
    for step in steps:
        moved = analysis.load_run(path, step=step)
        # the same embeddings: only the hypernetwork's parameters differ
        g1 = analysis.generated(moved, e, member=member)
        mu1, _ = base_forward(g1, s)
        log_std = moved.member(member).params["params"]["policy"]["log_std"]
        kl = 0.5 * jnp.mean(jnp.sum((mu1 - mu0) ** 2 / jnp.exp(2 * log_std), axis=-1))
        print(f"  chunk {step}: rms d(mu) {rms(mu1 - mu0):.3f}, mean-part KL {float(kl):.3f}, "
              f"log-std mean {float(log_std.mean()):+.3f}")
    parts = []
    for layer in LAYERS:
        for leaf in ("kernel", "bias"):
            g = {k: dict(v) for k, v in g0.items()}
            g[layer][leaf] = g1[layer][leaf]
            d_phi = jnp.linalg.norm((g1[layer][leaf] - g0[layer][leaf]).reshape(len(s), -1), axis=1).mean()
            parts.append(f"{layer}.{leaf}: |d phi| {float(d_phi):.3f} d(mu) {rms(base_forward(g, s)[0] - mu0):.3f}")
    print(f"  chunk {steps[-1]}, one leaf moved at a time: " + "; ".join(parts))
    # the same for a random change of each hidden kernel, of the learned change's norm per sample: how
    # sensitive the generated network is to its weights, whatever the direction
    parts = []
    for layer in LAYERS[:-1]:
        d = g1[layer]["kernel"] - g0[layer]["kernel"]
        r = jax.random.normal(jax.random.PRNGKey(0), d.shape)
        norm = lambda x: jnp.linalg.norm(x.reshape(len(s), -1), axis=1)[:, None, None]  # noqa: E731
        g = {k: dict(v) for k, v in g0.items()}
        g[layer]["kernel"] = g0[layer]["kernel"] + r / norm(r) * norm(d)
        parts.append(f"{layer}.kernel d(mu) {rms(base_forward(g, s)[0] - mu0):.3f}")
    print("  a random change of the same norm instead: " + "; ".join(parts))


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--member", type=int, default=0, help="which vmapped member (seed x lr) of each run")
    args = parser.parse_args()
    for p in args.runs:
        report(p, args.member)
