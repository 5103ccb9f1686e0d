"""The Python API (``dads.load``, ``Skills``, ``SkillPlanner``, ``SkillEnv``, ``dads.train`` /
``resolve_config``) and the user's own environment through every command (``--env module:EnvId``,
``--env module:factory``, ``--env-kwargs``)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from cli_helpers import TINY, dads, one_line_error, ran, refused
from gymnasium.utils.env_checker import check_env

import dads as dads_api
from dads.config import ConfigError
from dads.runs import load_run
from dads.zero_shot import navigate

HERE = Path(__file__).parent
PM = "point-mass-dads"


def with_tests_on_path() -> dict[str, str]:
    """The environment of a user's process that can import their env module (tests/tiny_env.py)."""
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])}


def dads_user(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "dads.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=with_tests_on_path())  # fmt: skip


# ---- dads.load and Skills ---------------------------------------------------------------------
def test_load_finds_shipped_skills_by_name_and_every_path_form(tmp_path):
    skills = dads_api.load(PM)
    assert skills.skill_dim == 2 and not skills.discrete and skills.has_dynamics
    assert skills.skill_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert dads_api.load(skills.path / "model.npz").run.meta["env_steps"] == skills.run.meta["env_steps"]
    disc = dads_api.load("point-mass-discrete")
    assert disc.skill_space == gym.spaces.Discrete(8)
    np.testing.assert_array_equal(disc.skill(3), np.eye(8, dtype=np.float32)[3])
    with pytest.raises(ConfigError, match="not a shipped skill set .*ant-xy"):
        dads_api.load(tmp_path / "nothing-here")


def test_skills_act_and_predict_match_the_run_they_wrap():
    skills = dads_api.load(PM)
    env = skills.make_env()
    obs, _ = env.reset(seed=0)
    a = skills.act(obs, [0.5, -0.5])
    assert a.shape == (2,) and env.action_space.contains(a.astype(np.float32))
    assert skills.act(np.stack([obs, obs]), [0.5, -0.5]).shape == (2, 2)  # a batch, one skill for all
    run = load_run(skills.path)
    target = list(run.models.dynamics.target_dims)
    expected = np.asarray(run.models.dynamics.predict(run.skill_state, obs[None], np.array([[0.5, -0.5]])))[0]
    np.testing.assert_allclose(skills.predict(obs, [0.5, -0.5])[target], expected, rtol=1e-6)
    np.testing.assert_array_equal(skills.predict(obs, [0.5, -0.5])[2:], obs[2:])  # the rest held
    with pytest.raises(ConfigError, match="2 numbers"):
        skills.act(obs, [0.1, 0.2, 0.3])


def test_a_default_ant_is_refused_in_one_line_that_says_how_to_make_the_skills_env():
    skills = dads_api.load("ant-xy")
    default = gym.make("Ant-v5")
    with pytest.raises(ConfigError, match=r"expect a 29-d observation of 'ant', got 105-d; make the env with "
                                          r"skills.make_env\(\), or gym.make\('Ant-v5', "
                                          r"exclude_current_positions_from_observation=False"):  # fmt: skip
        skills.check_env(default)
    flips = gym.make("Ant-v5", exclude_current_positions_from_observation=False,
                     include_cfrc_ext_in_observation=False)  # 29-d, but ends when the torso flips
    with pytest.raises(ConfigError, match="trained with terminate_when_unhealthy=False, the env has True"):
        skills.check_env(flips)
    skills.check_env(skills.make_env())
    with pytest.raises(ConfigError, match="29-d observation"):
        dads_api.SkillPlanner(skills, goal=(10, 10)).reset(default.reset(seed=0)[0])


# ---- SkillPlanner -----------------------------------------------------------------------------
@pytest.mark.parametrize("name,sparse", [(PM, False), (PM, True), ("point-mass-discrete", False)])
def test_the_planner_in_your_own_loop_is_the_episode_navigate_runs(name, sparse):
    skills = dads_api.load(name)
    env = skills.make_env(episode_length=60)  # the user's own single env instance
    planner = dads_api.SkillPlanner(skills, goal=(6.0, -4.0), sparse=sparse, seed=3)
    obs, _ = env.reset(seed=3)
    planner.reset(obs)
    positions, skills_seen = [], []
    for t in range(60):
        obs, *_ = env.step(planner.act(obs))
        positions.append(obs[:2])
        if t % planner.config.skill_steps == 0:
            skills_seen.append(planner.skill)
    assert planner.steps == 60 and planner.plan.shape == (planner.config.horizon_slots, skills.skill_dim)
    res = navigate(skills.run, np.array([[6.0, -4.0]]), sparse=sparse, steps=60, seed=3)
    np.testing.assert_allclose(np.array(positions), res.positions[1:, 0], atol=1e-6)
    np.testing.assert_allclose(np.array(skills_seen), res.skills[:, 0], atol=1e-6)


def test_the_planner_plans_for_a_reward_of_your_own_and_refuses_bad_input():
    skills = dads_api.load(PM)
    env = skills.make_env(episode_length=40)
    planner = dads_api.SkillPlanner(skills, reward=lambda o: o[..., 0], seed=0, candidates=20)  # run along +x
    assert planner.config.candidates == 20
    obs, _ = env.reset(seed=0)
    planner.reset(obs)
    for _ in range(40):
        obs, *_ = env.step(planner.act(obs))
    assert obs[0] > 3.0  # 40 steps at <= 0.2 m/step: most of the 8 m it could go
    with pytest.raises(ConfigError, match="goal=.*or a reward"):
        dads_api.SkillPlanner(skills)
    with pytest.raises(ConfigError, match="unknown planner option"):
        dads_api.SkillPlanner(skills, goal=(1, 1), horizon=3)
    with pytest.raises(ConfigError, match="reset"):
        dads_api.SkillPlanner(skills, goal=(1, 1)).act(obs)
    with pytest.raises(ConfigError, match="DIAYN run: .* not skill dynamics, so it cannot plan"):
        dads_api.SkillPlanner(dads_api.load("ant-xy-diayn"), goal=(1, 1))



# ---- SkillEnv ---------------------------------------------------------------------------------
def test_skill_env_passes_gymnasiums_checker_holds_the_skill_and_sums_the_tasks_reward():
    skills = dads_api.load(PM)
    env = dads_api.SkillEnv(skills.make_env(episode_length=100), skills, hold=10)
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=1)
    _, reward, term, trunc, info = env.step(np.array([0.9, 0.0], np.float32))
    assert type(reward) is float and reward == 0.0  # the point-mass's own reward is 0
    assert info["positions"].shape == (10, 2) and info["env_steps"] == 10 and not (term or trunc)
    goal = np.array([5.0, 5.0])
    by_distance = dads_api.SkillEnv(skills.make_env(episode_length=100), skills, hold=10,
                                    reward=lambda p: -np.linalg.norm(p - goal, axis=1).sum())  # fmt: skip
    by_distance.reset(seed=1)
    _, r2, _, _, info2 = by_distance.step(np.array([0.9, 0.0], np.float32))
    assert r2 == pytest.approx(-np.linalg.norm(info2["positions"] - goal, axis=1).sum())
    for _ in range(9):
        *_, trunc = by_distance.step(by_distance.action_space.sample())[:4]
    assert trunc  # 10 decisions of 10 steps: the 100-step episode's truncation


def test_skill_env_over_discrete_skills_takes_discrete_actions():
    skills = dads_api.load("point-mass-discrete")
    env = dads_api.SkillEnv(skills.make_env(episode_length=50), skills, hold=5)
    assert env.action_space == gym.spaces.Discrete(8)
    check_env(env, skip_render_check=True)
    env.reset(seed=0)
    np.testing.assert_array_equal(env.step(3)[4]["skill"], np.eye(8)[3])


def test_stable_baselines3_accepts_skill_env_as_it_is():
    sb3 = pytest.importorskip("stable_baselines3", reason="the sb3 extra (make bench installs it)")
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    skills = dads_api.load(PM)
    sb3_check_env(dads_api.SkillEnv(skills.make_env(episode_length=50), skills, hold=10))
    del sb3


# ---- one resolver for Python and the command line -----------------------------------------------
@pytest.mark.parametrize("preset,fields", [
    (None, {"env": "point-mass", "total_env_steps": 10000}),
    ("ant-xy-fast", {"seed": 3}),
    (None, {"algorithm": "diayn", "hidden": 64}),
])  # fmt: skip
def test_the_same_fields_give_the_same_config_from_python_and_the_cli(preset, fields, capsys):
    flags = [f"--{k.replace('_', '-')}={v}" for k, v in fields.items()]
    flags += ["--preset", preset] if preset else []
    cli = json.loads(ran(capsys, "train", *flags, "--print-config", in_subprocess=False))
    assert json.loads(dads_api.resolve_config(preset, **fields).to_json()) == cli


def test_train_from_python_returns_the_run_with_its_metrics_and_skills(tmp_path):
    run = dads_api.train("point-mass", total_env_steps=600, collect_steps=200, initial_collect_steps=200,
                         dynamics_steps=2, agent_steps=2, batch_size=32, num_alt_skills=8, eval_skills=4,
                         run_dir=str(tmp_path / "pm"), progress=False)  # fmt: skip
    assert run.summary["env_steps"] == 600 and len(run.metrics) == 2
    assert run.metrics[-1]["env_steps"] == 600 and run.config.run_dir == str(tmp_path / "pm")
    assert isinstance(run.skills, dads_api.Skills) and run.skills.skill_dim == 2
    more = dads_api.train(resume=True, run_dir=str(tmp_path / "pm"), total_env_steps=800, progress=False)
    assert more.summary["env_steps"] == 800
    with pytest.raises(ConfigError, match="seed"):
        dads_api.train(resume=True, run_dir=str(tmp_path / "pm"), seed=5)


def test_import_and_parsing_never_import_jax():
    code = ("import sys; import dads; from dads.cli import main\n"
            "try:\n    main(['train', '--no-such-flag'])\nexcept SystemExit:\n    pass\n"
            "assert 'jax' not in sys.modules, 'jax imported'; print('ok')")  # fmt: skip
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-500:]


# ---- your own environment, through every command ------------------------------------------------
USER_FLAGS = ["--xy-dims", "0,1", "--global-dims", "0,1", *TINY]


def test_your_own_env_trains_plans_evaluates_analyzes_resumes_and_loads(tmp_path, monkeypatch, capsys):
    run = tmp_path / "tiny"
    r = dads_user("train", "--env", "tiny_env:TinyPoint-v0", "--env-kwargs", '{"speed": 0.25}',
                  "--run-dir", run, *USER_FLAGS)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    saved = json.loads((run / "config.json").read_text())
    assert (saved["env"], saved["env_kwargs"]) == ("tiny_env:TinyPoint-v0", '{"speed": 0.25}')
    monkeypatch.syspath_prepend(str(HERE))  # the later commands in this process: no flags about the env
    plan = json.loads(ran(capsys, "plan", "--run", run, "--goal", "2,1", "--steps", "20",
                          in_subprocess=False))  # fmt: skip
    assert np.isfinite(plan["delta"])
    ran(capsys, "evaluate", "--run", run, "--protocol", "paper-goals", "--reward", "dense", "--seeds", "1",
        "--steps", "20", "--scale", "0.2", in_subprocess=False)  # fmt: skip
    assert (run / "eval" / "paper-goals" / "summary.json").is_file()
    ran(capsys, "analyze", "--run", run, "--steps", "20", in_subprocess=False)
    assert (run / "analysis" / "analysis.json").is_file()
    ran(capsys, "train", "--resume", run, "--total-env-steps", "400", in_subprocess=False)
    assert json.loads((run / "summary.json").read_text())["env_steps"] >= 400
    skills = dads_api.load(run)
    env = skills.make_env()
    assert env.unwrapped.speed == 0.25  # rebuilt with the recorded kwargs
    obs, _ = env.reset(seed=0)
    assert skills.act(obs, [0.1, 0.2]).shape == (2,)


def test_your_own_env_from_a_factory_in_python_and_on_the_command_line(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(HERE))
    import tiny_env

    fields = dict(xy_dims="0,1", global_dims="0,1", total_env_steps=300, collect_steps=100,
                  initial_collect_steps=100, dynamics_steps=2, agent_steps=2, batch_size=32, num_alt_skills=8,
                  eval_skills=4, episode_length=60, progress=False)  # fmt: skip
    cfg = dads_api.resolve_config(env=tiny_env.make_tiny, env_kwargs={"speed": 0.1}, **fields)
    assert (cfg.env, cfg.env_kwargs) == ("tiny_env:make_tiny", '{"speed": 0.1}')
    run = dads_api.train(env=tiny_env.make_tiny, run_dir=str(tmp_path / "f"), **fields)
    assert run.skills.make_env().unwrapped.speed == 0.2  # the factory's default
    with pytest.raises(ConfigError, match="lambda or nested function"):
        dads_api.resolve_config(env=lambda: tiny_env.TinyPoint())


@pytest.mark.parametrize("env,needle", [
    ("MyPoint-v0", "not a registered gymnasium id; dads' own are point-mass, ant, humanoid, halfcheetah; "
                   "your own: register it with gymnasium.register"),
    ("no_such_module:MyPoint-v0", "cannot import module 'no_such_module'"),
    ("tiny_env:Nope-v0", "registers no gymnasium id 'Nope-v0' and has no function 'Nope-v0'"),
])  # fmt: skip
def test_an_env_that_cannot_be_made_says_how_to_make_it_visible(env, needle, tmp_path, capsys, monkeypatch):
    monkeypatch.syspath_prepend(str(HERE))
    assert refused(capsys, needle, "train", "--env", env, "--run-dir", tmp_path / "x", *USER_FLAGS)


def test_bad_env_kwargs_are_one_line(tmp_path):
    r = dads("train", "--env-kwargs", "[1, 2]", "--run-dir", tmp_path / "x", *TINY)
    assert one_line_error(r, "--env-kwargs must be a JSON object")


# ---- the shipped skill sets ---------------------------------------------------------------------
@pytest.mark.parametrize("name,seed", [("ant-xy", 0)] + [(f"ant-xy-seed{s}", s) for s in (1, 2, 3, 4)])
def test_each_shipped_ant_seed_is_the_fast_preset_with_its_seed(name, seed):
    from dads.run_files import load_config_file
    from dads.shipped import shipped_dir

    saved = json.loads(load_config_file(shipped_dir() / name / "config.json").to_json())
    fresh = json.loads(dads_api.resolve_config("ant-xy-fast", seed=seed).to_json())
    own = {"run_dir", "progress", "eval_every", "checkpoint_every", "keep_every"}  # the run's own cadence
    def kept(cfg):
        return {k: v for k, v in cfg.items() if k not in own}

    assert kept(saved) == kept(fresh)


def test_every_shipped_skill_set_has_its_card():
    from dads.shipped import shipped, shipped_dir

    cards = (HERE.parent / "docs" / "pretrained.md").read_text()
    headings = [ln[3:].split(", ") for ln in cards.splitlines() if ln.startswith("## ")]
    table = json.loads((HERE.parent / "results" / "pretrained.json").read_text())["rows"]  # the page's table
    assert len(shipped()) >= 14
    for name in shipped():
        assert any(row[0].startswith(f"[`{name}`](#") for row in table), name  # a row, linking to its card
        assert any(name in h for h in headings), name
        assert "dads train" in (shipped_dir() / name / "README.md").read_text(), name


def test_the_commands_that_take_skills_runs_take_a_shipped_name(tmp_path, capsys, monkeypatch):
    # as --run NAME of plan/evaluate/analyze: dads hierarchical --run NAME, dads analyze --compare
    # NAME..., dads reproduce --use METHOD=NAME
    from dads import reproduce
    from dads.cli import main
    from dads.shipped import shipped_dir

    shipped = str(shipped_dir() / "point-mass-dads")
    assert main(["hierarchical", "--run", "point-mass-dads", "--goal", "2,2", "--print-config"]) == 0
    assert json.loads(capsys.readouterr().out)["method"]["skills_run"] == shipped
    out = tmp_path / "cmp"
    assert main(["analyze", "--compare", "point-mass-dads", "point-mass-discrete", "--steps", "5",
                 "--out", str(out)]) == 0  # fmt: skip
    assert json.loads((out / "compare.json").read_text())["labels"] == ["dads", "dads"]
    seen = {}

    def validated(self, *args, use=None, **kwargs):  # what the reproduction is given: nothing trains
        seen.update(use)
        raise ConfigError("stop here")

    monkeypatch.setattr(reproduce.Reproduction, "__init__", validated)
    use = ["--use", "dads=point-mass-dads"]
    assert main(["reproduce", "fig8-hierarchical", *use, "--out", str(tmp_path)]) == 2
    assert seen == {"dads": shipped}


def test_goal_navigation_on_skills_without_x_y_is_refused_in_one_line(capsys):
    # the HalfCheetah has an x but no y: planning to a goal and a meta-controller both say so
    skills = dads_api.load("halfcheetah")
    needs = r"goal navigation needs x-y coordinates; halfcheetah declares \(0,\)"
    with pytest.raises(ConfigError, match=needs):
        dads_api.SkillPlanner(skills, goal=(1.0, 1.0))
    assert refused(capsys, "goal navigation needs x-y coordinates", "hierarchical", "--run", "halfcheetah",
                   "--goal", "1,1", "--total-env-steps", "100")  # fmt: skip
