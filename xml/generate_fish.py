"""Generate `xml/fish.xml`, the robot shared by both fidelities, from its body profile.

    python xml/generate_fish.py            # rewrite xml/fish.xml
    python xml/generate_fish.py --check    # exit 1 if xml/fish.xml differs from what this would write

The fish is a chain of six rigid links (head first, along -x of the head frame from the nose) with five
actuated yaw hinges between them. Each link's hull is a convex mesh lofted through elliptical
cross-sections of the streamlined carangiform profile below, so the links together form one closed,
smooth body; the caudal fin is a thin plate on the last link. Every geom has the density of water, so
the fish is neutrally buoyant by construction and its mass equals its volume times 1000 kg/m^3. The
profile's height is scaled so that the total volume is exactly `VOLUME`.

Link lengths (m; the paper gives only the total 0.32 m and six links): a rigid head of 0.09 m
(electronics and battery take the anterior ~30 % of a carangiform robot), four body links of 0.05,
0.045, 0.04, 0.035 m getting shorter towards the tail where carangiform curvature concentrates, and a
0.06 m peduncle + caudal-fin link.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

LENGTH = 0.32  # m, nose to tail tip
VOLUME = 1.1e-3  # m^3 -> 1.1 kg at 1000 kg/m^3
LINKS = (0.09, 0.05, 0.045, 0.04, 0.035, 0.06)  # m, head to tail
BODY_END = 0.275  # m, end of the peduncle; the caudal fin spans BODY_END..LENGTH
HALF_WIDTH_MAX = 0.035  # m
PEDUNCLE_HALF = (0.006, 0.012)  # m, minimum half-width and half-height
HEIGHT_RATIO = 2.0  # half-height / half-width at the thickest section before volume scaling
FIN_THICKNESS = 0.003  # m
FIN_HALF_SPAN = 0.06  # m, half-height of the fin's trailing edge
RING_POINTS = 16
RINGS_PER_LINK = 4

OUT = Path(__file__).with_name("fish.xml")


def thickness(s: np.ndarray) -> np.ndarray:
    """Normalized NACA-00xx-like thickness distribution along the body, max 1 near 30 % length."""
    x = np.clip(s / BODY_END, 0.0, 1.0)
    y = 0.2969 * np.sqrt(x) - 0.1260 * x - 0.3516 * x**2 + 0.2843 * x**3 - 0.1036 * x**4
    return y / 0.1  # the bracket peaks at 0.1 near x = 0.3: normalize the maximum to 1


def half_axes(s: np.ndarray, height_scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Half-width and half-height (m) of the elliptical body section at arc length s from the nose."""
    t = thickness(s)
    w = np.maximum(HALF_WIDTH_MAX * t, PEDUNCLE_HALF[0])
    h = np.maximum(HALF_WIDTH_MAX * HEIGHT_RATIO * height_scale * t, PEDUNCLE_HALF[1])
    return w, h


def link_vertices(s0: float, s1: float, height_scale: float) -> np.ndarray:
    """Vertices (link frame: x = s0 - s) of the lofted hull of the body between arc lengths s0 and s1."""
    s1 = min(s1, BODY_END)
    stations = np.linspace(s0, s1, RINGS_PER_LINK)
    theta = np.linspace(0.0, 2 * np.pi, RING_POINTS, endpoint=False)
    verts = []
    for s in stations:
        w, h = half_axes(np.array(s), height_scale)
        if w * h < 1e-9:  # the nose is a point
            verts.append([s0 - s, 0.0, 0.0])
            continue
        for th in theta:
            verts.append([s0 - s, float(w) * np.cos(th), float(h) * np.sin(th)])
    return np.array(verts)


def fin_vertices(s0: float) -> np.ndarray:
    """Thin trapezoidal caudal-fin plate (link frame of the last link, which starts at arc length s0)."""
    root, tip = BODY_END - 0.005, LENGTH
    half_root = PEDUNCLE_HALF[1]
    pts = []
    for s, half in ((root, half_root), (tip, FIN_HALF_SPAN)):
        for z in (-half, half):
            for y in (-FIN_THICKNESS / 2, FIN_THICKNESS / 2):
                pts.append([s0 - s, y, z])
    return np.array(pts)


def _fmt(v: np.ndarray) -> str:
    return " ".join(f"{x:.6g}" for x in v.ravel())


def build_xml(height_scale: float) -> str:
    starts = np.concatenate([[0.0], np.cumsum(LINKS)[:-1]])
    assets, bodies = [], []
    for i, (s0, ln) in enumerate(zip(starts, LINKS, strict=True)):
        assets.append(f'    <mesh name="link{i}" vertex="{_fmt(link_vertices(s0, s0 + ln, height_scale))}"/>')
    assets.append(f'    <mesh name="fin" vertex="{_fmt(fin_vertices(starts[-1]))}"/>')

    indent = "    "
    close = []
    for i, s0 in enumerate(starts):
        pad = indent * (2 + i)
        if i == 0:
            bodies.append(f'{pad}<body name="link0" pos="0 0 0">')
            bodies.append(f'{pad}  <camera name="top" mode="trackcom" pos="0 0 1.6" xyaxes="1 0 0 0 1 0"/>')
            bodies.append(f'{pad}  <camera name="angled" mode="trackcom" pos="-0.9 -0.9 0.9" '
                          'xyaxes="0.707 -0.707 0 0.4 0.4 0.825"/>')
            bodies.append(f'{pad}  <joint name="root_x" type="slide" axis="1 0 0" damping="0" armature="0"/>')
            bodies.append(f'{pad}  <joint name="root_y" type="slide" axis="0 1 0" damping="0" armature="0"/>')
            bodies.append(f'{pad}  <joint name="root_yaw" type="hinge" axis="0 0 1" damping="0" '
                          'armature="0"/>')
            bodies.append(f'{pad}  <site name="nose" pos="0 0 0" size="0.004" rgba="1 0.2 0.2 1"/>')
        else:
            bodies.append(f'{pad}<body name="link{i}" pos="{-LINKS[i - 1]:.6g} 0 0">')
            bodies.append(f'{pad}  <joint name="j{i}" class="servo"/>')
        bodies.append(f'{pad}  <geom name="hull{i}" mesh="link{i}" class="hull"/>')
        if i == len(LINKS) - 1:
            bodies.append(f'{pad}  <geom name="caudal_fin" mesh="fin" class="fin"/>')
            bodies.append(f'{pad}  <site name="tail_tip" pos="{s0 - LENGTH:.6g} 0 0" size="0.004" '
                          'rgba="0.2 0.2 1 1"/>')
        close.append(f"{pad}</body>")
    bodies += close[::-1]

    actuators = "\n".join(f'    <position name="servo{i}" joint="j{i}" class="servo"/>' for i in range(1, 6))
    return f"""<!-- GENERATED by xml/generate_fish.py: edit the profile there and regenerate. -->
<!--
  Robotic fish for C-start fast-starts (one source of geometry for the MuJoCo and LBM fidelities).
  Six rigid links head to tail, lengths {", ".join(f"{x:g}" for x in LINKS)} m (total {LENGTH} m):
  a rigid 0.09 m head (electronics), four body links shortening towards the tail, and a 0.06 m
  peduncle + caudal-fin link. Five actuated yaw hinges j1..j5 at the link junctions, range +-60 deg.
  Planar free root at the nose: slides root_x, root_y and hinge root_yaw; gravity off (the fish is
  neutrally buoyant and swims in the horizontal plane).
  Hulls are convex meshes lofted through elliptical sections of a NACA-00xx-like carangiform profile
  (max half-width {HALF_WIDTH_MAX} m, height/width ratio {HEIGHT_RATIO * height_scale:.3f}), every geom at
  water density 1000 kg/m^3: total volume {VOLUME * 1e3:g} L, total mass {VOLUME * 1e3:g} kg, link masses
  follow their volumes (see README).
  Servo (Eq. 7 of the paper with the 300 deg/s joint-speed limit): each position actuator gives
  tau = clip(kp (q_des - q), +-kd*omega_max) and the joint's damping kd gives -kd*qdot (integrated
  implicitly), i.e. tau = kd*(clip((kp/kd)(q_des - q), +-omega_max) - qdot). kp, kd and the force
  limit are overwritten at load time by fidelity/body.py from its ServoConfig.
  Integrator Euler, which in MuJoCo integrates joint damping implicitly: the servo's damping is
  stable at dt = 0.004 s and the 60 deg step response equals implicitfast's to the millisecond at
  half the cost (implicitfast adds fluid-force derivatives this model does not need).
  Timestep 0.004 s (the paper's simulation step); the control step 0.02 s = 5 physics steps is set in
  fidelity/body.py. Fluid: density/viscosity are set by the fidelity (MuJoCo's fluid model in the low
  fidelity, zero in the LBM fidelity where the wrench comes from the lattice).
-->
<mujoco model="robotic_fish">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.004" integrator="Euler" gravity="0 0 0" density="1000" viscosity="0.001"/>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="0"/>
  </visual>
  <default>
    <joint limited="false"/>
    <geom contype="0" conaffinity="0" density="1000"/>
    <default class="hull">
      <geom type="mesh" rgba="0.85 0.55 0.2 1"/>
    </default>
    <default class="fin">
      <geom type="mesh" rgba="0.75 0.45 0.15 1"/>
    </default>
    <default class="servo">
      <joint type="hinge" axis="0 0 1" range="-1.0472 1.0472" limited="true" damping="0.2" armature="0.0001"/>
      <position kp="5" forcelimited="true" forcerange="-1.0472 1.0472" ctrlrange="-1.0472 1.0472"/>
    </default>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.1 0.25 0.35" rgb2="0.15 0.3 0.4"
             width="512" height="512" mark="edge" markrgb="0.3 0.5 0.6"/>
    <material name="grid" texture="grid" texrepeat="18 18" texuniform="false" reflectance="0"/>
{chr(10).join(assets)}
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 3" dir="0 0 -1" directional="true" castshadow="false"/>
    <geom name="tank_floor" type="plane" size="1.8 1.8 0.01" pos="0 0 -0.25" material="grid"/>
{chr(10).join(bodies)}
  </worldbody>
  <actuator>
{actuators}
  </actuator>
</mujoco>
"""


def volume_of(xml: str) -> float:
    import mujoco

    model = mujoco.MjModel.from_xml_string(xml)
    return float(model.body_mass[1:].sum()) / 1000.0


def generate() -> str:
    """XML with the height scale found (secant iterations) so that the total volume equals VOLUME."""
    a, b = 0.8, 1.2
    va, vb = volume_of(build_xml(a)) - VOLUME, volume_of(build_xml(b)) - VOLUME
    for _ in range(30):
        c = b - vb * (b - a) / (vb - va)
        a, va, b, vb = b, vb, c, volume_of(build_xml(c)) - VOLUME
        if abs(vb) < 1e-10:
            break
    return build_xml(b)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--check", action="store_true", help="compare with xml/fish.xml instead of writing")
    args = p.parse_args()
    xml = generate()
    if args.check:
        same = OUT.exists() and OUT.read_text() == xml
        print("xml/fish.xml is up to date" if same else
              "xml/fish.xml differs: run python xml/generate_fish.py")
        return 0 if same else 1
    OUT.write_text(xml)
    print(f"wrote {OUT} (volume {volume_of(xml) * 1e3:.6f} L)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
