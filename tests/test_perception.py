"""Obstacles seen through depth cameras: VTK rendered headless, fused by the VoxelMapper,
avoided by a controller that is given no obstacle geometry."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from drake_models import OBSTACLES, arm_control_points, make_arm_plant
from pydrake.geometry import (
    Box,
    Cylinder,
    FramePoseVector,
    GeometryFrame,
    GeometryInstance,
    PerceptionProperties,
    RenderLabel,
    SceneGraph,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from rmp_drake.builder.rmpflow_builder import RmpFlowBuilder
from rmp_drake.geometry.obstacle_set import ObstacleSet
from rmp_drake.geometry.point_set_distance import PointSetDistance
from rmp_drake.geometry.shapes import from_drake_shape
from rmp_drake.perception.voxel_mapper import (
    REPRESENTATIONS,
    DepthCameraSpec,
    MapperConfig,
    add_perception,
    body_labels,
    look_at,
)
from rmp_drake.scenario.io import load_scenario
from rmp_drake.scenario.model import PERCEPTION_REPRESENTATIONS
from rmp_drake.simulation.perception import (
    add_yumi_perception,
    yumi_robot_labels,
)
from rmp_drake.systems.drive import add_computed_torque_drive
from rmp_drake.yumi.model import add_yumi_with_scene

SCENARIOS = Path(__file__).resolve().parents[1] / "sims" / "scenarios"


def _truth(shapes_and_poses) -> ObstacleSet:
    shapes = [from_drake_shape(s) for s, _ in shapes_and_poses]
    p = np.array([p for _, p in shapes_and_poses], dtype=float)
    return ObstacleSet(shapes, np.tile(np.eye(3), (len(shapes), 1, 1)), p)


@pytest.fixture(scope="module")
def yumi_perceived():
    """The perception scenario at q0: its five cameras rendered at t = 0 and 0.1 s."""
    scenario = load_scenario(SCENARIOS / "perception.yaml")
    builder = DiagramBuilder()
    plant, scene_graph = add_yumi_with_scene(builder, scenario)
    mapper = add_yumi_perception(builder, plant, scene_graph, scenario)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.11)  # (an event at the end time of AdvanceTo waits for the next)
    truth = _truth(
        [(Cylinder(c.radius, c.length), c.p_WC) for c in scenario.obstacles]
        + [(Box(*scenario.table.size), scenario.table.p_WB)]
    )
    context = mapper.GetMyContextFromRoot(simulator.get_context())
    return scenario, plant, scene_graph, mapper, context, truth


def test_fused_points_lie_on_the_true_obstacle_surfaces(yumi_perceived):
    scenario, _, _, mapper, context, truth = yumi_perceived
    voxel = scenario.perception.voxel_size
    # One update at initialization (every camera) and one at 1/rate = 0.1 s.
    assert [t.time for t in mapper.times] == [0.0, 0.1]
    voxel_map = mapper.voxel_map(context)
    phi = truth.distance(voxel_map.points).phi
    # Every fused point (a voxel's mean point) within one voxel of a true surface; in fact
    # within 5 mm (means of surface points, the surface's sagitta over a voxel, and the
    # renderer's tessellation of the cylinders).
    assert np.all(np.abs(phi).min(axis=1) <= 0.5 * voxel)
    # Every obstacle is seen: cylinders (tens of cm² of surface) and the table.
    nearest = np.abs(phi).argmin(axis=1)
    assert np.all(np.bincount(nearest, minlength=phi.shape[1]) >= 100)
    # The raw points of each camera: on the surfaces to 0.2 mm (the renderer's cylinder
    # tessellation; 0 for the table), with Drake's pixel-centre convention.
    for frame in mapper.frames(context, [c.name for c in scenario.perception.cameras]):
        points = frame.camera.points(frame.depth, frame.obstacle)
        assert np.abs(truth.distance(points).phi).min(axis=1).max() < 2e-4


def test_robot_points_are_removed_by_their_render_labels(yumi_perceived):
    scenario, plant, scene_graph, mapper, context, truth = yumi_perceived
    labels = yumi_robot_labels(plant, scene_graph)
    assert len(labels) >= 20  # every link, gripper and finger body with visual geometry
    for frame in mapper.frames(context, ["head", "low_right"]):
        every = frame.camera.points(frame.depth)  # no label filter
        far = np.abs(truth.distance(every).phi).min(axis=1) > 0.02
        # Without the filter the robot's own points are there (thousands in view) ...
        assert far.sum() > 500
        # ... and they are exactly the pixels the labels mark as robot.
        robot = frame.camera.points(frame.depth, ~frame.obstacle)
        assert robot.shape[0] >= far.sum()
        assert np.abs(truth.distance(robot).phi).min(axis=1).min() > 0.005


def _sphere_on_a_frame(scene_graph: SceneGraph, radius: float):
    """A sphere (perception role, label 7) on a frame of its own geometry source."""
    source = scene_graph.RegisterSource("mover")
    frame = scene_graph.RegisterFrame(source, GeometryFrame("mover"))
    geometry = GeometryInstance(RigidTransform(), Sphere(radius), "ball")
    properties = PerceptionProperties()
    properties.AddProperty("label", "id", RenderLabel(7))
    geometry.set_perception_properties(properties)
    scene_graph.RegisterGeometry(source, frame, geometry)
    return source, frame


def test_an_obstacle_that_moves_is_mapped_where_it_is_and_cleared_where_it_was():
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    floor = GeometryInstance(RigidTransform([0.4, 0.0, -0.05]), Box(1.5, 1.5, 0.1), "floor")
    properties = PerceptionProperties()
    properties.AddProperty("label", "id", RenderLabel(1))
    floor.set_perception_properties(properties)
    scene_graph.RegisterAnchoredGeometry(scene_graph.RegisterSource("scene"), floor)
    source, frame = _sphere_on_a_frame(scene_graph, 0.05)
    cameras = [
        DepthCameraSpec("a", look_at([1.2, -0.4, 0.7], [0.4, 0.0, 0.1]), 96, 72, rate=10.0),
        DepthCameraSpec("b", look_at([1.2, 0.4, 0.7], [0.4, 0.0, 0.1]), 96, 72, rate=20.0),
    ]
    mapper = add_perception(builder, scene_graph, cameras, robot_labels=[])
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    pose_port = scene_graph.get_source_pose_port(source)
    A, B = np.array([0.4, 0.15, 0.15]), np.array([0.4, -0.15, 0.15])

    def place(p):
        poses = FramePoseVector()
        poses.set_value(frame, RigidTransform(p))
        pose_port.FixValue(scene_graph.GetMyContextFromRoot(root), poses)

    def near(centre):
        points = mapper.voxel_map(mapper.GetMyContextFromRoot(root)).points
        return int(np.sum(np.abs(np.linalg.norm(points - centre, axis=1) - 0.05) < 0.01))

    place(A)
    simulator.Initialize()
    assert near(A) > 20 and near(B) == 0
    place(B)
    simulator.AdvanceTo(0.06)  # camera b (20 Hz) sees B, and through A once
    assert near(B) > 10 and near(A) > 0
    simulator.AdvanceTo(0.11)  # both cameras: the second see-through of A
    assert near(A) == 0 and near(B) > 20
    # Camera a renders at 10 Hz, b at 20 Hz; each frame once (at 0.1 s, two events).
    assert [t.cameras for t in mapper.times] == [("a", "b"), ("b",), ("a",), ("b",)]
    # Simultaneous events accumulate: the voxels hit at 0.1 s are both cameras' hits.
    context = mapper.GetMyContextFromRoot(root)
    voxel_map = mapper.voxel_map(context)
    hits = [
        voxel_map.voxel_index(f.camera.points(f.depth, f.obstacle))
        for f in mapper.frames(context, ["a", "b"])
    ]
    union = np.unique(np.concatenate(hits))
    np.testing.assert_array_equal(voxel_map.keys[voxel_map.last_hit == 0.1], union[union >= 0])
    assert all(np.setdiff1d(union, h).size > 0 for h in hits)  # neither camera sees all


def test_mapper_configuration_errors_are_named():
    assert REPRESENTATIONS == PERCEPTION_REPRESENTATIONS  # the schema lists the same
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    camera = DepthCameraSpec("a", look_at([1.0, 0.0, 1.0], [0.0, 0.0, 0.0]), 32, 24)
    with pytest.raises(ValueError, match="representation 'voxels'.*'points', 'grid'"):
        add_perception(
            builder, scene_graph, [camera], [], config=MapperConfig(representation="voxels")
        )
    with pytest.raises(ValueError, match="unique"):
        add_perception(builder, scene_graph, [camera, camera], [])
    with pytest.raises(ValueError, match="fov_y"):
        DepthCameraSpec("a", RigidTransform(), fov_y=4.0)
    with pytest.raises(ValueError, match="vertical"):
        look_at([0.0, 0.0, 1.0], [0.0, 0.0, 0.0])


# ---- the controller ----------------------------------------------------------------------

Q0 = np.array([0.0, 0.6, 0.0, 0.8, 0.0, 0.6, 0.0])


def _arm_controller(builder, plant):
    rmp = RmpFlowBuilder(plant)
    rmp.add_position_target("hand", frame="arm_tool")
    rmp.add_control_points(arm_control_points())
    rmp.add_perceived_obstacles()
    rmp.add_joint_limits()
    rmp.add_velocity_limits()
    rmp.add_posture(Q0)
    rmp.add_damping()
    return rmp, rmp.build(builder)


def test_the_perceived_input_must_be_connected_and_gives_one_distance_per_point():
    builder, plant, _ = make_arm_plant()
    rmp, controller = _arm_controller(None, plant)
    context = controller.CreateDefaultContext()
    controller.GetInputPort("state").FixValue(context, np.concatenate([Q0, np.zeros(7)]))
    controller.GetInputPort("p_WT_hand").FixValue(context, np.array([0.3, 0.1, 0.3]))
    with pytest.raises(RuntimeError, match="'perceived_obstacles' has no value; connect"):
        controller.GetOutputPort("desired_acceleration").Eval(context)
    # Points sampled densely on the scene's sphere: the perceived distances approach the
    # analytic ones (what add_obstacle would give) from below, by at most τ log k.
    sphere, p = OBSTACLES["obstacle_sphere"]
    u = np.random.default_rng(0).normal(size=(20000, 3))
    surface = np.asarray(p) + sphere.radius() * u / np.linalg.norm(u, axis=1, keepdims=True)
    field = PointSetDistance(surface, query_radius=1.0)
    controller.GetInputPort("perceived_obstacles").FixValue(context, field)
    qdd = controller.GetOutputPort("desired_acceleration").Eval(context)
    assert np.all(np.isfinite(qdd))
    kinematics = controller.GetSubsystemByName("kinematics")
    spaces = kinematics.GetOutputPort("task_spaces").Eval(kinematics.GetMyContextFromRoot(context))
    points = spaces["point"]
    perceived = spaces["perceived_distance"]
    assert perceived.y.shape == (points.y.shape[0], 1)
    radii = np.array([c.radius for c in rmp.task_maps.control_points])
    true = np.linalg.norm(points.y - p, axis=1) - sphere.radius() - radii
    gap = true - perceived.y[:, 0]
    assert np.all(gap >= -5e-4) and np.all(gap <= field.softmin * np.log(16) + 5e-4)


def test_a_collision_leaf_for_another_number_of_instances_is_refused():
    from rmp_drake.builder.defaults import default_collision

    _, plant, _ = make_arm_plant()
    rmp = RmpFlowBuilder(plant)
    points = arm_control_points()
    rmp.add_control_points(points, leaf=default_collision(np.full(len(points), 0.04), 3))
    rmp.add_perceived_obstacles()
    with pytest.raises(ValueError, match=rf"for {3 * len(points)} instances.*are {len(points)}"):
        rmp.build()


def test_an_arm_seen_only_through_a_camera_reaches_past_an_obstacle_without_touching_it():
    """The README snippet's reach past the sphere (test_readme_snippet), with the obstacles
    seen by one 160x120 camera at 10 Hz instead of given to the controller."""
    period = 0.004
    builder, plant, scene_graph = make_arm_plant(time_step=period)
    rmp, controller = _arm_controller(builder, plant)
    camera = DepthCameraSpec("c", look_at([1.0, 0.6, 0.9], [0.2, 0.0, 0.25]), 160, 120)
    labels = body_labels(
        plant, scene_graph, [plant.GetBodyByName(f"arm_link{i}") for i in range(7)]
    )
    mapper = add_perception(builder, scene_graph, [camera], labels, controller)
    add_computed_torque_drive(builder, plant, controller)
    diagram = builder.Build()
    sphere, p_sphere = OBSTACLES["obstacle_sphere"]
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, Q0)
    p_start = plant.GetFrameByName("arm_tool").CalcPoseInWorld(plant_context).translation()
    u = (np.asarray(p_sphere) - p_start) / np.linalg.norm(np.asarray(p_sphere) - p_start)
    p_target = np.asarray(p_sphere) + 0.12 * u  # straight through the sphere
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), Q0)
    controller.GetInputPort("p_WT_hand").FixValue(
        controller.GetMyContextFromRoot(context), p_target
    )
    query_port = scene_graph.get_query_output_port()
    sg_context = scene_graph.GetMyContextFromRoot(context)
    inspector = scene_graph.model_inspector()
    clearance = np.inf
    for k in range(1, int(3.0 / period) + 1):
        simulator.AdvanceTo(k * period)
        if k % 5:
            continue
        for pair in query_port.Eval(sg_context).ComputeSignedDistancePairwiseClosestPoints(0.05):
            names = inspector.GetName(pair.id_A), inspector.GetName(pair.id_B)
            if sum(n.startswith("obstacle") for n in names) == 1:
                clearance = min(clearance, pair.distance)
    tool = plant.GetFrameByName("arm_tool").CalcPoseInWorld(plant.GetMyContextFromRoot(context))
    assert np.linalg.norm(tool.translation() - p_target) < 0.01
    assert clearance > 0.0
    # Frames at t = 0, 0.1, ..., 2.9 (the one at 3.0 would come with the next step).
    assert [round(t.time, 9) for t in mapper.times] == [round(0.1 * k, 9) for k in range(30)]


def test_voxel_maps_are_shown_in_the_recording_when_they_change():
    from pydrake.geometry import Meshcat, MeshcatParams

    from rmp_drake.geometry.voxel_map import VoxelMap
    from rmp_drake.simulation.perception import (
        PerceptionLog,
        show_voxel_history,
    )

    empty = VoxelMap([0, 0, 0], [1, 1, 1], 0.01)

    def with_keys(keys):
        m = VoxelMap(empty.lower, empty.upper, empty.voxel_size)
        m.keys = np.asarray(keys, dtype=np.int64)
        m.points = m.centers(m.keys)
        return m

    maps = [empty, with_keys(range(100)), with_keys(range(105)), with_keys(range(150))]
    log = PerceptionLog(history=[(0.1 * k, m) for k, m in enumerate(maps)])
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    meshcat.StartRecording()
    # 100 new voxels: shown; 5 more: not (< 20); 45 more than the last shown: shown.
    assert show_voxel_history(meshcat, log, 0.01) == [0.0, 0.1, 0.30000000000000004]
    meshcat.StopRecording()
    assert all(meshcat.HasPath(f"perception/voxels/{k}") for k in range(3))
    assert not meshcat.HasPath("perception/voxels/3")


def test_table_distance_is_the_box_signed_distance():
    from rmp_drake.simulation.perception import table_distance

    scenario = load_scenario(SCENARIOS / "demo.yaml")
    table = _truth([(Box(*scenario.table.size), scenario.table.p_WB)])
    p = np.random.default_rng(0).uniform([-0.6, -0.9, -0.2], [1.1, 0.9, 0.2], (5000, 3))
    np.testing.assert_allclose(table_distance(scenario)(p), table.distance(p).phi[:, 0], atol=1e-12)
