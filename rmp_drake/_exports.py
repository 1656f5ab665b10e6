"""Lazy package exports: a name is imported from its module on first use.

The top-level package exports names whose modules import
pydrake; importing them lazily keeps ``import rmp_drake.core`` free of pydrake (a test
checks it) and ``import rmp_drake`` cheap.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any


def lazy_exports(
    package: str, exports: dict[str, str], namespace: dict[str, Any]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of a package exporting ``exports`` lazily.

    Args:
        package: The package's ``__name__``, for the messages.
        exports: ``{name: module}``: where each exported name is defined.
        namespace: The package's ``globals()``; an imported name is cached there.
    """

    def module_getattr(name: str) -> Any:
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        namespace[name] = value
        return value

    def module_dir() -> list[str]:
        return sorted(set(namespace) | set(exports))

    return module_getattr, module_dir
