"""Quick versions of the coupled-fish physics cases (fidelity/lbm/cases/fish.py) with the full runs' pass
criteria. Each case runs once per module. Criteria the coupled model does not meet yet are strict xfails
that quote the value measured when they were written (issue 4 notes): if one starts passing it fails
as XPASS, and the marker must go."""

import csv
import math

import numpy as np
import pytest

from fidelity.lbm import runtime
from fidelity.lbm.cases import fish

runtime.init("cpu")


def _run(case, tmp_path_factory):
    out = tmp_path_factory.mktemp(case.__name__)
    rows = case(quick=True, out=out)
    assert rows and all(np.isfinite(r["measured"]) for r in rows), rows
    return rows, out


def _select(rows, text):
    chosen = [r for r in rows if text in r["quantity"]]
    assert chosen, f"no row with {text!r} in {[r['quantity'] for r in rows]}"
    return chosen


def _assert_passed(rows, *texts):
    """Every row whose quantity contains one of `texts` (each must match a row) passed."""
    chosen = [r for text in texts for r in _select(rows, text)]
    failed = [f"{r['quantity']}: {r['measured']:.4g} (ref. {r['reference']:.4g})"
              for r in chosen if not r["passed"]]
    assert not failed, failed


def _history(path):
    with path.open() as fh:
        lines = list(csv.reader(fh))
    return lines[0], np.array(lines[1:], dtype=float)


@pytest.fixture(scope="module")
def towed(tmp_path_factory):
    """The quick tow's 2-D runs (its 3-D one, 116 s from a cold cache, is the slow test below)."""
    out = tmp_path_factory.mktemp("towed")
    rows = fish.towed(quick=True, out=out, dx_3d="")
    assert rows and all(np.isfinite(r["measured"]) for r in rows), rows
    return rows, out


@pytest.fixture(scope="module")
def towed_viscous(tmp_path_factory):
    return _run(fish.towed_viscous, tmp_path_factory)


@pytest.fixture(scope="module")
def decay(tmp_path_factory):
    return _run(fish.free_decay, tmp_path_factory)


@pytest.fixture(scope="module")
def gait(tmp_path_factory):
    return _run(fish.gait, tmp_path_factory)


@pytest.fixture(scope="module")
def cstart(tmp_path_factory):
    return _run(fish.momentum, tmp_path_factory)


def test_coast_ratio_is_the_friction_line_ode():
    mass, wetted, v0, duration, n = 1.1, 0.074, 0.3, 2.0, 20000
    v, dt = v0, duration / n

    def accel(u):  # dv/dt = -1/2 rho v^2 A C_f(v L / nu) / m
        return -0.5 * fish.RHO * u * u * wetted * fish.friction_line(u * fish.BODY_LENGTH / fish.NU)[0] / mass

    for _ in range(n):  # midpoint rule
        v += dt * accel(v + 0.5 * dt * accel(v))
    assert fish.coast_ratio(v0, duration, mass, wetted, fish.NU) == pytest.approx(v / v0, rel=1e-6)


def test_towed_drag_is_positive_and_recorded(towed):
    rows, out = towed
    drags = _select(rows, "drag (N)")
    assert len(drags) == 2 and all(r["measured"] > 0 for r in drags), drags
    names, data = _history(out / "fish_towed_D2Q9_dx0.02.csv")
    assert names == ["t_s", "drag_N"] and len(data) == 250 and np.all(np.isfinite(data))


@pytest.mark.slow
def test_towed_drag_in_3d_is_positive_and_recorded(tmp_path):
    rows = fish.towed(quick=True, out=tmp_path, dx_2d="")
    (drag,) = _select(rows, "drag (N)")
    assert drag["measured"] > 0 and "D3Q19" in drag["quantity"], drag
    names, data = _history(tmp_path / "fish_towed_D3Q19_dx0.02.csv")
    assert names == ["t_s", "drag_N"] and len(data) == 250 and np.all(np.isfinite(data))


def test_towed_drag_falls_with_refinement_2d(towed):
    rows, _ = towed
    _assert_passed(rows, "drag dx=0.02 -> 0.01 (D2Q9)")


@pytest.mark.xfail(strict=True, reason="under-resolved: at writing, quick drag 0.50 N and 0.36 N (D2Q9 "
                   "dx=0.02, 0.01, per-link heights; D3Q19 dx=0.02, the slow test's, 0.53 N) vs 0.025 N on "
                   "the friction line")
def test_towed_drag_within_factor_3_of_friction_line(towed):
    rows, _ = towed
    _assert_passed(rows, "C_D(wetted)")


def test_viscous_tow_is_compared_with_the_laminar_friction_line(towed_viscous):
    rows, out = towed_viscous
    drag = _select(rows, "drag (N)")
    assert len(drag) == 1 and drag[0]["measured"] > 0 and "nu = 0.0001" in drag[0]["note"], drag
    re = 0.3 * fish.BODY_LENGTH / fish.VISCOUS_NU  # 960: below the crossing of the two lines
    (wetted,) = _select(rows, "C_D(wetted)")
    assert wetted["reference"] == pytest.approx(fish.friction_line(re)[1], rel=1e-5)
    assert (out / "fish_towed_viscous_D2Q9_dx0.02.csv").exists()


def test_free_decay_slows_without_growing_oscillation(decay):
    rows, _ = decay
    _assert_passed(rows, "speed(", "max |joint|", "max |v_lateral|")


def test_free_decay_speed_falls_at_every_control_step(decay):
    rows, out = decay
    _assert_passed(rows, "largest speed rise")
    names, data = _history(out / "fish_free_decay_D3Q19_dx0.02.csv")
    speed = data[:, names.index("speed")]
    assert data[0, 0] == 0.0 and speed[0] == pytest.approx(0.3, abs=1e-3)  # t from the release, at U
    assert np.all(np.diff(speed) < 0)


def test_gait_swims_forward_in_3d(gait):
    rows, out = gait
    _assert_passed(rows, "forward speed (BL/s) D3Q19")
    names, data = _history(out / "fish_gait_mujoco.csv")
    assert names == ["t_s", "com_x", "com_y", "heading"] and np.all(np.isfinite(data))


def test_gait_swims_forward_in_2d_at_two_resolutions(gait):
    rows, _ = gait
    _assert_passed(rows, "D2Q9")


def test_cstart_turns_and_moves_the_centre_of_mass(cstart):
    rows, out = cstart
    _assert_passed(rows, "heading change", "CoM displacement")
    names, data = _history(out / "fish_momentum_D3Q19_dx0.02.csv")
    assert names[:5] == ["t_s", "body_px", "body_py", "fluid_px", "fluid_py"]
    assert math.isclose(data[-1, 0], 1.0, abs_tol=1e-9) and np.all(np.isfinite(data))


def test_cstart_conserves_momentum_over_the_episode(cstart):
    rows, _ = cstart
    _assert_passed(rows, "over the episode")


@pytest.mark.xfail(strict=True, reason="during the C-start the imbalance peaks at 46 % of the peak body "
                   "momentum (dx = 0.02): the added-mass compensation lags one physics step, so the momentum "
                   "M_a (v_n+1 - v_n) is in transit (counted, the balance closes: next test)")
def test_cstart_momentum_balance_at_every_step(cstart):
    rows, _ = cstart
    _assert_passed(rows, "max |dp_body + dp_fluid| /")


def test_cstart_momentum_closes_with_the_added_mass_lag_counted(cstart):
    rows, out = cstart
    _assert_passed(rows, "M_a lag")
    names, _ = _history(out / "fish_momentum_D3Q19_dx0.02.csv")
    assert names[-3:] == ["lag_px", "lag_py", "mass_drift"]


def test_cstart_keeps_the_fluid_mass_in_the_closed_box(cstart):
    rows, _ = cstart
    _assert_passed(rows, "fluid mass")
