"""The compiled engine (issue 14): the controllers of the built-in path in NVIDIA Warp.

`museum_mj.episode.run_episodes(..., engine="compiled")`, the default for the paper's three
modes, runs here: sensing, the APF vector, wander, the drive law, the three weight policies,
the reward terms, the metric sums, the targets' walk and the kinematic twin, one Warp thread
per episode, in float64 on Warp's CPU device, bit for bit equal to the NumPy reference
(`engine="reference"`, which stays as the path of plug-in policies). On MuJoCo only
`mj_step` (through `mujoco.batch`) runs outside it. The building blocks are `@wp.func`s for
one robot or one episode:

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
- `state`: the batch's state, its constants and one block of pre-drawn numbers as three Warp
  structs; `step`: a control step as `act`, physics and `observe`, in three kernels (the
  twin's whole step per block of steps, or act and observe around MuJoCo on the host);
  `episodes`: the driver behind `run_episodes`, which draws on the host from the episodes'
  streams and returns `museum_mj.episode.EpisodeResult`s equal to the reference's.

Importing any of them initialises Warp once, printing nothing (`_warp`).

Why Warp (experiments/compiler_choice.py, sensing + APF of 3t3r on an idle 2-core CPU,
episode-steps/s): NumPy 0.21 M, Numba 2.68 M serial and 3.56 M parallel, Warp 3.83 M with the
state resident in Warp arrays and a recorded launch, at batch 100 (at batch 1000: 0.25, 1.27,
2.22, 2.73 M); a cached start takes 0.003 s against Numba's 0.38 s; and the same kernel source
runs on the GPU, sharing device arrays with MuJoCo Warp (issue 17).
"""
