"""Whole episodes on the compiled step (issue 14) against `run_episodes` with the kinematic twin.

Every built-in mode on the paper's scenarios, both groups, a few seeds, over more than one
512-step block of pre-drawn numbers (the learner past a trace window): every field of every
`EpisodeResult` and the final poses, target positions, wheel speeds and weights are equal,
bit for bit. Then: a batch equals its episodes run alone, and what the compiled twin does
not run is refused.
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

pytest.importorskip("warp", reason="warp-lang is not installed: the compiled engine needs it")

from museum_mj import Scenario  # noqa: E402
from museum_mj.engine.twin_episodes import run_twin_episodes, run_twin_state  # noqa: E402
from museum_mj.engine.world_arrays import BLOCK  # noqa: E402
from museum_mj.episode import EpisodeResult, StepView, run_episodes  # noqa: E402
from museum_mj.sim.params import AllAdjustParams  # noqa: E402
from museum_mj.sim.scenario import ConfigError  # noqa: E402

CASES = [(name, group) for name in ("1t2r", "3t3r") for group in ("homogeneous", "heterogeneous")]
SEEDS = [0, 4, 9, 14]  # seeds whose learners decide state (1, 1) within 2000 steps
STEPS = {"apf": BLOCK + 150, "all-adjust": BLOCK + 150, "learning": 2000}


def assert_same_result(got: EpisodeResult, want: EpisodeResult) -> None:
    """Every field equal but the engine: numbers exactly, the report's JSON values and arrays
    exactly."""
    for f in fields(EpisodeResult):
        a, b = getattr(got, f.name), getattr(want, f.name)
        if f.name == "engine":
            continue
        if f.name == "arrays":
            assert a.keys() == b.keys()
            for key in b:
                np.testing.assert_array_equal(a[key], b[key], err_msg=key)
        elif f.name == "weight_trace":
            assert a is None and b is None
        else:
            assert a == b, f"{f.name}: {a!r} != {b!r}"


def reference(
    sc: Scenario, mode: str, seeds: list[int], steps: int
) -> tuple[list[EpisodeResult], StepView]:
    """`run_episodes` with the kinematic twin, and what it showed after the last step."""
    last: list[StepView] = []

    def keep(view: StepView) -> None:
        last[:] = [view]

    return run_episodes(sc, mode, "kinematic", seeds, steps, on_step=keep), last[0]


def assert_same_run(sc: Scenario, mode: str, seeds: list[int], steps: int) -> list[EpisodeResult]:
    got, state = run_twin_state(sc, mode, seeds, steps)
    want, view = reference(sc, mode, seeds, steps)
    assert len(got) == len(want) == len(seeds)
    for g, w in zip(got, want, strict=True):
        assert (g.engine, w.engine) == ("compiled", "reference")
        assert_same_result(g, w)
    np.testing.assert_array_equal(state["poses"], view.robot_poses)
    np.testing.assert_array_equal(state["target_pos"], view.target_positions)
    np.testing.assert_array_equal(state["wheels"], view.wheel_speeds)
    np.testing.assert_array_equal(state["weights"], view.weights)
    return want


@pytest.mark.parametrize("mode", list(STEPS))
@pytest.mark.parametrize(("name", "group"), CASES)
def test_episodes_equal_the_reference_bit_for_bit(name: str, group: str, mode: str) -> None:
    sc = Scenario.preset(name, group)
    results = assert_same_run(sc, mode, SEEDS, STEPS[mode])
    assert any(r.mean_targets_observed > 0 for r in results)  # targets were met
    if sc.n_targets > 1:
        assert any(r.waste_steps > 0 for r in results)  # robots shared a target
    if mode == "learning":
        assert all(len(r.policy_report["trace_11"]["values"]) == 2 for r in results)
        assert any(r.policy_report["weight_difference_11"] is not None for r in results)


@pytest.mark.parametrize(
    ("rule", "scope", "recovery"),
    [("per-step", "target", "per-step"), ("per-encounter", "robot", "on-loss")],
)
def test_all_adjust_variants_equal_the_reference(rule: str, scope: str, recovery: str) -> None:
    params = AllAdjustParams(rule=rule, scope=scope, recovery=recovery, robot_near_target=0.35)
    assert_same_run(Scenario.preset("3t3r", all_adjust=params), "all-adjust", [5, 6], 600)


def test_a_batch_equals_its_episodes_alone() -> None:
    sc = Scenario.preset("3t3r", "heterogeneous")
    seeds = [7, 3, 11]
    batch = run_twin_episodes(sc, "learning", seeds, BLOCK + 20)
    for seed, together in zip(seeds, batch, strict=True):
        assert_same_result(run_twin_episodes(sc, "learning", [seed], BLOCK + 20)[0], together)


@pytest.mark.parametrize(("mode", "backend", "steps", "what"), [
    ("tests.policies:Custom", "kinematic", 10, "mode"),
    ("learning", "mujoco", 10, "backend"),
    ("apf", "kinematic", 0, "steps"),
])  # fmt: skip
def test_refuses_what_it_does_not_run(mode: str, backend: str, steps: int, what: str) -> None:
    with pytest.raises(ConfigError, match=f"^{what}: "):
        run_twin_episodes(Scenario.preset("1t2r"), mode, [0], steps, backend=backend)
