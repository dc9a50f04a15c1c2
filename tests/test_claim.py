"""The paper's central claim in 1 target + 2 robots: all-adjust and learning waste less time
than pure APF. Full-length episodes over several seeds, on both backends, under the default
reading of the paper's open choices (`museum_mj.sim.params`: all-adjust per encounter, per
target, reset on loss; drive saturation 1.5; 'nearby' = the sensing range). It measures the
ordering only: under that reading all-adjust wastes only about 10 % less than APF on these
seeds, where the old reading (per-step decrease) wasted over 90 % less. The sweep in
experiments/results/paper measures it over 100 seeds."""

import numpy as np
import pytest

from museum_mj import Scenario
from museum_mj.episode import run_episodes

SEEDS = list(range(6))


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_all_adjust_and_learning_waste_less_than_apf(backend):
    sc = Scenario.preset("1t2r")
    waste = {
        mode: np.mean([r.waste_time_s for r in run_episodes(sc, mode, backend, SEEDS)])
        for mode in ("apf", "all-adjust", "learning")
    }
    assert waste["all-adjust"] < waste["apf"], waste
    assert waste["learning"] < waste["apf"], waste
