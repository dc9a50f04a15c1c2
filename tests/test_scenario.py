"""Scenario configuration: the paper's presets, TOML overrides, and validation errors."""

from __future__ import annotations

import dataclasses
import textwrap

import pytest

from museum_mj import ConfigError, RobotSpec, Scenario
from museum_mj.sim.params import (
    AllAdjustParams,
    APFParams,
    DriveParams,
    LearningParams,
    TargetParams,
    WanderParams,
)
from museum_mj.sim.scenario import MAX_ARENA_SIZE, MAX_CHASSIS_RADIUS, MAX_MASS, MAX_TOP_SPEED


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
        (lambda: Scenario.preset("1t2r", start_clearance=float("nan")), "start_clearance"),
        # physically meaningless robots
        (lambda: Scenario.custom(2, 1, robot=RobotSpec(wheel_radius=0.5)), "robot.wheel_radius"),
        (lambda: Scenario.custom(2, 1, robot=RobotSpec(wheel_radius=0.065)), "wheel_radius"),
        (lambda: Scenario.custom(2, 1, robot=RobotSpec(wheel_radius=1e300)), "wheel_radius"),
        (lambda: Scenario.custom(1, 1, robot=RobotSpec(chassis_radius=1.2)), "chassis_radius"),
        (lambda: Scenario.custom(2, 1, robot=RobotSpec(chassis_radius=0.0)), "chassis_radius"),
        (lambda: Scenario.custom(2, 1, robot=RobotSpec(chassis_mass=0.0)), "chassis_mass"),
        (lambda: Scenario.custom(2, 1, robot=RobotSpec(chassis_mass=1e3)), "chassis_mass"),
        (lambda: Scenario.custom(2, 1, robot=RobotSpec(wheel_mass=-0.05)), "wheel_mass"),
        (lambda: Scenario.custom(2, 1, robot=RobotSpec(wheel_mass=101.0)), "wheel_mass"),
        # 0.03 m * 100 rad/s = 3 m/s > 2 m/s
        (lambda: Scenario.custom(2, 1, robot=RobotSpec(max_wheel_speed=100.0)), "max_wheel_speed"),
        # 0.03 * 60 = 1.8 m/s is allowed, but the fast robot (x 1.3) would run at 2.34 m/s
        (
            lambda: Scenario.custom(2, 1, "heterogeneous", RobotSpec(max_wheel_speed=60.0)),
            "robot 0",
        ),
        (lambda: Scenario.preset("1t2r", arena_size=1e300), "arena_size"),
        (lambda: Scenario.preset("1t2r", arena_size=101.0), "arena_size"),
        (lambda: Scenario.preset("1t2r", targets=TargetParams(radius=2.0)), "targets.radius"),
        # booleans are not numbers
        (lambda: Scenario.custom(True, 1), "n_robots"),
        (lambda: Scenario.custom(2, True), "n_targets"),
        (lambda: Scenario.preset("1t2r", steps=True), "steps"),
        (lambda: Scenario.preset("1t2r", sensing_range=True), "sensing_range"),
        (lambda: Scenario.preset("1t2r", fast_factor=True), "fast_factor"),
        (lambda: Scenario.preset("1t2r", start_clearance=False), "start_clearance"),
        (lambda: Scenario.preset("1t2r", physics_dt=True, control_dt=True), "control_dt"),
        (lambda: Scenario.custom(2, 1, robot=RobotSpec(wheel_mass=True)), "robot.wheel_mass"),
        (lambda: Scenario.preset("1t2r", learning=LearningParams(max_count=True)), "max_count"),
        (lambda: Scenario.preset("1t2r", learning=LearningParams(nearby=True)), "nearby"),
        # an explicit value of a field that follows the sensing range is still checked
        (lambda: Scenario.preset("1t2r", learning=LearningParams(nearby=-0.4)), "nearby"),
        (
            lambda: Scenario.preset("1t2r", all_adjust=AllAdjustParams(robot_near_target=0.0)),
            "all_adjust.robot_near_target",
        ),
        (
            lambda: Scenario.preset("1t2r", apf=APFParams(robot_repulsion_range=0.1)),
            "apf.robot_repulsion_range",
        ),
        (lambda: Scenario.preset("1t2r", drive=DriveParams(force_saturation=0.0)), "saturation"),
        (lambda: Scenario.preset("1t2r", drive=DriveParams(min_force=-1.0)), "drive.min_force"),
        (lambda: Scenario.preset("1t2r", wander=WanderParams(strength=0.0)), "wander.strength"),
        (
            lambda: Scenario.preset("1t2r", all_adjust=AllAdjustParams(min_weight=1.5)),
            "all_adjust.min_weight",
        ),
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
        ("[robot]\nwheel_radius = 1e300\n", "robot.wheel_radius"),
        ("[robot]\nwheel_radius = 0.5\n", "robot.wheel_radius"),
        ("arena_size = 1e300\n", "arena_size"),
        ("n_robots = true\n", "n_robots"),
        ("n_targets = true\n", "n_targets"),
        ("n_robots = 2.0\n", "n_robots"),
        ("[learning]\nreselect_steps = true\n", "learning.reselect_steps"),
        ("[learning]\nmax_count = true\n", "learning.max_count"),
        ("[learning]\nnearby = true\n", "learning.nearby"),
        ('[learning]\nnearby = "near"\n', "learning.nearby"),
        ("[all_adjust]\nrobot_near_target = false\n", "all_adjust.robot_near_target"),
        ('[all_adjust]\nrule = "sometimes"\n', "all_adjust.rule"),
        ('[all_adjust]\nscope = "team"\n', "all_adjust.scope"),
        ('[all_adjust]\nrecovery = "never"\n', "all_adjust.recovery"),
        ("[all_adjust]\nrule = 1\n", "all_adjust.rule"),
        ("[apf]\nrobot_repulsion_range = true\n", "apf.robot_repulsion_range"),
        ("[drive]\nforce_saturation = -1.5\n", "drive.force_saturation"),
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


def _numeric_fields(cls: type) -> list[str]:
    """Fields of a parameter dataclass that hold a number (or None, a number by default)."""
    return [
        f.name
        for f in dataclasses.fields(cls)
        if f.default is None or type(f.default) in (int, float)
    ]


SECTIONS = {
    "robot": RobotSpec,
    "targets": TargetParams,
    "apf": APFParams,
    "drive": DriveParams,
    "wander": WanderParams,
    "all_adjust": AllAdjustParams,
    "learning": LearningParams,
}
TOP_LEVEL_NUMBERS = [
    "n_robots",
    "n_targets",
    "arena_size",
    "sensing_range",
    "control_dt",
    "physics_dt",
    "steps",
    "fast_factor",
    "start_clearance",
]


@pytest.mark.parametrize(
    "where",
    TOP_LEVEL_NUMBERS
    + [f"{section}.{name}" for section, cls in SECTIONS.items() for name in _numeric_fields(cls)],
)
@pytest.mark.parametrize("value", ["true", "false"])
def test_no_boolean_passes_as_a_number(tmp_path, where, value):
    """`True` is not 1 and not 1.0 anywhere: every numeric field, from TOML and from Python."""
    section, _, name = where.rpartition(".")
    text = f"[{section}]\n{name} = {value}\n" if section else f"{name} = {value}\n"
    path = tmp_path / "bool.toml"
    path.write_text(text)
    _refused(lambda: Scenario.from_toml(path), name)
    flag = value == "true"
    if not section:
        if name in ("n_robots", "n_targets"):
            counts = {"n_robots": 2, "n_targets": 1, name: flag}
            _refused(lambda: Scenario.custom(counts["n_robots"], counts["n_targets"]), name)
        else:
            _refused(lambda: Scenario.preset("1t2r", **{name: flag}), name)
    elif section == "robot":
        _refused(lambda: Scenario.custom(2, 1, robot=RobotSpec(**{name: flag})), where)
    else:
        params = SECTIONS[section](**{name: flag})
        _refused(lambda: Scenario.preset("1t2r", **{section: params}), where)


def test_every_numeric_field_is_covered_by_the_boolean_test():
    # the lists above must grow with the dataclasses
    assert "force_saturation" in _numeric_fields(DriveParams)
    assert "nearby" in _numeric_fields(LearningParams)
    assert "robot_near_target" in _numeric_fields(AllAdjustParams)
    scalar = {
        f.name
        for f in dataclasses.fields(Scenario)
        if type(f.default) in (int, float) and f.name not in ("n_targets",)
    }
    assert scalar <= set(TOP_LEVEL_NUMBERS)


def test_sane_upper_bounds_are_inclusive_and_documented():
    assert (MAX_ARENA_SIZE, MAX_CHASSIS_RADIUS, MAX_MASS, MAX_TOP_SPEED) == (100, 1.0, 100, 2.0)
    Scenario.preset("1t2r", arena_size=MAX_ARENA_SIZE)
    Scenario.custom(1, 1, robot=RobotSpec(chassis_radius=MAX_CHASSIS_RADIUS))
    Scenario.custom(2, 1, robot=RobotSpec(chassis_mass=MAX_MASS, wheel_mass=MAX_MASS))
    # 0.03 m * 66.6 rad/s = 1.998 m/s; the heterogeneous fast robot is checked too
    Scenario.custom(2, 1, robot=RobotSpec(max_wheel_speed=66.6))
    Scenario.custom(2, 1, "heterogeneous", RobotSpec(max_wheel_speed=2.0 / 0.03 / 1.3 - 1e-9))
    # a wheel just smaller than the chassis is a (strange) robot
    Scenario.custom(2, 1, robot=RobotSpec(wheel_radius=0.064))


def test_followers_of_the_sensing_range_are_resolved():
    sc = Scenario.preset("1t2r")
    assert sc.sensing_range == 0.5
    assert sc.apf.robot_repulsion_range == 0.5
    assert sc.all_adjust.robot_near_target == 0.5
    assert sc.learning.nearby == 0.5
    # the raw dataclasses keep None: "the sensing range of whichever scenario holds them"
    assert APFParams().robot_repulsion_range is None
    assert AllAdjustParams().robot_near_target is None
    assert LearningParams().nearby is None
    wide = Scenario.preset("1t2r", sensing_range=0.6)
    assert wide.apf.robot_repulsion_range == 0.6
    assert wide.all_adjust.robot_near_target == 0.6
    assert wide.learning.nearby == 0.6
    # explicit values stay, and the resolved scenario equals one built with them explicitly
    fixed = Scenario.preset(
        "1t2r",
        sensing_range=0.6,
        learning=LearningParams(nearby=0.4),
        all_adjust=AllAdjustParams(robot_near_target=0.4),
        apf=APFParams(robot_repulsion_range=0.5),
    )
    assert fixed.learning.nearby == 0.4 and fixed.all_adjust.robot_near_target == 0.4
    assert fixed.apf.robot_repulsion_range == 0.5
    explicit = Scenario.preset(
        "1t2r",
        learning=LearningParams(nearby=0.5),
        all_adjust=AllAdjustParams(robot_near_target=0.5),
        apf=APFParams(robot_repulsion_range=0.5),
    )
    assert explicit == sc


def test_the_sensing_range_is_the_one_home_of_its_followers():
    """`replace(sc, sensing_range=...)` moves every follower with it (no stale copy), keeps
    the explicit values, and gives the scenario (and fingerprint) of a fresh build."""
    from museum_mj.lab.grid import fingerprint

    sc = Scenario.preset("3t3r", apf=APFParams(robot_repulsion_range=0.4))
    moved = dataclasses.replace(sc, sensing_range=0.7)
    followers = (
        moved.apf.target_fade, moved.all_adjust.robot_near_target, moved.learning.nearby,
    )  # fmt: skip
    assert followers == (0.7, 0.7, 0.7)
    assert moved.apf.robot_repulsion_range == 0.4  # given, so it stays
    fresh = Scenario.preset("3t3r", sensing_range=0.7, apf=APFParams(robot_repulsion_range=0.4))
    assert moved == fresh and fingerprint(moved) == fingerprint(fresh)
    assert fingerprint(dataclasses.replace(moved, sensing_range=0.5)) == fingerprint(sc)
    # the wander strength follows the drive's force saturation the same way
    saturated = dataclasses.replace(sc, drive=dataclasses.replace(sc.drive, force_saturation=2.0))
    assert saturated.wander.strength == 2.0
    assert dataclasses.replace(sc, wander=WanderParams(strength=1.0)).wander.strength == 1.0


def test_toml_sets_the_open_choices(tmp_path):
    path = tmp_path / "old.toml"
    path.write_text(
        textwrap.dedent("""
        [all_adjust]
        rule = "per-step"
        scope = "robot"
        recovery = "per-step"
        robot_near_target = 0.40

        [drive]
        force_saturation = 1.0

        [learning]
        nearby = 0.40

        [apf]
        robot_repulsion_range = 0.50

        [wander]
        strength = 1
    """)
    )
    sc = Scenario.from_toml(path)
    aa = sc.all_adjust
    assert (aa.rule, aa.scope, aa.recovery, aa.robot_near_target) == (
        "per-step",
        "robot",
        "per-step",
        0.40,
    )
    assert sc.drive.force_saturation == 1.0 and sc.learning.nearby == 0.40
    assert sc.apf.robot_repulsion_range == 0.50
    assert sc.wander.strength == 1.0 and isinstance(sc.wander.strength, float)
    default = Scenario.preset("1t2r")
    assert (default.all_adjust.rule, default.all_adjust.scope) == ("per-encounter", "target")
    assert default.all_adjust.recovery == "on-loss"
    assert default.drive.force_saturation == 1.5


def test_unknown_choice_lists_the_choices(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[all_adjust]\nrule = "sometimes"\n')
    message = _refused(lambda: Scenario.from_toml(path), "all_adjust.rule")
    assert "'per-encounter'" in message and "'per-step'" in message
    path.write_text('[all_adjust]\nscope = "team"\n')
    message = _refused(lambda: Scenario.from_toml(path), "all_adjust.scope")
    assert "'target'" in message and "'robot'" in message
    path.write_text('[all_adjust]\nrecovery = "never"\n')
    message = _refused(lambda: Scenario.from_toml(path), "all_adjust.recovery")
    assert "'on-loss'" in message and "'per-step'" in message
