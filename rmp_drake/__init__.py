"""rmp_drake: RMPflow (Riemannian Motion Policies on an RMP-tree) in Drake's systems framework.

Import surface:

- ``rmp_drake``: the names a Drake user builds a controller with, e.g.
  ``from rmp_drake import RmpFlowBuilder, ControlPoint, add_kinematic_drive``
  (each imported from its module on first use, so ``import rmp_drake`` is cheap).
- ``rmp_drake.core``: the pure-numpy RMP algebra (``Rmp``, ``RmpRoot``, task maps,
  ``resolve``, GDS helpers); it never imports pydrake.
- ``rmp_drake.core.leaves``: every leaf policy (``AttractorRmp``, ``CollisionRmp``, ...).

Layers, each importing only the ones above it in this list (docs/architecture.md):

    core          pure numpy: RMP algebra, GDS curvature terms, leaf policies
    geometry      point-shape, shape-shape and point-set distances
    kinematics    task spaces from a MultibodyPlant
    systems       the LeafSystems: kinematics, one per leaf kind, combiner, drives
    builder       RmpFlowBuilder: a controller Diagram from declarations
    perception, evaluation, visualization, scenario
    yumi          the ABB YuMi: its model and RMP-tree
    simulation    running a scenario: build, simulate, check, report
    benchmark     the Appendix E benchmark
    section51, cli
"""

from rmp_drake._exports import lazy_exports

__version__ = "0.1.0"

#: The names of the Drake layer importable from here: name -> the module defining it.
_EXPORTS = {
    "ControlPoint": "rmp_drake.kinematics.control_point",
    "Obstacle": "rmp_drake.kinematics.registrations",
    "PlantTaskMaps": "rmp_drake.kinematics.task_maps",
    "TaskSpaceBatch": "rmp_drake.kinematics.task_space",
    "RmpKinematics": "rmp_drake.systems.kinematics_system",
    "RmpLeafSystem": "rmp_drake.systems.leaf_system",
    "LeafGroup": "rmp_drake.systems.leaf_system",
    "TaskSpaceRmp": "rmp_drake.systems.leaf_system",
    "PullbackCombiner": "rmp_drake.systems.combiner",
    "RootSolution": "rmp_drake.core.tree",
    "KinematicIntegrator": "rmp_drake.systems.drive",
    "add_kinematic_drive": "rmp_drake.systems.drive",
    "add_computed_torque_drive": "rmp_drake.systems.drive",
    "RmpFlowBuilder": "rmp_drake.builder.rmpflow_builder",
    "default_attractor": "rmp_drake.builder.defaults",
    "default_axis_attractor": "rmp_drake.builder.defaults",
    "default_collision": "rmp_drake.builder.defaults",
    "RigidBodyDynamicsCheck": "rmp_drake.evaluation.dynamics",
    "check_rigid_body_dynamics": "rmp_drake.evaluation.dynamics",
    "DepthCameraSpec": "rmp_drake.perception.voxel_mapper",
    "MapperConfig": "rmp_drake.perception.voxel_mapper",
    "VoxelMapper": "rmp_drake.perception.voxel_mapper",
    "add_depth_cameras": "rmp_drake.perception.voxel_mapper",
    "add_perception": "rmp_drake.perception.voxel_mapper",
    "body_labels": "rmp_drake.perception.voxel_mapper",
    "look_at": "rmp_drake.perception.voxel_mapper",
    "PinholeCamera": "rmp_drake.geometry.voxel_map",
    "VoxelMap": "rmp_drake.geometry.voxel_map",
    "PointSetDistance": "rmp_drake.geometry.point_set_distance",
    "GridDistance": "rmp_drake.geometry.point_set_distance",
}
__all__ = ["__version__", *sorted(_EXPORTS)]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
