"""URDF repair pipeline: load, check, repair, write MJCF, validate in both engines, report."""

from .checks import CheckResult, Finding, check
from .load import LoadedURDF, load

__all__ = ["load", "LoadedURDF", "check", "CheckResult", "Finding"]
