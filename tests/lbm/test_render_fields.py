"""Field images (fidelity.lbm.render): colours, orientation, outline, letterbox, errors."""

import matplotlib
import numpy as np
import pytest

from fidelity.lbm.render import OUTLINE_RGB, PAD_RGB, field_frame, outline_from_sides, robust_vmax

EXTENT = (0.0, 0.64, 0.0, 0.48)  # 4:3 like the default 640 x 480 frame: 1000 px per m, no bands
NX, NY = 128, 96


def _grid(extent=EXTENT, nx=NX, ny=NY):
    """Cell-centre coordinates (nx, ny) in m and the spacings."""
    x0, x1, y0, y1 = extent
    dx, dy = (x1 - x0) / nx, (y1 - y0) / ny
    X, Y = np.meshgrid(x0 + (np.arange(nx) + 0.5) * dx, y0 + (np.arange(ny) + 0.5) * dy, indexing="ij")
    return X, Y, dx, dy


def _pixel(x, y, extent=EXTENT, width=640, height=480):
    """(row, col) of the pixel containing world point (x, y) m in a frame without bands."""
    x0, x1, y0, y1 = extent
    return int((y1 - y) / (y1 - y0) * height), int((x - x0) / (x1 - x0) * width)


def _lamb_oseen_vorticity(X, Y, dx, dy, centre, circulation, core=0.03):
    """Vorticity (1/s) of a Lamb-Oseen vortex by finite differences of its velocity field (m/s)."""
    rx, ry = X - centre[0], Y - centre[1]
    r2 = rx**2 + ry**2
    u_theta_over_r = circulation / (2 * np.pi * r2) * (1 - np.exp(-r2 / core**2))
    u, v = -ry * u_theta_over_r, rx * u_theta_over_r
    return np.gradient(v, dx, axis=0) - np.gradient(u, dy, axis=1)


def test_shape_dtype_and_size():
    field = np.zeros((NX, NY))
    for kind in ("vorticity", "speed"):
        frame = field_frame(field, EXTENT, kind)
        assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    assert field_frame(field, EXTENT, "speed", width=320, height=200).shape == (200, 320, 3)


def test_vortex_colours_and_orientation():
    """A counter-clockwise vortex upper left is red, a clockwise one lower right blue, still fluid white;
    places in the image follow +x right, +y up."""
    X, Y, dx, dy = _grid()
    up_left, down_right = (0.16, 0.36), (0.48, 0.12)
    omega = (_lamb_oseen_vorticity(X, Y, dx, dy, up_left, 0.05)
             + _lamb_oseen_vorticity(X, Y, dx, dy, down_right, -0.05))
    i, j = int(up_left[0] / dx), int(up_left[1] / dy)
    assert omega[i, j] > 0  # the finite-difference vorticity has the circulation's sign
    assert omega.max() > 15 and omega.min() < -15  # core peak circulation / (pi core^2) = 17.7 1/s
    frame = field_frame(omega, EXTENT, "vorticity", vmax=10.0).astype(int)
    red, blue = frame[_pixel(*up_left)], frame[_pixel(*down_right)]
    assert red[0] > red[2] + 50 and blue[2] > blue[0] + 50, (red, blue)
    rdbu = matplotlib.colormaps["RdBu_r"]  # the saturated cores take the colormap's two ends
    assert np.array_equal(red, np.rint(np.array(rdbu(1.0)[:3]) * 255))
    assert np.array_equal(blue, np.rint(np.array(rdbu(0.0)[:3]) * 255))
    still = frame[_pixel(0.5, 0.4)]  # ~0.3 m from both cores: |omega| < 1e-4 1/s
    assert still.min() > 230 and np.ptp(still) < 10, still
    # swapping the sign swaps the colours exactly (symmetric scale)
    flipped = field_frame(-omega, EXTENT, "vorticity", vmax=10.0).astype(int)
    assert np.array_equal(flipped[_pixel(*up_left)], blue)


def test_speed_scale_ends():
    viridis = matplotlib.colormaps["viridis"]
    for value, end in ((0.0, 0.0), (5.0, 1.0)):  # 5 m/s saturates a 2 m/s scale
        frame = field_frame(np.full((NX, NY), value), EXTENT, "speed", vmax=2.0)
        expected = np.rint(np.array(viridis(end)[:3]) * 255)
        assert np.array_equal(frame[240, 320], expected)


@pytest.mark.parametrize("axis", [0, 1])
def test_step_field_blends_between_the_two_cell_centres(axis):
    """A step from 0 to vmax between cells 63|64 in x (47|48 in y) at 5 mm cells and 1000 px/m: pixels up to
    the last low cell centre (x = 0.3175 m; y = 0.2375 m) take the low-end colour, pixels from the first high
    cell centre (x = 0.3225 m; y = 0.2425 m) the high-end colour, the 4 pixels between a blend."""
    field = np.zeros((NX, NY))
    if axis == 0:
        field[NX // 2:] = 2.0
    else:
        field[:, NY // 2:] = 2.0
    frame = field_frame(field, EXTENT, "speed", vmax=2.0)
    line = frame[240] if axis == 0 else frame[::-1, 320]  # along +x, or along +y (image rows run down)
    viridis = matplotlib.colormaps["viridis"]
    low, high = (np.rint(np.array(viridis(end)[:3]) * 255) for end in (0.0, 1.0))
    first_high = 322 if axis == 0 else 242  # pixel index along the axis whose centre is the high cell centre
    assert np.all(line[:first_high - 4] == low) and np.all(line[first_high:] == high)
    blend = line[first_high - 4:first_high]
    assert not np.any(np.all(blend == low, axis=-1) | np.all(blend == high, axis=-1))


def test_outline_fills_the_polygon():
    """A 0.2 m x 0.1 m rectangle at 1000 px/m covers 200 x 100 pixels (give or take its 1-pixel edge)."""
    x0, x1, y0, y1 = 0.2, 0.4, 0.1, 0.2
    rect = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    frame = field_frame(np.zeros((NX, NY)), EXTENT, "vorticity", outline=rect)
    drawn = np.all(frame == OUTLINE_RGB, axis=-1)
    assert drawn[_pixel(0.3, 0.15)]
    assert not drawn[_pixel(0.55, 0.4)]
    rows, cols = np.nonzero(drawn)
    assert rows.min() == pytest.approx(_pixel(0, y1)[0], abs=1) and rows.max() == pytest.approx(
        _pixel(0, y0)[0], abs=1)
    assert cols.min() == pytest.approx(_pixel(x0, 0)[1], abs=1) and cols.max() == pytest.approx(
        _pixel(x1, 0)[1], abs=1)
    perimeter_px = 600
    assert abs(drawn.sum() - 200 * 100) <= perimeter_px


def test_outline_from_sides_is_a_closed_loop():
    s = np.linspace(0.0, 0.2, 11)
    left = np.column_stack([-s, 0.02 * np.sin(np.pi * s / 0.2) + 0.001, np.zeros_like(s)])
    right = left * [1, -1, 1]
    fin = np.array([[-0.2, 0.0], [-0.24, 0.0]])
    outline = outline_from_sides(left, right, fin)
    assert outline.shape == (11 + 2 * 2 + 11, 2)
    assert np.array_equal(outline[0], left[0, :2]) and np.array_equal(outline[-1], right[0, :2])
    assert np.array_equal(outline[11:15], [[-0.2, 0.0], [-0.24, 0.0], [-0.24, 0.0], [-0.2, 0.0]])
    frame = field_frame(np.zeros((NX, NY)), (-0.32, 0.32, -0.24, 0.24), "speed", outline=outline)
    assert np.all(frame[_pixel(-0.1, 0.0, (-0.32, 0.32, -0.24, 0.24))] == OUTLINE_RGB)


@pytest.mark.parametrize("extent, bands", [((0.0, 1.0, 0.0, 0.5), "rows"), ((0.0, 0.5, 0.0, 1.0), "cols")])
def test_aspect_ratio_is_kept_with_bands(extent, bands):
    frame = field_frame(np.zeros((16, 16)), extent, "vorticity")  # 0 -> white-ish inside the box
    pad = np.all(frame == PAD_RGB, axis=-1)
    if bands == "rows":  # 2:1 in 640 x 480: a 640 x 320 box, 80-row bands above and below
        assert pad[:80].all() and pad[-80:].all() and not pad[80:400].any()
    else:  # 1:2: a 240 x 480 box, 200-column bands left and right
        assert pad[:, :200].all() and pad[:, -200:].all() and not pad[:, 200:440].any()


def test_label_changes_only_the_corner():
    field = np.zeros((NX, NY))
    plain = field_frame(field, EXTENT, "speed")
    labelled = field_frame(field, EXTENT, "speed", label="t = 0.32 s, vorticity z, max 40 1/s")
    changed = np.any(plain != labelled, axis=-1)
    rows, cols = np.nonzero(changed)
    assert changed.sum() > 100 and rows.max() < 480 // 4 and cols.max() < 640 // 2


def test_robust_vmax_and_non_finite_cells():
    field = np.ones((NX, NY))
    field[0, 0] = 1e6  # one outlier does not set the scale
    assert robust_vmax(field) == 1.0
    assert robust_vmax(np.zeros((4, 4))) > 0
    field[0, 0] = np.nan
    with np.errstate(all="raise"):
        frame = field_frame(field, EXTENT, "speed")
    assert np.all(frame[-1, 0] == PAD_RGB)  # the NaN cell (lower-left corner) is drawn as padding
    assert not np.all(frame[240, 320] == PAD_RGB)


@pytest.mark.parametrize("kwargs, match", [
    (dict(field=np.zeros(8)), "2-D"),
    (dict(field=np.zeros((4, 4, 4))), "2-D"),
    (dict(extent=(1.0, 1.0, 0.0, 1.0)), "x1 > x0"),
    (dict(extent=(0.0, 1.0, 0.5, 0.0)), "y1 > y0"),
    (dict(kind="pressure"), "unknown field kind"),
    (dict(vmax=0.0), "vmax"),
    (dict(vmax=-1.0), "vmax"),
    (dict(outline=np.zeros((5, 3))), "outline"),
    (dict(outline=np.zeros((2, 2))), "K >= 3"),
    (dict(outline=np.full((4, 2), np.nan)), "non-finite"),
])
def test_bad_input_raises(kwargs, match):
    args = dict(field=np.zeros((8, 8)), extent=(0.0, 1.0, 0.0, 1.0), kind="vorticity") | kwargs
    with pytest.raises(ValueError, match=match):
        field_frame(**args)
