"""The shaded fish over its flow: a MuJoCo camera's frame with the LBM field drawn behind the fish.

Paper Fig. 6's picture. Each pixel of the camera (dm_control, `FishBody.render`) is traced to the plane the
fish swims in (z = 0, the window's mid-plane) through the camera matrix; the field (vorticity z in 1/s or
speed in m/s, `LBMFishPhysics.field`) is sampled there (bilinear, on the finest cells) and coloured with
render.py's colormaps; the pixels the segmentation render marks as the fish's hull or fin keep the shaded
fish, and those the overlay's trail and arrow change keep them. A colour bar (the unit and the limits), a
scale bar of one body length and the label are drawn on top. World frame, SI units.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from PIL import Image, ImageDraw

from fidelity.body import BODY_LENGTH
from fidelity.lbm import render as fr

BAR_RGB = (255, 255, 255)


def plane_points(camera, z: float = 0.0) -> np.ndarray:
    """World (x, y) (height, width, 2) m where each pixel centre's ray meets the plane z, from a
    dm_control Camera's matrix (pixel column, row from the top-left)."""
    m = camera.matrix  # (3, 4): world (x, y, z, 1) -> homogeneous pixel (col, row, 1)
    homography = np.column_stack([m[:, 0], m[:, 1], m[:, 2] * z + m[:, 3]])
    rows, cols = np.mgrid[0: camera.height, 0: camera.width]
    pixels = np.stack([cols, rows, np.ones_like(cols)], axis=-1).astype(float)
    world = pixels @ np.linalg.inv(homography).T
    return world[..., :2] / world[..., 2:]


def sample(field: np.ndarray, extent, points: np.ndarray) -> np.ndarray:
    """The field (nx, ny) on the cell centres of `extent` (x0, x1, y0, y1) m, bilinear at world `points`
    (..., 2) m; NaN outside the cells' centres."""
    nx, ny = field.shape
    x0, x1, y0, y1 = extent
    fx = (points[..., 0] - x0) / (x1 - x0) * nx - 0.5
    fy = (points[..., 1] - y0) / (y1 - y0) * ny - 0.5
    inside = (fx >= 0) & (fx <= nx - 1) & (fy >= 0) & (fy <= ny - 1)
    i = np.clip(np.floor(fx).astype(int), 0, nx - 2)
    j = np.clip(np.floor(fy).astype(int), 0, ny - 2)
    wx, wy = np.clip(fx - i, 0, 1), np.clip(fy - j, 0, 1)
    value = ((1 - wx) * (1 - wy) * field[i, j] + wx * (1 - wy) * field[i + 1, j]
             + (1 - wx) * wy * field[i, j + 1] + wx * wy * field[i + 1, j + 1])
    return np.where(inside, value, np.nan)


def composite_frame(physics, kind: str, width: int = 640, height: int = 480, camera: str = "top",
                    vmax: float | None = None, label: str | None = None, overlay=None) -> np.ndarray:
    """RGB uint8 (height, width, 3): the LBM fish `physics` seen by the MuJoCo `camera`, its `kind` field
    ("vorticity" or "speed") behind it in world registration (module doc), `vmax` the colour limit
    (default: render.py's DEFAULT_VMAX of the physics), `overlay` (trail, arrow) drawn in the scene."""
    if kind not in fr.FIELD_KINDS:
        raise ValueError(f"unknown field {kind!r}; choose one of {fr.FIELD_KINDS}")
    markers = None if overlay is None else replace(overlay, label="")  # the label is drawn below
    shaded = physics.render(width, height, camera=camera, overlay=markers)
    keep = physics.fish_pixels(width, height, camera)
    if markers is not None:  # and the trail and arrow: where they change the frame
        keep |= np.any(shaded != physics.render(width, height, camera=camera), axis=-1)
    field = physics.field(kind)
    vmax = float(vmax if vmax is not None else fr.robust_vmax(field))
    points = plane_points(physics.camera(width, height, camera))
    frame = fr.colours(sample(field, physics.window.extent(), points), kind, vmax)
    frame[keep] = shaded[keep]
    image = Image.fromarray(frame)
    _colour_bar(image, kind, vmax)
    _scale_bar(image, points)
    if label:
        fr.draw_label(image, label)
    return np.array(image)


def _colour_bar(image: Image.Image, kind: str, vmax: float) -> None:
    """A vertical colour bar at the right edge: the colormap from -vmax (or 0) to vmax, with both limits
    and the unit."""
    w, h = image.size
    bar_w, bar_h = max(6, w // 50), h // 2
    left, top = w - bar_w - max(40, w // 12), (h - bar_h) // 2
    lo = -vmax if kind == "vorticity" else 0.0
    values = np.linspace(vmax, lo, bar_h)[:, None].repeat(bar_w, axis=1)
    image.paste(Image.fromarray(fr.colours(values, kind, vmax)), (left, top))
    draw, font = ImageDraw.Draw(image), fr.font(max(10, h // 40))
    draw.rectangle((left - 1, top - 1, left + bar_w, top + bar_h), outline=BAR_RGB)
    draw.text((left + bar_w + 3, top - 6), f"{vmax:g}", fill=BAR_RGB, font=font)
    draw.text((left + bar_w + 3, top + bar_h - 6), f"{lo:g}", fill=BAR_RGB, font=font)
    draw.text((left - 4, top + bar_h + 6), fr.UNITS[kind], fill=BAR_RGB, font=font)


def _scale_bar(image: Image.Image, points: np.ndarray) -> None:
    """One body length, bottom left, its pixel length from the plane's scale at the image centre."""
    w, h = image.size
    centre = points[h // 2, w // 2 - 1: w // 2 + 1]
    metres_per_pixel = float(np.linalg.norm(centre[1] - centre[0]))
    length = int(round(BODY_LENGTH / metres_per_pixel))
    x0, y0 = max(10, w // 30), h - max(16, h // 15)
    draw = ImageDraw.Draw(image)
    draw.rectangle((x0, y0, x0 + length, y0 + max(3, h // 120)), fill=BAR_RGB)
    draw.text((x0, y0 - max(14, h // 30)), "1 BL (0.32 m)", fill=BAR_RGB, font=fr.font(max(10, h // 40)))
