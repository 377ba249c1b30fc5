"""Shared fixtures: the installed backends and pybullet_data's real arms."""

from __future__ import annotations

import pytest

import physics_bridge as pb
from physics_bridge.robots import bundled_robot

BACKENDS = pb.available_backends()


@pytest.fixture(params=BACKENDS)
def backend(request) -> str:
    return request.param


@pytest.fixture(scope="session")
def panda():
    return bundled_robot("panda")


@pytest.fixture(scope="session")
def iiwa():
    return bundled_robot("iiwa")


def need_two_backends():
    if len(BACKENDS) < 2:
        pytest.skip(f"agreement tests need MuJoCo and PyBullet; installed: {BACKENDS}")


# ----- the hostile-input suite: one failure class per case, counted at the end --------------
_HOSTILE: dict[str, str] = {}        # nodeid -> class
_HOSTILE_FAILED: dict[str, str] = {}


def pytest_configure(config):
    config.addinivalue_line("markers", "hostile(cls): a hostile-input case guarding against one "
                            "failure class (crash, data_loss, code_execution, silent_wrong, "
                            "traceback)")


def pytest_collection_modifyitems(session, config, items):
    from tests.hostile import CLASSES

    for item in items:
        marker = item.get_closest_marker("hostile")
        if marker is None:
            continue
        cls = marker.args[0]
        if cls not in CLASSES:
            raise pytest.UsageError(f"{item.nodeid}: unknown hostile class {cls!r}")
        _HOSTILE[item.nodeid] = cls


_HOSTILE_RAN: set[str] = set()


def pytest_runtest_logreport(report):
    if report.nodeid not in _HOSTILE:
        return
    if report.failed:
        _HOSTILE_FAILED[report.nodeid] = _HOSTILE[report.nodeid]
    if report.when == "call" or report.failed:
        _HOSTILE_RAN.add(report.nodeid)  # skipped cases are not counted


def pytest_terminal_summary(terminalreporter):
    if not _HOSTILE:
        return
    from tests.hostile import CLASSES

    ran = {k: v for k, v in _HOSTILE.items() if k in _HOSTILE_RAN}
    if not ran:
        return
    counts = {c: sum(1 for v in ran.values() if v == c) for c in CLASSES}
    failed = {c: sum(1 for v in _HOSTILE_FAILED.values() if v == c) for c in CLASSES}
    terminalreporter.write_sep("-", "hostile-input cases per class")
    for c in CLASSES:
        terminalreporter.write_line(f"{c:15s} {counts[c]:4d} cases, {failed[c]} failed")
    terminalreporter.write_line(f"{'total':15s} {len(ran):4d} cases, "
                                f"{len(_HOSTILE_FAILED)} failed")
