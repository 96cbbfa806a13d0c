"""The shaded fish over its flow (fidelity/lbm/composite.py): pixels traced to the swimming plane, the field
sampled there, the fish's own pixels kept."""

import numpy as np
import pytest

from fidelity import make_physics
from fidelity.lbm import render as fr
from fidelity.lbm.composite import composite_frame, plane_points, sample
from fidelity.lbm.physics import LBMFishPhysics


def test_pixels_trace_to_the_plane_where_the_camera_sees_the_fish():
    fish = make_physics("mujoco")
    fish.reset(seed=0, heading=0.4)
    for _ in range(5):
        fish.step(np.full(5, 0.5))
    camera = fish.camera(320, 240, "angled")
    points = plane_points(camera)  # (240, 320, 2)
    world = np.column_stack([points.reshape(-1, 2), np.zeros(points.size // 2), np.ones(points.size // 2)])
    pixels = world @ camera.matrix.T
    cols, rows = (pixels[:, :2] / pixels[:, 2:]).T
    np.testing.assert_allclose(cols.reshape(240, 320), np.arange(320)[None, :].repeat(240, 0), atol=1e-6)
    np.testing.assert_allclose(rows.reshape(240, 320), np.arange(240)[:, None].repeat(320, 1), atol=1e-6)
    top = fish.camera(320, 240, "top")
    seen = fish.fish_pixels(320, 240, "top")
    for g in range(1, 7):  # the hull's centres, at mid-depth: the fish is seen there, and traced back there
        u = top.matrix @ np.append(fish.data.geom_xpos[g], 1.0)
        c, r = np.rint(u[:2] / u[2]).astype(int)
        assert seen[r, c]
        assert np.linalg.norm(plane_points(top)[r, c] - fish.data.geom_xpos[g, :2]) < 0.005  # 2 px
    fish.close()


def test_sample_is_bilinear_inside_and_nan_outside():
    x, y = np.meshgrid(np.arange(8) + 0.5, np.arange(6) + 0.5, indexing="ij")
    field = 2.0 * x - 3.0 * y  # linear: bilinear interpolation is exact
    points = np.array([[1.3, 2.2], [4.0, 0.9], [7.4, 5.5], [-1.0, 2.0], [3.0, 5.8]])
    got = sample(field, (0.0, 8.0, 0.0, 6.0), points)
    np.testing.assert_allclose(got[:3], 2.0 * points[:3, 0] - 3.0 * points[:3, 1], rtol=1e-12)
    assert np.isnan(got[3:]).all()  # beyond the outermost cell centres


def test_composite_keeps_the_shaded_fish_over_the_coloured_field():
    fish = LBMFishPhysics(lattice="D2Q9", dx=0.04, window=(0.8, 0.8), sponge=0.08)
    fish.reset(seed=0)
    for _ in range(5):
        fish.step(np.full(5, np.radians(60.0)))
    frame = fish.render(320, 240, camera="top:vorticity", vmax=20.0)
    shaded, seen = fish.render(320, 240, camera="top"), fish.fish_pixels(320, 240, "top")
    np.testing.assert_array_equal(frame[seen], shaded[seen])
    values = sample(fish.field("vorticity"), fish.window.extent(), plane_points(fish.camera(320, 240, "top")))
    expected = fr.colours(values, "vorticity", 20.0)
    clear = ~seen
    clear[:40], clear[-40:], clear[:, -80:] = False, False, False  # the label, scale bar and colour bar
    assert np.mean(np.all(frame[clear] == expected[clear], axis=-1)) > 0.999
    with pytest.raises(ValueError, match="unknown field"):
        composite_frame(fish, "pressure", 64, 48)
    fish.close()
