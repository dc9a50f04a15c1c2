"""The encounter experiment: the fixed-weight engine run, the start, the exit detection with
its censoring, the hazards it feeds, the command line and its folder (issue 15)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from museum_mj.engine.episodes import run_compiled_state, run_fixed_weights
from museum_mj.lab import encounters as enc
from museum_mj.lab.encounter_report import analyse
from museum_mj.lab.separation import BOTH, NONE
from museum_mj.sim.scenario import ConfigError, Scenario
from museum_mj.sim.seeding import episode_streams
from museum_mj.sim.targets import RandomHeadingWalk
from museum_mj.sim.world import start_poses

SC = Scenario.preset("1t2r")


def _grid(**kw) -> enc.EncounterGrid:
    reading = enc.Reading("default", {}, ("kinematic",))
    base = {"name": "t", "readings": (reading,), "groups": ("homogeneous",), "encounters": 3,
            "cap": 400, "weights": (0.5, 1.5)}  # fmt: skip
    return enc.EncounterGrid(**{**base, **kw})


def test_fixed_weights_of_one_are_the_apf_bit_for_bit():
    seeds, steps = [3, 4], 300
    _, ref = run_compiled_state(SC, "apf", "kinematic", seeds, steps)
    poses = np.stack([start_poses(SC, episode_streams(s).start) for s in seeds])
    last: dict[str, np.ndarray] = {}

    def keep(t: int, views: dict[str, np.ndarray]) -> bool:
        if t == steps - 1:
            last.update({k: v.copy() for k, v in views.items()})
        return False

    run_fixed_weights(SC, "kinematic", seeds, np.ones((2, 2)), poses, steps, keep)
    np.testing.assert_array_equal(last["poses"], ref["poses"])
    np.testing.assert_array_equal(last["target_pos"], ref["target_pos"])


def test_the_weights_are_held_and_change_the_run():
    seeds, steps = [0], 300
    poses = enc.encounter_start(SC, 0)[None]
    seen: list[np.ndarray] = []

    def keep(t: int, views: dict[str, np.ndarray]) -> bool:
        seen.append(views["poses"].copy())
        return False

    run_fixed_weights(SC, "kinematic", seeds, np.array([[0.5, 1.5]]), poses, steps, keep)
    first = seen[-1]
    seen.clear()
    run_fixed_weights(SC, "kinematic", seeds, np.array([[1.5, 0.5]]), poses, steps, keep)
    assert not np.array_equal(first, seen[-1])


def test_fixed_weight_run_stops_when_asked():
    calls: list[int] = []
    run_fixed_weights(SC, "kinematic", [0], np.ones((1, 2)), enc.encounter_start(SC, 0)[None],
                      1000, lambda t, v: calls.append(t) or t == 9)  # fmt: skip
    assert calls == list(range(10))


@pytest.mark.parametrize(
    ("weights", "poses", "match"),
    [
        (np.ones((1, 3)), None, "weights"),
        (np.array([[1.0, np.nan]]), None, "weights"),
        (np.array([[1.0, -1.0]]), None, "weights"),
        (np.ones((1, 2)), np.zeros((1, 2, 2)), "robot_poses"),
        (np.ones((1, 2)), np.array([[[0, 0, 0], [0.01, 0, 0]]]), "robot_poses"),  # overlap
    ],
)
def test_bad_weights_or_poses_are_refused(weights, poses, match):
    poses = enc.encounter_start(SC, 0)[None] if poses is None else poses
    with pytest.raises(ConfigError, match=match):
        run_fixed_weights(SC, "kinematic", [0], weights, poses, 10, lambda t, v: False)


@pytest.mark.parametrize("seed", range(40))
def test_encounter_start_is_inside_the_range_and_the_museum(seed):
    sc = SC if seed % 2 else Scenario.preset("1t2r", "heterogeneous")
    poses = enc.encounter_start(sc, seed, 0.8)
    np.testing.assert_array_equal(poses, enc.encounter_start(sc, seed, 0.8))
    walk = RandomHeadingWalk(sc)
    target = walk.reset([episode_streams(seed).targets])[0, 0]  # where every run places it
    reach = 0.8 * sc.sensing_range
    assert (np.hypot(*(poses[:, :2] - target).T) <= reach + 1e-12).all()
    gap = np.hypot(*(poses[0, :2] - poses[1, :2]))
    assert 2 * sc.robots[0].chassis_radius + sc.start_clearance <= gap <= reach
    assert (np.abs(poses[:, :2]) <= sc.half_size - sc.robots[0].chassis_radius).all()


def _views(target_seen: np.ndarray, robot_seen: np.ndarray) -> list[dict[str, np.ndarray]]:
    """Per step the views run_fixed_weights hands over, from (T, E, 2) and (T, E) bools."""
    steps, n = robot_seen.shape
    out = []
    for t in range(steps):
        each = np.repeat(robot_seen[t][:, None, None], 2, axis=1).repeat(2, axis=2)
        out.append({"target_seen": target_seen[t][..., None], "robot_seen": each,
                    "target_pos": np.zeros((n, 1, 2)), "poses": np.zeros((n, 2, 3))})  # fmt: skip
    return out


@pytest.mark.parametrize("chunk", [1, 3, 7, 64])
def test_watch_finds_the_exit_its_kind_and_censors_at_the_cap(chunk):
    steps = 12
    target = np.ones((steps, 4, 2), bool)
    robots = np.ones((steps, 4), bool)
    target[5:, 0, 1] = False  # encounter 0: robot 1 loses the target after step 6 ...
    robots[8:, 0] = False  # ... then the robots lose each other: too late, it is over
    robots[2:, 1] = False  # encounter 1: the robots lose each other after step 3
    target[2:, 1, 0] = False  # ... and robot 0 the target at the same step: both events
    target[9:, 2, :] = False  # encounter 2: the target outruns both after step 10
    watch = enc.Watch(4, steps, chunk)  # encounter 3: never exits, censored at the cap
    stopped = [watch(t, v) for t, v in enumerate(_views(target, robots))]
    assert watch.time.tolist() == [6, 3, 10, steps]
    assert watch.observed["target"].tolist() == [True, True, True, False]
    assert watch.observed["robots"].tolist() == [False, True, False, False]
    assert watch.leaver["target"].tolist() == [1, 0, BOTH, NONE]
    assert watch.leaver["robots"].tolist() == [NONE, 0, NONE, NONE]  # 0 lost the target
    assert not any(stopped)  # encounter 3 never exits


def test_watch_says_stop_once_every_encounter_exited():
    target = np.ones((10, 1, 2), bool)
    target[3:, 0, 0] = False
    watch = enc.Watch(1, 10, chunk=2)
    stops = [watch(t, v) for t, v in enumerate(_views(target, np.ones((10, 1), bool)))]
    assert stops.index(True) == 3  # the chunk holding step 4 ends at step index 3


def test_a_batch_gives_each_encounters_row_alone():
    g = _grid()
    config = enc.configurations(g)[0]
    work = [(w1, w2, s) for w1, w2 in g.cells for s in g.seeds]
    rows = enc.run_batch(config, "kinematic", work, g)
    alone = enc.run_batch(config, "kinematic", [work[5]], g)
    assert alone == [rows[5]]
    assert all(enc.row_problem(r) is None for r in rows)
    assert {(r["w1"], r["w2"]) for r in rows} == set(g.cells)


def _rows(rate_per_1000: dict[tuple[float, float], float], n: int, cap: int, seed: int = 0):
    """Synthetic encounter rows: exponential exit times of a known rate per cell, censored."""
    rng = np.random.default_rng(seed)
    out = []
    for (w1, w2), rate in rate_per_1000.items():
        times = np.ceil(rng.exponential(1000 / rate, n)).astype(int)
        for s, t in enumerate(times):
            exited = t <= cap
            out.append({"w1": w1, "w2": w2, "seed": s, "time": int(min(t, cap)), "cap": cap,
                        "target_observed": bool(exited and s % 2 == 0),
                        "robots_observed": bool(exited and s % 2 == 1),
                        "target_leaver": 0 if exited else NONE,
                        "robots_leaver": 1 if exited else NONE, "fast_robot": None})  # fmt: skip
    return out


def test_hazards_of_synthetic_encounters_recover_the_known_rates_and_ratio():
    weights = (0.5, 1.0)
    truth = {(0.5, 0.5): 1.0, (1.0, 1.0): 1.0, (0.5, 1.0): 2.0, (1.0, 0.5): 2.0}
    a = analyse(_rows(truth, 600, 1500), weights)  # about a quarter censored at the cap
    for cell, rate in truth.items():
        h = a["rates"]["exit"][cell]
        assert h.rate.low <= rate <= h.rate.high, (cell, h.rate)
        assert h.events < h.n  # censoring happened
        half = a["rates"]["mutual"][cell].rate  # every other exit is mutual
        assert half.low <= rate / 2 <= half.high
    assert a["ratio_exit"].low <= 2.0 <= a["ratio_exit"].high
    assert a["ratio_exit"].low > 1.2
    assert a["shares"]["target_only"] == pytest.approx(0.5, abs=0.05)


def _write_grid(path: Path, **extra) -> Path:
    keys = {"name": "tiny", "groups": ["homogeneous"], "weights": [0.5, 1.5], "encounters": 2,
            "cap": 300, **extra}  # fmt: skip
    lines = [f"{k} = {json.dumps(v)}" for k, v in keys.items()] + ["[readings.default]"]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_command_line_runs_resumes_and_reports(tmp_path, capsys):
    from museum_mj.encounters import main

    grid, out = _write_grid(tmp_path / "g.toml"), tmp_path / "out"
    assert main([str(grid), "--out", str(out)]) == 0
    rows = enc.read_encounter_rows(out / "results.jsonl")
    assert len(rows) == 2 * 2 * 2
    for name in ("REPORT.md", "summary.csv", "summary.json", "ratios.png", "hazards_kinematic.png"):
        assert (out / name).is_file(), name
    capsys.readouterr()
    with open(out / "results.jsonl", "a") as f:
        f.write('{"grid": "tin')  # a torn last line
    assert main([str(grid), "--out", str(out)]) == 0
    assert "0 encounters to run" in capsys.readouterr().out
    assert (out / "results.jsonl.torn").is_file()
    assert enc.read_encounter_rows(out / "results.jsonl") == rows


def test_a_changed_configuration_or_another_grid_is_refused(tmp_path, capsys):
    from museum_mj.encounters import main

    out = tmp_path / "out"
    assert main([str(_write_grid(tmp_path / "g.toml")), "--out", str(out), "--no-report"]) == 0
    capsys.readouterr()
    changed = _write_grid(tmp_path / "g.toml", start_reach=0.5)
    assert main([str(changed), "--out", str(out)]) == 2
    assert "another configuration" in capsys.readouterr().err
    other = tmp_path / "other.toml"
    other.write_text(changed.read_text().replace('"tiny"', '"other"'))
    assert main([str(other), "--out", str(out)]) == 2
    assert "of grid 'tiny'" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ({"weights": [1.0]}, "grid.weights"),
        ({"start_reach": 2.0}, "grid.start_reach"),
        ({"cap": 0}, "grid.cap"),
        ({"colour": "red"}, "unknown key 'colour'"),
        ({"backends": ["warp"]}, "grid.backends"),
    ],
)
def test_bad_grids_exit_2_in_one_line(tmp_path, capsys, extra, message):
    from museum_mj.encounters import main

    assert main([str(_write_grid(tmp_path / "g.toml", **extra)), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_rows_that_are_not_encounters_are_refused(tmp_path):
    path = tmp_path / "results.jsonl"
    good = enc.run_batch(enc.configurations(_grid())[0], "kinematic", [(0.5, 0.5, 0)], _grid())[0]
    for bad in ({**good, "time": 0}, {**good, "robots_leaver": 7}, {**good, "reading": "../x"},
                {**good, "w1": "a"}, [1, 2]):  # fmt: skip
        path.write_text(json.dumps(bad) + "\n")
        with pytest.raises(ConfigError, match="line 1"):
            enc.read_encounter_rows(path)
