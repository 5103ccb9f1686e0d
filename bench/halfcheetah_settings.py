"""HalfCheetah skills of several settings side by side: what ``dads analyze --run RUN --steps 200``
measured of each (its analysis.json: x-velocity over a 15 x 15 z grid and the fraction of steps
each skill stays upright), with the run's setting from its config.json. Writes
results/halfcheetah-settings.json (the table of docs/methods/dads.md, "HalfCheetah").

    dads analyze --run RUN --steps 200 --out RUN/analysis-200      # for each run, then
    python bench/halfcheetah_settings.py RUN ...
"""

import argparse
import csv
import json
from pathlib import Path

from _common import write_docs_results


def setting(cfg: dict) -> str:
    """How the run's skill dynamics sees the cheetah."""
    own = cfg.get("method", cfg)
    if not cfg.get("xy_prior", False):
        return "full observation"
    return "x prior and the state" if own.get("prior_state_input") else "x prior (x alone)"


def row(run: Path) -> list:
    cfg = json.loads((run / "config.json").read_text())
    with open(run / "metrics.csv", newline="") as f:
        steps = int(list(csv.DictReader(f))[-1]["env_steps"])  # of the last iteration trained
    a = json.loads((run / "analysis-200" / "analysis.json").read_text())
    pct = lambda v: f"{100 * v:.0f}%"  # noqa: E731
    return [f"`{run.name}`", setting(cfg), cfg["hidden"], f"{steps:,}",
            f"{a['x_velocity_min']:.2f} to {a['x_velocity_max']:.2f}", pct(a["running_forward_upright"]),
            pct(a["running_backward_upright"]), pct(a["running_forward"]), pct(a["upright_skills"]),
            f"{a['upright_median']:.2f}"]  # fmt: skip


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path)
    a = p.parse_args(argv)
    record = {"about": "dads analyze --run RUN --steps 200 (RUN/analysis-200/analysis.json) of each run: "
                       "mean x-velocity of each skill of a 15 x 15 z grid over one 200-step episode (10 s), "
                       "running = at least 1 m/s, upright = the torso within 90 degrees of level, a skill "
                       "upright when it is so 90% of its steps",
              "columns": ["run", "skill dynamics sees", "width", "env steps", "x-velocity (m/s)",
                          "run forward upright", "run backward upright", "run forward (any pose)",
                          "upright skills", "median fraction upright"],
              "rows": [row(r) for r in a.runs]}  # fmt: skip
    write_docs_results(__file__, "halfcheetah-settings", argv, record)
    print(json.dumps(record["rows"], indent=1))


if __name__ == "__main__":
    main()
