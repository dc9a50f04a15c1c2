"""What decides the paper's central claim in 1 target + 2 robots (full-length episodes, both
backends): whether a robot whose attraction weight is lowered ever lets go of a shared target.

Under the default reading the target attraction is +1 up to the edge of the sensor (as in
A-CMOMMT): a pull of 0.95 after one all-adjust decrease still beats the robot repulsion
everywhere beyond 0.2 m, so no robot leaves a shared target and all-adjust wastes exactly as
much time as pure APF, seed for seed. When the attraction fades towards the edge (from 0.35 m,
museum_mj 0.1's profile), a lowered weight lets the robot be pushed off: all-adjust and
learning both waste less than APF. The sweeps in experiments/results measure both over 100
seeds.
"""

import numpy as np
import pytest

from museum_mj import Scenario
from museum_mj.episode import run_episodes
from museum_mj.sim.params import APFParams

SEEDS = list(range(6))


def waste(sc: Scenario, mode: str, backend: str) -> np.ndarray:
    return np.array([r.waste_steps for r in run_episodes(sc, mode, backend, SEEDS)])


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_flat_attraction_no_robot_lets_go_all_adjust_equals_apf(backend):
    sc = Scenario.preset("1t2r")
    assert sc.apf.target_fade == sc.sensing_range
    apf = waste(sc, "apf", backend)
    assert apf.mean() > 0.5 * sc.steps  # both robots on the target most of the episode
    np.testing.assert_array_equal(waste(sc, "all-adjust", backend), apf)


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_fading_attraction_lowered_weights_let_go(backend):
    sc = Scenario.preset("1t2r", apf=APFParams(target_fade=0.35))
    apf = waste(sc, "apf", backend).mean()
    assert waste(sc, "all-adjust", backend).mean() < apf
    assert waste(sc, "learning", backend).mean() < apf
