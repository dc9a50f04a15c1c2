"""PPO of Stable-Baselines3 or TorchRL on the museum, beside the paper's learner.

Both libraries train one policy shared by the robots (parameter sharing) on the attraction
weight of `MuseumParallelEnv` (1 target + 2 robots, homogeneous, `action_mode="weight"`,
Discrete(3) over 0.5, 1.0, 1.5) from the env's reward, the paper's per-robot terms:
Stable-Baselines3 through SuperSuit's vector env (each robot one entry of the vector),
TorchRL through its `PettingZooWrapper` (the robots one group). Unlike the paper's learner,
which starts afresh in every episode, a PPO policy carries over from episode to episode. It
then plays greedily on evaluation seeds the training never saw, and the summary puts the
waste time of each evaluation episode beside the paper's learner and APF on the same seeds
(`museum_mj.episode.run_episode`).

    pip install '.[rl]'
    python experiments/train_env_rl.py sb3 --env-steps 100000      # PPO through SuperSuit
    python experiments/train_env_rl.py torchrl --env-steps 100000  # PPO through PettingZooWrapper
    python -m museum_mj.run --mode learning --seed 10000           # the paper's learner

Writes OUT/summary.json (default experiments/results/env_rl/<library>/) atomically.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from museum_mj.atomic import write_atomic
from museum_mj.env import MuseumParallelEnv
from museum_mj.episode import run_episode

EVAL_SEED = 10_000  # evaluation seeds EVAL_SEED, EVAL_SEED + 1, ...: never drawn in training
Chooser = Callable[[np.ndarray], np.ndarray]  # (R, obs) float32 -> (R,) weight indices


def parse(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("library", choices=("sb3", "torchrl"))
    p.add_argument("--env-steps", type=int, default=100_000, help="control steps of training")
    p.add_argument(
        "--steps", type=int, default=20000, help="control steps (32 ms) per episode (the paper's)"
    )
    p.add_argument("--batch", type=int, default=1024, help="control steps per PPO update")
    p.add_argument("--eval-episodes", type=int, default=5)
    p.add_argument("--backend", choices=("kinematic", "mujoco"), default="kinematic")
    p.add_argument("--seed", type=int, default=0, help="seed of training (episodes, weights)")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    for name in ("env_steps", "steps", "batch", "eval_episodes"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')}: must be a positive integer")
    return args


def make_env(args: argparse.Namespace) -> MuseumParallelEnv:
    return MuseumParallelEnv(backend=args.backend, action_mode="weight", max_cycles=args.steps)


def train_sb3(args: argparse.Namespace) -> Chooser:
    import supersuit as ss
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed

    torch.set_num_threads(1)  # see train_torchrl

    env = make_env(args)
    # SuperSuit's SB3 wrapper resets without a seed (PPO(seed=) fails on it): seeded here, the
    # env draws every later episode seed from this one, and its copy in the vector does too
    env.reset(seed=args.seed)
    set_random_seed(args.seed)
    n_agents = len(env.possible_agents)
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    vec = ss.concat_vec_envs_v1(vec, 1, num_cpus=0, base_class="stable_baselines3")
    model = PPO(
        "MlpPolicy", vec, n_steps=args.batch, batch_size=min(args.batch * n_agents, 256),
        device="cpu", verbose=0,
    )  # fmt: skip
    # SB3 counts the steps of each vector entry, one per robot
    model.learn(total_timesteps=args.env_steps * n_agents)
    return lambda obs: model.predict(obs, deterministic=True)[0]


def train_torchrl(args: argparse.Namespace) -> Chooser:
    import torch
    from tensordict.nn import TensorDictModule
    from torch.distributions import Categorical
    from torchrl.collectors import Collector
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.modules import MultiAgentMLP, ProbabilisticActor
    from torchrl.objectives import ClipPPOLoss, ValueEstimators

    # networks this small run fastest on one thread; two threads on a busy 2-core machine
    # spin against each other (a 300-step run took 26 s instead of 3)
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    env = PettingZooWrapper(make_env(args), categorical_actions=True, seed=args.seed)
    group, (agents,) = "robot", env.group_map.values()
    n_obs = env.observation_spec[group, "observation"].shape[-1]
    n_actions = env.full_action_spec[group, "action"].space.n

    def mlp(outputs: int) -> MultiAgentMLP:
        return MultiAgentMLP(
            n_obs, outputs, len(agents), centralised=False, share_params=True,
            depth=2, num_cells=64, activation_class=torch.nn.Tanh,
        )  # fmt: skip

    logits = mlp(n_actions)
    actor = ProbabilisticActor(
        TensorDictModule(logits, [(group, "observation")], [(group, "logits")]),
        in_keys={"logits": (group, "logits")}, out_keys=[(group, "action")],
        spec=env.full_action_spec[group, "action"], distribution_class=Categorical,
        return_log_prob=True, log_prob_key=(group, "action_log_prob"),
    )  # fmt: skip
    critic = TensorDictModule(mlp(1), [(group, "observation")], [(group, "state_value")])
    loss = ClipPPOLoss(actor, critic, entropy_coeff=0.01, normalize_advantage=False)
    loss.set_keys(
        reward=(group, "reward"), action=(group, "action"), value=(group, "state_value"),
        sample_log_prob=(group, "action_log_prob"), done=(group, "done"),
        terminated=(group, "terminated"),
    )  # fmt: skip
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    optimiser = torch.optim.Adam(loss.parameters(), lr=3e-4)
    batch = min(args.batch, args.env_steps)
    collector = Collector(
        env, actor, frames_per_batch=batch, total_frames=args.env_steps,
        auto_register_policy_transforms=False,  # an MLP: no recurrent state to track
    )  # fmt: skip
    for data in collector:
        with torch.no_grad():
            loss.value_estimator(data, params=loss.critic_network_params)
        for _ in range(4):  # epochs over the batch, in minibatches of 256 steps
            for part in data.reshape(-1)[torch.randperm(data.numel())].split(256):
                terms = loss(part)
                total = terms["loss_objective"] + terms["loss_critic"] + terms["loss_entropy"]
                optimiser.zero_grad()
                total.backward()
                torch.nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
                optimiser.step()
        collector.update_policy_weights_()
    collector.shutdown()

    def choose(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return logits(torch.as_tensor(obs)).argmax(-1).numpy()

    return choose


def evaluate(args: argparse.Namespace, choose: Chooser) -> list[dict]:
    """Each evaluation seed's waste time, s: the trained policy, the paper's learner, APF."""
    env = make_env(args)
    rows = []
    for k in range(args.eval_episodes):
        seed = EVAL_SEED + k
        observations, _ = env.reset(seed=seed)
        while env.agents:
            chosen = choose(np.stack([observations[a] for a in env.agents]))
            actions = {a: int(c) for a, c in zip(env.agents, chosen, strict=True)}
            observations, _, _, _, infos = env.step(actions)
        row = {"seed": seed, args.library: infos["robot_0"]["waste_time_s"]}
        for mode in ("learning", "apf"):
            row[mode] = run_episode(env.scenario, mode, args.backend, seed, args.steps).waste_time_s
        rows.append(row)
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    args = parse(argv)
    out = args.out or Path(__file__).parent / "results" / "env_rl" / args.library
    start = time.perf_counter()
    choose = (train_sb3 if args.library == "sb3" else train_torchrl)(args)
    trained = time.perf_counter() - start
    rows = evaluate(args, choose)
    means = {m: float(np.mean([r[m] for r in rows])) for m in (args.library, "learning", "apf")}
    for r in rows:
        print("seed {seed}: waste {0:7.2f} s ({1}), {learning:7.2f} s (learning), "
              "{apf:7.2f} s (apf)".format(r[args.library], args.library, **r))  # fmt: skip
    print(f"trained on {args.env_steps} control steps in {trained:.1f} s; mean waste {means}")
    settings = {k: v for k, v in vars(args).items() if k != "out"}
    summary = {"args": settings, "train_seconds": round(trained, 1), "mean_waste_time_s": means}
    write_atomic(out / "summary.json", json.dumps({**summary, "episodes": rows}, indent=1) + "\n")
    print(f"wrote {out / 'summary.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
