"""DIAYN (``--algorithm diayn``): the skill discriminator, its reward, and DIAYN runs through the
same trainer, run directory and CLI as DADS."""

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from cli_helpers import TINY, dads, refused
from scipy import stats

from dads.config import ConfigError, preset_config
from dads.methods.diayn import SkillDiscriminator, squashed_gaussian_log_prob
from dads.metrics import read_metrics
from dads.trainer import train


def test_squashed_gaussian_against_scipy_change_of_variables():
    rng = np.random.default_rng(0)
    z = rng.uniform(-0.99, 0.99, (50, 3))
    mean, std = rng.normal(size=(50, 3)), rng.uniform(0.3, 2.0, (50, 3))
    ours = squashed_gaussian_log_prob(jnp.asarray(z), jnp.asarray(mean), jnp.asarray(std))
    # z = tanh(u): p(z) = N(atanh z) |d atanh z / dz| = N(atanh z) / (1 - z^2)
    ref = (stats.norm.logpdf(np.arctanh(z), mean, std) - np.log(1 - z**2)).sum(-1)
    np.testing.assert_allclose(ours, ref, rtol=1e-5, atol=1e-5)


def test_squashed_gaussian_is_a_density_on_the_interval():
    z = np.linspace(-1 + 1e-6, 1 - 1e-6, 200_001)
    p = np.exp(np.asarray(squashed_gaussian_log_prob(jnp.asarray(z[:, None]), 0.4, 0.8)))
    assert np.trapezoid(p, z) == pytest.approx(1.0, abs=2e-3)


def _constant(disc: SkillDiscriminator, key, first: np.ndarray, second: np.ndarray | None = None):
    """A discriminator whose output ignores its input: last layers' kernels zero, biases given."""
    state = disc.init(key)
    params = jax.tree_util.tree_map(lambda x: x, state.params)
    heads = sorted(k for k in params if k.startswith("Dense"))
    for name, bias in zip(heads, [first, second], strict=False):
        params[name] = {"kernel": jnp.zeros_like(params[name]["kernel"]), "bias": jnp.asarray(bias)}
    return state.replace(params=params)


def test_discrete_reward_sign_and_scale():
    disc = SkillDiscriminator(input_dims=(0, 1), skill_dim=4, hidden=8, discrete=True)
    nxt = jnp.ones((3, 3))
    z = jnp.eye(4)[jnp.array([0, 1, 2])]
    # uniform q(z | s') = 1/4: reward log(1/4) - log(1/4) = 0
    r, _ = disc.rewards(_constant(disc, jax.random.PRNGKey(0), np.zeros(4)), nxt, z)
    np.testing.assert_allclose(r, 0.0, atol=1e-6)
    # q sure of skill 0: +log 4 for skill 0, very negative for the others
    r, _ = disc.rewards(_constant(disc, jax.random.PRNGKey(0), np.array([50.0, 0, 0, 0])), nxt, z)
    np.testing.assert_allclose(r[0], np.log(4.0), rtol=1e-5)
    assert np.all(np.asarray(r[1:]) < -40)


def test_continuous_reward_hand_computed():
    disc = SkillDiscriminator(input_dims=(0, 1), skill_dim=2, hidden=8, discrete=False)
    # mean 0, std softplus(log(e - 1)) = 1: log q(z=0) = 2 * (-0.5 log 2 pi); log p = -2 log 2
    state = _constant(disc, jax.random.PRNGKey(0), np.zeros(2), np.full(2, np.log(np.e - 1)))
    r, info = disc.rewards(state, jnp.zeros((1, 3)), jnp.zeros((1, 2)))
    np.testing.assert_allclose(r, [2 * (np.log(2.0) - 0.5 * np.log(2 * np.pi))], rtol=1e-5)
    assert float(info["log_q_true"]) == pytest.approx(-np.log(2 * np.pi), rel=1e-5)


def test_discriminator_learns_to_tell_skills_apart():
    # skills written into the next state: the discriminator's accuracy goes from chance to ~1
    disc = SkillDiscriminator(input_dims=(0, 1), skill_dim=4, hidden=32, discrete=True, lr=1e-2)
    state = disc.init(jax.random.PRNGKey(0))
    rng = np.random.default_rng(0)
    idx = rng.integers(0, 4, 256)
    z = jnp.eye(4)[idx]
    nxt = jnp.asarray(np.stack([np.cos(idx * np.pi / 2), np.sin(idx * np.pi / 2), idx * 0.0], -1))
    update = jax.jit(disc.update)
    _, first = update(state, nxt, z, nxt, jnp.ones(256))
    for _ in range(100):
        state, info = update(state, nxt, z, nxt, jnp.ones(256))
    assert float(first["discriminator_accuracy"]) < 0.6
    assert float(info["discriminator_accuracy"]) > 0.95
    assert float(info["discriminator_loss"]) < float(first["discriminator_loss"])


def test_diayn_config():
    assert preset_config("point-mass-diayn").validate().algorithm == "diayn"
    assert preset_config("ant-xy-diayn-offpolicy").validate().importance_sampling
    for name, base, dim in (("ant-xy-diayn-discrete-offpolicy", "ant-xy-diayn-offpolicy", 20),
                            ("point-mass-diayn-discrete", "point-mass-diayn", 8)):  # only the prior differs
        got, want = preset_config(name).validate().__dict__, preset_config(base).__dict__
        assert (got["skill_type"], got["skill_dim"]) == ("discrete", dim)
        assert {k: v for k, v in got.items() if k not in ("skill_type", "skill_dim")} == {
            k: v for k, v in want.items() if k not in ("skill_type", "skill_dim")}
    with pytest.raises(ConfigError, match="--algorithm"):
        preset_config("point-mass", algorithm="vic").validate()
    with pytest.raises(ConfigError, match="DADS reward only"):
        preset_config("point-mass-diayn", alt_sharing="batch").validate()


@pytest.mark.parametrize("skill_type", ["continuous", "discrete"])
def test_point_mass_diayn_learns_distinct_skills(tmp_path, skill_type):
    # the same thresholds as the DADS learning test; an untrained agent fails them
    def run(name, steps):
        cfg = preset_config("point-mass-diayn", run_dir=str(tmp_path / name), total_env_steps=steps,
                            skill_type=skill_type, skill_dim=2 if skill_type == "continuous" else 6,
                            progress=False, eval_every=0)  # fmt: skip
        return train(cfg), read_metrics(tmp_path / name)

    summary, rows = run("trained", 26_000)
    untrained, _ = run("untrained", 1)
    assert summary["eval_distinctness"] > 6.0, summary
    assert untrained["eval_distinctness"] < 6.0, untrained
    assert rows[-1]["discriminator_log_lik"] > rows[0]["discriminator_log_lik"] + 0.5
    if skill_type == "discrete":
        assert rows[-1]["discriminator_accuracy"] > 0.5  # chance 1/6; early steps look alike
        assert summary["max_intrinsic_reward"] == pytest.approx(np.log(6))


def test_diayn_run_through_the_cli(tmp_path, capsys):
    run = tmp_path / "diayn"
    r = dads("train", "--preset", "point-mass-diayn", "--run-dir", run, *TINY)
    assert r.returncode == 0, r.stderr[-2000:]
    header = (run / "metrics.csv").read_text().splitlines()[0].split(",")
    assert "discriminator_loss" in header and "dynamics_nll" not in header
    # resumes like a DADS run
    r = dads("train", "--resume", run, "--total-env-steps", "500", "--no-progress")
    assert r.returncode == 0, r.stderr[-2000:]
    assert [int(x["iteration"]) for x in read_metrics(run)] == [1, 2, 3, 4]
    # no zero-shot planning: one clear line; analyze still draws traces and the variance
    assert refused(capsys, "DIAYN", "plan", "--run", run, "--goal", "1,1")
    assert refused(capsys, "DIAYN", "evaluate", "--run", run, "--protocol", "paper-goals")
    r = dads("analyze", "--run", run, "--steps", "12", "--out", tmp_path / "a")
    assert r.returncode == 0, r.stderr[-2000:]
    assert (tmp_path / "a" / "traces.png").is_file() and (tmp_path / "a" / "skill_variance.png").is_file()
    assert not (tmp_path / "a" / "prediction_error.png").exists()
    assert "coverage_cells" in json.loads(r.stdout)


def test_analyze_compare_dads_and_diayn(tmp_path, capsys):
    from dads.cli import main

    runs = [Path(__file__).parents[1] / "pretrained" / "point-mass-dads", tmp_path / "diayn"]
    assert main(["train", "--preset", "point-mass-diayn", "--run-dir", str(runs[1]), *TINY]) == 0
    capsys.readouterr()
    out = tmp_path / "cmp"
    r = dads("analyze", "--compare", *runs, runs[0], "--steps", "10", "--out", out)
    assert r.returncode == 0, r.stderr[-2000:]
    assert set(json.loads(r.stdout)["final_normalised_std"]) == {"dads", "diayn"}
    rows = (out / "skill_variance.csv").read_text().splitlines()
    assert rows[0] == "run,label,t,normalised_std" and len(rows) == 1 + 3 * 11  # 3 runs x 11 steps
    assert (out / "skill_variance.png").stat().st_size > 1000 and (out / "traces.png").stat().st_size > 1000
    # bad uses: one line each
    assert refused(capsys, "--labels", "analyze", "--compare", *runs, "--labels", "a", "--out", out)
    assert refused(capsys, "--out", "analyze", "--compare", *runs)
    assert refused(capsys, "either", "analyze", "--run", runs[0], "--compare", *runs, "--out", out)
    disc = tmp_path / "discrete"
    assert main(["train", "--run-dir", str(disc), "--skill-type", "discrete", "--skill-dim", "3", *TINY]) == 0
    capsys.readouterr()
    assert refused(capsys, "same skill prior", "analyze", "--compare", runs[0], disc, "--out", out)
