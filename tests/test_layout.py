"""The house's floors: the controllers and metrics need neither mujoco nor dm_control."""

from __future__ import annotations

import subprocess
import sys

BLOCK = """
import sys
class Blocker:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('mujoco', 'dm_control'):
            raise ImportError('blocked for the test: ' + name)
sys.meta_path.insert(0, Blocker())
"""


def run(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", BLOCK + code], capture_output=True, text=True, timeout=120
    )


def test_control_and_metrics_import_without_mujoco_or_dm_control():
    done = run(
        "import museum_mj.control, museum_mj.metrics, museum_mj.sim.diffdrive\n"
        "from museum_mj import Scenario\n"
        "from museum_mj.control import Controller\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('mujoco', 'dm_control')))"
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_the_blocker_does_block():
    """The same blocker stops the physics backend, so the test above can fail."""
    done = run("import museum_mj.sim.backends.mujoco")
    assert done.returncode != 0 and "blocked for the test" in done.stderr
