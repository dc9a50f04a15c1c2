"""MuJoCo in lanes: each host thread runs one lane's whole loop (`sim.backends.mujoco_lanes`).

A lane is a contiguous share of the batch's episodes on a one-thread MuJoCo batch of its
own. Its thread launches the act kernel on the lane's episodes, steps their physics, then
launches the observe kernel, step after step, never waiting for the other lanes: while one
lane's controllers run, the other lane's physics does, so no core idles between MuJoCo's
calls (with one batch on a pool, the controllers run on one core while the pool's threads
wait for the next call). Each lane draws its episodes' numbers into their rows of the one
`Draws` at the start of every block, from their own streams, so an episode's numbers, and
with them every result, are those of one batch.

A lane whose episode fails MuJoCo's checks stops; the others run on to that step, no
further, and the failure raised is the one a single batch would have raised
(`mujoco_lanes.first_failure`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from museum_mj.engine import state as st
from museum_mj.engine import step as kernel
from museum_mj.engine._warp import wp
from museum_mj.engine.arrays import DEVICE
from museum_mj.engine.world_arrays import BLOCK
from museum_mj.sim.backends import mujoco_lanes
from museum_mj.sim.backends.mujoco import MujocoBackend
from museum_mj.sim.backends.mujoco_lanes import Lane
from museum_mj.sim.scenario import Scenario


def run_lanes(
    sc: Scenario, mode: int, steps: int, c: st.Constants, d: st.Draws, s: st.Episodes,
    streams: list, learning: bool, sim: MujocoBackend, trace: np.ndarray | None,
) -> None:  # fmt: skip
    """`steps` control steps of every episode on `mujoco_lanes.LANES_PER_THREAD` lanes per thread of
    `sim`'s pool (`sim.nthread` threads), scheduled by `mujoco_lanes.step_lanes`; `trace`
    (steps, E, R), if given, gets the weights in force at every step.

    Raises:
        SimulationDiverged: an episode failed a check (`LaneFailure`, naming it as the
            whole batch would).
    """
    weights = s.weights.numpy()

    def recorded(lane: Lane) -> Callable[[int], None]:
        """Step t of one lane, its launches recorded here, on the calling thread (Warp
        loads a module on its first launch, which two threads must not do at once)."""
        link = st.link(lane.bound_arrays())
        tick = wp.zeros(2, dtype=wp.int32, device=DEVICE)  # step t, its index in the block
        clock = wp.zeros(1, dtype=wp.float64, device=DEVICE)  # s, MuJoCo's time after it
        ticks, clocks, flags = tick.numpy(), clock.numpy(), link.flags.numpy()
        act = wp.launch(kernel.act_kernel, dim=lane.n, device=DEVICE, record_cmd=True,
                        inputs=[mode, tick, lane.first, True, c, d, s, link])  # fmt: skip
        observe = wp.launch(kernel.observe_kernel, dim=lane.n, device=DEVICE, record_cmd=True,
                            inputs=[True, clock, lane.first, c, s, link])  # fmt: skip
        rows = slice(lane.first, lane.first + lane.n)

        def observe_flags(now: float) -> np.ndarray:
            clocks[0] = now
            observe.launch()
            return flags

        def step(t: int) -> None:
            if t % BLOCK == 0:
                st.draw_into(d, sc, streams[rows], learning, lane.first)
            ticks[:] = t, t % BLOCK
            act.launch()
            if trace is not None:
                trace[t, rows] = weights[rows]
            lane.step_written(observe_flags)

        return step

    wheels, targets = s.wheels.numpy(), s.target_pos.numpy()
    with sim.lanes(sim.nthread * mujoco_lanes.LANES_PER_THREAD, wheels, targets) as lanes:
        stepped = [recorded(lane) for lane in lanes]
        mujoco_lanes.step_lanes(lanes, sim.nthread, steps, lambda i, t: stepped[i](t))
