"""``dads reproduce``: the bootstrap statistics, fig. 7 end to end in a subprocess (every method
in its PNG and CSV; a rerun reuses every run), and refusals. The budgets are cut with
--budget-factor: this checks the pipeline; docs/reproduction.md has the results (every figure at
--scale quick, run by hand: the other figures' pipelines take minutes each)."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import dads, refused

from dads.reproduce import SCALES, reproduce
from dads.statistics import mean_ci


def test_mean_ci_one_seed_is_the_point_and_equal_seeds_have_zero_width():
    m, lo, hi = mean_ci(np.array([[0.3, 0.5]]))
    np.testing.assert_allclose([m, lo, hi], [[0.3, 0.5]] * 3)
    m, lo, hi = mean_ci(np.array([0.7, 0.7, 0.7]))
    assert m == lo == hi == pytest.approx(0.7)


def test_mean_ci_matches_the_normal_interval_on_many_seeds():
    v = np.random.default_rng(0).normal(2.0, 1.0, 400)
    m, lo, hi = mean_ci(v)
    half = 1.96 * v.std() / np.sqrt(len(v))  # the normal approximation, ~0.098
    assert m == pytest.approx(v.mean())
    assert lo < m < hi and (hi - lo) / 2 == pytest.approx(half, rel=0.15)


def test_random_goals_min_distance_filters_the_same_seeded_draws():
    from dads.protocols import goal_set

    plain = goal_set("random-goals")
    np.testing.assert_allclose(plain, np.random.default_rng(2020).uniform(-15, 15, (20, 2)))
    far = goal_set("random-goals", num_random=6, min_distance=5.0)
    assert len(far) == 6 and np.linalg.norm(far, axis=-1).min() >= 5.0
    kept = plain[np.linalg.norm(plain, axis=-1) >= 5.0]
    np.testing.assert_allclose(far, kept[:6])  # the draws in their order, near ones skipped
    assert np.linalg.norm(plain[0]) < 5.0  # the first plain draw is the ill-posed one


def test_fig7_end_to_end_in_a_subprocess(tmp_path):
    out = tmp_path / "fig7"
    # DADS-c and DADS-d given (pretrained/, ~40 s less): the MBRL variants are trained here
    pretrained = Path(__file__).parents[1] / "pretrained"
    cont, disc = pretrained / "point-mass-dads", pretrained / "point-mass-discrete"
    use = ["--use", f"dads={cont}", "--use", f"dads-d={disc}"]
    r = dads("reproduce", "fig7-mbrl", "--scale", "quick", "--seeds", "1", "--budget-factor", "0.01",
             "--goals", "1", *use, "--out", out, timeout=900)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    assert (out / "fig7-mbrl.png").stat().st_size > 10_000 and (out / "summary.md").is_file()
    with open(out / "fig7-mbrl.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["method"] for r in rows] == ["DADS-c", "DADS-d", "rMBRL", "WO-MBRL", "SO-MBRL"]
    assert all(0 < float(r["delta"]) < 5 for r in rows)
    result = json.loads((out / "fig7-mbrl.json").read_text())
    assert len(result["goals"]) == 1 and sum("strong-oracle" in k for k in result["runs"]) == 1
    assert len(result["runs"]) == 5 and SCALES["quick"].goals == 3  # one SO-MBRL run per test goal
    assert result["runs"][str(disc)] == 40_200 and result["runs"][str(cont)] == 40_200  # given runs' steps
    md = (out / "summary.md").read_text()
    assert "| SO-MBRL |" in md and "--budget-factor 0.01 --goals 1 --use dads=" in md
    logs: list[str] = []  # the same command again: every run reused, the cached evaluations
    again = reproduce("fig7-mbrl", "quick", 1, out, budget_factor=0.01, log=logs.append, goals=1,
                      use={"dads": str(cont), "dads-d": str(disc)})  # fmt: skip
    assert sum(m.startswith("reuse ") for m in logs) == 3 and not any(m.startswith("train ") for m in logs)
    assert again["delta"] == result["delta"]


@pytest.mark.parametrize("argv,needle", [
    (["reproduce", "fig7-mbrl", "--seeds", "0"], "--seeds must be >= 1"),
    (["reproduce", "fig7-mbrl", "--budget-factor", "-1"], "--budget-factor"),
    (["reproduce", "fig7-mbrl", "--out", "/proc/x"], "cannot write"),
    (["reproduce", "fig7-mbrl", "--goals", "7"], "--goals must be in 1..6"),
    (["reproduce", "fig7-mbrl", "--use", "mbrl=pretrained/ant-xy"], "METHOD in dads"),
    (["reproduce", "fig7-mbrl", "--use", "dads"], "METHOD=RUN"),
    (["reproduce", "fig7-mbrl", "--use", "dads=/nonexistent"], "not a dads run directory"),
])  # fmt: skip
def test_reproduce_refusals(argv, needle, capsys):
    assert refused(capsys, needle, *argv)


def test_cached_evaluations_are_redone_once_the_run_has_a_newer_checkpoint(tmp_path, monkeypatch):
    import shutil

    import dads.protocols
    from dads.reproduce import Reproduction

    calls = []

    def fake(run, protocol, out, *args, **kwargs):  # stands in for the planner's episodes
        calls.append(protocol)
        out.mkdir(parents=True, exist_ok=True)
        (out / "episodes.csv").write_text(f"delta\n{len(calls)}\n")

    monkeypatch.setattr(dads.protocols, "evaluate_protocol", fake)
    monkeypatch.setattr("dads.runs.load_run", lambda path: None)
    run = tmp_path / "runs" / "dads-s0"
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "ckpt_000010.npz").write_bytes(b"x")
    r = Reproduction("fig7-mbrl", "quick", 1, tmp_path)
    assert r.evaluate(run, "random-goals", ("dense",), 0.4) == [{"delta": 1}]
    assert r.evaluate(run, "random-goals", ("dense",), 0.4) == [{"delta": 1}] and len(calls) == 1  # cached
    shutil.copy(run / "checkpoints" / "ckpt_000010.npz", run / "checkpoints" / "ckpt_000020.npz")
    assert r.evaluate(run, "random-goals", ("dense",), 0.4) == [{"delta": 2}] and len(calls) == 2  # anew


def test_use_stands_a_given_run_in_for_seed_0(tmp_path):
    from dads.reproduce import Reproduction

    given = Path(__file__).parents[1] / "pretrained" / "point-mass-dads"
    logs: list[str] = []
    r = Reproduction("fig5-skill-space", "quick", 2, tmp_path, log=logs.append, use={"dads": str(given)})
    assert r.skills("dads", 0) == given and logs[0].startswith("use ")
    assert r.trained[str(given)] == {"env_steps": 40_200, "given": True}  # its model's
    assert not (tmp_path / "runs").exists()  # nothing trained


def test_paper_scale_keeps_checkpoints_along_its_long_runs(tmp_path):
    """--scale paper: the Ant skills, GCRL (2M steps) and MBRL runs keep checkpoints along the way
    for `dads evaluate --along`; --scale quick keeps none (its runs take minutes)."""
    from dads.reproduce import Reproduction

    kept = {}
    for scale in ("paper", "quick"):
        r = Reproduction("fig8-gcrl", scale, 1, tmp_path / scale)
        configs = []
        r._finish = configs.append  # the configs the runs would train with, nothing trained
        r.skills("dads", 0), r.gcrl("dense", 0), r.mbrl("weak-oracle", 0)
        kept[scale] = [(c.algorithm, c.total_env_steps, c.keep_every) for c in configs]
    want = [("dads", 2_002_000, 500_000), ("gcrl", 2_000_000, 250_000), ("mbrl", 150_000, 25_000)]
    assert kept["paper"] == want
    assert [k for *_, k in kept["quick"]] == [0, 0, 0]


def test_paper_scale_gcrl_stops_when_flat_for_half_a_million_steps(tmp_path):
    """--scale paper: GCRL trains to 2M steps or until flat for 0.5M (the issue's rule); a run
    resumed by it gets the rule too (``train_to_budget`` carries it), the other runs never."""
    from dads.reproduce import Reproduction

    got = {}
    for scale in ("paper", "quick"):
        r = Reproduction("fig8-gcrl", scale, 1, tmp_path / scale)
        configs = []
        r._finish = configs.append
        r.gcrl("dense", 0), r.gcrl("sparse", 0), r.skills("dads", 0), r.mbrl("weak-oracle", 0)
        got[scale] = [c.stop_when_flat for c in configs]
        assert all(c.validate() for c in configs)
    assert got == {"paper": [500_000, 500_000, 0, 0], "quick": [0, 0, 0, 0]}


def test_paper_scale_budgets_per_mbrl_variant_and_the_discrete_diayn_runs(tmp_path):
    """--scale paper: rMBRL 300k steps, the planner variants 150k; DIAYN-d is DIAYN with D = 20
    discrete skills on the DIAYN schedule (quick: D = 8 on the point-mass)."""
    from dads.reproduce import Reproduction

    got = {}
    for scale in ("paper", "quick"):
        r = Reproduction("fig7-mbrl", scale, 1, tmp_path / scale)
        configs = []
        r._finish = configs.append
        for variant in ("random", "weak-oracle", "strong-oracle"):
            r.mbrl(variant, 0, "1,1" if variant == "strong-oracle" else "")
        r.skills("diayn-d", 0), r.skills("diayn", 0)
        got[scale] = configs
    assert [c.total_env_steps for c in got["paper"][:3]] == [300_000, 150_000, 150_000]
    assert [c.total_env_steps for c in got["quick"][:3]] == [3_000] * 3
    for scale, dim in (("paper", 20), ("quick", 8)):
        disc, cont = got[scale][3:]
        assert (disc.algorithm, disc.skill_type, disc.skill_dim) == ("diayn", "discrete", dim)
        assert (cont.algorithm, cont.skill_type) == ("diayn", "continuous")
        same = {k: v for k, v in disc.__dict__.items() if k not in ("skill_type", "skill_dim", "run_dir")}
        assert same == {k: v for k, v in cont.__dict__.items() if k in same}  # only the prior differs


def _stub_figure(monkeypatch, r):
    """Stand-ins for training, evaluation and plots: what a figure asks for is recorded."""
    from types import SimpleNamespace

    from dads.skills import SkillPrior

    asked = {"mbrl": [], "skills": [], "variance": []}
    dims = {}  # a continuous run's skill dimension, as its overrides set it (the presets': 2)

    def skills(method, seed, **over):
        asked["skills"].append(method)
        path = Path(f"/runs/{method}{'-noxy' if over.get('xy_prior') is False else ''}")
        dims[path] = over.get("skill_dim", 2)
        return path

    def mbrl(variant, seed, goal=""):
        asked["mbrl"].append((variant, goal))
        return Path(f"/runs/mbrl-{variant}-{goal}")

    def load_run(path):
        discrete = Path(path).name in ("dads-d", "diayn-d")  # the runs skills() names
        prior = SkillPrior("discrete", 5) if discrete else SkillPrior("continuous", dims.get(Path(path), 2))
        return SimpleNamespace(models=SimpleNamespace(prior=prior))

    def variance(run, skills, repeats, steps, seed):
        asked["variance"].append(skills.copy())
        return np.ones(steps + 1)

    monkeypatch.setattr(r, "skills", skills)
    monkeypatch.setattr(r, "mbrl", mbrl)
    monkeypatch.setattr(r, "evaluate", lambda *a, **k: [{"delta": 0.5}])
    monkeypatch.setattr(r, "write", lambda result, table, rows: {"result": result, "table": table})
    monkeypatch.setattr("dads.runs.load_run", load_run)
    monkeypatch.setattr("dads.analysis.skill_variance", variance)
    monkeypatch.setattr("dads.metrics.read_metrics", lambda run: [{"env_steps": 1, "eval_delta": 0.5}])
    monkeypatch.setattr("dads.plots.plot_bars_and_curve", lambda *a, **k: None)
    monkeypatch.setattr("dads.plots.plot_bands", lambda *a, **k: None)
    return asked


@pytest.mark.parametrize("scale,so_runs", [("paper", 2), ("quick", 3)])
def test_fig7_trains_so_mbrl_on_the_scales_first_goals_only(tmp_path, monkeypatch, scale, so_runs):
    from dads.reproduce import RUNNERS, Reproduction

    r = Reproduction("fig7-mbrl", scale, 1, tmp_path)
    asked = _stub_figure(monkeypatch, r)
    out = RUNNERS["fig7-mbrl"](r)
    so = [g for v, g in asked["mbrl"] if v == "strong-oracle"]
    assert len(so) == so_runs and len(out["result"]["goals"]) == r.scale.goals  # every goal tested
    assert len(set(so)) == so_runs  # one run per goal


def test_fig6_measures_discrete_diayn_on_each_of_its_skills(tmp_path, monkeypatch):
    from dads.reproduce import RUNNERS, Reproduction

    r = Reproduction("fig6-variance", "quick", 1, tmp_path)
    asked = _stub_figure(monkeypatch, r)
    out = RUNNERS["fig6-variance"](r)
    assert asked["skills"] == ["dads", "diayn", "diayn-d", "dads", "diayn"]
    shapes = [v.shape for v in asked["variance"]]
    assert shapes == [(20, 2), (20, 2), (5, 5), (20, 2), (20, 2)]  # DIAYN-d: each one-hot skill
    np.testing.assert_array_equal(asked["variance"][2], np.eye(5))
    assert "DIAYN-d (x-y prior, discrete skills)" in out["result"]["final_normalised_std"]


def test_fig6_on_the_ant_learns_three_dimensional_skills_without_the_prior(tmp_path, monkeypatch):
    """The paper's appendix: D = 3 for the Ant learnt without the x-y prior (full observation),
    D = 2 with it; the no-prior arms are measured on 20 seeded 3-D skills, the draws of
    ``variance_skills`` (``dads analyze --compare``'s)."""
    from dads.analysis import variance_skills
    from dads.reproduce import RUNNERS, Reproduction
    from dads.skills import SkillPrior

    r = Reproduction("fig6-variance", "paper", 1, tmp_path)
    asked = _stub_figure(monkeypatch, r)
    RUNNERS["fig6-variance"](r)
    assert [v.shape for v in asked["variance"]] == [(20, 2), (20, 2), (5, 5), (20, 3), (20, 3)]
    np.testing.assert_array_equal(asked["variance"][3], variance_skills(SkillPrior("continuous", 3), 0))
    before = np.random.default_rng(0).uniform(-1, 1, (20, 2)).astype(np.float32)  # the 2-D draws as they were
    np.testing.assert_array_equal(asked["variance"][0], before)


def test_paper_scale_skills_runs_share_the_shipped_schedule(tmp_path, monkeypatch):
    """--scale paper, fig. 6's five skills runs: those with the x-y prior on pretrained/ant-xy's
    schedule (256 wide, 2,002,000 env steps), DADS with its L = 500 shared pool; those without it
    on the paper's on-policy schedule (512 wide) for as many steps, DADS with the released
    per-transition L = 100 (a shared pool needs the prior); each config valid."""
    from dads.reproduce import RUNNERS, Reproduction

    r = Reproduction("fig6-variance", "paper", 1, tmp_path)
    _stub_figure(monkeypatch, r)
    monkeypatch.setattr(r, "skills", Reproduction.skills.__get__(r))  # the real configs
    configs = []
    monkeypatch.setattr(r, "_finish", lambda cfg: configs.append(cfg.validate()) or Path(cfg.run_dir))
    RUNNERS["fig6-variance"](r)
    got = [(c.algorithm, c.skill_type, c.skill_dim, c.xy_prior, c.hidden, c.on_policy, c.total_env_steps)
           for c in configs]  # fmt: skip
    kinds = [("dads", "continuous", 2, True, 256, False), ("diayn", "continuous", 2, True, 256, False),
             ("diayn", "discrete", 20, True, 256, False), ("dads", "continuous", 3, False, 512, True),
             ("diayn", "continuous", 3, False, 512, True)]  # D = 3 without the prior: the paper's appendix
    assert got == [(*k, 2_002_000) for k in kinds]
    assert (configs[0].method.alt_sharing, configs[0].method.num_alt_skills) == ("batch", 500)
    assert (configs[3].method.alt_sharing, configs[3].method.num_alt_skills) == ("per-transition", 100)


def test_paper_hours_follow_from_the_budgets_and_throughputs():
    """By hand: fig8-gcrl = one 2,002,000-step skills run at 370 steps/s + GCRL dense and sparse,
    2M steps each at 300; fig7 = two skills runs + rMBRL 300k at 200 + WO 150k and 2 SO 150k at 60;
    fig6 = three skills runs at 370 + DADS and DIAYN without the prior (on-policy) at 920."""
    from dads.reproduce import HOURS, paper_hours

    assert paper_hours("fig8-gcrl") == pytest.approx((2.002e6 / 370 + 4e6 / 300) / 3600)
    assert paper_hours("fig7-mbrl") == pytest.approx((4.004e6 / 370 + 3e5 / 200 + 4.5e5 / 60) / 3600)
    assert paper_hours("fig8-hierarchical") == pytest.approx((6.006e6 / 370 + 3 * 6 * 2e5 / 600) / 3600)
    assert paper_hours("fig6-variance") == pytest.approx((3 * 2.002e6 / 370 + 2 * 2.002e6 / 920) / 3600)
    assert HOURS["fig6-variance"] == 5.7


def test_fig8_gcrl_reports_delta_inside_and_outside_the_gcrl_training_box(tmp_path, monkeypatch):
    """quick scale: GCRL's box is [-3, 3]^2 (10 m x 0.3), the sweep 1.5..9 m; inside = the
    distances <= 3 m, by hand from stubbed episode rows (GCRL's Delta = distance / 10, DADS's 0.2)."""
    from dads.reproduce import RUNNERS, Reproduction

    r = Reproduction("fig8-gcrl", "quick", 1, tmp_path)
    _stub_figure(monkeypatch, r)
    monkeypatch.setattr(r, "gcrl", lambda reward, seed: Path(f"/runs/gcrl-{reward}"))
    distances = [1.5, 3.0, 4.5, 6.0, 7.5, 9.0]

    def evaluate(run_dir, protocol, rewards, scale):
        delta = (lambda d: d / 10) if "gcrl" in str(run_dir) else (lambda d: 0.2)
        return [{"reward": w, "goal_distance": d, "delta": delta(d)} for w in rewards for d in distances]

    monkeypatch.setattr(r, "evaluate", evaluate)
    monkeypatch.setattr(r, "write", lambda result, table, rows: {"result": result, "rows": rows})
    out = RUNNERS["fig8-gcrl"](r)
    split = out["result"]["inside_vs_outside_box"]
    assert split["GCRL-dense"]["inside"]["mean"] == pytest.approx((0.15 + 0.3) / 2)
    assert split["GCRL-sparse"]["outside"]["mean"] == pytest.approx((0.45 + 0.6 + 0.75 + 0.9) / 4)
    dads_split = split["DADS-dense"]
    assert dads_split["inside"]["mean"] == dads_split["outside"]["mean"] == pytest.approx(0.2)
    assert f"| GCRL-dense | {(0.15 + 0.3) / 2:.2f} | {(0.45 + 0.6 + 0.75 + 0.9) / 4:.2f} |" in out["rows"]
