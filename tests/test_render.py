"""src/hyperjax/render.py: frames of a trial (MuJoCo offscreen, Grid-World) and the files they go to."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from hyperjax.render import GRID_COLOURS, RenderError, render_grid, write_video

PATH = np.array([[0, 0], [1, 0], [1, 1], [2, 1], [2, 2], [2, 2]])
GOAL = np.array([2, 2])


def _cell(frame, xy, size=5, cell=32):
    """The colour at the centre of cell (x, y) (y upwards)."""
    return tuple(frame[(size - 1 - xy[1]) * cell + cell // 2, xy[0] * cell + cell // 2])


def test_grid_frames_show_goal_path_and_agent():
    frames = render_grid(PATH, GOAL, size=5)
    assert frames.shape == (6, 161, 161, 3) and frames.dtype == np.uint8
    for t, xy in enumerate(PATH):
        assert _cell(frames[t], xy) == GRID_COLOURS["agent"]
        for earlier in PATH[:t]:
            if tuple(earlier) != tuple(xy):
                assert _cell(frames[t], earlier) == GRID_COLOURS["path"]
        assert _cell(frames[t], (4, 4)) == GRID_COLOURS["background"]  # never visited
    assert _cell(frames[0], GOAL) == GRID_COLOURS["goal"]
    assert all((frames[t] != frames[t + 1]).any() for t in range(4))  # the agent moved
    assert (frames[4] == frames[5]).all()  # it stayed on the goal
    assert _cell(render_grid(PATH, GOAL, size=5)[0], (0, 0)) == GRID_COLOURS["agent"]  # (0, 0): bottom left
    assert tuple(frames[0][-16, 16]) == GRID_COLOURS["agent"]


def test_grid_rejects_cells_outside():
    with pytest.raises(RenderError, match="cells must lie in"):
        render_grid([[0, 5]], GOAL, size=5)


def test_gif_and_mp4_hold_the_frames(tmp_path):
    from PIL import Image

    frames = render_grid(PATH, GOAL, size=5)
    gif = write_video(frames, tmp_path / "trial.gif", fps=5)
    with Image.open(gif) as im:  # Pillow merges the two identical last frames into one of double duration
        assert im.size == (161, 161) and im.n_frames == 5
        durations = []
        for i in range(im.n_frames):
            im.seek(i)
            durations.append(im.info["duration"])
            assert _cell(np.asarray(im.convert("RGB")), PATH[i]) == GRID_COLOURS["agent"]
        assert durations == [200, 200, 200, 200, 400]

    import imageio_ffmpeg

    mp4 = write_video(frames, tmp_path / "sub" / "trial.mp4", fps=10)
    reader = imageio_ffmpeg.read_frames(str(mp4))
    meta = reader.__next__()
    decoded = [np.frombuffer(f, np.uint8).reshape(162, 162, 3) for f in reader]  # padded to even sizes
    assert meta["size"] == (162, 162) and meta["fps"] == 10 and len(decoded) == 6
    assert np.abs(decoded[3][:161, :161].astype(int) - frames[3]).mean() < 8  # lossy, but the same picture
    with pytest.raises(RenderError, match="write .mp4 or .gif"):
        write_video(frames, tmp_path / "trial.avi")


MUJOCO_SCRIPT = """
import json, os, sys
import hyperjax.render as render  # first: chooses an offscreen backend, as `hyperjax render` will
import brax, mujoco, numpy as np
m = mujoco.MjModel.from_xml_path(os.path.join(os.path.dirname(brax.__file__), "envs/assets/half_cheetah.xml"))
offwidth = m.vis.global_.offwidth
T = 4
qpos = np.tile(m.qpos0, (T, 1))
qpos[:, 0] = np.linspace(0, 1, T)              # the torso runs forwards
qpos[:, 3:] = np.linspace(-0.5, 0.5, T)[:, None]  # and the legs swing
free = render.render_mujoco(m, qpos, width=96, height=64)
track = render.render_mujoco(m, qpos, width=96, height=64, camera="track")
big = render.render_mujoco(m, qpos[:1], width=offwidth + 2, height=48)
body_pos0 = m.body_pos.copy()
moved = np.tile(m.body_pos, (T, 1, 1))
moved[:, 1, 2] += np.linspace(0, 0.6, T)        # the same pose, the torso's body raised frame by frame
lifted = render.render_mujoco(m, np.tile(m.qpos0, (T, 1)), body_pos=moved, width=96, height=64, track_body=0)
try:
    render.render_mujoco(m, qpos, body_pos=moved[:, :2], width=8, height=8)
    bad_body_pos = ""
except render.RenderError as e:
    bad_body_pos = str(e)
print(json.dumps({"gl": os.environ.get("MUJOCO_GL"), "shape": free.shape, "dtype": str(free.dtype),
                  "track_shape": track.shape, "big_shape": big.shape,
                  "offwidth_kept": m.vis.global_.offwidth == offwidth,
                  "differ": [bool((f[i] != f[i + 1]).any()) for f in (free, track) for i in range(T - 1)],
                  "std": float(free.std()), "same_as_track": bool((free == track).all()),
                  "lifted_differ": [bool((lifted[i] != lifted[i + 1]).any()) for i in range(T - 1)],
                  "body_pos_kept": bool((m.body_pos == body_pos0).all()), "bad_body_pos": bad_body_pos}))
"""


def test_mujoco_frames_render_offscreen_and_change_over_time():
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "PYOPENGL_PLATFORM")}
    r = subprocess.run([sys.executable, "-c", MUJOCO_SCRIPT], capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["gl"] == "egl"  # chosen by hyperjax.render on a machine without a display
    assert out["shape"] == [4, 64, 96, 3] and out["dtype"] == "uint8" and out["track_shape"] == [4, 64, 96, 3]
    assert out["big_shape"][1:] == [48, out["big_shape"][2], 3] and out["offwidth_kept"]
    assert all(out["differ"]) and out["std"] > 5 and not out["same_as_track"]
    # moved bodies (Meta-World places its objects so) show in the frames; the model itself is left as it was
    assert all(out["lifted_differ"]) and out["body_pos_kept"] and "body_pos must have shape" in out["bad_body_pos"]
