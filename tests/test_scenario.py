"""Scenario configuration: the paper's presets, TOML overrides, and validation errors."""

from __future__ import annotations

import dataclasses
import textwrap

import pytest

from museum_mj import ConfigError, RobotSpec, Scenario


@pytest.mark.parametrize("name,n_targets,n_robots", [("1t2r", 1, 2), ("3t3r", 3, 3)])
@pytest.mark.parametrize("group", ["homogeneous", "heterogeneous"])
def test_presets_have_the_papers_counts(name, n_targets, n_robots, group):
    sc = Scenario.preset(name, group=group)
    assert (sc.name, sc.n_targets, sc.n_robots, sc.group) == (name, n_targets, n_robots, group)
    assert sc.steps == 20000
    assert sc.arena_size == 4.0 and sc.sensing_range == 0.5
    assert sc.substeps * sc.physics_dt == pytest.approx(sc.control_dt)
    speeds = [r.max_wheel_speed for r in sc.robots]
    if group == "homogeneous":
        assert len(set(speeds)) == 1
    else:
        # Robot 0 is the fast one, the others are alike.
        assert speeds[0] == pytest.approx(sc.fast_factor * speeds[1])
        assert sc.fast_factor == pytest.approx(1.3)
        assert len(set(speeds[1:])) == 1
    # Apart from speed (and colour), the robots are the same.
    base = [dataclasses.replace(r, max_wheel_speed=0.0, rgba=(0, 0, 0, 0)) for r in sc.robots]
    assert len(set(base)) == 1


def test_scenario_is_immutable():
    sc = Scenario.preset("1t2r")
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.sensing_range = 1.0  # type: ignore[misc]


def test_toml_overrides_every_section(tmp_path):
    path = tmp_path / "museum.toml"
    path.write_text(
        textwrap.dedent("""
        sensing_range = 0.6
        steps = 500
        control_dt = 0.024
        physics_dt = 0.008
        arena_size = 5

        [robot]
        max_wheel_speed = 12
        wheel_radius = 0.025

        [targets]
        speed = 0.05

        [apf]
        target_too_close = 0.12

        [drive]
        turn_gain = 3.0

        [wander]
        turn_probability = 0.02

        [all_adjust]
        decrease_ratio = 0.9

        [learning]
        actions = [0.5, 2.0]
        reselect_steps = 50
    """)
    )
    sc = Scenario.from_toml(path, "3t3r", "heterogeneous")
    assert (sc.name, sc.n_targets, sc.n_robots, sc.group) == ("3t3r", 3, 3, "heterogeneous")
    assert sc.sensing_range == 0.6 and sc.steps == 500
    assert sc.control_dt == 0.024 and sc.physics_dt == 0.008
    assert sc.arena_size == 5.0 and isinstance(sc.arena_size, float)
    assert sc.substeps == 3
    assert [r.max_wheel_speed for r in sc.robots] == pytest.approx([12 * 1.3, 12, 12])
    assert all(r.wheel_radius == 0.025 for r in sc.robots)
    assert sc.targets.speed == 0.05
    assert sc.apf.target_too_close == 0.12
    assert sc.drive.turn_gain == 3.0
    assert sc.wander.turn_probability == 0.02
    assert sc.all_adjust.decrease_ratio == 0.9
    assert sc.learning.actions == (0.5, 2.0) and sc.learning.reselect_steps == 50
    # Untouched fields keep their defaults.
    default = Scenario.preset("3t3r", "heterogeneous")
    assert sc.fast_factor == default.fast_factor
    assert sc.apf.target_hold == default.apf.target_hold
    assert sc.learning.initial_value == default.learning.initial_value
    assert sc.robots[1].axle_length == default.robots[1].axle_length


def test_toml_can_choose_preset_group_and_counts(tmp_path):
    path = tmp_path / "custom.toml"
    path.write_text('preset = "3t3r"\ngroup = "heterogeneous"\n')
    sc = Scenario.from_toml(path)
    assert (sc.n_targets, sc.n_robots, sc.group) == (3, 3, "heterogeneous")
    path.write_text("n_robots = 5\nn_targets = 2\n")
    sc = Scenario.from_toml(path)
    assert (sc.n_targets, sc.n_robots) == (2, 5)
    empty = tmp_path / "empty.toml"
    empty.write_text("")
    assert Scenario.from_toml(empty, "1t2r") == Scenario.preset("1t2r")


def _refused(make, *names: str) -> str:
    with pytest.raises(ConfigError) as info:
        make()
    message = str(info.value)
    assert "\n" not in message, f"message is not one line: {message!r}"
    for name in names:
        assert name in message, f"{name!r} not named in {message!r}"
    return message


@pytest.mark.parametrize(
    "make,field",
    [
        (lambda: Scenario.preset("1t2r", sensing_range=-0.5), "sensing_range"),
        (lambda: Scenario.preset("1t2r", sensing_range=float("nan")), "sensing_range"),
        (lambda: Scenario.preset("1t2r", sensing_range=2.5), "sensing_range"),
        (lambda: Scenario.custom(0, 1), "n_robots"),
        (lambda: Scenario.custom(-2, 1), "n_robots"),
        (lambda: Scenario.custom(500, 1), "n_robots"),
        (lambda: Scenario.custom(2, 0), "n_targets"),
        (lambda: Scenario.preset("1t2r", control_dt=0.03, physics_dt=0.008), "control_dt"),
        (lambda: Scenario.preset("1t2r", control_dt=0.004, physics_dt=0.008), "control_dt"),
        (lambda: Scenario.preset("1t2r", physics_dt=0.0), "physics_dt"),
        (lambda: Scenario.preset("1t2r", steps=0), "steps"),
        (lambda: Scenario.preset("1t2r", steps=1.5), "steps"),
        (lambda: Scenario.preset("1t2r", group="mixed"), "group"),
        (lambda: Scenario.preset("2t2r"), "preset"),
        (lambda: Scenario.custom(2, 1, robot=RobotSpec(wheel_radius=-0.03)), "wheel_radius"),
        (lambda: Scenario.custom(2, 1, robot=RobotSpec(axle_length=0.2)), "axle_length"),
        (lambda: Scenario.custom(2, 1, robot=RobotSpec(max_wheel_speed=2.0)), "targets.speed"),
        (lambda: Scenario.preset("1t2r", start_clearance=-0.1), "start_clearance"),
    ],
    ids=lambda v: v if isinstance(v, str) else "",
)
def test_invalid_values_are_refused(make, field):
    _refused(make, field)


def test_too_many_robots_message_gives_the_capacity():
    # large robots: a 1.3 m start cell each, 3 x 3 fit in the 4 m museum
    big = RobotSpec(chassis_radius=0.6)
    sc = Scenario.custom(1, 1, robot=big)
    assert sc.capacity() == 9
    message = _refused(lambda: Scenario.custom(10, 1, robot=big), "n_robots", "10")
    assert str(sc.capacity()) in message
    Scenario.custom(sc.capacity(), 1, robot=big)  # exactly full is fine


def test_robot_count_is_capped_for_the_exact_set_cover():
    from museum_mj.sim.scenario import MAX_ROBOTS

    Scenario.custom(MAX_ROBOTS, 1)
    _refused(lambda: Scenario.custom(MAX_ROBOTS + 1, 1), "n_robots", str(MAX_ROBOTS))


@pytest.mark.parametrize(
    "text,field",
    [
        ("[apf]\nrepulsion = 1.0\n", "apf.repulsion"),
        ("[robot]\nwheel_size = 0.03\n", "robot.wheel_size"),
        ("[learning]\nalpha = 0.1\n", "learning.alpha"),
        ("sensing_rang = 0.5\n", "sensing_rang"),
        ("[physics]\ntimestep = 0.002\n", "physics"),
        ("sensing_range = -0.5\n", "sensing_range"),
        ('sensing_range = "far"\n', "sensing_range"),
        ("steps = 2.5\n", "steps"),
        ('steps = "many"\n', "steps"),
        ("steps = true\n", "steps"),
        ("control_dt = 0.03\nphysics_dt = 0.008\n", "control_dt"),
        ('[robot]\nmax_wheel_speed = "fast"\n', "robot.max_wheel_speed"),
        ("[robot]\nwheel_radius = -0.01\n", "wheel_radius"),
        ("[robot]\nwheel_radius = false\n", "robot.wheel_radius"),
        ("[learning]\nactions = 1.0\n", "learning.actions"),
        ('[learning]\nactions = ["a", 1.0]\n', "learning.actions"),
        ("[learning]\nactions = [1.0, true]\n", "learning.actions"),
        ("[learning]\nreselect_steps = 0\n", "learning.reselect_steps"),
        ("[wander]\nturn_probability = 1.5\n", "wander.turn_probability"),
        ("[all_adjust]\ndecrease_ratio = 1.0\n", "all_adjust.decrease_ratio"),
        ("apf = 3\n", "apf"),
        ("n_robots = 0\n", "n_robots"),
        ("n_robots = 400\n", "n_robots"),
        ('group = "mixed"\n', "group"),
        ('preset = "9t9r"\n', "preset"),
        ("sensing_range = nan\n", "sensing_range"),
    ],
    ids=lambda v: v.split("\n")[-2] if "\n" in v else v,
)
def test_toml_errors_name_the_field(tmp_path, text, field):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    _refused(lambda: Scenario.from_toml(path), field)


def test_toml_file_errors_are_one_line(tmp_path):
    _refused(lambda: Scenario.from_toml(tmp_path / "missing.toml"), "missing.toml")
    bad = tmp_path / "broken.toml"
    bad.write_text("sensing_range = = 0.5\n[apf\n")
    _refused(lambda: Scenario.from_toml(bad), "broken.toml")
