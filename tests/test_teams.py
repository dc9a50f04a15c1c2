"""Teams of any size up to the bound (issue 16, part 3): the exact minimum cover against a brute
force and on both engines at 32 + 32, the team bounds and presets, memory estimated before
anything is built, whole episodes of 16 + 16 equal on both engines, a short MuJoCo run of
32 + 32."""

from __future__ import annotations

import itertools
import time
from dataclasses import fields

import numpy as np
import pytest

from museum_mj import ConfigError, Scenario
from museum_mj.episode import EpisodeResult, run_episodes
from museum_mj.metrics import component_cover, minimum_cover_size
from museum_mj.sim.limits import DRAWN_BYTES, MAX_BATCH_BYTES, batch_bytes, check_memory
from museum_mj.sim.scenario import MAX_ROBOTS, MAX_TARGETS, PRESETS


def brute_force_cover(coverage: np.ndarray) -> np.ndarray:
    """(E,) smallest robot subsets observing every observed target, trying all 2^R."""
    out = []
    for seen in coverage:
        observed = seen.any(axis=0)
        sizes = [
            len(subset)
            for k in range(seen.shape[0] + 1)
            for subset in itertools.combinations(range(seen.shape[0]), k)
            if (seen[list(subset)].any(axis=0) | ~observed).all()
        ]
        out.append(min(sizes))
    return np.array(out)


def random_coverage(rng: np.random.Generator, n: int, robots: int, targets: int) -> np.ndarray:
    """(n, R, M) coverage with a density drawn per episode, from none to dense."""
    density = rng.uniform(0.0, 0.7, (n, 1, 1))
    return rng.random((n, robots, targets)) < density


def geometric_coverage(rng: np.random.Generator, n: int, robots: int, targets: int,
                       side: float) -> np.ndarray:  # fmt: skip
    """(n, R, M) coverage of robots and targets placed uniformly in a square of `side` m,
    observed within the paper's 0.5 m: components as in the museum."""
    r = rng.uniform(0, side, (n, robots, 1, 2))
    t = rng.uniform(0, side, (n, 1, targets, 2))
    return np.hypot(*np.moveaxis(r - t, -1, 0)) <= 0.5


@pytest.mark.parametrize("robots", range(1, 13))
def test_minimum_cover_equals_a_brute_force(robots):
    rng = np.random.default_rng(robots)
    for targets in (1, 2, 3, 5, 8):
        c = random_coverage(rng, 40 if robots < 10 else 12, robots, targets)
        np.testing.assert_array_equal(minimum_cover_size(c), brute_force_cover(c))


def test_minimum_cover_on_built_worst_cases():
    ring = np.zeros((1, 32, 32), bool)  # target m seen by robots m - 1 and m: nothing reduces
    band = np.zeros((1, 32, 32), bool)  # robot r sees targets r, r + 1, r + 4, r + 5 (mod 32)
    for r in range(32):
        ring[0, r, [r, (r + 1) % 32]] = True
        band[0, r, [(r + d) % 32 for d in (0, 1, 4, 5)]] = True
    assert minimum_cover_size(ring).tolist() == [16]
    assert minimum_cover_size(band).tolist() == [8]  # 32 targets, 4 per robot, 8 suffice
    # components add: two rings of 5 (3 each) and a lone pair of robots on one target
    c = np.zeros((1, 12, 11), bool)
    for r in range(5):
        c[0, r, [r, (r + 1) % 5]] = c[0, 5 + r, [5 + r, 5 + (r + 1) % 5]] = True
    c[0, 10:, 10] = True
    assert minimum_cover_size(c).tolist() == [3 + 3 + 1]


def test_component_cover_is_the_smallest_union():
    # members {0,1}, {1,2}, {2,3}, {3,0}, {0,2}: the path needs 2 ({0,1} + {2,3})
    members = [0b0011, 0b0110, 0b1100, 0b1001, 0b0101]
    assert component_cover(members, 0b1111) == 2
    assert component_cover([0b001, 0b010, 0b100], 0b111) == 3


def test_compiled_cover_equals_the_reference_at_the_bound():
    pytest.importorskip("warp", reason="warp-lang is not installed")
    from museum_mj.engine import world_arrays as engine

    rng = np.random.default_rng(32)
    seen = np.concatenate(
        [
            random_coverage(rng, 30, MAX_ROBOTS, MAX_TARGETS)[:, None],
            geometric_coverage(rng, 30, MAX_ROBOTS, MAX_TARGETS, 4.0)[:, None],
            geometric_coverage(rng, 30, MAX_ROBOTS, MAX_TARGETS, 2.5)[:, None],
        ]
    )  # (E, 1 step, 32, 32)
    got = engine.metrics_log(seen)
    want = seen.shape[2] - minimum_cover_size(seen[:, 0])
    np.testing.assert_array_equal(got["unneeded_robots_sum"][:, 0], want)
    np.testing.assert_array_equal(got["free_robots_sum"][:, 0], (~seen[:, 0].any(-1)).sum(-1))
    assert len(np.unique(want)) >= 5  # covers of many sizes were compared


def test_team_bounds_are_refused_in_one_line():
    for make, name in [
        (lambda: Scenario.custom(MAX_ROBOTS + 1, 1), "n_robots"),
        (lambda: Scenario.custom(1, MAX_TARGETS + 1), "n_targets"),
        (lambda: Scenario.custom(10**9, 1), "n_robots"),  # refused before a robot is made
    ]:
        start = time.perf_counter()
        with pytest.raises(ConfigError) as info:
            make()
        assert "\n" not in str(info.value) and name in str(info.value)
        assert str(MAX_ROBOTS) in str(info.value)
        assert time.perf_counter() - start < 5.0
    sc = Scenario.custom(MAX_ROBOTS, MAX_TARGETS)
    assert (sc.n_robots, sc.n_targets) == (32, 32)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_are_their_names_and_fit_the_square(name):
    sc = Scenario.preset(name)
    n_targets, n_robots = PRESETS[name]
    assert name == f"{n_targets}t{n_robots}r" == sc.name
    assert (sc.n_targets, sc.n_robots) == (n_targets, n_robots)
    assert sc.capacity() >= sc.n_robots and sc.arena_size == 4.0


def test_run_and_the_sweep_take_every_preset(tmp_path):
    from museum_mj.lab.grid import configurations, load_grid
    from museum_mj.run import build_parser

    parser = build_parser()
    action = next(a for a in parser._actions if "--scenario" in a.option_strings)
    assert set(action.choices) == set(PRESETS)
    grid = tmp_path / "g.toml"
    grid.write_text('scenarios = ["8t16r", "32t32r"]\ngroups = ["homogeneous"]\n')
    got = [c.scenario.n_robots for c in configurations(load_grid(grid), 10)]
    assert got == [16, 32]


def test_memory_is_estimated_before_anything_is_built():
    sc = Scenario.preset("32t32r")
    from museum_mj.control.learner import ConcurrentLearner

    learner = ConcurrentLearner.memory_bytes(sc, 100)
    total = sum(batch_bytes(sc, 100).values()) + sum(learner.values())
    # 100 episodes of 32 + 32 with the learner: under 256 MiB, a block of pre-drawn numbers
    # included (each lane draws its episodes' next block in place)
    drawn = DRAWN_BYTES * 100 * (sc.n_targets + 2 * sc.n_robots + 3 * sc.n_robots)
    assert drawn < total < 256 * 2**20
    check_memory(sc, 100, learner)
    episodes = MAX_BATCH_BYTES // (total // 100) + 1000
    with pytest.raises(ConfigError, match="GiB limit"):
        check_memory(sc, episodes, ConcurrentLearner.memory_bytes(sc, episodes))


def assert_same_results(got: list[EpisodeResult], want: list[EpisodeResult]) -> None:
    for g, w in zip(got, want, strict=True):
        for f in fields(EpisodeResult):
            a, b = getattr(g, f.name), getattr(w, f.name)
            if f.name == "engine":
                assert (a, b) == ("compiled", "reference")
            elif f.name == "arrays":
                assert a.keys() == b.keys()
                for key in b:
                    np.testing.assert_array_equal(a[key], b[key], err_msg=key)
            elif isinstance(b, np.ndarray):
                np.testing.assert_array_equal(a, b, err_msg=f.name)
            else:
                assert a == b, f"{f.name}: {a!r} != {b!r}"


@pytest.mark.parametrize("mode", ["apf", "learning"])
def test_sixteen_and_sixteen_equal_on_both_engines(mode):
    pytest.importorskip("warp", reason="warp-lang is not installed")
    from museum_mj.engine.episodes import run_compiled_state

    sc = Scenario.preset("16t16r", "heterogeneous")
    got, state = run_compiled_state(sc, mode, "kinematic", [0, 1], 300)
    views = []
    want = run_episodes(sc, mode, "kinematic", [0, 1], 300, on_step=views.append,
                        engine="reference")  # fmt: skip
    assert_same_results(got, want)
    np.testing.assert_array_equal(state["poses"], views[-1].robot_poses)
    np.testing.assert_array_equal(state["target_pos"], views[-1].target_positions)
    assert any(r.mean_unneeded_robots > r.mean_free_robots for r in want)  # shared targets


def test_thirty_two_and_thirty_two_run_on_mujoco():
    sc = Scenario.preset("32t32r")
    (result,) = run_episodes(sc, "apf", "mujoco", [0], 20, engine="reference")
    assert result.backend == "mujoco"
    assert 0 < result.mean_targets_observed <= 32
    assert 0 <= result.mean_free_robots <= result.mean_unneeded_robots <= 32


def test_the_study_figure_draws_a_sweep_folder_and_refuses_an_empty_one(tmp_path, capsys):
    import importlib.util
    import json
    from pathlib import Path

    path = Path(__file__).parents[1] / "experiments" / "team_scaling_figure.py"
    spec = importlib.util.spec_from_file_location("team_scaling_figure", path)
    figure = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(figure)
    configs, rows = {}, []
    for fp, (n_targets, n_robots, side) in {"a": (1, 2, 4.0), "b": (3, 3, 4.0),
                                             "c": (8, 16, 8.0)}.items():  # fmt: skip
        configs[fp] = {"resolved": {"robots": [{}] * n_robots, "n_targets": n_targets,
                                    "arena_size": side, "sensing_range": 0.5}}  # fmt: skip
        for mode, seed in itertools.product(("apf", "all-adjust", "learning"), range(3)):
            rows.append({"fingerprint": fp, "mode": mode, "backend": "kinematic", "seed": seed,
                         "targets_observed_fraction": 0.5 + 0.1 * seed,
                         "mean_free_robots": 0.2 * seed})  # fmt: skip
    (tmp_path / "configs.json").write_text(json.dumps(configs))
    (tmp_path / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    pts = figure.points(tmp_path)
    assert sorted({p["paper_setup"] for p in pts} - {None}) == ["1t2r", "3t3r"]
    assert {round(p["coverage"], 4) for p in pts} == {0.0982, 0.1473, 0.1963}  # R pi r^2 / A
    assert figure.main([str(tmp_path)]) == 0
    assert (tmp_path / "team_scaling.png").stat().st_size > 10_000
    empty = tmp_path / "empty"
    empty.mkdir()
    assert figure.main([str(empty)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "results.jsonl" in err
