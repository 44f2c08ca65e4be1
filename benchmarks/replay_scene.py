"""Where an ML10 class's MJX replay leaves native Meta-World: the scene's edits, or MJX's own contacts.

`tests/test_metaworld_ml10_mjx.py` replays native Meta-World's actions through MJX on `scene.mjx_scene`, the class's
scene with its cylinders as prisms, its finger margins at 0, the hand mesh off and the body pairs outside the
contact census (`contacts.TOUCHING`) excluded. This script replays the same actions through *native* MuJoCo on
variants of that scene, in lockstep with native Meta-World: each step native Meta-World steps the action, and each
variant gets native's mocap position and control and takes the same 5 `mj_step`s from where it was. Every variant
starts from native's state after reset (qpos, qvel, warm start, the task's body positions). Printed per variant: the
first step where some body's position differs from native's by more than `--tol` (the hand tolerance of the
replay tests), which body, and the largest difference over the episode.

A variant is `native` (native's own model: a check of the lockstep, it must track exactly), or `scene` (the MJX
scene, `family.model`, what the MJX envs step) with edits joined by `+`:

* `all_pairs`: without the census's exclusions (`contacts.TOUCHING`);
* `margins`: the finger boxes' contact margin restored to native's;
* `inflated`: the finger boxes grown by native's margin on every side instead (`scene.inflate_box`: a face
  contact starts where native's margin contact does; MJX's box and convex collisions emit no contact for
  separated geoms, so a margin does nothing there);
* `hand_mesh`: the hand mesh colliding (in any class; the MJX envs' `hand_mesh_collision` collides it where the
  census saw the hand touch, `Family.hand_contacts`); `hull<N>` / `full_hull`: its convex hull capped at N
  vertices / not capped (default `scene.HAND_HULL_VERTICES`).

If `scene` tracks native within the tolerance where the MJX replay does not, the edits are not the cause and MJX's
collision or solver is; if `scene` leaves too, the variant that tracks names the edit. Needs native Meta-World
(`make metaworld`); CPU, seconds per class.

    python benchmarks/replay_scene.py door-close-v3 lever-pull-v3 --variants scene scene+hand_mesh+hull64
"""

from __future__ import annotations

import argparse
import copy
import os
import sys

import numpy as np

VARIANTS = ("native", "scene", "scene+all_pairs", "scene+margins", "scene+inflated", "scene+hand_mesh",
            "scene+hand_mesh+full_hull")
EDITS = ("all_pairs", "margins", "inflated", "hand_mesh", "full_hull")


def variant_model(name: str, variant: str, native_model):
    from hyperjax_envs.metaworld import contacts, scene
    from hyperjax_envs.metaworld.families import FAMILIES

    if variant == "native":
        return copy.copy(native_model)
    base, *edits = variant.split("+")
    hulls = [int(e[4:]) for e in edits if e.startswith("hull") and e[4:].isdigit()]
    if base != "scene" or any(e not in EDITS and not e.startswith("hull") for e in edits) or len(hulls) > 1 \
            or len(hulls) + ("full_hull" in edits) > 1:
        raise ValueError(f"bad variant {variant!r}: 'native', or 'scene' with edits joined by '+' of "
                         f"{', '.join(EDITS)}, hull<N> (one hull)")
    family = FAMILIES[name]
    if not edits:
        m = family.model(False, 50, 50)  # what the MJX env steps (Meta-World's solver)
    else:
        m = scene.mjx_scene(family.scene, hand_mesh_collision="hand_mesh" in edits,
                            touching=None if "all_pairs" in edits else contacts.TOUCHING.get(name),
                            hand_hull_vertices=hulls[0] if hulls else -1 if "full_hull" in edits
                            else scene.HAND_HULL_VERTICES)
    m = copy.copy(m)  # the scenes are cached: edit a copy
    for g in scene.FINGER_BOXES:
        margin = native_model.geom_margin[native_model.geom(g).id]
        if "margins" in edits:
            m.geom_margin[m.geom(g).id] = margin
        if "inflated" in edits:
            scene.inflate_box(m, m.geom(g).id, margin)
    return m


def replay(name: str, split: str, index: int, steps: int, tol: float, variants=VARIANTS) -> dict[str, tuple]:
    """{variant: (first step past tol or None, its body, largest difference, the step of it)}."""
    import mujoco
    from hyperjax_envs.metaworld import scene

    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
    from test_metaworld_ml10 import native_env, scripted_policy

    env, obs, _ = native_env(name, split, index)
    policy = scripted_policy(name)
    nm, nd = env.model, env.data
    runs = {}
    for v in variants:
        m = variant_model(name, v, nm)
        m.body_pos[:], m.body_quat[:] = nm.body_pos, nm.body_quat  # the task's placement (the edits add no body)
        d = mujoco.MjData(m)
        d.qpos[:], d.qvel[:], d.qacc_warmstart[:] = nd.qpos, nd.qvel, nd.qacc_warmstart
        d.mocap_pos[:], d.mocap_quat[:], d.ctrl[:] = nd.mocap_pos, nd.mocap_quat, nd.ctrl
        mujoco.mj_forward(m, d)
        runs[v] = (m, d)
    first = {v: None for v in variants}
    worst = {v: (0.0, 0) for v in variants}
    for t in range(steps):
        seen = np.array(obs)
        seen[-3:] = env._target_pos
        obs, *_ = env.step(np.clip(policy.get_action(seen), -1, 1))
        mujoco.mj_kinematics(nm, nd)  # positions of the state reached (mj_step leaves them one substep behind);
        for v, (m, d) in runs.items():  # a position pass only: the next mj_step recomputes it either way
            d.mocap_pos[:], d.mocap_quat[:], d.ctrl[:] = nd.mocap_pos, nd.mocap_quat, nd.ctrl
            mujoco.mj_step(m, d, nstep=env.frame_skip)
            mujoco.mj_kinematics(m, d)
            diff = np.abs(d.xpos - nd.xpos).max(axis=1)
            b = int(np.argmax(diff))
            if diff[b] > worst[v][0]:
                worst[v] = (float(diff[b]), t)
            if first[v] is None and diff[b] > tol:
                first[v] = (t, scene.body_label(m, b), float(diff[b]))
    return {v: (first[v], *worst[v]) for v in variants}


def main(argv=None) -> int:
    from hyperjax_envs.metaworld import native, tasks

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("classes", nargs="*", help="ML10 env names (default: every class)")
    p.add_argument("--steps", type=int, default=60, help="env steps of the scripted episode (default 60, the test's)")
    p.add_argument("--task", type=int, default=0, help="task index within the class (default 0, the test's)")
    p.add_argument("--variants", nargs="*", default=VARIANTS, help="scene variants (module docstring)")
    p.add_argument("--tol", type=float, default=2e-3, help="body position tolerance (default 2e-3, the hand's)")
    args = p.parse_args(argv)
    if not native.available():
        print("replay_scene: native Meta-World is not installed (make metaworld)", file=sys.stderr)
        return 2
    splits = {n: "train" for n in tasks.ML10_TRAIN} | {n: "test" for n in tasks.ML10_TEST}
    for name in args.classes or list(splits):
        if name not in splits:
            print(f"replay_scene: unknown class {name!r}; one of {', '.join(splits)}", file=sys.stderr)
            return 2
        print(f"{name} ({splits[name]}, task {args.task}, {args.steps} scripted steps, tol {args.tol:g})")
        try:
            results = replay(name, splits[name], args.task, args.steps, args.tol, args.variants)
        except ValueError as e:
            print(f"replay_scene: {e}", file=sys.stderr)
            return 2
        for v, (first, worst, at) in results.items():
            left = f"leaves at step {first[0]} ({first[1]}, {first[2]:.4f})" if first else "tracks"
            print(f"  {v:34s} {left:40s} largest {worst:.1e} at step {at}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
