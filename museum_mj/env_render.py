"""How `museum_mj.env.MuseumParallelEnv` shows itself: frames ("rgb_array") and MuJoCo's live
viewer ("human").

"rgb_array" frames come from `museum_mj.viz.render.MuseumRenderer` on the overview camera.
"human" is the window of `python -m museum_mj.run --viewer` (`museum_mj.viz.live.LiveViewer`):
as in Gymnasium's environments it is drawn at every `reset()` and `step()` (and at `render()`,
which returns None), paced at `render_speed` times real time; the window opens at the first
reset, and closing it stops the episode as Ctrl-C does (`ViewerClosed`, a KeyboardInterrupt).
Where no window can open, the env refuses `render_mode="human"` when it is built, in one line
(`check_display`).
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import gymnasium
import numpy as np

from museum_mj.sim.scenario import Scenario


def check_human() -> None:
    """ViewerUnavailable (one line) unless the live viewer can open a window here."""
    from museum_mj.viz.live import ViewerUnavailable, check_display

    try:
        check_display()
    except ViewerUnavailable as err:
        raise ViewerUnavailable(f"render_mode='human': {err}") from None


class Rendering:
    """`render()`, `close()` and the human mode's drawing, for MuseumParallelEnv (which holds
    the scenario, its episode loop `_loop` (`museum_mj.loop.EpisodeLoop`: the backend, a batch
    of one, and the robots observing each target), `_renderer` and `_viewer`)."""

    render_mode: str | None
    scenario: Scenario
    backend: str
    action_mode: str
    _loop: Any  # museum_mj.loop.EpisodeLoop of a batch of one
    render_width = 640  # pixels
    render_height = 480
    render_speed = 1.0  # real-time factor of render_mode "human"
    _renderer: Any
    _viewer: Any

    def render(self) -> np.ndarray | None:
        """With render_mode "rgb_array": the (render_height, render_width, 3) uint8 frame of
        the current state from the overview camera (`museum_mj.viz.render.MuseumRenderer`);
        with "human": shows the current state in the live viewer and returns None."""
        if self.render_mode is None:
            gymnasium.logger.warn("render(): render_mode is None; nothing to render")
            return None
        self._require_reset("render()")
        if self.render_mode == "human":
            self._show()
            return None
        if self._renderer is None:
            from museum_mj.sim.world import compile_world
            from museum_mj.viz.render import MuseumRenderer

            model, index = compile_world(self.scenario)
            self._renderer = MuseumRenderer(
                model, index, self.scenario, self.render_width, self.render_height
            )
        line = f"t = {self._loop.sim.time:7.1f} s   env {self.action_mode}   {self.backend}"
        return self._renderer.frame(
            self._loop.sim.robot_poses()[0],
            self._loop.sim.target_positions()[0],
            self._weights(),
            self._loop.observers[0],
            [line],
        )

    def _weights(self) -> np.ndarray | None:
        return self._loop.weights[0] if self.action_mode == "weight" else None

    def _show(self) -> None:
        """render_mode "human": the current state in the live viewer (opened at first use)."""
        if self.render_mode != "human":
            return
        if self._viewer is None:
            from museum_mj.viz.live import LiveViewer

            self._viewer = LiveViewer(
                self.scenario,
                mode=f"env {self.action_mode}",
                backend=self.backend,
                speed=self.render_speed,
            )
        weights = self._weights()
        self._viewer(
            SimpleNamespace(
                time=self._loop.sim.time,
                robot_poses=self._loop.sim.robot_poses(),
                target_positions=self._loop.sim.target_positions(),
                weights=np.ones((1, self.scenario.n_robots)) if weights is None else weights[None],
                observers=self._loop.observers,
            )
        )

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
