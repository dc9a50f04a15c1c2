"""The engine's pre-drawn numbers straight into a Warp array (issue 14): `draw_block(out=...)`
fills the CPU array's NumPy view with exactly the numbers of the reference's `BlockNoise`
refills, block after block, and refuses an array it cannot fill in place."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("warp", reason="warp-lang is not installed: the compiled engine needs it")

from museum_mj.engine import world_arrays as engine  # noqa: E402
from museum_mj.engine._warp import wp  # noqa: E402
from museum_mj.engine.arrays import DEVICE  # noqa: E402
from museum_mj.sim.seeding import BlockNoise, episode_streams  # noqa: E402


@pytest.mark.parametrize("normal", [False, True], ids=["uniform", "normal"])
def test_draws_into_a_warp_array_are_the_block_noise_of_the_reference(normal):
    shape, block = (3, 2), 16
    noise = BlockNoise([episode_streams(s).wander for s in range(4)], shape, block, normal)
    generators = [episode_streams(s).wander for s in range(4)]
    room = wp.zeros((4, block, *shape), dtype=wp.float64, device=DEVICE)
    for _ in range(2):  # the second block continues each stream where the first ended
        want = np.stack([noise.next().copy() for _ in range(block)], axis=1)
        got = engine.draw_block(generators, shape, block, normal, out=room.numpy())
        assert np.shares_memory(got, room.numpy())
        np.testing.assert_array_equal(room.numpy(), want)


@pytest.mark.parametrize("out", [np.empty((2, 4, 3)), np.empty((2, 4, 2), np.float32),
                                 np.empty((2, 2, 4)).transpose(0, 2, 1)])  # fmt: skip
def test_draws_refuse_an_array_of_the_wrong_shape_type_or_layout(out):
    generators = [episode_streams(s).wander for s in range(2)]
    with pytest.raises(ValueError, match="out: need a C-contiguous float64 array"):
        engine.draw_block(generators, (2,), 4, out=out)
