"""The engine's pre-drawn numbers straight into a Warp array (issue 14): `draw_block(out=...)`
fills the CPU array's NumPy view with exactly the numbers of the reference's `BlockNoise`
refills, block after block, laid out episode by episode or step by step, and refuses an
array it cannot fill."""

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


@pytest.mark.parametrize("learning", [False, True])
def test_step_major_draws_hold_the_same_numbers_each_step_together(learning):
    """`engine.state.draws(step_major=True)`: the kernels' [e, k, ...] sees every number of
    the episode-major room, while in memory one step's numbers of all episodes are adjacent."""
    from museum_mj.engine import state as st
    from museum_mj.sim.scenario import Scenario

    sc, seeds = Scenario.preset("3t3r"), [4, 0, 7, 2, 9]
    rooms = {}
    for step_major in (False, True):
        d = st.draws(sc, len(seeds), learning, step_major)
        streams = [episode_streams(s) for s in seeds]
        for _ in range(2):  # two blocks: the streams go on
            st.draw_into(d, sc, streams[:2], learning)  # lanes: a share of the rows each
            st.draw_into(d, sc, streams[2:], learning, first=2)
        rooms[step_major] = d
    for key in ("target_noise", "wander_u", "learner_u"):
        by_episode, by_step = (getattr(rooms[m], key) for m in (False, True))
        np.testing.assert_array_equal(by_step.numpy(), by_episode.numpy(), err_msg=key)
        if by_step.shape[1] > 1:
            row = by_step.numpy()[0, 0].nbytes  # one episode's numbers of one step
            assert by_step.strides[:2] == (row, len(seeds) * row), key


@pytest.mark.parametrize("out", [np.empty((2, 4, 3)), np.empty((2, 4, 2), np.float32),
                                 np.empty((2, 4, 2))[:1]])  # fmt: skip
def test_draws_refuse_an_array_of_the_wrong_shape_or_type(out):
    generators = [episode_streams(s).wander for s in range(2)]
    with pytest.raises(ValueError, match="out: need a writable float64 array"):
        engine.draw_block(generators, (2,), 4, out=out)


def test_draws_refuse_a_read_only_array():
    generators = [episode_streams(s).wander for s in range(2)]
    out = np.empty((2, 4, 2))
    out.flags.writeable = False
    with pytest.raises(ValueError, match="out: need a writable float64 array"):
        engine.draw_block(generators, (2,), 4, out=out)
