"""The Drake layer: task maps from a MultibodyPlant, RMP LeafSystems, combiner, builder.

The names below are importable from here (and the main ones from :mod:`rmp_drake`);
each is defined in one submodule: :mod:`~rmp_drake.drake.builder` (``RmpFlowBuilder``),
:mod:`~rmp_drake.drake.control_point`, the systems (:mod:`~rmp_drake.drake.systems`:
:mod:`~rmp_drake.drake.kinematics_system`, :mod:`~rmp_drake.drake.leaf_system`,
:mod:`~rmp_drake.drake.combiner`), :mod:`~rmp_drake.drake.kinematics`,
:mod:`~rmp_drake.drake.task_space`, :mod:`~rmp_drake.drake.drive`,
:mod:`~rmp_drake.drake.dynamics` (Appendix C), :mod:`~rmp_drake.drake.defaults`,
:mod:`~rmp_drake.drake.obstacle_distance`, and for obstacles seen by cameras
:mod:`~rmp_drake.drake.perception`, :mod:`~rmp_drake.drake.voxel_map`,
:mod:`~rmp_drake.drake.distance_field`. They are imported on first use.
"""

from rmp_drake._exports import lazy_exports

#: Exported name -> the module defining it.
EXPORTS = {
    "RmpFlowBuilder": "rmp_drake.drake.builder",
    "ControlPoint": "rmp_drake.drake.control_point",
    "Obstacle": "rmp_drake.drake.kinematics",
    "PlantTaskMaps": "rmp_drake.drake.kinematics",
    "TaskSpaceBatch": "rmp_drake.drake.task_space",
    "RmpKinematics": "rmp_drake.drake.kinematics_system",
    "RmpLeafSystem": "rmp_drake.drake.leaf_system",
    "PullbackCombiner": "rmp_drake.drake.combiner",
    "LeafGroup": "rmp_drake.drake.leaf_system",
    "RootRmp": "rmp_drake.drake.combiner",
    "TaskSpaceRmp": "rmp_drake.drake.leaf_system",
    "KinematicIntegrator": "rmp_drake.drake.drive",
    "add_kinematic_drive": "rmp_drake.drake.drive",
    "add_computed_torque_drive": "rmp_drake.drake.drive",
    "RigidBodyDynamicsCheck": "rmp_drake.drake.dynamics",
    "check_rigid_body_dynamics": "rmp_drake.drake.dynamics",
    "default_attractor": "rmp_drake.drake.defaults",
    "default_axis_attractor": "rmp_drake.drake.defaults",
    "default_collision": "rmp_drake.drake.defaults",
    "DepthCameraSpec": "rmp_drake.drake.perception",
    "MapperConfig": "rmp_drake.drake.perception",
    "VoxelMapper": "rmp_drake.drake.perception",
    "add_depth_cameras": "rmp_drake.drake.perception",
    "add_perception": "rmp_drake.drake.perception",
    "body_labels": "rmp_drake.drake.perception",
    "look_at": "rmp_drake.drake.perception",
    "PinholeCamera": "rmp_drake.drake.voxel_map",
    "VoxelMap": "rmp_drake.drake.voxel_map",
    "PointSetDistance": "rmp_drake.drake.distance_field",
    "GridDistance": "rmp_drake.drake.distance_field",
}
__all__ = sorted(EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, EXPORTS, globals())
