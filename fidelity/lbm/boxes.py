"""Walking boxes of cells in parallel: plain boxes (the IB moments, the force copy) and hollow boxes (grid
refinement's interface shells), as small int32 parameter arrays read inside Taichi kernels (lattice units,
natural coordinates)."""

import numpy as np
import taichi as ti


# Boxes narrower than the grid (IB moments, force copy and clear) are walked cell by cell, one parallel
# task per (x, y) line and z serial inside: an ndrange over a box with run-time bounds divides at every cell
# (0.45 against 0.08 ms to write a 27^3 box), and lane mode would compute every block of the box's rows.
@ti.func
def box_lines(box: ti.template(), lo: ti.template(), hi: ti.template()):
    """Parallel tasks over the box [box[lo:lo + dim], box[hi:hi + dim]): its (x, y) lines (2-D: cells)."""
    return ti.max(box[hi] - box[lo], 0) * ti.max(box[hi + 1] - box[lo + 1], 0)


@ti.func
def box_line(box: ti.template(), lo: ti.template(), hi: ti.template(), dim: ti.template(), t):
    """x, y of task t of box_lines and the z range it covers (2-D: one pass)."""
    my = box[hi + 1] - box[lo + 1]
    z0, z1 = 0, 1
    if ti.static(dim == 3):
        z0, z1 = box[lo + 2], box[hi + 2]
    return box[lo] + t // my, box[lo + 1] + t % my, z0, z1


# Hollow boxes (grid refinement: a level's interface shell, a coarse grid's cells under a finer one), as an
# int32 parameter array of N_BPARAMS: the box [B_LO, B_HI) minus the inner box [B_ILO, B_IHI) (empty inner
# box: the whole box), in box coordinates X; the cells visited are pos = B_OFF + B_STRIDE X (a stride of 2
# walks a fine grid's nodes that coincide with coarse ones). Walked as box_lines, z serial.
B_LO, B_HI, B_ILO, B_IHI, B_OFF, B_STRIDE, N_BPARAMS = 0, 3, 6, 9, 12, 15, 16


def hollow_box(lo, hi, inner_lo=None, inner_hi=None, offset=None, stride: int = 1):
    """The parameter array of a hollow box (see B_LO): corners as sequences of dim ints (missing z: 0)."""
    out = np.zeros(N_BPARAMS, np.int32)
    for slot, v in ((B_LO, lo), (B_HI, hi), (B_ILO, inner_lo), (B_IHI, inner_hi), (B_OFF, offset)):
        if v is not None:
            v = np.asarray(v, dtype=np.int64).reshape(-1)
            out[slot: slot + v.size] = v
    out[B_STRIDE] = stride
    return out


@ti.func
def hollow_segments(box: ti.template(), dim: ti.template(), x, y):
    """z ranges [z0, z1) and [z2, z3) of line (x, y) of a hollow box that lie outside its inner box
    (2-D: the cell itself, [0, 1), or nothing)."""
    inside = box[B_ILO] <= x and x < box[B_IHI] and box[B_ILO + 1] <= y and y < box[B_IHI + 1]
    z0, z1, z2, z3 = 0, 1, 1, 1
    if ti.static(dim == 3):
        z0, z3 = box[B_LO + 2], box[B_HI + 2]
        z1, z2 = z3, z3
        if inside:
            z1 = ti.max(ti.min(box[B_ILO + 2], z3), z0)
            z2 = ti.min(ti.max(box[B_IHI + 2], z1), z3)
    elif inside:
        z1 = 0
    return z0, z1, z2, z3


@ti.func
def hollow_line(box: ti.template(), dim: ti.template(), t):
    """Task t of box_lines(box, B_LO, B_HI) of a hollow box: its line (x, y), the z segments of
    hollow_segments and the number of cells of the line outside the inner box."""
    x, y, _, _ = box_line(box, B_LO, B_HI, dim, t)
    z0, z1, z2, z3 = hollow_segments(box, dim, x, y)
    return x, y, z0, z1, z2, z1 - z0 + z3 - z2


@ti.func
def hollow_cell(box: ti.template(), dim: ti.template(), x, y, z0, z1, z2, s):
    """Cell pos = B_OFF + B_STRIDE X (list of dim) of the s-th z of line (x, y) (hollow_segments)."""
    z = ti.select(s < z1 - z0, z0 + s, z2 + s - (z1 - z0))
    X = [x, y, z]
    return [box[B_OFF + a] + box[B_STRIDE] * X[a] for a in ti.static(range(dim))]
