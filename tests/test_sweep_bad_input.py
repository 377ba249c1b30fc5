"""The executor's bad input on a sweep command fails as any bad input does: exit 2, one
message naming what is wrong and what to do, no traceback, nothing written. (In a module of
its own: the tests of tests/test_sweep_commands.py share a Ray connection, which a command
would reuse instead of the address given here.)"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from commands.cli import main

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "tests" / "fixtures" / "urdf"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_address_exits_2_in_seconds_naming_it(tmp_path, capsys):
    pytest.importorskip("ray", reason='Ray is not installed (pip install "physics-bridge[scale]")')
    address = f"127.0.0.1:{_free_port()}"  # nothing listens there
    t0 = time.perf_counter()
    code = main(["robustness", "reach_pybullet", "--env", "Reach", "--episodes", "2",
                 "--no-progress", "--address", address])
    err = capsys.readouterr().err
    assert time.perf_counter() - t0 < 15
    assert code == 2 and "Traceback" not in err
    assert f"cannot reach a Ray cluster at {address}" in err


@pytest.mark.parametrize("argv", [
    ["robustness", "reach_pybullet", "--env", "Reach", "--episodes", "2", "--no-progress"],
    ["fix", str(FIXTURES)],
])
def test_without_ray_executor_ray_exits_2_with_the_install_command(argv, tmp_path):
    # Ray made unimportable in a fresh interpreter, as on an install without the scale extra
    code = ("import sys; sys.modules['ray'] = None\n"
            "from commands.cli import main\n"
            f"sys.exit(main({argv + ['--executor', 'ray']!r}))\n")
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                       text=True, timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert p.returncode == 2, p.stderr
    assert 'pip install "physics-bridge[scale]"' in p.stderr and "Traceback" not in p.stderr
    assert not any(tmp_path.iterdir())  # nothing written before the executor was refused
