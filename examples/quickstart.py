"""dads in five steps, from Python: learn skills, load shipped ones, plan with them step by step in
your own loop on your own environment instance, and hand them to another agent as its actions.

    python examples/quickstart.py            # ~2 minutes on 2 CPU cores
    QUICKSTART_STEPS=40000 python examples/quickstart.py   # the point-mass preset's full budget

Each step prints what it measured; the test suite runs this file as it is.
"""

import os
import tempfile

import gymnasium as gym
import numpy as np

import dads

# 1. Learn point-mass skills with DADS (no reward): the preset `dads train` uses, a small budget.
steps = int(os.environ.get("QUICKSTART_STEPS", "6000"))
run = dads.train("point-mass", total_env_steps=steps, run_dir=tempfile.mkdtemp(prefix="dads-quickstart-"),
                 progress=False)  # fmt: skip
print(f"1. trained {run.summary['env_steps']} env steps in {run.dir}: "
      f"final intrinsic reward {run.metrics[-1]['intrinsic_reward']:.2f}, "
      f"distinctness of the skills' ends {run.summary['eval_distinctness']:.2f} m")

# 2. Load the shipped Ant skills (2-D continuous skills, x-y prior) and look at one.
skills = dads.load("ant-xy")
print(f"2. {skills}; skill space {skills.skill_space}")

# 3. Your own gymnasium Ant: the skills need their observation layout, and say so if it is wrong.
try:
    skills.check_env(gym.make("Ant-v5"))
except dads.ConfigError as e:
    print(f"3. a default Ant-v5 is refused: {str(e)[:90]}...")
env = gym.make("Ant-v5", exclude_current_positions_from_observation=False,
               include_cfrc_ext_in_observation=False, terminate_when_unhealthy=False,
               max_episode_steps=200)  # fmt: skip
skills.check_env(env)

# 4. Plan in skill space towards a goal, one action per step, in your own loop.
planner = dads.SkillPlanner(skills, goal=(10.0, 10.0), seed=0)
obs, _ = env.reset(seed=0)
planner.reset(obs)
horizon = int(os.environ.get("QUICKSTART_ANT_STEPS", "100"))
start = obs[:2].copy()
for _ in range(horizon):
    obs, reward, terminated, truncated, info = env.step(planner.act(obs))
    if terminated or truncated:
        break
gain = np.linalg.norm(np.array([10.0, 10.0]) - start) - np.linalg.norm(np.array([10.0, 10.0]) - obs[:2])
print(f"4. after {planner.steps} steps the Ant is at ({obs[0]:.2f}, {obs[1]:.2f}): {gain:.2f} m closer to "
      f"the goal (10, 10); current skill {np.round(planner.skill, 2)}")

# 5. Skills as the action space of any agent: here a random one on the point-mass skills just learned.
skill_env = dads.SkillEnv(run.skills.make_env(episode_length=100), run.skills, hold=10)
obs, _ = skill_env.reset(seed=0)
total, env_steps, done = 0.0, 0, False
rng = np.random.default_rng(0)
while not done:
    obs, r, terminated, truncated, info = skill_env.step(rng.uniform(-1, 1, skill_env.action_space.shape))
    total, env_steps, done = total + r, env_steps + info["env_steps"], terminated or truncated
print(f"5. a random agent over skills: an episode of {env_steps} env steps ends at "
      f"({obs[0]:.2f}, {obs[1]:.2f}); the env's own reward {total:.1f}")
