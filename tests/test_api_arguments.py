"""API arguments checked at the call that receives them, naming the argument and the
obstacle or point: the mistake is reported where it is made, not inside ``build`` or the
first control step, and a refused call registers nothing."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from drake_models import arm_control_points, make_arm_plant
from pydrake.geometry import Box, Capsule, Cylinder, Sphere
from pydrake.math import RigidTransform, RotationMatrix

from rmp_drake import ControlPoint, RmpFlowBuilder
from rmp_drake.geometry.limits import MAX_LENGTH
from rmp_drake.systems.finite_checks import MAX_STATE_MAGNITUDE, state_in_range


@pytest.fixture(scope="module")
def arm():
    _, plant, scene_graph = make_arm_plant()
    return plant, scene_graph


def _builder(plant) -> RmpFlowBuilder:
    rmp = RmpFlowBuilder(plant)
    rmp.add_control_points(arm_control_points())
    return rmp


@pytest.mark.parametrize("plant", [None, "plant", 3.0])
def test_the_builder_needs_a_plant(plant):
    with pytest.raises(TypeError, match=r"RmpFlowBuilder: plant must be a pydrake MultibodyPlant"):
        RmpFlowBuilder(plant)


@pytest.mark.parametrize("rcond", [math.nan, math.inf, -1e-12, 1.0, 2.0])
def test_rcond_is_a_cut_off_in_0_1(arm, rcond):
    with pytest.raises(ValueError, match=r"rcond must be a finite number in \[0, 1\)"):
        RmpFlowBuilder(arm[0], rcond=rcond)


@pytest.mark.parametrize("rcond", ["1e-12", None, True])
def test_rcond_is_a_number(arm, rcond):
    with pytest.raises(TypeError, match="rcond must be a number"):
        RmpFlowBuilder(arm[0], rcond=rcond)


def test_self_collision_needs_a_scene_graph(arm):
    plant, scene_graph = arm
    rmp = _builder(plant)
    with pytest.raises(TypeError, match=r"add_self_collision: scene_graph must be .* got str"):
        rmp.add_self_collision("scene_graph")
    with pytest.raises(ValueError, match=r"add_self_collision: q0 must be 7 finite values"):
        rmp.add_self_collision(scene_graph, q0=[np.nan] * 7)
    with pytest.raises(ValueError, match="samples must be an integer >= 0"):
        rmp.add_self_collision(scene_graph, samples=-1)
    rmp.add_self_collision(scene_graph)  # nothing was registered by the refused calls


@pytest.mark.parametrize(
    ("pose", "message"),
    [
        (
            RigidTransform([np.nan, 0.0, 0.0]),
            r"obstacle 'ball': X_WO's translation\[0\] must be finite",
        ),
        (
            RigidTransform([0.0, 1e308, 0.0]),
            r"obstacle 'ball': X_WO's translation\[1\] is 1e\+308 m",
        ),
        (
            RigidTransform(RotationMatrix(np.full((3, 3), np.nan)), [0.0, 0.0, 0.0]),
            r"obstacle 'ball': X_WO's rotation is not finite",
        ),
    ],
)
def test_an_obstacle_pose_is_checked_when_it_is_added(arm, pose, message):
    rmp = _builder(arm[0])
    with pytest.raises(ValueError, match=message):
        rmp.add_obstacle("ball", Sphere(0.1), pose)
    assert rmp.task_maps.obstacles == []  # nothing registered
    rmp.add_obstacle("ball", Sphere(0.1), RigidTransform([0.5, 0.0, 0.3]))  # the name is free


@pytest.mark.parametrize(
    ("shape", "what"),
    [
        (Sphere(1e308), "Sphere's radius is 1e+308 m"),
        (Capsule(0.1, 1e300), "Capsule's length is 1e+300 m"),
        (Cylinder(1e200, 0.1), "Cylinder's radius is 1e+200 m"),
        (Box(0.1, 1e250, 0.1), "Box's depth is 1e+250 m"),
    ],
)
def test_an_obstacle_size_is_a_length(arm, shape, what):
    rmp = _builder(arm[0])
    message = rf"obstacle 'huge': the {re.escape(what)}, beyond .* 1000 m"
    with pytest.raises(ValueError, match=message):
        rmp.add_obstacle("huge", shape, RigidTransform([0.5, 0.0, 0.3]))
    assert rmp.task_maps.obstacles == []


def test_an_obstacle_needs_a_name(arm):
    with pytest.raises(TypeError, match="add_obstacle: name must be a non-empty str"):
        _builder(arm[0]).add_obstacle(None, Sphere(0.1))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(radius=1e308), r"ControlPoint on 'arm_link0': radius is 1e\+308 m, beyond"),
        (dict(radius=MAX_LENGTH * 1.5), r"radius is 1500 m"),
        (dict(p_BC=(0.0, 1e300, 0.0)), r"ControlPoint on 'arm_link0': p_BC\[1\] is 1e\+300 m"),
    ],
)
def test_a_control_point_is_a_sphere_of_a_length(kwargs, message):
    args = dict(body="arm_link0", p_BC=(0.0, 0.0, 0.0), radius=0.04) | kwargs
    with pytest.raises(ValueError, match=message):
        ControlPoint(**args)


@pytest.mark.parametrize("method", ["add_position_target", "add_pose_target"])
@pytest.mark.parametrize("frame", ["world", "arm_joint0_parent"])
def test_a_target_on_a_frame_fixed_to_the_world_is_refused(arm, method, frame):
    rmp = _builder(arm[0])
    with pytest.raises(ValueError, match=rf"target 'goal': frame '{frame}' is fixed to the world"):
        getattr(rmp, method)("goal", frame)
    getattr(rmp, method)("goal", "arm_tool")  # the name is still free


def _controller(plant):
    rmp = _builder(plant)
    rmp.add_position_target("goal", "arm_tool")
    rmp.add_obstacle("ball", Sphere(0.05), RigidTransform([0.35, 0.1, 0.3]))
    rmp.add_damping()
    diagram = rmp.build()
    context = diagram.CreateDefaultContext()
    diagram.GetInputPort("p_WT_goal").FixValue(context, np.array([0.3, 0.2, 0.4]))
    return diagram, context


# numpy warns that the one dot product of the bound check overflowed (for 1e308): the
# check then finds the entry and raises.
@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.parametrize(("index", "value"), [(7, 1e308), (7, 1e300), (3, 2e6), (9, -1e7)])
def test_a_huge_state_is_blamed_on_the_state_port(arm, index, value):
    diagram, context = _controller(arm[0])
    x = np.zeros(14)
    x[index] = value
    diagram.GetInputPort("state").FixValue(context, x)
    with pytest.raises(RuntimeError) as error:
        diagram.GetOutputPort("desired_acceleration").Eval(context)
    assert str(error.value).startswith(
        f"RmpKinematics: input port 'state' gave state[{index}] = {value:g}, beyond"
    )


def test_a_state_within_the_bound_runs(arm):
    diagram, context = _controller(arm[0])
    x = np.zeros(14)
    x[7:] = 0.9 * MAX_STATE_MAGNITUDE / 10  # large but in range: no error from the bound
    diagram.GetInputPort("state").FixValue(context, x)
    qdd = diagram.GetOutputPort("desired_acceleration").Eval(context)
    assert np.all(np.isfinite(qdd))


def test_state_in_range_is_the_entrywise_bound():
    rng = np.random.default_rng(3)
    for _ in range(200):
        x = rng.normal(size=28) * 10.0 ** rng.uniform(-3, 9, size=28)
        expected = bool(np.all(np.abs(x) <= MAX_STATE_MAGNITUDE))
        assert state_in_range(x) == expected
    # Every entry at the bound: the dot product exceeds MAX² but no entry does.
    assert state_in_range(np.full(28, MAX_STATE_MAGNITUDE))
    assert not state_in_range(np.array([0.0, np.nan]))
