"""Exceptions raised by physics_bridge: one root, one subclass per concern."""

from __future__ import annotations


class PhysicsBridgeError(Exception):
    """Root of every error this package raises on purpose."""


class BackendNotAvailable(PhysicsBridgeError):
    """The requested engine is unknown or its Python package is not installed."""


class ModelLoadError(PhysicsBridgeError):
    """A robot or scene file could not be loaded; the message names the file and element."""

    def __init__(self, path, message: str, element: str | None = None, hint: str | None = None):
        self.path = str(path)
        self.element = element
        self.hint = hint
        where = f"{self.path}" + (f" ({element})" if element else "")
        text = f"{where}: {message}"
        if hint:
            text += f". {hint}"
        super().__init__(text)


class MjcfConversionError(ModelLoadError):
    """An MJCF robot has an element URDF cannot express (a free or ball joint, a tendon, a
    plugin, a closed loop, no geometry): the message names the file, the element and what to
    do, e.g. remove the element or let the converter weld or drop it."""


class UnknownNameError(PhysicsBridgeError, KeyError):
    """A link, joint or object name that the model does not have."""

    def __init__(self, kind: str, name: str, valid):
        self.kind, self.name, self.valid = kind, name, tuple(valid)
        super().__init__(f"unknown {kind} {name!r}; valid {kind} names: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError would otherwise quote the whole message
        return self.args[0]


class InvalidArgument(PhysicsBridgeError, ValueError):
    """An argument with the wrong shape, range or type."""


class SimulationDiverged(PhysicsBridgeError):
    """The state became NaN, infinite, absurdly fast or left the joint limits far behind; names
    the time of the first bad step and the first bad joint."""

    def __init__(self, time: float, joint: str, value: float, backend: str,
                 reason: str | None = None):
        self.time, self.joint, self.value, self.backend = time, joint, value, backend
        super().__init__(
            f"{backend} simulation diverged at t={time:.4f} s: joint {joint!r} "
            f"{reason or f'reached {value!r}'}. Reduce dt, lower the PD gains, or check the "
            "model's inertias (urdf-fix --check)."
        )


class CapabilityMissing(PhysicsBridgeError):
    """The backend cannot do what was asked, natively or by emulation."""


class OutputError(PhysicsBridgeError):
    """An output path that cannot be written without costing data: an input, a directory
    where a file is expected, a folder holding someone else's files, or no write permission."""


class DamagedInstallation(PhysicsBridgeError):
    """A file this installation ships (a bundled policy, a profile) is missing or altered."""

    def __init__(self, path, problem: str, fix: str):
        self.path, self.fix = str(path), fix
        super().__init__(f"{self.path}: {problem}; the installation is damaged. {fix}")


def describe(exc: BaseException, limit: int = 300) -> str:
    """The first line of another library's exception message, for one-line errors: torch,
    onnxruntime and trimesh put pages of advice in theirs."""
    lines = [line.strip() for line in str(exc).strip().splitlines() if line.strip()]
    text = lines[0] if lines else type(exc).__name__
    return text if len(text) <= limit else text[:limit - 3] + "..."
