"""Short training runs that must learn (few and meaningful: each is a minute on 2 cores)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hyperjax import experiments
from hyperjax.config import apply_overrides
from hyperjax.runner import chunk_returns
from hyperjax.train import make_train, make_trial


def random_policy_return(config, n_envs=512) -> float:
    """Mean trial return of a uniformly random policy on the same task distribution."""
    trial = make_trial(config)
    state, _ = jax.vmap(trial.reset)(jax.random.split(jax.random.PRNGKey(123), n_envs))

    def step(carry, key):
        state, total = carry
        action = jax.random.randint(key, (n_envs,), 0, trial.action_dim)
        state, ts = jax.vmap(trial.step)(state, action)
        return (state, total + ts.reward), None

    (_, total), _ = jax.lax.scan(step, (state, jnp.zeros(n_envs)), jax.random.split(jax.random.PRNGKey(7),
                                                                                   trial.max_trial_length))
    return float(total.mean())


@pytest.mark.slow
def test_rl2_learns_grid_world_well_above_random():
    config = apply_overrides(experiments.get("grid_rl2"), ["frames=400000", "updates_per_chunk=10"])
    trainer = make_train(config)
    _, metrics = jax.jit(trainer.train)(jax.random.PRNGKey(0))
    returns = chunk_returns(metrics)  # (chunks,)
    random_return = random_policy_return(config)
    final = float(np.nanmean(returns[-2:]))
    print(f"random policy {random_return:.2f}; RL2 first chunk {returns[0]:.2f}, last chunks {final:.2f}")
    assert -6.0 < random_return < -3.0  # a random walk rarely sits on the goal
    assert final > random_return + 10.0  # measured 9.4 vs random -4.8 (jax 0.10.2, 2-core CPU)



@pytest.mark.slow
def test_varibad_hypernetwork_bias_hyperinit_learns_grid_world():
    """The paper's method (`grid_bias`: VariBAD + hypernetwork, Bias-HyperInit, lr 1e-4), 6e5 frames."""
    config = apply_overrides(experiments.get("grid_bias"), ["frames=600000", "updates_per_chunk=10"])
    trainer = make_train(config)
    _, metrics = jax.jit(trainer.train)(jax.random.PRNGKey(0))
    returns = chunk_returns(metrics)
    random_return = random_policy_return(config)
    final = float(np.nanmean(returns[-2:]))
    print(f"random policy {random_return:.2f}; grid_bias first chunk {returns[0]:.2f}, last chunks {final:.2f}")
    # measured 6.41 vs random -4.79 with the Huber value loss (4.90 with squared error; jax 0.10.2, 2-core CPU);
    # the 5 seeds of the full squared-error run were at 4.4-7.3 after 5.8e5 frames
    assert final > random_return + 6.0
