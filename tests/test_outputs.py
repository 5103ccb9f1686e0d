"""Outputs that standard tools read and figures a reader trusts: strict JSON (no bare NaN), one line
ending in metrics.csv, TensorBoard with the CSV's scalars, ``reached``, no bootstrap interval below
3 seeds, the sweep report's order, atomic PNGs, labelled figures; and the refusals that need no
model (one line, exit 2, before anything loads)."""

import csv
import json
import math
import tomllib
from pathlib import Path

import matplotlib.figure
import numpy as np
import pytest
from cli_helpers import TINY, refused

import dads.plots
from dads.metrics import COLUMNS, MetricsLogger, truncate_metrics

ROOT = Path(__file__).parents[1]
PM = ROOT / "pretrained" / "point-mass-dads"
PM_DISCRETE = ROOT / "pretrained" / "point-mass-discrete"
DIAYN = ROOT / "pretrained" / "ant-xy-diayn"


def strict_loads(text: str):
    """json.loads that refuses NaN/Infinity, as jq and JavaScript do."""

    def bad(name):
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=bad)


@pytest.fixture
def no_loading(monkeypatch):
    """Any model load fails the test: what is refused must be refused before it."""

    def fail(*args, **kwargs):
        raise AssertionError("a model was loaded before the refusal")

    monkeypatch.setattr("dads.runs.load_run", fail)


@pytest.fixture
def captured(monkeypatch):
    """The figures the plot functions would save, kept open for inspection."""
    figs = []
    monkeypatch.setattr(dads.plots, "_save", lambda fig, path: figs.append(fig))
    return figs


# ---- JSON ------------------------------------------------------------------------------------
def test_json_writer_turns_non_finite_numbers_into_null():
    from dads.jsonio import dumps

    text = dumps({"a": float("nan"), "b": [float("inf"), np.float32(1.5)], "c": np.array([1.0, np.nan]),
                  "d": (np.int64(3), -float("inf"))})  # fmt: skip
    assert strict_loads(text) == {"a": None, "b": [None, 1.5], "c": [1.0, None], "d": [3, None]}


def test_plan_prints_and_writes_strict_json_with_reached(tmp_path, capsys):
    from dads.cli import main

    assert main(["plan", "--run", str(PM), "--goal", "9,-9", "--steps", "3", "--out", str(tmp_path)]) == 0
    report = strict_loads(capsys.readouterr().out)
    assert report["steps_to_goal"] is None  # 12.7 m away, 3 steps: never reached (was a bare NaN)
    assert report["reached"] == 0.0 and report["final_success"] == 0.0 and "success" not in report
    assert strict_loads((tmp_path / "plan_9_-9_dense.json").read_text()) == report


def test_evaluate_summary_is_strict_json_with_reached(tmp_path, capsys):
    from dads.cli import main

    argv = ["evaluate", "--run", str(PM), "--protocol", "paper-goals", "--scale", "0.5", "--seeds", "1",
            "--steps", "3", "--reward", "dense", "--out", str(tmp_path)]  # fmt: skip
    assert main(argv) == 0
    printed = strict_loads(capsys.readouterr().out)
    summary = strict_loads((tmp_path / "summary.json").read_text())
    res = summary["results"]["dense/planner"]
    assert res["steps_to_goal"]["mean"] is None and res["steps_to_goal"]["n"] == 0
    assert res["reached"]["mean"] == 0.0 and "final_success" in res and "success" not in res
    assert printed["dense/planner"] == res
    assert b"\r" not in (tmp_path / "episodes.csv").read_bytes()


def test_navigation_metrics_say_reached_at_some_step_and_final_success():
    from dads.tasks import navigation_metrics

    pos = np.array([[0.0, 0.0], [5.0, 0.0], [0.0, 0.0]])  # passes the goal (5, 0), ends 5 m away
    m = navigation_metrics(pos, np.array([5.0, 0.0]))
    assert m["reached"] == 1.0 and m["final_success"] == 0.0 and "success" not in m


# ---- metrics.csv and TensorBoard -------------------------------------------------------------
def test_metrics_csv_has_lf_line_ends_across_a_resume(tmp_path):
    logger = MetricsLogger(tmp_path, tensorboard=False)
    for i in (1, 2, 3):
        logger.log({"iteration": i, "env_steps": 100 * i, "alpha": 0.5})
    logger.close()
    truncate_metrics(tmp_path, 2)  # a resume from the checkpoint of iteration 2
    logger = MetricsLogger(tmp_path, tensorboard=False)
    for i in (3, 4):
        logger.log({"iteration": i, "env_steps": 100 * i, "alpha": 0.5})
    logger.close()
    data = (tmp_path / "metrics.csv").read_bytes()
    assert b"\r" not in data and data.count(b"\n") == 5
    assert [r["iteration"] for r in csv.DictReader(open(tmp_path / "metrics.csv"))] == ["1", "2", "3", "4"]


def test_tensorboard_gets_the_same_scalars_as_metrics_csv(tmp_path):
    class Recorder:
        def __init__(self):
            self.tags = set()

        def add_scalar(self, tag, value, step):
            self.tags.add(tag)

        def close(self):
            pass

    logger = MetricsLogger(tmp_path, tensorboard=True)
    logger._tb.close()
    logger._tb = rec = Recorder()
    logger.log({"iteration": 1, "env_steps": 100, "intrinsic_reward": 1.0, "alpha": 0.1,
                "dynamics_loss": 3.0, "dynamics_nll": 2.0})  # fmt: skip
    logger.close()
    assert rec.tags == {"intrinsic_reward", "alpha", "dynamics_nll"} and rec.tags <= set(COLUMNS)
    assert "dynamics_loss" not in (tmp_path / "metrics.csv").read_text()


def test_tensorboard_viewer_is_an_extra_named_in_the_docs():
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    assert len(extras["tensorboard"]) == 1 and extras["tensorboard"][0].startswith("tensorboard>=")
    assert "'.[tensorboard]'" in (ROOT / "docs" / "getting-started.md").read_text()


# ---- statistics over seeds -------------------------------------------------------------------
def test_reproduce_shows_no_interval_below_3_seeds_and_says_so(tmp_path):
    from dads.reproduce import Reproduction, _fmt, mean_ci

    m, lo, hi = mean_ci(np.array([0.4, 0.6]))  # two seeds: the bootstrap would be their min-max
    assert m == pytest.approx(0.5) and np.isnan(lo) and np.isnan(hi)
    assert _fmt(m, lo, hi) == "0.500"
    assert np.isfinite(mean_ci(np.array([0.4, 0.6, 0.5]))[1])  # three: an interval
    r = Reproduction("fig7-mbrl", "quick", 2, tmp_path)
    full = r.write({"delta": {"x": {"mean": 0.5, "lo": float(lo), "hi": float(hi)}}}, [{"a": 1}],
                   [f"| x | {_fmt(m, lo, hi)} |"])  # fmt: skip
    saved = strict_loads((tmp_path / "fig7-mbrl.json").read_text())
    assert saved["delta"]["x"]["lo"] is None and full["delta"] == saved["delta"]
    md = (tmp_path / "summary.md").read_text()
    assert "no confidence interval with 2 seed(s)" in md and "| x | 0.500 |" in md


def _fake_run(path: Path, cfg: dict, values: list[float]) -> None:
    path.mkdir(parents=True)
    (path / "config.json").write_text(json.dumps(cfg))
    rows = [f"{i + 1},{100 * (i + 1)},{v}" for i, v in enumerate(values)]
    lines = ["iteration,env_steps,eval_reward", *rows]
    (path / "metrics.csv").write_text("\n".join(lines) + "\n")


def test_sweep_report_sorts_numbers_numerically_and_marks_rows_without_an_interval(tmp_path):
    from dads.sweep import report

    for value in (100, 50, 8):  # as text: 100, 50, 8
        _fake_run(tmp_path / f"hidden={value}_seed=0", {"hidden": value, "seed": 0}, [1.0, float(value)])
    for s in range(3):
        _fake_run(tmp_path / f"hidden=1000_seed={s}", {"hidden": 1000, "seed": s}, [float(s)])
    res = report(tmp_path, by=["hidden"])
    assert [r["hidden"] for r in res["rows"]] == [8, 50, 100, 1000]
    assert [r["ci_valid"] for r in res["rows"]] == [False, False, False, True]
    md = (tmp_path / "report" / "report.md").read_text()
    assert md.count("none (< 3 seeds)") == 3
    assert b"\r" not in (tmp_path / "report" / "report.csv").read_bytes()


# ---- figures ---------------------------------------------------------------------------------
def test_a_figure_is_written_atomically(tmp_path, monkeypatch):
    path = tmp_path / "curve.png"
    path.write_bytes(b"the previous figure")

    def dies_half_way(self, fname, **kwargs):
        if hasattr(fname, "write"):
            fname.write(b"half a png")
        else:
            Path(fname).write_bytes(b"half a png")
        raise OSError("killed")

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", dies_half_way)
    with pytest.raises(OSError, match="killed"):
        dads.plots.plot_bands(np.arange(3), {"a": (np.ones(3), np.ones(3), np.ones(3))}, path, "x", "y")
    assert path.read_bytes() == b"the previous figure" and [p.name for p in tmp_path.iterdir()] == [path.name]
    monkeypatch.undo()
    dads.plots.plot_bands(np.arange(3), {"a": (np.ones(3), np.ones(3), np.ones(3))}, path, "x", "y")
    assert path.read_bytes()[:4] == b"\x89PNG" and [p.name for p in tmp_path.iterdir()] == [path.name]


def test_trace_legends_name_skills_and_axes_say_metres(captured, tmp_path):
    from dads.plots import plot_traces, skill_label

    assert skill_label(np.array([0.0, -1.0])) == "z = (0.0, -1.0)"
    assert skill_label(np.eye(8)[3]) == "skill 3" and skill_label([-0.75, 0.5]) == "z = (-0.75, 0.5)"
    traj = np.zeros((5, 3, 2))
    plot_traces(traj, np.ones((5, 3), bool), (0, 1), np.eye(3), tmp_path / "t.png")
    ax = captured[0].axes[0]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["skill 0", "skill 1", "skill 2"]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x (m)", "y (m)")
    grid = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])  # continuous: (1, 0) is not "skill 0"
    plot_traces(traj, np.ones((5, 3), bool), (0, 1), grid, tmp_path / "c.png")
    texts = [t.get_text() for t in captured[1].axes[0].get_legend().get_texts()]
    assert texts == ["z = (-1.0, 0.0)", "z = (1.0, 0.0)", "z = (0.0, 1.0)"]


def test_navigation_figure_draws_the_arena_and_colours_many_goals_by_distance(captured, tmp_path):
    from dads.protocols import goal_set

    goals = goal_set("distance-sweep") * 0.3  # 48 goals, 8 per distance
    positions = np.zeros((4, len(goals), 2))
    dads.plots.plot_navigation(positions, goals, tmp_path / "n.png", radius=1.5, arena=10.0)
    ax = captured[0].axes[0]
    walls = [p for p in ax.patches if isinstance(p, matplotlib.patches.Rectangle) and p.get_width() == 20]
    assert len(walls) == 1 and tuple(walls[0].get_xy()) == (-10.0, -10.0)
    stars = [ln for ln in ax.lines if ln.get_marker() == "*"]
    colours = [tuple(ln.get_color()) for ln in stars]
    assert len(set(colours)) == 6  # one colour per distance, not a 10-colour cycle over 48 goals
    assert colours[0] == colours[7] != colours[8]


@pytest.mark.parametrize("protocol,joined", [("paper-goals", False), ("distance-sweep", True)])
def test_delta_vs_distance_draws_points_with_error_bars(captured, tmp_path, protocol, joined):
    from dads.protocols import _delta_vs_distance

    goals = [(10.0, 10.0), (-10.0, 10.0), (0.0, -10.0)]  # two distances, one holding a single goal
    rows = [{"protocol": protocol, "reward": "dense", "mode": "planner", "goal_x": x, "goal_y": y,
             "goal_distance": math.hypot(x, y), "delta": 0.5 + 0.1 * s}
            for x, y in goals for s in range(2)]  # fmt: skip
    _delta_vs_distance(rows, tmp_path)
    ax = captured[0].axes[0]
    data = [ln for ln in ax.lines if ln.get_marker() == "o"]  # the series (the caps are "_")
    assert len(data) == 1 and len(data[0].get_xdata()) == 2
    assert (data[0].get_linestyle() != "None") == joined
    rows = list(csv.DictReader(open(tmp_path / "delta_vs_distance.csv")))
    assert [r["goals"] for r in rows] == ["1", "2"]


def test_analysis_figures_use_robust_statistics_and_count_discrete_skills(tmp_path):
    from dads.analysis import analyze, compare
    from dads.runs import load_run

    run = load_run(PM_DISCRETE)  # 8 discrete skills
    res = analyze(run, tmp_path / "a", steps=4, seed=0)
    assert res["coverage_skills"] == 8 and res["coverage_rollouts"] == 48  # not "48 skills"
    pred = list(csv.DictReader(open(tmp_path / "a" / "prediction_error.csv")))
    assert {"error_median", "error_q25", "error_q75"} <= set(pred[0])
    assert all(float(r["error_q25"]) <= float(r["error_median"]) <= float(r["error_q75"]) for r in pred)
    var = list(csv.DictReader(open(tmp_path / "a" / "skill_variance.csv")))
    assert {"median", "q25", "q75", "normalised_std"} <= set(var[0])
    # one protocol for analyze and --compare: the same number for the same run
    both = compare([run], ["d"], tmp_path / "c", steps=4, seed=0)
    assert both["final_normalised_std"]["d"] == pytest.approx(res["final_normalised_std"])
    assert both["skill_variance_protocol"] == res["skill_variance_protocol"] == "8 skills x 10 rollouts"
    strict_loads((tmp_path / "a" / "analysis.json").read_text())


# ---- refusals before anything loads ----------------------------------------------------------
@pytest.mark.parametrize("goal,needle", [
    ("1e308,1e308", "--goal coordinates must be within"),  # finite in float64, inf in float32
    ("3e38,0", "--goal coordinates must be within"),
    ("30,0", "outside the point-mass arena"),
    ("0,-12", "outside the point-mass arena"),
])  # fmt: skip
def test_plan_refuses_goals_it_cannot_reach_before_loading(capsys, no_loading, goal, needle, tmp_path):
    assert refused(capsys, needle, "plan", "--run", PM, f"--goal={goal}", "--out", tmp_path)


def test_training_goals_the_point_mass_cannot_reach_are_refused(capsys, tmp_path):
    assert refused(capsys, "outside the point-mass arena", "hierarchical", "--run", PM, "--goal", "30,0",
                   "--run-dir", tmp_path / "meta")  # fmt: skip
    assert refused(capsys, "outside the point-mass arena", "mbrl", "--env", "point-mass", "--variant",
                   "strong-oracle", "--goal=0,-25", "--run-dir", tmp_path / "so")  # fmt: skip
    assert not (tmp_path / "meta").exists() and not (tmp_path / "so").exists()


@pytest.mark.parametrize("command", ["plan", "hierarchical"])
def test_a_goal_with_a_minus_says_how_to_write_it(capsys, command):
    from dads.cli import main

    with pytest.raises(SystemExit) as e:  # argparse's own refusal: exit 2 from the parser
        main([command, "--run", str(PM), "--goal", "-5,3"])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert e.value.code == 2 and len(err) == 1 and "write --goal=-5,3" in err[0], err


@pytest.mark.parametrize("argv,needle", [
    (["plan", "--run", DIAYN, "--goal", "1,1"], "DIAYN run"),
    (["evaluate", "--run", DIAYN, "--protocol", "paper-goals"], "DIAYN run"),
    (["evaluate", "--run", PM, "--protocol", "distance-sweep"], "--scale 0.33 fits them in"),
    (["analyze", "--compare", PM, PM_DISCRETE, "--labels", "one", "--out", "/tmp/x"], "--labels must give"),
    (["analyze", "--compare", PM, "--labels", "a", "--out", "/proc/x"], "cannot write"),
    (["plan", "--run", PM, "--goal", "1,1", "--out", "/proc/x"], "cannot write"),
    (["evaluate", "--run", PM, "--protocol", "paper-goals", "--scale", "0.5", "--out", "/proc/x"],
     "cannot write"),
    (["analyze", "--run", PM, "--out", "/proc/x"], "cannot write"),
    (["export", "--run", PM, "--out", "/proc/x"], "cannot write"),
])  # fmt: skip
def test_refusals_that_need_no_model_come_before_loading(capsys, no_loading, argv, needle):
    assert refused(capsys, needle, *argv)


def test_an_exported_run_names_its_own_directory(tmp_path):
    from dads.runs import export_run, load_run

    out = tmp_path / "exported"
    export_run(PM, out)
    assert json.loads((out / "config.json").read_text())["run_dir"] == str(out)
    assert load_run(out).meta["config"]["run_dir"] == str(out)


def test_shipped_runs_name_their_own_directories():
    for d in sorted((ROOT / "pretrained").iterdir()):
        if (d / "config.json").is_file():
            assert json.loads((d / "config.json").read_text())["run_dir"] == f"pretrained/{d.name}", d


# ---- help and README -------------------------------------------------------------------------
def test_help_shows_defaults_and_no_rst_markup(capsys):
    from dads.cli import main

    with pytest.raises(SystemExit) as e:
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps lines
    assert e.value.code == 0 and "``" not in text
    assert "(default: 100)" in text and "(default: off)" in text and "(default: 0.99)" in text
    assert "--print-config shows them all" in text  # presets set their own values


@pytest.mark.parametrize("command", ["gcrl", "mbrl", "hierarchical"])
def test_baseline_help_says_its_defaults_are_not_the_ones_shown(command, capsys):
    """`dads gcrl --help` lists TrainConfig's defaults (episode length 50) where an Ant GCRL run
    gets 200: the description says so and points to --print-config."""
    from dads.cli import main

    with pytest.raises(SystemExit):
        main([command, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "The defaults shown are TrainConfig's" in text and "--print-config shows what a run gets" in text


def test_the_docs_preset_table_lists_every_preset():
    from dads.config import PRESETS

    table = [ln for ln in (ROOT / "docs" / "presets.md").read_text().splitlines() if ln.startswith("| `")]
    for name in PRESETS:
        assert any(f"`{name}`" in ln for ln in table), name


def test_resume_says_where_it_resumed_and_a_finished_run_says_nothing_to_do(tmp_path, capsys):
    from dads.cli import main

    run = tmp_path / "r"
    assert main(["train", *TINY, "--run-dir", str(run)]) == 0  # the programs of the other tiny runs
    capsys.readouterr()
    assert main(["train", "--resume", str(run), "--total-env-steps", "500"]) == 0
    err = capsys.readouterr().err
    assert f"resumed {run} from checkpoint 2 (env step 312)" in err
    assert main(["train", "--resume", str(run), "--total-env-steps", "500"]) == 0
    assert f"{run} already finished (520 env steps): nothing to do" in capsys.readouterr().err
