"""Raw physics in MuJoCo's lanes, for the bench (`museum_mj.lab.bench_mujoco`): a block of
recorded commands per launch, physics only, in the very loop of the compiled pipeline's lane
kernel (`engine.step.lane_block_kernel`) less its controllers. So pipeline / this replay is
what the controllers cost on top of MuJoCo stepped the same way.
"""

from __future__ import annotations

from museum_mj.engine._warp import wp
from museum_mj.engine.state import Link
from museum_mj.engine.step import Physics, mjb_step

wp.set_module_options({"fuse_fp": False, "enable_backward": False})  # as every engine module


@wp.kernel
def replay_block_kernel(
    tick: wp.array(dtype=wp.int32), wheels: wp.array4d(dtype=wp.float64),
    targets: wp.array4d(dtype=wp.float64), link: Link, physics: Physics,
    stopped: wp.array(dtype=wp.int32),
):  # fmt: skip
    """Control steps t0 = tick[0] .. t0 + tick[1] - 1 of a MuJoCo lane (launched with dim 1,
    as `lane_block_kernel`) under recorded commands: per step, per episode e, the wheel
    speeds wheels[t, e] (R, 2) rad/s into ctrl and the targets targets[t, e] (M, 2) m into
    their mocap bodies on the floor, then the lane's physics; stopped[0] gets the step MuJoCo
    raised at."""
    first = link.first
    for k in range(tick[1]):
        t = tick[0] + k
        for i in range(link.ctrl.shape[0]):
            e = first + i
            for r in range(wheels.shape[2]):
                link.ctrl[i, link.wheel_ctrl[r, 0]] = wheels[t, e, r, 0]
                link.ctrl[i, link.wheel_ctrl[r, 1]] = wheels[t, e, r, 1]
            for m in range(targets.shape[2]):
                link.mocap[i, link.target_mocap[m], 0] = targets[t, e, m, 0]
                link.mocap[i, link.target_mocap[m], 1] = targets[t, e, m, 1]
                link.mocap[i, link.target_mocap[m], 2] = wp.float64(0.0)
        if mjb_step(physics.step, physics.batch, physics.substeps) != 0:
            stopped[0] = t
            return
