"""``dads reproduce FIGURE``: one command per figure of the paper's experiments.

Each figure trains what is missing under ``OUT/runs/`` (a finished run is reused, an interrupted
one resumed from its checkpoint), evaluates every method with the same protocol, goals, episode
length and seeds, and writes ``OUT/FIGURE.png``, the CSV behind it, ``OUT/FIGURE.json`` and a
short ``OUT/summary.md``. Statistics over training seeds: the mean and a 95% bootstrap confidence
interval (``scipy.stats.bootstrap``, percentile method, 2,000 resamples), drawn as bands or error
bars; below ``MIN_CI_SEEDS`` (3) seeds no interval (JSON null, no band, none in summary.md, which
says so): over 1 seed it would be the point itself, over 2 the min-max.

Figures (the paper's numbering):

- ``fig5-skill-space``: x-y traces of DADS skills, discrete (D skills) and continuous (2-D), and
  the orientation heatmap of the continuous skills; coverage per seed.
- ``fig6-variance``: skill variance (normalised std of x-y over repeated rollouts of a skill)
  against time for DADS and DIAYN, with and without the x-y prior, and DIAYN with discrete
  skills (``diayn-d``, the DIAYN paper's prior) with the x-y prior.
- ``fig7-mbrl``: Delta on the random-goals test set (dense reward) for MPPI on DADS skills
  (continuous DADS-c, discrete DADS-d) and the MBRL variants rMBRL, WO-MBRL and SO-MBRL (one
  SO-MBRL run per test goal, tested on it; at ``--scale paper`` on the first 2 goals); right
  panel: SO-MBRL's Delta against its training steps, with DADS-c's zero-shot Delta.
- ``fig8-hierarchical``: Delta against meta-training steps of meta-controllers on frozen DADS,
  DIAYN and DIAYN-d skills (one per goal), with zero-shot MPPI on the DADS skills.
- ``fig8-gcrl``: Delta against the goal distance (the distance-sweep protocol) for GCRL dense and
  sparse and MPPI on DADS skills with dense and sparse rewards.

Scales: ``quick`` is the point-mass (goals scaled into its arena; minutes on 2 cores), ``paper``
is Ant with the budgets in ``SCALES`` (hours to days on a CPU; ``HOURS`` gives our estimates from
measured throughputs). ``budget_factor`` multiplies every training budget (smoke tests).
"""

from __future__ import annotations

import csv
import io
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from dads.config import ConfigError, TrainConfig, preset_config
from dads.jsonio import dumps, finite
from dads.methods.gcrl import gcrl_config
from dads.methods.hierarchical import hierarchical_config
from dads.methods.mbrl import mbrl_config
from dads.safe_io import MAX_FIGURE_BYTES, read_bytes, write_bytes, write_csv, write_text
from dads.statistics import MIN_CI_SEEDS
from dads.statistics import mean_ci as _mean_ci

FIGURES = ("fig5-skill-space", "fig6-variance", "fig7-mbrl", "fig8-hierarchical", "fig8-gcrl")
FIG7_MIN_DISTANCE = 5.0
"""fig. 7's test goals: the seeded random-goals draws at least 5 m (before scaling) from the start,
the near end of the paper's distance sweep (the first plain draw is 1 m away: its Delta, divided by
||g||, would dominate a mean over a few goals)."""
USABLE = ("dads", "dads-d", "diayn", "diayn-d", "dads-noxy", "diayn-noxy")
"""Skills runs ``--use METHOD=RUN`` can supply for seed 0 instead of training them."""


@dataclass(frozen=True)
class Scale:
    """Budgets and evaluation settings of a reproduction scale."""

    env: str
    presets: dict[str, str]
    """Skills runs: method -> preset (dads, dads-d, diayn, diayn-d: DIAYN with discrete skills)."""
    skills_steps: int
    mbrl_steps: dict[str, int]
    """Env steps per MBRL run, by variant (random, weak-oracle, strong-oracle)."""
    gcrl_steps: int
    meta_steps: int
    goals: int
    """Test goals of fig. 7 (random-goals draws) and of fig. 8 left (the paper's, first ``goals``)."""
    goal_scale: float
    """Multiplies the random-goals and paper-goals test sets (1 on Ant)."""
    so_goals: int | None
    """fig. 7: SO-MBRL (one run per goal) trains on the first ``so_goals`` test goals (None: all)."""
    meta_goal_scale: float
    """Multiplies the paper's goals for the meta-controllers of fig. 8 left."""
    sweep_scale: float
    """Multiplies the distance sweep's 5..30 m (and GCRL's [-10, 10]^2 training box)."""
    eval_steps: int
    """Episode length of every evaluation (the paper: 200)."""
    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Per method config overrides (the point-mass planners are made cheaper)."""
    skills_overrides: dict[str, Any] = field(default_factory=dict)
    """Config overrides of every skills run (DADS, DADS-d, DIAYN, DIAYN-d alike), so that all of
    them share one schedule and network width."""
    keep_every: dict[str, int] = field(default_factory=dict)
    """``--keep-every`` of the skills, gcrl and mbrl runs (0 or absent: none), so that a long run
    can be evaluated along the way (``dads evaluate --run RUN --along``)."""
    no_prior_skill_dim: int | None = None
    """The skill dimension of fig. 6's runs without the x-y prior (None: the preset's). The paper's
    appendix: D = 3 for the Ant learnt without the x-y prior (its full observation), D = 2 with it."""
    no_prior_presets: dict[str, str] = field(default_factory=dict)
    """fig. 6's runs without the x-y prior: method -> preset, trained as the preset says (without
    ``skills_overrides``); a method not named here: its ``presets`` one."""


SCALES = {
    "quick": Scale(
        env="point-mass", presets={"dads": "point-mass", "dads-d": "point-mass-discrete",
                                   "diayn": "point-mass-diayn", "diayn-d": "point-mass-diayn-discrete"},
        skills_steps=40_000, mbrl_steps=dict.fromkeys(("random", "weak-oracle", "strong-oracle"), 3_000),
        gcrl_steps=30_000, meta_steps=10_000, goals=3, goal_scale=0.4, so_goals=None, meta_goal_scale=0.6,
        sweep_scale=0.3, eval_steps=100,
        overrides={"mbrl": dict(plan_candidates=32, goal_range=6.0), "gcrl": dict(goal_range=3.0)},
    ),
    "paper": Scale(
        env="ant", presets={"dads": "ant-xy-fast", "dads-d": "ant-xy-discrete-offpolicy",
                            "diayn": "ant-xy-diayn-offpolicy", "diayn-d": "ant-xy-diayn-discrete-offpolicy"},
        skills_steps=2_002_000, skills_overrides={"hidden": 256},
        mbrl_steps={"random": 300_000, "weak-oracle": 150_000, "strong-oracle": 150_000},
        gcrl_steps=2_000_000, meta_steps=200_000, goals=6, goal_scale=1.0, so_goals=2, meta_goal_scale=1.0,
        sweep_scale=1.0, eval_steps=200,
        keep_every={"skills": 500_000, "gcrl": 250_000, "mbrl": 25_000},
        overrides={"gcrl": dict(stop_when_flat=500_000)}, no_prior_skill_dim=3,
        no_prior_presets={"dads": "ant-xy-onpolicy", "diayn": "ant-xy-diayn-onpolicy"},
    ),
}  # fmt: skip
"""``paper``: the schedule of pretrained/ant-xy (``ant-xy-fast``: 256-wide networks, 2,002,000 env
steps; the paper trained longer) for every skills run with the x-y prior (DADS-d and the DIAYN runs
at hidden 256); fig. 6's runs without it (D = 3) take the paper's on-policy schedule
(``ant-xy-onpolicy``, 512 wide, and DIAYN's ``ant-xy-diayn-onpolicy``) for as many env steps: without
the prior off-policy DADS recomputes its rewards through the full-state skill dynamics for every SAC
batch, at a fifth of the on-policy throughput (bench/schedule_throughput.py); the
paper's 200k meta-controller steps per goal; MBRL and GCRL budgets are ours (the paper gives
none): rMBRL 300k random steps (cheap to collect), the planner variants 150k (they collect at ~60
env steps/s), SO-MBRL on 2 of the 6 test goals (one run per goal); GCRL 2M steps or until its
training-time Delta has been flat for 0.5M (``--stop-when-flat``)."""

THROUGHPUT = {"skills": 370, "skills-no-prior": 920, "gcrl": 300, "meta": 600, "mbrl-random": 200,
              "mbrl-planner": 60}  # fmt: skip
"""Env steps per second of each kind of paper-scale run on 2 CPU cores, measured
(docs/reproduction.md): DADS/DIAYN Ant skills on the 256-wide schedule ~370 (DIAYN-d 372, DADS with
L = 500 468: medians of metrics.csv's env_steps_per_s, three runs sharing the cores; the 512-wide
pretrained/ant-xy-diayn-1.5m made ~230: 1.5M steps in 6,564 s), the no-prior arms of fig. 6 on the
paper's on-policy schedule ~920 (DADS, 512 wide, D = 3: median of its metrics.csv beside the DIAYN
arm, which made ~1,310; off-policy DADS without the prior, its rewards recomputed per SAC batch
through the full-state skill dynamics, makes a fifth of it: bench/schedule_throughput.py),
GCRL ~300 (SAC on Ant at DADS's update ratio, without the skill model), meta-controllers ~600,
rMBRL ~200 (random actions plus the ensemble's fits), the MBRL planner variants ~60 (K = 64,
R = 2, member-grouped rollouts)."""
SKILLS_RUNS = {
    "fig5-skill-space": 2, "fig6-variance": 5, "fig7-mbrl": 2, "fig8-hierarchical": 3, "fig8-gcrl": 1,
}  # fmt: skip
"""Skills runs one seed of a figure trains (fig. 6: DADS, DIAYN, DIAYN-d with the x-y prior, DADS
and DIAYN without it; fig. 8 left: DADS, DIAYN, DIAYN-d)."""
NO_PRIOR_RUNS = {"fig6-variance": 2}
"""Of those, the runs without the x-y prior (DADS and DIAYN, the on-policy schedule), at
``THROUGHPUT["skills-no-prior"]`` (DADS's, the slower)."""


def paper_hours(figure: str) -> float:
    """Training hours of one seed of ``figure`` at ``--scale paper`` on 2 CPU cores, from the
    scale's budgets and ``THROUGHPUT`` (evaluations not counted)."""
    s, t = SCALES["paper"], THROUGHPUT
    no_prior = NO_PRIOR_RUNS.get(figure, 0)
    seconds = ((SKILLS_RUNS[figure] - no_prior) * s.skills_steps / t["skills"]
               + no_prior * s.skills_steps / t["skills-no-prior"])  # fmt: skip
    if figure == "fig7-mbrl":
        planner = s.mbrl_steps["weak-oracle"] + (s.so_goals or s.goals) * s.mbrl_steps["strong-oracle"]
        seconds += s.mbrl_steps["random"] / t["mbrl-random"] + planner / t["mbrl-planner"]
    elif figure == "fig8-hierarchical":  # one meta-controller per skills run and goal
        seconds += SKILLS_RUNS[figure] * s.goals * s.meta_steps / t["meta"]
    elif figure == "fig8-gcrl":  # dense and sparse
        seconds += 2 * s.gcrl_steps / t["gcrl"]
    return seconds / 3600


HOURS = {figure: round(paper_hours(figure), 1) for figure in FIGURES}
"""``paper_hours`` of each figure, as ``dads reproduce --help`` shows them."""


class Reproduction:
    """One figure's runs, evaluations and outputs under ``out``."""

    def __init__(self, figure: str, scale: str, seeds: int, out: Path, budget_factor: float = 1.0,
                 log: Callable[[str], None] = print, goals: int | None = None,
                 use: dict[str, str] | None = None):  # fmt: skip
        if figure not in FIGURES:
            raise ConfigError(f"unknown figure {figure!r}; choose one of {', '.join(FIGURES)}")
        if scale not in SCALES:
            raise ConfigError(f"--scale must be 'quick' or 'paper', got {scale!r}")
        if seeds < 1:
            raise ConfigError(f"--seeds must be >= 1, got {seeds}")
        if not budget_factor > 0:
            raise ConfigError(f"--budget-factor must be > 0, got {budget_factor}")
        if goals is not None and not 1 <= goals <= 6:
            raise ConfigError(f"--goals must be in 1..6, got {goals}")
        self.figure, self.scale_name, self.scale = figure, scale, SCALES[scale]
        if goals is not None:
            self.scale = replace(self.scale, goals=goals)
        self.seeds, self.out, self.factor, self.log = tuple(range(seeds)), Path(out), budget_factor, log
        self.trained: dict[str, dict] = {}
        self.use = {k: Path(v) for k, v in (use or {}).items()}
        bad = sorted(set(self.use) - set(USABLE))
        if bad:
            raise ConfigError(f"--use takes METHOD=RUN with METHOD in {', '.join(USABLE)}, got {bad[0]!r}")
        for method, path in self.use.items():
            if not (path / "config.json").is_file():
                raise ConfigError(f"--use {method}={path}: not a dads run directory (no config.json)")

    # ---- runs ---------------------------------------------------------------------------------
    def _budget(self, steps: int) -> int:
        return max(int(steps * self.factor), 1)

    def _finish(self, cfg: TrainConfig) -> Path:
        """Train ``cfg`` unless its run is finished; resume it when it has a checkpoint."""
        from dads.trainer import run_state, train_to_budget

        run_dir = Path(cfg.run_dir)
        state = run_state(cfg)
        if state == "new":
            self.log(f"train  {run_dir} ({cfg.algorithm}, {cfg.total_env_steps} env steps)")
        else:
            self.log(f"{'reuse ' if state == 'finished' else 'resume'} {run_dir}")
        _, self.trained[str(run_dir)] = train_to_budget(cfg)
        return run_dir

    def _cap(self, values: dict) -> dict:
        """A cut budget (``budget_factor`` < 1) also cuts the initial random phase (to half the
        budget) and the steps per iteration (to the rest), so that it stays a budget."""
        total = values["total_env_steps"]
        values["initial_collect_steps"] = min(values["initial_collect_steps"], total // 2)
        rest = total - values["initial_collect_steps"]
        values["collect_steps"] = max(min(values["collect_steps"], rest), values["num_envs"])
        return values

    def skills(self, method: str, seed: int, **overrides) -> Path:
        """A skills run (dads, dads-d, diayn; ``overrides`` e.g. xy_prior=False)."""
        s = self.scale
        name = method + ("-noxy" if overrides.get("xy_prior") is False else "")
        if seed == 0 and name in self.use:  # a given run (e.g. pretrained/ant-xy) instead of training
            from dads.runs import load_run

            path = self.use[name]
            self.log(f"use    {path} as {name}, seed 0")
            steps = int(load_run(path).meta["env_steps"])  # of the checkpoint that will be planned with
            self.trained[str(path)] = {"env_steps": steps, "given": True}
            return path
        if overrides.get("xy_prior") is False and method in s.no_prior_presets:  # fig. 6 without the prior
            base = preset_config(s.no_prior_presets[method]).flat()
        else:
            base = preset_config(s.presets[method], **s.skills_overrides).flat()
        values = self._cap({**base, "seed": seed,
                            "progress": False,
                            "total_env_steps": self._budget(s.skills_steps),
                            "keep_every": s.keep_every.get("skills", 0),
                            "run_dir": str(self.out / "runs" / f"{name}-s{seed}"), **overrides})  # fmt: skip
        return self._finish(TrainConfig.from_dict(values))

    def mbrl(self, variant: str, seed: int, goal: str = "") -> Path:
        s = self.scale
        tag = f"-g{goal.replace(',', '_')}" if goal else ""
        run_dir = self.out / "runs" / f"mbrl-{variant}{tag}-s{seed}"
        values = {**mbrl_config(s.env, variant, goal).flat(), **s.overrides.get("mbrl", {}), "seed": seed,
                  "total_env_steps": self._budget(s.mbrl_steps[variant]), "run_dir": str(run_dir),
                  "keep_every": s.keep_every.get("mbrl", 0), "progress": False}  # fmt: skip
        values = self._cap(values)
        if variant == "strong-oracle":  # its learning curve (fig. 7 right): ~10 evaluations on its goal
            rest = values["total_env_steps"] - values["initial_collect_steps"]
            iterations = rest // values["collect_steps"]
            values["eval_every"] = max(1, iterations // 10)
        return self._finish(TrainConfig.from_dict(values))

    def gcrl(self, reward: str, seed: int) -> Path:
        s = self.scale
        values = {**gcrl_config(s.env, reward).flat(), **s.overrides.get("gcrl", {}), "seed": seed,
                  "total_env_steps": self._budget(s.gcrl_steps), "progress": False,
                  "keep_every": s.keep_every.get("gcrl", 0),
                  "run_dir": str(self.out / "runs" / f"gcrl-{reward}-s{seed}")}  # fmt: skip
        return self._finish(TrainConfig.from_dict(self._cap(values)))

    def meta(self, skills_run: Path, goal: np.ndarray, name: str) -> Path:
        g = f"{goal[0]:g},{goal[1]:g}"
        cfg = hierarchical_config(skills_run, g, total_env_steps=self._budget(self.scale.meta_steps),
                                  run_dir=str(self.out / "runs" / name), progress=False)  # fmt: skip
        return self._finish(TrainConfig.from_dict(self._cap(cfg.flat())))

    # ---- evaluation ---------------------------------------------------------------------------
    def evaluate(self, run_dir: Path, protocol: str, rewards: tuple[str, ...], goals_scale: float,
                 num_random: int = 20, min_distance: float = 0.0) -> list[dict]:  # fmt: skip
        """The protocol's episode rows (one evaluation seed per run: the seeds are the runs'),
        cached in OUT/eval/<run name>/<protocol>/ (never inside a given run, e.g. pretrained/)."""
        from dads.protocols import evaluate_protocol
        from dads.runs import load_run, model_file

        out = self.out / "eval" / Path(run_dir).name / protocol
        newest = model_file(run_dir)  # what load_run plans with: a run trained further is evaluated anew
        key = {"rewards": list(rewards), "scale": goals_scale, "steps": self.scale.eval_steps,
               "num_random": num_random, "min_distance": min_distance,
               "model": f"{newest.name}@{newest.stat().st_mtime_ns}" if newest else None}  # fmt: skip
        cache = out / "request.json"
        fresh = cache.is_file() and json.loads(cache.read_text()) == key and (out / "episodes.csv").is_file()
        if not fresh:
            evaluate_protocol(load_run(run_dir), protocol, out, rewards, (0,), self.scale.eval_steps,
                              goals_scale, num_random=num_random, min_distance=min_distance)  # fmt: skip
            write_text(cache, dumps(key))
        with open(out / "episodes.csv", newline="") as f:
            return [{k: _num(v) for k, v in r.items()} for r in csv.DictReader(f)]

    # ---- outputs ------------------------------------------------------------------------------
    def write(self, result: dict, table: list[dict], markdown_rows: list[str]) -> dict:
        self.out.mkdir(parents=True, exist_ok=True)
        write_csv(self.out / f"{self.figure}.csv", list(table[0]), table)
        steps = {k: v.get("env_steps") for k, v in self.trained.items()}
        given = [k for k, v in self.trained.items() if v.get("given")]
        seconds = sum(v.get("seconds", 0.0) for v in self.trained.values())
        full = {"figure": self.figure, "scale": self.scale_name, "env": self.scale.env,
                "seeds": list(self.seeds), "budget_factor": self.factor, "runs": steps,
                "training_seconds_this_call": seconds, **result}  # fmt: skip
        write_text(self.out / f"{self.figure}.json", dumps(full, indent=2, default=float))
        title = f"# {self.figure} ({self.scale_name} scale, {self.scale.env}, {len(self.seeds)} seed(s))"
        if len(self.seeds) >= MIN_CI_SEEDS:
            stats = "Mean over training seeds [95% bootstrap CI]."
        else:
            stats = (f"Mean over training seeds; no confidence interval with {len(self.seeds)} seed(s) "
                     f"(one is shown from {MIN_CI_SEEDS} seeds: a bootstrap over 1 seed is the point "
                     "itself, over 2 their min-max).")  # fmt: skip
        runs = ", ".join(f"{Path(k).name} {v}" for k, v in steps.items())
        lines = [title, "",
                 f"Command: `dads reproduce {self.figure} --scale {self.scale_name} --seeds {len(self.seeds)}"
                 + (f" --budget-factor {self.factor:g}" if self.factor != 1 else "")
                 + (f" --goals {self.scale.goals}" if self.scale != SCALES[self.scale_name] else "")
                 + "".join(f" --use {k}={v}" for k, v in self.use.items()) + "`", "",
                 f"Figure: `{self.figure}.png`; data: `{self.figure}.csv`, `{self.figure}.json`. "
                 + stats, "", *markdown_rows, "",
                 f"Runs ({len(steps)}), env steps each: {runs}", ""]  # fmt: skip
        if given:
            lines += [f"Given with --use (not trained here): {', '.join(given)}", ""]
        write_text(self.out / "summary.md", "\n".join(lines))
        return finite(full)  # what the JSON holds: no interval is null there and here


def mean_ci(values) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``dads.statistics.mean_ci`` with no interval (NaN bounds) below ``MIN_CI_SEEDS`` seeds."""
    return _mean_ci(values, min_seeds=MIN_CI_SEEDS)


def _num(v: str):
    try:
        return float(v)
    except ValueError:
        return v


def _fmt(m, lo, hi, digits: int = 3) -> str:
    if lo is None or hi is None or not (np.isfinite(float(lo)) and np.isfinite(float(hi))):
        return f"{float(m):.{digits}f}"  # below MIN_CI_SEEDS seeds: no interval (summary.md says so)
    return f"{float(m):.{digits}f} [{float(lo):.{digits}f}, {float(hi):.{digits}f}]"


def _seed_means(rows: list[dict], **match) -> float:
    sel = [r["delta"] for r in rows if all(r[k] == v for k, v in match.items())]
    return float(np.mean(sel))


# ---- the figures ---------------------------------------------------------------------------------
def fig5(r: Reproduction) -> dict:
    from dads.analysis import analyze, rollout_skills
    from dads.plots import plot_traces_side_by_side
    from dads.runs import load_run

    table, cells = [], {"dads": [], "dads-d": []}
    for seed in r.seeds:
        for method in ("dads", "dads-d"):
            run_dir = r.skills(method, seed)
            res = analyze(load_run(run_dir), run_dir / "analysis", r.scale.eval_steps, seed=0)
            cells[method].append(res["coverage_cells"])
            table.append({"method": method, "seed": seed, "coverage_cells": res["coverage_cells"],
                          "final_normalised_std": res["final_normalised_std"]})  # fmt: skip
    panels = []
    for method, title in (("dads-d", "discrete skills"), ("dads", "continuous skills")):
        run = load_run(r.out / "runs" / f"{method}-s0")
        z = run.models.prior.grid(25)
        tr, al = rollout_skills(run, z, r.scale.eval_steps, 0)
        panels.append((tr, al, title, z))
    plot_traces_side_by_side(panels, list(run.models.spec.xy_dims), None, r.out / f"{r.figure}.png")
    write_bytes(r.out / "orientation.png",
                read_bytes(r.out / "runs" / "dads-s0" / "analysis" / "orientation.png", MAX_FIGURE_BYTES))
    result = {k: dict(zip(("mean", "lo", "hi"), map(float, mean_ci(np.array(v))), strict=True))
              for k, v in cells.items()}  # fmt: skip
    rows = ["| skills | coverage (1x1 cells; 48 rollouts: 48 continuous skills, or each discrete skill "
            "several times) |", "|---|---|"]  # fmt: skip
    rows += [f"| {k} | {_fmt(*mean_ci(np.array(v)))} |" for k, v in cells.items()]
    return r.write({"coverage_cells": result}, table, rows + ["", "Orientation heatmap: `orientation.png`."])


def fig6(r: Reproduction) -> dict:
    from dads.analysis import skill_variance, variance_skills
    from dads.plots import plot_bands
    from dads.runs import load_run

    no_prior = {"xy_prior": False}
    if r.scale.no_prior_skill_dim is not None:  # the Ant's D = 3 (paper appendix)
        no_prior["skill_dim"] = r.scale.no_prior_skill_dim
    methods = {"DADS (x-y prior)": ("dads", {}), "DIAYN (x-y prior)": ("diayn", {}),
               "DIAYN-d (x-y prior, discrete skills)": ("diayn-d", {}),
               # a shared pool of alternatives needs the x-y prior: without it, the released
               # per-transition alternatives (L = 100)
               "DADS (no prior)": ("dads", {**no_prior, "alt_sharing": "per-transition",
                                            "num_alt_skills": 100}),
               "DIAYN (no prior)": ("diayn", no_prior)}  # fmt: skip
    steps = r.scale.eval_steps

    def variance(run):  # 20 seeded continuous skills, or each of the D discrete ones, 10 rollouts each
        return skill_variance(run, variance_skills(run.models.prior, 0), 10, steps, 1)  # --compare's

    curves, table, result, rows = {}, [], {}, ["| method | normalised std at t = T |", "|---|---|"]
    for label, (method, over) in methods.items():
        per_seed = np.stack([variance(load_run(r.skills(method, seed, **over))) for seed in r.seeds])
        mean, lo, hi = mean_ci(per_seed[:, 1:])
        curves[label] = (mean, lo, hi)
        table += [{"method": label, "seed": s, "t": t + 1, "normalised_std": float(per_seed[i, t + 1])}
                  for i, s in enumerate(r.seeds) for t in range(steps)]  # fmt: skip
        result[label] = {"mean": float(mean[-1]), "lo": float(lo[-1]), "hi": float(hi[-1])}
        rows.append(f"| {label} | {_fmt(mean[-1], lo[-1], hi[-1])} |")
    plot_bands(np.arange(1, steps + 1), curves, r.out / f"{r.figure}.png", "time step",
               "std of x-y / ||mean x-y||",
               "skill variance (20 skills x 10 rollouts; DIAYN-d: D x 10)")  # fmt: skip
    return r.write({"final_normalised_std": result}, table, rows)


def fig7(r: Reproduction) -> dict:
    from dads.metrics import read_metrics
    from dads.plots import plot_bars_and_curve
    from dads.protocols import goal_set

    s = r.scale
    goals = goal_set("random-goals", num_random=s.goals, min_distance=FIG7_MIN_DISTANCE) * s.goal_scale
    per_method: dict[str, list[float]] = {}
    table = []
    so_curves = []
    for seed in r.seeds:
        runs = {"DADS-c": r.skills("dads", seed), "DADS-d": r.skills("dads-d", seed),
                "rMBRL": r.mbrl("random", seed), "WO-MBRL": r.mbrl("weak-oracle", seed)}  # fmt: skip
        for label, run_dir in runs.items():
            rows = r.evaluate(run_dir, "random-goals", ("dense",), s.goal_scale, s.goals, FIG7_MIN_DISTANCE)
            per_method.setdefault(label, []).append(_seed_means(rows))
        so, curve = [], []
        for g in goals[: s.so_goals]:  # SO-MBRL: one run per test goal (the first so_goals), tested on it
            run_dir = r.mbrl("strong-oracle", seed, f"{g[0]:.3f},{g[1]:.3f}")
            so.append(read_metrics(run_dir)[-1]["eval_delta"])
            curve.append([(m["env_steps"], m["eval_delta"]) for m in read_metrics(run_dir)
                          if np.isfinite(m["eval_delta"])])  # fmt: skip
        per_method.setdefault("SO-MBRL", []).append(float(np.mean(so)))
        x = np.array([p[0] for p in curve[0]])
        so_curves.append(np.mean([np.interp(x, [p[0] for p in c], [p[1] for p in c]) for c in curve], 0))
        for label in per_method:
            table.append({"method": label, "seed": seed, "delta": per_method[label][-1]})
    stats = {k: mean_ci(np.array(v)) for k, v in per_method.items()}
    curve = mean_ci(np.stack(so_curves))
    plot_bars_and_curve(stats, (x, *curve), float(stats["DADS-c"][0]), r.out / f"{r.figure}.png",
                        f"{s.env}: Delta on {s.goals} random goals (dense)",
                        "SO-MBRL training env steps")  # fmt: skip
    rows = ["| method | Delta (lower is better) |", "|---|---|"]
    rows += [f"| {k} | {_fmt(*v)} |" for k, v in stats.items()]
    result = {k: {"mean": float(m), "lo": float(lo), "hi": float(hi)} for k, (m, lo, hi) in stats.items()}
    text = io.StringIO()
    csv.writer(text, lineterminator="\n").writerows([["env_steps", "delta_mean", "lo", "hi"],
                                                     *zip(x, *curve, strict=True)])  # fmt: skip
    write_text(r.out / f"{r.figure}-so-curve.csv", text.getvalue())
    return r.write({"delta": result, "goals": goals.tolist()}, table, rows)


def fig8_hierarchical(r: Reproduction) -> dict:
    from dads.analysis import eval_curve
    from dads.plots import plot_bands
    from dads.protocols import PAPER_GOALS
    from dads.runs import load_run
    from dads.zero_shot import navigate

    s = r.scale
    goals = PAPER_GOALS[: s.goals] * s.meta_goal_scale
    curves, table, result, mppi = {}, [], {}, []
    x = None
    for method, label in (("dads", "hierarchical DADS"), ("diayn", "hierarchical DIAYN"),
                          ("diayn-d", "hierarchical DIAYN-d")):
        per_seed = []
        for seed in r.seeds:
            skills_run = r.skills(method, seed)
            ys = []
            for g in goals:
                cx, cy = eval_curve(r.meta(skills_run, g, f"meta-{method}-s{seed}-g{g[0]:g}_{g[1]:g}"))
                x = cx if x is None else x
                ys.append(np.interp(x, cx, cy))
            per_seed.append(np.mean(ys, 0))
            if method == "dads":
                steps = json.loads((r.out / "runs" / f"meta-dads-s{seed}-g{goals[0][0]:g}_{goals[0][1]:g}" /
                                    "config.json").read_text())["episode_length"]  # fmt: skip
                res = navigate(load_run(skills_run), goals, steps=steps)
                mppi.append(np.mean([m["delta"] for m in res.metrics]))
            table += [{"method": label, "seed": seed, "env_steps": int(xi), "delta": float(v)}
                      for xi, v in zip(x, per_seed[-1], strict=True)]  # fmt: skip
        mean, lo, hi = mean_ci(np.stack(per_seed))
        curves[label] = (mean, lo, hi)
        result[label] = {"mean": float(mean[-1]), "lo": float(lo[-1]), "hi": float(hi[-1])}
    ref = mean_ci(np.array(mppi))
    name = "zero-shot MPPI on DADS skills"
    result[name] = {"mean": float(ref[0]), "lo": float(ref[1]), "hi": float(ref[2])}
    plot_bands(x, curves, r.out / f"{r.figure}.png", "meta-training environment steps",
               "Delta (lower is better)", f"{s.env}: hierarchical control on frozen skills",
               {name: float(ref[0])})  # fmt: skip
    rows = ["| method | final Delta |", "|---|---|"] + [f"| {k} | {_fmt(v['mean'], v['lo'], v['hi'])} |"
                                                        for k, v in result.items()]  # fmt: skip
    return r.write({"final_delta": result, "goals": goals.tolist()}, table, rows)


def fig8_gcrl(r: Reproduction) -> dict:
    from dads.plots import plot_bands

    s = r.scale
    per: dict[str, list[np.ndarray]] = {}
    dist = np.array([])
    for seed in r.seeds:
        sweep = lambda run_dir, rewards: r.evaluate(run_dir, "distance-sweep", rewards, s.sweep_scale)  # noqa: E731
        dads_rows = sweep(r.skills("dads", seed), ("dense", "sparse"))
        sources = {  # label: (episode rows, reward); a GCRL policy is evaluated with its own reward
            "GCRL-dense": (sweep(r.gcrl("dense", seed), ("dense",)), "dense"),
            "GCRL-sparse": (sweep(r.gcrl("sparse", seed), ("sparse",)), "sparse"),
            "DADS-dense": (dads_rows, "dense"), "DADS-sparse": (dads_rows, "sparse"),
        }  # fmt: skip
        for label, (rows, reward) in sources.items():
            rows = [x for x in rows if x["reward"] == reward]
            d = np.array([round(x["goal_distance"], 2) for x in rows])
            dist = np.unique(d)
            delta = np.array([x["delta"] for x in rows])
            per.setdefault(label, []).append(np.array([delta[d == u].mean() for u in dist]))
    curves = {k: mean_ci(np.stack(v)) for k, v in per.items()}
    box = 10 * s.sweep_scale
    plot_bands(dist, curves, r.out / f"{r.figure}.png", "initial distance to goal",
               "Delta (lower is better)",
               f"{s.env}: GCRL (goals in [-{box:g}, {box:g}]^2) vs MPPI on DADS skills")  # fmt: skip
    table = [{"method": k, "seed": seed, "goal_distance": float(u), "delta": float(v[i][j])}
             for k, v in per.items() for i, seed in enumerate(r.seeds)
             for j, u in enumerate(dist)]  # fmt: skip
    head = "| method | " + " | ".join(f"{u:g}" for u in dist) + " |"
    rows = [head, "|---" * (len(dist) + 1) + "|"]
    for k, (mean, lo, hi) in curves.items():
        cells = [_fmt(a, b, c, 2) for a, b, c in zip(mean, lo, hi, strict=True)]
        rows.append(f"| {k} | " + " | ".join(cells) + " |")
    result = {k: {"distance": dist.tolist(), "mean": m.tolist(), "lo": lo.tolist(), "hi": hi.tolist()}
              for k, (m, lo, hi) in curves.items()}  # fmt: skip
    # where each method learned: goals inside GCRL's training box (distance <= its half-width, so
    # every such goal lies in the box) against goals beyond it; per seed the mean over distances.
    # The sweep's 5..30 m and the box's 10 m scale together, so both sides always have distances.
    inside = dist <= box + 1e-9
    split = {}
    rows += ["", f"| method | Delta inside the box (<= {box:g} m) | Delta outside (> {box:g} m) |",
             "|---|---|---|"]
    for k, v in per.items():
        split[k], cells = {}, []
        for part, sel in (("inside", inside), ("outside", ~inside)):
            m, lo, hi = (float(a[0]) for a in mean_ci(np.stack([c[sel].mean(keepdims=True) for c in v])))
            split[k][part] = {"mean": m, "lo": lo, "hi": hi}
            cells.append(_fmt(m, lo, hi, 2))
        rows.append(f"| {k} | " + " | ".join(cells) + " |")
    return r.write({"delta_vs_distance": result, "inside_vs_outside_box": split}, table, rows)


RUNNERS = {"fig5-skill-space": fig5, "fig6-variance": fig6, "fig7-mbrl": fig7,
           "fig8-hierarchical": fig8_hierarchical, "fig8-gcrl": fig8_gcrl}  # fmt: skip


def reproduce(figure: str, scale: str = "quick", seeds: int = 1, out: Path | str | None = None,
              budget_factor: float = 1.0, log: Callable[[str], None] = print,
              goals: int | None = None, use: dict[str, str] | None = None) -> dict:  # fmt: skip
    """Reproduce ``figure`` (module docstring); returns what ``OUT/FIGURE.json`` holds. ``goals``
    overrides the scale's number of test goals of fig. 7 and fig. 8 left; ``use`` maps skills
    methods (``USABLE``) to existing runs that stand for their seed 0 (e.g. ``{"dads":
    "pretrained/ant-xy"}``)."""
    r = Reproduction(figure, scale, seeds, Path(out or Path("results") / figure), budget_factor, log, goals,
                     use)  # fmt: skip
    t0 = time.time()
    result = RUNNERS[figure](r)
    log(f"{figure}: done in {time.time() - t0:.0f} s -> {r.out}")
    return result


__all__ = ["FIGURES", "HOURS", "SCALES", "THROUGHPUT", "mean_ci", "paper_hours", "reproduce"]
