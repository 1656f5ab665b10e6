"""The RMPflow LeafSystems: shared kinematics, one system per leaf kind, the combiner.

Each is defined in its own module and importable from here:
:class:`RmpKinematics` (:mod:`~rmp_drake.drake.kinematics_system`),
:class:`RmpLeafSystem`, :class:`LeafGroup`, :class:`TaskSpaceRmp`
(:mod:`~rmp_drake.drake.leaf_system`), :class:`PullbackCombiner`, :class:`RootRmp`
(:mod:`~rmp_drake.drake.combiner`); the NaN checks are :mod:`~rmp_drake.drake.finite_checks`.

Data flow inside an RMPflow controller (see :mod:`rmp_drake.drake.builder`)::

    state ──► RmpKinematics ──task_spaces──► RmpLeafSystem (one per kind) ──rmp──┐
      │                                                                          ▼
      └───────────────────────────────────────────────────────────► PullbackCombiner
                                                          ├─► desired_acceleration
                                                          └─► root_rmp

Kinematics are computed once per state by :class:`RmpKinematics`'s cached output and
read by every leaf system; the combiner pulls back every leaf kind's RMPs (docs/math.md §1.3) in
one cache entry that both of its outputs read.

NaN guarantees: a non-finite ``state`` raises ``RuntimeError`` naming the port (in the
kinematics and in the combiner), a non-finite goal names its goal port, and a leaf
kind whose RMPs are non-finite raises naming its ``task_spaces`` input, so no system
outputs NaN. The checks are one cheap sum per array
(:func:`~rmp_drake.drake.finite_checks.all_finite`); the exact
location is searched only after one fails.
"""

from rmp_drake.drake.combiner import PullbackCombiner, RootRmp
from rmp_drake.drake.kinematics_system import RmpKinematics
from rmp_drake.drake.leaf_system import LeafGroup, RmpLeafSystem, TaskSpaceRmp

__all__ = [
    "LeafGroup",
    "PullbackCombiner",
    "RmpKinematics",
    "RmpLeafSystem",
    "RootRmp",
    "TaskSpaceRmp",
]
