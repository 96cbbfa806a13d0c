"""Frames of the MuJoCo cameras through dm_control (fidelity/body.py): the same pixels as mujoco.Renderer,
the renderer they replaced, one Camera kept per size and camera, the overlay's markers and label drawn."""

import subprocess
import sys

import numpy as np

from fidelity import make_physics
from fidelity.body import Overlay

# mujoco.Renderer in its own process: its GL context and dm_control's do not share a process
REFERENCE = r"""
import sys
import numpy as np
import fidelity  # MUJOCO_GL before mujoco loads
import mujoco
from fidelity import make_physics
p = make_physics("mujoco"); p.reset(seed=0, heading=0.4)
for _ in range(10):
    p.step(np.full(5, 0.5))
out = {}
for cam in ("top", "angled"):
    r = mujoco.Renderer(p.model, 240, 320)
    r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
    r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
    r.update_scene(p.data, camera=cam)
    out[cam] = r.render()
np.savez(sys.argv[1], **out)
"""


def _bent_fish():
    p = make_physics("mujoco")
    p.reset(seed=0, heading=0.4)
    for _ in range(10):
        p.step(np.full(5, 0.5))
    return p


def test_frames_match_mujoco_renderer_pixel_for_pixel(tmp_path):
    subprocess.run([sys.executable, "-c", REFERENCE, str(tmp_path / "ref.npz")], check=True)
    ref = np.load(tmp_path / "ref.npz")
    p = _bent_fish()
    for cam in ("top", "angled"):
        np.testing.assert_array_equal(p.render(320, 240, camera=cam), ref[cam])
    p.close()


def test_one_camera_per_size_and_name_and_the_overlay_drawn():
    p = _bent_fish()
    plain = p.render(320, 240)
    marked = p.render(320, 240, overlay=Overlay(trail=np.array([[0.1 * i, 0.0] for i in range(5)]),
                                                 target_direction=1.0))
    labelled = p.render(320, 240, overlay=Overlay(label="t = 0.20 s"))
    assert len(p._cameras) == 1  # the same Camera for every frame of this size
    assert (marked != plain).any() and (labelled[:30, :120] != plain[:30, :120]).any()
    np.testing.assert_array_equal(labelled[60:], plain[60:])  # the label only in the top-left corner
    p.render(160, 120, camera="angled")
    assert len(p._cameras) == 2
    p.close()
