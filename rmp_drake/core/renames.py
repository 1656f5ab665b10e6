"""Old names of classes and parameters, rejected with a message that names the new one.

rmp_drake renamed its leaf classes and their parameters so that every name says what
the thing is and means one thing across all leaves (docs/policies.md, "Vocabulary").
The old names are not aliases: using one raises, naming its replacement, so code
written against them fails at the line that uses them instead of running with a
parameter of another meaning (``eta`` was the attractor's sharpness but the collision
leaves' damping).

- Classes: a module lists its old names with :func:`renamed_module_attributes`, whose
  result is the module's ``__getattr__``; ``from module import OldName`` and
  ``module.OldName`` raise :class:`RenamedError` (an ``ImportError``, so that the
  message survives ``from ... import``).
- Parameters: :func:`renamed_parameters` decorates an ``__init__`` (or any function);
  an old keyword raises ``TypeError`` naming the new keyword.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])


class RenamedError(ImportError):
    """An old (renamed) class name was imported or accessed; the message names the new one."""


def renamed_module_attributes(module: str, renames: dict[str, str]) -> Callable[[str], Any]:
    """A module ``__getattr__`` that rejects the old names in ``renames``.

    Args:
        module: The module's name (``__name__``), for the messages.
        renames: ``{old name: "new name"}``; the new name may say where it lives, e.g.
            ``"CollisionRmp (rmp_drake.core.leaves.collision_bounded)"``.

    Returns:
        The ``__getattr__`` to assign in the module: raises :class:`RenamedError` for an
        old name and ``AttributeError`` for any other missing name.
    """

    def module_getattr(name: str) -> Any:
        new = renames.get(name)
        if new is not None:
            raise RenamedError(f"{module}.{name} was renamed: use {new}", name=name)
        raise AttributeError(f"module {module!r} has no attribute {name!r}")

    return module_getattr


def renamed_parameters(**renames: str) -> Callable[[F], F]:
    """Rejects old keyword names of a function with a ``TypeError`` naming the new one.

    Example::

        @renamed_parameters(eta="damping", sigma="speed_scale")
        def __init__(self, *, damping=0.0, speed_scale=0.5): ...

    Args:
        **renames: ``old keyword="new keyword"``.
    """

    def decorate(function: F) -> F:
        @functools.wraps(function)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            old = [name for name in kwargs if name in renames]
            if old:
                owner = function.__qualname__.removesuffix(".__init__")
                changes = ", ".join(f"{name!r} is now {renames[name]!r}" for name in old)
                raise TypeError(f"{owner}: renamed parameter: {changes}")
            return function(*args, **kwargs)

        wrapper.renamed_parameters = dict(renames)  # type: ignore[attr-defined]
        return wrapper  # type: ignore[return-value]

    return decorate
