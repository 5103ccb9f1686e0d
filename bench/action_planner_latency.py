"""Latency of one MBRL decision (``dads.methods.mbrl``: action MPPI over the PETS-style
ensemble, trajectory sampling over 3 members of 2 x 400) on Ant's dimensions (29-D state, 8-D
action, untrained weights: the cost does not depend on the values), for 1 env and for the 5
collection envs planned at once, at the default K = 64, R = 2, H = 20 and two other settings.

    python bench/action_planner_latency.py
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from _common import save, timeit

from dads.methods.ensemble import Ensemble
from dads.methods.mbrl import make_decide, mbrl_config


def latency(candidates: int, refinements: int, envs: int) -> float:
    cfg = mbrl_config("ant", "random", plan_candidates=candidates, plan_refinements=refinements)
    ens = Ensemble(29, 8, tuple(range(2, 29)), cfg.ensemble_size, cfg.hidden)
    state = ens.init(jax.random.PRNGKey(0))
    decide = make_decide(ens, cfg, (0, 1))
    keys = jax.random.split(jax.random.PRNGKey(1), envs)
    means = jnp.zeros((envs, cfg.plan_horizon, 8))
    obs, goals = jnp.zeros((envs, 29)), jnp.full((envs, 2), 10.0)
    return timeit(lambda: np.asarray(decide(state, keys, means, obs, goals)), repeats=10, warmup=2)


if __name__ == "__main__":
    rows = []
    for k, r in ((64, 2), (32, 2), (128, 3)):
        for envs in (1, 5):
            ms = round(1e3 * latency(k, r, envs), 1)
            rows.append({"K": k, "R": r, "H": 20, "envs": envs, "ms_per_call": ms})
    save("action_planner_latency", {"rows": rows})
