"""Latency of one MPPI decision (all K candidates x R refinements, jitted) at the paper's dense
and sparse defaults, with the Ant x-y skill dynamics (hidden 512, untrained weights: the cost
does not depend on the values), for 1 goal and for 8 goals planned at once; step by step (one
network call per predicted step, any skill dynamics) and state-free (the faithful x-y prior's
delta depends on z only: one call per held skill; what `dads plan` uses for such runs).

    python bench/planner_latency.py
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from _common import save, timeit

from dads.planning import DENSE, SPARSE, mppi
from dads.skill_dynamics import SkillDynamics
from dads.tasks import GoalNavigation


def latency(cfg, goals: int, state_free: bool) -> float:
    dyn = SkillDynamics(input_dims=(), target_dims=(0, 1), skill_dim=2, hidden=512)
    state = dyn.init(jax.random.PRNGKey(0))
    target = jnp.asarray(dyn.target_dims)

    def predict(obs, z):
        return obs.at[..., target].set(dyn.predict(state, obs, z))

    def one(key, mean, obs, goal):
        return mppi(key, mean, obs, predict, GoalNavigation(goal), cfg, state_free)[0]

    f = jax.jit(jax.vmap(one))
    keys = jax.random.split(jax.random.PRNGKey(1), goals)
    mean = jnp.zeros((goals, cfg.horizon_slots, 2))
    obs = jnp.zeros((goals, 29))
    g = jnp.full((goals, 2), 10.0)
    return timeit(lambda: f(keys, mean, obs, g).block_until_ready(), repeats=20, warmup=2)


if __name__ == "__main__":
    rows = []
    for name, cfg in (("dense", DENSE), ("sparse", SPARSE)):
        for goals in (1, 8):
            generic, fast = (1e3 * latency(cfg, goals, sf) for sf in (False, True))
            rows.append({"planner": name, "H_P": cfg.horizon_slots, "H_Z": cfg.skill_steps,
                         "K": cfg.candidates, "R": cfg.refinements, "goals": goals,
                         "ms_per_decision_step_by_step": round(generic, 2),
                         "ms_per_decision_state_free": round(fast, 2)})  # fmt: skip
    save("planner_latency", {"rows": rows})
