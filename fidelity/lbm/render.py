"""Images of 2-D flow fields (vorticity, speed) with the fish outline, fast enough for video frames.

A field sampled at the cell centres of a regular grid is resampled bilinearly onto the pixels in numpy,
coloured through a matplotlib colormap lookup table, letterboxed to keep the physical aspect ratio
(+x right, +y up) and overlaid with the fish outline (a filled polygon) and an optional text label, both
drawn with Pillow. World frame, SI units: extent and outline in m, vorticity in 1/s, speed in m/s.

Writing a video (imageio-ffmpeg)::

    import imageio.v2 as imageio
    with imageio.get_writer("runs/vorticity.mp4", fps=25, macro_block_size=16) as writer:
        for t, omega_z, outline in frames:  # omega_z: (nx, ny) 1/s; outline: (K, 2) m
            writer.append_data(field_frame(omega_z, extent, "vorticity", outline=outline, vmax=40.0,
                                           label=f"t = {t:.2f} s, vorticity z"))

Pass a fixed `vmax` for a video so that the colour scale does not change from frame to frame.
"""

from __future__ import annotations

from functools import cache, lru_cache

import matplotlib
import numpy as np
from PIL import Image, ImageDraw, ImageFont

FIELD_KINDS = ("vorticity", "speed")
UNITS = {"vorticity": "1/s", "speed": "m/s"}  # of each field kind's values
_COLORMAPS = {"vorticity": "RdBu_r", "speed": "viridis"}  # diverging, white at 0 / sequential
_LUT_SIZE = 253  # odd: the middle entry is exactly the colormap's centre (vorticity 0)
_PAD_INDEX, _OUTLINE_INDEX = _LUT_SIZE, _LUT_SIZE + 1  # extra rows of the lookup table
PAD_RGB = (128, 128, 128)  # letterbox bands and non-finite field values
OUTLINE_RGB = (20, 20, 20)  # fish body, filled and edged
LABEL_RGB, LABEL_BOX_RGB = (0, 0, 0), (255, 255, 255)


@cache
def _lut(kind: str) -> np.ndarray:
    """(LUT_SIZE + 2, 3) uint8 colours: `kind`'s colormap, then PAD_RGB and OUTLINE_RGB."""
    rgb = matplotlib.colormaps[_COLORMAPS[kind]](np.linspace(0.0, 1.0, _LUT_SIZE))[:, :3]
    return np.vstack([np.rint(rgb * 255), PAD_RGB, OUTLINE_RGB]).astype(np.uint8)


def _axis_samples(n_cells: int, n_pixels: int, descending: bool):
    """Bilinear source indices and weights for n_pixels pixel centres spread over n_cells cell centres."""
    frac = (np.arange(n_pixels) + 0.5) / n_pixels  # pixel centre as a fraction of the extent
    if descending:
        frac = frac[::-1]
    pos = np.clip(frac * n_cells - 0.5, 0.0, n_cells - 1)  # fractional cell index (clamped at the edges)
    lo = np.floor(pos).astype(np.intp)
    hi = np.minimum(lo + 1, n_cells - 1)
    return lo, hi, (pos - lo).astype(np.float32)


@lru_cache(maxsize=32)
def _layout(nx: int, ny: int, extent: tuple[float, float, float, float], width: int, height: int):
    """Letterbox (left, top, w, h) in pixels, pixels per metre, and per-axis resampling tables."""
    x0, x1, y0, y1 = extent
    scale = min(width / (x1 - x0), height / (y1 - y0))
    w = max(1, min(width, round((x1 - x0) * scale)))
    h = max(1, min(height, round((y1 - y0) * scale)))
    box = ((width - w) // 2, (height - h) // 2, w, h)
    return box, scale, _axis_samples(nx, w, descending=False), _axis_samples(ny, h, descending=True)


def _check(field: np.ndarray, extent, kind: str, vmax, width: int, height: int) -> np.ndarray:
    field = np.asarray(field)
    if field.ndim != 2:
        raise ValueError(f"field must be a 2-D (nx, ny) array, got shape {field.shape}; "
                         "take a slice of a 3-D field (e.g. mid-depth z) first")
    if min(field.shape) < 1:
        raise ValueError(f"field must have at least one cell, got shape {field.shape}")
    if len(extent) != 4 or not np.all(np.isfinite(extent)):
        raise ValueError(f"extent must be four finite numbers (x0, x1, y0, y1) in m, got {extent}")
    x0, x1, y0, y1 = extent
    if x1 <= x0 or y1 <= y0:
        raise ValueError(f"extent (x0, x1, y0, y1) = {extent} m needs x1 > x0 and y1 > y0")
    if kind not in FIELD_KINDS:
        raise ValueError(f"unknown field kind {kind!r}; use one of {FIELD_KINDS}")
    if vmax is not None and not (np.isfinite(vmax) and vmax > 0):
        raise ValueError(f"vmax must be a positive finite colour-scale limit, got {vmax}")
    if width < 1 or height < 1:
        raise ValueError(f"image size must be positive, got {width} x {height} pixels")
    return field


def colours(values: np.ndarray, kind: str, vmax: float) -> np.ndarray:
    """RGB uint8 (..., 3) of field values through `kind`'s colormap over -vmax..vmax (vorticity) or
    0..vmax (speed), saturating beyond; non-finite values in PAD_RGB."""
    lo = -vmax if kind == "vorticity" else 0.0
    index = np.clip(np.rint((values - lo) / (vmax - lo) * (_LUT_SIZE - 1)), 0, _LUT_SIZE - 1)
    return _lut(kind)[np.where(np.isfinite(values), index, _PAD_INDEX).astype(np.intp)]


def robust_vmax(field: np.ndarray) -> float:
    """Colour-scale limit from a field: 99th percentile of |field| over finite values, else the largest
    |value|, else 1 (an all-zero or all-non-finite field); always positive."""
    field = np.asarray(field)
    mag = np.abs(field[np.isfinite(field)])
    if mag.size:
        for value in (np.percentile(mag, 99.0), mag.max()):
            if value > 0:
                return float(value)
    return 1.0


def _colour_indices(field: np.ndarray, kind: str, vmax: float, samples_x, samples_y) -> np.ndarray:
    """(h, w) LUT indices of the bilinearly resampled field, rows top (high y) to bottom."""
    (i0, i1, wx), (j0, j1, wy) = samples_x, samples_y
    lo = -vmax if kind == "vorticity" else 0.0
    f = ((field.astype(np.float32) - lo) * np.float32((_LUT_SIZE - 1) / (vmax - lo))).T  # (ny, nx)
    cols = f[:, i0] + (f[:, i1] - f[:, i0]) * wx  # (ny, w)
    img, base = cols[j1], cols[j0]  # (h, w): img = base + (cols[j1] - base) * wy, computed in place
    img -= base
    img *= wy[:, None]
    img += base
    bad = ~np.isfinite(img)
    img[bad] = 0.0
    np.clip(img, 0, _LUT_SIZE - 1, out=img)
    img += 0.5  # round to nearest on the cast
    idx = img.astype(np.uint8)
    idx[bad] = _PAD_INDEX
    return idx


@lru_cache(maxsize=8)
def font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    return ImageFont.load_default(size=size)


def draw_label(image: Image.Image, label: str) -> None:
    """Label text on a white box in the top-left corner."""
    draw = ImageDraw.Draw(image)
    face = font(max(10, image.height // 32))
    margin = 4
    left, top, right, bottom = draw.textbbox((2 * margin, 2 * margin), label, font=face)
    draw.rectangle((left - margin, top - margin, right + margin, bottom + margin), fill=LABEL_BOX_RGB)
    draw.text((2 * margin, 2 * margin), label, fill=LABEL_RGB, font=face)


def _draw_outline(idx: np.ndarray, outline: np.ndarray, extent, scale: float) -> np.ndarray:
    """The colour-index image idx (h, w) with the outline polygon (K, 2) world m drawn on it (filled,
    with a 1-pixel edge), clipped to the image."""
    outline = np.asarray(outline, dtype=float)
    if outline.ndim != 2 or outline.shape[1] != 2 or len(outline) < 3:
        raise ValueError(f"outline must be a (K, 2) polygon of world points with K >= 3, got shape "
                         f"{outline.shape}")
    if not np.all(np.isfinite(outline)):
        raise ValueError("outline contains non-finite points")
    x0, _, _, y1 = extent
    # world -> continuous pixel coordinates, then Pillow's convention (integer = pixel centre)
    px = np.column_stack([(outline[:, 0] - x0) * scale, (y1 - outline[:, 1]) * scale]) - 0.5
    image = Image.fromarray(idx)
    points = [tuple(p) for p in px.tolist()]
    ImageDraw.Draw(image).polygon(points, fill=_OUTLINE_INDEX, outline=_OUTLINE_INDEX)
    return np.asarray(image)


def field_frame(field: np.ndarray, extent: tuple[float, float, float, float], kind: str,
                outline: np.ndarray | None = None, vmax: float | None = None,
                width: int = 640, height: int = 480, label: str | None = None) -> np.ndarray:
    """RGB uint8 image (height, width, 3) of a 2-D field sampled on a regular grid.

    field: (nx, ny) values at cell centres, index [i, j] at world x = x0 + (i+0.5)*dx, y = y0 + (j+0.5)*dy,
    where extent = (x0, x1, y0, y1) in m are the outer edges of the grid. kind: "vorticity" (1/s,
    diverging colormap over -vmax..vmax, white at 0) or "speed" (m/s, sequential colormap over 0..vmax);
    values beyond the limits saturate, non-finite values are drawn in PAD_RGB. vmax: colour-scale limit,
    default `robust_vmax(field)`. outline: (K, 2) world points (m) of the fish outline, drawn as a filled
    dark polygon. The image keeps the physical aspect ratio, padded with PAD_RGB bands,
    +x right and +y up. label: optional text drawn in the top-left corner.
    """
    field = _check(field, extent, kind, vmax, width, height)
    extent = tuple(float(e) for e in extent)
    vmax = robust_vmax(field) if vmax is None else float(vmax)
    (left, top, w, h), scale, samples_x, samples_y = _layout(*field.shape, extent, width, height)
    content = _colour_indices(field, kind, vmax, samples_x, samples_y)  # (h, w) colour indices
    if outline is not None:
        content = _draw_outline(content, outline, extent, scale)
    indices = np.full((height, width), _PAD_INDEX, dtype=np.uint8)
    indices[top:top + h, left:left + w] = content
    frame = np.take(_lut(kind), indices, axis=0)  # (height, width, 3)
    if label:
        image = Image.fromarray(frame)
        draw_label(image, label)
        frame = np.array(image)
    return frame


def outline_from_sides(left: np.ndarray, right: np.ndarray, fin: np.ndarray | None = None) -> np.ndarray:
    """Closed outline polygon (K, 2) in m from the fish's two sides, each (M, 2) or (M, 3) ordered nose ->
    tail (e.g. the two 2-D material lines of `FishSurface`): down the left side, out along the caudal-fin
    midline `fin` (ordered root -> tip) and back, then up the right side to the nose."""
    parts = [np.asarray(left)[:, :2]]
    if fin is not None:
        fin = np.asarray(fin)[:, :2]
        parts += [fin, fin[::-1]]
    parts.append(np.asarray(right)[::-1, :2])
    return np.concatenate(parts, axis=0)
