"""Distances between points, shapes and point sets: the geometry the collision leaves see.

No systems here. ``shapes`` holds the closed-form signed distances (with gradients and
Hessians) from points to spheres, capsules, cylinders, boxes and half-spaces;
``obstacle_set`` evaluates many points against many posed shapes at once; ``shape_distance``
(with ``gjk``) is the exact distance between two posed primitives; ``voxel_map`` and
``point_set_distance`` are the perceived world and the distances to it.
"""
