"""Whole episodes: every mode on both backends, batch = singles, repeatability, full length.

Invariants used below, derived from the metric definitions for 1t2r (1 target, 2 robots): the
minimum cover is 1 when the target is observed and 0 otherwise, so unneeded robots per step are
2 - (targets observed), and the means satisfy mean_unneeded_robots = 2 - mean_targets_observed;
free robots (no target in range) per step are 2 - observers, where observers = observed + waste
(a waste step has both robots on the target), so mean_free_robots = 2 - mean_targets_observed
- waste_steps / steps; a waste step is an observed step, so waste_steps <= steps *
mean_targets_observed. In any museum a free robot is unneeded: free <= unneeded.
"""

from __future__ import annotations

import json
import math
from functools import cache

import numpy as np
import pytest

from museum_mj import Scenario
from museum_mj.episode import EpisodeResult, StepView, run_episode, run_episodes
from museum_mj.sim.scenario import ConfigError

MODES = ("apf", "all-adjust", "learning")
BACKENDS = ("mujoco", "kinematic")
SHORT = 2000  # control steps of the short runs (64 s of simulated time)
SC = Scenario.preset("1t2r")
ACTIONS = set(SC.learning.actions)
SUMMARY_KEYS = {
    "mode",
    "backend",
    "engine",
    "scenario",
    "group",
    "seed",
    "steps",
    "control_dt",
    "waste_steps",
    "waste_time_s",
    "mean_targets_observed",
    "targets_observed_fraction",
    "mean_free_robots",
    "mean_unneeded_robots",
    "video",
}
LEARNER_KEYS = {"learned_weights", "weight_difference_11", "draw_11", "trace_11"}


@cache
def single(mode: str, backend: str, seed: int, steps: int = SHORT) -> EpisodeResult:
    """One episode, computed once per module (the repeatability test recomputes on purpose)."""
    return run_episode(SC, mode, backend, seed, steps=steps)


def assert_same(a: EpisodeResult, b: EpisodeResult) -> None:
    """Bit-identical metrics, learned tables and weight traces."""
    assert a.summary() == b.summary()
    assert a.arrays.keys() == b.arrays.keys()
    for name in ("weight_trace", *a.arrays):
        x = getattr(a, name, None) if name == "weight_trace" else a.arrays[name]
        y = getattr(b, name, None) if name == "weight_trace" else b.arrays[name]
        if x is None or y is None:
            assert x is None and y is None, name
        else:
            np.testing.assert_array_equal(x, y, err_msg=name)


def check_result(
    res: EpisodeResult,
    sc: Scenario,
    mode: str,
    backend: str,
    seed: int,
    steps: int,
    traced: bool = True,
) -> None:
    assert (res.mode, res.backend, res.scenario, res.group) == (mode, backend, sc.name, sc.group)
    assert res.seed == seed and type(res.seed) is int
    assert res.steps == steps and res.control_dt == sc.control_dt
    assert type(res.waste_steps) is int and 0 <= res.waste_steps <= steps
    for name in (
        "waste_time_s",
        "mean_targets_observed",
        "targets_observed_fraction",
        "mean_free_robots",
        "mean_unneeded_robots",
    ):
        value = getattr(res, name)
        assert type(value) is float and math.isfinite(value), name
    assert res.waste_time_s == pytest.approx(res.waste_steps * sc.control_dt, rel=1e-12)
    assert 0.0 <= res.mean_targets_observed <= sc.n_targets
    assert res.targets_observed_fraction == pytest.approx(res.mean_targets_observed / sc.n_targets)
    assert 0.0 <= res.mean_free_robots <= res.mean_unneeded_robots + 1e-12
    assert res.mean_unneeded_robots <= sc.n_robots
    if sc.n_targets == 1:
        assert res.mean_unneeded_robots == pytest.approx(
            sc.n_robots - res.mean_targets_observed, abs=1e-12
        )
        assert res.waste_steps <= round(res.mean_targets_observed * steps)
    if sc.n_targets == 1 and sc.n_robots == 2:
        assert res.mean_free_robots == pytest.approx(
            2 - res.mean_targets_observed - res.waste_steps / steps, abs=1e-12
        )
    summary = res.summary()
    assert set(summary) == SUMMARY_KEYS | (LEARNER_KEYS if mode == "learning" else set())
    json.dumps(summary)  # plain JSON types only
    assert res.video is None

    if traced:
        trace = res.weight_trace
        assert trace.shape == (steps, sc.n_robots) and np.isfinite(trace).all()
        if mode == "apf":
            np.testing.assert_array_equal(trace, 1.0)
        elif mode == "all-adjust":
            assert trace.min() >= np.float32(sc.all_adjust.min_weight) and trace.max() <= 1.0
        else:
            assert set(np.unique(trace).tolist()) <= ACTIONS
    if mode == "learning":
        assert res.policy_report.keys() == LEARNER_KEYS
        size = sc.learning.max_count + 1
        assert res.arrays["state_action_values"].shape == (sc.n_robots, size, size, len(ACTIONS))
        assert np.isfinite(res.arrays["state_action_values"]).all()
        assert len(res.policy_report["learned_weights"]) == sc.n_robots
        for table in res.policy_report["learned_weights"]:
            for key, w in table.items():
                a, b = (int(x) for x in key.strip("()").split(","))
                assert 0 <= a <= sc.learning.max_count and 0 <= b <= sc.learning.max_count
                assert w in ACTIONS
        if res.policy_report["weight_difference_11"] is None:
            assert res.policy_report["draw_11"] is None
        else:
            assert type(res.policy_report["draw_11"]) is bool
            assert res.policy_report["draw_11"] == (
                res.policy_report["weight_difference_11"] == 0.0
            )
            t0, t1 = (
                res.policy_report["learned_weights"][0],
                res.policy_report["learned_weights"][1],
            )
            assert res.policy_report["weight_difference_11"] == t0["(1, 1)"] - t1["(1, 1)"]
    else:
        assert res.policy_report == {} and res.arrays == {}


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("mode", MODES)
def test_every_mode_on_both_backends(mode, backend):
    res = single(mode, backend, 0)
    check_result(res, SC, mode, backend, 0, SHORT)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("mode", MODES)
def test_batch_equals_separate_episodes(mode, backend):
    views: list[StepView] = []
    batch = run_episodes(
        SC, mode, backend, seeds=[0, 1, 2], steps=SHORT, record_trace=True, on_step=views.append
    )
    assert [r.seed for r in batch] == [0, 1, 2]
    for seed, res in zip((0, 1, 2), batch, strict=True):
        assert_same(res, single(mode, backend, seed))
    # different seeds really are different episodes (not merely a different seed label): the
    # robots end elsewhere (the summaries may coincide when no robot met the target)
    final = views[-1].robot_poses
    assert not np.array_equal(final[0], final[1])
    assert not np.array_equal(views[-1].target_positions[0], views[-1].target_positions[1])


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("mode", MODES)
def test_same_seed_repeats_exactly(mode, backend):
    again = run_episode(SC, mode, backend, 0, steps=SHORT)
    assert_same(again, single(mode, backend, 0))


@pytest.mark.parametrize("backend", BACKENDS)
def test_3t3r_heterogeneous_short(backend):
    sc = Scenario.preset("3t3r", group="heterogeneous")
    res = run_episode(sc, "learning", backend, seed=4, steps=500)
    check_result(res, sc, "learning", backend, 4, 500)


def test_on_step_sees_every_step():
    views: list[StepView] = []
    res = run_episode(SC, "all-adjust", "kinematic", 3, steps=50, on_step=views.append)
    assert [v.step for v in views] == list(range(50))
    for v in views:
        assert v.time == pytest.approx((v.step + 1) * SC.control_dt)
        assert v.robot_poses.shape == (1, 2, 3) and v.target_positions.shape == (1, 1, 2)
        assert v.weights.shape == (1, 2) and v.observers.shape == (1, 1)
    np.testing.assert_array_equal(np.array([v.weights[0] for v in views]), res.weight_trace)
    # waste steps are the steps with 2 observers of the target
    assert res.waste_steps == sum(int(v.observers[0, 0] >= 2) for v in views)


def test_no_trace_by_default_in_run_episodes():
    res = run_episodes(SC, "apf", "kinematic", seeds=[5], steps=20)[0]
    assert res.weight_trace is None
    check_result(res, SC, "apf", "kinematic", 5, 20, traced=False)


@pytest.mark.parametrize("bad", [0, -1, 2.5])
def test_bad_steps_raise_config_error(bad):
    with pytest.raises(ConfigError, match="steps"):
        run_episode(SC, "apf", "kinematic", 0, steps=bad)


def test_unknown_mode_and_backend_raise_config_error():
    with pytest.raises(ConfigError, match="mode"):
        run_episode(SC, "nope", "kinematic", 0, steps=10)
    with pytest.raises(ConfigError, match="backend"):
        run_episode(SC, "apf", "nope", 0, steps=10)


# Every mode at full length on the twin, and the learner on mujoco: test_claim.py runs apf and
# all-adjust for 20000 steps on mujoco already.
FULL = [(mode, "kinematic") for mode in MODES] + [("learning", "mujoco")]


@pytest.mark.slow
@pytest.mark.parametrize(("mode", "backend"), FULL)
def test_full_default_episode(mode, backend):
    # the paper's 20000 steps (640 s), two seeds batched (about 6 s kinematic, 11 s mujoco)
    results = run_episodes(SC, mode, backend, seeds=[0, 1], record_trace=True)
    assert SC.steps == 20000
    for seed, res in zip((0, 1), results, strict=True):
        check_result(res, SC, mode, backend, seed, 20000)
        # prefix: the first SHORT steps of the long episode are the short episode
        short = single(mode, backend, seed)
        np.testing.assert_array_equal(res.weight_trace[:SHORT], short.weight_trace)
