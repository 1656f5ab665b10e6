"""``RmpFlowBuilder``: declare targets, control points, obstacles, self-collision, joint
limits, posture and damping on a plant; ``build`` wires the controller Diagram.
"""
