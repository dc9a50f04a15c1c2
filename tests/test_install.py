"""A built wheel, installed outside the checkout, finds its MJCF assets and runs; it ships
the py.typed marker and the Apache-2.0 LICENSE."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

CHECK = textwrap.dedent("""
    import sys
    from pathlib import Path
    import numpy as np
    import museum_mj
    from museum_mj import Scenario, make_backend
    from museum_mj.sim.world import asset_dir, compile_world

    site = Path(sys.argv[1]).resolve()
    checkout = Path(sys.argv[2]).resolve()
    package = Path(museum_mj.__file__).resolve()
    assert package.is_relative_to(site), f"museum_mj imported from {package}, not {site}"
    assets = asset_dir().resolve()
    assert assets.is_relative_to(site), f"assets from {assets}, not the installed wheel"
    assert not assets.is_relative_to(checkout), assets
    assert (assets / "arena.xml").is_file() and (assets / "robot.xml").is_file()
    sc = Scenario.preset("1t2r")
    model, index = compile_world(sc)
    assert model.nu == 4
    sim = make_backend(sc, backend="mujoco", seed=0)
    start = sim.robot_poses()
    sim.set_wheel_speeds(np.full((2, 2), 8.0))
    for _ in range(20):
        sim.step()
    moved = np.linalg.norm(sim.robot_poses()[:, :2] - start[:, :2], axis=-1)
    assert np.all(moved > 0.05), moved
    print("OK", package)
""")


def _run(args: list[str], **kwargs) -> subprocess.CompletedProcess:
    result = subprocess.run(args, capture_output=True, text=True, timeout=240, **kwargs)
    assert result.returncode == 0, (
        f"{' '.join(map(str, args))} failed ({result.returncode}):\n"
        f"{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    )
    return result


# pip's output when it cannot fetch the build backend for an isolated build (offline).
_OFFLINE = (
    "Could not find a version",
    "No matching distribution",
    "Failed to establish",
    "Temporary failure in name resolution",
    "Network is unreachable",
    "ProxyError",
    "Name or service not known",
    "ConnectTimeout",
    "ReadTimeout",
)


def _build_wheel(outdir: Path) -> Path:
    """Build the wheel: offline with the venv's own hatchling when it is installed (no
    isolated environment), else in an isolated environment that fetches it."""
    have_build = importlib.util.find_spec("build") is not None
    if importlib.util.find_spec("hatchling") is not None:
        if have_build:
            args = [sys.executable, "-m", "build", "--wheel", "--no-isolation"]
        else:
            args = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation"]
    elif have_build:
        args = [sys.executable, "-m", "build", "--wheel"]
    else:
        args = [sys.executable, "-m", "pip", "wheel", "--no-deps"]
    args += ["--outdir" if args[2] == "build" else "--wheel-dir", str(outdir), str(ROOT)]
    result = subprocess.run(args, capture_output=True, text=True, timeout=240)
    if result.returncode != 0:
        output = result.stdout + result.stderr
        if (
            "--no-isolation" not in args
            and "--no-build-isolation" not in args
            and any(sign in output for sign in _OFFLINE)
        ):
            pytest.skip(
                "hatchling (the build backend) is not installed and cannot be "
                "downloaded for an isolated build: install hatchling to run this test"
            )
        pytest.fail(f"building the wheel failed ({result.returncode}):\n{output[-4000:]}")
    wheels = sorted(outdir.glob("museum_mj-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


@pytest.mark.slow
def test_installed_wheel_finds_its_assets(tmp_path):
    wheel = _build_wheel(tmp_path / "dist")
    site = tmp_path / "site"
    _run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--no-deps",
            "--no-index",
            "--quiet",
            "--target",
            str(site),
            str(wheel),
        ]
    )
    assert (site / "museum_mj" / "_assets" / "mjcf" / "arena.xml").is_file()
    assert (site / "museum_mj" / "_assets" / "mjcf" / "robot.xml").is_file()
    # PEP 561: type checkers use the package's annotations only with this marker
    assert (site / "museum_mj" / "py.typed").is_file()
    licenses = [p for p in site.glob("museum_mj-*.dist-info/**/LICENSE*") if p.is_file()]
    assert any("Apache License" in p.read_text() for p in licenses), licenses

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    # PYTHONPATH comes before site-packages, where the editable install's path hook points
    # at the checkout; the safe path keeps the working directory off sys.path.
    env.update(PYTHONPATH=str(site), PYTHONSAFEPATH="1", PYTHONDONTWRITEBYTECODE="1")
    result = _run([sys.executable, "-c", CHECK, str(site), str(ROOT)], cwd=elsewhere, env=env)
    assert result.stdout.startswith("OK"), result.stdout
