"""fish_added_mass: the least-squares split of the lateral force into added mass and quadratic drag."""

import numpy as np
import pytest

from fidelity.lbm.cases.fish_added_mass import fit


def test_fit_recovers_added_mass_and_drag_from_the_second_half():
    accel, t = 1.0, np.arange(25) * 0.004
    v = accel * t
    force = -2.4 * accel - 3.0 * v * np.abs(v)
    force[:5] += 1.5  # a start-up transient in the first half, ignored
    mass, drag = fit({"t": t, "v": v, "force": force}, accel)
    assert mass == pytest.approx(2.4) and drag == pytest.approx(3.0)
