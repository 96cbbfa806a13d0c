"""Quick versions of the immersed-boundary validation cases (tolerances scaled to their resolution; the
justification of each quick tolerance is in the case module)."""

import csv

import numpy as np
import pytest

from fidelity.lbm import runtime
from fidelity.lbm.cases import cylinder, sphere, towed

runtime.init("cpu")


def _history(path):
    with path.open() as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def test_cylinder_quick_records_history_and_matches_scaled_reference(tmp_path):
    rows = cylinder.run(quick=True, out=tmp_path)
    assert rows and all(r["passed"] for r in rows), rows
    names, data = _history(tmp_path / f"cylinder_re20_n{cylinder.QUICK_RESOLUTION}.csv")
    assert names == ["t_s", "C_D", "C_L"]
    assert len(data) > 100 and np.all(np.isfinite(data))
    assert np.all(np.diff(data[:, 0]) > 0)


@pytest.mark.slow
def test_towed_cylinder_quick_matches_fixed(tmp_path):
    rows = towed.run(quick=True, out=tmp_path)
    assert rows[0]["passed"], rows
    for name in ("fixed", "towed"):
        _, data = _history(tmp_path / f"towed_{name}_n8.csv")
        assert np.all(np.isfinite(data))


def test_sphere_quick(tmp_path):
    rows = sphere.run(quick=True, out=tmp_path)
    assert rows[0]["passed"], rows


@pytest.mark.slow
def test_sphere_refined_quick_matches_uniform(tmp_path):
    rows = sphere.run_refined(quick=True, out=tmp_path)
    assert len(rows) == 2 and all(r["passed"] for r in rows), rows
    names, data = _history(tmp_path / f"sphere_refined_re100_n{sphere.QUICK_RESOLUTION}.csv")
    assert names == ["t_U_over_D", "C_D", "C_Fy", "C_Fz"]
    assert len(data) > 100 and np.all(np.isfinite(data))
    assert np.all(np.diff(data[:, 0]) > 0)
