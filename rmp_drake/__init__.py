"""rmp_drake: RMPflow (Riemannian Motion Policies on an RMP-tree) in Drake's systems framework.

Layers:
    rmp_drake.core: pure numpy: RMP algebra, GDS curvature terms, leaf policies.
    rmp_drake.drake: task maps from a MultibodyPlant, LeafSystems, combiner, builder.
    rmp_drake.cli: the ``rmp-drake`` command.
"""

__version__ = "0.1.0"
