"""All randomness flows from one integer seed per episode.

`episode_streams(seed)` spawns independent child generators (numpy `SeedSequence.spawn`) for
the start poses, the target motion, the wander behaviour and the learner's exploration, so
that changing one consumer never shifts another's numbers. `BlockNoise` hands out per-step
random numbers for a batch of episodes while drawing them in blocks per episode: episode e sees
the same numbers whether it runs alone or in a batch of any size.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

DRAW_BLOCK = 512  # steps of each episode's numbers drawn at once (`BlockNoise`)

STREAMS = ("start", "targets", "wander", "learner")


@dataclass(frozen=True)
class EpisodeStreams:
    """One episode's independent generators."""

    start: np.random.Generator
    targets: np.random.Generator
    wander: np.random.Generator
    learner: np.random.Generator


def episode_streams(seed: int) -> EpisodeStreams:
    """The independent generators of the episode with this seed."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed: must be a non-negative integer, got {seed!r}")
    children = np.random.SeedSequence(int(seed)).spawn(len(STREAMS))
    return EpisodeStreams(*(np.random.default_rng(c) for c in children))


class BlockNoise:
    """Random numbers of shape `shape` per step, for each episode of a batch: uniform in
    [0, 1), or standard normal with `normal=True`.

    Each episode's generator fills a block of `block` steps at a time; `next()` returns the
    (n_episodes, *shape) numbers of the current step.
    """

    def __init__(
        self,
        generators: Sequence[np.random.Generator],
        shape: tuple[int, ...],
        block: int = DRAW_BLOCK,
        normal: bool = False,
    ):
        self._normal = normal
        self._generators = list(generators)
        self._shape = shape
        self._block = block
        self._index = block
        self._buffer = np.empty((block, len(self._generators), *shape))

    def next(self) -> np.ndarray:
        if self._index == self._block:
            for e, g in enumerate(self._generators):
                size = (self._block, *self._shape)
                self._buffer[:, e] = g.standard_normal(size) if self._normal else g.random(size)
            self._index = 0
        out = self._buffer[self._index]
        self._index += 1
        return out
