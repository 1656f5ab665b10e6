"""Task spaces from a MultibodyPlant: control points, frame origins and axes, distances to
obstacles and between control points, joints, with their Jacobians and ``J̇v``.

``task_maps.PlantTaskMaps`` checks the registrations (``registrations.Registrations``; the
control points are ``control_point.ControlPoint``) and computes every kind from one plant
context; ``plan`` precomputes what it evaluates from the registrations;
``distance_kinds``, ``distance_spaces`` and ``active_sets`` are the distance kinds;
``self_collision`` chooses which robot-against-robot distances to watch.
"""
