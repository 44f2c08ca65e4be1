"""The Sawyer pick-place scene from the installed metaworld package, adapted to what MJX can collide.

The MJCF (`metaworld/assets/sawyer_xyz/sawyer_pick_place_v3.xml`) and its meshes are read from the
installed `metaworld` package (the `metaworld` extra); nothing is copied into this repository.

`native_model()` is that scene as native Meta-World compiles it, with the MuJoCo-4 weld fix of
`native.py` applied to `eq_data`.

`mjx_model(...)` edits the compiled scene through `mujoco.MjSpec` where MJX's JAX collision code has
no function for a geom pair of the scene (checked by `mjx.put_model`):

* the puck `objGeom` is a cylinder (radius 0.02, half-height 0.02); MJX has no cylinder-box or
  cylinder-mesh collision, and the finger pads, claws, table and walls are boxes. The cylinder keeps
  its mass and inertia but stops colliding; a massless convex prism with `puck_sides` sides inscribed
  in the same cylinder (same friction, condim, solref, solimp) collides in its place;
* MJX implements no contact margin for mesh pairs; the four finger boxes (claws and pads) carry
  `margin=0.001`, so with the puck now a mesh their margin is set to 0;
* the Sawyer's `right_hand` mesh (6,693 vertices; the only other colliding mesh besides the inert
  `right_l6`, whose contype/conaffinity match nothing) collides only if `hand_mesh_collision`, on a hull of
  `HAND_HULL_VERTICES` vertices.

`mjx_scene(name, ...)` makes any other Sawyer scene (ML10's classes) collidable by the same edits and, given a
class's census of body pairs seen in contact in native Meta-World (`contacts.TOUCHING`, written by
`benchmarks/contact_census.py`), excludes every other body pair: MJX has no broad phase and runs every candidate
pair's narrow phase at every step. A deviation where a policy makes a contact the census never saw (a finger
against a retaining wall, say): native Meta-World would collide it, MJX lets it pass. With `hand_mesh_collision`,
ML10's classes collide the hand mesh where the census saw the hand touch (`sawyer.Family.hand_contacts`; door-close's
and lever-pull's scripted episodes push with it), on a hull of `HAND_HULL_VERTICES` vertices.

Solver options are Meta-World's (Newton, 50 iterations, 50 line-search iterations, elliptic cones,
timestep 0.0025) unless `iterations` / `ls_iterations` say otherwise.
"""

from __future__ import annotations

import functools
import importlib.util
import os

import mujoco
import numpy as np

SCENE = "sawyer_xyz/sawyer_pick_place_v3.xml"
_WELD_DATA = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 5.0])
FINGER_BOXES = ("rightclaw_it", "rightpad_geom", "leftclaw_it", "leftpad_geom")
FINGER_BODIES = ("rightclaw", "rightpad", "leftclaw", "leftpad")
HAND_BODY, HAND_MESH = "right_hand", "eGripperBase"  # the hand and its colliding mesh
# The hand's convex hull in the MJX scenes (MuJoCo's `maxhullvert`; it changes no mass or inertia, the hand's inertial
# being explicit): on its full 883-vertex hull MJX's collisions miss contacts that native MuJoCo makes (MJX decimates
# the hull's coplanar faces of more than 20 vertices); on a 128-vertex hull MJX's contacts match native MuJoCo's on
# the same hull (BENCHMARKS.md, ML10's replays).
HAND_HULL_VERTICES = 128
HAND_INIT_POS = np.array([0.0, 0.6, 0.2])
MOCAP_QUAT = np.array([1.0, 0.0, 1.0, 0.0])  # what Meta-World writes; MuJoCo normalises it
FRAME_SKIP = 5
HAND_RESET_STEPS = 50


def scene_path(name: str = SCENE) -> str:
    """Path of an MJCF (default pick-place's) inside the installed metaworld package (ImportError without it).
    Located with `importlib.util.find_spec`, which does not import (run) the package."""
    found = importlib.util.find_spec("metaworld")
    if found is None or not found.submodule_search_locations:
        raise ImportError("the Meta-World tasks need the scenes of the `metaworld` package: run `make metaworld`")
    return os.path.join(found.submodule_search_locations[0], "assets", name)


def _fix_welds(m: mujoco.MjModel) -> mujoco.MjModel:
    for i in range(m.neq):
        if m.eq_type[i] == mujoco.mjtEq.mjEQ_WELD:
            m.eq_data[i, : _WELD_DATA.size] = _WELD_DATA
    return m


def native_model(name: str = SCENE) -> mujoco.MjModel:
    """A scene exactly as native Meta-World compiles it (plus the weld fix)."""
    return _fix_welds(mujoco.MjModel.from_xml_path(scene_path(name)))


def _prism(spec: mujoco.MjSpec, compiled: mujoco.MjModel, cylinder, geom_id: int, sides: int, name: str):
    """A massless convex `sides`-gon prism inscribed in `cylinder`, colliding as it did (same pose, friction,
    condim, solref, solimp, margin, contact bits); the cylinder keeps its mass and inertia and stops colliding.
    Pose and size come from geom `geom_id` of `compiled` (`spec` compiled before any edit): the spec's `pos` /
    `quat` / `size` do not hold a cylinder placed by `euler`, `axisangle` or `fromto` (door-open's handle bars,
    for example)."""
    r, h = (float(x) for x in compiled.geom_size[geom_id][:2])
    ang = 2.0 * np.pi * np.arange(sides) / sides
    ring = np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
    verts = np.concatenate([np.hstack([ring, np.full((sides, 1), -h)]), np.hstack([ring, np.full((sides, 1), h)])])
    mesh = spec.add_mesh()
    mesh.name = f"{name}_mesh"
    mesh.uservert = verts.ravel().tolist()
    prism = cylinder.parent.add_geom()
    prism.name = name
    prism.type = mujoco.mjtGeom.mjGEOM_MESH
    prism.meshname = mesh.name
    prism.pos, prism.quat = compiled.geom_pos[geom_id], compiled.geom_quat[geom_id]
    prism.friction, prism.condim = cylinder.friction, cylinder.condim
    prism.solref, prism.solimp, prism.margin = cylinder.solref, cylinder.solimp, cylinder.margin
    prism.contype, prism.conaffinity = cylinder.contype, cylinder.conaffinity
    prism.mass = 0.0
    prism.group = 3
    cylinder.contype = cylinder.conaffinity = 0
    return prism


def inflate_box(m: mujoco.MjModel, geom: int, by: float) -> None:
    """Grow a compiled box geom by `by` on every side, in place: its size, bounding sphere and box. A face contact
    of the grown box starts where a contact margin of `by` starts one on the box (MJX's box and convex collisions
    emit no contact for separated geoms, so a margin does nothing there). Mass and inertia stay the compiled ones."""
    assert m.geom_type[geom] == mujoco.mjtGeom.mjGEOM_BOX, m.geom(geom).name
    m.geom_size[geom] += by
    m.geom_aabb[geom, 3:] += by
    m.geom_rbound[geom] = np.linalg.norm(m.geom_size[geom])


def _hand_mesh_off(m: mujoco.MjModel) -> None:
    hand = m.body(HAND_BODY).id
    for g in range(m.ngeom):
        if m.geom_bodyid[g] == hand and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            m.geom_contype[g] = m.geom_conaffinity[g] = 0


def body_label(m: mujoco.MjModel, body: int) -> str:
    """A body's name, or `body<id>` for an unnamed one (ids are the native scene's: the edits add no body)."""
    return m.body(body).name or f"body{body}"


def body_pair(m: mujoco.MjModel, b1: int, b2: int) -> tuple[str, str]:
    """Two bodies as the sorted pair of their `body_label`s, the form of `contacts.TOUCHING`."""
    return tuple(sorted((body_label(m, b1), body_label(m, b2))))


def _finger_reachable(b1: str, b2: str) -> bool:
    """One finger body and something other than the floor (`world`), the retaining walls or another finger."""
    return (b1 in FINGER_BODIES) != (b2 in FINGER_BODIES) and not {b1, b2} & {"world", "RetainingWall"}


@functools.cache
def mjx_scene(name: str, hand_mesh_collision: bool = False, iterations: int = 50, ls_iterations: int = 50,
              cylinder_sides: int = 16, touching: tuple | None = None, hand_hull_vertices: int = -1) -> mujoco.MjModel:
    """Any Sawyer scene made MJX-collidable by the same three edits as pick-place's (module docstring): every
    colliding cylinder collides as an inscribed `cylinder_sides`-gon prism (named `<geom or body>_prism<i>`),
    the finger boxes' contact margins are 0 (MJX has no margin for mesh pairs), and the hand mesh collides
    only if `hand_mesh_collision`. With `touching` (sorted pairs of `body_label`s, e.g. a class's entry of
    `contacts.TOUCHING`), every other pair of bodies with colliding geoms is excluded, but a finger body keeps
    its pairs with everything except the floor, the retaining walls and the other fingers (what a policy can
    reach; ML1's `mjx_model` excludes the same); without `touching`, no pair is excluded. `hand_hull_vertices`
    caps the vertices of the hand mesh's convex hull (MuJoCo's `maxhullvert`; -1: none, the scene's 883).
    Cached: treat the result as read-only."""
    spec = mujoco.MjSpec.from_file(scene_path(f"sawyer_xyz/{name}"))
    spec.mesh(HAND_MESH).maxhullvert = hand_hull_vertices
    compiled = spec.compile()
    cylinders = [(g, g.id) for g in spec.geoms
                 if g.type == mujoco.mjtGeom.mjGEOM_CYLINDER and (g.contype or g.conaffinity)]
    for i, (g, geom_id) in enumerate(cylinders):  # ids read before the first edit renumbers them
        _prism(spec, compiled, g, geom_id, cylinder_sides, f"{g.name or g.parent.name}_prism{i}")
    for finger in FINGER_BOXES:
        spec.geom(finger).margin = 0.0
    if touching is not None:
        colliding = sorted({compiled.geom_bodyid[g] for g in range(compiled.ngeom)
                            if compiled.geom_contype[g] or compiled.geom_conaffinity[g]})
        keep = set(touching)
        for b in colliding:
            spec.bodies[b].name = body_label(compiled, b)  # an exclude names its bodies
        for i, b1 in enumerate(colliding):
            for b2 in colliding[i + 1:]:
                pair = body_pair(compiled, b1, b2)
                if pair not in keep and not _finger_reachable(*pair):
                    ex = spec.add_exclude()
                    ex.bodyname1, ex.bodyname2 = pair
    m = _fix_welds(spec.compile())
    if not hand_mesh_collision:
        _hand_mesh_off(m)
    m.opt.iterations = iterations
    m.opt.ls_iterations = ls_iterations
    return m


@functools.cache
def mjx_model(
    puck_sides: int,
    hand_mesh_collision: bool,
    wall_contacts: bool,
    finger_table_contacts: bool,
    iterations: int,
    ls_iterations: int,
) -> mujoco.MjModel:
    """The scene with MJX-collidable geoms (module docstring). Cached: treat the result as read-only."""
    spec = mujoco.MjSpec.from_file(scene_path())
    spec.mesh(HAND_MESH).maxhullvert = HAND_HULL_VERTICES
    compiled = spec.compile()
    _prism(spec, compiled, spec.geom("objGeom"), compiled.geom("objGeom").id, puck_sides, "objGeom_prism")
    for name in FINGER_BOXES:
        spec.geom(name).margin = 0.0
    # pairs that never touched in native scripted and random-action runs (floor under the table,
    # fingers against walls or each other); MJX computes every candidate pair every step
    excluded = [("obj", "world")] + [(f, b) for f in FINGER_BODIES for b in ("world", "RetainingWall")]
    excluded += [(r, lft) for r in FINGER_BODIES[:2] for lft in FINGER_BODIES[2:]]
    if not wall_contacts:
        excluded.append(("obj", "RetainingWall"))
    if not finger_table_contacts:
        excluded += [(f, "tablelink") for f in FINGER_BODIES]
    for b1, b2 in excluded:
        ex = spec.add_exclude()
        ex.bodyname1, ex.bodyname2 = b1, b2
    m = _fix_welds(spec.compile())
    if not hand_mesh_collision:
        _hand_mesh_off(m)
    m.opt.iterations = iterations
    m.opt.ls_iterations = ls_iterations
    return m


def hand_reset(m: mujoco.MjModel, hand_init: np.ndarray = HAND_INIT_POS,
               substeps: int = HAND_RESET_STEPS * FRAME_SKIP) -> mujoco.MjData:
    """Meta-World's `_reset_hand` from `mj_resetData`: 50 x (mocap to the initial hand position `hand_init`,
    gripper opened, 5 MuJoCo steps), or only its first `substeps` MuJoCo steps. It does not depend on the task;
    the object rests at its compiled position meanwhile. Returns the Data right after the last `mj_step`
    (kinematics one substep behind, as Meta-World reads `init_tcp` there)."""
    d = mujoco.MjData(m)
    mujoco.mj_resetData(m, d)
    mocap = m.body_mocapid[m.body("mocap").id]
    for i in range(0, substeps, FRAME_SKIP):
        d.mocap_pos[mocap] = hand_init
        d.mocap_quat[mocap] = MOCAP_QUAT
        d.ctrl[:] = [-1.0, 1.0]
        mujoco.mj_step(m, d, nstep=min(FRAME_SKIP, substeps - i))
    return d
