"""World poses of a plant's bodies for many configurations at once (vectorized kinematics).

:class:`BodyPoseBatch` reads the kinematic tree of a finalized ``MultibodyPlant`` once
(each body's inboard joint: its fixed frames on parent and child, its type and axis) and
then composes ``X_WB = X_WP · X_PF · X_FM(q) · X_MC`` for ``N`` configurations with numpy,
one body after another down the tree, every configuration at once. A Python call per body
instead of a Drake call per body *and* configuration: what checking every logged state of
a long run needs. Revolute, prismatic and weld joints are supported (the fixed-base robots
of this project); anything else raises naming the joint.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex

__all__ = ["BodyPoseBatch", "SUPPORTED_JOINT_TYPES"]

#: Joint types :class:`BodyPoseBatch` composes (Drake's ``Joint.type_name()``).
SUPPORTED_JOINT_TYPES = ("revolute", "prismatic", "weld")


def _rotation_about(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotations ``(N, 3, 3)`` by ``angle (N,)`` about the unit ``axis (3,)`` (Rodrigues)."""
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


class BodyPoseBatch:
    """Batched forward kinematics of a finalized plant: ``X_WB`` for ``N`` configurations.

    Args:
        plant: A finalized ``MultibodyPlant`` whose joints are revolute, prismatic or weld
            (no floating bodies: every body is connected to the world by joints).
        bodies: Names of the bodies wanted (default: every body). Their ancestors are
            composed too.

    Raises:
        ValueError: for an unfinalized plant, an unknown body name (listing the valid
            ones), or an unsupported joint type (naming the joint and listing the types).
    """

    def __init__(self, plant: MultibodyPlant, bodies: list[str] | None = None) -> None:
        if not plant.is_finalized():
            raise ValueError("BodyPoseBatch: the plant must be finalized")
        self.num_positions = plant.num_positions()
        all_bodies = [plant.get_body(BodyIndex(i)) for i in range(plant.num_bodies())]
        by_name: dict[str, object] = {}
        for body in all_bodies:
            by_name.setdefault(body.name(), body)
        inboard = {}
        for index in plant.GetJointIndices():
            joint = plant.get_joint(index)
            inboard[int(joint.child_body().index())] = joint
        if bodies is None:
            wanted = [b for b in all_bodies if int(b.index()) != 0]
        else:
            unknown = [n for n in bodies if n not in by_name]
            if unknown:
                raise ValueError(
                    f"BodyPoseBatch: unknown bodies {unknown}; valid: {sorted(by_name)}"
                )
            wanted = [by_name[n] for n in bodies]
        # Each wanted body and its ancestors, parents first.
        order: list[int] = []
        seen = {0}
        for body in wanted:
            chain = []
            i = int(body.index())
            while i not in seen:
                joint = inboard.get(i)
                if joint is None:
                    name = plant.get_body(BodyIndex(i)).name()
                    raise ValueError(
                        f"BodyPoseBatch: body {name!r} has no inboard joint (a free body); "
                        "only jointed trees are supported"
                    )
                chain.append(i)
                seen.add(i)
                i = int(joint.parent_body().index())
            order.extend(reversed(chain))
        self._steps = []
        for i in order:
            joint = inboard[i]
            kind = joint.type_name()
            if kind not in SUPPORTED_JOINT_TYPES:
                raise ValueError(
                    f"BodyPoseBatch: joint {joint.name()!r} is of type {kind!r}; "
                    f"supported: {', '.join(SUPPORTED_JOINT_TYPES)}"
                )
            X_PF = joint.frame_on_parent().GetFixedPoseInBodyFrame()
            X_CM = joint.frame_on_child().GetFixedPoseInBodyFrame()
            X_MC = X_CM.inverse()
            if kind == "weld":
                X_PC = X_PF @ joint.X_FM() @ X_MC
                fixed = (X_PC.rotation().matrix(), X_PC.translation())
                self._steps.append((i, int(joint.parent_body().index()), "weld", fixed, None))
                continue
            axis = np.asarray(
                joint.revolute_axis() if kind == "revolute" else joint.translation_axis(),
                dtype=float,
            )
            frames = (
                X_PF.rotation().matrix(),
                X_PF.translation(),
                X_MC.rotation().matrix(),
                X_MC.translation(),
                axis / np.linalg.norm(axis),
            )
            step = (i, int(joint.parent_body().index()), kind, frames, joint.position_start())
            self._steps.append(step)
        self.body_names = [b.name() for b in wanted]
        self._wanted = [int(b.index()) for b in wanted]
        moving = {0: False}
        for child, parent, kind, _, _ in self._steps:
            moving[child] = moving[parent] or kind != "weld"
        #: Per wanted body: True when it is welded to the world through welds only (its
        #: pose does not depend on ``q``).
        self.is_static = np.array([not moving[i] for i in self._wanted])

    def poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World poses of the wanted bodies.

        Args:
            q: Configurations ``(N, nq)`` (or one ``(nq,)``), finite.

        Returns:
            ``(R_WB (N, B, 3, 3), p_WB (N, B, 3))`` in the order of :attr:`body_names`.

        Raises:
            ValueError: if ``q`` has the wrong shape or is not finite.
        """
        q = np.asarray(q, dtype=float)
        if q.ndim == 1:
            q = q[None, :]
        if q.ndim != 2 or q.shape[1] != self.num_positions:
            raise ValueError(
                f"BodyPoseBatch.poses: q must have shape (N, {self.num_positions}); got {q.shape}"
            )
        if not np.isfinite(q).all():
            raise ValueError("BodyPoseBatch.poses: q must be finite")
        N = q.shape[0]
        R = {0: np.broadcast_to(np.eye(3), (N, 3, 3))}
        p = {0: np.zeros((N, 3))}
        for child, parent, kind, frames, start in self._steps:
            R_WP, p_WP = R[parent], p[parent]
            if kind == "weld":
                R_PC, p_PC = frames
                R[child] = R_WP @ R_PC
                p[child] = p_WP + R_WP @ p_PC
                continue
            R_PF, p_PF, R_MC, p_MC, axis = frames
            R_WF = R_WP @ R_PF
            p_WF = p_WP + R_WP @ p_PF
            if kind == "revolute":
                R_WM = R_WF @ _rotation_about(axis, q[:, start])
                p_WM = p_WF
            else:
                R_WM = R_WF
                p_WM = p_WF + (R_WF @ axis) * q[:, start, None]
            R[child] = R_WM @ R_MC
            p[child] = p_WM + np.einsum("nij,j->ni", R_WM, p_MC)
        R_out = np.stack([np.broadcast_to(R[i], (N, 3, 3)) for i in self._wanted], axis=1)
        p_out = np.stack([p[i] for i in self._wanted], axis=1)
        return R_out, p_out
