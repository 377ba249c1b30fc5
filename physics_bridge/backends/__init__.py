"""Backend registry: each engine adapter is imported only if its engine package is installed."""

from __future__ import annotations

import importlib
import logging

log = logging.getLogger(__name__)

# backend name -> (adapter module, engine package it needs, pip extra that installs it)
_BACKENDS = {
    "mujoco": ("physics_bridge.backends.mujoco_", "mujoco", "mujoco"),
    "pybullet": ("physics_bridge.backends.pybullet_", "pybullet", "pybullet"),
}


def known_backends() -> dict[str, str]:
    """Every backend this version knows, with the pip package of its engine."""
    return {name: pip_name for name, (_, _, pip_name) in _BACKENDS.items()}


def available_backends() -> list[str]:
    """Names of the backends whose engine package imports here."""
    found = []
    for name, (_, package, _) in _BACKENDS.items():
        try:
            importlib.import_module(package)
        except ImportError:
            continue
        found.append(name)
    return found


def engine_class(name: str):
    from ..errors import BackendNotAvailable

    if name not in _BACKENDS:
        raise BackendNotAvailable(
            f"unknown backend {name!r}; installed backends: {', '.join(available_backends()) or 'none'}"
            f" (known: {', '.join(_BACKENDS)})")
    module, package, pip_name = _BACKENDS[name]
    try:
        importlib.import_module(package)
    except ImportError:
        raise BackendNotAvailable(
            f"backend {name!r} needs the {package!r} package, which is not installed; "
            f"installed backends: {', '.join(available_backends()) or 'none'}. "
            f"Install it with: pip install {pip_name}") from None
    return importlib.import_module(module).ENGINE_CLASS
