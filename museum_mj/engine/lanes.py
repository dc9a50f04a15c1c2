"""MuJoCo in lanes: host threads step lanes of the batch (`sim.backends.mujoco_lanes`,
`museum_mj.sim.lanes`), a block of control steps per launch.

A lane is a contiguous share of the batch's episodes on a one-thread MuJoCo C batch of its
own (`sim.backends.mujoco_cbatch`). A lane's step is its next block of `BLOCK` control steps:
its episodes' numbers for the block, drawn into their rows of the one `Draws` from their own
streams, then one launch of `lane_block_kernel` (one kernel thread), which runs the block
step after step: the lane's physics (the kernel calls MuJoCo's `mjb_step` itself), then per
episode its readings, metric sums and checks and the next step's act. So the host does
nothing between two physics steps, the controllers' code runs on all of a lane's episodes
while it is warm in the core's caches, and the threads of MuJoCo's pool each take the lane
furthest behind and never wait for the other lanes. An episode's numbers, and with them
every result, are those of one batch.

A step that MuJoCo raises on, or whose checks flag an episode, stops the lane there; the
lanes behind it run on to that block and none past it, and the failure raised is the one a
single batch would have raised (`museum_mj.sim.lanes.first_failure`, the host's checks
naming it: `mujoco_lanes.Lane.failure`).
"""

from __future__ import annotations

from collections.abc import Callable

from museum_mj.engine import state as st
from museum_mj.engine import step as kernel
from museum_mj.engine._warp import wp
from museum_mj.engine.arrays import DEVICE
from museum_mj.engine.shares import packed
from museum_mj.engine.world_arrays import blocks as draw_blocks
from museum_mj.sim.backends import mujoco_lanes
from museum_mj.sim.backends.mujoco import MujocoBackend
from museum_mj.sim.backends.mujoco_lanes import Lane
from museum_mj.sim.lanes import step_lanes
from museum_mj.sim.scenario import Scenario


def lane_physics(lane: Lane) -> kernel.Physics:
    """A lane's MuJoCo for its kernels: its physics function, C batch, substeps and dt."""
    sim = lane.sim
    return kernel.physics(lane.physics_step, lane.batch.address, sim._substeps, sim._physics_dt)


def run_lanes(
    sc: Scenario, mode: int, steps: int, c: st.Constants, d: st.Draws, s: st.Episodes,
    streams: list, learning: bool, sim: MujocoBackend,
) -> None:  # fmt: skip
    """`steps` control steps of every episode in lanes of `sim`: one lane on one MuJoCo
    thread, else `mujoco_lanes.LANES_PER_THREAD` per thread of its pool (`sim.nthread`),
    scheduled by `museum_mj.sim.lanes.step_lanes`, a lane's step being a block of `BLOCK`
    control steps in one launch of `lane_block_kernel`.

    Raises:
        SimulationDiverged: an episode failed a check (`LaneFailure`, naming it as the
            whole batch would).
    """
    blocks = draw_blocks(steps)

    def recorded(lane: Lane) -> Callable[[int], None]:
        """Block b of one lane, its launch recorded here, on the calling thread (Warp loads
        a module on its first launch, which two threads must not do at once)."""
        tick = wp.zeros(2, dtype=wp.int32, device=DEVICE)  # the block's first step, its length
        stopped = wp.full(1, -1, dtype=wp.int32, device=DEVICE)  # the step it stopped at
        ticks, stops = tick.numpy(), stopped.numpy()  # in place
        inputs = [mode, tick, c, d, s, st.link(lane.bound_arrays()), lane_physics(lane), stopped]
        launch = packed(wp.launch(kernel.lane_block_kernel, dim=1, device=DEVICE,
                                  record_cmd=True, inputs=inputs))  # fmt: skip
        rows = slice(lane.first, lane.first + lane.n)

        def step(b: int) -> None:
            t0, n = blocks[b]
            st.draw_into(d, sc, streams[rows], learning, lane.first)
            ticks[0], ticks[1] = t0, n
            launch()
            if stops[0] < 0:
                lane.step_count = t0 + n
                return
            lane.step_count = int(stops[0])
            raise lane.failure(lane.step_count, b)

        return step

    wheels, targets = s.wheels.numpy(), s.target_pos.numpy()
    threads = sim.nthread
    k = 1 if threads == 1 else threads * mujoco_lanes.LANES_PER_THREAD
    with sim.lanes(k, wheels, targets) as lanes:
        stepped = [recorded(lane) for lane in lanes]
        step_lanes(len(lanes), threads, len(blocks), lambda i, b: stepped[i](b))
