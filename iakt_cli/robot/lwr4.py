"""KUKA LWR4+ as MJCF, from published values (``../shared/reference/PHYSICAL.md``).

Every number below names its source. "(est.)" marks an estimate without a primary source.

Kinematics — joint offsets along z at q = 0 and axes (public URDFs: CentroEPiaggio/kuka-lwr
``kuka_lwr.urdf.xacro``; ISIR-SYROCO/kukaKDL ``kukakdl_const.hpp``, after Jubien et al. 2014):
base -> J2 0.3105 m (0.11 + 0.2005), J2 -> J4 0.40 m, J4 -> J6 0.39 m, J6 -> flange 0.078 m,
axes z, -y, z, +y, z, -y, z; height at q = 0: 1.1785 m.
"""

from __future__ import annotations

from dataclasses import dataclass

# --- kinematics -----------------------------------------------------------------------------
# z offset of each joint from the previous one at q = 0 [m]. J1 sits 0.11 m above the base,
# J3 and J5 half-way along the 0.40 m and 0.39 m segments (URDFs above), J7 coincides with J6.
JOINT_OFFSETS_Z = (0.11, 0.2005, 0.20, 0.20, 0.20, 0.19, 0.0)
JOINT_AXES = ((0, 0, 1), (0, -1, 0), (0, 0, 1), (0, 1, 0), (0, 0, 1), (0, -1, 0), (0, 0, 1))
FLANGE_Z = 0.078  # J6/J7 -> flange [m]

# --- limits (KUKA LWR4+ specification, PHYSICAL.md) ----------------------------------------
POS_LIMIT_DEG = (170, 120, 170, 120, 170, 120, 170)
VEL_LIMIT_DEG = (110, 110, 128, 128, 204, 184, 184)
TORQUE_LIMIT = (176.0, 176.0, 100.0, 100.0, 100.0, 38.0, 38.0)  # [Nm]

# --- masses and centres of mass (CAD values, kuka-isir/rtt_lwr ``lwr.urdf.xacro``) ----------
LINK_MASS = (2.303, 2.303, 2.303, 2.303, 1.601, 1.493, 0.109)  # [kg], links 1..7
LINK_COM = (
    (0.0, 0.023, 0.118),
    (0.0, -0.033, 0.074),
    (0.0, -0.023, 0.118),
    (0.0, 0.033, 0.074),
    (0.0, 0.021, 0.086),
    (0.0, 0.0, 0.0),
    (0.0, 0.0, 0.070),  # flange disc (est.: the 0.109 kg plate sits just below the flange face)
)
BASE_MASS = 1.21
# Link radius for primitive geometry and inertia: the LWR4+ links are about 0.12 m across
# (est. from the datasheet drawing). Inertias are those of solid cylinders of the link's mass,
# radius and length (the URDF's inertias are partly implausible, PHYSICAL.md).
LINK_RADIUS = (0.060, 0.060, 0.060, 0.060, 0.055, 0.050, 0.040)
LINK_LENGTH = (0.2005, 0.20, 0.20, 0.20, 0.19, 0.078, 0.02)

# --- residual joint friction in gravity-compensation mode ------------------------------------
# Identified motor-side friction (Jubien, Gautier, Janot, IFAC 2014): Coulomb 11.9, 11.5, 8.98,
# 8.35, 8.31, 4.72, 6.04 Nm; viscous 14.4, 15.3, 6.55, 11, 4.29, 2.26, 1.6 Nm s/rad. The joint
# torque loop hides most of it; the residual a user feels is about 0.5-2 Nm per joint (est.).
# The residual is a fraction f of each identified value (default 10 %, the config's
# teach.joint_friction_fraction). The Coulomb part is floored at the identified-equivalent
# COULOMB_FLOOR_ID: at the default that is 0.5 Nm (J6's 0.47 Nm raised), which puts all seven
# inside the residual range. The floor scales with f, so f means "the default residual x f / 0.10"
# on every joint and f = 0 is the frictionless arm (no floor): 0.05 gives 0.25-0.60 Nm, 0.20 gives
# 1.0-2.38 Nm Coulomb per joint.
_COULOMB_ID = (11.9, 11.5, 8.98, 8.35, 8.31, 4.72, 6.04)  # [Nm]
_VISCOUS_ID = (14.4, 15.3, 6.55, 11.0, 4.29, 2.26, 1.6)  # [Nm s/rad]
RESIDUAL_FRACTION = 0.10  # default f (est.)
RESIDUAL_FRACTION_MAX = 1.0  # the whole identified friction: a torque loop that hides none of it
COULOMB_FLOOR_ID = 5.0  # [Nm] identified-equivalent floor: 0.5 Nm at the default f = 0.10


def residual_friction(fraction: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The residual joint friction at fraction ``fraction`` of the identified values (checked by
    the caller's config, in ``[0, RESIDUAL_FRACTION_MAX]``): ``(frictionloss (7,) [Nm],
    damping (7,) [Nm s/rad])``, Coulomb ``f max(c, COULOMB_FLOOR_ID)``, viscous ``f v``."""
    coulomb = tuple(fraction * max(c, COULOMB_FLOOR_ID) for c in _COULOMB_ID)
    return coulomb, tuple(fraction * v for v in _VISCOUS_ID)


# Reflected rotor inertia as seen through the torque loop (est.): harmonic-drive LWR joints with
# gear ratio ~160; the torque controller scales the felt motor inertia down (Albu-Schaeffer et
# al. 2007). These values put the apparent tool mass in the 2-7 kg range quoted in PHYSICAL.md
# (checked by tests/test_robot.py::test_apparent_mass_in_published_range).
ARMATURE = (0.06, 0.06, 0.03, 0.03, 0.01, 0.005, 0.005)  # [kg m^2] (est.)

# --- F/T sensor (ATI Mini45, PHYSICAL.md) ---------------------------------------------------
FT_RADIUS = 0.0225  # 45 mm diameter
FT_HEIGHT = 0.0157
FT_MASS = 0.09  # (est.)


@dataclass(frozen=True)
class ToolSpec:
    """A rigid tool mounted below the F/T sensor; everything in the tool's frame (z along the
    flange axis, origin at the sensor's measuring face) [m, kg]."""

    name: str
    body_xml: str  # geoms (and sites) of the tool body
    mass: float
    com: tuple[float, float, float]
    tcp: tuple[float, float, float]  # tool centre point (marker tip centre, plane edge)
    grasp_tool: tuple[float, float, float]  # where a hand grips the tool


def cylinder_inertia(m: float, r: float, L: float) -> tuple[float, float, float]:
    """Solid cylinder about its COM, axis z: ``(Ixx, Iyy, Izz)`` [kg m^2]."""
    ixx = m * (3 * r * r + L * L) / 12.0
    return (ixx, ixx, 0.5 * m * r * r)


def _link_xml(i: int, inner: str, frictionloss: float, damping: float) -> str:
    """Link ``i`` (0-based) around ``inner``; its joint's ``frictionloss`` [Nm] and ``damping``
    [Nm s/rad]."""
    m = LINK_MASS[i]
    r, L = LINK_RADIUS[i], LINK_LENGTH[i]
    ixx, iyy, izz = cylinder_inertia(m, r, L)
    com = LINK_COM[i]
    lo, hi = -POS_LIMIT_DEG[i], POS_LIMIT_DEG[i]
    ax = " ".join(str(a) for a in JOINT_AXES[i])
    pos = JOINT_OFFSETS_Z[i]
    shade = "1 0.45 0.05 1" if i % 2 == 0 else "0.85 0.85 0.85 1"
    return f"""
    <body name="link{i + 1}" pos="0 0 {pos}">
      <inertial pos="{com[0]} {com[1]} {com[2]}" mass="{m}" diaginertia="{ixx:.6g} {iyy:.6g} {izz:.6g}"/>
      <joint name="j{i + 1}" axis="{ax}" range="{lo} {hi}" damping="{damping:.4g}"
             frictionloss="{frictionloss:.4g}" armature="{ARMATURE[i]}"/>
      <geom type="capsule" fromto="0 0 0 0 0 {L}" size="{r * 0.9}" rgba="{shade}"
            contype="0" conaffinity="0" mass="0"/>{inner}
    </body>"""


WRIST_GRASP = (0.0, 0.0, 0.02)  # [m] a grasp on link 7 just above the flange (flange frame)


def arm_xml(
    tool: ToolSpec,
    hand_mass: float,
    grasp: str,
    grasp_above: tuple[float, float, float] = WRIST_GRASP,
    friction_fraction: float = RESIDUAL_FRACTION,
    base: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> str:
    """The arm from the base up: links, flange, F/T sensor, tool and (optionally) the hand body.

    ``grasp``: ``"tool"`` (hand below the sensor, on the tool) or ``"wrist"`` (above the sensor,
    at ``grasp_above`` in link 7's frame: on the wrist, or on handles mounted on the flange). The
    hand is a welded point mass ``hand_mass`` [kg]: the effective mass of hand and forearm that
    rides with the tool (Selen et al. 2009: 1-2 kg). ``friction_fraction``: the joints' residual
    friction as a fraction of the identified values (:func:`residual_friction`). ``base``: the
    base's ``x, y`` [m] on the floor and its yaw [deg] in the world.
    """
    hand = (
        f'<body name="hand" pos="{{pos}}"><inertial pos="0 0 0" mass="{hand_mass}" '
        f'diaginertia="1e-4 1e-4 1e-4"/><site name="grasp" size="0.01" rgba="0.9 0.7 0.6 0.6"/></body>'
    )
    gx, gy, gz = tool.grasp_tool
    tool_hand = hand.format(pos=f"{gx} {gy} {gz}") if grasp == "tool" else ""
    ax, ay, az = grasp_above
    wrist_hand = hand.format(pos=f"{ax} {ay} {az}") if grasp == "wrist" else ""
    tool_xml = f"""
      <site name="flange" pos="0 0 {FLANGE_Z}" size="0.005"/>
      <geom name="ft_body" type="cylinder" pos="0 0 {FLANGE_Z + FT_HEIGHT / 2}"
            size="{FT_RADIUS} {FT_HEIGHT / 2}" mass="{FT_MASS}" rgba="0.6 0.6 0.65 1"
            contype="0" conaffinity="0"/>
      {wrist_hand}
      <body name="tool" pos="0 0 {FLANGE_Z + FT_HEIGHT}">
        <site name="ft" size="0.004" rgba="0 1 0 1"/>{tool.body_xml}
        {tool_hand}
      </body>"""
    inner = tool_xml
    coulomb, viscous = residual_friction(friction_fraction)
    for i in reversed(range(7)):
        inner = _link_xml(i, inner, coulomb[i], viscous[i])
    return f"""
  <body name="base" {_base_pose(base)}>
    <geom type="cylinder" pos="0 0 0.055" size="0.07 0.055" mass="{BASE_MASS}" rgba="0.3 0.3 0.3 1"
          contype="0" conaffinity="0"/>{inner}
  </body>"""


def _base_pose(base: tuple[float, float, float]) -> str:
    """The base body's pose attributes: at ``x, y`` [m], turned ``yaw`` [deg] about the vertical."""
    x, y, yaw = base
    return f'pos="{x!r} {y!r} 0" euler="0 0 {yaw!r}"' if any(base) else 'pos="0 0 0"'


def actuators_xml() -> str:
    """Torque motors on every joint, clamped at the joint torque limits."""
    rows = [
        f'<motor name="m{i + 1}" joint="j{i + 1}" gear="1" ctrllimited="true" ctrlrange="{-t} {t}"/>'
        for i, t in enumerate(TORQUE_LIMIT)
    ]
    return "\n    ".join(rows)


def sensors_xml() -> str:
    return '<force name="ft_force" site="ft"/>\n    <torque name="ft_torque" site="ft"/>'
