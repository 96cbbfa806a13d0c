"""Markers on the fish hull: taken from the MJCF meshes, closed and evenly spaced when the joints bend."""

import math

import mujoco
import numpy as np
import pytest

from fidelity.body import N_LINKS
from fidelity.lbm.fish_surface import FishSurface, _ellipse_perimeter, profile_from_model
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
    # 2-D depth: each link's mean body height, the fin's mean span on the fin
    link = np.searchsorted(prof.link_starts[1:], s, side="right")
    means = [np.mean(2 * prof.at(s[link == k])[1]) for k in range(6)]
    assert np.allclose(surf2.link_depth, means, rtol=1e-3)
    assert pose2.depth[-1] == pytest.approx(span_root + span_tip, rel=0.05)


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
    for k in range(N_LINKS):  # each link: its share of the forces, torque about its centre of mass
        share = pose.link_weights[:, k, None] * forces
        assert np.allclose(wrench[k, :3], share.sum(axis=0), rtol=0, atol=1e-12)
        assert np.allclose(wrench[k, 3:], np.cross(pose.positions - com[k], share).sum(axis=0), rtol=0,
                           atol=1e-12)


# ---------------------------------------------------------------- the fast pose against the direct algorithm

MOVING_QVEL = np.array([0.3, -0.2, 2.0, 3.0, -3.0, 3.0, 3.0, -3.0])  # root x, y m/s, yaw and joints rad/s
BENT_DEG = np.array([30.0, -20.0, 40.0, 10.0, -50.0])


def set_state(physics, qpos, qvel):
    d = physics.data
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_forward(physics.model, d)
    return d


def bent_qpos(heading=0.7):
    return np.concatenate([[0.4, -0.3, heading], np.radians(BENT_DEG)])


def dense_of(surf, d):
    """Copies of the dense material points' positions and velocities, (n_lines, M, 3) each."""
    dense = surf._dense_lines(d)[1].reshape(surf.n_lines, -1, 6).copy()
    return dense[..., :3], dense[..., 3:]


def direct_lbs(physics, surf, d):
    """Dense points by LBS written out link by link: X = sum_k W_k (R_k p_k + t_k), V = sum_k W_k (v_k +
    omega_k x R_k p_k), p_k the rest point in link k's frame, the link's twist from mj_objectVelocity."""
    qpos, qvel = d.qpos.copy(), d.qvel.copy()
    rest = dense_of(surf, set_state(physics, np.zeros(8), np.zeros(8)))[0]  # straight fish at the origin
    set_state(physics, qpos, qvel)
    weights = surf._skinning(-rest[0, :, 0], blend=1.0)  # (M, N_LINKS), the same for every line
    X, V = np.zeros_like(rest), np.zeros_like(rest)
    twist = np.zeros(6)
    for k in range(N_LINKS):
        b = 1 + k
        mujoco.mj_objectVelocity(physics.model, d, mujoco.mjtObj.mjOBJ_BODY, b, twist, 0)
        omega, v_com = twist[:3], twist[3:]
        v_origin = v_com + np.cross(omega, d.xpos[b] - d.xipos[b])
        r = (rest + [surf.profile.link_starts[k], 0.0, 0.0]) @ d.xmat[b].reshape(3, 3).T
        X += weights[None, :, k, None] * (r + d.xpos[b])
        V += weights[None, :, k, None] * (v_origin + np.cross(omega, r))
    return X, V


@pytest.mark.parametrize("dim", [2, 3])
def test_dense_points_equal_direct_lbs(physics, dim):
    assert np.allclose(posed(physics).xpos[1], 0) and np.allclose(physics.data.xmat[1], np.eye(3).ravel())
    surf = FishSurface(physics.model, 0.01, dim=dim)
    d = set_state(physics, bent_qpos(), MOVING_QVEL)
    X, V = dense_of(surf, d)
    X_ref, V_ref = direct_lbs(physics, surf, d)
    assert np.abs(X - X_ref).max() < 1e-12  # m
    assert np.abs(V - V_ref).max() < 1e-12  # m/s


def resample(arc, u, values):
    """Columns of values (M, C) at the fractions u of the line's arc length arc (M,), by np.interp."""
    return np.stack([np.interp(u * arc[-1], arc, col) for col in values.T], axis=1)


@pytest.mark.parametrize(("dim", "dx"), [(2, 0.005), (3, 0.02), (3, 0.01)])
def test_markers_at_equal_arc_length_of_the_dense_lines(physics, dim, dx):
    # reference: each posed dense line resampled on its own, np.interp at (i + 1/2) / n of its arc length
    # of the positions, velocities, skinning weights, line width (weights) and arc length s (depth)
    surf = FishSurface(physics.model, dx, dim=dim)
    s = -dense_of(surf, posed(physics))[0][0, :, 0]  # stations: arc length from the nose (m)
    skin = surf._skinning(s, blend=1.0)
    width = _ellipse_perimeter(*surf.profile.at(s)) / surf.n_lines if dim == 3 else np.ones_like(s)
    d = set_state(physics, bent_qpos(), MOVING_QVEL)
    X, V = dense_of(surf, d)
    pose = surf.pose(d)
    u = (np.arange(surf.n_along) + 0.5) / surf.n_along
    for line in range(surf.n_lines):
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(X[line], axis=0), axis=1))])
        rows = slice(line * surf.n_along, (line + 1) * surf.n_along)
        assert np.abs(pose.positions[rows] - resample(arc, u, X[line])).max() < 1e-12  # m
        assert np.abs(pose.velocities[rows] - resample(arc, u, V[line])).max() < 1e-12  # m/s
        assert np.abs(pose.link_weights[rows] - resample(arc, u, skin)).max() < 1e-12
        weights = resample(arc, u, width[:, None])[:, 0] * arc[-1] / surf.n_along
        assert np.abs(pose.weights[rows] - weights).max() < 1e-12 * weights.max()
        depth = resample(arc, u, skin) @ surf.link_depth
        assert np.abs(pose.depth[rows] - depth).max() < 1e-12


def central_difference(physics, surf, qpos, qvel, h=1e-6):
    """d/dt by central differences (state moved along qvel by -h and +h s) of the marker positions, the
    dense points' positions, the link frames' origins and rotation matrices."""
    out = []
    for sign in (-1, 1):
        d = set_state(physics, qpos + sign * h * qvel, qvel)
        out.append((surf.pose(d).positions, dense_of(surf, d)[0], d.xpos[1:1 + N_LINKS].copy(),
                    d.xmat[1:1 + N_LINKS].reshape(-1, 3, 3).copy()))
    return [(b - a) / (2 * h) for a, b in zip(*out, strict=True)]


@pytest.mark.parametrize("dim", [2, 3])
def test_velocities_of_a_moving_bending_fish(physics, dim):
    # the coupling's no-slip velocity: the skin's material velocity at each marker, checked against finite
    # differences of material points: dense points, markers on a link's rigid part, the fin
    surf = FishSurface(physics.model, 0.01, dim=dim)
    qpos = bent_qpos()
    marker_fd, dense_fd, origin_fd, rot_fd = central_difference(physics, surf, qpos, MOVING_QVEL)
    d = set_state(physics, qpos, MOVING_QVEL)
    pose = surf.pose(d)
    assert np.abs(dense_of(surf, d)[1] - dense_fd).max() < 1e-7  # m/s
    # rigid parts: v = v_origin + omega x (x - origin), both from finite differences of the link frames
    rot = d.xmat[1:1 + N_LINKS].reshape(-1, 3, 3)
    spin = rot_fd @ rot.transpose(0, 2, 1)  # [omega]_x
    omega = np.stack([spin[:, 2, 1], spin[:, 0, 2], spin[:, 1, 0]], axis=1)
    link = pose.link_weights.argmax(axis=1)
    rigid = pose.link_weights.max(axis=1) == 1.0
    assert rigid.sum() > len(surf) / 3
    expected = origin_fd[link] + np.cross(omega[link], pose.positions - d.xpos[1 + link])
    assert np.abs(pose.velocities[rigid] - expected[rigid]).max() < 1e-6
    n_body = surf.n_lines * surf.n_along
    assert np.abs(pose.velocities[n_body:] - marker_fd[n_body:]).max() < 1e-7  # fin markers


def test_body_markers_slide_only_along_their_lines(physics):
    # equal-arc-length markers are not material points while the joints move: d(position)/dt = material
    # velocity + sliding along the posed line, so the difference is parallel to the line's local segment
    surf = FishSurface(physics.model, 0.01, dim=3)
    qpos = bent_qpos()
    marker_fd = central_difference(physics, surf, qpos, MOVING_QVEL)[0]
    d = set_state(physics, qpos, MOVING_QVEL)
    pose = surf.pose(d)
    X = dense_of(surf, d)[0]
    n_body = surf.n_lines * surf.n_along
    body = pose.positions[:n_body].reshape(surf.n_lines, surf.n_along, 3)
    slide = (marker_fd - pose.velocities)[:n_body].reshape(body.shape)
    for line in range(surf.n_lines):
        seg_len = np.linalg.norm(np.diff(X[line], axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg_len)])
        target = (np.arange(surf.n_along) + 0.5) / surf.n_along * arc[-1]
        seg = np.searchsorted(arc, target) - 1
        inside = np.abs((target - arc[seg]) / seg_len[seg] - 0.5) < 0.499  # not crossing a dense point in 2 h
        tangent = np.diff(X[line], axis=0)[seg] / seg_len[seg, None]
        along = (slide[line] * tangent).sum(axis=1)
        normal = slide[line] - along[:, None] * tangent
        assert inside.mean() > 0.9 and np.abs(normal[inside]).max() < 1e-6  # m/s: no normal component
    assert np.abs(slide).max() > 1e-3  # the sliding is real (cm/s here), not a rounding effect


def test_poses_are_new_arrays(physics):
    # pose() reuses internal buffers; what it returns must survive the next call
    surf = FishSurface(physics.model, 0.02, dim=3)
    first = surf.pose(set_state(physics, bent_qpos(), MOVING_QVEL))
    kept = {k: v.copy() for k, v in vars(first).items()}
    surf.pose(set_state(physics, bent_qpos(heading=-1.0), -MOVING_QVEL))
    assert all(np.array_equal(kept[k], v) for k, v in vars(first).items())


def test_bad_input_is_refused(physics):
    with pytest.raises(ValueError, match="oversample"):
        FishSurface(physics.model, 0.02, oversample=0)
    with pytest.raises(ValueError, match="oversample"):
        FishSurface(physics.model, 0.02, oversample=2.5)
    surf = FishSurface(physics.model, 0.02, dim=3)
    d = posed(physics)
    with pytest.raises(ValueError, match="one 3-vector per marker"):
        surf.link_wrenches(d, surf.pose(d), np.zeros((len(surf) - 1, 3)))
    d.xpos[3, 0] = np.nan  # as after a diverged step
    with pytest.raises(ValueError, match="not finite"):
        surf.pose(d)
    posed(physics)


def test_retraction_moves_the_markers_inside_the_skin(physics):
    """Retracted by r, every section's half-width and half-height and the fin's half-span shrink by r:
    the straight fish's markers reach r less far from its midline in y and z (fin and body alike)."""
    dx, r, d = 0.01, 0.006, posed(physics)
    straight = FishSurface(physics.model, spacing=dx, dim=3).pose(d).positions
    retracted = FishSurface(physics.model, spacing=dx, dim=3, retraction=r).pose(d).positions
    for axis in (1, 2):
        reach = np.abs(straight[:, axis] - d.xpos[1, axis]).max()
        assert np.abs(retracted[:, axis] - d.xpos[1, axis]).max() == pytest.approx(reach - r, abs=0.1 * dx)
    with pytest.raises(ValueError, match="retraction"):
        FishSurface(physics.model, spacing=dx, retraction=-0.001)
