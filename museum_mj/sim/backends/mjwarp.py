"""MuJoCo Warp: the episodes of a batch as the worlds of one `mujoco_warp` model (issue 17).

The museum's MJCF is compiled once by C MuJoCo (`museum_mj.sim.world.compile_world`) and put
on a Warp device (`mujoco_warp.put_model`); the E episodes of the batch are E worlds of one
`mujoco_warp.Data` (`put_data(..., nworld=E)`), stepped together, `scenario.substeps`
physics steps of `physics_dt` per control step (on CUDA one captured graph of them). The
interface is `MujocoBackend`'s: wheel commands into the motors' ctrl and the targets into
their mocap bodies, poses and tilt from the robots' free joints, chassis velocities from
their qvel. MuJoCo Warp computes in float32 (`Capabilities.float_bits`), so its trajectories
follow C MuJoCo's float64 ones only to float32 precision (experiments/mjwarp_fidelity.py).

Device. `Capabilities` are declared when the backend is registered, before anything knows
the machine, so they say "cpu", where it always runs; the class picks its device when a
batch is built: `device=` "cuda" or "cpu", else the environment variable `MUSEUM_MJ_DEVICE`
(what `run --device` and `bench --device` set, so that the sweep's worker processes inherit
it), else "cuda" when Warp finds a CUDA device and "cpu" otherwise. The instance's `device`
says where it runs, in the table's words ("gpu" or "cpu").

Opt-in. On a CPU MuJoCo Warp is slow: 15 control steps/s for one world, 2000-3600
episode-steps/s at 100 worlds against C MuJoCo's 15000-25000 on 2 threads
(experiments/results/mjwarp); its kernels compile for about a minute per model the first
time (then load from Warp's kernel cache in about 5 s).
It is registered with `Capabilities.opt_in`, so it runs only where it is named
(`--backend mjwarp`): `--backend both`, `run --side-by-side` and fidelity's defaults take
the physical backends that are not opt-in (`museum_mj.sim.backend_table.physical`).

Buffers. MuJoCo Warp allocates its contacts and constraint rows once: `contact_buffers`
sizes them from the robot count with a margin over what the museum needs (each robot rests
on 4 contacts, 10 constraint rows; a chassis touching a wall or another chassis adds up to 4
contacts of 4 rows each).

Checks, as `MujocoBackend`'s, after each control step (`SimulationDiverged` naming the
episode, its seed and the control step): MuJoCo Warp's overflow bits of each world
(`Data.overflow`: a full contact buffer, more constraint rows than `njmax`, a bad
acceleration, ...; the solver's iteration limits are no divergence, as in C MuJoCo); finite
qpos and qvel; and the clock, each world's time against the float32 sum of its physics steps
(float32 time drifts from steps x dt by 0.17 s over 40000 steps: the sum is the exact
expectation). The flags are computed on the device by one kernel (`_status_kernel`), so a
control step brings back E integers and the poses, not the whole state.

Host traffic. The compiled engine (`museum_mj.engine`) computes in float64 on Warp's CPU
device and drives this backend through `step_with` and `robot_poses`: per control step the
wheel speeds and target positions go in (ctrl (E, nu) and mocap_pos (E, nmocap, 3) as
float32) and the poses come out (qpos (E, nq)) with the status flags (E,) (`host_bytes`;
60 B in and 112 B out per world of 3t3r). On the CPU device these arrays are the worlds' own
memory (zero-copy views, written and read through NumPy); on CUDA they are copies.
`step_arrays` is the same step on Warp arrays, for a caller whose state lives in them: two
kernels copy the commands in and the poses out on the worlds' device (one cross-device copy
each way when the caller's arrays are elsewhere), bit for bit the same trajectory; only the
status flags reach the host. The engine does not call it yet (`museum_mj.engine.episodes`
steps a non-MuJoCo backend through `step_with`).

Not run here: the CUDA path (the device, the captured graph), written to MuJoCo Warp's
documented use; no machine of the project has a GPU. `python -m museum_mj.bench --backend
mjwarp` measures it where one exists.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import mujoco
import numpy as np

from museum_mj.sim.backend_table import DEVICE_VARIABLE, WARP_DEVICES, Capabilities
from museum_mj.sim.backends.base import BatchBackend, SimulationDiverged
from museum_mj.sim.diffdrive import free_joint_tilt, free_joint_to_pose, pose_to_free_joint
from museum_mj.sim.errors import ConfigError
from museum_mj.sim.scenario import Scenario
from museum_mj.sim.world import compile_world
from museum_mj.warp_init import wp  # Warp initialised quietly, as the engine has it

INSTALL = "pip install 'museum_mj[warp]'"
try:
    import mujoco_warp as mjw
except ImportError:
    raise ConfigError(
        f"backend 'mjwarp': needs MuJoCo Warp, which is not installed: {INSTALL}"
    ) from None

# A world's overflow bits that end an episode: every one but the solver's iteration limits,
# which C MuJoCo does not warn about either.
FATAL = int(mjw.OverflowType.ALL) & ~int(
    mjw.OverflowType.ITERATIONS | mjw.OverflowType.LS_ITERATIONS
)
STATUS_NOT_FINITE, STATUS_CLOCK = 1, 2  # the status kernel's bits beside the overflow's
_NOT_FINITE_FLAG = wp.constant(STATUS_NOT_FINITE << 16)  # the same bits, in the kernel
_CLOCK_FLAG = wp.constant(STATUS_CLOCK << 16)
# m: robots start this far into the floor. Placed on it (z = 0, as C MuJoCo places them) the
# wheels and casters touch it at a distance of exactly 0, which float32 rounding of the
# rotated geom positions turns into +1e-9 m for some: no contact, and that robot pitches onto
# the floor in its first step. 1e-6 m is 2000 times less than a resting robot's penetration.
SEAT = 1e-6
Z_OFFSET = 2  # a free joint's qpos is x y z qw qx qy qz


def contact_buffers(n_robots: int) -> tuple[int, int]:
    """(contacts, constraint rows) to allocate per world for `n_robots` robots.

    Each robot rests on 4 contacts (2 wheels of condim 3, 4 pyramid rows each; 2 frictionless
    casters, 1 row each: 10 rows). A chassis (cylinder) touching a wall or another chassis
    makes up to 4 contacts of condim 3. The allocation is the resting need plus 3 such
    touches per robot: 16 contacts and 58 rows per robot. Measured in 1200 episodes of 2000
    steps (experiments/results/mjwarp/FIDELITY.md): contacts 4.0-4.05 per robot on average
    over a batch's worlds (the contact buffer is shared by all worlds of a batch), at most
    38 rows in one world of 3t3r (30 resting) and 36 of 1t2r (20 resting): 4 times margin
    on contacts, 3 to 4 on rows. An episode that needs more overflows and is refused
    (`SimulationDiverged`), never truncated.
    """
    contacts = n_robots * (4 + 3 * 4)
    rows = n_robots * (10 + 3 * 4 * 4)
    return contacts, rows


def contact_normal_forces(
    model: mujoco.MjModel, data: mujoco.MjData
) -> dict[tuple[int, int], float]:
    """Normal force, N, of each contact pair (geom ids, sorted) of `data`, pairs with several
    contacts summed: what the fidelity comparison and its test set side by side."""
    forces: dict[tuple[int, int], float] = {}
    f = np.zeros(6)
    for i in range(data.ncon):
        pair = tuple(sorted(int(g) for g in data.contact[i].geom))
        mujoco.mj_contactForce(model, data, i, f)
        forces[pair] = forces.get(pair, 0.0) + f[0]
    return forces


def resolve_device(device: str | None = None) -> str:
    """The Warp device a batch runs on: `device` ("cuda" or "cpu"), else the environment
    variable `MUSEUM_MJ_DEVICE`, else "cuda" when Warp finds one and "cpu" otherwise.

    Raises:
        ConfigError: an unknown device, or "cuda" on a machine without one.
    """
    chosen = device or os.environ.get(DEVICE_VARIABLE) or None
    if chosen is None:
        return "cuda" if wp.is_cuda_available() else "cpu"
    if chosen not in WARP_DEVICES:
        raise ConfigError(f"device: one of {WARP_DEVICES}, got {chosen!r}")
    if chosen == "cuda" and not wp.is_cuda_available():
        raise ConfigError("device: 'cuda' asked for, but Warp finds no CUDA device here")
    return chosen


@wp.kernel
def _status_kernel(
    qpos: wp.array2d(dtype=wp.float32),
    qvel: wp.array2d(dtype=wp.float32),
    time: wp.array(dtype=wp.float32),
    overflow: wp.array(dtype=wp.int32),
    expected: wp.float32,
    tolerance: wp.float32,
    fatal: wp.int32,
    status: wp.array(dtype=wp.int32),
):
    """Per world: its fatal overflow bits, STATUS_NOT_FINITE << 16 for a NaN or an infinity in
    qpos or qvel, STATUS_CLOCK << 16 for a time off `expected` by more than `tolerance` s."""
    w = wp.tid()
    bad = int(0)  # noqa: UP018 (Warp's way to declare a variable the loops change)
    for i in range(qpos.shape[1]):
        if not wp.isfinite(qpos[w, i]):
            bad = 1
    for i in range(qvel.shape[1]):
        if not wp.isfinite(qvel[w, i]):
            bad = 1
    flags = overflow[w] & fatal
    if bad != 0:
        flags = flags | _NOT_FINITE_FLAG
    if not (wp.abs(time[w] - expected) <= tolerance):
        flags = flags | _CLOCK_FLAG
    status[w] = flags


@wp.kernel
def _commands_kernel(
    wheels: wp.array3d(dtype=wp.float64),
    targets: wp.array3d(dtype=wp.float64),
    wheel_ctrl: wp.array2d(dtype=wp.int32),
    target_mocap: wp.array(dtype=wp.int32),
    ctrl: wp.array2d(dtype=wp.float32),
    mocap: wp.array2d(dtype=wp.vec3),
):
    """Per world: wheel speeds (R, 2) rad/s into the motors' ctrl, targets (M, 2) m into
    their mocap bodies on the floor, as `write_commands` does on the host."""
    e = wp.tid()
    for r in range(wheels.shape[1]):
        for side in range(2):
            ctrl[e, wheel_ctrl[r, side]] = wp.float32(wheels[e, r, side])
    for j in range(targets.shape[1]):
        x = wp.float32(targets[e, j, 0])
        y = wp.float32(targets[e, j, 1])
        mocap[e, target_mocap[j]] = wp.vec3(x, y, wp.float32(0.0))


@wp.kernel
def _poses_kernel(
    qpos: wp.array2d(dtype=wp.float32),
    root_qpos: wp.array(dtype=wp.int32),
    poses: wp.array3d(dtype=wp.float64),
):
    """Per (world, robot): x [m], y [m] and the yaw [rad] of its free joint, in float64, as
    `museum_mj.sim.diffdrive.free_joint_to_pose` computes them."""
    e, r = wp.tid()
    a = root_qpos[r]
    w = wp.float64(qpos[e, a + 3])
    qx = wp.float64(qpos[e, a + 4])
    qy = wp.float64(qpos[e, a + 5])
    qz = wp.float64(qpos[e, a + 6])
    two = wp.float64(2.0)
    poses[e, r, 0] = wp.float64(qpos[e, a])
    poses[e, r, 1] = wp.float64(qpos[e, a + 1])
    poses[e, r, 2] = wp.atan2(two * (w * qz + qx * qy), wp.float64(1.0) - two * (qy * qy + qz * qz))


class MjwarpBackend(BatchBackend):
    """E episodes as E MuJoCo Warp worlds of one model, on `device` (see the module doc)."""

    name = "mjwarp"
    capabilities = Capabilities(
        physical=True, threads="pool", chassis_velocity=True, float_bits=32, opt_in=True
    )

    def __init__(
        self,
        scenario: Scenario,
        seeds: int | Sequence[int] = 0,
        nthread: int | None = None,
        device: str | None = None,
    ):
        """nthread: accepted as any "pool" backend's (`make_batch`); Warp's CPU device runs
        its kernels on one thread, so it changes nothing."""
        self.model, self.index = compile_world(scenario)
        self.warp_device = resolve_device(device)
        n = len(seeds) if not isinstance(seeds, int | np.integer) else 1
        self.nconmax, self.njmax = contact_buffers(scenario.n_robots)
        self._free = self.index.root_qpos[:, None] + np.arange(7)
        data = mujoco.MjData(self.model)
        with wp.ScopedDevice(self.warp_device):
            self._m = mjw.put_model(self.model)
            self._m.opt.warn_overflow = int(mjw.OverflowType.BADQACC)  # checked, not printed
            self._d = mjw.put_data(
                self.model, data, nworld=n, nconmax=self.nconmax, njmax=self.njmax
            )
            self._status = wp.zeros(n, dtype=wp.int32)
        self._cpu = not wp.get_device(self.warp_device).is_cuda
        self._qpos0 = np.asarray(self.model.qpos0, dtype=np.float32)
        self._dt = np.float32(self.model.opt.timestep)
        self._clock = np.float32(0.0)  # the float32 sum of the physics steps taken
        self._graph = None
        self._linked: dict | None = None
        super().__init__(scenario, seeds)

    @property
    def device(self) -> str:
        """Where this batch computes, in the table's words: "gpu" or "cpu"."""
        return "cpu" if self._cpu else "gpu"

    @property
    def data(self) -> object:
        """The batch's `mujoco_warp.Data` (E worlds) on its device, in place."""
        return self._d

    @property
    def warp_model(self) -> object:
        """The batch's `mujoco_warp.Model` on its device."""
        return self._m

    def _host(self, a: wp.array) -> np.ndarray:
        """`a` on the host: its own memory on the CPU device, a copy from CUDA."""
        return a.numpy()

    def _place_robots(self, poses: np.ndarray) -> None:
        with wp.ScopedDevice(self.warp_device):
            mjw.reset_data(self._m, self._d)
        qpos = np.tile(self._qpos0, (self.n_episodes, 1))
        qpos[:, self._free] = pose_to_free_joint(poses)
        qpos[:, self.index.root_qpos + Z_OFFSET] = -SEAT  # each free joint's z
        self._d.qpos.assign(qpos)
        self._d.ctrl.zero_()
        self._write_targets(self._target_positions)
        self._clock = np.float32(0.0)

    def _write_targets(self, target_positions: np.ndarray) -> None:
        """(E, M, 2) target positions, m, into their mocap bodies, on the floor."""
        mocap = self._host(self._d.mocap_pos).reshape(self.n_episodes, -1, 3)
        mocap[:, self.index.target_mocap, :2] = target_positions
        mocap[:, self.index.target_mocap, 2] = 0.0
        if not self._cpu:
            self._d.mocap_pos.assign(mocap)

    def write_commands(self, wheel_speeds: np.ndarray, target_positions: np.ndarray) -> None:
        """One control step's commands, as `MujocoBackend.write_commands`: wheel speeds
        (E, R, 2) rad/s, already saturated, into ctrl, targets (E, M, 2) m into mocap_pos."""
        ctrl = self._host(self._d.ctrl)
        ctrl[:, self.index.wheel_ctrl] = wheel_speeds
        if not self._cpu:
            self._d.ctrl.assign(ctrl)
        self._write_targets(target_positions)

    def step_physics(self) -> None:
        """`scenario.substeps` physics steps of every world and nothing else: no checks, no
        step count (on CUDA one captured graph, recorded at the first call)."""
        substeps = self.scenario.substeps
        with wp.ScopedDevice(self.warp_device):
            if self._cpu:
                for _ in range(substeps):
                    mjw.step(self._m, self._d)
            else:
                if self._graph is None:
                    with wp.ScopedCapture() as capture:
                        for _ in range(substeps):
                            mjw.step(self._m, self._d)
                    self._graph = capture.graph
                wp.capture_launch(self._graph)
        for _ in range(substeps):
            self._clock = np.float32(self._clock + self._dt)

    def _advance(self) -> None:
        self.write_commands(self.wheel_speeds, self._target_positions)
        self.step_physics()
        self._check()

    def step_arrays(self, wheels: wp.array, targets: wp.array, poses: wp.array) -> None:
        """`step_with` and `robot_poses` on Warp arrays, for a caller whose state lives in
        them (the compiled engine): wheel speeds (E, R, 2) rad/s, already saturated, and
        target positions (E, M, 2) m, float64, go into the worlds by a kernel, and after the
        physics and the checks the poses (E, R, 3) are written into `poses` by another. On
        one device nothing crosses to the host but the status flags (E,); from another
        device (the engine on the CPU, the worlds on CUDA) the arrays are copied between the
        devices. `wheel_speeds` and `target_positions()` are not updated."""
        dev = self.warp_device
        links = self._links(wheels, targets, poses)
        if links["wheels"] is not wheels:
            wp.copy(links["wheels"], wheels)
            wp.copy(links["targets"], targets)
        ix, d = links["index"], self._d
        wp.launch(_commands_kernel, dim=self.n_episodes,
                  inputs=[links["wheels"], links["targets"], ix[0], ix[1]],
                  outputs=[d.ctrl, d.mocap_pos], device=dev)  # fmt: skip
        self.step_physics()
        self._check()
        wp.launch(_poses_kernel, dim=(self.n_episodes, self.scenario.n_robots),
                  inputs=[d.qpos, ix[2]], outputs=[links["poses"]], device=dev)  # fmt: skip
        if links["poses"] is not poses:
            wp.copy(poses, links["poses"])
        self.step_count += 1

    def _links(self, wheels: wp.array, targets: wp.array, poses: wp.array) -> dict:
        """The arrays `step_arrays` launches on: the caller's when they are on the worlds'
        device, else staging arrays there (made once); and the index arrays."""
        dev = wp.get_device(self.warp_device)
        if self._linked is None:
            ix = self.index
            index = [wp.array(np.asarray(a, dtype=np.int32), dtype=wp.int32, device=dev)
                     for a in (ix.wheel_ctrl, ix.target_mocap, ix.root_qpos)]  # fmt: skip
            self._linked = {"index": index}
        linked = self._linked
        for key, a in (("wheels", wheels), ("targets", targets), ("poses", poses)):
            if a.device == dev:
                linked[key] = a
            elif linked.get(key) is None or linked[key].device != dev:
                linked[key] = wp.empty(a.shape, dtype=a.dtype, device=dev)
        return linked

    def status(self) -> np.ndarray:
        """(E,) each world's check flags after the last control step: its fatal MuJoCo Warp
        overflow bits (`mujoco_warp.OverflowType`), and (STATUS_NOT_FINITE, STATUS_CLOCK)
        << 16 for a non-finite state and a clock off the physics steps taken."""
        d = self._d
        wp.launch(
            _status_kernel,
            dim=self.n_episodes,
            inputs=[d.qpos, d.qvel, d.time, d.overflow, self._clock,
                    np.float32(0.5 * self.scenario.physics_dt), FATAL],
            outputs=[self._status],
            device=self.warp_device,
        )  # fmt: skip
        return self._host(self._status)

    def _where(self, episode: int) -> str:
        """'episode e (seed s) at control step k, t = ... s' for the step just taken."""
        t = (self.step_count + 1) * self.scenario.control_dt
        return (
            f"episode {episode} (seed {self.seeds[episode]}) at control step {self.step_count}, "
            f"t = {t:.3f} s"
        )

    def _check(self) -> None:
        status = self.status()
        if not status.any():
            return
        episode = int(np.flatnonzero(status)[0])
        flags = int(status[episode])
        if flags >> 16 & STATUS_NOT_FINITE:
            raise SimulationDiverged(
                f"non-finite robot pose or velocity (qpos/qvel) in {self._where(episode)}"
            )
        if flags & FATAL:
            names = [f.name for f in mjw.OverflowType if f.value & flags & FATAL and f.name]
            raise SimulationDiverged(
                f"MuJoCo Warp overflow {'|'.join(map(str, names))} in {self._where(episode)}"
                " (BADQACC: a bad acceleration; the others: buffers too small, see "
                "museum_mj.sim.backends.mjwarp.contact_buffers)"
            )
        time = float(self._host(self._d.time)[episode])
        raise SimulationDiverged(
            f"MuJoCo Warp's clock is off (time {time:.3f} s instead of {self._clock:.3f} s) "
            f"in {self._where(episode)}"
        )

    def host_bytes(self) -> dict[str, int]:
        """Bytes between the host and the worlds per control step through `step_with` and
        `robot_poses`: "in" (ctrl and mocap_pos written), "out" (qpos read for the poses,
        the status flags), as float32 and int32 arrays of every world."""
        d = self._d
        return {
            "in": d.ctrl.capacity + d.mocap_pos.capacity,
            "out": d.qpos.capacity + self._status.capacity,
        }

    def _free_joints(self) -> np.ndarray:
        return self._host(self._d.qpos)[:, self._free].astype(float)

    def robot_poses(self) -> np.ndarray:
        return free_joint_to_pose(self._free_joints())

    def robot_tilt(self) -> np.ndarray:
        return free_joint_tilt(self._free_joints())

    def chassis_velocity(self) -> np.ndarray:
        """(E, R, 3): forward speed [m/s] and lateral speed [m/s] in the robot frame, yaw rate
        [rad/s] (from the free joint's velocity), as `MujocoBackend.chassis_velocity`."""
        adr = self.index.root_qvel
        v = self._host(self._d.qvel).astype(float)
        yaw = self.robot_poses()[..., 2]
        vx, vy = v[:, adr], v[:, adr + 1]
        c, s = np.cos(yaw), np.sin(yaw)
        return np.stack([c * vx + s * vy, -s * vx + c * vy, v[:, adr + 5]], axis=-1)

    def get_data(self, episode: int = 0, data: mujoco.MjData | None = None) -> mujoco.MjData:
        """One world's state as a C MuJoCo MjData, kinematics computed (rendering, and the
        per-step comparison with C MuJoCo: contacts and constraint forces included)."""
        data = mujoco.MjData(self.model) if data is None else data
        mjw.get_data_into(data, self.model, self._d, world_id=episode)
        mujoco.mj_kinematics(self.model, data)
        return data
