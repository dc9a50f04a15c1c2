"""The benchmark at tiny sizes reports every figure, consistently (its speed is not tested)."""

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from museum_mj.engine import episodes as compiled_episodes
from museum_mj.episode import ENGINES
from museum_mj.lab import bench, bench_twin
from museum_mj.lab import grid as grids
from museum_mj.lab.bench import paper_grid_minutes
from museum_mj.lab.bench_mujoco import idle_physics, mujoco_engines
from museum_mj.sim.scenario import Scenario

TOP = {"quick", "repeats", "machine", "engines", "results_equal", "twin", "mujoco",
       "paper_grid", "compile", "team_scaling", "render_fps"}  # fmt: skip
TINY = bench.Sizes(batch=2, repeats=1, twin_work=8, mujoco_steps=3, team_robots=(2, 3),
                   team_work=6, render_frames=2, workers=2)  # fmt: skip
SWEEP_BATCH = 3  # a sweep batch other than the bench's own: both are measured
# one round: each ratio (the median of the rounds' ratios) is then exactly that of the medians


def positive(x):
    return isinstance(x, float) and math.isfinite(x) and x > 0


@pytest.fixture
def tiny(monkeypatch):
    monkeypatch.setattr(bench, "QUICK", TINY)
    monkeypatch.setattr(grids, "BATCH_EPISODES", SWEEP_BATCH)


def report_of(capsys, argv):
    assert bench.main(argv) == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def check_rates(r, engines):
    assert all(positive(r[e]) for e in engines)
    if len(engines) == 2:
        assert r["ratio"] == pytest.approx(r["compiled"] / r["reference"])
    else:
        assert "ratio" not in r


def test_quick_bench_json_is_complete_and_consistent(tiny, tmp_path, capsys):
    path = tmp_path / "results" / "bench.json"
    report = report_of(capsys, ["--quick", "--json", "--out", str(path)])
    assert json.loads(path.read_text()) == report  # --out: the same report, as a file
    assert list(path.parent.iterdir()) == [path]
    assert report.keys() == TOP
    assert report["engines"] == list(ENGINES) and report["results_equal"] is True
    assert report["machine"]["cores"] >= 1 and report["machine"]["mujoco"]
    twin = report["twin"]
    assert twin["batches"] == [TINY.batch, SWEEP_BATCH] and twin["mode"] == "learning"
    for by_batch in twin["episode_steps_per_s"].values():
        assert by_batch.keys() == {"2", "3"}
        for batch, r in by_batch.items():
            short = bench_twin.run_steps(TINY.twin_work, int(batch))
            long = bench_twin.run_steps(TINY.twin_work * bench_twin.LONG_RUN, int(batch))
            assert r["steps"] == {"reference": short, "compiled": long, **(
                {bench_twin.ONE_THREAD: long} if bench_twin.ONE_THREAD in r else {})}  # fmt: skip
            check_rates(r, ENGINES)
    mj = report["mujoco"]
    assert mj["batch_episodes"] == TINY.batch and mj["threads"] == 2
    for r in mj["episode_steps_per_s"].values():
        check_rates(r, ENGINES)
    replay = mj["replay"]
    assert replay["same_trajectory"] is True  # the replay retraces the pipeline's motion
    raw = replay["control_steps_per_s"]
    assert raw.keys() == {"1_thread", "2_threads", "2_lanes", "2_lanes_blocks"}
    assert all(positive(rate) for rate in raw.values())
    assert replay["thread_scaling"] == pytest.approx(raw["2_threads"] / raw["1_thread"])
    ways = ("2_threads", "2_lanes", "2_lanes_blocks")
    assert replay["fastest"] == max(ways, key=raw.get)  # one round: its lowest time
    fastest = raw[replay["fastest"]]
    assert positive(mj["pipeline_thread_scaling"])
    assert positive(mj["controllers_share"])  # the controllers alone over the pipeline
    for e, ratio in mj["pipeline_to_replay_ratio"].items():
        assert ratio == pytest.approx(mj["episode_steps_per_s"]["3t3r"][e] / fastest)
        assert mj["pipeline_to_batch_replay_ratio"][e] == pytest.approx(
            mj["episode_steps_per_s"]["3t3r"][e] / raw["2_threads"])  # fmt: skip
    grid = report["paper_grid"]
    assert grid["kinematic_batch_episodes"] == SWEEP_BATCH and grid["kinematic_workers"] == 2
    sweep, mj_rates = grid["kinematic_sweep_episode_steps_per_s"], mj["episode_steps_per_s"]
    for e in ENGINES:
        assert grid["kinematic_minutes"][e] == pytest.approx(
            paper_grid_minutes(sweep["3t3r"][e], sweep["1t2r"][e]))  # fmt: skip
        assert grid["mujoco_minutes"][e] == pytest.approx(
            paper_grid_minutes(mj_rates["3t3r"][e], mj_rates["1t2r"][e]))  # fmt: skip
    c = report["compile"]
    assert positive(c["first_call_s"]) and isinstance(c["kernel_cache_filled"], bool)
    assert c["cold_first_call_s"] is None  # only with --cold-compile
    team = report["team_scaling"]
    assert team["robots"] == [2, 3]
    assert team["steps"] == bench_twin.run_steps(TINY.team_work, TINY.batch)
    rates, us = np.array(team["episode_steps_per_s"]), np.array(team["us_per_episode_step"])
    assert np.all(rates > 0) and np.allclose(rates * us, 1e6)
    assert team["exponent"] == pytest.approx(np.polyfit(np.log([2, 3]), np.log(us), 1)[0])
    assert team["step_exponents"] == [pytest.approx(team["exponent"])]  # two sizes: one slope
    assert positive(report["render_fps"]) or report["render_fps"] is None
    text = bench.format_report(report)
    for line in ("results equal on every configuration timed", "3t3r  batch     3",
                 "same trajectory as the pipeline: yes",
                 "pipeline / replay (the fastest): compiled",
                 "kinematic (2 sweep workers, batch of 3)", "R  3:", "pipeline on 2 threads over 1",
                 "up to the bound of 32", "of the pipeline's time"):  # fmt: skip
        assert line in text, line


def test_one_engine_alone_has_no_ratios(tiny, capsys):
    report = report_of(capsys, ["--quick", "--json", "--engine", "reference"])
    assert report["engines"] == ["reference"] and report["results_equal"] is None
    for r in report["twin"]["episode_steps_per_s"]["3t3r"].values():
        check_rates(r, ["reference"])
    assert report["mujoco"]["pipeline_to_replay_ratio"].keys() == {"reference"}
    assert report["mujoco"]["pipeline_thread_scaling"] is None  # a compiled figure
    assert report["mujoco"]["controllers_share"] is None  # so is this one
    assert report["team_scaling"] is None  # the team-size section measures the compiled engine
    assert "team size" not in bench.format_report(report)


def differing(only_on=None):
    """A compiled engine whose results are those of the wrong episodes (on `only_on`)."""
    real = compiled_episodes.run_compiled_episodes

    def run(sc, mode, backend, *args):
        results = real(sc, mode, backend, *args)
        name = backend if isinstance(backend, str) else backend.name
        return results[::-1] if only_on in (None, name) else results

    return run


def test_engines_that_differ_exit_1_in_one_line_and_nothing_is_timed(tiny, monkeypatch, capsys):
    timed = []
    monkeypatch.setattr(compiled_episodes, "run_compiled_episodes", differing())
    monkeypatch.setattr(bench_twin, "alternate_times", lambda *a: timed.append(a))
    assert bench.main(["--quick", "--json"]) == 1
    out, err = capsys.readouterr()
    assert out == "" and timed == []
    assert err.splitlines() == [
        "museum_mj.bench: error: the compiled engine's results differ from the reference's on "
        "1t2r learning, kinematic, batch of 2: no speed is reported"
    ]


def test_engines_that_differ_on_mujoco_are_not_timed(monkeypatch):
    timed = []
    monkeypatch.setattr(compiled_episodes, "run_compiled_episodes", differing("mujoco"))
    monkeypatch.setattr("museum_mj.lab.bench_mujoco.alternate_times", lambda *a: timed.append(a))
    with pytest.raises(bench_twin.EngineMismatch, match="1t2r learning, mujoco, batch of 2"):
        mujoco_engines(ENGINES, 2, 3, 1)
    assert timed == []


def test_the_sweep_rate_runs_the_twin_as_the_sweep_does(monkeypatch):
    """By name: the compiled engine steps the twin in its kernel only then (a batch object is
    stepped on the host, per step)."""
    import museum_mj.episode

    real, seen = museum_mj.episode.run_episodes, []

    def spy(sc, mode, backend, *args, **kw):
        seen.append(backend if isinstance(backend, str) else type(backend).__name__)
        return real(sc, mode, backend, *args, **kw)

    monkeypatch.setattr(museum_mj.episode, "run_episodes", spy)
    jobs = [(Scenario.preset("1t2r"), e) for e in ENGINES]
    assert all(positive(r) for r in bench.sweep_rates(jobs, 2, 3, workers=1))
    assert bench.pipeline(Scenario.preset("1t2r"), "mujoco", 2, 3, "compiled") > 0
    assert seen == ["kinematic"] * 4 + ["MujocoBackend"] * 2  # warm-up and timed run each


def test_timed_runs_are_whole_blocks_of_draws():
    block = bench_twin.BLOCK
    assert [bench_twin.run_steps(w, 100) for w in (300, 100 * block, 230 * block)] == [
        3, block, 2 * block]  # fmt: skip
    assert bench_twin.run_steps(100 * block, 400) == block  # a quarter block: one whole block


def test_ratios_are_medians_of_paired_rounds():
    """A round where the machine was slow for one engine moves the ratio less than it moves
    that engine's median; both rates stay work / median time."""
    r = bench_twin.rates({"compiled": [1.0, 2.0, 3.0], "reference": [30.0, 10.0, 20.0]}, 6)
    assert r["compiled"] == 3.0 and r["reference"] == 0.3
    assert r["ratio"] == pytest.approx(20 / 3)  # rounds: 30, 5, 6.67; the medians' ratio: 10


def test_rounds_alternate_their_order_and_keep_each_runs_own_seconds():
    """A drift of the machine within a round cancels over two rounds: the second runs the
    first's order backwards. Each run's seconds are what it returns (a replay times itself)."""
    calls, rounds = [], []

    def run(name: str, seconds: float):
        return lambda: calls.append(name) or seconds

    times = bench_twin.alternate_seconds(
        {"a": run("a", 1.0), "b": run("b", 2.0), "c": run("c", 3.0)}, 3, rounds.append
    )
    assert calls == ["a", "b", "c", "c", "b", "a", "a", "b", "c"]
    assert rounds == [0, 1, 2]
    assert times == {"a": [1.0] * 3, "b": [2.0] * 3, "c": [3.0] * 3}


def test_the_replay_rated_against_is_the_one_of_the_lowest_median_time():
    """Not each round's fastest: the lucky round of one way must not become the denominator."""
    from museum_mj.lab.bench_mujoco import fastest_way

    times = {
        "2_threads": [1.0, 5.0, 5.0],
        "2_lanes": [4.0, 4.0, 4.0],
        "2_lanes_blocks": [6.0, 1.0, 6.0],
    }
    assert fastest_way(times) == "2_lanes"


def test_a_ratio_of_runs_of_different_lengths_is_one_of_rates():
    """The compiled twin's runs do `LONG_RUN` times the reference's work: each round's ratio
    is of the two rates, not of the two times."""
    times = {"compiled": [1.0, 2.0, 3.0], "reference": [30.0, 10.0, 20.0]}
    r = bench_twin.rates(times, {"compiled": 60, "reference": 6})
    assert r["compiled"] == 30.0 and r["reference"] == 0.3
    assert r["ratio"] == pytest.approx(10 * 20 / 3)


def test_first_call_reports_the_kernel_cache_it_used(tmp_path):
    """The probe runs against the cache it is given: here a copy of this process's filled
    cache (Warp keeps one folder per version under it), since an empty one compiles ~10 s."""
    compiled_episodes.run_compiled_episodes(
        Scenario.preset("1t2r"), "apf", "kinematic", [0], 1
    )  # compiled now
    here = bench_twin.first_call("1t2r", "apf")
    assert here["kernel_cache_filled"]
    filled = Path(here["kernel_cache_dir"])
    shutil.copytree(filled, tmp_path / filled.name)
    copied = sorted(e.name for e in (tmp_path / filled.name).iterdir())  # others may add to
    probe = bench_twin.cold_first_call("1t2r", "apf", cache=str(tmp_path))  # the shared one
    used = Path(probe["kernel_cache_dir"])
    assert used == tmp_path / filled.name and not probe["kernel_cache_empty"]
    assert positive(probe["seconds"])
    assert sorted(e.name for e in used.iterdir()) == copied  # the probe compiled nothing


def test_idle_physics_moves_only_the_clocks_on():
    from museum_mj.episode import run_episodes
    from museum_mj.sim.backends.mujoco import MujocoBackend

    sc, seeds = Scenario.preset("1t2r"), [0, 1, 2]
    sim = MujocoBackend(sc, seeds, 2)
    idle_physics(sim, sc, seeds)
    run_episodes(sc, "learning", sim, seeds, 1, engine="compiled")
    start = sim.robot_poses().copy()  # where the episodes start
    run_episodes(sc, "learning", sim, seeds, 7, engine="compiled")  # the checks pass
    np.testing.assert_array_equal(sim.robot_poses(), start)  # nobody moved
    np.testing.assert_allclose(sim._batch.bind("time"), 7 * sc.substeps * sc.physics_dt)
