"""A weight policy is untrusted code: every value it hands the episode is checked on receipt.

NaN or infinite weights would not crash anything (a NaN force stops the robot whenever it
senses a target, and the row looks plausible), so each policy of `hostile_policies` must stop
the episode with one PolicyError naming the policy, the episode, its seed and the step; on
the command line that is exit code 1, one line, and no row.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from hostile_policies import BAD_STEP

from museum_mj import Scenario
from museum_mj.control import PolicyError
from museum_mj.episode import run_episodes
from museum_mj.sim.scenario import ConfigError

TESTS = Path(__file__).parent
BAD_VALUES = {
    "NaNWeights": "update() weights holds nan for robot 1",
    "InfWeights": "update() weights holds inf for robot 0",
    "NaNTargetWeights": "target_weights holds -inf for robot 0",
    "WrongShape": "update() weights has shape (2,), not (2, 2)",
    "StringWeights": "update() weights holds <U5 values, not real numbers",
    "NoneWeights": "update() weights is None",
}


@pytest.mark.parametrize("name", sorted(BAD_VALUES))
def test_a_bad_value_stops_the_episode_naming_policy_episode_seed_and_step(name: str) -> None:
    mode = f"hostile_policies:{name}"
    with pytest.raises(PolicyError) as err:
        run_episodes(Scenario.preset("1t2r"), mode, "kinematic", [3, 4], steps=20)
    message = str(err.value)
    assert message.startswith(f"mode {mode}: {BAD_VALUES[name]}"), message
    whole_batch = name in ("WrongShape", "StringWeights", "NoneWeights")
    where = "in the batch of seeds [3, 4]" if whole_batch else "in episode 1 (seed 4)"
    assert f"{where} at control step {BAD_STEP}" in message, message
    assert "\n" not in message


@pytest.mark.parametrize(
    ("name", "said"),
    [("Raises", "ZeroDivisionError: the policy's own bug"), ("Exits", "SystemExit: 3")],
)
def test_a_raising_or_exiting_policy_is_a_policy_error(name: str, said: str) -> None:
    with pytest.raises(PolicyError, match=f"update\\(\\) raised {said} in the batch of seeds"):
        run_episodes(Scenario.preset("1t2r"), f"hostile_policies:{name}", "kinematic", [0], 20)


def test_mujoco_gets_the_same_check() -> None:
    with pytest.raises(PolicyError, match=r"episode 0 \(seed 9\) at control step 5"):
        run_episodes(Scenario.preset("1t2r"), "hostile_policies:NaNWeights", "mujoco", [9], 20)


def test_a_report_that_is_not_finite_json_is_refused() -> None:
    with pytest.raises(PolicyError, match="report\\(\\) value 'my_score' is not finite JSON"):
        run_episodes(Scenario.preset("1t2r"), "hostile_policies:NaNReport", "kinematic", [0], 3)


def test_reserved_report_keys_are_refused_before_the_first_step() -> None:
    steps = []
    with pytest.raises(ConfigError, match=r"reserved keys \['seed'\]"):
        run_episodes(
            Scenario.preset("1t2r"),
            "hostile_policies:ReservedReport",
            "kinematic",
            [0],
            steps=50,
            on_step=lambda view: steps.append(view.step),
        )
    assert steps == []


def _command(module: str, *args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {"PYTHONPATH": str(TESTS), "PATH": "/usr/bin:/bin", "MUJOCO_GL": "egl"}
    return subprocess.run(
        [sys.executable, "-m", f"museum_mj.{module}", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


def _one_line(res: subprocess.CompletedProcess[str], module: str, code: int) -> str:
    assert res.returncode == code, (res.returncode, res.stderr)
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"museum_mj.{module}: error: "), res.stderr
    return lines[0]


def test_run_exits_1_in_one_line_and_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "out"
    res = _command(
        "run", "--mode", "hostile_policies:NaNWeights", "--backend", "kinematic",
        "--steps", "20", "--seed", "6", "--out", str(out), cwd=tmp_path,
    )  # fmt: skip
    line = _one_line(res, "run", 1)
    assert "episode 0 (seed 6) at control step 5" in line
    assert not [p for p in out.rglob("*") if p.is_file()]


def test_sweep_exits_1_and_appends_no_row_of_the_failing_mode(tmp_path: Path) -> None:
    res = _command(
        "sweep", str(TESTS.parent / "experiments" / "smoke.toml"), "--backend", "kinematic",
        "--modes", "apf", "hostile_policies:InfWeights", "--episodes", "2", "--steps", "20",
        "--workers", "1", "--no-report",
        "--out", str(tmp_path / "sweep"), cwd=tmp_path,
    )  # fmt: skip
    line = _one_line(res, "sweep", 1)
    assert "hostile_policies:InfWeights" in line and "(seed 1) at control step 5" in line
    store = tmp_path / "sweep" / "results.jsonl"
    rows = [json.loads(x) for x in store.read_text().splitlines()] if store.exists() else []
    assert all(r["mode"] == "apf" for r in rows)


def test_an_exit_at_import_is_a_bad_mode_not_an_exit_code(tmp_path: Path) -> None:
    (tmp_path / "exits_at_import.py").write_text("import sys\nsys.exit(3)\n")
    env_path = f"{TESTS}:{tmp_path}"
    res = subprocess.run(
        [sys.executable, "-m", "museum_mj.run", "--mode", "exits_at_import:Policy",
         "--backend", "kinematic", "--steps", "5", "--out", str(tmp_path / "out")],
        cwd=tmp_path, env={"PYTHONPATH": env_path, "PATH": "/usr/bin:/bin"},
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    line = _one_line(res, "run", 2)
    assert "cannot import 'exits_at_import': it called sys.exit(3)" in line
