"""The physical range of every scenario field, and why: what a scenario may ask of a run.

Every value a scenario file holds is checked against these ranges
(:mod:`rmp_drake.scenario.validation`) before anything heavy runs: the sizes of lists and
strings on the raw YAML tree, before pydrake's typed loader builds anything
(:data:`MAX_LIST_ITEMS`, :data:`MAX_NAME_LENGTH`, :data:`MAX_DESCRIPTION_LENGTH`), the
numbers on the loaded scenario. A value outside its range is a unit error (mm for m,
degrees for radians) or garbage; inside them every run is bounded in work by
construction: its steps, samples, renders, obstacles and IK searches are counted, and
the counts are bounded here.

The run's total work is bounded by counts, never by a clock: a phase takes at most
``duration / period`` control steps (:data:`MIN_CONTROL_PERIOD`, :data:`MAX_DURATION`),
a run at most :data:`MAX_LOGGED_SAMPLES` logged samples and :data:`MAX_RENDERS` camera
images, and the pre-run checks visit each of at most :data:`MAX_TARGETS` targets and
:data:`MAX_OBSTACLES` obstacles a bounded number of times.
"""

import math

__all__ = [
    "ANGLE_LIMIT",
    "JOINT_VALUE_LIMIT",
    "MAX_CAMERAS",
    "MAX_CAMERA_AGE",
    "MAX_DESCRIPTION_LENGTH",
    "MAX_DURATION",
    "MAX_EXTENT",
    "MAX_LIST_ITEMS",
    "MAX_LOGGED_SAMPLES",
    "MAX_MOVING_OBSTACLES",
    "MAX_MOVING_SPEED",
    "MAX_NAME_LENGTH",
    "MAX_OBSTACLES",
    "MAX_PHASE",
    "MAX_POSITIONS",
    "MAX_RENDERS",
    "MAX_SEED",
    "MAX_TARGETS",
    "MAX_VECTOR_ITEMS",
    "MIN_CONTROL_PERIOD",
    "MIN_TIME_STEP",
    "MOVING_PERIOD_RANGE",
]

# ---- lengths -------------------------------------------------------------------------
#: The workspace bound (m): every coordinate of the table, the obstacles (static and
#: moving), the cameras and the points they look at lies within ±MAX_EXTENT of the robot
#: base, and every size (table edges, cylinder radius and length, sphere radius) is at
#: most this. The YuMi reaches ~0.6 m and a camera sees to 20 m at most; a larger value is
#: a unit error or garbage, and a huge shape (radius 1e300) makes every distance query
#: meaningless (its squares overflow). Targets are bounded by the arm's reach instead
#: (checked against the robot before the run).
MAX_EXTENT = 10.0
#: Largest joint value (rad, or m for a prismatic joint) of ``q0`` and ``q_ik``: every
#: joint of the shipped robots has limits within ±2π rad; the values are checked against
#: the robot's own limits before the run, this bound keeps garbage out of the load.
JOINT_VALUE_LIMIT = 10.0
#: Largest roll, pitch or yaw of a target orientation (rad): one turn each way. A larger
#: angle is a unit error (degrees for radians).
ANGLE_LIMIT = 2.0 * math.pi

# ---- times and rates -----------------------------------------------------------------
#: Longest phase (s): ten minutes; the shipped phases are 5-6 s.
MAX_DURATION = 600.0
#: Shortest logging period of the continuous drive (s): 20x finer than the default 2 ms.
MIN_TIME_STEP = 1e-4
#: Shortest fixed control period (s), besides 0 (the continuous drive): one evaluation of
#: the YuMi's RMP-tree takes ~0.5 ms, so a shorter period cannot run in real time on the
#: robot; it also keeps a 5 s phase at most 10,000 control steps.
MIN_CONTROL_PERIOD = 5e-4
#: Most logged samples of one run (phases x duration / logging period, the logging period
#: being the control period for the fixed-rate drive): each sample is stored (28 floats)
#: and checked exactly after the run (~0.3 ms each), so 1e6 samples is ~0.2 GB and minutes
#: of checking.
MAX_LOGGED_SAMPLES = 1_000_000
#: Shortest and longest cycle of a moving sphere (s): a cycle shorter than 0.1 s is seen by
#: fewer than 25 control steps at the default 4 ms period (the controller cannot follow
#: it); one longer than an hour is a unit error (a phase is at most MAX_DURATION).
MOVING_PERIOD_RANGE = (0.1, 3600.0)
#: Fastest moving sphere (m/s, its peak speed on its path): a thrown ball. The YuMi's hand
#: moves at most ~1.5 m/s; at 10 m/s a sphere moves 4 cm per 4 ms control step, the size of
#: the control points, so the distances sampled at the control period still see it.
MAX_MOVING_SPEED = 10.0
#: Longest time a perceived voxel is kept unseen (s), besides 0 (never by age): a phase.
MAX_CAMERA_AGE = MAX_DURATION
#: Most camera images of one run (cameras x rate x duration x phases): rendering costs
#: ~30 ms per image, so 20,000 images is ~10 minutes of rendering (the perception demo
#: renders 600).
MAX_RENDERS = 20_000

# ---- counts --------------------------------------------------------------------------
#: Most cylinders: the pre-run checks and Drake's geometry registration grow with the
#: square of the obstacle count (5000 took minutes); the shipped scenes have at most 4.
MAX_OBSTACLES = 200
#: Most moving spheres (each is a controller input and an exact check per logged step).
MAX_MOVING_OBSTACLES = 16
#: Most targets: each phase is IK-checked before the run (a failing search takes seconds);
#: the benchmark environments have 10-20.
MAX_TARGETS = 200
#: Largest phase number (phases are labels, pursued in increasing order).
MAX_PHASE = 1_000_000
#: Most depth cameras (each renders an image every 1/rate s).
MAX_CAMERAS = 8
#: Most joint values of ``q0`` or ``q_ik`` on the raw tree (the exact count, the robot's,
#: is checked after loading): more joints than any arm pair has.
MAX_POSITIONS = 64
#: Most values of any other list of numbers (positions, sizes, angles: 2 or 3 values) on
#: the raw tree; the exact count is checked after loading.
MAX_VECTOR_ITEMS = 16
#: Most items of each list field on the raw YAML tree, checked before anything is built
#: from it (field name -> count); a list of numbers not named here has at most
#: :data:`MAX_VECTOR_ITEMS`.
MAX_LIST_ITEMS: dict[str, int] = {
    "obstacles": MAX_OBSTACLES,
    "moving_obstacles": MAX_MOVING_OBSTACLES,
    "targets": MAX_TARGETS,
    "cameras": MAX_CAMERAS,
    "q0": MAX_POSITIONS,
    "q_ik": MAX_POSITIONS,
}
#: The seed's range: what ``numpy.random.default_rng`` accepts and an int64 holds.
MAX_SEED = 2**63 - 1

# ---- strings -------------------------------------------------------------------------
#: Longest name (scenario, table, obstacle, target, camera) and keyword (kind, mode, ...):
#: names are identifiers shown in reports and geometry names, printable characters only
#: (no newline, escape or NUL: they are printed); Drake's geometry registration crashes on
#: names of ~44,000 characters.
MAX_NAME_LENGTH = 64
#: Longest description (free text).
MAX_DESCRIPTION_LENGTH = 10_000
