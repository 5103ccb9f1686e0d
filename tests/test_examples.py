"""The examples run as a user runs them: ``examples/quickstart.py`` (the docs' Python page) and,
where Stable-Baselines3 is installed (``make bench``'s venv, the ``sb3`` extra),
``examples/sb3_skills.py``."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).parents[1] / "examples"


def test_quickstart_runs_and_prints_each_step():
    env = {**os.environ, "QUICKSTART_STEPS": "3000", "QUICKSTART_ANT_STEPS": "30"}
    r = subprocess.run([sys.executable, str(EXAMPLES / "quickstart.py")], capture_output=True, text=True,
                       timeout=600, env=env)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    lines = [ln for ln in r.stdout.splitlines() if ln[:2] in ("1.", "2.", "3.", "4.", "5.")]
    assert [ln[:2] for ln in lines] == ["1.", "2.", "3.", "4.", "5."], r.stdout
    assert "trained 3000 env steps" in lines[0] or "trained 30" in lines[0]
    assert "a default Ant-v5 is refused: these skills expect a 29-d observation" in lines[2]
    assert "after 30 steps the Ant is at" in lines[3]
    assert "an episode of 100 env steps" in lines[4]


def test_a_stable_baselines3_agent_trains_on_skills(tmp_path):
    pytest.importorskip("stable_baselines3", reason="the sb3 extra (make bench installs it)")
    sys.path.insert(0, str(EXAMPLES))
    try:
        import sb3_skills
    finally:
        sys.path.remove(str(EXAMPLES))
    out = tmp_path / "sb3.json"
    result = sb3_skills.main(["--timesteps", "512", "--episodes", "2", "--out", str(out)])
    assert set(result) == {"ppo", "random skills"} and out.is_file()
    assert all(0 <= r["delta"] < 5 for r in result.values())
