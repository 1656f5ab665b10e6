"""The Drake layer: task maps from a MultibodyPlant, RMP LeafSystems, combiner, builder.

Import from the submodules: :mod:`rmp_drake.drake.builder` (``RmpFlowBuilder``),
:mod:`rmp_drake.drake.systems`, :mod:`rmp_drake.drake.kinematics`,
:mod:`rmp_drake.drake.drive`, :mod:`rmp_drake.drake.obstacle_distance`.
"""
