"""The MuJoCo world as MJCF: floor, wall, home pad and an AR.Drone-class quad.

The world frame is the wall frame R_w (x along the wall, y into the wall,
z up); a flat wall's surface is y = 0, a segmented wall is one box per
segment whose front face is the segment (:mod:`dotpaint.wall`).  The drone
starts on the home pad at the operator's placement (delta, gamma).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from dotpaint.scenario import PlacementSection
from dotpaint.wall import HEIGHT_M as WALL_HEIGHT, WallGeometry

# AR.Drone 2.0 (indoor hull) class airframe.
DRONE_MASS_KG = 0.45
ARM_LENGTH_M = 0.09  # per axis: motors at (+-a, +-a)
MAX_THRUST_PER_MOTOR_N = 2.6
YAW_TORQUE_PER_THRUST_M = 0.016
INERTIA_KGM2 = (2.4e-3, 2.4e-3, 4.5e-3)
MOTOR_TIME_CONSTANT_S = 0.02
HULL_HALF_HEIGHT_M = 0.03
HOME_PAD_THICKNESS_M = 0.01
PAD_OFFSET_Y_M = 0.28  # painting pad centre on +y_b
PAD_RADIUS_M = 0.02
# A paint sponge is soft: a ~30 ms contact gives a ~0.5-1 g spike at 0.3 m/s.
PAD_SOLREF_TIMECONST_S = 0.03
WALL_THICKNESS_M = 0.2
PHYSICS_DT_S = 0.002

def start_height_m() -> float:
    """Height of the centre of gravity when resting on the home pad."""
    return HOME_PAD_THICKNESS_M + HULL_HALF_HEIGHT_M


@dataclass(frozen=True)
class Placement:
    """Where the operator really put the drone: delta in R_w and gamma."""

    delta_x_m: float
    delta_y_m: float
    gamma_rad: float

    @classmethod
    def from_section(cls, p: PlacementSection) -> "Placement":
        return cls(p.delta_x_m, p.delta_y_m, math.radians(p.gamma_deg))


def _motor_sites_flu() -> list[tuple[float, float, float]]:
    """PX4 quad-X motors 1-4 in body FLU with their yaw-torque sign (FLU z up).

    FRD positions (fwd, right): 1 (+a,+a), 2 (-a,-a), 3 (+a,-a), 4 (-a,+a);
    FLU flips y.  Motors 1 and 2 turn counter-clockwise seen from above, so
    their reaction torque on the body is clockwise: negative about FLU z.
    """
    a = ARM_LENGTH_M
    return [(a, -a, -1.0), (-a, a, -1.0), (a, a, 1.0), (-a, -a, 1.0)]


def wall_geom_names(wall: WallGeometry | None) -> list[str]:
    return [] if wall is None else [f"wall{k}" for k in range(len(wall.segments))]


def _wall_mjcf(wall: WallGeometry) -> str:
    """One box per segment, its front face on the segment and its thickness behind it (convex
    corners leave a closed wedge behind the surface, concave ones overlap behind it)."""
    vertices = wall.vertices_xy()
    geoms = []
    for name, seg, start in zip(wall_geom_names(wall), wall.segments, vertices):
        centre = start + seg.width_m / 2.0 * seg.direction + WALL_THICKNESS_M / 2.0 * seg.normal
        half = -math.radians(seg.angle_deg) / 2.0  # the box's x axis along the segment: R(-angle)
        geoms.append(f'    <geom name="{name}" type="box" pos="{centre[0]:.6f} {centre[1]:.6f} {WALL_HEIGHT / 2}" '
                     f'quat="{math.cos(half):.9f} 0 0 {math.sin(half):.9f}" '
                     f'size="{seg.width_m / 2} {WALL_THICKNESS_M / 2} {WALL_HEIGHT / 2}" rgba="0.9 0.9 0.85 1"/>\n')
    return "".join(geoms)


def build_mjcf(placement: Placement, wall: WallGeometry | None) -> str:
    """The world; ``wall=None`` is the open scenario (floor and home pad only)."""
    px, py = placement.delta_x_m, placement.delta_y_m
    half = placement.gamma_rad / 2.0
    quat = f"{math.cos(half):.9f} 0 0 {math.sin(half):.9f}"
    z0 = start_height_m()
    motors = "\n".join(
        f'      <site name="motor{i + 1}" pos="{x} {y} 0.0" size="0.005"/>\n'
        f'      <geom type="cylinder" pos="{x} {y} 0.01" size="0.07 0.003" contype="0" conaffinity="0" '
        f'rgba="0.2 0.2 0.2 0.4" mass="0"/>'
        for i, (x, y, _) in enumerate(_motor_sites_flu()))
    actuators = "\n".join(
        f'    <general name="m{i + 1}" site="motor{i + 1}" gear="0 0 1 0 0 {s * YAW_TORQUE_PER_THRUST_M}" '
        f'dyntype="filterexact" dynprm="{MOTOR_TIME_CONSTANT_S}" gainprm="{MAX_THRUST_PER_MOTOR_N}" '
        f'ctrlrange="0 1" ctrllimited="true"/>'
        for i, (_, _, s) in enumerate(_motor_sites_flu()))
    walls = "" if wall is None else _wall_mjcf(wall)
    return f"""
<mujoco model="dotpaint">
  <option timestep="{PHYSICS_DT_S}" integrator="implicitfast"/>
  <default>
    <geom solref="0.01 1" friction="0.6 0.005 0.0001"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="10 10 0.1" rgba="0.6 0.6 0.6 1"/>
{walls}    <geom name="home_pad" type="box" pos="{px} {py} {HOME_PAD_THICKNESS_M / 2}"
          size="0.25 0.25 {HOME_PAD_THICKNESS_M / 2}" rgba="0.2 0.5 0.2 1"/>
    <body name="drone" pos="{px} {py} {z0}" quat="{quat}">
      <freejoint name="drone_free"/>
      <inertial pos="0 0 0" mass="{DRONE_MASS_KG}" diaginertia="{' '.join(map(str, INERTIA_KGM2))}"/>
      <geom name="hull" type="box" size="0.12 0.12 {HULL_HALF_HEIGHT_M}" mass="0" rgba="0.9 0.4 0.1 1"/>
      <geom name="boom" type="capsule" fromto="0 0.12 0 0 {PAD_OFFSET_Y_M - PAD_RADIUS_M} 0" size="0.006"
            mass="0" contype="0" conaffinity="0"/>
      <geom name="pad" type="sphere" pos="0 {PAD_OFFSET_Y_M} 0" size="{PAD_RADIUS_M}" mass="0"
            solref="{PAD_SOLREF_TIMECONST_S} 1" rgba="1 0.9 0 1"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
{motors}
    </body>
  </worldbody>
  <actuator>
{actuators}
  </actuator>
  <sensor>
    <accelerometer name="accel" site="imu"/>
    <gyro name="gyro" site="imu"/>
  </sensor>
</mujoco>
"""
