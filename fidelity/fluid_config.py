"""MuJoCo fluid parameters in a file: the YAML `python -m transfer.calibrate` writes, the low fidelity loads.

    format: fishstart-fluid/1
    fluid: {model: ellipsoid, density: 1000.0, viscosity: 0.001}   # kg/m^3, Pa*s
    groups:                                  # link groups, each with its own parameters
      head: {fluidcoef: [blunt, slender, angular, kutta, magnus], added_inertia: 0.0}
      body: {...}
      tail: {...}
    randomize: {fluid: 0.3, ...}             # optional: ranges of the domain randomization (RandomizeConfig)
    provenance: {...}                        # optional, free-form: how the values were obtained

Link groups (`GROUPS`, geom names of xml/fish.xml): head = link 0, body = links 1-4, tail = link 5 and the
caudal fin. `fluidcoef` are the five coefficients of MuJoCo's ellipsoid model for every geom of the group
(MuJoCo's defaults 0.5, 0.25, 1.5, 1.0, 1.0). `added_inertia` c is a factor on the slender-body lateral
added mass rho*pi*h^2 per unit length (h the local half-height of the section, the fin's half-span on the
fin), integrated over each link of the group (`lateral_added_mass`): the link's mass and rotational inertia
are both multiplied by 1 + c * M_lat / m, which keeps its centre of mass and the shape of its equivalent
inertia box (MuJoCo's inertia fluid model stays as it was). MuJoCo applies no added-mass acceleration, so
without it the fish lacks the fluid's inertial reaction; a body mass is isotropic, so this extra inertia
also resists surge, where a slender body has almost none: the calibration weighs that against the gain.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import mujoco
import numpy as np
import yaml

from fidelity.body import N_LINKS
from fidelity.lbm.fish_surface import profile_from_model  # geometry from the hull meshes (no Taichi)

FORMAT = "fishstart-fluid/1"
FLUID_MODELS = ("inertia", "ellipsoid")
GROUPS = {"head": ("hull0",), "body": ("hull1", "hull2", "hull3", "hull4"), "tail": ("hull5", "caudal_fin")}
COEF_NAMES = ("blunt_drag", "slender_drag", "angular_drag", "kutta_lift", "magnus_lift")
DEFAULT_FLUIDCOEF = (0.5, 0.25, 1.5, 1.0, 1.0)  # MuJoCo's defaults, in the order of COEF_NAMES


class FluidConfigError(ValueError):
    """A fluid config that cannot be used; the message names the file, the problem and the fix."""


@dataclass(frozen=True)
class RandomizeConfig:
    """Ranges of the per-episode domain randomization of the MuJoCo fidelity (all uniform draws).

    fluid:         relative half-range r of the fluid forces: with the ellipsoid model each coefficient of
                   each group is multiplied by U(1 - r, 1 + r); with the inertia model (no coefficients) the
                   fluid density and viscosity are, by one common factor.
    added_inertia: half-range a of the added-inertia factor c of each group: U(max(0, c - a), c + a).
    kp, kd:        relative half-ranges of the servo gains (N*m/rad, N*m*s/rad): U(1 - r, 1 + r) times each;
                   the servo's speed limit (force limit kd * omega_max) follows kd.
    latency_probability: probability that an episode applies each action one control step late (the first
                   step holds the reset's straight targets).
    """

    fluid: float = 0.3
    added_inertia: float = 0.5
    kp: float = 0.2
    kd: float = 0.2
    latency_probability: float = 0.2

    def __post_init__(self) -> None:
        for name in ("fluid", "kp", "kd"):
            value = getattr(self, name)
            if not 0.0 <= value < 1.0:
                raise ValueError(f"randomize {name}={value!r}: a relative half-range must lie in [0, 1)")
        if not 0.0 <= self.added_inertia < math.inf:
            raise ValueError(f"randomize added_inertia={self.added_inertia!r} must be a finite number >= 0")
        if not 0.0 <= self.latency_probability <= 1.0:
            raise ValueError(f"randomize latency_probability={self.latency_probability!r} must lie in [0, 1]")


@dataclass(frozen=True)
class GroupParams:
    """Fluid parameters of one link group (see the module docstring)."""

    fluidcoef: tuple[float, ...] = DEFAULT_FLUIDCOEF
    added_inertia: float = 0.0

    def __post_init__(self) -> None:
        coefs = tuple(self.fluidcoef)
        if len(coefs) != len(COEF_NAMES) or not all(math.isfinite(c) and c >= 0 for c in coefs):
            raise ValueError(f"fluidcoef needs {len(COEF_NAMES)} finite values >= 0 "
                             f"({', '.join(COEF_NAMES)}), got {self.fluidcoef}")
        if not (math.isfinite(self.added_inertia) and self.added_inertia >= 0):
            raise ValueError(f"added_inertia must be a finite number >= 0, got {self.added_inertia}")
        object.__setattr__(self, "fluidcoef", tuple(float(c) for c in coefs))


def default_groups(fluidcoef: tuple[float, ...] = DEFAULT_FLUIDCOEF) -> dict[str, GroupParams]:
    return {name: GroupParams(tuple(fluidcoef)) for name in GROUPS}


@dataclass(frozen=True)
class FluidConfig:
    """The MuJoCo fluid model, water (kg/m^3, Pa*s), per-group parameters and randomization ranges."""

    model: str = "inertia"
    density: float = 1000.0
    viscosity: float = 1e-3
    groups: dict[str, GroupParams] = field(default_factory=default_groups)
    randomize: RandomizeConfig = RandomizeConfig()

    def __post_init__(self) -> None:
        if self.model not in FLUID_MODELS:
            raise ValueError(f"unknown fluid_model {self.model!r}; choose one of {FLUID_MODELS}")
        if not (self.density >= 0 and self.viscosity >= 0):
            raise ValueError("fluid density and viscosity must be non-negative")
        if set(self.groups) != set(GROUPS):
            raise ValueError(f"fluid groups {sorted(self.groups)} do not match this fish's link groups "
                             f"{sorted(GROUPS)}")

    def coef_array(self) -> np.ndarray:
        """(n_groups, 5) fluid coefficients in the order of GROUPS."""
        return np.array([self.groups[g].fluidcoef for g in GROUPS])

    def added_inertia_array(self) -> np.ndarray:
        """(n_groups,) added-inertia factors in the order of GROUPS."""
        return np.array([self.groups[g].added_inertia for g in GROUPS])


def with_params(config: FluidConfig, coefs: np.ndarray, added_inertia: np.ndarray) -> FluidConfig:
    """`config` with the (n_groups, 5) coefficients and (n_groups,) added-inertia factors replaced."""
    groups = {g: GroupParams(tuple(float(c) for c in coefs[i]), float(added_inertia[i]))
              for i, g in enumerate(GROUPS)}
    return FluidConfig(config.model, config.density, config.viscosity, groups, config.randomize)


def to_yaml(config: FluidConfig, provenance: dict | None = None, header: str = "") -> str:
    """The YAML text of `config` (loadable by `load`), with a comment `header` and `provenance`."""
    doc = {
        "format": FORMAT,
        "fluid": {"model": config.model, "density": config.density, "viscosity": config.viscosity},
        "groups": {g: {"fluidcoef": list(p.fluidcoef), "added_inertia": p.added_inertia}
                   for g, p in config.groups.items()},
        "randomize": asdict(config.randomize),
    }
    if provenance is not None:
        doc["provenance"] = provenance
    comment = "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines())
    return comment + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=110)


def load(path: str | Path) -> FluidConfig:
    """Read and check a fluid config file; every problem raises FluidConfigError naming the file."""
    path = Path(path)
    fix = "give the fluid.yaml written by python -m transfer.calibrate (format in docs/calibration.md)"
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise FluidConfigError(f"fluid config {path}: cannot read it ({exc.strerror}); {fix}") from exc
    except yaml.YAMLError as exc:
        raise FluidConfigError(f"fluid config {path} is not valid YAML ({exc}); {fix}") from exc
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        found = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise FluidConfigError(f"fluid config {path}: expected 'format: {FORMAT}', found {found!r}; {fix}")
    try:
        return _parse(doc)
    except (TypeError, ValueError) as exc:
        raise FluidConfigError(f"fluid config {path}: {exc}; fix the file or {fix}") from exc


def _parse(doc: dict) -> FluidConfig:
    _check_keys("the file", doc, {"format", "fluid", "groups", "randomize", "provenance"})
    fluid = _mapping("fluid", doc.get("fluid", {}))
    _check_keys("fluid", fluid, {"model", "density", "viscosity"})
    groups = _mapping("groups", doc.get("groups"))
    missing, unknown = sorted(set(GROUPS) - set(groups)), sorted(set(groups) - set(GROUPS))
    if missing or unknown:
        raise ValueError(f"groups must be exactly {list(GROUPS)} (this fish's link groups); missing "
                         f"{missing}, unknown {unknown}")
    parsed = {}
    for name in GROUPS:
        entry = _mapping(f"groups.{name}", groups[name])
        _check_keys(f"groups.{name}", entry, {"fluidcoef", "added_inertia"})
        coefs = entry.get("fluidcoef", DEFAULT_FLUIDCOEF)
        if not isinstance(coefs, list | tuple):
            raise ValueError(f"groups.{name}.fluidcoef must be a list of {len(COEF_NAMES)} numbers")
        parsed[name] = GroupParams(tuple(_number(f"groups.{name}.fluidcoef", c) for c in coefs),
                                   _number(f"groups.{name}.added_inertia", entry.get("added_inertia", 0.0)))
    ranges = _mapping("randomize", doc.get("randomize", {}))
    _check_keys("randomize", ranges, {f.name for f in fields(RandomizeConfig)})
    randomize = RandomizeConfig(**{k: _number(f"randomize.{k}", v) for k, v in ranges.items()})
    return FluidConfig(model=fluid.get("model", "ellipsoid"),
                       density=_number("fluid.density", fluid.get("density", 1000.0)),
                       viscosity=_number("fluid.viscosity", fluid.get("viscosity", 1e-3)),
                       groups=parsed, randomize=randomize)


def _mapping(name: str, value) -> dict:
    if not isinstance(value, dict):
        raise ValueError(f"{name} must be a mapping, got {value!r}")
    return value


def _check_keys(where: str, mapping: dict, known: set[str]) -> None:
    unknown = sorted(set(mapping) - known)
    if unknown:
        raise ValueError(f"unknown key(s) {unknown} in {where}; known: {sorted(known)}")


def _number(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{name} must be a number, got {value!r}")
    return float(value)


def lateral_added_mass(model: mujoco.MjModel, density: float, n: int = 4000) -> np.ndarray:
    """(N_LINKS,) kg: slender-body lateral added mass, rho*pi*h(s)^2 integrated over each link (strip
    theory; h the half-height of the hull section at arc length s, the fin's half-span over the fin)."""
    profile = profile_from_model(model)
    root, tip, span_root, span_tip = profile.fin
    s = (np.arange(n) + 0.5) * tip / n
    _, h = profile.at(s)
    h = np.where(s > profile.s[-1], np.interp(s, [root, tip], [span_root, span_tip]), h)
    return np.bincount(profile.link_of(s), density * math.pi * h**2 * (tip / n), N_LINKS)
