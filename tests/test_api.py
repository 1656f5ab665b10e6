"""The public import surface and the rejected old names (issue 11: one import surface,
names that say what things are)."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import subprocess
import sys

import numpy as np
import pytest

import rmp_drake
import rmp_drake.core.leaves as leaves
from rmp_drake.core.leaves.base import LeafRmp
from rmp_drake.core.renames import RenamedError

#: The Drake-layer names a user builds a controller with, from ``rmp_drake``.
MAIN_NAMES = [
    "RmpFlowBuilder",
    "ControlPoint",
    "Obstacle",
    "PlantTaskMaps",
    "add_kinematic_drive",
    "add_computed_torque_drive",
    "KinematicIntegrator",
    "RmpKinematics",
    "RmpLeafSystem",
    "PullbackCombiner",
    "RootSolution",
    "check_rigid_body_dynamics",
]


def test_every_leaf_class_is_exported_from_leaves():
    """Every public LeafRmp subclass defined in rmp_drake.core.leaves.* is in its __all__."""
    defined = set()
    for info in pkgutil.iter_modules(leaves.__path__):
        module = importlib.import_module(f"rmp_drake.core.leaves.{info.name}")
        for name, value in vars(module).items():
            if (
                inspect.isclass(value)
                and issubclass(value, LeafRmp)
                and value.__module__ == module.__name__
                and not name.startswith("_")
            ):
                defined.add(name)
    assert defined, "no leaf classes found"
    assert defined <= set(leaves.__all__), defined - set(leaves.__all__)
    for name in leaves.__all__:
        assert getattr(leaves, name) is not None


def test_core_exports_the_algebra():
    import rmp_drake.core as core

    for name in ("Rmp", "RmpRoot", "resolve", "pullback", "TargetOffsetMap", "SphereDistanceMap"):
        assert name in core.__all__ and hasattr(core, name)


@pytest.mark.parametrize("name", MAIN_NAMES)
def test_main_names_are_importable_from_the_package(name):
    value = getattr(rmp_drake, name)
    assert name in rmp_drake.__all__ and name in dir(rmp_drake)
    # One definition: the package's name is the object its defining module holds.
    import importlib

    assert getattr(importlib.import_module(rmp_drake._EXPORTS[name]), name) is value


def test_unknown_package_attribute_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'Nope'"):
        rmp_drake.Nope  # noqa: B018


def test_importing_the_package_and_the_leaves_does_not_import_pydrake():
    code = (
        "import sys, rmp_drake, rmp_drake.core, rmp_drake.core.leaves; "
        "print('pydrake' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# ---- old names ---------------------------------------------------------------------------

OLD_CLASSES = [
    ("rmp_drake.core.leaves", "CollisionAvoidanceRmp", "D3CollisionRmp"),
    ("rmp_drake.core.leaves", "CollisionBarrierRmp", "BarrierCollisionRmp"),
    ("rmp_drake.core.leaves", "BoundedCollisionRmp", "CollisionRmp"),
    ("rmp_drake.core.leaves.collision", "CollisionAvoidanceRmp", "D3CollisionRmp"),
    ("rmp_drake.core.leaves.collision", "CollisionBarrierRmp", "BarrierCollisionRmp"),
    ("rmp_drake.core.leaves.collision", "BoundedCollisionRmp", "CollisionRmp"),
    ("rmp_drake.core.leaves.collision_bounded", "BoundedCollisionRmp", "CollisionRmp"),
]


@pytest.mark.parametrize(("module", "old", "new"), OLD_CLASSES)
def test_old_class_names_are_rejected_naming_the_new_one(module, old, new):
    with pytest.raises(ImportError, match=rf"{old} was renamed: use {new}\b"):
        exec(f"from {module} import {old}", {})
    with pytest.raises(RenamedError, match=new):
        getattr(importlib.import_module(module), old)


def _leaf(cls, **kwargs):
    """``cls`` with its required arguments and ``kwargs``."""
    required = {
        "AttractorRmp": ((3,), {}),
        "OriginalAttractorRmp": ((3,), {}),
        "JointLimitRmp": ((-1.0, 1.0), {}),
        "VelocityLimitRmp": ((1.0,), {}),
        "PostureRmp": ((np.zeros(2),), {}),
        "DampingRmp": ((), {"weight": np.ones(2)} if "B" not in kwargs else {}),
    }
    args, extra = required.get(cls.__name__, ((), {}))
    return cls(*args, **extra, **kwargs)


#: (class, old keyword, new keyword) for every renamed parameter.
OLD_PARAMETERS = [
    (cls, old, new)
    for cls in (
        leaves.AttractorRmp,
        leaves.AxisTargetRmp,
        leaves.OriginalAttractorRmp,
        leaves.CollisionRmp,
        leaves.D3CollisionRmp,
        leaves.BarrierCollisionRmp,
        leaves.JointLimitRmp,
        leaves.VelocityLimitRmp,
        leaves.PostureRmp,
        leaves.DampingRmp,
    )
    for old, new in cls.__init__.renamed_parameters.items()
]


@pytest.mark.parametrize(
    ("cls", "old", "new"), OLD_PARAMETERS, ids=[f"{c.__name__}-{o}" for c, o, _ in OLD_PARAMETERS]
)
def test_old_parameter_names_are_rejected_naming_the_new_one(cls, old, new):
    # The new keyword is accepted ...
    signature = inspect.signature(cls.__init__)
    assert new in signature.parameters, f"{cls.__name__} has no parameter {new!r}"
    assert old not in signature.parameters
    # ... and the old one raises naming it.
    with pytest.raises(
        TypeError, match=rf"{cls.__name__}: renamed parameter: '{old}' is now '{new}'"
    ):
        _leaf(cls, **{old: 1.0})


def test_one_meaning_per_parameter_name():
    """No leaf keeps a name that had several meanings (eta was a sharpness and a damping,
    sigma a length and a speed, ...), and the shared names sit where the vocabulary of
    docs/policies.md puts them: ``damping`` (a rate, 1/s) and ``speed_scale`` (a
    velocity-gate width)."""
    classes = [getattr(leaves, name) for name in leaves.__all__]
    classes = [c for c in classes if inspect.isclass(c) and issubclass(c, LeafRmp)]
    names = {c.__name__: set(inspect.signature(c.__init__).parameters) - {"self"} for c in classes}
    retired = {"eta", "sigma", "alpha", "lam", "kappa", "ell", "gamma", "gamma_p", "gamma_d"}
    retired |= {"eta_p", "eta_d", "w_u", "w_l", "sigma_alpha", "epsilon", "r_w", "s_min"}
    for cls, params in names.items():
        assert not params & retired, (cls, params & retired)
    with_damping = {c for c, p in names.items() if "damping" in p}
    assert with_damping >= {
        "AttractorRmp",
        "CollisionRmp",
        "D3CollisionRmp",
        "BarrierCollisionRmp",
        "JointLimitRmp",
        "VelocityLimitRmp",
        "PostureRmp",
        "DampingRmp",
    }
    assert {c for c, p in names.items() if "speed_scale" in p} == {
        "CollisionRmp",
        "D3CollisionRmp",
        "JointLimitRmp",
    }


def test_builder_rejects_old_damping_keywords():
    from drake_models import make_arm_plant

    from rmp_drake import RmpFlowBuilder

    _, plant, _ = make_arm_plant(obstacles=False)
    rmp = RmpFlowBuilder(plant)
    with pytest.raises(TypeError, match="'gamma' is now 'damping'"):
        rmp.add_damping(gamma=1.0)
    with pytest.raises(TypeError, match="'B' is now 'weight'"):
        rmp.add_damping(B=np.ones(plant.num_velocities()))
    with pytest.raises(TypeError, match="JointLimitRmp: renamed parameter: 'sigma' is now"):
        rmp.add_joint_limits(sigma=0.1)
