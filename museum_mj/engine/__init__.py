"""The compiled engine (issue 14): the step of the built-in path in NVIDIA Warp.

Under construction: nothing here is used by `museum_mj.episode.run_episodes` yet, which still
runs the NumPy pipeline. So far the engine holds the building blocks for one robot of one
episode, as `@wp.func`s that a per-episode kernel (one thread per episode, looping over its
robots and over a block of control steps) will call, in float64 on Warp's CPU device:

- `geometry`: glibc's `hypot`, the rotation into the robot frame, the nearest point of a wall
  segment (walls are an array of segments (W, 4), so rooms and obstacles need only segments);
- `sensing`, `apf`, `drive`: the readings, the APF vector's three parts and the drive law with
  its wheel-speed saturation, arithmetic in the order of `museum_mj.sim.sensing`,
  `museum_mj.control.apf`, `museum_mj.control.drive` and `museum_mj.sim.diffdrive`;
- `kernels`: thin kernels launching them per (episode, robot), and `arrays`, the NumPy
  wrappers the equivalence tests call.
- `policies`, `learner`: the built-in weight policies for all robots of one episode (APF's
  fixed weight, all-adjust with every rule, scope and recovery, the concurrent learner with
  its reward terms, both credits and the (1, 1) trace, on pre-drawn uniforms), in the order
  of `museum_mj.control.all_adjust` and `museum_mj.control.learner`; `policy_kernels`
  (one thread per episode) and `policy_arrays` (stateful NumPy wrappers) for the tests.
- `world`, `twin`, `metrics`: the rest of a step for all robots and targets of one episode:
  the targets' walk and wander on pre-drawn numbers, the twin's saturation, arc, separation
  and clamp (inside the walls' bounding box), the metric sums with the exact minimum cover,
  in the order of `museum_mj.sim.targets`, `museum_mj.control.wander`,
  `museum_mj.sim.backends.kinematic` and `museum_mj.metrics`; `world_kernels` (one thread
  per episode over a block of steps) and `world_arrays` (NumPy wrappers and the pre-draws)
  for the tests.
- `step`, `twin_episodes`: the kinematic twin's whole control step as one kernel (one thread
  per episode, a block of steps, the three built-in modes), and `run_twin_episodes`, which
  draws on the host from the episodes' streams, launches it per 512-step block and returns
  `museum_mj.episode.EpisodeResult`s equal to `run_episodes`'s with the kinematic backend.

Importing any of them initialises Warp once, printing nothing (`_warp`).

Why Warp (experiments/compiler_choice.py, sensing + APF of 3t3r on an idle 2-core CPU,
episode-steps/s): NumPy 0.21 M, Numba 2.68 M serial and 3.56 M parallel, Warp 3.83 M with the
state resident in Warp arrays and a recorded launch, at batch 100 (at batch 1000: 0.25, 1.27,
2.22, 2.73 M); a cached start takes 0.003 s against Numba's 0.38 s; and the same kernel source
runs on the GPU, sharing device arrays with MuJoCo Warp (issue 17).
"""
