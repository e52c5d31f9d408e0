"""Names a package exports, imported on first use (PEP 562): importing a package loads none of
its modules, so ``import smsrs_plan`` or ``import smsrs_plan.planning.output`` stays light."""

from __future__ import annotations

from collections.abc import Callable
from importlib import import_module
from typing import Any


def lazy_exports(
    package: str, exports: dict[str, str], namespace: dict[str, Any]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` for ``package`` (its ``__name__``): ``exports`` maps each
    name to the module (relative to the package) that owns it; a name is imported when first
    read and kept in ``namespace`` (the package's globals)."""

    def getattr_(name: str) -> Any:
        if name in exports:
            value = getattr(import_module(f".{exports[name]}", package), name)
            namespace[name] = value
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def dir_() -> list[str]:
        return sorted(namespace.get("__all__", exports))

    return getattr_, dir_
