"""The articulated fish in MuJoCo, shared by every fidelity: model, joint servo, stepping, state, render.

The servo is Eq. 7 of the paper with the robot's limits, built from MuJoCo elements so that it is
integrated implicitly (an explicit -kd*qdot in Python diverges at dt = 0.004 s, DESIGN.md §2): each
position actuator applies clip(kp (q_des - q), +-kd*omega_max) and the joint's own damping applies
-kd*qdot, so

    tau = kd * (clip((kp/kd) (q_des - q), +-omega_max) - qdot),

which equals Eq. 7, kp (q_des - q) - kd qdot, away from saturation and drives a joint at no more than
omega_max (300 deg/s) when it is far from its target. Targets are clipped to the +-60 deg range.

A fidelity subclasses `FishBody` and says what the fluid does: MuJoCo's own fluid model
(`fidelity.mujoco_fluid`) or hydrodynamic wrenches applied per physics step (the LBM fidelity).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from fidelity.base import FishPhysics, FishState, substep_count

FISH_XML = Path(__file__).resolve().parents[1] / "xml" / "fish.xml"
BODY_LENGTH = 0.32  # m, nose to tail tip: the body length (BL) unit of the paper's metrics
N_LINKS = 6
N_JOINTS = 5


@dataclass(frozen=True)
class ServoConfig:
    """Joint servo and limits (SI units)."""

    kp: float = 5.0  # N*m/rad, proportional gain of Eq. 7
    kd: float = 0.2  # N*m*s/rad, derivative gain of Eq. 7 (the joint damping)
    max_speed: float = math.radians(300.0)  # rad/s, joint velocity limit
    joint_range: float = math.radians(60.0)  # rad, symmetric joint range
    armature: float = 1e-4  # kg*m^2, rotor inertia added to each joint (numerical stability)


@dataclass(frozen=True)
class Overlay:
    """Markers drawn into a rendered frame (world frame, m / rad)."""

    trail: np.ndarray | None = None  # (N, 2) centre-of-mass trail
    target_direction: float | None = None  # rad, escape direction, drawn as an arrow
    target_origin: tuple[float, float] = (0.0, 0.0)  # m, where the arrow starts
    label: str = ""  # text in the frame's top-left corner (e.g. time, stage, goal)


def wrap_angle(angle):
    """Wrap angles (rad) to (-pi, pi]: a float gives a float (fast path for the env), arrays elementwise."""
    if isinstance(angle, float | int):
        wrapped = math.remainder(angle, 2.0 * math.pi)
        return math.pi if wrapped == -math.pi else wrapped
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)


def all_finite(x: np.ndarray) -> bool:
    """True when no entry of the 1-D array is NaN or inf (one dot product: cheap for small arrays)."""
    return math.isfinite(float(np.dot(x, x)))


def check_targets(joint_targets) -> np.ndarray:
    """Joint targets (rad) as a float64 (N_JOINTS,) array; a wrong shape, NaN or inf raise ValueError."""
    targets = np.asarray(joint_targets, dtype=np.float64)
    if targets.shape != (N_JOINTS,):
        raise ValueError(f"joint_targets must have shape ({N_JOINTS},), got {targets.shape}")
    if not all_finite(targets):
        raise ValueError(f"joint_targets contain NaN or inf: {targets}; pass finite angles in rad")
    return targets


class FishBody(FishPhysics):
    """MuJoCo articulated fish with the shared servo; subclasses configure the fluid.

    `_configure(spec)` edits the MJCF spec before compiling (fluid parameters); `_advance(n)` advances
    n physics steps (default: MuJoCo alone).
    """

    n_joints = N_JOINTS

    def __init__(self, servo: ServoConfig = ServoConfig(), control_dt: float = 0.02,
                 physics_dt: float = 0.004, xml_path: str | Path = FISH_XML):
        self.servo = servo
        spec = mujoco.MjSpec.from_file(str(xml_path))
        spec.option.timestep = physics_dt
        for joint in spec.joints:
            if joint.name.startswith("j"):
                joint.damping[0] = servo.kd
                joint.armature = servo.armature
                joint.range = [-servo.joint_range, servo.joint_range]
        for act in spec.actuators:
            act.gainprm[0] = servo.kp
            act.biasprm[1] = -servo.kp
            act.forcerange = [-servo.kd * servo.max_speed, servo.kd * servo.max_speed]
            act.ctrlrange = [-servo.joint_range, servo.joint_range]
        self._configure(spec)
        self.model = spec.compile()
        # a diverged state raises in `step` instead of MuJoCo's silent reset to the start pose
        self.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
        self.data = mujoco.MjData(self.model)
        self.physics_dt = float(physics_dt)  # a subclass may integrate MuJoCo in finer steps
        self.control_dt = control_dt
        self.n_substeps = substep_count(control_dt, self.physics_dt)
        link_ids = [self.model.body(f"link{i}").id for i in range(N_LINKS)]
        if link_ids != list(range(link_ids[0], link_ids[0] + N_LINKS)):
            raise ValueError(f"{xml_path}: links link0..link5 must be consecutive bodies, got ids {link_ids}")
        self._root = link_ids[0]
        self._links = slice(link_ids[0], link_ids[0] + N_LINKS)
        # the state's centre of mass: link masses (kg) at their centres of mass (m, link frames)
        self.link_mass = self.model.body_mass[self._links].copy()
        self.link_com = self.model.body_ipos[self._links].copy()
        self._dm_physics = None  # dm_control's view of model and data (`dm_physics`)
        self._cameras: dict[tuple[int, int, str], object] = {}  # dm_control Cameras by (width, height, name)
        self._overlay: Overlay | None = None  # drawn by the cameras' scene callback
        mujoco.mj_forward(self.model, self.data)
        self._build()
        self.reset()

    # -- hooks for the fidelities -------------------------------------------------------------------
    def _configure(self, spec: mujoco.MjSpec) -> None:
        """Edit the spec before compiling (fluid model). Default: no fluid at all."""
        spec.option.density = 0.0
        spec.option.viscosity = 0.0

    def _build(self) -> None:
        """Set up what the fidelity needs once the model is compiled (called before the first reset)."""

    def _advance(self, n: int) -> None:
        """Advance n physics steps with the current controls."""
        mujoco.mj_step(self.model, self.data, nstep=n)

    # -- FishPhysics --------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, heading: float = 0.0) -> FishState:
        """Straight and at rest with the nose at the origin, head along `heading` (rad, world)."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[2] = heading
        mujoco.mj_forward(self.model, self.data)
        return self.state()

    def step(self, joint_targets: np.ndarray) -> FishState:
        targets = check_targets(joint_targets)
        limit = self.servo.joint_range
        self.data.ctrl[:] = np.minimum(np.maximum(targets, -limit), limit)
        self._advance(self.n_substeps)
        mujoco.mj_forward(self.model, self.data)
        if not (all_finite(self.data.qpos) and all_finite(self.data.qvel)):
            raise RuntimeError(f"MuJoCo state became non-finite at t = {self.data.time:.3f} s "
                               f"(qvel = {self.data.qvel}); the physics diverged")
        return self.state()

    def state(self) -> FishState:
        d = self.data
        com_pos, com_vel = self.centre_of_mass()
        return FishState(
            time=float(d.time),
            com_pos=com_pos,
            com_vel=com_vel,
            head_pos=d.xpos[self._root, :2].copy(),
            heading=wrap_angle(float(d.qpos[2])),
            yaw_rate=float(d.qvel[2]),
            joint_pos=d.qpos[3:3 + N_JOINTS].copy(),
            joint_vel=d.qvel[3:3 + N_JOINTS].copy(),
            link_pos=d.xpos[self._links].copy(),
            link_quat=d.xquat[self._links].copy(),
        )

    def link_points(self, local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World position (N_LINKS, 3) m and velocity (m/s) of one point fixed in each link frame, given
        in the link frames `local` (N_LINKS, 3) m; from cvel (angular velocity; linear velocity at the
        tree's subtree_com), valid after mj_forward."""
        d, links = self.data, self._links
        points = d.xpos[links] + np.einsum("kij,kj->ki", d.xmat[links].reshape(-1, 3, 3), local)
        vel = d.cvel[links, 3:] + np.cross(d.cvel[links, :3], points - d.subtree_com[self._root])
        return points, vel

    def centre_of_mass(self) -> tuple[np.ndarray, np.ndarray]:
        """Position (2,) m and velocity (2,) m/s of the fish's centre of mass in the plane: `link_mass`
        at the links' centres of mass `link_com`."""
        com, vel = self.link_points(self.link_com)
        share = self.link_mass / self.link_mass.sum()
        return share @ com[:, :2], share @ vel[:, :2]

    @property
    def dm_physics(self):
        """dm_control's `mujoco.Physics` on this fish's own MjModel and MjData (shared, not copied; made on
        first use, after `fidelity` chose MUJOCO_GL, which dm_control reads on import)."""
        if self._dm_physics is None:
            from dm_control.mujoco import Physics
            from dm_control.mujoco.wrapper import MjData

            self._dm_physics = Physics(MjData(self.data))
        return self._dm_physics

    def render(self, width: int = 640, height: int = 480, camera: str = "top",
               overlay: Overlay | None = None) -> np.ndarray:
        """RGB frame (height, width, 3) uint8 from the named camera ("top" tracking or "angled"), through
        dm_control (one Camera per size and camera, kept), without shadows and reflections; `overlay`'s
        markers drawn into the scene, its label as text."""
        from dm_control.mujoco import TextOverlay

        self._overlay = overlay
        text = [TextOverlay(body=overlay.label)] if overlay is not None and overlay.label else []
        # a copy: the Camera returns a view of its pixel buffer, which its next frame overwrites
        frame = self.camera(width, height, camera).render(overlays=text, render_flag_overrides=_NO_SHADOWS)
        return frame.copy()

    def camera(self, width: int, height: int, name: str = "top"):
        """The dm_control `Camera` of this size and MuJoCo camera, made on first use and kept."""
        key = (width, height, name)
        if key not in self._cameras:
            from dm_control.mujoco import Camera

            self._cameras[key] = Camera(self.dm_physics, height=height, width=width, camera_id=name,
                                        max_geom=MAX_GEOMS, scene_callback=self._draw_overlay)
        return self._cameras[key]

    def fish_pixels(self, width: int, height: int, camera: str = "top") -> np.ndarray:
        """(height, width) bool: where `camera` sees the fish (a geom of one of its links: hull or fin),
        from dm_control's segmentation render (without overlay markers, whose labels it mixes up)."""
        self._overlay = None
        seg = self.camera(width, height, camera).render(segmentation=True)
        fish = np.flatnonzero((self.model.geom_bodyid >= self._links.start)
                              & (self.model.geom_bodyid < self._links.stop))
        return (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & np.isin(seg[..., 0], fish)

    def _draw_overlay(self, physics, scene) -> None:
        if self._overlay is not None:
            _draw_overlay(scene, self._overlay)

    def close(self) -> None:
        self._cameras.clear()
        if self._dm_physics is not None:
            self._dm_physics.free()
            self._dm_physics = None


_NO_SHADOWS = {"shadow": False, "reflection": False}
MAX_GEOMS = 2000  # the model's geoms and the overlay's (a trail of up to 400 spheres)


def _add_geom(scene: mujoco.MjvScene, geom_type: int, size, pos, mat, rgba) -> mujoco.MjvGeom | None:
    if scene.ngeom >= scene.maxgeom:
        return None
    geom = mujoco.MjvScene.geoms.__get__(scene)[scene.ngeom]  # every slot: dm_control's scene lists the used
    mujoco.mjv_initGeom(geom, geom_type, np.asarray(size, float), np.asarray(pos, float),
                        np.asarray(mat, float).ravel(), np.asarray(rgba, np.float32))
    scene.ngeom += 1
    return geom


def _draw_overlay(scene: mujoco.MjvScene, overlay: Overlay, z: float = 0.08) -> None:
    """Centre-of-mass trail as small spheres and the target direction as an arrow, above the fish."""
    eye = np.eye(3)
    if overlay.trail is not None:
        for x, y in np.asarray(overlay.trail)[-400:]:
            _add_geom(scene, mujoco.mjtGeom.mjGEOM_SPHERE, [0.004, 0, 0], [x, y, z], eye, [1, 1, 1, 0.8])
    if overlay.target_direction is not None:
        ox, oy = overlay.target_origin
        start = np.array([ox, oy, z])
        end = start + 0.3 * np.array([math.cos(overlay.target_direction),
                                      math.sin(overlay.target_direction), 0.0])
        geom = _add_geom(scene, mujoco.mjtGeom.mjGEOM_ARROW, [0.01, 0.01, 0.3], start, eye, [0.1, 1, 0.2, 1])
        if geom is not None:
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, 0.01, start, end)
