"""Independent tabular Q-learning of the attraction weight through `MuseumParallelEnv`.

A CleanRL-style single file, to read top to bottom. Each robot of 1 target + 2 robots
(homogeneous, kinematic backend) learns alone, as in the paper, over the paper's state
(robots sensed, targets sensed), read off its own observation's masks, and the paper's three
weights as actions; its reward is the env's, the paper's per-robot terms. Unlike the
paper's learner, which starts afresh every episode, these Q-tables carry over from episode
to episode (seeds `seed`, `seed + 1`, ...). The figure puts the waste time of each episode
beside that of the paper's learner (`run_episode(sc, "learning", ...)`) on the same seeds,
the Q-learners' return per robot, and the weight each would now choose in state (1, 1).
In episodes this short their waste often coincides (APF and the paper's learner: the same in
22 of 40 seeds of 5000 steps): a weight changes a robot's motion only while it senses a
target, and the waste of a short episode varies far more with the seed than with the mode.

    python experiments/train_env_q.py                 # 8 episodes of 4000 steps, < 1 min
    python experiments/train_env_q.py --episodes 20 --steps 20000

Writes experiments/results/env_q/learning_curve.png and curve.json (atomically).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from museum_mj.atomic import atomic_path, write_atomic
from museum_mj.env import MuseumParallelEnv, slots
from museum_mj.episode import run_episode

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--episodes", type=int, default=8)
parser.add_argument("--steps", type=int, default=4000, help="control steps (32 ms) per episode")
parser.add_argument("--seed", type=int, default=0, help="seed of the first episode")
parser.add_argument("--alpha", type=float, default=0.1, help="learning rate")
parser.add_argument("--gamma", type=float, default=0.99, help="discount per control step")
parser.add_argument("--epsilon", type=float, default=0.1, help="exploration rate")
parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "env_q")
args = parser.parse_args()

# The environment: one agent per robot, Discrete(3) over the weights 0.5, 1.0, 1.5.
env = MuseumParallelEnv(backend="kinematic", action_mode="weight", max_steps=args.steps)
sc = env.scenario
layout = slots(sc.n_targets, sc.n_robots)
max_count = sc.learning.max_count
n_actions = env.action_space(env.possible_agents[0]).n
rng = np.random.default_rng(args.seed)  # the agents' own exploration


def paper_state(observation: np.ndarray) -> tuple[int, int]:
    """(robots sensed, targets sensed) from the masks of one observation, clipped."""
    seen = observation.reshape(-1, 3)[:, 2]
    robots = int(seen[layout["robots"].start : layout["robots"].stop].sum())
    targets = int(seen[layout["targets"].start : layout["targets"].stop].sum())
    return min(robots, max_count), min(targets, max_count)


# One independent table per robot: Q[agent][robots sensed, targets sensed, action].
q = {a: np.zeros((max_count + 1, max_count + 1, n_actions)) for a in env.possible_agents}
weights = np.asarray(sc.learning.actions)
curve: dict[str, list] = {"seed": [], "waste_time_s": [], "return": [], "greedy_weight_11": []}
start = time.perf_counter()
for episode in range(args.episodes):
    seed = args.seed + episode
    observations, _ = env.reset(seed=seed)
    states = {a: paper_state(o) for a, o in observations.items()}
    returns = dict.fromkeys(env.possible_agents, 0.0)
    while env.agents:
        actions = {
            a: int(rng.integers(n_actions))
            if rng.random() < args.epsilon
            else int(q[a][s].argmax())
            for a, s in states.items()
        }
        observations, rewards, terminations, truncations, infos = env.step(actions)
        for a, s in states.items():
            s_next = paper_state(observations[a])
            bootstrap = 0.0 if terminations[a] else args.gamma * q[a][s_next].max()
            q[a][s][actions[a]] += args.alpha * (rewards[a] + bootstrap - q[a][s][actions[a]])
            states[a] = s_next
            returns[a] += rewards[a]
    waste = infos[env.possible_agents[0]]["waste_time_s"]
    curve["seed"].append(seed)
    curve["waste_time_s"].append(waste)
    curve["return"].append(float(np.mean(list(returns.values()))))
    # what each robot would now choose in state (1, 1), one robot and one target sensed
    # (None while its three values are still equal)
    curve["greedy_weight_11"].append(
        [float(weights[q[a][1, 1].argmax()]) if np.ptp(q[a][1, 1]) > 0 else None for a in q]
    )
    print(f"episode {episode} seed {seed}: waste {waste:6.1f} s, return {curve['return'][-1]:+.2f}")

# The paper's learner on the same seeds: a fresh table every episode, its own exploration.
paper = [
    run_episode(sc, "learning", "kinematic", s, args.steps).waste_time_s for s in curve["seed"]
]
seconds = time.perf_counter() - start
print(f"{args.episodes} episodes of {args.steps} steps, and the paper's learner's: {seconds:.0f} s")

plt.switch_backend("Agg")  # files only, no display
fig, (top, middle, bottom) = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
episodes = np.arange(args.episodes)
top.plot(episodes, curve["waste_time_s"], "o-", label="independent Q-learning (env, tables kept)")
top.plot(episodes, paper, "s--", label="paper's learner (fresh each episode)")
top.set_ylim(0, 1.5 * max(*curve["waste_time_s"], *paper, 1.0))  # room for the legend
top.set_ylabel("waste time, s")
top.set_title(f"1 target + 2 robots, homogeneous, kinematic, {args.steps} steps per episode")
top.legend(loc="upper right")
middle.plot(episodes, curve["return"], "o-")
middle.set_ylabel("Q-learners' return per robot")
for r, agent in enumerate(q):
    greedy = [np.nan if w[r] is None else w[r] for w in curve["greedy_weight_11"]]
    bottom.plot(episodes, greedy, "o-", label=agent)
bottom.set_yticks(weights)
bottom.set_ylabel("greedy weight in (1, 1)")
bottom.legend()
bottom.set_xlabel(f"episode (seed {args.seed} + episode)")
with atomic_path(args.out / "learning_curve.png") as tmp:
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
curve["paper_learner_waste_time_s"] = paper
settings = {k: v for k, v in vars(args).items() if k != "out"}
record = {"args": settings, "seconds": round(seconds, 1), **curve}
write_atomic(args.out / "curve.json", json.dumps(record, indent=1) + "\n")
print(f"wrote {args.out / 'learning_curve.png'}")
