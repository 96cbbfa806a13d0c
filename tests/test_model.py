"""The MJCF robot: mass, length, links, joints, limits, time step; the generator and XML agree."""

import math
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from fidelity.body import BODY_LENGTH, FISH_XML, N_JOINTS, N_LINKS
from fidelity.mujoco_fluid import MujocoFishPhysics


@pytest.fixture(scope="module")
def physics():
    return MujocoFishPhysics()


def test_mass_volume_and_neutral_buoyancy(physics):
    m = physics.model
    assert m.body_mass[1:].sum() == pytest.approx(1.1, rel=1e-4)
    # every fish geom has water's density, so its volume is mass / 1000 = 1.1 L: neutrally buoyant
    spec = mujoco.MjSpec.from_file(str(FISH_XML))
    assert {g.density for g in spec.geoms if g.name != "tank_floor"} == {1000.0}
    assert np.allclose(m.opt.gravity, 0.0)


def test_length_nose_to_tail_tip(physics):
    d = physics.data
    nose = d.site_xpos[physics.model.site("nose").id]
    tail = d.site_xpos[physics.model.site("tail_tip").id]
    assert np.linalg.norm(nose - tail) == pytest.approx(0.32, abs=1e-9)
    assert np.linalg.norm(nose - tail) == pytest.approx(BODY_LENGTH, abs=1e-9)


def test_links_joints_and_limits(physics):
    m = physics.model
    assert m.nbody - 1 == N_LINKS
    assert m.nu == N_JOINTS
    hinges = [m.joint(f"j{i}") for i in range(1, 6)]
    for j in hinges:
        assert j.type[0] == mujoco.mjtJoint.mjJNT_HINGE
        assert np.allclose(j.range, [-math.radians(60), math.radians(60)], atol=1e-4)
        assert np.allclose(m.jnt_axis[j.id], [0, 0, 1])
    root = [m.joint(n).type[0] for n in ("root_x", "root_y", "root_yaw")]
    assert root == [mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_HINGE]
    assert m.opt.timestep == pytest.approx(0.004)
    assert physics.n_substeps == 5
    for cam in ("top", "angled"):
        assert m.camera(cam).id >= 0
    assert m.geom("caudal_fin").bodyid[0] == m.body("link5").id


def test_streamlined_profile_is_thickest_near_the_head(physics):
    # carangiform: the hull's width grows from the nose, peaks in the anterior third, tapers to the peduncle
    sizes = physics.model.geom_size[[physics.model.geom(f"hull{i}").id for i in range(N_LINKS)]]
    widths = sizes[:, 1]  # mesh half-extents; the y extent is the half-width of each link
    assert np.argmax(widths) <= 1
    assert np.all(np.diff(widths[1:]) < 0)


def test_generated_xml_is_up_to_date():
    result = subprocess.run([sys.executable, str(FISH_XML.with_name("generate_fish.py")), "--check"],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
