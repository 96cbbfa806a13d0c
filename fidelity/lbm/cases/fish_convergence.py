"""Does the fish's C-start converge with the near-body cell size? (issue 13; SI units, world frame.)

Fixed controllers in the env (`sim="lbm"`, seed 0, heading 0, 1 s episodes): the calibrated baseline
C-start towards 60° and 150°, the bang-bang C-start of fish_momentum (every joint +60° for 0.2 s, −60°
for 0.2 s, then straight; goal 60°), and `openloop60`: the joint commands the baseline gave towards 60°
in MuJoCo (seed 0; `OPEN_LOOP`, committed, `record_open_loop` rewrites it), replayed, so that the
kinematics are the same at every spacing and only the fluid differs (closed loop, the controller steers
back what the fluid changed). Each runs at every preset of `presets` (comma-separated names of
physics.RESOLUTIONS) with each body boundary of `bodies` ("ib", "sharp": LBMConfig.body). Per run:
the final heading change, the centre of mass's displacement along the goal (BL), its peak speed
(BL/s) and its peak acceleration along the goal (BL/s², from the control-step velocities). Rows:
- every refined preset against the uniform preset of the same near-body spacing, when both ran (the
  hierarchy must reproduce the uniform grid): displacement and peak speed within 10 %, heading within 3°;
- `default` against the run of the finest near-body spacing (the convergence criterion of issue 13), with
  the same tolerances.
Each episode's history is written to out/fish_convergence_<body>_<preset>_<controller>_r<retraction>.csv.
"""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium
import numpy as np

from fidelity.lbm.cases import register, row
from fidelity.lbm.cases.ib_flow import write_history
from fidelity.lbm.physics import make_config

BODY_LENGTH = 0.32  # m
CONTROL_DT = 0.02  # s


def bang_bang(step: int) -> np.ndarray:
    """Actions of the bang-bang C-start at control step `step` (0.2 s each side, then straight)."""
    t = step * CONTROL_DT
    return np.full(5, 1.0 if t < 0.2 else -1.0 if t < 0.4 else 0.0, np.float32)


CONTROLLERS = {"baseline60": 60.0, "baseline150": 150.0, "bangbang": 60.0, "openloop60": 60.0}  # goal, deg
OPEN_LOOP = Path(__file__).with_name("baseline60_mujoco_actions.csv")


def record_open_loop(path: Path = OPEN_LOOP) -> np.ndarray:
    """Record the baseline's actions towards 60 deg in the MuJoCo fidelity (seed 0, heading 0; the env's
    default fluid), write them to `path` (one row per control step, 5 values in [-1, 1]) and return them."""
    import training  # noqa: F401  (registers the env)
    from models.baseline import BaselineController

    env = gymnasium.make("FishFastStart-v0", sim="mujoco")
    obs, _ = env.reset(seed=0, options={"heading": 0.0, "escape_direction": math.radians(60.0)})
    policy, actions, done = BaselineController.for_env(env), [], False
    while not done:
        actions.append(policy.predict(obs)[0])
        obs, _, terminated, truncated, _ = env.step(actions[-1])
        done = terminated or truncated
    env.close()
    actions = np.array(actions, dtype=np.float64)
    np.savetxt(path, actions, fmt="%.9f", delimiter=",",
               header="baseline C-start towards 60 deg in MuJoCo (seed 0, heading 0): actions per "
                      "control step")
    return actions


def open_loop_actions() -> np.ndarray:
    """The committed open-loop commands (control steps, 5)."""
    return np.loadtxt(OPEN_LOOP, delimiter=",", ndmin=2)


def episode(preset: str, controller: str, lattice: str = "D3Q19", heading: float = 0.0,
            **options) -> dict[str, np.ndarray]:
    """One episode's history: t (s), com (n, 2) m, com_vel (n, 2) m/s, heading (rad, unwrapped); the fish
    starts along `heading` (rad, world) with the controller's goal turned with it; `options`: LBMConfig
    fields on top of the preset."""
    import training  # noqa: F401  (registers the env)
    from models.baseline import BaselineController

    goal = math.radians(CONTROLLERS[controller]) + heading
    env = gymnasium.make("FishFastStart-v0", sim="lbm", resolution=preset, lattice=lattice, **options)
    obs, _ = env.reset(seed=0, options={"heading": heading, "escape_direction": goal})
    policy = BaselineController.for_env(env) if controller.startswith("baseline") else None
    replay = open_loop_actions() if controller == "openloop60" else None
    states, done, step = [env.unwrapped.state], False, 0
    while not done:
        if replay is not None:
            action = replay[step].astype(np.float32)
        else:
            action = policy.predict(obs)[0] if policy else bang_bang(step)
        obs, _, terminated, truncated, _ = env.step(action)
        states.append(env.unwrapped.state)
        done, step = terminated or truncated, step + 1
    env.close()
    return {"t": np.array([s.time for s in states]), "com": np.array([s.com_pos[:2] for s in states]),
            "com_vel": np.array([s.com_vel[:2] for s in states]),
            "heading": np.unwrap([s.heading for s in states])}


def metrics(h: dict[str, np.ndarray], goal_deg: float) -> dict[str, float]:
    """Heading change (deg), displacement along the goal (BL), peak speed (BL/s), peak acceleration
    along the goal (BL/s^2)."""
    p = np.array([math.cos(math.radians(goal_deg)), math.sin(math.radians(goal_deg))])
    along = h["com_vel"] @ p
    return {"heading change (deg)": math.degrees(h["heading"][-1] - h["heading"][0]),
            "displacement (BL)": float((h["com"][-1] - h["com"][0]) @ p) / BODY_LENGTH,
            "peak speed (BL/s)": float(np.linalg.norm(h["com_vel"], axis=1).max()) / BODY_LENGTH,
            "peak acceleration (BL/s^2)": float(np.diff(along).max() / CONTROL_DT) / BODY_LENGTH}


def ensemble(preset: str, controller: str, lattice: str, members: int,
             **options) -> list[tuple[float, dict[str, np.ndarray], dict[str, float]]]:
    """`episode`s from `members` placements of the fish on the lattice: start headings 0, 1, 2, ... deg
    (the goal turned with it; a degree moves the tail tip by half a 0.01 m cell). Per member: its start
    heading (deg), history and `metrics`."""
    out = []
    for k in range(int(members)):
        h = episode(preset, controller, lattice, heading=math.radians(k), **options)
        out.append((float(k), h, metrics(h, CONTROLLERS[controller] + k)))
    return out


def _summary(runs: list) -> tuple[dict[str, float], dict[str, float]]:
    """Mean and standard deviation (nan for one member) of each metric over an `ensemble`."""
    table = {k: np.array([m[k] for _, _, m in runs]) for k in runs[0][2]}
    sd = {k: float(v.std(ddof=1)) if len(v) > 1 else float("nan") for k, v in table.items()}
    return {k: float(v.mean()) for k, v in table.items()}, sd


def _agreement(name: str, got: dict, ref: dict, spread: tuple[dict, dict] | None = None) -> list[dict]:
    """Rows comparing the metrics `got` with `ref` (module doc's tolerances); every metric in the note,
    with the ensembles' standard deviations `spread` (got's, ref's) where they have several members."""
    note = "measured " + ", ".join(f"{k} {v:.4g}" for k, v in got.items())
    note += "; reference " + ", ".join(f"{k} {v:.4g}" for k, v in ref.items())
    if spread is not None and not math.isnan(next(iter(spread[0].values()))):
        note += "; sd over placements " + ", ".join(f"{k} {spread[0][k]:.2g} / {spread[1][k]:.2g}"
                                                  for k in got)
    rows = [row("fish_convergence", f"{key}, {name}", ref[key], got[key], tol=0.10, note=note)
            for key in ("displacement (BL)", "peak speed (BL/s)")]
    diff = got["heading change (deg)"] - ref["heading change (deg)"]
    rows.append(row("fish_convergence", f"heading change (deg), {name}", ref["heading change (deg)"],
                    got["heading change (deg)"], passed=abs(diff) <= 3.0, note=note))
    return rows


@register("fish_convergence")
def convergence(quick: bool, out: Path, presets: str = "fine,refined,refined2", default: str = "refined",
                controllers: str = "openloop60,baseline60,baseline150,bangbang", lattice: str = "D3Q19",
                retraction: float = 0.0, bodies: str = "ib,sharp", nu: float = 1.0e-6,
                wall: str = "no_slip", members: int = 1, coupling_intervals: int = 1) -> list[dict]:
    """Rows of the module doc for each body boundary; quick: the open-loop commands only, D2Q9, presets
    fine and refined. `retraction`: the fish markers' retraction in near-body cells (LBMConfig.retraction,
    immersed boundary only); `nu`: the fluid's kinematic viscosity (m^2/s); `wall`: the sharp body's wall
    (LBMConfig.wall; the immersed boundary is always no-slip); `members`: each run an `ensemble` of that
    many placements, compared by their means; `coupling_intervals`: LBMConfig's."""
    if quick:
        presets, controllers, lattice = "fine,refined", "openloop60", "D2Q9"
    names, ctrls = presets.split(","), controllers.split(",")
    spacing = {n: make_config(n).near_body_dx for n in names}
    levels = {n: make_config(n).levels for n in names}
    finest = min(names, key=lambda n: (spacing[n], -levels[n]))
    rows = []
    for body in bodies.split(","):
        results, spread = {}, {}
        for ctrl in ctrls:
            for name in names:
                extra = {"wall": wall} if body == "sharp" else {}
                runs = ensemble(name, ctrl, lattice, members, retraction=retraction, body=body, nu=nu,
                                coupling_intervals=coupling_intervals, **extra)
                for h0, h, _ in runs:
                    stem = f"fish_convergence_{body}_{name}_{ctrl}_r{retraction:g}"
                    stem += f"_h{h0:g}" if h0 else ""
                    write_history(Path(out) / f"{stem}.csv",
                                  {"t_s": h["t"], "x_m": h["com"][:, 0], "y_m": h["com"][:, 1],
                                   "vx_m_s": h["com_vel"][:, 0], "vy_m_s": h["com_vel"][:, 1],
                                   "heading_rad": h["heading"]})
                results[name, ctrl], spread[name, ctrl] = _summary(runs)
        tag = f"{lattice} {body}" + ("" if nu == 1.0e-6 else f" nu={nu:g}")
        tag += " slip" if body == "sharp" and wall == "slip" else ""
        tag += "" if coupling_intervals == 1 else f" {coupling_intervals} intervals"
        tag += "" if members == 1 else f" mean of {members}"
        for ctrl in ctrls:
            for name in names:
                uniform = [u for u in names if levels[u] == 1 and math.isclose(spacing[u], spacing[name])]
                if levels[name] > 1 and uniform:
                    rows += _agreement(f"{tag} {ctrl}, {name} vs uniform {uniform[0]} (near-body "
                                       f"{spacing[name]:g} m)", results[name, ctrl],
                                       results[uniform[0], ctrl],
                                       (spread[name, ctrl], spread[uniform[0], ctrl]))
                if name == default and default != finest:
                    rows += _agreement(f"{tag} {ctrl}, default {name} ({spacing[name]:g} m) vs finest "
                                       f"{finest} ({spacing[finest]:g} m)", results[name, ctrl],
                                       results[finest, ctrl], (spread[name, ctrl], spread[finest, ctrl]))
    return rows
