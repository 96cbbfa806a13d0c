"""The paper's evaluation protocol (Sec. III-B/C): target directions and per-trial initial conditions.

A trial starts at rest, straight, with the head along world +x plus a uniform random deviation within
±`HEADING_JITTER_DEG`; the target (escape) direction is the given angle measured counter-clockwise from
world +x (to the left for positive angles), and the episode lasts the env's 1 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

HEADING_JITTER_DEG = 2.0
PAPER_DIRECTIONS = "15:165:15"


class ProtocolError(ValueError):
    """Malformed protocol input; the message says what is expected."""


def parse_directions(text: str) -> list[float]:
    """`A:B:STEP` (inclusive range, deg) or a comma list `30,90,150` -> directions in deg, in (−180, 180]."""
    text = text.strip()
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3:
                raise ValueError
            start, stop, step = parts
            if step <= 0 or stop < start:
                raise ProtocolError(f"--directions {text!r}: need A:B:STEP with STEP > 0 and B >= A")
            values = list(np.arange(start, stop + step * 1e-6, step))
        else:
            values = [float(p) for p in text.split(",")]
    except ValueError as exc:
        raise ProtocolError(
            f"--directions {text!r} is not a range A:B:STEP (e.g. 15:165:15) or a comma list (e.g. 30,90,150)"
        ) from exc
    out: list[float] = []
    for v in values:
        if not math.isfinite(v) or abs(v) > 180.0:
            raise ProtocolError(f"--directions {text!r}: {v:g} deg is outside [-180, 180]")
        w = 180.0 if v == -180.0 else float(round(v, 9))  # -180 and 180 are the same direction
        if w not in out:
            out.append(w)
    if not out:
        raise ProtocolError(f"--directions {text!r} gives no direction")
    return out


@dataclass(frozen=True)
class TrialSpec:
    """Initial conditions of one trial (rad, world frame) and the seed passed to `env.reset`."""

    direction_deg: float
    trial: int
    seed: int
    heading: float
    escape_direction: float


def trial_specs(direction_deg: float, trials: int, seed: int) -> list[TrialSpec]:
    """`trials` trials towards `direction_deg`; trial i uses the same heading deviation for every direction
    and controller (common random numbers), drawn from `numpy.random.default_rng([seed, i])`."""
    specs = []
    for i in range(trials):
        rng = np.random.default_rng([seed, i])
        heading = math.radians(rng.uniform(-HEADING_JITTER_DEG, HEADING_JITTER_DEG))
        specs.append(TrialSpec(direction_deg, i, seed * 1000 + i, heading, math.radians(direction_deg)))
    return specs
