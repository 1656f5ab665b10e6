"""The public import surface and the parameter vocabulary (names that say what things are)."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import subprocess
import sys

import pytest

import rmp_drake
import rmp_drake.core.leaves as leaves
from rmp_drake.core.leaves.base import LeafRmp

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
