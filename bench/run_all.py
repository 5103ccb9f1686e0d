"""Run every CPU benchmark in sequence (each one writes bench/results/<name>.json).

    python bench/run_all.py        # or: make bench
SAC against Stable-Baselines3 needs SB3 importable: `make bench` installs it in .venv-bench.
"""

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).parent
for name in ("sac_throughput", "reward_throughput", "loop_throughput", "planner_latency",
             "memory", "scaling", "bf16_effect", "alt_sharing_learning"):  # fmt: skip
    print(f"== {name}", flush=True)
    subprocess.run([sys.executable, str(HERE / f"{name}.py")], check=True)
# a real client of the skills: Stable-Baselines3's PPO on SkillEnv over the shipped point-mass skills
print("== sb3_skills", flush=True)
subprocess.run([sys.executable, str(HERE.parent / "examples" / "sb3_skills.py"), "--skills",
                "point-mass-dads", "--goal", "6,6", "--timesteps", "20000", "--out",
                str(HERE / "results" / "sb3_skills.json")], check=True)  # fmt: skip
