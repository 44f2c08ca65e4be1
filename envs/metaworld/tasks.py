"""ML1 and ML10 task variations, by Meta-World's own sampling rules (no metaworld import).

`metaworld.ML1(env_name, seed)` seeds NumPy's global generator with `seed` (train) and `seed + 1`
(test), then calls `env.reset()` 50 times and keeps each reset's random vector. One `reset()` runs
the env's `reset_model` twice (once itself, once through gymnasium's `MujocoEnv.reset`), and each
`reset_model` draws `np.random.uniform(low, high, 6)` for (object xyz, goal xyz), redrawing while the
object and goal are closer than 0.15 in the xy plane. The vector left after the second
`reset_model` is the task. `tests/test_metaworld.py` checks this against the installed package.
"""

from __future__ import annotations

import functools

import numpy as np

N_TASKS = 50
# pick-place-v3: object (x, y, z) then goal (x, y, z)
PICK_PLACE_LOW = np.array([-0.1, 0.6, 0.02, -0.1, 0.8, 0.05])
PICK_PLACE_HIGH = np.array([0.1, 0.7, 0.02, 0.1, 0.9, 0.3])
MIN_XY_DISTANCE = 0.15


def _reset_model_draw(rng: np.random.RandomState, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    vec = rng.uniform(low, high, size=low.size)
    while np.linalg.norm(vec[:2] - vec[3:5]) < MIN_XY_DISTANCE:
        vec = rng.uniform(low, high, size=low.size)
    return vec


@functools.cache
def ml1_rand_vecs(seed: int, split: str) -> np.ndarray:
    """(50, 6) float64 (object xyz, goal xyz) of ML1 pick-place's `split` tasks for benchmark `seed`."""
    if split not in ("train", "test"):
        raise ValueError(f"split must be 'train' or 'test', got {split!r}")
    rng = np.random.RandomState(seed if split == "train" else seed + 1)
    vecs = []
    for _ in range(N_TASKS):
        _reset_model_draw(rng, PICK_PLACE_LOW, PICK_PLACE_HIGH)  # reset_model before mj_resetData
        vecs.append(_reset_model_draw(rng, PICK_PLACE_LOW, PICK_PLACE_HIGH))
    out = np.stack(vecs)
    out.setflags(write=False)
    return out


ML10_TRAIN = ("reach-v3", "push-v3", "pick-place-v3", "door-open-v3", "drawer-close-v3", "button-press-topdown-v3",
              "peg-insert-side-v3", "window-open-v3", "sweep-v3", "basketball-v3")
ML10_TEST = ("drawer-open-v3", "door-close-v3", "shelf-place-v3", "sweep-into-v3", "lever-pull-v3")


@functools.cache
def ml10_rand_vecs(seed: int, split: str) -> dict:
    """{env name: (50, n) float64 task vectors} of `metaworld.ML10(seed)`'s train or test classes.

    `ML10` seeds NumPy's global generator with `seed` once, then for each class in order (train and test
    separately, both from `seed`) keeps the vector of each of 50 `reset()`s, each running the class's
    `reset_model` draw twice (`Family.draw`)."""
    from hyperjax_envs.metaworld.families import FAMILIES

    if split not in ("train", "test"):
        raise ValueError(f"split must be 'train' or 'test', got {split!r}")
    rng = np.random.RandomState(seed)
    out = {}
    for name in ML10_TRAIN if split == "train" else ML10_TEST:
        family = FAMILIES[name]
        vecs = []
        for _ in range(N_TASKS):
            family.draw(rng)
            vecs.append(family.draw(rng))
        out[name] = np.stack(vecs)
        out[name].setflags(write=False)
    return out
