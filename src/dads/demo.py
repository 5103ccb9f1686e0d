"""``make demo``: learn point-mass skills on the embedded default (the ``point-mass`` preset) in
about a minute on 2 CPU cores, then plan zero-shot with them to a goal in each quadrant. Writes,
under the run directory: ``skills.png`` (x-y traces of the skills), ``planning.png`` (executed
trajectories to the four goals), ``planning.json`` (their metrics) and ``summary.txt`` (how
distinct and predictable the skills are, and how well planning did), plus everything a training
run leaves."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dads.config import ConfigError, preset_config
from dads.jsonio import dumps
from dads.safe_io import MAX_FIGURE_BYTES, read_bytes, write_bytes, write_text

MARKER = ".dads-demo"
QUADRANT_GOALS = np.array([[6.0, 6.0], [-6.0, 6.0], [-6.0, -6.0], [6.0, -6.0]])
PLAN_STEPS = 100


def run_demo(run_dir: Path, total_env_steps: int | None = None, seed: int = 0) -> dict:
    """The demo in ``run_dir``. Run again on a previous demo's directory it never deletes it (nor
    what other commands wrote there, e.g. ``dads plan --run runs/demo``'s ``plans/``): a finished
    demo run is planned with again, an interrupted one continued from its newest checkpoint, and
    the demo's own figures and summary are written anew; the line on stdout says which. A
    different ``--seed`` than the demo run's is refused in one line (delete the directory to
    start over)."""
    from dads.config import resume_changes
    from dads.run_files import load_config_file
    from dads.trainer import run_state, train, train_to_budget

    run_dir = Path(run_dir)
    overrides = {"run_dir": str(run_dir), "seed": seed}
    if total_env_steps is not None:
        overrides["total_env_steps"] = total_env_steps
    cfg = preset_config("point-mass", **overrides).validate()
    again = run_dir.exists()
    if again:
        if not (run_dir / MARKER).exists():
            raise ConfigError(f"{run_dir} exists and is not a demo directory; choose another --run-dir")
        if (run_dir / "config.json").is_file():  # a demo run with other settings is not continued
            resume_changes(load_config_file(run_dir / "config.json"), cfg,
                           f"{run_dir} holds a previous demo (delete it to start over)")  # fmt: skip
    state = run_state(cfg)
    if again:
        doing = {"finished": "its run is finished: planning with it again",
                 "resumable": "continuing its run from the newest checkpoint"}.get(state, "training its run")
        print(f"dads demo: {run_dir} holds a previous demo (kept; delete it to start over): {doing}")
    else:
        run_dir.mkdir(parents=True)
        write_text(run_dir / MARKER, "written by `dads demo`; safe to delete\n")
    # a new run (or one stopped before its first checkpoint, which the trainer starts over itself)
    summary = train(cfg) if state == "new" else train_to_budget(cfg)[1]
    write_bytes(run_dir / "skills.png", read_bytes(run_dir / "plots" / "traces_final.png", MAX_FIGURE_BYTES))
    plan = _plan_quadrants(run_dir, seed)
    text = "\n".join([
        f"DADS demo: {cfg.env}, {summary['env_steps']} env steps in {summary['seconds']} s",
        f"predictability: mean intrinsic reward of {summary['eval_skills']} eval skills "
        f"= {summary['eval_reward']:.2f} (0 = indistinguishable, at most "
        f"{summary['max_intrinsic_reward']:.2f})",
        f"distinctness: mean pairwise distance of final x-y positions = "
        f"{summary['eval_distinctness']:.2f} (arena half-width {cfg.arena_size})",
        f"skill-dynamics one-step x-y error = {summary['eval_prediction_error']:.3f}",
        f"zero-shot planning (dense MPPI, {PLAN_STEPS} steps) to goals in four quadrants: "
        f"Delta = {plan['delta']:.3f} (random skills {plan['random_delta']:.3f}), "
        f"reached {plan['reached']}/4",
        "  (Delta: the mean distance to the goal over the episode divided by its distance at the start; "
        "0 at the goal throughout, 1 no closer on average; reached: within 1.5 m at some step)",
        f"figures: {run_dir / 'skills.png'}, {run_dir / 'planning.png'}",
    ])  # fmt: skip
    write_text(run_dir / "summary.txt", text + "\n")
    print(text)
    return summary


def _plan_quadrants(run_dir: Path, seed: int) -> dict:
    from dads.plots import plot_navigation
    from dads.runs import load_run
    from dads.tasks import REACH_RADIUS
    from dads.zero_shot import navigate

    run = load_run(run_dir)
    res = navigate(run, QUADRANT_GOALS, steps=PLAN_STEPS, seed=seed)
    rnd = navigate(run, QUADRANT_GOALS, steps=PLAN_STEPS, seed=seed, random_skills=True)
    delta = float(np.mean([m["delta"] for m in res.metrics]))
    plot_navigation(res.positions, QUADRANT_GOALS, run_dir / "planning.png",
                    f"zero-shot MPPI in skill space, Delta={delta:.3f}", REACH_RADIUS)  # fmt: skip
    out = {
        "goals": QUADRANT_GOALS.tolist(),
        "episodes": res.metrics,
        "delta": delta,
        "random_delta": float(np.mean([m["delta"] for m in rnd.metrics])),
        "reached": int(sum(m["reached"] for m in res.metrics)),
    }
    write_text(run_dir / "planning.json", dumps(out, indent=2))
    return out
