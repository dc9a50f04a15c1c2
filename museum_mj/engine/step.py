"""A control step of every episode of a batch, compiled: one Warp thread per episode.

Per step, in the order of `museum_mj.episode.run_episodes` (reference engine):

1. `act_episode`: the policy's update from the current readings (fixed weight 1.0,
   all-adjust, the learner, whose reward terms are those of the readings after the step
   before, or none: the weights the host wrote per robot stay, `MODE_FIXED`); per robot the
   APF vector with those weights (all-adjust with scope "target": its weights per target)
   plus the wander vector, driven to wheel speeds; wander dead-reckons the rotation of those
   wheels (`museum_mj.control.Controller.act`); the backend's saturation of the wheels, then
   the targets' step (`BatchBackend.step`);
2. the physics: the kinematic twin's step here (`twin_step`), or MuJoCo on the host;
3. `observe_episode`: the readings and the metric sums.

A step at t == 0 first places the targets and senses the start (`start_episode`), as the
backend's reset and the loop's first `sense` do.

Kernels: `step_kernel` runs the twin's steps t0 .. t0 + n_steps - 1 in one launch, for the
episodes from e0 on (so that host threads can each run a share of a batch);
`act_kernel` and `observe_kernel` are steps 1 and 3 of one step, around physics stepped on
the host, for the episodes from e0 on likewise; `lane_block_kernel` runs a block of MuJoCo's
steps in a lane, calling the lane's physics itself. The state is an `engine.state.Episodes`,
the numbers one block of `Draws` (index k0 + k within the block).
"""

from __future__ import annotations

from museum_mj.engine._warp import wp
from museum_mj.engine.apf import apf_robot
from museum_mj.engine.drive import drive_robot
from museum_mj.engine.learner import learner_episode
from museum_mj.engine.metrics import record_metrics
from museum_mj.engine.policies import all_adjust_episode, fixed_weights
from museum_mj.engine.sensing import sense_robot
from museum_mj.engine.state import Constants, Draws, Episodes, Link
from museum_mj.engine.twin import saturate, twin_step
from museum_mj.engine.world import targets_reset, targets_step, wander_turned, wander_vector

# No fused multiply-add, as in every module holding engine kernels (see engine.kernels); no
# adjoint code (nothing here is differentiated), which shortens the kernels' compile time
wp.set_module_options({"fuse_fp": False, "enable_backward": False})

MODE_APF = wp.constant(0)
MODE_ALL_ADJUST = wp.constant(1)
MODE_LEARNING = wp.constant(2)
MODE_FIXED = wp.constant(3)  # the weights the host wrote stay (`episodes.run_fixed_weights`)


@wp.func(inline=True)  # Warp hands structs by value: inlined, no copy per call
def sense_episode(e: wp.int32, c: Constants, s: Episodes):
    """The readings of every robot of episode e (`engine.sensing.sense_robot`)."""
    for r in range(s.poses.shape[1]):
        sense_robot(e, r, s.poses, s.target_pos, c.walls, c.walk.obstacles, c.sensing_range,
                    s.target_xy,
                    s.target_seen, s.robot_xy, s.robot_seen, s.wall_xy, s.wall_seen)  # fmt: skip


@wp.func(inline=True)
def observe_episode(e: wp.int32, c: Constants, s: Episodes):
    """The readings of episode e and the metric sums of the step
    (`engine.metrics.record_metrics`)."""
    sense_episode(e, c, s)
    record_metrics(e, s.target_seen, s.observers, s.waste_steps, s.targets_observed_sum,
                   s.free_robots_sum, s.unneeded_robots_sum)  # fmt: skip


@wp.func(inline=True)
def start_episode(e: wp.int32, c: Constants, s: Episodes):
    """The targets at their start and the first readings, as at the backend's reset."""
    targets_reset(e, c.target_start, c.walk, s.target_pos, s.target_heading)
    sense_episode(e, c, s)


@wp.func(inline=True)
def act_episode(e: wp.int32, mode: wp.int32, k: wp.int32, c: Constants, d: Draws, s: Episodes):
    """Step 1 of the module docstring for episode e, with the block's numbers at index k."""
    if mode == MODE_APF:
        fixed_weights(e, wp.float64(1.0), s.weights)
    elif mode == MODE_ALL_ADJUST:
        all_adjust_episode(e, s.target_xy, s.target_seen, s.robot_xy, s.robot_seen, c.adjust,
                           s.was_crowded, s.target_weights, s.weights)  # fmt: skip
    elif mode == MODE_LEARNING:
        learner_episode(e, k, s.target_seen, s.robot_xy, s.robot_seen, c.learn, c.actions,
                        d.learner_u, s.q, s.visits, s.action, s.state, s.unchanged, s.steps,
                        s.terms, s.weights, s.counts, s.window_counts, s.window_values)  # fmt: skip
    per_target = mode == MODE_ALL_ADJUST and c.adjust.per_target
    for r in range(s.poses.shape[1]):
        for m in range(s.target_pos.shape[1]):
            if per_target:
                s.attraction[e, r, m] = s.target_weights[e, r, m]
            else:
                s.attraction[e, r, m] = s.weights[e, r]
    wander_vector(e, k, d.wander_u, s.target_seen, c.turn_probability, c.strength,
                  s.wander_heading, s.wander_vec)  # fmt: skip
    for r in range(s.poses.shape[1]):
        pull, robots, walled = apf_robot(e, r, s.target_xy, s.target_seen, s.robot_xy,
                                         s.robot_seen, s.wall_xy, s.wall_seen, s.attraction,
                                         c.knots)  # fmt: skip
        fx = pull[0] + robots[0] + walled[0] + s.wander_vec[e, r, 0]
        fy = pull[1] + robots[1] + walled[1] + s.wander_vec[e, r, 1]
        left, right = drive_robot(fx, fy, c.law, c.wheel_radius[r], c.axle_length[r],
                                  c.max_wheel_speed[r])  # fmt: skip
        s.wheels[e, r, 0] = left
        s.wheels[e, r, 1] = right
    wander_turned(e, s.wheels, c.wheel_radius, c.axle_length, c.dt, s.wander_heading)
    saturate(e, s.wheels, c.max_wheel_speed)
    targets_step(e, k, d.target_noise, c.walk, s.target_pos, s.target_heading)


@wp.kernel
def step_kernel(
    mode: wp.int32, t0: wp.int32, k0: wp.int32, n_steps: wp.int32, e0: wp.int32, c: Constants,
    d: Draws, s: Episodes,
):  # fmt: skip
    """The twin's steps t0 .. t0 + n_steps - 1 of episode e = e0 + tid, numbers from index
    k0 (a launch of dim n runs episodes e0 .. e0 + n - 1: host threads each launch a share)."""
    e = e0 + wp.tid()
    if t0 == 0:
        start_episode(e, c, s)
    for k in range(n_steps):
        act_episode(e, mode, k0 + k, c, d, s)
        twin_step(e, s.wheels, c.wheel_radius, c.axle_length, c.chassis_radius, c.walls,
                  c.walk.obstacles, c.dt, s.poses, s.push)  # fmt: skip
        observe_episode(e, c, s)


@wp.func(inline=True)
def write_commands(e: wp.int32, s: Episodes, link: Link):
    """Episode e's saturated wheels and its targets into MuJoCo's ctrl and mocap."""
    i = e - link.first
    for r in range(s.wheels.shape[1]):
        link.ctrl[i, link.wheel_ctrl[r, 0]] = s.wheels[e, r, 0]
        link.ctrl[i, link.wheel_ctrl[r, 1]] = s.wheels[e, r, 1]
    for m in range(s.target_pos.shape[1]):
        link.mocap[i, link.target_mocap[m], 0] = s.target_pos[e, m, 0]
        link.mocap[i, link.target_mocap[m], 1] = s.target_pos[e, m, 1]
        link.mocap[i, link.target_mocap[m], 2] = wp.float64(0.0)


@wp.kernel
def act_kernel(
    mode: wp.int32, tick: wp.array(dtype=wp.int32), e0: wp.int32, linked: wp.bool,
    c: Constants, d: Draws, s: Episodes, link: Link,
):  # fmt: skip
    """Step t = tick[0]'s act of episode e = e0 + tid (numbers at index k = tick[1]), before
    physics on the host; `linked`: also write the wheels and targets into MuJoCo's ctrl and
    mocap. The host writes `tick` in place each step (no launch parameter to repack)."""
    e = e0 + wp.tid()
    t = tick[0]
    k = tick[1]
    if t == 0:
        start_episode(e, c, s)
    act_episode(e, mode, k, c, d, s)
    if linked:
        write_commands(e, s, link)


@wp.func(inline=True)
def free_joint_pose(e: wp.int32, r: wp.int32, link: Link, poses: wp.array3d(dtype=wp.float64)):
    """Robot r's planar pose from its free joint's qpos, as `sim.diffdrive.free_joint_to_pose`:
    x, y and the quaternion's yaw."""
    a = link.root_qpos[r]
    i = e - link.first
    w = link.qpos[i, a + 3]
    qx = link.qpos[i, a + 4]
    qy = link.qpos[i, a + 5]
    qz = link.qpos[i, a + 6]
    two = wp.float64(2.0)
    poses[e, r, 0] = link.qpos[i, a]
    poses[e, r, 1] = link.qpos[i, a + 1]
    poses[e, r, 2] = wp.atan2(two * (w * qz + qx * qy), wp.float64(1.0) - two * (qy * qy + qz * qz))


@wp.func
def physics_flag(e: wp.int32, clock: wp.float64, link: Link) -> wp.int32:
    """1 where row e of the link (an episode) may fail `MujocoBackend`'s checks after its
    step, else 0: a qpos or qvel not finite, a time off `clock` s by more than the tolerance,
    a warning counter above its value at reset (the host's checks then name it).

    Branch-free over the state: v * 0 is 0 for a finite v and NaN for a NaN or an infinity,
    so the sum of every v * 0 is 0 exactly when every value is finite (NaN != 0 holds); two
    sums, qpos's and qvel's, so that neither waits on the other's additions."""
    zero = wp.float64(0.0)
    positions = zero
    for i in range(link.qpos.shape[1]):
        positions = positions + link.qpos[e, i] * zero
    velocities = zero
    for i in range(link.qvel.shape[1]):
        velocities = velocities + link.qvel[e, i] * zero
    flag = wp.int32(0)
    if positions + velocities != zero or wp.abs(link.time[e] - clock) > link.clock_tolerance:
        flag = 1
    for k in range(link.warnings.shape[1]):
        if wp.int64(link.warnings[e, k]) > link.warnings_seen[e, k]:
            flag = 1
    return flag


@wp.func(inline=True)
def observe_linked(e: wp.int32, clock: wp.float64, c: Constants, s: Episodes,
                   link: Link) -> wp.int32:  # fmt: skip
    """Episode e's poses from MuJoCo's qpos, its readings and metric sums, and the flag of
    MuJoCo's checks at time clock s (`physics_flag`), returned, and raised in the link's
    `flagged` (every flagged episode writes the same 1, so threads writing at once agree)."""
    for r in range(s.poses.shape[1]):
        free_joint_pose(e, r, link, s.poses)
    observe_episode(e, c, s)
    flag = physics_flag(e - link.first, clock, link)
    if flag != 0:
        link.flagged[0] = 1
    return flag


@wp.kernel
def observe_kernel(
    linked: wp.bool, clock: wp.array(dtype=wp.float64), e0: wp.int32, c: Constants,
    s: Episodes, link: Link,
):  # fmt: skip
    """The readings and metric sums of episode e = e0 + tid after physics on the host;
    `linked`: first the poses from MuJoCo's qpos (else the host wrote them), and last the
    flag of MuJoCo's checks at time clock[0] s (`physics_flag`)."""
    e = e0 + wp.tid()
    if linked:
        observe_linked(e, clock[0], c, s, link)
    else:
        observe_episode(e, c, s)


# mjb_step(batch, NULL, 0, nstep, mjSTAGE_NONE) through its address: every simulation of the
# batch (`int` is a macro in Warp's generated code: the C types are spelled int32_t). MuJoCo's
# C batch lives on the host: compiled for a GPU, the call is left out and reports a failure
_MJB_STEP = """
#if defined(__CUDA_ARCH__)
return -1;
#else
typedef int32_t (*mjb_step_t)(void*, const int32_t*, int32_t, int32_t, int32_t);
return ((mjb_step_t)step)((void*)batch, nullptr, 0, nstep, 0);
#endif
"""


@wp.func_native(_MJB_STEP)
def mjb_step(step: wp.uint64, batch: wp.uint64, nstep: wp.int32) -> wp.int32:
    """nstep physics steps of every simulation of a MuJoCo C batch (`mujoco_cbatch.CBatch`),
    through `step`, the address of mjb_step or of a function of its signature: how many
    simulations MuJoCo raised on (they keep the state they had before)."""
    ...


@wp.struct
class Physics:
    """A lane's MuJoCo for its kernel (`lane_block_kernel`)."""

    step: wp.uint64  # address of mjb_step (`mujoco_cbatch.MJB_STEP`), or of one of its kind
    batch: wp.uint64  # address of the lane's C batch (`mujoco_cbatch.CBatch.address`)
    substeps: wp.int32  # physics steps per control step
    dt: wp.float64  # s, a physics step


def physics(step: int, batch: int, substeps: int, dt: float) -> Physics:
    """The `Physics` of a lane: its step function's and C batch's addresses, substeps, dt s."""
    p = Physics()
    p.step, p.batch, p.substeps, p.dt = step, batch, substeps, dt
    return p


@wp.func(inline=True)
def act_linked(e: wp.int32, t: wp.int32, k: wp.int32, mode: wp.int32, c: Constants, d: Draws,
               s: Episodes, link: Link):  # fmt: skip
    """Step t's act of episode e (numbers at index k) and its commands into MuJoCo."""
    if t == 0:
        start_episode(e, c, s)
    act_episode(e, mode, k, c, d, s)
    write_commands(e, s, link)


@wp.kernel
def lane_block_kernel(
    mode: wp.int32, tick: wp.array(dtype=wp.int32), c: Constants, d: Draws, s: Episodes,
    link: Link, physics: Physics, stopped: wp.array(dtype=wp.int32),
):  # fmt: skip
    """Control steps t0 = tick[0] .. t0 + tick[1] - 1 of a MuJoCo lane, one block of numbers,
    its episodes link.first .. link.first + n - 1 (the rows of its C batch) in a loop of this
    one thread (launched with dim 1): step t0's act; then per step the physics of the lane
    (`mjb_step`), and per episode the readings, metric sums and check flags from MuJoCo's
    state (`observe_linked`) and the next step's act and commands, while the controllers'
    code is warm. A step MuJoCo raised on, or one that flagged an episode, goes into
    stopped[0], and the lane takes no further step (the host names the failure; a flagged
    episode does not act). The host writes `tick` in place before each block."""
    first = link.first
    n = link.qpos.shape[0]
    t0 = tick[0]
    n_steps = tick[1]
    for e in range(first, first + n):
        act_linked(e, t0, 0, mode, c, d, s, link)
    for k in range(n_steps):
        t = t0 + k
        if mjb_step(physics.step, physics.batch, physics.substeps) != 0:
            stopped[0] = t
            return
        clock = wp.float64((t + 1) * physics.substeps) * physics.dt  # s, as `_clock(t)`
        flagged = wp.int32(0)
        for e in range(first, first + n):
            if observe_linked(e, clock, c, s, link) != 0:
                flagged = 1
            elif k + 1 < n_steps:
                act_linked(e, t + 1, k + 1, mode, c, d, s, link)
        if flagged != 0:
            stopped[0] = t
            return
