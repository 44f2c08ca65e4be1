"""hyperjax_envs: meta-RL task distributions as pure JAX functions.

Every task distribution is an `Env` (see `core.py`): `sample_task`, `reset` and `step` are pure
functions over explicit state, with the task parameters stored as data in that state, so they
`jit` and `vmap`. `Trial` (see `trial.py`; `trial_of(env)`) turns an `Env` into meta-episodes: N episodes in one
task, the done flag appended to the observation when N > 1, the task resampled only at trial
boundaries. This package never imports the learner (`hyperjax`).
"""

from hyperjax_envs.core import Env, TimeStep
from hyperjax_envs.grid_world import GridWorld
from hyperjax_envs.registry import make, names
from hyperjax_envs.trial import MixtureTrial, Trial, TrialState, trial_of

__all__ = ["Env", "GridWorld", "MixtureTrial", "TimeStep", "Trial", "TrialState", "make", "names", "trial_of"]
