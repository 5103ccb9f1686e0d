"""Model-based RL (``dads mbrl``): what each variant collects (which goals, which actions), a
learning test (the weak-oracle planner reaches goals on the point-mass where random actions do
not), resume, evaluation by the shared protocols, and one-line refusals."""

import json

import numpy as np
import pytest
from cli_helpers import dads, refused

from dads.config import ConfigError, TrainConfig
from dads.methods.mbrl import GoalPrior, mbrl_config
from dads.protocols import evaluate_protocol
from dads.runs import list_checkpoints, load_run
from dads.trainer import train

SMALL = dict(hidden=64, plan_candidates=32, plan_refinements=2, plan_horizon=10, collect_steps=200,
             initial_collect_steps=400, dynamics_steps=50, eval_every=100, episode_length=60,
             progress=False)  # fmt: skip


def _replay(run_dir):
    """The replay arrays of a run's newest checkpoint."""
    with np.load(list_checkpoints(run_dir)[0]) as f:
        return {k[len("extra/replay/"):]: f[k] for k in f.files if k.startswith("extra/replay/")}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The three variants on the point-mass, 1,000 steps each (400 random, then 600 of the
    variant's behaviour), small planner settings."""
    root = tmp_path_factory.mktemp("mbrl")
    out = {}
    for variant, goal in (("random", ""), ("weak-oracle", ""), ("strong-oracle", "3,-2")):
        cfg = mbrl_config("point-mass", variant, goal, total_env_steps=1000, run_dir=str(root / variant),
                          goal_range=4.0, **SMALL)  # fmt: skip
        out[variant] = (root / variant, train(cfg.validate()))
    return out


def test_random_variant_collects_uniform_random_actions_and_no_goals(runs):
    data = _replay(runs["random"][0])
    a = data["action"]
    assert len(a) == 1000 and np.isnan(data["skill"]).all()  # no goal behind any transition
    assert np.abs(a).max() <= 1.0 and abs(a.mean()) < 0.06  # Uniform(-1, 1): mean 0, std 0.577
    assert a.std(0) == pytest.approx([1 / np.sqrt(3)] * 2, abs=0.04)


def test_weak_oracle_collects_planner_data_for_a_goal_per_episode(runs):
    data = _replay(runs["weak-oracle"][0])
    goals = data["skill"]
    assert np.isnan(goals[:400]).all()  # the initial random-action phase
    g = goals[400:]
    assert np.isfinite(g).all() and np.abs(g).max() <= 4.0
    # 4 envs x 150 steps: each env's 60-step episodes have one goal each, and episodes differ
    per_env = g.reshape(-1, 4, 2)  # (time, env, 2) in lockstep order
    assert (per_env[:60] == per_env[:1]).all() and (per_env[60:120] == per_env[60:61]).all()
    assert len(np.unique(g[:, 0])) >= 12  # 3 episodes per env, each goal drawn afresh
    # the planner's steps head for their goal (random actions: no drift, mean ~0)
    # (the model is fitted on 400 random steps at first and the goals are often reached early:
    # measured 0.045 m per step on this seed, 0.03-0.05 on seeds 0-2; 0.2 at most)
    progress = _closer(data["obs"][400:], data["next_obs"][400:], g)
    drift = _closer(data["obs"][:400], data["next_obs"][:400], g[:400])  # measured 0.005
    assert progress > 0.025 and progress > 5 * abs(drift) and abs(drift) < 0.015, (progress, drift)


def _closer(obs, next_obs, goals):
    """Mean decrease of the distance to the goal per step."""
    d = lambda o: np.linalg.norm(goals - o[:, :2], axis=-1)  # noqa: E731
    return float(np.mean(d(obs) - d(next_obs)))


def test_strong_oracle_collects_for_its_one_goal(runs):
    data = _replay(runs["strong-oracle"][0])
    g = data["skill"][400:]
    np.testing.assert_allclose(g, np.broadcast_to([3.0, -2.0], g.shape))
    cfg = json.loads((runs["strong-oracle"][0] / "config.json").read_text())
    assert cfg["method"]["goal"] == "3,-2" and cfg["method"]["mbrl_variant"] == "strong-oracle"


def test_goal_prior_is_the_box():
    g = GoalPrior(15.0).sample_np(np.random.default_rng(0), 10_000)
    assert g.shape == (10_000, 2) and np.abs(g).max() <= 15 and np.abs(g).max() > 14.5


def test_the_model_learns_and_the_planner_reaches_goals_random_actions_do_not(runs, tmp_path):
    """Weak-oracle MBRL after 1,000 point-mass steps reaches goals 2-4 m away (measured Delta
    0.2-0.3 with success 4/4); the random-action data alone gives a model that also plans (the
    point-mass is simple), and the model's held-out one-step error is well below a step (0.2 m)."""
    for variant in ("random", "weak-oracle"):
        run_dir, summary = runs[variant]
        rows = (run_dir / "metrics.csv").read_text().splitlines()
        assert rows[0].startswith("iteration,env_steps,episodes,model_nll,model_error")
        assert summary["model_error"] < 0.1, (variant, summary)  # measured 0.02 / 0.06
    wo = runs["weak-oracle"][1]
    assert wo["eval_success"] >= 0.75 and wo["eval_delta"] < 0.5, wo
    run = load_run(runs["weak-oracle"][0])
    s = evaluate_protocol(run, "random-goals", tmp_path, rewards=("dense",), seeds=(0,), steps=60,
                          scale=0.2, num_random=4)  # fmt: skip
    assert s["results"]["dense/planner"]["delta"]["mean"] < 0.5  # random actions: ~1 (they diffuse)


def test_an_exported_run_keeps_the_fitted_normaliser_and_std_bounds(runs, tmp_path):
    """``dads export`` keeps everything of the ensemble but Adam's state: the normaliser fitted on
    the data and the learned log-std bounds are what its predictions go through."""
    import jax

    from dads.runs import export_run

    source = load_run(runs["weak-oracle"][0])
    exported = load_run(export_run(runs["weak-oracle"][0], tmp_path / "exported").parent)
    a, b = source.skill_state, exported.skill_state
    assert np.asarray(a.norm.in_std).min() != 1.0  # fitted, not the initial identity
    leaves = jax.tree_util.tree_leaves
    for field in ("params", "log_std_min", "log_std_max", "norm"):
        for u, v in zip(leaves(getattr(a, field)), leaves(getattr(b, field)), strict=True):
            np.testing.assert_array_equal(u, v)


def test_resume_continues_the_iterations_and_the_replay(runs, tmp_path):
    import shutil

    src = runs["weak-oracle"][0]
    copy = tmp_path / "run"
    shutil.copytree(src, copy)
    cfg = json.loads((copy / "config.json").read_text())
    cfg.update(total_env_steps=1200, run_dir=str(copy))
    summary = train(TrainConfig.from_dict(cfg), resume=True)
    iters = [int(r.split(",")[0]) for r in (copy / "metrics.csv").read_text().splitlines()[1:]]
    assert iters == list(range(1, len(iters) + 1)) and summary["env_steps"] == 1200
    assert len(_replay(copy)["obs"]) == 1200  # the checkpointed replay plus the new iteration
    assert load_run(copy).meta["env_steps"] == 1200


def test_cli_trains_plans_and_refuses_what_it_cannot(tmp_path, capsys):
    from dads.cli import main

    run = tmp_path / "so"
    assert main(["mbrl", "--env", "point-mass", "--variant", "strong-oracle", "--goal=2,1",
                 "--total-env-steps", "400", "--initial-collect-steps", "200", "--collect-steps", "200",
                 "--hidden", "32", "--plan-candidates", "8", "--plan-refinements", "1", "--plan-horizon", "5",
                 "--dynamics-steps", "5", "--episode-length", "20", "--run-dir", str(run),
                 "--plan-dtype", "bfloat16", "--keep-every", "300", "--no-progress"]) == 0  # fmt: skip
    assert json.loads(capsys.readouterr().out)["variant"] == "strong-oracle"
    saved = json.loads((run / "config.json").read_text())
    assert saved["method"]["plan_dtype"] == "bfloat16"  # the opt-in, kept
    assert load_run(run).models.skill_model.plan_dtype == "bfloat16"  # and what plans with it
    kept = run / "checkpoints" / "kept" / "ckpt_000001.npz"  # 200 -> 400 steps passed 300
    with np.load(kept) as f:
        assert not any(k.startswith("extra/replay/") for k in f.files)  # the model, not the replay
    r = dads("evaluate", "--run", run, "--along", "--protocol", "paper-goals", "--reward", "dense",
             "--seeds", "1", "--steps", "5")  # fmt: skip
    assert r.returncode == 0, r.stderr
    curve = json.loads(r.stdout)
    assert [c["checkpoint"] for c in curve["checkpoints"]] == ["kept/ckpt_000001.npz"]  # also the newest
    assert curve["checkpoints"][0]["coverage"] is None  # no skills: no coverage, no speed floor
    r = dads("plan", "--run", run, "--goal", "2,1", "--steps", "10")
    assert r.returncode == 0, r.stderr
    assert "delta" in json.loads(r.stdout)
    assert refused(capsys, "MBRL run", "analyze", "--run", run)
    assert refused(capsys, "no policy", "export", "--run", run, "--out", tmp_path / "x")
    assert refused(capsys, "skills run", "evaluate", "--run", run, "--protocol", "paper-goals",
                   "--random-baseline")  # fmt: skip


@pytest.mark.parametrize("argv,needle", [
    (["mbrl", "--env", "point-mass", "--variant", "strong-oracle"], "--goal X,Y is required"),
    (["mbrl", "--env", "point-mass", "--goal", "1,1"], "--goal X,Y is required"),
    (["mbrl", "--env", "point-mass", "--variant", "strong-oracle", "--goal", "1"], "two finite numbers"),
    (["mbrl", "--env", "humanoid"], "point-mass or ant"),
    (["mbrl", "--env", "point-mass", "--plan-horizon", "0"], "--plan-horizon"),
    (["mbrl", "--env", "point-mass", "--plan-dtype", "float16"], "--plan-dtype must be 'float32'"),
    (["mbrl", "--env", "point-mass", "--keep-every", "-1"], "--keep-every"),
    (["train", "--algorithm", "mbrl"], "dads mbrl"),
    (["mbrl", "--resume", "{tmp}", "--variant", "random"], "--variant"),
])  # fmt: skip
def test_mbrl_refusals(argv, needle, capsys, tmp_path):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert refused(capsys, needle, *argv)


def test_mbrl_config_is_validated():
    with pytest.raises(ConfigError, match="--variant"):
        mbrl_config("point-mass", "oracle").validate()
