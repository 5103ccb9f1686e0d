"""A Stable-Baselines3 agent whose actions are dads skills: PPO on ``GoalReward(SkillEnv(...))``
over shipped skills learns to reach a goal, compared with random skills on the same env.

    pip install 'dads[sb3]'     # or: pip install stable-baselines3 torch
    python examples/sb3_skills.py --skills point-mass-dads --goal 6,6 --timesteps 20000
    python examples/sb3_skills.py --skills ant-xy --goal 10,10 --timesteps 20000 --out results/sb3_ant.json

It prints (and with --out writes, with the command and its settings) the final distance to the goal
and Delta (``dads.tasks.navigation_metrics``) of the trained agent's deterministic episodes
against those of uniformly random skills, over ``--episodes`` seeds each.
"""

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
from stable_baselines3 import PPO

import dads
from dads.tasks import navigation_metrics


def make_env(skills, goal, episode_length, hold):
    """The agent's env: the skills as actions, the goal task's observation and reward."""
    skill_env = dads.SkillEnv(skills.make_env(episode_length=episode_length), skills, hold=hold)
    return dads.GoalReward(skill_env, goal, skills.spec.local_dims)


def episode(env, act, seed):
    """One episode; returns Delta and the final distance of its x-y positions."""
    obs, _ = env.reset(seed=seed)
    positions, done = [], False
    while not done:
        obs, _, terminated, truncated, info = env.step(act(obs))
        positions.extend(info["positions"][: info["env_steps"]])
        done = terminated or truncated
    m = navigation_metrics(np.array(positions), env.goal)
    return m["delta"], m["final_distance"]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--skills", default="point-mass-dads", help="a shipped skill set or a run directory")
    p.add_argument("--goal", default="6,6")
    p.add_argument("--timesteps", type=int, default=20000, help="PPO's meta-steps (each holds a skill)")
    p.add_argument("--episode-length", type=int, default=100)
    p.add_argument("--hold", type=int, default=10)
    p.add_argument("--episodes", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="write the result as JSON here")
    a = p.parse_args(argv)
    goal = np.array([float(v) for v in a.goal.split(",")], np.float32)
    skills = dads.load(a.skills)
    env = make_env(skills, goal, a.episode_length, a.hold)
    start = time.time()
    agent = PPO("MlpPolicy", env, n_steps=256, batch_size=64, seed=a.seed, verbose=0).learn(a.timesteps)
    seconds = time.time() - start
    rng = np.random.default_rng(a.seed)
    runs = {
        "ppo": [episode(env, lambda o: agent.predict(o, deterministic=True)[0], 1000 + s)
                for s in range(a.episodes)],
        "random skills": [episode(env, lambda o: rng.uniform(-1, 1, env.action_space.shape), 1000 + s)
                          for s in range(a.episodes)],
    }  # fmt: skip
    result = {name: {"delta": float(np.mean([d for d, _ in r])),
                     "final_distance": float(np.mean([f for _, f in r]))}
              for name, r in runs.items()}  # fmt: skip
    for name, r in result.items():
        print(f"{name:14s} Delta {r['delta']:.3f}  final distance {r['final_distance']:.2f} m")
    if a.out:
        given = sys.argv[1:] if argv is None else argv
        record = {"command": "python examples/sb3_skills.py " + " ".join(given),
                  "skills": a.skills, "goal": goal.tolist(), "timesteps": a.timesteps, "episodes": a.episodes,
                  "train_seconds": round(seconds, 1), "cpu": platform.processor() or platform.machine(),
                  "date": time.strftime("%Y-%m-%d"), "values": result}  # fmt: skip
        record["columns"] = ["agent on SkillEnv", "Delta", "final distance (m)"]
        record["rows"] = [[name, f"{r['delta']:.3f}", f"{r['final_distance']:.2f}"]
                          for name, r in result.items()]  # fmt: skip
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps(record, indent=2) + "\n")
    return result


if __name__ == "__main__":
    main()
