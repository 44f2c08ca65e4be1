"""Pictures of one trial: frames from a trajectory, and a video or animated image from frames.

Host-side numpy only; the policy rollout that produces the trajectory is the caller's.

* `render_mujoco(mj_model, qpos, width=, height=, camera=)`: MuJoCo frames `(T, H, W, 3) uint8`, rendered
  offscreen with `mujoco.Renderer`, one per row of `qpos (T, nq)`.
* `render_grid(positions, goal, size=)`: Grid-World frames: the grid, the goal cell, the path walked so far
  and the agent, one per row of `positions (T, 2)`.
* `write_video(frames, path, fps)`: `.mp4` (H.264 through imageio-ffmpeg, the `render` extra) or `.gif`
  (Pillow).

Offscreen OpenGL: MuJoCo picks its backend from `MUJOCO_GL` when `mujoco` is first imported. Importing this
module first, on a machine without a display (no `DISPLAY`), sets `MUJOCO_GL=egl` unless it is set: EGL
renders on an NVIDIA GPU and, through Mesa's software rasteriser, on a CPU (Debian/Ubuntu packages
`libegl1 libegl-mesa0 libgl1-mesa-dri`); `MUJOCO_GL=osmesa` (package `libosmesa6`) also works on a CPU. When
`mujoco` was imported before with no usable backend, `render_mujoco` raises `RenderError` saying so.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np


class RenderError(RuntimeError):
    """Rendering cannot run here (no OpenGL backend, a missing package, a bad argument); one line for the user."""


def configure_gl() -> str | None:
    """Choose EGL for MuJoCo when there is no display and nothing was chosen, if `mujoco` is not imported yet.
    Returns the `MUJOCO_GL` in effect (None: MuJoCo's default, GLFW, which needs a display)."""
    if "mujoco" not in sys.modules and not os.environ.get("MUJOCO_GL") and not os.environ.get("DISPLAY"):
        os.environ["MUJOCO_GL"] = "egl"
    return os.environ.get("MUJOCO_GL") or None


configure_gl()


def _renderer(mj_model, width: int, height: int):
    import mujoco

    try:
        return mujoco.Renderer(mj_model, height=height, width=width)
    except Exception as e:  # the backend's own errors: FatalError, ImportError, OpenGL errors
        gl = os.environ.get("MUJOCO_GL") or "glfw (MuJoCo's default)"
        raise RenderError(
            f"MuJoCo cannot render offscreen with MUJOCO_GL={gl} ({type(e).__name__}: {str(e).splitlines()[0]}); "
            "set MUJOCO_GL=egl (with libegl1 libegl-mesa0 libgl1-mesa-dri on a CPU) or MUJOCO_GL=osmesa "
            "(libosmesa6) before mujoco is first imported") from None


def _tracking_camera(mj_model, data, body: int):
    """A free camera following `body` from the side, far enough to see every non-plane geom of the pose in
    `data` (a floor plane would make the model's own extent useless)."""
    import mujoco

    solid = mj_model.geom_type != mujoco.mjtGeom.mjGEOM_PLANE
    reach = np.linalg.norm(data.geom_xpos[solid] - data.xpos[body], axis=1) + mj_model.geom_rbound[solid]
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    cam.trackbodyid = body
    cam.distance = 3.0 * float(reach.max()) if reach.size else float(mj_model.stat.extent)
    cam.azimuth, cam.elevation = 90.0, -15.0
    return cam


def render_mujoco(mj_model, qpos, *, body_pos=None, width: int = 480, height: int = 360,
                  camera: int | str | None = None, track_body: int = 1) -> np.ndarray:
    """Frames `(T, height, width, 3) uint8` of the poses `qpos (T, nq)` of a native `mujoco.MjModel`.

    `body_pos (T, nbody, 3)`: the model's body positions per frame, for tasks that place their objects by moving
    bodies (Meta-World's); None keeps the model's. `camera`: a camera of the model (name or id), or None for a
    free camera tracking body `track_body` (default 1, the first body after the world: the torso of the gym/brax
    locomotion models) from the side. Only positions are set (velocities zero): the frames show poses, which is
    all a picture needs. The model is not modified: a larger image than its offscreen buffer, or moved bodies,
    are rendered from a copy."""
    import mujoco

    qpos = np.asarray(qpos, dtype=np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != mj_model.nq:
        raise RenderError(f"qpos must have shape (T, nq={mj_model.nq}), got {qpos.shape}")
    if body_pos is not None:
        body_pos = np.asarray(body_pos, dtype=np.float64)
        if body_pos.shape != (len(qpos), mj_model.nbody, 3):
            raise RenderError(f"body_pos must have shape (T={len(qpos)}, nbody={mj_model.nbody}, 3), "
                              f"got {body_pos.shape}")
    if width < 1 or height < 1:
        raise RenderError(f"width and height must be positive, got {width}x{height}")
    if body_pos is not None or width > mj_model.vis.global_.offwidth or height > mj_model.vis.global_.offheight:
        import copy

        mj_model = copy.deepcopy(mj_model)
        mj_model.vis.global_.offwidth = max(width, mj_model.vis.global_.offwidth)
        mj_model.vis.global_.offheight = max(height, mj_model.vis.global_.offheight)
    if isinstance(camera, str) and mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
        raise RenderError(f"the model has no camera named {camera!r}")
    if camera is None and not 0 <= track_body < mj_model.nbody:
        raise RenderError(f"track_body {track_body} is not a body of the model (it has {mj_model.nbody})")
    data = mujoco.MjData(mj_model)

    def pose(t):
        if body_pos is not None:
            mj_model.body_pos[:] = body_pos[t]
        data.qpos[:] = qpos[t]
        mujoco.mj_forward(mj_model, data)

    pose(0)
    cam = _tracking_camera(mj_model, data, track_body) if camera is None else camera
    frames = np.empty((len(qpos), height, width, 3), np.uint8)
    renderer = _renderer(mj_model, width, height)
    try:
        for t in range(len(qpos)):
            pose(t)
            renderer.update_scene(data, camera=cam)
            frames[t] = renderer.render()
    finally:
        renderer.close()
    return frames


GRID_COLOURS = {"background": (245, 245, 245), "line": (190, 190, 190), "goal": (60, 170, 75),
                "path": (150, 180, 230), "agent": (30, 70, 200)}


def render_grid(positions, goal, size: int = 5, cell: int = 32) -> np.ndarray:
    """Frames `(T, size*cell + 1, size*cell + 1, 3) uint8` of a Grid-World trial.

    `positions (T, 2)` and `goal (2,)` are integer cells `(x, y)` in `[0, size)`; x grows to the right and y
    upwards, so `(0, 0)` is the bottom-left cell. Frame t shows the goal cell, every cell visited up to step t
    (the path) and the agent at `positions[t]`."""
    positions = np.asarray(positions)
    goal = np.asarray(goal)
    if positions.ndim != 2 or positions.shape[1] != 2 or goal.shape != (2,):
        raise RenderError(f"positions must be (T, 2) and goal (2,), got {positions.shape} and {goal.shape}")
    if (positions < 0).any() or (positions >= size).any() or (goal < 0).any() or (goal >= size).any():
        raise RenderError(f"cells must lie in [0, {size})")
    side = size * cell + 1
    base = np.empty((side, side, 3), np.uint8)
    base[:] = GRID_COLOURS["background"]
    base[::cell, :] = GRID_COLOURS["line"]
    base[:, ::cell] = GRID_COLOURS["line"]

    def box(img, xy, colour, margin):
        x, y = int(xy[0]), int(xy[1])
        top = (size - 1 - y) * cell  # y upwards: row 0 of the image is the top of the grid
        img[top + 1 + margin: top + cell - margin, x * cell + 1 + margin: (x + 1) * cell - margin] = colour

    box(base, goal, GRID_COLOURS["goal"], 0)
    frames = np.empty((len(positions), side, side, 3), np.uint8)
    trail = base.copy()
    for t, xy in enumerate(positions):
        box(trail, xy, GRID_COLOURS["path"], cell // 3)
        frames[t] = trail
        box(frames[t], xy, GRID_COLOURS["agent"], cell // 6)
    return frames


def write_video(frames, path, fps: float = 20) -> Path:
    """Write frames `(T, H, W, 3) uint8` to `path`: `.mp4` (H.264, yuv420p) or `.gif` (looping).
    Returns the path. An mp4's odd width or height is padded by one pixel (H.264 wants even sizes)."""
    frames = np.asarray(frames)
    path = Path(path)
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8 or len(frames) == 0:
        raise RenderError(f"frames must be a non-empty (T, H, W, 3) uint8 array, got {frames.shape} {frames.dtype}")
    if fps <= 0:
        raise RenderError(f"fps must be positive, got {fps}")
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise RenderError(f"{path}: write .mp4 or .gif")
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".gif":
        from PIL import Image

        images = [Image.fromarray(f) for f in frames]
        images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)
        return path
    try:
        import imageio_ffmpeg
    except ImportError:
        raise RenderError("writing mp4 needs imageio-ffmpeg: pip install 'hyperjax[render]'") from None
    pad_h, pad_w = frames.shape[1] % 2, frames.shape[2] % 2
    if pad_h or pad_w:
        frames = np.pad(frames, ((0, 0), (0, pad_h), (0, pad_w), (0, 0)), mode="edge")
    writer = imageio_ffmpeg.write_frames(str(path), (frames.shape[2], frames.shape[1]), fps=fps, codec="libx264",
                                         pix_fmt_out="yuv420p", macro_block_size=1, quality=7)
    writer.send(None)  # start ffmpeg
    try:
        for f in frames:
            writer.send(np.ascontiguousarray(f))
    finally:
        writer.close()
    return path
