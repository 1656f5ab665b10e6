"""Tests of the YuMi model (models/yumi/yumi.urdf), its loader and its control points.

Reference numbers are typed in from the ABB IRB 14000 kinematic data, independently of the
generator (models/yumi/generate_model.py), so that a generator bug shows here.
"""

import dataclasses
import math
import os

import numpy as np
import pytest
from pydrake.geometry import Box as DrakeBox
from pydrake.geometry import Capsule, Cylinder, Role, Sphere
from pydrake.multibody.plant import MultibodyPlant

from rmp_drake.scenario.model import (
    Box,
    Scenario,
    Target,
)
from rmp_drake.scenario.model import Cylinder as ScenarioCylinder
from rmp_drake.yumi.model import (
    ARMS,
    OBSTACLE_PREFIX,
    TCP_OFFSET,
    YUMI_POSITION_NAMES,
    YUMI_Q0,
    YUMI_VISUAL_RGBA,
    add_scene,
    add_yumi,
    arm_body_names,
    arm_joint_names,
    arm_position_indices,
    arm_q0,
    build_yumi_scene,
    control_points_path,
    is_obstacle_geometry,
    load_control_points,
    models_dir,
    tcp_frame_name,
    yumi_urdf_path,
)

# Spec: main limit table (rad, rad/s), chain order joint_1, 2, 7, 3, 4, 5, 6.
SPEC_LIMITS = {
    "joint_1": (-2.94088, 2.94088, 3.14159),
    "joint_2": (-2.50455, 0.75922, 3.14159),
    "joint_7": (-2.94088, 2.94088, 3.14159),
    "joint_3": (-2.15548, 1.39626, 3.14159),
    "joint_4": (-5.06145, 5.06145, 6.98132),
    "joint_5": (-1.53589, 2.40855, 6.98132),
    "joint_6": (-3.99680, 3.99680, 6.98132),
}
# Spec: reference forward kinematics at q = 0 (world frame, m): (right, left).
SPEC_FK = {
    "yumi_link_1": ((0.0536, -0.0725, 0.5149), (0.0536, 0.0725, 0.5149)),
    "yumi_link_2": ((0.1178, -0.1253, 0.5780), (0.1178, 0.1252, 0.5781)),
    "yumi_link_3": ((0.2756, -0.1658, 0.6431), (0.2756, 0.1658, 0.6431)),
    "yumi_link_4": ((0.3636, -0.1668, 0.6576), (0.3636, 0.1669, 0.6574)),
    "yumi_link_5": ((0.4905, -0.0787, 0.5880), (0.4906, 0.0792, 0.5874)),
    "yumi_link_6": ((0.5259, -0.0072, 0.5213), (0.5260, 0.0080, 0.5204)),
    "yumi_link_7": ((0.5645, 0.0015, 0.5184), (0.5646, -0.0006, 0.5174)),
    "gripper_base": ((0.5685, 0.0059, 0.5146), (0.5686, -0.0050, 0.5136)),
}


def _fk_body(name: str, side: str) -> str:
    return f"gripper_{side}_base" if name == "gripper_base" else f"{name}_{side}"


@pytest.fixture(scope="module")
def scene():
    return build_yumi_scene()


@pytest.fixture(scope="module")
def points():
    return load_control_points()


def _query(scene, q):
    context = scene.diagram.CreateDefaultContext()
    scene.plant.SetPositions(scene.plant.GetMyMutableContextFromRoot(context), q)
    sg_context = scene.scene_graph.GetMyContextFromRoot(context)
    return scene.scene_graph.get_query_output_port().Eval(sg_context), context


# ----------------------------------------------------------------------------
# Model file and loader.


def test_model_file_is_self_contained():
    text = yumi_urdf_path().read_text()
    assert "package://" not in text and "http" not in text.replace("http://drake.mit.edu", "")
    assert "<mesh" not in text  # primitives only, nothing to fetch
    assert yumi_urdf_path().parent.parent == models_dir()
    assert control_points_path().is_file()


def test_parses_with_14_joints_and_actuators(scene):
    plant = scene.plant
    assert plant.num_positions() == 14
    assert plant.num_velocities() == 14
    assert plant.num_actuators() == 14
    names = plant.GetPositionNames(scene.model, always_add_suffix=False)
    assert tuple(names) == YUMI_POSITION_NAMES
    assert names[:7] == arm_joint_names("right") and names[7:] == arm_joint_names("left")
    for arm in ARMS:
        assert arm_position_indices(plant, arm) == list(
            range(7 * ARMS.index(arm), 7 * ARMS.index(arm) + 7)
        )


def test_add_yumi_into_fresh_plant_welds_base():
    plant = MultibodyPlant(0.0)
    model = add_yumi(plant)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    X = plant.GetFrameByName("yumi_base_link", model).CalcPoseInWorld(context)
    np.testing.assert_allclose(X.translation(), [0, 0, 0.1], atol=1e-12)
    np.testing.assert_allclose(X.rotation().matrix(), np.eye(3), atol=1e-12)
    assert plant.num_positions() == 14  # welded: no floating base


@pytest.mark.parametrize("arm", ARMS)
def test_joint_limits_match_spec(scene, arm):
    plant = scene.plant
    for name in arm_joint_names(arm):
        joint = plant.GetJointByName(name)
        lo, hi, vmax = SPEC_LIMITS[name[:-2]]
        assert joint.position_lower_limits()[0] == pytest.approx(lo, abs=1e-9), name
        assert joint.position_upper_limits()[0] == pytest.approx(hi, abs=1e-9), name
        assert joint.velocity_lower_limits()[0] == pytest.approx(-vmax, abs=1e-9), name
        assert joint.velocity_upper_limits()[0] == pytest.approx(vmax, abs=1e-9), name
        np.testing.assert_allclose(joint.revolute_axis(), [0, 0, 1])


def test_fk_at_zero_matches_spec_table(scene):
    plant = scene.plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, np.zeros(14))
    worst = 0.0
    for name, (right, left) in SPEC_FK.items():
        for side, ref in (("r", right), ("l", left)):
            p = plant.GetBodyByName(_fk_body(name, side)).EvalPoseInWorld(context).translation()
            err = float(np.max(np.abs(p - ref)))
            worst = max(worst, err)
            # The kinematic data are rounded to 0.1 mm; 1 mm is the acceptance tolerance.
            assert err < 1e-3, (name, side, p, ref)
    assert worst < 2e-4  # measured 5e-5: only the table's rounding


def test_tcp_frame_between_fingertips(scene):
    plant = scene.plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, YUMI_Q0)
    for arm in ARMS:
        s = "r" if arm == "right" else "l"
        X_WG = plant.GetBodyByName(f"gripper_{s}_base").EvalPoseInWorld(context)
        X_WT = plant.GetFrameByName(tcp_frame_name(arm)).CalcPoseInWorld(context)
        X_GT = X_WG.inverse() @ X_WT
        np.testing.assert_allclose(X_GT.translation(), [0, 0, TCP_OFFSET], atol=1e-12)
        np.testing.assert_allclose(X_GT.rotation().matrix(), np.eye(3), atol=1e-12)
        # Midway between the two fingers' collision boxes, 1 cm inside their tips.
        centres = []
        tips = []
        inspector = scene.scene_graph.model_inspector()
        for finger in ("finger_r", "finger_l"):
            body = plant.GetBodyByName(f"gripper_{s}_{finger}")
            (gid,) = plant.GetCollisionGeometriesForBody(body)
            X_WF = body.EvalPoseInWorld(context) @ inspector.GetPoseInFrame(gid)
            p_GF = X_WG.inverse() @ X_WF.translation()
            centres.append(p_GF)
            tips.append(p_GF[2] + inspector.GetShape(gid).height() / 2)
        np.testing.assert_allclose((centres[0] + centres[1]) / 2, [0, 0, centres[0][2]], atol=1e-3)
        assert 0.0 < tips[0] - TCP_OFFSET < 0.02
    with pytest.raises(ValueError, match="right"):
        tcp_frame_name("middle")


def test_total_mass_and_inertias(scene):
    plant = scene.plant
    context = plant.CreateDefaultContext()
    # The real robot weighs about 38 kg (spec); the model distributes 38.0 kg.
    assert plant.CalcTotalMass(context) == pytest.approx(38.0, abs=0.5)
    for arm in ARMS:
        for name in arm_body_names(arm):
            body = plant.GetBodyByName(name)
            assert body.default_mass() > 0
            assert body.CalcSpatialInertiaInBodyFrame(context).IsPhysicallyValid()
    assert plant.GetBodyByName(tcp_frame_name("right")).default_mass() == 0.0


def test_main_colour_matches_constant(scene):
    inspector = scene.scene_graph.model_inspector()
    plant = scene.plant
    colours = []
    for arm in ARMS:
        for i in range(1, 7):
            body = plant.GetBodyByName(f"yumi_link_{i}_{arm[0]}")
            for gid in inspector.GetGeometries(
                plant.GetBodyFrameIdOrThrow(body.index()), Role.kIllustration
            ):
                rgba = inspector.GetIllustrationProperties(gid).GetProperty("phong", "diffuse")
                colours.append(tuple(round(c, 6) for c in (rgba.r(), rgba.g(), rgba.b(), rgba.a())))
    assert colours.count(tuple(YUMI_VISUAL_RGBA)) >= 12  # every link's main shape
    assert all(len(c) == 4 for c in colours)


def test_arm_helpers_and_errors():
    assert arm_joint_names("left")[2] == "joint_7_l"
    assert arm_body_names("right")[0] == "yumi_link_1_r"
    np.testing.assert_array_equal(arm_q0("left"), YUMI_Q0[7:])
    for bad in ("middle", "r", None):
        with pytest.raises(ValueError, match=r"valid arms: \['right', 'left'\]"):
            arm_joint_names(bad)
    with pytest.raises(ValueError, match="valid arms"):
        arm_q0("both")
    with pytest.raises(ValueError, match="valid arms"):
        load_control_points(arm="both")


# ----------------------------------------------------------------------------
# Ready posture.


def test_q0_away_from_limits(scene):
    lo = scene.plant.GetPositionLowerLimits()
    hi = scene.plant.GetPositionUpperLimits()
    margin = np.minimum(YUMI_Q0 - lo, hi - YUMI_Q0) / (hi - lo)
    assert margin.shape == (14,)
    assert margin.min() >= 0.10, margin  # requirement: 10% of the range from each limit


def test_q0_hands_in_front_above_table(scene):
    plant = scene.plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, YUMI_Q0)
    for arm, sign in (("right", -1), ("left", 1)):
        p = plant.GetFrameByName(tcp_frame_name(arm)).CalcPoseInWorld(context).translation()
        assert p[0] > 0.135 + 0.1  # in front of the body's front face (x = 0.135)
        assert 0.2 < p[2] < 0.45  # above the table top (z = 0)
        assert sign * p[1] > 0.1  # on its own side
        # The whole arm is above the table at q0: lowest control sphere.
    world_z = []
    for cp in load_control_points():
        X = plant.GetBodyByName(cp.body).EvalPoseInWorld(context)
        world_z.append((X @ cp.p_BC)[2] - cp.radius)
    assert min(world_z) > 0.2


def test_q0_no_self_collision(scene):
    query, _ = _query(scene, YUMI_Q0)
    pairs = query.ComputeSignedDistancePairwiseClosestPoints(0.5)
    assert len(pairs) > 50  # many unfiltered pairs are actually checked
    d_min = min(p.distance for p in pairs)
    # Designed with >= 4 cm between geometries (measured 0.0419 m).
    assert d_min > 0.03, d_min
    assert not query.ComputePointPairPenetration()


def test_collision_filters_are_not_too_broad(scene):
    """Pairs that can really collide must stay unfiltered (else the q0 test is weak)."""
    inspector = scene.scene_graph.model_inspector()
    plant = scene.plant

    def gid(body):
        (g,) = plant.GetCollisionGeometriesForBody(plant.GetBodyByName(body))
        return g

    body_ids = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("yumi_body"))
    must_check = [
        (gid("yumi_link_1_r"), gid("yumi_link_3_r")),
        (gid("yumi_link_2_r"), gid("yumi_link_4_r")),
        (gid("yumi_link_3_r"), gid("yumi_link_5_r")),
        (gid("yumi_link_4_r"), gid("yumi_link_6_r")),
        (gid("gripper_r_base"), gid("gripper_l_base")),
        (gid("yumi_link_5_r"), gid("yumi_link_5_l")),
        (body_ids[0], gid("gripper_l_base")),
        (body_ids[1], gid("yumi_link_3_l")),
    ]
    for a, b in must_check:
        assert not inspector.CollisionFiltered(a, b), (inspector.GetName(a), inspector.GetName(b))
    # Filtered on purpose: adjacent bodies (Drake) and the compact wrist group.
    assert inspector.CollisionFiltered(gid("yumi_link_1_r"), gid("yumi_link_2_r"))
    assert inspector.CollisionFiltered(gid("yumi_link_5_r"), gid("yumi_link_7_r"))


# ----------------------------------------------------------------------------
# Control points.


def _surface_samples(shape, rng, n=400) -> np.ndarray:
    """Points on a shape's surface, in the geometry frame: random plus extreme points."""
    if isinstance(shape, Sphere):
        v = rng.normal(size=(n, 3))
        return shape.radius() * v / np.linalg.norm(v, axis=1, keepdims=True)
    if isinstance(shape, DrakeBox):
        h = np.array([shape.width(), shape.depth(), shape.height()]) / 2
        pts = rng.uniform(-h, h, size=(n, 3))
        axis = rng.integers(0, 3, size=n)
        pts[np.arange(n), axis] = np.sign(rng.uniform(-1, 1, n)) * h[axis]
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return np.vstack([pts, corners * h])
    if isinstance(shape, Cylinder | Capsule):
        r, L = shape.radius(), shape.length()
        phi = rng.uniform(0, 2 * math.pi, n)
        z = rng.uniform(-L / 2, L / 2, n)
        side = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
        rim = np.column_stack([r * np.cos(phi), r * np.sin(phi), np.sign(z) * L / 2])
        if isinstance(shape, Cylinder):
            rho = r * np.sqrt(rng.uniform(0, 1, n))
            cap = np.column_stack([rho * np.cos(phi), rho * np.sin(phi), np.sign(z) * L / 2])
            return np.vstack([side, rim, cap])
        v = rng.normal(size=(n, 3))
        v = r * v / np.linalg.norm(v, axis=1, keepdims=True)
        ends = v + np.column_stack([np.zeros(n), np.zeros(n), np.sign(v[:, 2]) * L / 2])
        return np.vstack([side, rim, ends])
    raise AssertionError(f"unexpected shape {shape}")


def test_control_points_reference_real_bodies(scene, points):
    plant = scene.plant
    assert len(points) == 44  # 22 per arm
    for cp in points:
        body = plant.GetBodyByName(cp.body)  # raises if missing
        assert len(cp.p_BC) == 3 and 0.01 < cp.radius < 0.08
        assert plant.GetCollisionGeometriesForBody(body)
    by_arm = {arm: load_control_points(arm=arm) for arm in ARMS}
    assert points == by_arm["right"] + by_arm["left"]  # right arm first
    for arm, arm_points in by_arm.items():
        # Every link_1..link_7, the gripper base and both fingers have spheres, on its arm.
        assert {cp.body for cp in arm_points} == set(arm_body_names(arm))
        assert len(arm_points) == 22


def test_control_points_cover_collision_geometry(scene, points):
    """Every surface point of a body's collision geometry lies in its spheres.

    Requirement: within the union of the body's spheres inflated by 1 cm. The
    set is built to *contain* the geometry, so this also checks a 1 mm
    inflation (rounding of the file to 0.01 mm and the sampling are far below).
    """
    plant = scene.plant
    inspector = scene.scene_graph.model_inspector()
    rng = np.random.default_rng(0)
    worst = -math.inf
    for arm in ARMS:
        for name in arm_body_names(arm):
            spheres = [cp for cp in points if cp.body == name]
            centres = np.array([cp.p_BC for cp in spheres])
            radii = np.array([cp.radius for cp in spheres])
            for gid in plant.GetCollisionGeometriesForBody(plant.GetBodyByName(name)):
                X_BG = inspector.GetPoseInFrame(gid)
                pts = _surface_samples(inspector.GetShape(gid), rng)
                p_B = (X_BG.rotation().matrix() @ pts.T).T + X_BG.translation()
                # Excess of each point over the best sphere: |p - c| - r (<= 0 inside).
                excess = np.min(
                    np.linalg.norm(p_B[:, None, :] - centres[None], axis=2) - radii, axis=1
                )
                worst = max(worst, float(excess.max()))
                assert excess.max() <= 0.01, (name, excess.max())
                assert excess.max() <= 0.001, (name, excess.max())
    assert worst <= 0.001


def test_control_points_are_tight(scene, points):
    """Each sphere's centre lies inside its body's collision geometry (no stray spheres)."""
    plant = scene.plant
    query, context = _query(scene, YUMI_Q0)
    plant_context = plant.GetMyContextFromRoot(context)
    for cp in points:
        X_WB = plant.GetBodyByName(cp.body).EvalPoseInWorld(plant_context)
        own = set(plant.GetCollisionGeometriesForBody(plant.GetBodyByName(cp.body)))
        d = [
            r.distance
            for r in query.ComputeSignedDistanceToPoint(X_WB @ cp.p_BC, 0.0)
            if r.id_G in own
        ]
        assert d and min(d) <= 1e-9, (cp.body, cp.p_BC)


def test_control_point_density(points):
    """Density criterion (docs/yumi.md): on every body the overlap graph is connected.

    Edge i-j when |c_i - c_j| <= r_i + r_j (the spheres touch or overlap). A
    connected overlap graph leaves no gap at all between neighbouring spheres,
    which is stronger than the requirement that no cylinder of radius 2 cm can
    pass between neighbours (a gap needs |c_i - c_j| >= r_i + r_j + 2 * 0.02).
    """
    bodies = sorted({cp.body for cp in points})
    for body in bodies:
        spheres = [cp for cp in points if cp.body == body]
        n = len(spheres)
        reached = {0}
        frontier = [0]
        while frontier:
            i = frontier.pop()
            for j in range(n):
                if j not in reached:
                    d = np.linalg.norm(np.subtract(spheres[i].p_BC, spheres[j].p_BC))
                    if d <= spheres[i].radius + spheres[j].radius:
                        reached.add(j)
                        frontier.append(j)
        assert len(reached) == n, body
        for i in range(n):
            if n == 1:
                break
            gaps = [
                np.linalg.norm(np.subtract(spheres[i].p_BC, spheres[j].p_BC))
                - spheres[i].radius
                - spheres[j].radius
                for j in range(n)
                if j != i
            ]
            assert min(gaps) < 2 * 0.02  # the weaker, required criterion
            assert min(gaps) <= 0.0


def test_control_points_chain_across_joints(scene, points):
    """At q0 and q = 0, consecutive bodies' spheres leave no 2 cm-cylinder gap at the joints."""
    plant = scene.plant
    context = plant.CreateDefaultContext()
    for q in (YUMI_Q0, np.zeros(14)):
        plant.SetPositions(context, q)
        for arm in ARMS:
            chain = arm_body_names(arm)[:8]  # link_1 .. link_7, gripper base
            world = {}
            for cp in points:
                X = plant.GetBodyByName(cp.body).EvalPoseInWorld(context)
                world.setdefault(cp.body, []).append((X @ cp.p_BC, cp.radius))
            for a, b in zip(chain[:-1], chain[1:], strict=True):
                gap = min(
                    np.linalg.norm(ca - cb) - ra - rb for ca, ra in world[a] for cb, rb in world[b]
                )
                assert gap < 2 * 0.02, (a, b, gap)


def test_loaded_control_points_are_the_builders_class(scene):
    from rmp_drake import ControlPoint, RmpFlowBuilder

    points = load_control_points()
    assert all(type(p) is ControlPoint for p in points)
    rmp = RmpFlowBuilder(scene.plant)
    rmp.add_control_points(points)
    assert rmp.task_maps.control_points == points


def test_load_control_points_rejects_bad_entries(tmp_path):
    bad = tmp_path / "cp.yaml"
    bad.write_text(
        "control_points:\n  - {body: yumi_link_1_r, p_BC: [0, 0], radius: 0.1, arm: right}\n"
    )
    with pytest.raises(ValueError, match=r"control_points\[0\].p_BC"):
        load_control_points(bad)
    bad.write_text("control_points:\n  - {body: yumi_link_1_r, p_BC: [0, 0, 0], radius: 0.1}\n")
    with pytest.raises(ValueError, match=r"control_points\[0\]"):
        load_control_points(bad)
    bad.write_text(
        "control_points:\n  - {body: yumi_link_1_r, p_BC: [0, .inf, 0], radius: 0.1, arm: right}\n"
    )
    with pytest.raises(ValueError, match=r"control_points\[0\]: ControlPoint .*p_BC\[1\] is inf"):
        load_control_points(bad)


def test_control_point_file_reads_as_with_drakes_yaml_loader():
    from pydrake.common.yaml import yaml_load

    from rmp_drake.yumi.model import (
        _read_yaml,
        control_points_path,
    )

    path = control_points_path()
    assert _read_yaml(path) == yaml_load(filename=str(path))


def test_load_control_points_parses_once_and_rereads_a_changed_file(tmp_path):
    path = tmp_path / "cp.yaml"
    line = "control_points:\n  - {body: yumi_link_1_r, p_BC: [0, 0, %d], radius: 0.1, arm: right}\n"
    path.write_text(line % 1)
    first = load_control_points(path)
    again = load_control_points(path)
    assert first == again and first is not again  # a new list from the cached parse
    with pytest.raises(dataclasses.FrozenInstanceError):  # its points cannot be changed
        again[0].p_BC = (0.0, 0.0, 7.0)
    assert load_control_points(path)[0].p_BC[2] == 1.0
    path.write_text(line % 2)  # the same size: the modification time tells the change
    stat = path.stat()
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))
    assert load_control_points(path)[0].p_BC[2] == 2.0


# ----------------------------------------------------------------------------
# Scene loader.


def test_add_scene_registers_named_obstacles():
    scenario = Scenario(
        name="t",
        seed=0,
        table=Box("table", [0.25, 0, -0.025], [1.4, 1.4, 0.05]),
        obstacles=[ScenarioCylinder("c0", [0.5, 0.1, 0.2], 0.04, 0.4)],
        targets=[Target("t0", "right", [0.6, -0.2, 0.3])],
        q0=list(YUMI_Q0),
    )
    s = build_yumi_scene(scenario)
    assert set(s.obstacle_ids) == {OBSTACLE_PREFIX + "table", OBSTACLE_PREFIX + "c0"}
    inspector = s.scene_graph.model_inspector()
    for name, gid in s.obstacle_ids.items():
        assert inspector.GetName(gid) == name and is_obstacle_geometry(inspector, gid)
        assert inspector.GetFrameId(gid) == inspector.world_frame_id()
    X = inspector.GetPoseInFrame(s.obstacle_ids[OBSTACLE_PREFIX + "c0"])
    np.testing.assert_allclose(X.translation(), [0.5, 0.1, 0.2])
    shape = inspector.GetShape(s.obstacle_ids[OBSTACLE_PREFIX + "c0"])
    assert isinstance(shape, Cylinder) and shape.radius() == 0.04 and shape.length() == 0.4
    robot = s.plant.GetCollisionGeometriesForBody(s.plant.GetBodyByName("yumi_link_4_r"))
    assert not is_obstacle_geometry(inspector, robot[0])
    # Robot-obstacle pairs are checked; the table and the robot's base (both
    # welded to world) are filtered.
    table = s.obstacle_ids[OBSTACLE_PREFIX + "table"]
    assert not inspector.CollisionFiltered(table, robot[0])
    plant = MultibodyPlant(0.0)
    add_yumi(plant)
    with pytest.raises(RuntimeError):
        add_scene(plant, scenario)  # no SceneGraph registered
