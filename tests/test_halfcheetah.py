"""HalfCheetah skills (paper: running forward and backward with different gaits): the preset
trains from the CLI (tests/test_cli_presets.py), and ``dads analyze`` measures what a skill does on
a one-dimensional x (of the shipped skills, pretrained/halfcheetah): the mean x-velocity of each
skill of a z grid, in m/s from the env's own time step."""

import csv
import json
import shutil
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest
from cli_helpers import dads, refused


def test_analyze_reports_each_skills_x_velocity_in_metres_per_second(tmp_path):
    run = tmp_path / "cheetah"  # a copy of the shipped skills (analyze writes into the run)
    shutil.copytree(Path(__file__).parents[1] / "pretrained" / "halfcheetah", run)
    r = dads("analyze", "--run", run, "--steps", "12", "--video-skills", "0.9,0;-0.9,0")
    assert r.returncode == 0, r.stderr[-2000:]
    result = json.loads(r.stdout)
    out = run / "analysis"
    assert (out / "x_velocity.png").stat().st_size > 1000
    with open(out / "x_velocity.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 15 * 15 == result["x_velocity_skills"]  # the 2-D skills' heatmap grid
    assert result["x_velocity_unit"] == "m/s"
    v = np.array([float(row["x_velocity"]) for row in rows])
    for row, vi in zip(rows, v, strict=True):  # displacement over simulated time, dt = 0.05 s (5 x 10 ms)
        assert float(row["dt"]) == pytest.approx(0.05)
        assert int(row["steps"]) == 12  # HalfCheetah never ends an episode early
        assert vi == pytest.approx((float(row["x_end"]) - float(row["x_start"])) / (12 * 0.05), abs=1e-4)
    assert (result["x_velocity_min"], result["x_velocity_max"]) == pytest.approx((v.min(), v.max()))
    assert result["running_forward"] == pytest.approx(np.mean(v >= 1.0))
    assert result["running_backward"] == pytest.approx(np.mean(v <= -1.0))
    assert not (out / "skill_ends_polar.png").exists()  # one x dim: no headings to plot
    # upright: the torso within 90 degrees of level at each of the 12 steps (pitch = obs[2])
    up = np.array([float(row["upright"]) for row in rows])
    assert set(np.round(up * 12, 6)) <= set(range(13))  # a count of steps out of 12
    stays = up >= 0.9
    assert result["upright_skills"] == pytest.approx(np.mean(stays))
    assert result["running_backward_upright"] == pytest.approx(np.mean((v <= -1.0) & stays))
    assert result["running_forward_upright"] == pytest.approx(np.mean((v >= 1.0) & stays))
    assert (out / "upright.png").stat().st_size > 1000
    # the video: one 12-step episode per skill, one after another
    assert result["video"] == str(out / "skills.mp4")
    frames = list(imageio.get_reader(out / "skills.mp4", format="FFMPEG").iter_data())
    assert len(frames) == 2 * 12 and frames[0].shape[2] == 3 and frames[0].std() > 1  # rendered, not blank


@pytest.mark.parametrize("skills,needle", [
    ("0.9", "skills of 2 numbers in [-1, 1]"),
    ("0.9,0;2,0", "skills of 2 numbers in [-1, 1]"),
    ("a,b", "skills of 2 numbers in [-1, 1]"),
    ("0.9,0,0", "skills of 2 numbers in [-1, 1]"),
])  # fmt: skip
def test_video_skills_are_refused_in_one_line_before_the_run_loads(skills, needle, capsys, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"env": "halfcheetah", "skill_dim": 2}))  # no checkpoint
    assert refused(capsys, needle, "analyze", "--run", run, "--video-skills", skills)


def test_video_skills_need_one_run(capsys, tmp_path):
    assert refused(capsys, "--video-skills needs --run", "analyze", "--compare", tmp_path, tmp_path,
                   "--video-skills", "0,0")  # fmt: skip


def test_parse_skills_reads_continuous_vectors_and_discrete_indices():
    from dads.analysis import parse_skills
    from dads.config import ConfigError
    from dads.skills import SkillPrior

    continuous = parse_skills("0.5,-1; 0,1", SkillPrior("continuous", 2))
    np.testing.assert_array_equal(continuous, [[0.5, -1], [0, 1]])
    np.testing.assert_array_equal(parse_skills("3;0", SkillPrior("discrete", 4)), np.eye(4)[[3, 0]])
    for bad in ("4", "-1", "1.5", "0,1"):
        with pytest.raises(ConfigError, match="indices 0..3"):
            parse_skills(bad, SkillPrior("discrete", 4))


def test_upright_is_the_torso_within_90_degrees_of_level_and_the_humanoids_healthy_height():
    from dads.envs import UPRIGHT

    cheetah, humanoid = UPRIGHT["halfcheetah"][1], UPRIGHT["humanoid"][1]
    pitch = np.array([0.0, 1.5, 1.6, np.pi, -1.5, -1.6, 2 * np.pi + 0.1])  # obs[2] of HalfCheetah (rooty)
    obs = np.zeros((len(pitch), 18))
    obs[:, 2] = pitch
    assert cheetah(obs).tolist() == [True, True, False, False, True, False, True]
    obs = np.zeros((4, 45))
    obs[:, 2] = [1.4, 0.99, 2.01, 1.0]  # torso height of the Humanoid (its healthy range is (1, 2))
    assert humanoid(obs).tolist() == [True, False, False, False]


def test_steps_upright_distance_and_heading_per_skill_by_hand(tmp_path):
    from dads.analysis import upright_steps
    from dads.envs import UPRIGHT

    # 2 skills, 4 steps, Humanoid-like obs (x, y, z): skill 0 walks +x and falls after 2 steps
    # (z 0.9 at step 3); skill 1 walks +y the whole episode, its episode not ended
    traj = np.zeros((5, 2, 45))
    traj[:, 0, 0] = [0, 1, 2, 3, 4]
    traj[:, 1, 1] = [0, 0.5, 1, 1.5, 2]
    traj[:, :, 2] = 1.4
    traj[3:, 0, 2] = 0.9
    alive = np.ones((5, 2), bool)
    skills = np.array([[0.5, 0], [0, 0.5]], np.float32)
    res = upright_steps(traj, alive, skills, [0, 1], UPRIGHT["humanoid"], tmp_path)
    with open(tmp_path / "upright.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["steps_upright"]) for r in rows] == [2, 4]  # skill 0 is down at its 3rd step
    assert [float(r["distance"]) for r in rows] == pytest.approx([2.0, 2.0])  # where it was at the fall
    assert [float(r["heading_deg"]) for r in rows] == pytest.approx([0.0, 90.0])
    assert res["steps_upright_median"] == 3.0 and res["skills_upright_whole_episode"] == 0.5


def test_skill_traces_is_analyzes_first_stage_and_measures_what_upright_says(tmp_path, monkeypatch):
    """``skill_traces`` on the shipped point-mass run, its "body" declared up while |x| < 2: the
    steps upright of upright.csv are where each trace of traces.csv first leaves that band."""
    import dads.analysis
    from dads.runs import load_run

    run = load_run(Path(__file__).parents[1] / "pretrained" / "point-mass-dads")
    assert dads.analysis.skill_traces(run, tmp_path / "plain", steps=30) == {}  # no body that falls
    assert sorted(p.name for p in (tmp_path / "plain").iterdir()) == ["traces.csv", "traces.png"]
    monkeypatch.setitem(dads.analysis.UPRIGHT, run.models.cfg.env,
                        ("|x| < 2", lambda obs: np.abs(obs[..., 0]) < 2.0))  # fmt: skip
    res = dads.analysis.skill_traces(run, tmp_path, steps=30, grid=9)
    with open(tmp_path / "traces.csv") as f:
        traces = list(csv.DictReader(f))
    with open(tmp_path / "upright.csv") as f:
        upright = list(csv.DictReader(f))
    assert len(upright) == 9 and len(traces) == 9 * 31  # T + 1 positions per skill
    for row in upright:
        xs = [abs(float(t["x"])) for t in traces if t["skill"] == row["skill"]]
        out = [t for t in range(1, 31) if xs[t] >= 2.0]
        assert int(row["steps_upright"]) == (out[0] - 1 if out else 30)
    assert res["steps_upright_median"] == np.median([int(r["steps_upright"]) for r in upright])
    assert 0 < res["skills_upright_whole_episode"] < 1  # some skills leave the band, some do not
