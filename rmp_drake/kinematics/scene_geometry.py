"""SceneGraph geometries in a stable order.

``SceneGraphInspector.GetGeometryIds`` returns an unordered set whose iteration order
follows the process's geometry-id counter, so two identical scenes built in one process
can list their geometries differently. Everything that turns geometries into an ordered
list (the controller's obstacles and their ``obstacle_poses`` order, the self-collision
fixed parts, the clearance checker, the baselines) takes them from here, by name.
"""

from __future__ import annotations

from pydrake.geometry import GeometryId, GeometrySet, Role, SceneGraphInspector


def proximity_geometry_ids(inspector: SceneGraphInspector) -> list[GeometryId]:
    """Every proximity geometry of the scene, in the order of their (unique) names.

    Args:
        inspector: The SceneGraph's model inspector.
    """
    ids = inspector.GetGeometryIds(GeometrySet(inspector.GetAllGeometryIds()), Role.kProximity)
    return sorted(ids, key=inspector.GetName)


__all__ = ["proximity_geometry_ids"]
