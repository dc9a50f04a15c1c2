"""MuJoCo in lanes: host threads step lanes of the batch (`sim.backends.mujoco_lanes`,
`museum_mj.sim.lanes`).

A lane is a contiguous share of the batch's episodes on a one-thread MuJoCo batch of its
own. A lane's step is its physics, then one launch of `observe_act_kernel` on its episodes
(the readings, metric sums and check flags of the step, then the next step's act and its
commands into MuJoCo's ctrl and mocap), so each episode's state goes through the caches
once per step; step 0's act runs alone first. The threads of MuJoCo's pool each take the
lane furthest behind and run its next step, never waiting for the other lanes: while one
lane's controllers run, another lane's physics does, so no core idles between MuJoCo's
calls (with one batch on a pool, the controllers run on one core while the pool's threads
wait for the next call). Each lane draws its episodes' numbers into their rows of the one
`Draws` before the step that starts a block, from their own streams, so an episode's
numbers, and with them every result, are those of one batch.

A lane whose episode fails MuJoCo's checks stops; the lanes behind it run on to that step
and none past it, and the failure raised is the one a single batch would have raised
(`museum_mj.sim.lanes.first_failure`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from museum_mj.engine import state as st
from museum_mj.engine import step as kernel
from museum_mj.engine._warp import wp
from museum_mj.engine.arrays import DEVICE
from museum_mj.engine.shares import packed
from museum_mj.engine.world_arrays import BLOCK
from museum_mj.sim.backends import mujoco_lanes
from museum_mj.sim.backends.mujoco import MujocoBackend
from museum_mj.sim.backends.mujoco_lanes import Lane
from museum_mj.sim.lanes import step_lanes
from museum_mj.sim.scenario import Scenario


def run_lanes(
    sc: Scenario, mode: int, steps: int, c: st.Constants, d: st.Draws, s: st.Episodes,
    streams: list, learning: bool, sim: MujocoBackend, trace: np.ndarray | None,
) -> None:  # fmt: skip
    """`steps` control steps of every episode in lanes of `sim`: one lane on one MuJoCo
    thread, else `mujoco_lanes.LANES_PER_THREAD` per thread of its pool (`sim.nthread`),
    scheduled by `museum_mj.sim.lanes.step_lanes`; `trace` (steps, E, R), if given, gets the
    weights in force at every step.

    A lane's step t: its physics, then one launch of `observe_act_kernel` (step t's
    readings, metric sums and check flags, then step t + 1's act and commands), then the
    host's checks if an episode is flagged; step 0's act runs first, alone.

    Raises:
        SimulationDiverged: an episode failed a check (`LaneFailure`, naming it as the
            whole batch would).
    """
    weights = s.weights.numpy()

    def recorded(lane: Lane) -> Callable[[int], None]:
        """Step t of one lane, its launches recorded here, on the calling thread (Warp
        loads a module on its first launch, which two threads must not do at once)."""
        link = st.link(lane.bound_arrays())
        # the next step t + 1, its index in the draw block, whether it is run (0 or 1)
        tick = wp.zeros(3, dtype=wp.int32, device=DEVICE)
        clock = wp.zeros(1, dtype=wp.float64, device=DEVICE)  # s, MuJoCo's time after it
        ticks, clocks, flagged = tick.numpy(), clock.numpy(), link.flagged.numpy()
        first = packed(wp.launch(kernel.act_kernel, dim=lane.n, device=DEVICE, record_cmd=True,
                                 inputs=[mode, tick, lane.first, True, c, d, s, link]))  # fmt: skip
        inputs = [mode, clock, tick, lane.first, c, d, s, link]
        between = packed(wp.launch(kernel.observe_act_kernel, dim=lane.n, device=DEVICE,
                                   record_cmd=True, inputs=inputs))  # fmt: skip
        rows = slice(lane.first, lane.first + lane.n)

        def observe_flagged(now: float) -> bool:
            clocks[0] = now
            between()
            return bool(flagged[0])

        def step(t: int) -> None:
            if t == 0:
                st.draw_into(d, sc, streams[rows], learning, lane.first)
                ticks[0], ticks[1], ticks[2] = 0, 0, 1
                first()
                if trace is not None:
                    trace[0, rows] = weights[rows]
            after = t + 1
            if after < steps and after % BLOCK == 0:  # step t has used its block
                st.draw_into(d, sc, streams[rows], learning, lane.first)
            ticks[0], ticks[1], ticks[2] = after, after % BLOCK, after < steps
            lane.step_written(observe_flagged)
            if trace is not None and after < steps:
                trace[after, rows] = weights[rows]

        return step

    wheels, targets = s.wheels.numpy(), s.target_pos.numpy()
    threads = sim.nthread
    k = 1 if threads == 1 else threads * mujoco_lanes.LANES_PER_THREAD
    with sim.lanes(k, wheels, targets) as lanes:
        stepped = [recorded(lane) for lane in lanes]
        step_lanes(len(lanes), threads, steps, lambda i, t: stepped[i](t))
