"""ML10's task classes of an articulated fixture (door, drawer, button, window, lever) that the task vector
places as a whole (the fixture's body position in the model)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import jax.numpy as jnp
import numpy as np
from hyperjax_envs.metaworld import shaping
from hyperjax_envs.metaworld.sawyer import Family, Placement, geom_quat, pad_objects, tcp_center

TARGET_RADIUS = 0.05
NO_QUAT = np.zeros(4)


def _move_body(p: Placement, ids, body: str, pos) -> Placement:
    """The model's `body` to `pos` (Meta-World's `model.body(body).pos = ...`)."""
    return p._replace(body_pos=p.body_pos.at[ids.body[body]].set(jnp.asarray(pos, p.body_pos.dtype)))


def _set_joint(p: Placement, ids, joint: str, value, zero_velocity: bool) -> Placement:
    """A 1-dof joint's position to `value`, and its velocity to zero if `zero_velocity`."""
    qpos = p.qpos.at[ids.qpos[joint]].set(value)
    qvel = p.qvel.at[ids.dof[joint]].set(0.0) if zero_velocity else p.qvel
    return p._replace(qpos=qpos, qvel=qvel)


def _door_handle(d, ids):
    return pad_objects(d.geom_xpos[ids.geom["handle"]], geom_quat(d, ids.geom["handle"]))


@dataclass(frozen=True)
class DoorOpen(Family):
    """door-open-v3: swing the door open by its handle; solved once the handle is within 0.08 of the goal in x."""

    name = "door-open-v3"
    scene = "sawyer_door_pull.xml"
    low = (0.0, 0.85, 0.15)
    high = (0.1, 0.95, 0.15)

    def place(self, p, vec, ids):
        return _set_joint(_move_body(p, ids, "door", vec), ids, "doorjoint", 0.0, zero_velocity=True)

    def objects(self, d, ids):
        return _door_handle(d, ids)

    def constants(self, d, vec, ids, init_tcp):
        return {"target": jnp.asarray(vec) + jnp.array([-0.3, -0.45, 0.0])}

    def reward(self, d, obs, action, k, ids, init_tcp):
        theta = d.qpos[ids.qpos["doorjoint"]]
        grab = (jnp.clip(action[3], -1.0, 1.0) + 1.0) / 2.0
        hand = obs[:3]
        door = obs[4:7] + jnp.array([-0.05, 0.0, 0.0])
        # a funnel around the handle the hand should stay above: 0 within 0.12 in xy, rising logarithmically
        radius = jnp.linalg.norm(hand[:2] - door[:2])
        outside = radius > 0.12
        floor = jnp.where(outside, 0.04 * jnp.log(jnp.where(outside, radius - 0.12, 1.0)) + 0.4, 0.0)
        above_floor = jnp.where(hand[2] >= floor, 1.0,
                                shaping.tolerance(floor - hand[2], 0.0, 0.01, floor / 2.0))
        in_place = shaping.tolerance(jnp.linalg.norm(hand - door - jnp.array([0.05, 0.03, -0.01])), 0.0, 0.06, 0.5)
        ready = shaping.hamacher(above_floor, in_place)
        opened = 0.2 * (theta < -np.pi / 90.0) + 0.8 * shaping.tolerance(
            np.pi / 2.0 + np.pi / 6.0 + theta, 0.0, 0.5, np.pi / 3.0)
        solved = jnp.abs(obs[4] - k["target"][0]) <= 0.08
        reward = 2.0 * shaping.hamacher(ready, grab) + 8.0 * opened
        return jnp.where(solved, 10.0, reward), solved


@dataclass(frozen=True)
class DoorClose(Family):
    """door-close-v3: the door starts open (hinge at -1.5708); push its handle to the goal."""

    name = "door-close-v3"
    scene = "sawyer_door_pull.xml"
    low = (0.0, 0.85, 0.15)
    high = (0.1, 0.95, 0.15)
    hand_init = (-0.5, 0.6, 0.2)

    def place(self, p, vec, ids):
        return _set_joint(_move_body(p, ids, "door", vec), ids, "doorjoint", -1.5708, zero_velocity=True)

    def objects(self, d, ids):
        return _door_handle(d, ids)

    def constants(self, d, vec, ids, init_tcp):
        # native's obj_init_pos is the door body's position (the task vector), not the handle's
        vec = jnp.asarray(vec)
        return {"obj_init": vec, "target": vec + jnp.array([0.2, -0.2, 0.0])}

    def reward(self, d, obs, action, k, ids, init_tcp):
        obj, target = obs[4:7], k["target"]
        obj_to_target = jnp.linalg.norm(obj - target)
        in_place = shaping.tolerance(obj_to_target, 0.0, TARGET_RADIUS, jnp.linalg.norm(k["obj_init"] - target),
                                     sigmoid="gaussian")
        # native quirk: the hand's margin is measured to the handle's current position, not its initial one
        # (and native's hand_init_pos is float32)
        hand_init = jnp.asarray(np.asarray(self.hand_init, np.float32), obj.dtype)
        hand_margin = jnp.linalg.norm(hand_init - obj) + 0.1
        hand_in_place = shaping.tolerance(jnp.linalg.norm(tcp_center(d, ids) - target), 0.0, 0.25 * TARGET_RADIUS,
                                          hand_margin, sigmoid="gaussian")
        reward = jnp.where(obj_to_target < TARGET_RADIUS, 10.0, 3.0 * hand_in_place + 6.0 * in_place)
        return reward, obj_to_target <= 0.08


def _drawer_handle(d, ids, dz: float):
    """The drawer's handle: the drawer link's frame moved 0.16 towards the robot (and `dz` up)."""
    return d.xpos[ids.body["drawer_link"]] + jnp.array([0.0, -0.16, dz])


@dataclass(frozen=True)
class DrawerOpen(Family):
    """drawer-open-v3: pull the drawer out 0.2 by its handle."""

    name = "drawer-open-v3"
    scene = "sawyer_drawer.xml"
    reset_kinematics = False  # native's reset ends without a kinematics pass
    low = (-0.1, 0.9, 0.0)
    high = (0.1, 0.9, 0.0)
    max_dist: ClassVar[float] = 0.2  # how far the drawer opens

    def place(self, p, vec, ids):
        # native sets no joint and runs no kinematics here (the drawer keeps its hand-reset slide)
        return _move_body(p, ids, "drawer", vec)

    def objects(self, d, ids):
        return pad_objects(_drawer_handle(d, ids, 0.0), d.xquat[ids.body["drawer_link"]])

    def constants(self, d, vec, ids, init_tcp):
        return {"target": jnp.asarray(vec) + jnp.array([0.0, -0.16 - self.max_dist, 0.09])}

    def reward(self, d, obs, action, k, ids, init_tcp):
        gripper, handle, target = obs[:3], obs[4:7], k["target"]
        handle_error = jnp.linalg.norm(handle - target)
        opening = shaping.tolerance(handle_error, 0.0, 0.02, self.max_dist)
        handle_init = target + jnp.array([0.0, self.max_dist, 0.0])
        scale = jnp.array([3.0, 3.0, 1.0])  # xy errors weigh 3x
        caging = shaping.tolerance(jnp.linalg.norm((handle - gripper) * scale), 0.0, 0.01,
                                   jnp.linalg.norm((handle_init - init_tcp) * scale))
        return 5.0 * (caging + opening), handle_error <= 0.03


@dataclass(frozen=True)
class DrawerClose(Family):
    """drawer-close-v3: the drawer starts pulled out 0.15; push it shut."""

    name = "drawer-close-v3"
    scene = "sawyer_drawer.xml"
    low = (-0.1, 0.9, 0.0)
    high = (0.1, 0.9, 0.0)
    max_dist: ClassVar[float] = 0.15  # how far the drawer starts open

    def place(self, p, vec, ids):
        # native's `_set_obj_xyz` here sets the slide (qpos[9]) and leaves its velocity as it is
        p = _move_body(p, ids, "drawer", vec)
        return p._replace(qpos=p.qpos.at[9].set(-self.max_dist))

    def objects(self, d, ids):
        return pad_objects(_drawer_handle(d, ids, 0.05), NO_QUAT)

    def constants(self, d, vec, ids, init_tcp):
        return {"obj_init": _drawer_handle(d, ids, 0.05), "target": jnp.asarray(vec) + jnp.array([0.0, -0.16, 0.09])}

    def reward(self, d, obs, action, k, ids, init_tcp):
        obj, target, obj_init = obs[4:7], k["target"], k["obj_init"]
        target_to_obj = jnp.linalg.norm(obj - target)
        in_place = shaping.tolerance(target_to_obj, 0.0, TARGET_RADIUS,
                                     jnp.abs(jnp.linalg.norm(obj_init - target) - TARGET_RADIUS))
        reach_radius = 0.005
        reach = shaping.tolerance(jnp.linalg.norm(obj - tcp_center(d, ids)), 0.0, reach_radius,
                                  jnp.abs(jnp.linalg.norm(obj_init - init_tcp) - reach_radius), sigmoid="gaussian")
        reach = shaping.hamacher(reach, jnp.clip(action[-1], 0.0, 1.0))
        solved = target_to_obj <= TARGET_RADIUS + 0.015
        return 10.0 * jnp.where(solved, 1.0, shaping.hamacher(reach, in_place)), solved


@dataclass(frozen=True)
class ButtonPressTopdown(Family):
    """button-press-topdown-v3: press the button down from above until it is within 0.024 of the hole in z."""

    name = "button-press-topdown-v3"
    scene = "sawyer_button_press_topdown.xml"
    low = (-0.1, 0.8, 0.115)
    high = (0.1, 0.9, 0.115)
    hand_init = (0.0, 0.4, 0.2)

    def place(self, p, vec, ids):
        return _move_body(p, ids, "box", vec)

    def objects(self, d, ids):
        return pad_objects(d.xpos[ids.body["button"]] + jnp.array([0.0, 0.0, 0.193]), d.xquat[ids.body["button"]])

    def constants(self, d, vec, ids, init_tcp):
        target = d.site_xpos[ids.site["hole"]]
        return {"target": target, "obj_to_target_init": jnp.abs(target[2] - d.site_xpos[ids.site["buttonStart"]][2])}

    def reward(self, d, obs, action, k, ids, init_tcp):
        obj = obs[4:7]
        tcp_to_obj = jnp.linalg.norm(obj - tcp_center(d, ids))
        # native quirk: the reach margin is the distance from init_tcp to the button's *current* position
        near = shaping.tolerance(tcp_to_obj, 0.0, 0.01, jnp.linalg.norm(obj - init_tcp))
        obj_to_target = jnp.abs(k["target"][2] - obj[2])
        pressed = shaping.tolerance(obj_to_target, 0.0, 0.005, k["obj_to_target_init"])
        reward = 5.0 * shaping.hamacher(1.0 - obs[3], near) + jnp.where(tcp_to_obj <= 0.03, 5.0 * pressed, 0.0)
        return reward, obj_to_target <= 0.024


@dataclass(frozen=True)
class WindowOpen(Family):
    """window-open-v3: slide the window 0.2 in x by its handle."""

    name = "window-open-v3"
    scene = "sawyer_window_horizontal.xml"
    reset_kinematics = False  # native's reset ends without a kinematics pass
    low = (-0.1, 0.7, 0.16)
    high = (0.1, 0.9, 0.16)
    hand_init = (0.0, 0.4, 0.2)

    def place(self, p, vec, ids):
        # native writes the slide's qpos only (no velocity, no kinematics)
        return _set_joint(_move_body(p, ids, "window", vec), ids, "window_slide", 0.0, zero_velocity=False)

    def objects(self, d, ids):
        return pad_objects(d.site_xpos[ids.site["handleOpenStart"]], NO_QUAT)

    def constants(self, d, vec, ids, init_tcp):
        # native quirk: "handle_init" is read from the hand reset's kinematics, before the slide is set; the
        # window already stands at the task's position there (set by the first of reset's two `reset_model`s),
        # so it is the placed handle's up to the slide the hand reset left
        vec = jnp.asarray(vec)
        return {"obj_init": vec, "target": vec + jnp.array([0.2, 0.0, 0.0]),
                "handle_init": d.site_xpos[ids.site["handleOpenStart"]]}

    def reward(self, d, obs, action, k, ids, init_tcp):
        obj, target = d.site_xpos[ids.site["handleOpenStart"]], k["target"]
        target_to_obj = jnp.abs(obj[0] - target[0])
        # native's margin is from the window body's initial x (the task vector's), not the handle's
        in_place = shaping.tolerance(target_to_obj, 0.0, TARGET_RADIUS,
                                     jnp.abs(jnp.abs(k["obj_init"][0] - target[0]) - TARGET_RADIUS))
        handle_radius = 0.02
        reach = shaping.tolerance(jnp.linalg.norm(obj - tcp_center(d, ids)), 0.0, handle_radius,
                                  jnp.abs(jnp.linalg.norm(k["handle_init"] - init_tcp) - handle_radius))
        return 10.0 * shaping.hamacher(reach, in_place), target_to_obj <= TARGET_RADIUS


@dataclass(frozen=True)
class LeverPull(Family):
    """lever-pull-v3: lift the lever (radius 0.2) to point straight up, by the hand's 'shoulder' under it."""

    name = "lever-pull-v3"
    scene = "sawyer_lever_pull.xml"
    reset_kinematics = False  # native's reset ends without a kinematics pass
    low = (-0.1, 0.7, 0.0)
    high = (0.1, 0.8, 0.0)
    hand_init = (0.0, 0.4, 0.2)
    hand_low = (-0.5, 0.40, -0.15)
    radius: ClassVar[float] = 0.2

    def place(self, p, vec, ids):
        return _move_body(p, ids, "lever", vec)

    def objects(self, d, ids):
        return pad_objects(d.site_xpos[ids.site["leverStart"]], geom_quat(d, ids.geom["objGeom"]))

    def constants(self, d, vec, ids, init_tcp):
        vec = jnp.asarray(vec)
        return {"lever_init": vec + jnp.array([0.12, -self.radius, 0.25]),
                "target": vec + jnp.array([0.12, 0.0, 0.25 + self.radius])}

    def reward(self, d, obs, action, k, ids, init_tcp):
        gripper, lever, target = obs[:3], obs[4:7], k["target"]
        scale = jnp.array([4.0, 1.0, 4.0])  # y errors weigh less
        offset = jnp.array([0.0, 0.055, 0.07])  # from the fingers to the hand's 'shoulder'
        shoulder_to_lever = jnp.linalg.norm((gripper + offset - lever) * scale)
        shoulder_to_lever_init = jnp.linalg.norm((init_tcp + offset - k["lever_init"]) * scale)
        ready = shaping.tolerance(shoulder_to_lever, 0.0, 0.02, shoulder_to_lever_init)
        in_place = shaping.tolerance(jnp.linalg.norm(lever - target), 0.0, 0.04,
                                     jnp.linalg.norm(k["lever_init"] - target))
        lever_error = jnp.abs(-d.qpos[ids.qpos["LeverAxis"]] - np.pi / 2.0)
        return 10.0 * shaping.hamacher(ready, in_place), lever_error <= np.pi / 24.0


FAMILIES = (DoorOpen(), DoorClose(), DrawerOpen(), DrawerClose(), ButtonPressTopdown(), WindowOpen(), LeverPull())
