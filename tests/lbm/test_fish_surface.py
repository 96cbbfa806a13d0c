"""Markers on the fish hull: taken from the MJCF meshes, closed and evenly spaced when the joints bend."""

import math

import mujoco
import numpy as np
import pytest

from fidelity.body import N_LINKS
from fidelity.lbm.fish_surface import FishSurface, profile_from_model
from fidelity.mujoco_fluid import MujocoFishPhysics


@pytest.fixture(scope="module")
def physics():
    return MujocoFishPhysics()


def posed(physics, joints_deg=0.0, qvel=None):
    d = physics.data
    d.qpos[:] = 0.0
    d.qpos[3:8] = math.radians(joints_deg)
    d.qvel[:] = 0.0 if qvel is None else qvel
    mujoco.mj_forward(physics.model, d)
    return d


def line_spacings(surf, pose, dx):
    """Distances (in dx) between consecutive markers along each material line."""
    body = pose.positions[:surf.n_lines * surf.n_along].reshape(surf.n_lines, surf.n_along, 3)
    return np.linalg.norm(np.diff(body, axis=1), axis=-1) / dx


def test_profile_matches_the_generated_model(physics):
    prof = profile_from_model(physics.model)
    assert prof.half_width.max() == pytest.approx(0.035, rel=0.02)
    assert prof.s[0] == pytest.approx(0.0) and prof.s[-1] == pytest.approx(0.275, abs=1e-6)
    assert prof.fin[1] == pytest.approx(0.32, abs=1e-6)
    assert np.allclose(prof.link_starts, np.cumsum([0, 0.09, 0.05, 0.045, 0.04, 0.035]))


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("dx", [0.02, 0.01])
def test_rest_spacing_is_about_dx(physics, dim, dx):
    surf = FishSurface(physics.model, dx, dim=dim)
    gaps = line_spacings(surf, surf.pose(posed(physics)), dx)
    assert 0.7 <= gaps.min() and gaps.max() <= 1.0


@pytest.mark.parametrize(("dim", "dx"), [(2, 0.02), (2, 0.01), (2, 0.005), (3, 0.02), (3, 0.01)])
@pytest.mark.parametrize("angle", [60.0, -60.0])
def test_no_gap_or_pile_up_at_full_bend(physics, dim, dx, angle):
    # issue 4: at +-60 deg on every joint no gap wider than 1.5 dx on the convex side, and markers do not
    # pile up on the concave side (closer than 0.3 dx would put several markers in one kernel cell)
    surf = FishSurface(physics.model, dx, dim=dim)
    gaps = line_spacings(surf, surf.pose(posed(physics, angle)), dx)
    assert gaps.max() <= 1.5
    assert gaps.min() >= 0.3


def test_circumferential_spacing_in_3d(physics):
    dx = 0.01
    surf = FishSurface(physics.model, dx, dim=3)
    for angle in (0.0, 60.0):
        body = surf.pose(posed(physics, angle)).positions[:surf.n_lines * surf.n_along]
        body = body.reshape(surf.n_lines, surf.n_along, 3)
        around = np.linalg.norm(body - np.roll(body, 1, axis=0), axis=-1) / dx
        assert around.max() <= 1.5


def hull_area(prof, n_s=2001, n_theta=361):
    """Surface area of the elliptical-section body, |dX/ds x dX/dtheta| integrated on a fine grid (m^2)."""
    s = np.linspace(0, prof.s[-1], n_s)
    th = np.linspace(0, 2 * np.pi, n_theta)
    w, h = prof.at(s)
    S, T = np.meshgrid(s, th, indexing="ij")
    X = np.stack([-S, w[:, None] * np.sin(T), h[:, None] * np.cos(T)], axis=-1)
    cross = np.cross(np.gradient(X, s, axis=0), np.gradient(X, th, axis=1))
    return np.trapezoid(np.trapezoid(np.linalg.norm(cross, axis=-1), th, axis=1), s)


def test_area_and_outline_length(physics):
    prof = profile_from_model(physics.model)
    root, tip, span_root, span_tip = prof.fin
    fin_area = (tip - root) * (span_root + span_tip)  # one sheet: trapezoid of spans 2 * half-span
    surf3 = FishSurface(physics.model, 0.01, dim=3)
    assert surf3.pose(posed(physics)).weights.sum() == pytest.approx(hull_area(prof) + fin_area, rel=0.02)
    s = np.linspace(0, prof.s[-1], 20001)
    w = prof.at(s)[0]
    outline = 2 * np.trapezoid(np.sqrt(1 + np.gradient(w, s) ** 2), s) + (tip - root)
    surf2 = FishSurface(physics.model, 0.005, dim=2)
    pose2 = surf2.pose(posed(physics))
    assert pose2.weights.sum() == pytest.approx(outline, rel=0.01)
    # 2-D depth: the local body height, 2 h(s), largest near the thickest section, fin span at the tail
    assert pose2.depth.max() == pytest.approx(2 * prof.half_height.max(), rel=0.01)
    assert pose2.depth[-1] == pytest.approx(2 * span_tip, rel=0.1)


def test_velocities_match_rigid_motion(physics):
    # a bent fish moving rigidly (no joint velocity): markers are material points, V = dX/dt
    dx, dt = 0.01, 1e-6
    surf = FishSurface(physics.model, dx, dim=3)
    qvel = np.array([0.3, -0.2, 2.0, 0, 0, 0, 0, 0])
    d = posed(physics, 40.0, qvel)
    pose0 = surf.pose(d)
    d.qpos[:3] += dt * qvel[:3]
    mujoco.mj_forward(physics.model, d)
    pose1 = surf.pose(d)
    fd = (pose1.positions - pose0.positions) / dt
    assert np.allclose(pose0.velocities, fd, atol=1e-4)


def test_link_wrenches_conserve_force_and_torque(physics):
    surf = FishSurface(physics.model, 0.01, dim=3)
    d = posed(physics, 30.0)
    pose = surf.pose(d)
    rng = np.random.default_rng(0)
    forces = rng.normal(size=(len(surf), 3))
    wrench = surf.link_wrenches(d, pose, forces)
    com = d.xipos[1:1 + N_LINKS]
    assert wrench.shape == (N_LINKS, 6)
    assert np.allclose(wrench[:, :3].sum(axis=0), forces.sum(axis=0))
    total_torque = (wrench[:, 3:] + np.cross(com, wrench[:, :3])).sum(axis=0)
    assert np.allclose(total_torque, np.cross(pose.positions, forces).sum(axis=0))
    assert np.allclose(pose.link_weights.sum(axis=1), 1.0)
