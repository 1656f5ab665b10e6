"""Generate ``yumi.urdf`` and ``control_points.yaml`` for the ABB YuMi (IRB 14000).

The kinematic numbers (joint origins, axes, limits) come from
``shared/spec/yumi.md`` (read off the public ROS description); the geometry is
this project's own: primitives (capsules, cylinders, boxes, spheres) sized from
the spec's link extents.  The control-point spheres are derived from the same
collision primitives so that every sphere set *contains* its body's collision
geometry (no part of a link sticks out of its spheres).

Run from the repository root::

    .venv/bin/python models/yumi/generate_model.py

The outputs are committed; the tests check them, not this script.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from pydrake.math import RollPitchYaw, RotationMatrix

HERE = Path(__file__).resolve().parent
PI = math.pi

#: Main colour of the links and body (keep equal to rmp_drake.yumi.model.YUMI_VISUAL_RGBA).
MAIN_RGBA = (0.80, 0.82, 0.86, 1.0)
#: Accent colour of joint rings, flange and gripper (rmp_drake.yumi.model.YUMI_ACCENT_RGBA).
ACCENT_RGBA = (0.96, 0.60, 0.08, 1.0)
#: Fingers.
FINGER_RGBA = (0.25, 0.25, 0.28, 1.0)

#: Opening of each finger (prismatic 0..0.025 m in the real robot, fixed here).
FINGER_OPENING = 0.0125
#: Height of the finger mount above the gripper base frame.
FINGER_MOUNT_Z = 0.0837
#: Finger length (spec extents: z 0..0.052).
FINGER_LENGTH = 0.052
#: TCP: on the gripper axis, 1 cm inside the fingertips (0.0837 + 0.052 - 0.0107).
TCP_Z = 0.125

# ----------------------------------------------------------------------------
# Kinematics (spec table; rows 2..7 identical for both arms).
JOINT_1 = {
    "r": ((0.05355, -0.0725, 0.41492), (-0.9795, -0.5682, -2.3155)),
    "l": ((0.05355, 0.07250, 0.41492), (0.9781, -0.5716, 2.3180)),
}
# (joint base name, parent link index, child link index, xyz, rpy, lower, upper, vmax)
ARM_JOINTS = [
    ("joint_1", 0, 1, None, None, -2.94088, 2.94088, 3.14159),
    ("joint_2", 1, 2, (0.03, 0.0, 0.1), (PI / 2, 0.0, 0.0), -2.50455, 0.75922, 3.14159),
    ("joint_7", 2, 3, (-0.03, 0.17283, 0.0), (-PI / 2, 0.0, 0.0), -2.94088, 2.94088, 3.14159),
    ("joint_3", 3, 4, (-0.04188, 0.0, 0.07873), (PI / 2, -PI / 2, 0.0), -2.15548, 1.39626, 3.14159),
    ("joint_4", 4, 5, (0.0405, 0.16461, 0.0), (-PI / 2, 0.0, 0.0), -5.06145, 5.06145, 6.98132),
    ("joint_5", 5, 6, (-0.027, 0.0, 0.10039), (PI / 2, 0.0, 0.0), -1.53589, 2.40855, 6.98132),
    ("joint_6", 6, 7, (0.027, 0.029, 0.0), (-PI / 2, 0.0, 0.0), -3.99680, 3.99680, 6.98132),
]
#: Effort limit written to the URDF (N m).  Not the real robot's; large on
#: purpose so that actuator limits never bind in control studies.
EFFORT = 300.0

# ----------------------------------------------------------------------------
# Geometry (link frames).  Shapes:
#   ("capsule", p1, p2, r)       sphere-swept segment p1-p2
#   ("cylinder", c, r, length)   axis along the link's z through c
#   ("box", c, size, grid)       grid = (nx, ny, nz) cells for the sphere cover
#   ("sphere", c, r)
# Spec extents are given in the comments (AABB of the public coarse meshes).
LINK_SHAPES = {
    # x -0.061..0.079, y -0.078..0.062, z 0..0.149
    1: [("capsule", (0.009, -0.008, 0.06), (0.009, -0.008, 0.089), 0.060)],
    # x -0.085..0.048, y -0.048..0.173, z -0.078..0.054
    2: [("capsule", (-0.018, 0.0, -0.012), (-0.026, 0.118, -0.012), 0.055)],
    # x -0.090..0.047, y -0.079..0.048, z 0..0.127
    3: [("capsule", (0.0, -0.016, 0.048), (-0.042, -0.016, 0.079), 0.048)],
    # x -0.048..0.085, y -0.048..0.165, z -0.078..0.048
    4: [("capsule", (0.018, 0.003, -0.015), (0.030, 0.113, -0.015), 0.052)],
    # x -0.059..0.042, y -0.070..0.042, z 0..0.132
    5: [("capsule", (-0.008, -0.014, 0.045), (-0.020, -0.014, 0.087), 0.045)],
    # x -0.034..0.068, y -0.066..0.033, z -0.067..0.027
    6: [("sphere", (0.017, -0.0165, -0.020), 0.048)],
    # x,y -0.032..0.032, z -0.011..0.013
    7: [("cylinder", (0.0, 0.0, 0.001), 0.032, 0.024)],
}
# x -0.042..0.042, y -0.035..0.035, z 0..0.093
GRIPPER_SHAPES = [("box", (0.0, 0.0, 0.0465), (0.084, 0.070, 0.093), (2, 1, 2))]
# Finger frame: x -0.011..0, y -0.005..0.017, z 0..0.052.
FINGER_SHAPES = [("box", (-0.0055, 0.006, 0.026), (0.011, 0.022, 0.052), (1, 1, 2))]
# Body frame (= base_link frame, world z + 0.1): x -0.361..0.135, y -0.2..0.2, z -0.1..0.471.
BODY_SHAPES = [
    ("box", (-0.113, 0.0, 0.0025), (0.496, 0.40, 0.195), None),  # base, z -0.095..0.10
    ("box", (-0.15, 0.0, 0.23), (0.30, 0.32, 0.26), None),  # torso, z 0.10..0.36
    ("box", (-0.095, 0.0, 0.4155), (0.25, 0.18, 0.111), None),  # head, z 0.36..0.471
]

# Masses (kg).  Sum: 21.0 + 2 * (8.0 + 0.45 + 2 * 0.025) = 38.0 kg.
BODY_MASS = 21.0
LINK_MASS = {1: 1.8, 2: 1.6, 3: 1.4, 4: 1.2, 5: 1.0, 6: 0.7, 7: 0.3}
GRIPPER_MASS = 0.45
FINGER_MASS = 0.025
# AABBs (spec) for the inertia: solid box of the AABB, COM at its centre.
AABB = {
    "body": ((-0.361, -0.200, -0.100), (0.135, 0.200, 0.471)),
    1: ((-0.061, -0.078, 0.000), (0.079, 0.062, 0.149)),
    2: ((-0.085, -0.048, -0.078), (0.048, 0.173, 0.054)),
    3: ((-0.090, -0.079, 0.000), (0.047, 0.048, 0.127)),
    4: ((-0.048, -0.048, -0.078), (0.085, 0.165, 0.048)),
    5: ((-0.059, -0.070, 0.000), (0.042, 0.042, 0.132)),
    6: ((-0.034, -0.066, -0.067), (0.068, 0.033, 0.027)),
    7: ((-0.032, -0.032, -0.011), (0.032, 0.032, 0.013)),
    "gripper": ((-0.042, -0.035, 0.000), (0.042, 0.035, 0.093)),
    "finger": ((-0.011, -0.005, 0.000), (0.000, 0.017, 0.052)),
}

# Visual-only accent rings at the joints, in the child link frame:
# (centre, radius, length) of a cylinder along the child's z (= joint axis).
JOINT_RINGS = {
    1: ((0.009, -0.008, 0.008), 0.058, 0.016),
    2: ((-0.018, 0.0, -0.012), 0.034, 0.116),
    3: ((0.0, -0.016, 0.008), 0.046, 0.016),
    4: ((0.018, 0.003, -0.015), 0.032, 0.110),
    5: ((-0.008, -0.014, 0.008), 0.043, 0.016),
    6: ((0.017, -0.0165, -0.020), 0.028, 0.102),
}

# Control-point spacing rule for capsules: neighbouring centres at most
# SPACING_FACTOR * r apart, sphere radius sqrt(r^2 + (s/2)^2) so that the
# spheres contain the capsule.
SPACING_FACTOR = 1.1


def link_name(i: int, side: str) -> str:
    """Name of arm link ``i`` (1..7) of arm ``side`` ('r' or 'l')."""
    return f"yumi_link_{i}_{side}"


def fmt(v) -> str:
    """Format a number or vector for URDF attributes."""
    if isinstance(v, int | float):
        return f"{v:.6g}"
    return " ".join(f"{x:.6g}" for x in v)


def box_inertia(mass: float, aabb) -> tuple[tuple[float, ...], tuple[float, float, float]]:
    """Inertia (ixx, iyy, izz) about the COM and COM of a solid box."""
    lo, hi = np.array(aabb[0]), np.array(aabb[1])
    a, b, c = hi - lo
    com = (lo + hi) / 2
    ixx = mass * (b * b + c * c) / 12
    iyy = mass * (a * a + c * c) / 12
    izz = mass * (a * a + b * b) / 12
    return (ixx, iyy, izz), tuple(com)


def inertial_xml(mass: float, aabb) -> str:
    """URDF <inertial> of a solid AABB box of the given mass."""
    (ixx, iyy, izz), com = box_inertia(mass, aabb)
    return (
        f'    <inertial>\n      <origin xyz="{fmt(com)}" rpy="0 0 0"/>\n'
        f'      <mass value="{fmt(mass)}"/>\n'
        f'      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0"'
        f' izz="{izz:.6g}"/>\n    </inertial>\n'
    )


def rpy_z_to(d) -> tuple[float, float, float]:
    """Roll-pitch-yaw of a rotation taking +z to the direction ``d``."""
    R = RotationMatrix.MakeFromOneVector(np.asarray(d, float), 2)
    return tuple(RollPitchYaw(R).vector())


def shape_xml(shape, kind: str, name: str, rgba=None) -> str:
    """<collision> or <visual> element of a shape."""
    t = shape[0]
    if t == "capsule":
        p1, p2, r = np.array(shape[1]), np.array(shape[2]), shape[3]
        c, L = (p1 + p2) / 2, float(np.linalg.norm(p2 - p1))
        origin = f'<origin xyz="{fmt(c)}" rpy="{fmt(rpy_z_to(p2 - p1))}"/>'
        geom = f'<drake:capsule radius="{fmt(r)}" length="{fmt(L)}"/>'
    elif t == "cylinder":
        origin = f'<origin xyz="{fmt(shape[1])}" rpy="0 0 0"/>'
        geom = f'<cylinder radius="{fmt(shape[2])}" length="{fmt(shape[3])}"/>'
    elif t == "box":
        origin = f'<origin xyz="{fmt(shape[1])}" rpy="0 0 0"/>'
        geom = f'<box size="{fmt(shape[2])}"/>'
    elif t == "sphere":
        origin = f'<origin xyz="{fmt(shape[1])}" rpy="0 0 0"/>'
        geom = f'<sphere radius="{fmt(shape[2])}"/>'
    else:
        raise ValueError(t)
    mat = ""
    if rgba is not None:
        mat = f'\n      <material><color rgba="{fmt(rgba)}"/></material>'
    return (
        f'    <{kind} name="{name}">\n      {origin}\n      <geometry>{geom}</geometry>{mat}\n'
        f"    </{kind}>\n"
    )


def link_xml(name: str, mass: float | None, aabb, shapes, rgba, rings=()) -> str:
    """A full <link> with inertial, visuals and collisions."""
    out = [f'  <link name="{name}">\n']
    if mass is not None:
        out.append(inertial_xml(mass, aabb))
    for k, s in enumerate(shapes):
        out.append(shape_xml(s, "visual", f"{name}_visual_{k}", rgba))
    for k, (c, r, length) in enumerate(rings):
        out.append(shape_xml(("cylinder", c, r, length), "visual", f"{name}_ring_{k}", ACCENT_RGBA))
    for k, s in enumerate(shapes):
        out.append(shape_xml(s, "collision", f"{name}_collision_{k}"))
    out.append("  </link>\n")
    return "".join(out)


def fixed_joint(name, parent, child, xyz, rpy) -> str:
    """A fixed <joint>."""
    return (
        f'  <joint name="{name}" type="fixed">\n    <parent link="{parent}"/>\n'
        f'    <child link="{child}"/>\n    <origin xyz="{fmt(xyz)}" rpy="{fmt(rpy)}"/>\n'
        "  </joint>\n"
    )


def make_urdf() -> str:
    """The URDF text."""
    out = [
        '<?xml version="1.0"?>\n',
        "<!-- ABB YuMi (IRB 14000) for rmp_drake. GENERATED by models/yumi/generate_model.py;\n",
        "     do not edit by hand. Kinematics from shared/spec/yumi.md; geometry and\n",
        "     inertias are this project's own primitives (see docs/yumi.md).\n",
        "     Root link yumi_base_link: the loader welds it to world at z = +0.1 m. -->\n",
        '<robot name="yumi" xmlns:drake="http://drake.mit.edu">\n',
        '  <link name="yumi_base_link"/>\n',
        link_xml("yumi_body", BODY_MASS, AABB["body"], BODY_SHAPES, MAIN_RGBA),
        fixed_joint("yumi_base_link_to_body", "yumi_base_link", "yumi_body", (0, 0, 0), (0, 0, 0)),
    ]
    transmissions = []
    for side in ("r", "l"):
        for i in range(1, 8):
            out.append(
                link_xml(
                    link_name(i, side),
                    LINK_MASS[i],
                    AABB[i],
                    LINK_SHAPES[i],
                    ACCENT_RGBA if i == 7 else MAIN_RGBA,
                    [JOINT_RINGS[i]] if i in JOINT_RINGS else [],
                )
            )
        for jname, pi_, ci, xyz, rpy, lo, hi, vmax in ARM_JOINTS:
            if pi_ == 0:
                parent = "yumi_body"
                xyz, rpy = JOINT_1[side]
            else:
                parent = link_name(pi_, side)
            name = f"{jname}_{side}"
            out.append(
                f'  <joint name="{name}" type="revolute">\n    <parent link="{parent}"/>\n'
                f'    <child link="{link_name(ci, side)}"/>\n'
                f'    <origin xyz="{fmt(xyz)}" rpy="{fmt(rpy)}"/>\n    <axis xyz="0 0 1"/>\n'
                f'    <limit lower="{lo}" upper="{hi}" velocity="{vmax}" effort="{EFFORT:g}"/>\n'
                "  </joint>\n"
            )
            transmissions.append(
                f'  <transmission name="{name}_transmission">\n'
                "    <type>transmission_interface/SimpleTransmission</type>\n"
                f'    <joint name="{name}">\n'
                "      <hardwareInterface>hardware_interface/EffortJointInterface"
                "</hardwareInterface>\n    </joint>\n"
                f'    <actuator name="{name}_motor">\n      <mechanicalReduction>1'
                "</mechanicalReduction>\n    </actuator>\n  </transmission>\n"
            )
        g = f"gripper_{side}"
        out.append(
            link_xml(f"{g}_base", GRIPPER_MASS, AABB["gripper"], GRIPPER_SHAPES, ACCENT_RGBA)
        )
        out.append(
            fixed_joint(f"{g}_mount", link_name(7, side), f"{g}_base", (0, 0, 0.007), (0, 0, PI))
        )
        # Finger "finger_r" sits on +x (rotated by pi about z), "finger_l" on -x; the
        # inner faces are FINGER_OPENING from the gripper axis.
        for fname, xyz, rpy in (
            ("finger_r", (FINGER_OPENING, 0.0065, FINGER_MOUNT_Z), (0, 0, PI)),
            ("finger_l", (-FINGER_OPENING, -0.0065, FINGER_MOUNT_Z), (0, 0, 0)),
        ):
            out.append(
                link_xml(f"{g}_{fname}", FINGER_MASS, AABB["finger"], FINGER_SHAPES, FINGER_RGBA)
            )
            out.append(fixed_joint(f"{g}_{fname}_mount", f"{g}_base", f"{g}_{fname}", xyz, rpy))
        out.append(f'  <link name="{g}_tcp"/>\n')
        out.append(fixed_joint(f"{g}_tcp_mount", f"{g}_base", f"{g}_tcp", (0, 0, TCP_Z), (0, 0, 0)))
    # The wrist is compact: link_5, link_6, link_7 and the gripper overlap near
    # joint_5 = 0 in the primitive model (the real castings nest), so collisions
    # among them are filtered, like the adjacent-body pairs Drake filters itself.
    for side in ("r", "l"):
        members = [link_name(i, side) for i in (5, 6, 7)] + [
            f"gripper_{side}_{n}" for n in ("base", "finger_r", "finger_l")
        ]
        out.append(f'  <drake:collision_filter_group name="wrist_{side}">\n')
        out.extend(f'    <drake:member link="{m}"/>\n' for m in members)
        out.append(f'    <drake:ignored_collision_filter_group name="wrist_{side}"/>\n')
        out.append("  </drake:collision_filter_group>\n")
    out.extend(transmissions)
    out.append("</robot>\n")
    return "".join(out)


# ----------------------------------------------------------------------------
# Control points.


def cover_shape(shape) -> list[tuple[np.ndarray, float]]:
    """Spheres (centre, radius) whose union contains the shape."""
    t = shape[0]
    if t == "sphere":
        return [(np.array(shape[1], float), float(shape[2]))]
    if t == "capsule":
        p1, p2, r = np.array(shape[1], float), np.array(shape[2], float), float(shape[3])
        L = float(np.linalg.norm(p2 - p1))
        n = max(1, math.ceil(L / (SPACING_FACTOR * r) - 1e-9))
        s = L / n
        R = math.sqrt(r * r + (s / 2) ** 2)
        return [(p1 + (p2 - p1) * k / n, R) for k in range(n + 1)]
    if t == "cylinder":
        c, r, length = np.array(shape[1], float), float(shape[2]), float(shape[3])
        n = max(1, math.ceil(length / (SPACING_FACTOR * r) - 1e-9))
        h = length / n
        R = math.sqrt(r * r + (h / 2) ** 2)
        z0 = c[2] - length / 2 + h / 2
        return [(np.array([c[0], c[1], z0 + k * h]), R) for k in range(n)]
    if t == "box":
        c, size, grid = np.array(shape[1], float), np.array(shape[2], float), shape[3]
        cell = size / np.array(grid)
        R = float(np.linalg.norm(cell) / 2)
        out = []
        for ix in range(grid[0]):
            for iy in range(grid[1]):
                for iz in range(grid[2]):
                    idx = np.array([ix, iy, iz])
                    out.append((c - size / 2 + cell * (idx + 0.5), R))
        return out
    raise ValueError(t)


def make_control_points() -> str:
    """The control_points.yaml text."""
    lines = [
        "# Control-point spheres of the YuMi for collision RMPs.",
        "# GENERATED by models/yumi/generate_model.py; do not edit by hand.",
        "# Each entry: body (plant body name), p_BC (centre in the body frame, m),",
        "# radius (m), arm (right|left).",
        "# Criterion (tested in tests/test_yumi_model.py):",
        "#  * containment: the union of a body's spheres contains that body's",
        "#    collision geometry (capsules: centres on the axis at most",
        f"#    {SPACING_FACTOR} r apart, radius sqrt(r^2 + (s/2)^2); boxes: one sphere",
        "#    per grid cell, radius = half the cell diagonal);",
        "#  * density: on every body the overlap graph (edge when |c_i - c_j| <= r_i + r_j)",
        "#    is connected, so no gap between neighbouring spheres at all, in particular",
        "#    none that a cylinder of radius >= 2 cm could pass through",
        "#    (that would need |c_i - c_j| >= r_i + r_j + 0.04).",
        "control_points:",
    ]
    for side, arm in (("r", "right"), ("l", "left")):
        bodies = [(link_name(i, side), LINK_SHAPES[i]) for i in range(1, 8)]
        bodies.append((f"gripper_{side}_base", GRIPPER_SHAPES))
        bodies.append((f"gripper_{side}_finger_r", FINGER_SHAPES))
        bodies.append((f"gripper_{side}_finger_l", FINGER_SHAPES))
        for body, shapes in bodies:
            for shape in shapes:
                for c, R in cover_shape(shape):
                    p = ", ".join(f"{x:.5f}" for x in c)
                    lines.append(
                        f"  - {{body: {body}, p_BC: [{p}], radius: {math.ceil(R * 1e5) / 1e5:.5f},"
                        f" arm: {arm}}}"
                    )
    return "\n".join(lines) + "\n"


def main() -> None:
    """Write yumi.urdf and control_points.yaml next to this script."""
    (HERE / "yumi.urdf").write_text(make_urdf())
    (HERE / "control_points.yaml").write_text(make_control_points())
    print(f"wrote {HERE / 'yumi.urdf'} and {HERE / 'control_points.yaml'}")


if __name__ == "__main__":
    main()
