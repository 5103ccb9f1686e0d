"""``make demo``: learn point-mass skills on the embedded default (the ``point-mass`` preset) in a
few minutes on 2 CPU cores, then write the x-y trace figure and a short summary under the run
directory: ``skills.png`` and ``summary.txt`` (plus everything a training run leaves)."""

from __future__ import annotations

import shutil
from pathlib import Path

from dads.config import ConfigError, preset_config

MARKER = ".dads-demo"


def run_demo(run_dir: Path, total_env_steps: int | None = None, seed: int = 0) -> dict:
    from dads.trainer import train

    run_dir = Path(run_dir)
    if run_dir.exists():
        if not (run_dir / MARKER).exists():
            raise ConfigError(f"{run_dir} exists and is not a demo directory; choose another --run-dir")
        shutil.rmtree(run_dir)  # a previous demo: replace it
    overrides = {"run_dir": str(run_dir), "seed": seed}
    if total_env_steps is not None:
        overrides["total_env_steps"] = total_env_steps
    cfg = preset_config("point-mass", **overrides).validate()
    run_dir.mkdir(parents=True)
    (run_dir / MARKER).write_text("written by `dads demo`; safe to delete\n")
    summary = train(cfg)
    shutil.copy(run_dir / "plots" / "traces_final.png", run_dir / "skills.png")
    text = "\n".join([
        f"DADS demo: {cfg.env}, {summary['env_steps']} env steps in {summary['seconds']} s",
        f"predictability: mean intrinsic reward of {summary['eval_skills']} eval skills "
        f"= {summary['eval_reward']:.2f} (0 = indistinguishable, max log(L+1) = "
        f"{summary['max_intrinsic_reward']:.2f})",
        f"distinctness: mean pairwise distance of final x-y positions = "
        f"{summary['eval_distinctness']:.2f} (arena half-width {cfg.arena_size})",
        f"skill-dynamics one-step x-y error = {summary['eval_prediction_error']:.3f}",
        f"figure: {run_dir / 'skills.png'}",
    ])  # fmt: skip
    (run_dir / "summary.txt").write_text(text + "\n")
    print(text)
    return summary
