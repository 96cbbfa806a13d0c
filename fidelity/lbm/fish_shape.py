"""The fish as rigid pieces of a sharp body (shapes.py, sharp.py), from the hull profile of `xml/fish.xml`.

One SECTION per link: the elliptical sections w(s), h(s) of fish_surface's `Profile` between the link's
joints (each overlapping the next by `OVERLAP` cells, so that a node on a joint plane of the straight
fish is inside), a JOINT filler at each of the five joints (the joint's section revolved about its
hinge, in the wedge a bend opens on the convex side), and the caudal fin as a zero-thickness PLATE on the
last link (trapezoidal planform, root to tip, of the fin mesh). The 2-D section is the same pieces cut by
z = 0: |y| < w(s), joint discs and the fin's chord.

Force buckets ("parts"): the six links, then the fin (`FIN`, reported onto the last link); a joint filler
splits its share between its two links by its blend weight. In 2-D the force per unit depth of a part is
multiplied by `depth`: each link's mean body height and the fin's mean span, as the immersed boundary's
markers do (fish_surface.py explains why not the local height).

Frames: the world frame in cells of the grid the body lives on (`to_cells`), velocities in cells per step.
"""

import numpy as np

from fidelity.body import N_LINKS
from fidelity.lbm import shapes as sh
from fidelity.lbm.fish_surface import Profile, link_heights
from fidelity.lbm.sharp import BAND_WIDTH

FIN = N_LINKS  # the fin's part index
N_PARTS = N_LINKS + 1
OVERLAP = 0.25  # cells each link's section reaches past its joints
N_PIECES = 2 * N_LINKS  # sections, joints, the fin


class FishShape:
    """The fish's pieces for a grid of `cell` m (module doc); `dim` 2 or 3."""

    def __init__(self, profile: Profile, cell: float, dim: int = 3):
        self.dim, self.cell = dim, float(cell)
        scale = 1.0 / self.cell
        self.profile = sh.Profile.resample(profile.s, profile.half_width, profile.half_height, scale)
        starts = profile.link_starts * scale
        ends = np.append(starts[1:], profile.s[-1] * scale)
        root, tip, span_root, span_tip = profile.fin
        self.depth = np.append(link_heights(profile), span_root + span_tip)  # m, 2-D force per depth
        rows = sh.empty_rows(N_PIECES)
        self._extent = np.zeros((N_PIECES, 2, 3))  # local box of each piece (lo, hi), cells
        stations = np.linspace(0.0, profile.s[-1], 2000)
        w_s, h_s = profile.at(stations)
        for k in range(N_LINKS):  # sections
            front = OVERLAP if k > 0 else 0.0
            back = OVERLAP if k < N_LINKS - 1 else 0.0
            x_lo, x_hi = starts[k] - ends[k] - back, front
            along = (stations * scale >= starts[k] - front) & (stations * scale <= ends[k] + back)
            w, h = w_s[along].max() * scale, h_s[along].max() * scale
            rows[k, [sh.P_KIND, sh.P_PART, sh.P_PART2]] = sh.SECTION, k, -1
            rows[k, sh.P_A: sh.P_A + 4] = starts[k], x_lo, x_hi, self.profile.length
            self._extent[k] = [[x_lo, -w, -h], [x_hi, w, h]]
        for j in range(1, N_LINKS):  # joint fillers at the origin of link j
            k = N_LINKS - 1 + j
            w, h = (v * scale for v in profile.at(profile.link_starts[j]))
            rows[k, [sh.P_KIND, sh.P_PART, sh.P_PART2]] = sh.JOINT, j, j - 1
            rows[k, sh.P_A: sh.P_A + 2] = w, h
            self._extent[k] = [[-w, -w, -h], [w, w, h]]
        k = N_PIECES - 1  # the fin, in the last link's frame
        rows[k, [sh.P_KIND, sh.P_PART, sh.P_PART2]] = sh.PLATE, FIN, -1
        rows[k, sh.P_A: sh.P_A + 5] = (starts[-1], root * scale, tip * scale, span_root * scale,
                                       span_tip * scale)
        span = max(span_root, span_tip) * scale
        self._extent[k] = [[starts[-1] - tip * scale, 0.0, -span], [starts[-1] - root * scale, 0.0, span]]
        self._rows = rows
        self._frame = np.r_[np.arange(N_LINKS), np.arange(1, N_LINKS), N_LINKS - 1]  # link of each piece

    def capacity(self) -> int:
        """Cells the sharp boundary may need to list (band, solid or refilled), with room to spare."""
        w, h, ds = self.profile.half_width, self.profile.half_height, self.profile.length / sh.TABLE
        fin = self._rows[-1, sh.P_A: sh.P_A + 5]
        fin_area = (fin[2] - fin[1]) * (fin[3] + fin[4])  # one side, cells^2 (2-D: the chord)
        if self.dim == 3:
            solid = float(np.sum(np.pi * w * h) * ds)
            band = float(np.sum(np.pi * (w + h)) * ds) + 2 * fin_area
        else:
            solid, band = float(np.sum(2 * w) * ds), 2 * self.profile.length + 2 * (fin[2] - fin[1])
        return int(2 * (solid + (BAND_WIDTH + 1) * band)) + 4096

    def rows(self, origin: np.ndarray, yaw: np.ndarray, velocity: np.ndarray, yaw_rate: np.ndarray,
             t: float = 0.0) -> np.ndarray:
        """The pieces (N_PIECES, NPP) for link frames at origin (N_LINKS, dim) cells, yaw (N_LINKS,) rad,
        origin velocity (N_LINKS, dim) cells/step and yaw rate (N_LINKS,) rad/step, moved rigidly by t
        steps along those velocities."""
        frame = self._frame
        o = np.zeros((N_LINKS, 3))
        o[:, : self.dim] = origin[:, : self.dim] + t * velocity[:, : self.dim]
        v = np.zeros((N_LINKS, 3))
        v[:, : self.dim] = velocity[:, : self.dim]
        theta = yaw + t * yaw_rate
        cos, sin = np.cos(theta), np.sin(theta)
        rows = self._rows.copy()
        rows[:, sh.P_O: sh.P_O + 3], rows[:, sh.P_V: sh.P_V + 3] = o[frame], v[frame]
        rows[:, sh.P_COS], rows[:, sh.P_SIN], rows[:, sh.P_W] = cos[frame], sin[frame], yaw_rate[frame]
        joints = slice(N_LINKS, 2 * N_LINKS - 1)
        front = np.arange(0, N_LINKS - 1)
        rows[joints, sh.P_A + 2], rows[joints, sh.P_A + 3] = cos[front], sin[front]
        rows[joints, sh.P_A + 4] = yaw_rate[front]
        sh.set_boxes(rows, self._extent[:, 0], self._extent[:, 1])
        return rows
