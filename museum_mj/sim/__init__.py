"""The simulator: scenario and parameters, MJCF world, targets, sensing, differential drive
and the two backends (`museum_mj.sim.backends`). Nothing here knows about controllers."""
