"""The Drake layer: task maps from a MultibodyPlant, LeafSystems, combiner, builder, drives,
and the Appendix C forward-dynamics check (docs/math.md §4)."""

from __future__ import annotations

import numpy as np
import pytest
from drake_models import ARM_DOF, arm_control_points, make_arm_plant
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from rmp_drake.builder.defaults import (
    JOINT_LIMITS,
    POSTURE,
)
from rmp_drake.builder.rmpflow_builder import RmpFlowBuilder
from rmp_drake.core import PrecomputedMap, RmpRoot, TargetOffsetMap, TaskMapValue
from rmp_drake.core.leaves.attractor import AttractorRmp
from rmp_drake.core.leaves.axis import AxisTargetRmp
from rmp_drake.core.leaves.collision import D3CollisionRmp
from rmp_drake.core.leaves.joint_limits import JointLimitRmp
from rmp_drake.core.leaves.posture import (
    DampingRmp,
    PostureRmp,
)
from rmp_drake.evaluation.dynamics import check_rigid_body_dynamics
from rmp_drake.kinematics.control_point import ControlPoint
from rmp_drake.kinematics.task_maps import PlantTaskMaps
from rmp_drake.systems.drive import (
    add_computed_torque_drive,
    add_kinematic_drive,
)

RNG = np.random.default_rng(2024)


def random_state(scale=0.8):
    return scale * RNG.uniform(-1, 1, ARM_DOF), RNG.normal(size=ARM_DOF)


def registered_maps(plant, scene_graph):
    """Task maps of every kind, registered through the builder (obstacles from SceneGraph)."""
    rmp = RmpFlowBuilder(plant)
    maps = rmp.task_maps
    maps.add_frame_origin("arm_tool")
    maps.add_frame_origin("arm_link3")
    for axis in "xyz":
        maps.add_frame_axis("arm_tool", axis)
    maps.add_control_points(arm_control_points())
    rmp.add_obstacles_from_scene_graph(scene_graph, prefix="obstacle")
    maps.add_joints()
    return maps


@pytest.fixture(scope="module")
def arm():
    builder, plant, scene_graph = make_arm_plant()
    return builder, plant, scene_graph


def test_task_map_jacobians_and_bias_match_finite_differences(arm):
    """J = ∂y/∂q and J̇v = d²/dt² y(q + tv) for every kind of space."""
    _, plant, scene_graph = arm
    maps = registered_maps(plant, scene_graph)
    context = plant.CreateDefaultContext()

    def spaces(q, v):
        plant.SetPositions(context, q)
        plant.SetVelocities(context, v)
        return maps.compute(context)

    q, v = random_state()
    exact = spaces(q, v)
    h = 1e-5
    for key, batch in exact.items():
        J_fd = np.stack(
            [
                (spaces(q + h * e, v)[key].y - spaces(q - h * e, v)[key].y) / (2 * h)
                for e in np.eye(ARM_DOF)
            ],
            axis=-1,
        )
        # Central differences with h = 1e-5 on O(1) kinematics: error ~h² ≈ 1e-10 plus
        # rounding ε/h ≈ 1e-11, so 1e-7 is a safe bound.
        np.testing.assert_allclose(batch.J, J_fd, atol=1e-7, err_msg=key)
        # ẏ computed by the map against J v (another product of the same O(1) terms).
        np.testing.assert_allclose(batch.yd, batch.J @ v, atol=1e-12, err_msg=key)
        H = 1e-4
        second = (spaces(q + H * v, v)[key].y - 2 * batch.y + spaces(q - H * v, v)[key].y) / H**2
        # Second difference: truncation ~H²·|y''''| ≈ 1e-7, rounding ε/H² ≈ 2e-8.
        np.testing.assert_allclose(batch.Jdot_v, second, atol=2e-5, err_msg=key)


def test_analytic_distances_agree_with_scene_graph():
    """Control-point distances equal SceneGraph's signed distance (minus radius) to 1e-6."""
    builder, plant, scene_graph = make_arm_plant()
    diagram = builder.Build()
    maps = registered_maps(plant, scene_graph)
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    sg_context = scene_graph.GetMyContextFromRoot(context)
    inspector = scene_graph.model_inspector()
    for _ in range(5):
        q, v = random_state()
        plant.SetPositions(plant_context, q)
        plant.SetVelocities(plant_context, v)
        spaces = maps.compute(plant_context)
        points = maps.control_point_kinematics(plant_context)
        query = scene_graph.get_query_output_port().Eval(sg_context)
        O = len(maps.obstacles)
        for c, p_WC in enumerate(points.y):
            results = query.ComputeSignedDistanceToPoint(p_WC, threshold=np.inf)
            by_name = {inspector.GetName(r.id_G): r.distance for r in results}
            for o, obstacle in enumerate(maps.obstacles):
                expected = by_name[obstacle.name] - maps.control_points[c].radius
                assert abs(spaces["distance"].y[c * O + o, 0] - expected) <= 1e-6


def test_joint_limits_are_read_from_the_plant(arm):
    _, plant, _ = arm
    maps = PlantTaskMaps(plant)
    maps.add_joints()
    lower, upper = maps.joint_limits()
    assert np.array_equal(lower, -2.5 * np.ones(ARM_DOF))
    assert np.array_equal(upper, 2.5 * np.ones(ARM_DOF))


def test_unknown_names_raise_listing_valid_ones(arm):
    _, plant, scene_graph = arm
    rmp = RmpFlowBuilder(plant)
    with pytest.raises(ValueError, match=r"no frame named 'nope'.*arm_tool"):
        rmp.add_position_target("t", "nope")
    with pytest.raises(ValueError, match=r"'no_body'.*valid bodies.*arm_link0"):
        rmp.add_control_points([ControlPoint("no_body", (0, 0, 0), 0.1)])
    with pytest.raises(ValueError, match=r"no 1-DOF joint named 'j'.*arm_joint0"):
        rmp.add_joint_limits(["j"])
    with pytest.raises(ValueError, match=r"proximity geometries.*obstacle_box"):
        rmp.add_obstacles_from_scene_graph(scene_graph, prefix="table")


LEAVES = dict(
    attractor=AttractorRmp(3, gain=2.0, damping=3.0),
    axis=AxisTargetRmp(),
    collision=D3CollisionRmp(influence_radius=0.2, speed_scale=0.5, repulsion=1.0, damping=1.0),
    posture_q0=0.1 * np.ones(ARM_DOF),
)


def build_controller(plant, scene_graph):
    rmp = RmpFlowBuilder(plant)
    rmp.add_pose_target("tool", "arm_tool", leaf=LEAVES["attractor"], axis_leaf=LEAVES["axis"])
    rmp.add_position_target("elbow", "arm_link3", leaf=LEAVES["attractor"])
    rmp.add_control_points(arm_control_points(), leaf=LEAVES["collision"])
    rmp.add_obstacles_from_scene_graph(scene_graph, prefix="obstacle")
    rmp.add_joint_limits(speed_scale=0.2)
    rmp.add_posture(LEAVES["posture_q0"], weight=0.05)
    rmp.add_damping(0.5)
    return rmp, rmp.build()


def test_diagram_equals_pure_core_tree(arm):
    """The diagram's desired_acceleration equals a pure-core tree's q̈ to 1e-10."""
    _, plant, scene_graph = arm
    rmp, controller = build_controller(plant, scene_graph)
    context = controller.CreateDefaultContext()
    X_WT = RigidTransform(RNG.normal(size=3) * 0.1 + [0.2, 0.1, 0.5])
    p_elbow = np.array([0.1, 0.0, 0.4])
    controller.GetInputPort("X_WT_tool").FixValue(context, X_WT)
    controller.GetInputPort("p_WT_elbow").FixValue(context, p_elbow)
    q, v = random_state()
    controller.GetInputPort("state").FixValue(context, np.concatenate([q, v]))
    qdd = controller.GetOutputPort("desired_acceleration").Eval(context)

    # The reference: a core RmpRoot with one node per task space (no batching), its
    # maps holding the same plant kinematics, goals as explicit TargetOffsetMap edges.
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, q)
    plant.SetVelocities(plant_context, v)
    spaces = rmp.task_maps.compute(plant_context)
    root = RmpRoot(ARM_DOF)

    def node(name, key, k):
        s = spaces[key]
        value = TaskMapValue(s.y[k : k + 1], s.J[k : k + 1], s.Jdot_v[k : k + 1])
        return root.add_child(name, PrecomputedMap(value))

    R = X_WT.rotation().matrix()
    node("tool", "origin", 0).add_child(
        "goal", TargetOffsetMap(X_WT.translation()), LEAVES["attractor"]
    )
    node("elbow", "origin", 1).add_child("goal", TargetOffsetMap(p_elbow), LEAVES["attractor"])
    for k, axis in enumerate((0, 2)):
        node(f"axis{k}", "axis", k).add_child("goal", TargetOffsetMap(R[:, axis]), LEAVES["axis"])
    for k in range(spaces["distance"].y.shape[0]):
        node(f"d{k}", "distance", k).policy = LEAVES["collision"]
    lower, upper = rmp.task_maps.joint_limits()
    for k in range(ARM_DOF):
        node(f"j{k}", "joint", k).policy = JointLimitRmp(
            lower[k], upper[k], **{**JOINT_LIMITS, "speed_scale": 0.2}
        )
    node("posture", "configuration", 0).policy = PostureRmp(
        LEAVES["posture_q0"], **{**POSTURE, "weight": 0.05}
    )
    node("damping", "configuration", 0).policy = DampingRmp(0.01 * np.ones(ARM_DOF), damping=0.5)
    reference = root.solve(q, v)
    root_rmp = controller.GetOutputPort("root_rmp").Eval(context)
    # The same tree assembled twice (Drake systems and the core RmpRoot): the same terms
    # summed in other orders, to rounding of the largest entry (1e-12 of it ≈ 4500 ulps,
    # for sums of tens of pullbacks); q̈ to that through the solve.
    M_scale = max(1.0, np.abs(reference.M).max())
    np.testing.assert_allclose(root_rmp.M, reference.M, rtol=0, atol=1e-12 * M_scale)
    np.testing.assert_allclose(qdd, reference.qdd, rtol=0, atol=1e-10 * max(1, np.abs(qdd).max()))


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_state_raises_naming_the_port(arm, bad):
    _, plant, scene_graph = arm
    _, controller = build_controller(plant, scene_graph)
    context = controller.CreateDefaultContext()
    controller.GetInputPort("X_WT_tool").FixValue(context, RigidTransform())
    controller.GetInputPort("p_WT_elbow").FixValue(context, np.zeros(3))
    state = np.zeros(2 * ARM_DOF)
    state[3] = bad
    controller.GetInputPort("state").FixValue(context, state)
    with pytest.raises(RuntimeError, match="input port 'state'"):
        controller.GetOutputPort("desired_acceleration").Eval(context)


def reach(dynamic: bool, time_step: float = 1e-3):
    """Simulates the arm reaching a goal position; returns (tool error, q trajectory)."""
    builder, plant, scene_graph = make_arm_plant(time_step=0.0)
    rmp = RmpFlowBuilder(plant)
    rmp.add_position_target(
        "tool", "arm_tool", leaf=AttractorRmp(3, gain=10.0, damping=7.0, sharpness=10.0)
    )
    rmp.add_control_points(arm_control_points(), leaf=LEAVES["collision"])
    rmp.add_obstacles_from_scene_graph(scene_graph, prefix="obstacle")
    rmp.add_joint_limits(weight=0.01)
    rmp.add_posture(0.2 * np.ones(ARM_DOF), weight=0.01)
    rmp.add_damping(0.5)
    controller = rmp.build(builder)
    goal = np.array([0.15, 0.2, 0.55])
    if dynamic:
        add_computed_torque_drive(builder, plant, controller)
        state_port = plant.get_state_output_port()
    else:
        integrator = add_kinematic_drive(builder, plant, scene_graph, controller, time_step)
        state_port = integrator.GetOutputPort("state")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    controller.GetInputPort("p_WT_tool").FixValue(controller.GetMyContextFromRoot(context), goal)
    q0 = 0.2 * np.ones(ARM_DOF)
    if dynamic:
        plant.SetPositions(plant.GetMyContextFromRoot(context), q0)
    else:
        integrator.set_state(integrator.GetMyContextFromRoot(context), q0)
    simulator.AdvanceTo(4.0)
    x = state_port.Eval(diagram.GetSubsystemContext(state_port.get_system(), context))
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, x[:ARM_DOF])
    p_tool = plant.GetFrameByName("arm_tool").CalcPoseInWorld(plant_context).translation()
    return np.linalg.norm(p_tool - goal), x


def test_kinematic_and_dynamic_drives_reach_the_goal():
    """Both drives reach the goal; with exact computed torque they follow the same path."""
    err_kin, x_kin = reach(dynamic=False)
    err_dyn, x_dyn = reach(dynamic=True)
    assert err_kin < 0.01 and err_dyn < 0.01
    # Exact computed torque makes the plant follow the same q̈ law, so after 4 s both
    # drives are in the same state; they differ only by the 1 ms zero-order hold of the
    # kinematic drive against the plant's error-controlled continuous integration.
    np.testing.assert_allclose(x_kin, x_dyn, atol=1e-2)
    # The continuous kinematic drive integrates the same closed loop as the plant does
    # under exact computed torque: only the two error-controlled integrations differ.
    err_cont, x_cont = reach(dynamic=False, time_step=0.0)
    assert err_cont < 0.01
    np.testing.assert_allclose(x_cont, x_dyn, atol=5e-3)


def test_appendix_c_rmpflow_computes_forward_dynamics(arm):
    """Leaf GDSs = each link's constant spatial inertia in its body frame, plus a gravity
    potential per link, reproduce CalcMassMatrix, CalcBiasTerm and
    CalcGravityGeneralizedForces at random states (docs/math.md §4), through the public
    check rmp_drake.evaluation.dynamics.check_rigid_body_dynamics. 1e-10 relative: both sides
    are the same sums of products of O(1) terms, rounded differently (seen ≤ 2e-14, the
    acceleration through the solve with H; the others ≤ 2e-15)."""
    _, plant, _ = arm
    context = plant.CreateDefaultContext()
    for _ in range(5):
        q, v = random_state(1.5)
        plant.SetPositions(context, q)
        plant.SetVelocities(context, v)
        check = check_rigid_body_dynamics(plant, context)
        assert check.max_error < 1e-10, check.errors
        # The check compares what it says it compares (a wrong tree would show here).
        np.testing.assert_array_equal(check.mass_matrix[1], plant.CalcMassMatrix(context))
        np.testing.assert_array_equal(check.bias[1], plant.CalcBiasTerm(context))
