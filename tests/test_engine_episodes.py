"""Whole episodes on the compiled engine (issue 14) against the reference engine.

Every built-in mode on the paper's scenarios, both groups, a few seeds, over more than one
512-step block of pre-drawn numbers (the learner past a trace window), on the kinematic twin:
every field of every `EpisodeResult` and the final poses, target positions, wheel speeds and
weights are equal, bit for bit. Then the step-by-step path: every `StepView` and the weight
trace equal on the twin, and every result on MuJoCo (where only the controllers are
compiled) and on a batch passed in. A batch equals its episodes run alone, and what the
compiled engine does not run is refused.
"""

from __future__ import annotations

from dataclasses import fields, replace

import numpy as np
import pytest

pytest.importorskip("warp", reason="warp-lang is not installed: the compiled engine needs it")

from museum_mj import Scenario  # noqa: E402
from museum_mj.engine.episodes import run_compiled_episodes, run_compiled_state  # noqa: E402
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
            if b is None:
                assert a is None
            else:
                assert a.dtype == b.dtype
                np.testing.assert_array_equal(a, b)
        else:
            assert a == b, f"{f.name}: {a!r} != {b!r}"


def reference(
    sc: Scenario, mode: str, seeds: list[int], steps: int
) -> tuple[list[EpisodeResult], StepView]:
    """`run_episodes` with the kinematic twin, and what it showed after the last step."""
    last: list[StepView] = []

    def keep(view: StepView) -> None:
        last[:] = [view]

    return run_episodes(sc, mode, "kinematic", seeds, steps, on_step=keep,
                        engine="reference"), last[0]  # fmt: skip


def assert_same_run(sc: Scenario, mode: str, seeds: list[int], steps: int) -> list[EpisodeResult]:
    got, state = run_compiled_state(sc, mode, "kinematic", seeds, steps)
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
    batch = run_compiled_episodes(sc, "learning", "kinematic", seeds, BLOCK + 20)
    for seed, together in zip(seeds, batch, strict=True):
        alone = run_compiled_episodes(sc, "learning", "kinematic", [seed], BLOCK + 20)[0]
        assert_same_result(alone, together)


def test_the_twins_episodes_are_the_same_on_any_number_of_host_threads() -> None:
    """The twin runs in lanes, a lane's step its next block of draws and one launch
    (`engine.episodes._run_blocks`): four lanes taken in turn by one thread, or seven (one
    per episode) by 2, 3 or 16 threads as they come, over three blocks; every result and
    the whole final state are the same."""
    sc = Scenario.preset("3t3r", "heterogeneous")
    seeds = [7, 3, 11, 0, 5, 2, 9]
    steps = 2 * BLOCK + 20
    one, one_state = run_compiled_state(sc, "learning", "kinematic", seeds, steps, threads=1)
    for threads in (2, 3, 16):  # 16: capped at one thread per episode
        got, state = run_compiled_state(sc, "learning", "kinematic", seeds, steps,
                                        threads=threads)  # fmt: skip
        for g, w in zip(got, one, strict=True):
            assert_same_result(g, w)
        for key, want in one_state.items():
            np.testing.assert_array_equal(state[key], want, err_msg=f"{key}, {threads} threads")


@pytest.mark.parametrize("backend", ["mujoco", "kinematic"])
def test_the_step_by_step_path_is_the_same_on_any_number_of_host_threads(backend: str) -> None:
    """Act and observe launched per share around the physics (MuJoCo, or the twin with a
    per-step hook): every view, result and MuJoCo's own final state as on one thread."""
    from museum_mj.sim.backends import make_batch

    sc = Scenario.preset("3t3r")
    seeds, steps = [4, 1, 8, 2, 6], 40
    runs = {}
    for threads in (1, 3):
        sim = make_batch(sc, backend, seeds) if backend == "mujoco" else backend
        views: list[StepView] = []
        results = run_episodes(sc, "learning", sim, seeds, steps, on_step=views.append,
                               engine="compiled", threads=threads)  # fmt: skip
        runs[threads] = results, views, None if isinstance(sim, str) else sim.robot_poses()
    (want, want_views, want_poses), (got, got_views, got_poses) = runs[1], runs[3]
    for g, w in zip(got, want, strict=True):
        assert_same_result(g, w)
    assert_same_views(got_views, want_views)
    if want_poses is not None:
        np.testing.assert_array_equal(got_poses, want_poses)


@pytest.mark.parametrize("mode", ["learning", "all-adjust"])
def test_mujoco_in_lanes_equals_one_batch_and_leaves_it_in_the_same_state(mode: str) -> None:
    """MuJoCo on 1, 2 and 3 threads runs in lanes (one, four, six), a block of control steps
    per launch of the lane kernel, which calls each lane's physics itself (`engine.lanes`):
    every result, and MuJoCo's whole state, step count and last commands afterwards, as one
    batch stepped step by step from the host (the path of a weight trace); the batch then
    steps on alike."""
    from museum_mj.sim.backends.mujoco import MujocoBackend
    from museum_mj.sim.backends.mujoco_checks import STATE_FIELDS

    sc = Scenario.preset("3t3r", "heterogeneous")
    seeds, steps = [4, 1, 8, 2, 6, 9, 3], BLOCK + 30  # past a block of draws
    runs = {}
    for threads in (0, 1, 2, 3):  # 0: one batch, step by step
        sim = MujocoBackend(sc, seeds, max(1, threads))
        results = run_episodes(sc, mode, sim, seeds, steps, record_trace=threads == 0,
                               engine="compiled")  # fmt: skip
        after = {name: sim._batch.bind(name).copy() for name in STATE_FIELDS}
        after["wheels"], after["count"] = sim.wheel_speeds.copy(), sim.step_count
        sim.step()  # on, on the host: the state the lanes left is the batch's own
        after["next"] = sim.robot_poses()
        runs[threads] = results, after
    want, want_after = runs[0]
    assert want_after["count"] == steps
    for threads in (1, 2, 3):
        got, after = runs[threads]
        for g, w in zip(got, want, strict=True):
            assert g.weight_trace is None
            assert_same_result(g, replace(w, weight_trace=None))
        for key, value in want_after.items():
            np.testing.assert_array_equal(after[key], value, err_msg=f"{key}, {threads} threads")


def test_the_shares_cover_the_batch_once_in_order_and_every_launch_runs() -> None:
    from museum_mj.engine.shares import Shares

    for n, threads in ((7, 2), (100, 2), (3, 4), (10, 1), (5, 3), (2, 8)):
        with Shares(n, threads) as shares:
            starts = [a for a, _ in shares.bounds]
            assert [b for _, b in shares.bounds] == [*starts[1:], n] and starts[0] == 0
            assert len(shares.bounds) == min(n, threads)
            assert all(b > a for a, b in shares.bounds)
            ran: list[int] = []
            shares.launch([Recorded(i, ran) for i in range(len(shares.bounds))])
            assert sorted(ran) == list(range(len(shares.bounds)))


class Recorded:
    """A stand-in for a recorded launch: appends its number to `ran` when launched."""

    def __init__(self, i: int, ran: list[int]):
        self.i, self.ran = i, ran

    def launch(self) -> None:
        self.ran.append(self.i)


def test_the_host_threads_come_from_the_call_the_variable_or_the_cores(monkeypatch) -> None:
    import os

    from museum_mj.engine.shares import MIN_SHARE, THREADS_VARIABLE, kernel_threads

    monkeypatch.delenv(THREADS_VARIABLE, raising=False)
    cores = len(os.sched_getaffinity(0))
    assert kernel_threads(100 * MIN_SHARE) == cores
    assert kernel_threads(2 * MIN_SHARE - 1) == 1  # a share of fewer is not worth a thread
    assert kernel_threads(100 * MIN_SHARE, per_step=True) == 1  # a hand-off every step
    assert kernel_threads(100, 2, per_step=True) == 2  # unless asked for
    assert kernel_threads(1) == 1 and kernel_threads(100, 3) == 3 and kernel_threads(2, 5) == 2
    monkeypatch.setenv(THREADS_VARIABLE, "1")
    assert kernel_threads(100) == 1 and kernel_threads(100, 2) == 2  # the call decides first
    monkeypatch.setenv(THREADS_VARIABLE, "2")
    assert kernel_threads(100, per_step=True) == 2  # the variable is asking
    for bad in ("0", "two", "-1", ""):
        monkeypatch.setenv(THREADS_VARIABLE, bad)
        with pytest.raises(ConfigError, match=f"^{THREADS_VARIABLE}: need a positive integer"):
            kernel_threads(10)
    monkeypatch.delenv(THREADS_VARIABLE)
    for bad in (0, -2, 1.5, True):
        with pytest.raises(ConfigError, match="^threads: need a positive integer"):
            kernel_threads(10, bad)


def test_the_sweeps_worker_processes_run_the_twin_on_one_thread_each(monkeypatch) -> None:
    """Two workers are already a process per core: each batch's kernels get one thread."""
    import museum_mj.episode
    from museum_mj.lab.grid import Configuration
    from museum_mj.lab.tasks import Task, run_task

    seen = []
    real = museum_mj.episode.run_episodes

    def spy(*args, threads=None, **kw):
        seen.append(threads)
        return real(*args, threads=threads, **kw)

    monkeypatch.setattr(museum_mj.episode, "run_episodes", spy)
    sc = Scenario.preset("1t2r", steps=5)
    task = Task(Configuration("default", sc, {}, "f" * 16), "apf", "kinematic", (0, 1), "g")
    run_task(task, 1)
    run_task(task)
    assert seen == [1, None]


def views_of(sc: Scenario, mode: str, backend: object, seeds: list[int], steps: int,
             engine: str) -> tuple[list[EpisodeResult], list[StepView]]:  # fmt: skip
    views: list[StepView] = []
    results = run_episodes(sc, mode, backend, seeds, steps, record_trace=True,
                           on_step=views.append, engine=engine)  # fmt: skip
    return results, views


def assert_same_views(got: list[StepView], want: list[StepView]) -> None:
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        for f in fields(StepView):
            a, b = getattr(g, f.name), getattr(w, f.name)
            np.testing.assert_array_equal(a, b, err_msg=f"step {w.step}: {f.name}")
            assert np.asarray(a).dtype == np.asarray(b).dtype, f.name


@pytest.mark.parametrize("mode", list(STEPS))
def test_step_by_step_twin_shows_what_the_reference_shows(mode: str) -> None:
    """With on_step and record_trace the twin runs one launch per step: the same views after
    every step, the same weight trace, the same results."""
    sc = Scenario.preset("3t3r", "heterogeneous")
    got, got_views = views_of(sc, mode, "kinematic", [4, 9], BLOCK + 30, "compiled")
    want, want_views = views_of(sc, mode, "kinematic", [4, 9], BLOCK + 30, "reference")
    assert_same_views(got_views, want_views)
    for g, w in zip(got, want, strict=True):
        assert w.weight_trace is not None
        assert_same_result(g, w)


@pytest.mark.parametrize("mode", list(STEPS))
@pytest.mark.parametrize("name", ["1t2r", "3t3r"])
def test_mujoco_with_compiled_controllers_equals_the_reference(name: str, mode: str) -> None:
    """Real physics between the compiled act and observe: bit-equal results, views, trace."""
    sc = Scenario.preset(name, "heterogeneous")
    got, got_views = views_of(sc, mode, "mujoco", [3, 5], 120, "compiled")
    want, want_views = views_of(sc, mode, "mujoco", [3, 5], 120, "reference")
    assert_same_views(got_views, want_views)
    for g, w in zip(got, want, strict=True):
        assert (g.backend, g.engine, w.engine) == ("mujoco", "compiled", "reference")
        assert_same_result(g, w)
    assert any(v.observers.any() for v in want_views)  # targets were met


def test_a_batch_passed_in_is_reset_and_stepped() -> None:
    """A backend built elsewhere (as the sweep and the bench pass one) runs stepwise."""
    from museum_mj.sim.backends import make_batch

    sc = Scenario.preset("1t2r")
    sim = make_batch(sc, "kinematic", [1, 2])
    got = run_episodes(sc, "learning", sim, [3, 8], 300, engine="compiled")
    want = run_episodes(sc, "learning", "kinematic", [3, 8], 300, engine="reference")
    assert sim.seeds == [3, 8] and sim.step_count == 300
    for g, w in zip(got, want, strict=True):
        assert_same_result(g, w)
    np.testing.assert_array_equal(sim.robot_poses(), run_compiled_state(
        sc, "learning", "kinematic", [3, 8], 300)[1]["poses"])  # fmt: skip


def test_the_default_engine_is_compiled_for_the_paper_modes_only() -> None:
    sc = Scenario.preset("1t2r")
    assert run_episodes(sc, "apf", "kinematic", [0], 5)[0].engine == "compiled"
    for backend in ("kinematic", "mujoco"):  # a plug-in policy runs the NumPy controllers
        plug_in = run_episodes(sc, "tests.policies_for_tests:HalfWeight", backend, [0], 5)
        assert (plug_in[0].engine, plug_in[0].backend) == ("reference", backend)
    with pytest.raises(ConfigError, match="^engine: the compiled engine runs only"):
        run_episodes(sc, "tests.policies_for_tests:HalfWeight", "kinematic", [0], 5,
                     engine="compiled")  # fmt: skip
    with pytest.raises(ConfigError, match="^engine: must be one of"):
        run_episodes(sc, "apf", "kinematic", [0], 5, engine="numba")


@pytest.mark.parametrize(("mode", "backend", "steps", "what"), [
    ("tests.policies:Custom", "kinematic", 10, "mode"),
    ("learning", "nowhere", 10, "backend"),
    ("apf", "kinematic", 0, "steps"),
])  # fmt: skip
def test_refuses_what_it_does_not_run(mode: str, backend: str, steps: int, what: str) -> None:
    with pytest.raises(ConfigError, match=f"^{what}: "):
        run_compiled_episodes(Scenario.preset("1t2r"), mode, backend, [0], steps)


def test_a_packed_launch_computes_what_the_launch_does_and_keeps_its_arrays_alive() -> None:
    """`engine.shares.packed`: one native call with the arguments packed once, on arrays
    the caller no longer holds (the struct holds only their addresses)."""
    import gc
    import weakref

    from museum_mj.engine import kernels
    from museum_mj.engine._warp import wp
    from museum_mj.engine.shares import packed

    xy = np.random.default_rng(3).normal(size=(50, 2))

    def recorded() -> tuple:
        a = wp.array(xy, dtype=wp.float64, device="cpu")
        out = wp.zeros(50, dtype=wp.float64, device="cpu")
        launch = wp.launch(kernels.hypot_kernel, dim=50, inputs=[a, out], device="cpu",
                           record_cmd=True)  # fmt: skip
        return packed(launch), weakref.ref(a), weakref.ref(out)

    run, a, out = recorded()
    assert hasattr(run, "keep")  # packed: this Warp's launch is laid out as `packed` reads it
    gc.collect()
    assert a() is not None and out() is not None
    run()
    np.testing.assert_array_equal(out().numpy(), np.hypot(xy[:, 0], xy[:, 1]))
