"""Robot-against-robot distances of logged YuMi states: arm against arm, arm against torso.

:class:`RobotSelfDistance` measures, with SceneGraph and the collision filters the model
declares, the closest approach between the collision geometry of the right arm and of the
left arm (each arm: its seven links, gripper base and fingers,
:func:`~rmp_drake.yumi.model.arm_body_names`), and between either arm and the torso
(``yumi_body``). A report line calls :func:`arm_distance_line`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from rmp_drake.kinematics.scene_geometry import proximity_geometry_ids
from rmp_drake.scenario.model import Scenario
from rmp_drake.yumi.model import (
    ARMS,
    add_yumi_with_scene,
    arm_body_names,
)

#: The YuMi's torso body (welded to the world).
TORSO_BODY = "yumi_body"
#: Pairs farther apart than this are not computed (m); a distance is at most this.
MAX_DISTANCE = 0.5


@dataclass
class SelfDistances:
    """Per logged state, the closest robot-against-robot approaches (m).

    Attributes:
        arm_to_arm: Right-arm geometry against left-arm geometry, ``(N,)``.
        arm_to_torso: Either arm's geometry against the torso's, ``(N,)``.
        closest_pair: Per state, the geometry names of the closest arm-to-arm pair.
    """

    arm_to_arm: np.ndarray
    arm_to_torso: np.ndarray
    closest_pair: list[tuple[str, str]]

    @property
    def contact(self) -> bool:
        """Whether an arm touched the other arm or the torso (a distance ≤ 0) anywhere."""
        return bool(np.any(self.arm_to_arm <= 0.0) or np.any(self.arm_to_torso <= 0.0))


class RobotSelfDistance:
    """SceneGraph distances between the YuMi's arms and torso at given configurations.

    Args:
        scenario: The scene (its obstacles are ignored here; any scenario of the robot).
    """

    def __init__(self, scenario: Scenario) -> None:
        builder = DiagramBuilder()
        self.plant, self.scene_graph = add_yumi_with_scene(builder, scenario)
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self._plant_context = self.plant.GetMyContextFromRoot(self.context)
        self._sg_context = self.scene_graph.GetMyContextFromRoot(self.context)
        inspector = self.scene_graph.model_inspector()
        plant = self.plant
        part_of = {}
        for label, bodies in [(arm, arm_body_names(arm)) for arm in ARMS] + [
            ("torso", [TORSO_BODY])
        ]:
            for name in bodies:
                for gid in plant.GetCollisionGeometriesForBody(plant.GetBodyByName(name)):
                    part_of[gid] = label
        self._part = {
            gid: part_of[gid] for gid in proximity_geometry_ids(inspector) if gid in part_of
        }
        self._names = {gid: inspector.GetName(gid) for gid in self._part}

    def distances(self, q: np.ndarray) -> SelfDistances:
        """The closest approaches at each configuration.

        Args:
            q: Positions, ``(N, 14)`` (or ``(14,)``).

        Returns:
            The distances (at most :data:`MAX_DISTANCE`).
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        arms = np.full(q.shape[0], MAX_DISTANCE)
        torso = np.full(q.shape[0], MAX_DISTANCE)
        closest: list[tuple[str, str]] = []
        for i, qi in enumerate(q):
            self.plant.SetPositions(self._plant_context, qi)
            query = self.scene_graph.get_query_output_port().Eval(self._sg_context)
            pair_names = ("", "")
            for pair in query.ComputeSignedDistancePairwiseClosestPoints(MAX_DISTANCE):
                a, b = self._part.get(pair.id_A), self._part.get(pair.id_B)
                if a is None or b is None or a == b:
                    continue
                if "torso" in (a, b):
                    torso[i] = min(torso[i], pair.distance)
                elif pair.distance < arms[i]:
                    arms[i] = pair.distance
                    pair_names = (self._names[pair.id_A], self._names[pair.id_B])
            closest.append(pair_names)
        return SelfDistances(arms, torso, closest)


def arm_distance_line(distances: SelfDistances) -> str:
    """The report line: the closest arm-to-arm and arm-to-torso distances of a run."""
    k = int(np.argmin(distances.arm_to_arm))
    a, b = distances.closest_pair[k]
    between = f" ({a} – {b})" if a else ""
    return (
        f"minimum arm-to-arm distance (SceneGraph, every step): "
        f"{1000 * distances.arm_to_arm[k]:.1f} mm{between}; arm-to-torso: "
        f"{1000 * distances.arm_to_torso.min():.1f} mm; robot-robot contact: "
        f"{'YES' if distances.contact else 'none'}"
    )


__all__ = ["RobotSelfDistance", "SelfDistances", "TORSO_BODY", "arm_distance_line"]
