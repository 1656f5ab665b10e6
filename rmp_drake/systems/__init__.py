"""The RMPflow LeafSystems: ``RmpKinematics`` (every task space, once per step), one
``RmpLeafSystem`` per leaf kind, the ``PullbackCombiner`` (pullback and resolve), and the
drives that turn the desired acceleration into motion.

Data flow inside a controller::

    state ──► RmpKinematics ──task_spaces──► RmpLeafSystem (one per kind) ──rmp──┐
      │                                                                          ▼
      └───────────────────────────────────────────────────────────► PullbackCombiner
                                                          ├─► desired_acceleration
                                                          └─► root_rmp

No system outputs NaN: a non-finite ``state`` raises naming the port, a non-finite goal
names its goal port, a leaf kind with non-finite RMPs names its ``task_spaces`` input.
"""
