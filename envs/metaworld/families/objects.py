"""ML10's task classes whose objects move freely (a free joint at qpos[9:16]): reach, push, pick-place,
peg-insert-side, sweep, basketball, shelf-place, sweep-into."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np
from hyperjax_envs.metaworld import scene, shaping
from hyperjax_envs.metaworld.sawyer import Family, Placement, geom_quat, pad_objects, pads, quat_from_matrix, tcp_center

TARGET_RADIUS = 0.05
MIN_OBJECT_GOAL_XY = 0.15  # reach / push / pick-place redraw until object and goal are this far apart in xy


def _redraw_until_apart(family: Family, rng: np.random.RandomState, min_xy: float = MIN_OBJECT_GOAL_XY,
                        goal_xy=None) -> np.ndarray:
    """Draws until the vector's object xy (vec[:2]) is `min_xy` from `goal_xy` (default: the vector's vec[3:5])."""
    def far(vec):
        return np.linalg.norm(vec[:2] - (vec[3:5] if goal_xy is None else np.asarray(goal_xy))) >= min_xy

    vec = rng.uniform(family.low, family.high, size=len(family.low))
    while not far(vec):
        vec = rng.uniform(family.low, family.high, size=len(family.low))
    return vec


def _set_free_object(p: Placement, pos) -> Placement:
    """Meta-World's `_set_obj_xyz`: the object's free joint to `pos`, its velocity to zero."""
    return p._replace(qpos=p.qpos.at[9:12].set(pos), qvel=p.qvel.at[9:15].set(0.0))


def _puck(d, ids):
    return pad_objects(d.xpos[ids.body["obj"]], geom_quat(d, ids.geom["objGeom"]))


@dataclass(frozen=True)
class Reach(Family):
    """reach-v3: bring the fingertips to a hidden goal (the puck is a distractor)."""

    name = "reach-v3"
    scene = "sawyer_reach_v3.xml"
    low = (-0.1, 0.6, 0.02, -0.1, 0.8, 0.05)
    high = (0.1, 0.7, 0.02, 0.1, 0.9, 0.3)

    def draw(self, rng):
        return _redraw_until_apart(self, rng)

    def place(self, p, vec, ids):
        return _set_free_object(p, vec[:3])

    def objects(self, d, ids):
        return _puck(d, ids)

    def constants(self, d, vec, ids, init_tcp):
        return {"target": jnp.asarray(vec[3:6])}

    def reward(self, d, obs, action, k, ids, init_tcp):
        to_target = jnp.linalg.norm(tcp_center(d, ids) - k["target"])
        margin = jnp.linalg.norm(jnp.asarray(self.hand_init) - k["target"])
        return 10.0 * shaping.tolerance(to_target, 0.0, TARGET_RADIUS, margin), to_target <= TARGET_RADIUS


@dataclass(frozen=True)
class Push(Family):
    """push-v3: push the puck to a hidden goal on the table. The object keeps the height it rests at after the
    hand reset (`fix_extreme_obj_pos`), and so does the goal."""

    name = "push-v3"
    scene = "sawyer_push_v3.xml"
    low = (-0.1, 0.6, 0.02, -0.1, 0.8, 0.01)
    high = (0.1, 0.7, 0.02, 0.1, 0.9, 0.02)

    def draw(self, rng):
        return _redraw_until_apart(self, rng)

    def place(self, p, vec, ids):
        return _set_free_object(p, jnp.stack([vec[0], vec[1], p.qpos[11]]))

    def objects(self, d, ids):
        return _puck(d, ids)

    def constants(self, d, vec, ids, init_tcp):
        obj = d.xpos[ids.body["obj"]]
        return {"obj_init": obj, "target": jnp.stack([vec[3], vec[4], obj[2]])}

    def reward(self, d, obs, action, k, ids, init_tcp):
        obj, opened, tcp = obs[4:7], obs[3], tcp_center(d, ids)
        tcp_to_obj = jnp.linalg.norm(obj - tcp)
        to_target = jnp.linalg.norm(obj - k["target"])
        in_place = shaping.tolerance(to_target, 0.0, TARGET_RADIUS, jnp.linalg.norm(k["obj_init"] - k["target"]))
        grasped = shaping.gripper_caging(action, obj, k["obj_init"], tcp, pads(d, ids), init_tcp, obj_radius=0.015,
                                         pad_success_thresh=0.05, object_reach_radius=0.01, xz_thresh=0.005,
                                         density="high")
        reward = 2.0 * grasped
        # native: `reward += 1.0 + reward + 5.0 * in_place` (the grasp term counted twice)
        reward = jnp.where((tcp_to_obj < 0.02) & (opened > 0), 2.0 * reward + 1.0 + 5.0 * in_place, reward)
        reward = jnp.where(to_target < TARGET_RADIUS, 10.0, reward)
        return reward, to_target <= TARGET_RADIUS


F32_HAND_INIT = (0.0, float(np.float32(0.6)), float(np.float32(0.2)))  # hand_init_pos given as float32 natively


SUCCESS_RADIUS = 0.07  # pick-place's success: the puck within this of the goal
LIFT_THRESHOLD = 0.04  # v1: the height above its rest the puck must be lifted to


def _caging_v2(obj, tcp, pads_, grip, obj_init_pos, init_tcp):
    """Pick-place v2's grasp term: the pads caging the puck in y, the fingertips over it in x-z (its margin
    from the reset positions), and the gripper command closing once the cage is nearly complete.

    The pads' margins use their current positions: Meta-World's `init_left_pad` / `init_right_pad` are views
    of the live body positions (gymnasium's `get_body_com` returns `data.body(name).xpos`, checked on
    metaworld 3.1.1), so that is what native Meta-World computes."""
    pad_margin, xz_margin, obj_radius = 0.05, 0.005, 0.015
    caging = []
    for delta in (pads_[0, 1] - obj[1], obj[1] - pads_[1, 1]):  # left pad, right pad to the puck, in y
        margin = jnp.abs(jnp.abs(delta) - pad_margin)
        caging.append(shaping.tolerance(delta, obj_radius, pad_margin, margin))
    y_caging = shaping.hamacher(*caging)
    xz = np.array([0, 2])
    xz_margin_reset = jnp.linalg.norm(obj_init_pos[xz] - init_tcp[xz]) - xz_margin
    xz_caging = shaping.tolerance(jnp.linalg.norm(tcp[xz] - obj[xz]), 0.0, xz_margin, xz_margin_reset)
    caged = shaping.hamacher(y_caging, xz_caging)
    gripping = jnp.where(caged > 0.97, jnp.clip(grip, 0.0, 1.0), 0.0)
    return (shaping.hamacher(caged, gripping) + caged) / 2.0


def reward_v2(obs, tcp, pads_, action, obj_init_pos, goal, init_tcp):
    """(reward, puck-goal distance) of Meta-World's pick-place v2 reward (metaworld 3.x's
    `reward_function_version="v2"`): the grasp term and-ed (Hamacher) with being in place, plus 1 + 5 x in
    place while lifted in the closed gripper, and 10 once within 0.05 of the goal. `obs` is this step's
    observation, `tcp` the fingertips' midpoint, `pads_ (2, 3)` the left and right pad positions, `action` the
    unclipped action; `obj_init_pos` the puck's reset position, `init_tcp` the fingertips' midpoint after the
    hand reset."""
    obj, opened = obs[4:7], obs[3]
    to_goal = jnp.linalg.norm(obj - goal)
    in_place = shaping.tolerance(to_goal, 0.0, 0.05, jnp.linalg.norm(obj_init_pos - goal))
    grasped = _caging_v2(obj, tcp, pads_, action[-1], obj_init_pos, init_tcp)
    reward = shaping.hamacher(grasped, in_place)
    lifted = (jnp.linalg.norm(obj - tcp) < 0.02) & (opened > 0) & (obj[2] - 0.01 > obj_init_pos[2])
    reward = jnp.where(lifted, reward + 1.0 + 5.0 * in_place, reward)
    return jnp.where(to_goal < 0.05, 10.0, reward), to_goal


def reward_v1(obj, tcp, grip, goal, obj_height, max_placing_dist, init_tcp):
    """(reward, puck-goal distance) of Meta-World v1's pick-place reward as metaworld 3.x computes it
    (`reward_function_version="v1"`): reach + pick + place terms, the lift target (`heightTarget`) the puck's
    height at reset + 0.04. "Pick completed" is re-evaluated each step, as in metaworld 3.x (v1's own env
    latched it for the episode); the reach term's gripper bonus max(grip, 0) / 50 uses the raw action."""
    height_target = obj_height + LIFT_THRESHOLD
    reach = jnp.linalg.norm(obj - tcp)
    placing = jnp.linalg.norm(obj - goal)
    reach_xy = jnp.linalg.norm(obj[:2] - tcp[:2])
    z_rew = jnp.abs(tcp[2] - init_tcp[2])
    reach_rew = jnp.where(reach_xy < 0.05, -reach, -reach_xy - 2.0 * z_rew)
    reach_rew = jnp.where(reach < 0.05, -reach + jnp.maximum(grip, 0.0) / 50.0, reach_rew)
    picked = obj[2] >= height_target - 0.01
    dropped = (obj[2] < obj_height + 0.005) & (placing > 0.02) & (reach > 0.02)
    lifting = (reach < 0.1) & (obj[2] > obj_height + 0.005)
    lift_rew = jnp.where(lifting, 100.0 * jnp.minimum(height_target, obj[2]), 0.0)
    pick_rew = jnp.where(picked & ~dropped, 100.0 * height_target, lift_rew)
    place = 1000.0 * (max_placing_dist - placing) + 1000.0 * (
        jnp.exp(-(placing**2) / 0.01) + jnp.exp(-(placing**2) / 0.001))
    place_rew = jnp.where(picked & (reach < 0.1) & ~dropped, jnp.maximum(place, 0.0), 0.0)
    return reach_rew + pick_rew + place_rew, placing


@dataclass(frozen=True)
class PickPlace(Family):
    """pick-place-v3: pick the puck up and carry it to a hidden goal in the air; solved with the puck within
    0.07 of the goal. `reward_version` "v2" (`reward_v2`, ML10's) or "v1" (`reward_v1`, Meta-World v1's, which
    the paper's ML1 Pick-Place ran). The scene is `scene.mjx_model`'s (the puck a `puck_sides`-gon prism, pairs
    that never touch natively excluded; `wall_contacts` / `finger_table_contacts` False exclude more)."""

    name = "pick-place-v3"
    scene = "sawyer_pick_place_v3.xml"
    low = (-0.1, 0.6, 0.02, -0.1, 0.8, 0.05)
    high = (0.1, 0.7, 0.02, 0.1, 0.9, 0.3)
    reward_version: str = "v2"
    puck_sides: int = 16
    wall_contacts: bool = True
    finger_table_contacts: bool = True

    def __post_init__(self):
        if self.reward_version not in ("v1", "v2"):
            raise ValueError(f"reward_version {self.reward_version!r} is not implemented; valid: 'v1', 'v2'")

    def model(self, hand_mesh_collision, iterations, ls_iterations):
        return scene.mjx_model(self.puck_sides, hand_mesh_collision, self.wall_contacts, self.finger_table_contacts,
                               iterations, ls_iterations)

    def draw(self, rng):
        return _redraw_until_apart(self, rng)

    def place(self, p, vec, ids):
        return _set_free_object(p, vec[:3])

    def objects(self, d, ids):
        return _puck(d, ids)

    def constants(self, d, vec, ids, init_tcp):
        obj_init, goal = jnp.asarray(vec[:3]), jnp.asarray(vec[3:6])
        k = {"obj_init": obj_init, "target": goal}
        if self.reward_version == "v1":
            height = d.geom_xpos[ids.geom["objGeom"], 2]  # the puck geom's height at rest
            lifted_start = jnp.concatenate([obj_init[:2], (height + LIFT_THRESHOLD)[None]])
            k |= {"obj_height": height,
                  "max_placing_dist": jnp.linalg.norm(lifted_start - goal) + height + LIFT_THRESHOLD}
        return k

    def reward(self, d, obs, action, k, ids, init_tcp):
        if self.reward_version == "v1":
            reward, to_goal = reward_v1(obs[4:7], tcp_center(d, ids), action[3], k["target"], k["obj_height"],
                                        k["max_placing_dist"], init_tcp)
        else:
            reward, to_goal = reward_v2(obs, tcp_center(d, ids), pads(d, ids), action, k["obj_init"], k["target"],
                                        init_tcp)
        return reward, to_goal <= SUCCESS_RADIUS


def _rect_prism(curr, zero, one):
    """Meta-World's `rect_prism_tolerance`: the product of `curr`'s fractions from `zero` to `one` per axis
    inside the box they span, 1 outside it."""
    inside = jnp.all(jnp.where(one >= zero, (zero <= curr) & (curr <= one), (one <= curr) & (curr <= zero)))
    return jnp.where(inside, jnp.prod((curr - zero) / (one - zero)), 1.0)


@functools.cache
def _hand_reset_site(scene_name: str, hand_init: tuple, site: str) -> np.ndarray:
    """A site's position after the hand reset (the Data of `scene.hand_reset`, before the objects are placed)."""
    m = scene.mjx_scene(scene_name)
    return np.array(scene.hand_reset(m, np.array(hand_init)).site_xpos[m.site(site).id])


@dataclass(frozen=True)
class PegInsertSide(Family):
    """peg-insert-side-v3: pick the peg up and push its head into the hole of a box placed by the task."""

    name = "peg-insert-side-v3"
    scene = "sawyer_peg_insertion_side.xml"
    low = (0.0, 0.5, 0.02, -0.35, 0.4, -0.001)
    high = (0.2, 0.7, 0.02, -0.25, 0.7, 0.001)
    TARGET_RADIUS = 0.07
    SCALE = (1.0, 2.0, 2.0)  # the head's distance to the hole counts y and z twice

    def draw(self, rng):
        return _redraw_until_apart(self, rng, min_xy=0.1)

    def place(self, p, vec, ids):
        p = _set_free_object(p, vec[:3])
        return p._replace(body_pos=p.body_pos.at[ids.body["box"]].set(vec[3:6]))

    def objects(self, d, ids):
        grasp = ids.site["pegGrasp"]
        return pad_objects(d.site_xpos[grasp], quat_from_matrix(jnp.reshape(d.site_xmat[grasp], (3, 3))))

    def constants(self, d, vec, ids, init_tcp):
        # native reads the peg head's initial position before the peg is placed: where it rests after the
        # hand reset, whatever the task
        head = _hand_reset_site(self.scene, tuple(self.hand_init), "pegHead")
        return {"obj_init": jnp.asarray(vec[:3]), "target": jnp.asarray(vec[3:6]) + jnp.array([0.03, 0.0, 0.13]),
                "peg_head_init": jnp.asarray(head)}

    def reward(self, d, obs, action, k, ids, init_tcp):
        obj, opened, tcp, target = obs[4:7], obs[3], tcp_center(d, ids), k["target"]
        head = d.site_xpos[ids.site["pegHead"]]
        scale = jnp.asarray(self.SCALE)
        tcp_to_obj = jnp.linalg.norm(obj - tcp)
        to_target = jnp.linalg.norm((head - target) * scale)
        in_place = shaping.tolerance(to_target, 0.0, self.TARGET_RADIUS,
                                     jnp.linalg.norm((k["peg_head_init"] - target) * scale))
        site = lambda n: d.site_xpos[ids.site[n]]
        # native: the two "collision boxes" in front of the hole give 1 outside them and a product of the
        # head's per-axis fractions inside (0 at the bottom-right corner)
        boxes = [_rect_prism(head, site(f"bottom_right_corner_collision_box_{i}"),
                             site(f"top_left_corner_collision_box_{i}")) for i in (1, 2)]
        in_place = shaping.hamacher(in_place, shaping.hamacher(boxes[1], boxes[0]))
        grasped = shaping.gripper_caging(action, obj, k["obj_init"], tcp, pads(d, ids), init_tcp, obj_radius=0.0075,
                                         pad_success_thresh=0.03, object_reach_radius=0.01, xz_thresh=0.005,
                                         density="high")
        lifted = (tcp_to_obj < 0.08) & (opened > 0) & (obj[2] - 0.01 > k["obj_init"][2])
        grasped = jnp.where(lifted, 1.0, grasped)
        reward = shaping.hamacher(grasped, in_place) + jnp.where(lifted, 1.0 + 5.0 * in_place, 0.0)
        reward = jnp.where(to_target <= self.TARGET_RADIUS, 10.0, reward)
        return reward, to_target <= self.TARGET_RADIUS


def _sweep_caging(obj, obj_init, tcp, pads_, init_tcp, *, obj_radius: float, grip_margin: float, xz_margin: float):
    """sweep's and sweep-into's own grasp term: the pads caging `obj` in y and the fingertips over it in x-z
    (Hamacher), averaged with the pads gripping it (a tighter y bound) once the cage exceeds 0.95; the gripper
    command plays no part. The y margins use the pads' current positions (native's `init_left_pad` /
    `init_right_pad` are views of the live body positions)."""
    pad_margin = 0.05
    deltas = (obj[1] - pads_[1, 1], pads_[0, 1] - obj[1])  # right, left pad to the object, in y
    margins = [jnp.abs(jnp.abs(x) - pad_margin) for x in deltas]
    caging_y = shaping.hamacher(*[shaping.tolerance(deltas[i], obj_radius, pad_margin, margins[i]) for i in (0, 1)])
    gripping_y = shaping.hamacher(*[shaping.tolerance(deltas[i], obj_radius, grip_margin, margins[i]) for i in (0, 1)])
    xz = np.array([0, 2])
    xz_reset = jnp.linalg.norm(obj_init[xz] - init_tcp[xz]) - xz_margin
    caging_xz = shaping.tolerance(jnp.linalg.norm(tcp[xz] - obj[xz]), 0.0, xz_margin, xz_reset)
    caging = shaping.hamacher(caging_y, caging_xz)
    return (caging + jnp.where(caging > 0.95, gripping_y, 0.0)) / 2.0


def _sweep_reward(d, obs, ids, init_tcp, target, obj_init, grip_margin: float, xz_margin: float):
    obj = obs[4:7]
    to_target = jnp.linalg.norm(obj - target)
    in_place = shaping.tolerance(to_target, 0.0, TARGET_RADIUS, jnp.linalg.norm(obj_init - target))
    grasped = _sweep_caging(obj, obj_init, tcp_center(d, ids), pads(d, ids), init_tcp, obj_radius=0.02,
                            grip_margin=grip_margin, xz_margin=xz_margin)
    reward = 2.0 * grasped + 6.0 * shaping.hamacher(grasped, in_place)
    return jnp.where(to_target < TARGET_RADIUS, 10.0, reward), to_target <= TARGET_RADIUS


@dataclass(frozen=True)
class Sweep(Family):
    """sweep-v3: sweep the block off the table's right edge (the goal at x 0.5, the block's y)."""

    name = "sweep-v3"
    scene = "sawyer_sweep_v3.xml"
    low = (-0.1, 0.6, 0.02)
    high = (0.1, 0.7, 0.02)

    def place(self, p, vec, ids):
        return _set_free_object(p, jnp.stack([vec[0], vec[1], 0.02]))

    def objects(self, d, ids):
        body = ids.body["obj"]
        return pad_objects(d.xpos[body], d.xquat[body])

    def constants(self, d, vec, ids, init_tcp):
        return {"obj_init": jnp.stack([vec[0], vec[1], 0.02]), "target": jnp.stack([0.5, vec[1], 0.01])}

    def reward(self, d, obs, action, k, ids, init_tcp):
        return _sweep_reward(d, obs, ids, init_tcp, k["target"], k["obj_init"], grip_margin=0.03, xz_margin=0.005)


@dataclass(frozen=True)
class Basketball(Family):
    """basketball-v3: pick the ball up and bring it just above the hoop, whose stand the task places."""

    name = "basketball-v3"
    scene = "sawyer_basketball.xml"
    low = (-0.1, 0.6, 0.0299, -0.1, 0.85, 0.0)
    high = (0.1, 0.7, 0.0301, 0.1, 0.9 + 1e-7, 0.0)
    hand_init = F32_HAND_INIT
    TARGET_RADIUS = 0.08
    BALL_Z = float(np.float32(0.03))  # native places the ball at its float32 initial height, not vec[2]

    def draw(self, rng):
        return _redraw_until_apart(self, rng)

    def place(self, p, vec, ids):
        p = _set_free_object(p, jnp.stack([vec[0], vec[1], self.BALL_Z]))
        return p._replace(body_pos=p.body_pos.at[ids.body["basket_goal"]].set(vec[3:6]))

    def objects(self, d, ids):
        body = ids.body["bsktball"]
        return pad_objects(d.xpos[body], d.xquat[body])

    def constants(self, d, vec, ids, init_tcp):
        # native sets the goal site's model position to its world position, which changes nothing: the site
        # sits at its body's (hooplink's) frame and MuJoCo keeps it there (`site_sameframe`)
        return {"obj_init": jnp.stack([vec[0], vec[1], self.BALL_Z]), "target": d.site_xpos[ids.site["goal"]]}

    def reward(self, d, obs, action, k, ids, init_tcp):
        obj, opened = obs[4:7], obs[3]
        target = jnp.asarray(k["target"]).at[2].set(0.3)  # just above the hoop
        scale = jnp.array([1.0, 1.0, 2.0])
        to_target = jnp.linalg.norm((obj - target) * scale)
        in_place = shaping.tolerance(to_target, 0.0, self.TARGET_RADIUS,
                                     jnp.linalg.norm((k["obj_init"] - target) * scale))
        tcp = tcp_center(d, ids)
        grasped = shaping.gripper_caging(action, obj, k["obj_init"], tcp, pads(d, ids), init_tcp, obj_radius=0.025,
                                         pad_success_thresh=0.06, object_reach_radius=0.01, xz_thresh=0.005,
                                         density="high")
        lifted = (jnp.linalg.norm(obj - tcp) < 0.035) & (opened > 0) & (obj[2] - 0.01 > k["obj_init"][2])
        grasped = jnp.where(lifted, 1.0, grasped)
        reward = shaping.hamacher(grasped, in_place) + jnp.where(lifted, 1.0 + 5.0 * in_place, 0.0)
        reward = jnp.where(to_target < self.TARGET_RADIUS, 10.0, reward)
        return reward, to_target <= self.TARGET_RADIUS


@dataclass(frozen=True)
class ShelfPlace(Family):
    """shelf-place-v3: pick the block up and put it on the shelf's middle board; the task places the shelf."""

    name = "shelf-place-v3"
    scene = "sawyer_shelf_placing.xml"
    low = (-0.1, 0.5, 0.019, -0.1, 0.8, 0.299)
    high = (0.1, 0.6, 0.021, 0.1, 0.9, 0.301)
    hand_init = F32_HAND_INIT
    SHELF_BELOW_GOAL = 0.3  # the vector's goal z less this is the shelf body's z

    def draw(self, rng):
        return _redraw_until_apart(self, rng, min_xy=0.1)

    def place(self, p, vec, ids):
        # the block keeps the height it rests at after the hand reset (native's `adjust_initObjPos`)
        p = _set_free_object(p, jnp.stack([vec[0], vec[1], p.qpos[11]]))
        shelf = vec[3:6] - jnp.array([0.0, 0.0, self.SHELF_BELOW_GOAL])
        return p._replace(body_pos=p.body_pos.at[ids.body["shelf"]].set(shelf))

    def objects(self, d, ids):
        return pad_objects(d.xpos[ids.body["obj"]], geom_quat(d, ids.geom["objGeom"]))

    def constants(self, d, vec, ids, init_tcp):
        # native's target, the goal site's offset plus the shelf's position, is the site's world position
        return {"obj_init": d.xpos[ids.body["obj"]], "target": d.site_xpos[ids.site["goal"]]}

    def reward(self, d, obs, action, k, ids, init_tcp):
        obj, opened, tcp, target = obs[4:7], obs[3], tcp_center(d, ids), k["target"]
        to_target = jnp.linalg.norm(obj - target)
        tcp_to_obj = jnp.linalg.norm(obj - tcp)
        in_place = shaping.tolerance(to_target, 0.0, TARGET_RADIUS, jnp.linalg.norm(k["obj_init"] - target))
        grasped = shaping.gripper_caging(action, obj, k["obj_init"], tcp, pads(d, ids), init_tcp, obj_radius=0.02,
                                         pad_success_thresh=0.05, object_reach_radius=0.01, xz_thresh=0.01)
        # native: the product with the grasp takes in_place before the shelf's corrections below, which only
        # reach the lifted bonus
        reward = shaping.hamacher(grasped, in_place)
        below_board = (0.0 < obj[2]) & (obj[2] < 0.24) & (target[0] - 0.15 < obj[0]) & (obj[0] < target[0] + 0.15)
        front = 3 * TARGET_RADIUS
        in_front = below_board & (target[1] - front < obj[1]) & (obj[1] < target[1])
        bound_loss = shaping.hamacher((obj[1] - (target[1] - front)) / front, (0.24 - obj[2]) / 0.24)
        in_place = jnp.where(in_front, jnp.clip(in_place - bound_loss, 0.0, 1.0), in_place)
        in_place = jnp.where(below_board & (obj[1] > target[1]), 0.0, in_place)
        lifted = (tcp_to_obj < 0.025) & (opened > 0) & (obj[2] - 0.01 > k["obj_init"][2])
        reward = jnp.where(lifted, reward + 1.0 + 5.0 * in_place, reward)
        reward = jnp.where(to_target < TARGET_RADIUS, 10.0, reward)
        return reward, to_target <= 0.07


@dataclass(frozen=True)
class SweepInto(Family):
    """sweep-into-v3: sweep the block into the table's hole (at the fixed goal; the vector's goal part is
    drawn but unused)."""

    name = "sweep-into-v3"
    scene = "sawyer_table_with_hole.xml"
    low = (-0.1, 0.6, 0.02, -0.001, 0.8399, 0.0199)
    high = (0.1, 0.7, 0.02, 0.001, 0.8401, 0.0201)
    GOAL = (0.0, 0.84, 0.02)

    def draw(self, rng):
        # native redraws until the block is 0.15 from the fixed goal, not from the vector's goal
        return _redraw_until_apart(self, rng, goal_xy=self.GOAL[:2])

    def place(self, p, vec, ids):
        # the block keeps the height it rests at after the hand reset
        return _set_free_object(p, jnp.stack([vec[0], vec[1], p.qpos[11]]))

    def objects(self, d, ids):
        return pad_objects(d.xpos[ids.body["obj"]], geom_quat(d, ids.geom["objGeom"]))

    def constants(self, d, vec, ids, init_tcp):
        return {"obj_init": d.xpos[ids.body["obj"]], "target": jnp.asarray(self.GOAL)}

    def reward(self, d, obs, action, k, ids, init_tcp):
        target = jnp.asarray(k["target"]).at[2].set(obs[6])  # native measures in the block's own height
        return _sweep_reward(d, obs, ids, init_tcp, target, k["obj_init"], grip_margin=0.025, xz_margin=0.01)


FAMILIES = (Reach(), Push(), PickPlace(), PegInsertSide(), Sweep(), Basketball(), ShelfPlace(), SweepInto())
