"""Warp for the engine's modules: `museum_mj.warp_init.wp`, configured and initialised
quietly there."""

from museum_mj.warp_init import wp

__all__ = ["wp"]
