"""rmp_drake: RMPflow (Riemannian Motion Policies on an RMP-tree) in Drake's systems framework.

Import surface:

- ``rmp_drake``: the names a Drake user builds a controller with, e.g.
  ``from rmp_drake import RmpFlowBuilder, ControlPoint, add_kinematic_drive``
  (imported from the Drake layer on first use; all of its names: :mod:`rmp_drake.drake`).
- ``rmp_drake.core``: the pure-numpy RMP algebra (``Rmp``, ``RmpRoot``, task maps,
  ``resolve``, GDS helpers); it never imports pydrake.
- ``rmp_drake.core.leaves``: every leaf policy (``AttractorRmp``, ``CollisionRmp``, ...).

Layers:
    rmp_drake.core: pure numpy: RMP algebra, GDS curvature terms, leaf policies.
    rmp_drake.drake: task maps from a MultibodyPlant, LeafSystems, combiner, builder.
    rmp_drake.apps, rmp_drake.cli: the YuMi demo, the baselines, the ``rmp-drake`` command.
"""

from rmp_drake._exports import lazy_exports

__version__ = "0.1.0"

#: The main names of the Drake layer, importable from here too (see :mod:`rmp_drake.drake`).
_EXPORTS = {
    "RmpFlowBuilder": "rmp_drake.drake.builder",
    "ControlPoint": "rmp_drake.drake.control_point",
    "Obstacle": "rmp_drake.drake.kinematics",
    "PlantTaskMaps": "rmp_drake.drake.kinematics",
    "RmpKinematics": "rmp_drake.drake.kinematics_system",
    "RmpLeafSystem": "rmp_drake.drake.leaf_system",
    "PullbackCombiner": "rmp_drake.drake.combiner",
    "RootRmp": "rmp_drake.drake.combiner",
    "KinematicIntegrator": "rmp_drake.drake.drive",
    "add_kinematic_drive": "rmp_drake.drake.drive",
    "add_computed_torque_drive": "rmp_drake.drake.drive",
    "check_rigid_body_dynamics": "rmp_drake.drake.dynamics",
}
__all__ = ["__version__", *sorted(_EXPORTS)]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
