"""Paper fig. 6's numbers on chosen checkpoints: the normalised std of the x-y position at steps
25 / 50 / 100 / 200 (20 seeded skills x 10 rollouts, the protocol of `dads analyze --compare`)
and the x-y distance each of the 20 skills travels in 200 steps (median and range).

    python bench/skill_variance_at.py RUN[:STEPS] ...

STEPS: the first checkpoint kept along the run (`--keep-every`) at or past STEPS env steps;
without it, the run's newest checkpoint. `dads analyze --compare` measures newest checkpoints
only; this is how docs/reproduction.md compares runs at equal env steps (fig. 6 without the x-y
prior on the Ant).
"""

import sys
from pathlib import Path

import numpy as np

from dads.analysis import VARIANCE_REPEATS, rollout_skills, skill_variance, variance_skills
from dads.runs import list_kept, load_run


def at(run: str, steps: int | None):
    if steps is None:
        return load_run(run)
    for path in list_kept(Path(run)):
        loaded = load_run(run, path)
        if int(loaded.meta["env_steps"]) >= steps:
            return loaded
    raise SystemExit(f"{run}: no checkpoint kept at or past {steps} env steps")


def main(args: list[str]) -> None:
    for arg in args:
        run, _, steps = arg.partition(":")
        loaded = at(run, int(steps) if steps else None)
        skills = variance_skills(loaded.models.prior, 0)  # the same seeds as `dads analyze --compare`
        std = skill_variance(loaded, skills, VARIANCE_REPEATS, 200, 1)
        obs, _ = rollout_skills(loaded, skills, 200, 0)
        xy = list(loaded.models.spec.xy_dims)
        dist = np.linalg.norm(obs[-1][:, xy] - obs[0][:, xy], axis=-1)
        print(f"{run} at {loaded.meta['env_steps']} env steps: normalised std "
              + " / ".join(f"{std[t]:.2f}" for t in (25, 50, 100, 200))
              + f"; travelled median {np.median(dist):.2f} m ({dist.min():.2f}-{dist.max():.2f})", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
