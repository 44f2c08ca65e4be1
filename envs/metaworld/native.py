"""Native Meta-World (the `metaworld` package, host-stepped MuJoCo) under MuJoCo 4: the reference.

`metaworld` 3.1.1 pins `mujoco==3.3.0`; it is installed with `--no-deps` beside this project's
MuJoCo 4 (`make metaworld`). Two of its methods need a compatibility shim there, applied by
`apply_compat()` (idempotent, patches the installed classes in memory, edits no file):

* `SawyerMocapBase.reset_mocap_welds` assigns an 11-entry row to each weld's `eq_data`; MuJoCo 4's
  rows have 12 entries (one appended after the torque scale), so the assignment raises. The shim
  writes the same 11 values into the first 11 entries and leaves the 12th as compiled.
* `SawyerXYZEnv.touching_object` iterates `data.contact` in Python, one struct per contact, twice.
  MuJoCo 4 exposes the whole active contact buffer as arrays (`data.contact.geom`,
  `data.contact.efc_address`, length `data.ncon`); the shim computes the same predicate (positive
  summed normal force between the object and each finger pad) from those arrays.

`make_ml1` builds one native ML1 environment with its 50 train or 50 test tasks, exactly as
`metaworld.ML1(env_name, seed)` does; `make_ml10` one class of `metaworld.ML10(seed)` with its 50 tasks.
"""

from __future__ import annotations

import functools

import numpy as np

ML1_ENV = "pick-place-v3"
_WELD_DATA = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 5.0])


def available() -> bool:
    """True when the `metaworld` package can be imported (the `metaworld` extra is installed)."""
    try:
        import metaworld  # noqa: F401
    except ImportError:
        return False
    return True


def _reset_mocap_welds(self) -> None:
    import mujoco

    if self.model.nmocap > 0 and self.model.eq_data is not None:
        for i in range(self.model.eq_data.shape[0]):
            if self.model.eq_type[i] == mujoco.mjtEq.mjEQ_WELD:
                self.model.eq_data[i, : _WELD_DATA.size] = _WELD_DATA


def _touching_object(self, object_geom_id: int) -> bool:
    contact = self.data.contact
    geom = np.asarray(contact.geom).reshape(-1, 2)
    force = self.data.efc_force[np.asarray(contact.efc_address)] if len(geom) else np.zeros(0)

    def pad_force(pad_id: int) -> float:
        pair = np.any(geom == pad_id, axis=1) & np.any(geom == object_geom_id, axis=1)
        return float(force[pair].sum())

    left = pad_force(self.data.geom("leftpad_geom").id)
    right = pad_force(self.data.geom("rightpad_geom").id)
    return 0 < left and 0 < right


original_touching_object = None  # metaworld's own per-contact loop, kept by apply_compat (for benchmarks)


def apply_compat() -> None:
    """Patch the installed metaworld classes for MuJoCo 4 (module docstring). Safe to call repeatedly."""
    global original_touching_object
    from metaworld.sawyer_xyz_env import SawyerMocapBase, SawyerXYZEnv

    if SawyerXYZEnv.touching_object is not _touching_object:
        original_touching_object = SawyerXYZEnv.touching_object
    SawyerMocapBase.reset_mocap_welds = _reset_mocap_welds
    SawyerXYZEnv.touching_object = _touching_object


def make_ml1(split: str = "train", seed: int = 0, reward_function_version: str = "v1", env_name: str = ML1_ENV):
    """A native ML1 env and its task list: `(env, tasks)`, tasks being `metaworld.ML1(env_name, seed)`'s
    `train_tasks` or `test_tasks` (50 each). Call `env.set_task(tasks[i])` then `env.reset()`."""
    import metaworld

    apply_compat()
    ml1 = metaworld.ML1(env_name, seed=seed)
    classes = ml1.train_classes if split == "train" else ml1.test_classes
    env = classes[env_name](reward_function_version=reward_function_version)
    tasks = ml1.train_tasks if split == "train" else ml1.test_tasks
    return env, tasks


@functools.cache
def _ml10(seed: int):
    import metaworld

    apply_compat()
    return metaworld.ML10(seed=seed)


def make_ml10(env_name: str, split: str = "train", seed: int = 0, reward_function_version: str = "v2"):
    """A native env of ML10's class `env_name` and that class's 50 tasks of `metaworld.ML10(seed)`'s train or
    test split: `(env, tasks)`."""
    bench = _ml10(seed)
    classes = bench.train_classes if split == "train" else bench.test_classes
    if env_name not in classes:
        raise ValueError(f"{env_name!r} is not an ML10 {split} class; those are {', '.join(classes)}")
    tasks = [t for t in (bench.train_tasks if split == "train" else bench.test_tasks) if t.env_name == env_name]
    return classes[env_name](reward_function_version=reward_function_version), tasks


def task_rand_vecs(tasks) -> np.ndarray:
    """(len(tasks), 6) the (object xyz, goal xyz) vector each Meta-World task fixes."""
    import pickle

    return np.stack([pickle.loads(t.data)["rand_vec"] for t in tasks])
