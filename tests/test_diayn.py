"""DIAYN (``--algorithm diayn``): the skill discriminator, its reward, and DIAYN runs through the
same trainer, run directory and CLI as DADS."""

import dataclasses
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from cli_helpers import TINY_DIAYN, dads, ran, refused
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
    state = jax.jit(disc.init)(key)  # jitted here and below: op by op, ~30-100 small programs compile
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
    state = jax.jit(disc.init)(jax.random.PRNGKey(0))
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


def test_discriminator_noise_is_the_input_plus_sigma_times_a_seeded_normal():
    base = SkillDiscriminator(input_dims=(0, 1), skill_dim=4, hidden=8, discrete=True)
    noisy = dataclasses.replace(base, input_noise=0.5, noise_seed=3)
    state = jax.jit(base.init)(jax.random.PRNGKey(0))
    rng = np.random.default_rng(0)
    nxt = jnp.asarray(rng.normal(size=(64, 3)), jnp.float32)
    z, w = jnp.eye(4)[rng.integers(0, 4, 64)], jnp.ones(64)
    # the first update (Adam count 0) trains on x + 0.5 eps, eps ~ N(0, I) from fold_in(key 3, 0)
    eps = jax.random.normal(jax.random.fold_in(jax.random.PRNGKey(3), 0), (64, 2))
    shifted = nxt.at[:, :2].add(0.5 * eps)
    s_noisy, i_noisy = jax.jit(noisy.update)(state, nxt, z, nxt, w)
    base_update = jax.jit(base.update)
    s_ref, i_ref = base_update(state, shifted, z, shifted, w)
    assert float(i_noisy["discriminator_loss"]) == pytest.approx(float(i_ref["discriminator_loss"]), rel=1e-6)
    close = jax.tree_util.tree_map(lambda a, b: bool(jnp.allclose(a, b, atol=1e-7)), s_noisy.params,
                                   s_ref.params)  # fmt: skip
    assert all(jax.tree_util.tree_leaves(close))
    plain = float(base_update(state, nxt, z, nxt, w)[1]["discriminator_loss"])
    assert plain != pytest.approx(float(i_noisy["discriminator_loss"]), rel=1e-4)  # the noise is there
    # the next update draws afresh (the count moved); the reward reads the noise-free s'
    assert not np.allclose(noisy.training_noise(s_noisy.opt_state, (64, 2)), 0.5 * eps)
    np.testing.assert_allclose(noisy.training_noise(state.opt_state, (64, 2)), 0.5 * eps, rtol=1e-6)
    rewards = jax.jit(noisy.rewards)(s_noisy, nxt, z)[0]
    np.testing.assert_array_equal(rewards, jax.jit(base.rewards)(s_noisy, nxt, z)[0])


def test_annealed_discriminator_noise_goes_linearly_from_sigma_to_the_final_std():
    disc = SkillDiscriminator(input_dims=(0, 1), skill_dim=4, hidden=8, discrete=True, input_noise=1.0,
                              noise_seed=3, noise_final=9.0, noise_anneal_updates=8)  # fmt: skip
    # std 1 + 8 * min(1, k / 8): 1 at the first update, 2 at the second, 5 halfway, 9 from update 8 on
    for k, want in ((0, 1.0), (1, 2.0), (4, 5.0), (8, 9.0), (20, 9.0)):
        assert float(disc.noise_std(jnp.asarray(k))) == pytest.approx(want, rel=1e-6)
    state = jax.jit(disc.init)(jax.random.PRNGKey(0))
    rng = np.random.default_rng(0)
    nxt = jnp.asarray(rng.normal(size=(64, 3)), jnp.float32)
    z, w = jnp.eye(4)[rng.integers(0, 4, 64)], jnp.ones(64)
    update = jax.jit(disc.update)
    for k in range(5):  # the update at count k draws std(k) * eps(k), eps from fold_in(key 3, k)
        eps = jax.random.normal(jax.random.fold_in(jax.random.PRNGKey(3), k), (64, 2))
        np.testing.assert_allclose(disc.training_noise(state.opt_state, (64, 2)), (1.0 + k) * eps, rtol=1e-5)
        state, _ = update(state, nxt, z, nxt, w)
    # annealing from 0 adds noise too (the constant-noise path would have none)
    from_zero = dataclasses.replace(disc, input_noise=0.0)
    assert from_zero.noisy and float(from_zero.noise_std(jnp.asarray(4))) == pytest.approx(4.5)
    assert not dataclasses.replace(disc, input_noise=0.0, noise_final=None).noisy


def test_a_displacement_discriminator_reads_s_prime_minus_s():
    base = SkillDiscriminator(input_dims=(0, 1), skill_dim=4, hidden=8, discrete=True)
    delta = dataclasses.replace(base, input_delta=True)
    state = jax.jit(base.init)(jax.random.PRNGKey(0))
    rng = np.random.default_rng(1)
    obs, nxt = (jnp.asarray(rng.normal(size=(32, 3)), jnp.float32) for _ in range(2))
    z, w = jnp.eye(4)[rng.integers(0, 4, 32)], jnp.ones(32)
    moved = jnp.concatenate([nxt[:, :2] - obs[:, :2], nxt[:, 2:]], -1)  # x-y of s' - s, the rest as is
    delta_rewards, base_rewards = jax.jit(delta.rewards), jax.jit(base.rewards)
    want_rewards = base_rewards(state, moved, z)[0]
    np.testing.assert_allclose(delta_rewards(state, nxt, z, obs)[0], want_rewards, rtol=1e-6)
    got = jax.jit(delta.update)(state, obs, z, nxt, w)[1]
    want = jax.jit(base.update)(state, obs, z, moved, w)[1]
    assert float(got["discriminator_loss"]) == pytest.approx(float(want["discriminator_loss"]), rel=1e-6)
    assert not np.allclose(delta_rewards(state, nxt, z, obs)[0], base_rewards(state, nxt, z)[0])
    with pytest.raises(ValueError, match="needs s as well"):
        delta.rewards(state, nxt, z)


def test_the_discriminator_is_the_one_the_config_asks_for():
    from dads.envs import EnvSpec
    from dads.methods.diayn import discriminator_for

    spec = EnvSpec("point-mass", 3, 2, (0, 1), (0, 1))
    for seed, delta, noise in ((0, "delta", 0.0), (5, "state", 1.5), (2, "delta", 0.25)):
        cfg = preset_config("point-mass-diayn", seed=seed, discriminator_input=delta,
                            discriminator_noise=noise)  # fmt: skip
        disc = discriminator_for(cfg, spec)
        assert (disc.input_delta, disc.input_noise, disc.noise_seed) == (delta == "delta", noise, seed)
        assert (disc.lr, disc.hidden, disc.input_dims) == (cfg.dynamics_lr, cfg.hidden, (0, 1))
        assert disc.noise_final is None
    # point-mass-diayn: 16 updates per 400 env steps, so 1000 env steps of annealing = 40 updates
    cfg = preset_config("point-mass-diayn", discriminator_noise=0.5, discriminator_noise_final=4.0,
                        discriminator_noise_anneal_steps=1000).validate()  # fmt: skip
    assert (cfg.dynamics_steps, cfg.collect_steps) == (16, 400)
    disc = discriminator_for(cfg, spec)
    assert (disc.input_noise, disc.noise_final, disc.noise_anneal_updates) == (0.5, 4.0, 40)


@pytest.mark.parametrize("separation,accuracy", [(0.1, (0.35, 0.65)), (6.0, (0.95, 1.0))])
def test_skills_closer_than_the_noise_cannot_be_told_apart(separation, accuracy):
    # two skills ending `separation` apart: with noise std 1 the trained discriminator's accuracy
    # (on the noise-free inputs) is chance at 0.1 and ~1 at 6; without noise it tells 0.1 apart
    rng = np.random.default_rng(0)
    idx = rng.integers(0, 2, 256)
    z = jnp.eye(2)[idx]
    nxt = jnp.asarray(np.stack([idx * separation, idx * 0.0, idx * 0.0], -1), jnp.float32)
    for noise, want in ((1.0, accuracy), (0.0, (0.95, 1.0))):
        disc = SkillDiscriminator(input_dims=(0, 1), skill_dim=2, hidden=32, discrete=True, lr=1e-2,
                                  input_noise=noise)  # fmt: skip
        state, update = jax.jit(disc.init)(jax.random.PRNGKey(0)), jax.jit(disc.update)
        for _ in range(300):
            state, _ = update(state, nxt, z, nxt, jnp.ones(256))
        logits, _ = disc.net.apply({"params": state.params}, nxt[:, :2])
        got = float(np.mean(np.argmax(np.asarray(logits), -1) == idx))
        assert want[0] <= got <= want[1], (separation, noise, got)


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
    with pytest.raises(ConfigError, match="--alt-sharing is a DADS field; a DIAYN run has none"):
        preset_config("point-mass-diayn", alt_sharing="batch").validate()
    noisy = preset_config("point-mass-diayn", discriminator_noise=1.0).validate()
    assert noisy.method.discriminator_noise == 1.0
    with pytest.raises(ConfigError, match="--discriminator-noise must be >= 0"):
        preset_config("point-mass-diayn", discriminator_noise=-0.5).validate()
    with pytest.raises(ConfigError, match="--discriminator-noise is a DIAYN field; a DADS run has none"):
        preset_config("point-mass", discriminator_noise=1.0).validate()
    with pytest.raises(ConfigError, match="--discriminator-noise-final is a DIAYN field"):
        preset_config("point-mass", discriminator_noise_final=1.0).validate()
    with pytest.raises(ConfigError, match="--discriminator-noise-final must be >= 0"):
        preset_config("point-mass-diayn", discriminator_noise_final=-1.0).validate()
    with pytest.raises(ConfigError, match="--discriminator-noise-anneal-steps must be >= 1"):
        preset_config("point-mass-diayn", discriminator_noise_final=2.0,
                      discriminator_noise_anneal_steps=0).validate()  # fmt: skip
    delta = preset_config("point-mass-diayn", discriminator_input="delta").validate()
    assert delta.method.discriminator_input == "delta"
    with pytest.raises(ConfigError, match="--discriminator-input must be 'state' or 'delta'"):
        preset_config("point-mass-diayn", discriminator_input="velocity").validate()
    with pytest.raises(ConfigError, match="--discriminator-input is a DIAYN field"):
        preset_config("point-mass", discriminator_input="delta").validate()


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
    r = dads("train", "--preset", "point-mass-diayn", "--run-dir", run, *TINY_DIAYN)
    assert r.returncode == 0, r.stderr[-2000:]
    header = (run / "metrics.csv").read_text().splitlines()[0].split(",")
    assert "discriminator_loss" in header and "dynamics_nll" not in header
    # resumes like a DADS run (in this process: resuming in a subprocess is test_outputs' and
    # test_reliability's, analyze in one test_analyze_compare_dads_and_diayn's)
    ran(capsys, "train", "--resume", run, "--total-env-steps", "500", "--no-progress", in_subprocess=False)
    assert [int(x["iteration"]) for x in read_metrics(run)] == [1, 2, 3, 4]
    # no zero-shot planning: one clear line; analyze still draws traces and the variance
    assert refused(capsys, "DIAYN", "plan", "--run", run, "--goal", "1,1")
    assert refused(capsys, "DIAYN", "evaluate", "--run", run, "--protocol", "paper-goals")
    out = ran(capsys, "analyze", "--run", run, "--steps", "12", "--out", tmp_path / "a", in_subprocess=False)
    assert (tmp_path / "a" / "traces.png").is_file() and (tmp_path / "a" / "skill_variance.png").is_file()
    assert not (tmp_path / "a" / "prediction_error.png").exists()
    assert "coverage_cells" in json.loads(out)


def test_analyze_compare_dads_and_diayn(tmp_path, capsys):
    from dads.cli import main

    runs = [Path(__file__).parents[1] / "pretrained" / "point-mass-dads", tmp_path / "diayn"]
    assert main(["train", "--preset", "point-mass-diayn", "--run-dir", str(runs[1]), *TINY_DIAYN]) == 0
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
    # continuous against discrete skills (fig. 6's DIAYN-d): each run on its own prior's skills
    disc = runs[0].parent / "point-mass-discrete"  # the shipped discrete skills (8)
    mixed = tmp_path / "mixed"  # in-process (the subprocess is the call above)
    assert main(["analyze", "--compare", str(runs[0]), str(disc), "--steps", "10", "--labels", "c,d",
                 "--out", str(mixed)]) == 0  # fmt: skip
    got = json.loads(capsys.readouterr().out)
    assert set(got["final_normalised_std"]) == {"c", "d"}
    assert got["skill_variance_protocol"] == "20 skills x 10 rollouts; 8 skills x 10 rollouts"
    assert (mixed / "traces.png").stat().st_size > 1000


def test_the_discriminator_noise_is_refused_where_there_is_no_discriminator(capsys, tmp_path):
    assert refused(capsys, "--discriminator-noise is a DIAYN field; a DADS run has none", "train",
                   "--discriminator-noise", "1", "--run-dir", tmp_path / "r")  # fmt: skip
    assert refused(capsys, "--discriminator-noise must be >= 0", "train", "--preset", "point-mass-diayn",
                   "--discriminator-noise=-1", "--run-dir", tmp_path / "r")  # fmt: skip
    assert not (tmp_path / "r").exists()
