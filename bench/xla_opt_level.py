"""XLA CPU compiler options against compile time and run time of the training programs.

For each program of a training iteration (the jitted initialisation, the skill-dynamics phase
and the SAC phase of an off-policy iteration) of a config, this compiles it under each compiler
option set (``jax.stages.Lowered.compile(compiler_options)``, so every set is measured in one
process, alternating, on the same machine state) and runs it: compile seconds and the median
seconds of a call, per set, over ``--rounds`` rounds. The sets: XLA's default, LLVM's
``-O1`` (``xla_backend_optimization_level=1``, default 2), ``-O0``, and XLA's older CPU code
generator (``xla_cpu_use_fusion_emitters=false``).

    python bench/xla_opt_level.py --preset point-mass --rounds 3
    python bench/xla_opt_level.py --preset ant-xy-offpolicy --rounds 3

Writes bench/results/xla_opt_level-PRESET.json.
"""

from __future__ import annotations

import argparse
import statistics
import time

import jax
import numpy as np
from _common import save, timeit

OPTIONS = {
    "default": {},
    "O1": {"xla_backend_optimization_level": 1},
    "O0": {"xla_backend_optimization_level": 0},
    "old-emitters": {"xla_cpu_use_fusion_emitters": False},
}


def programs(preset: str):
    """(name, jitted function, args) of the init, dynamics phase and agent phase of ``preset``."""
    from dads.config import preset_config
    from dads.envs import make_env
    from dads.method import method_for
    from dads.replay import ReplayBuffer
    from dads.trainer import make_phases

    cfg = preset_config(preset, run_dir="/tmp/xla-opt-level-unused", progress=False).validate()
    method = method_for(cfg)
    venv, spec = (method.make_env or make_env)(cfg)
    venv.close()
    models = method.build_models(cfg, spec)
    phases = make_phases(models)
    state = jax.jit(models.init)(jax.random.PRNGKey(0))
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(4096, spec.obs_dim, models.prior.dim, spec.act_dim)
    n = 4096
    buf.add(obs=rng.normal(size=(n, spec.obs_dim)), skill=rng.uniform(-1, 1, (n, models.prior.dim)),
            action=rng.uniform(-0.99, 0.99, (n, spec.act_dim)), logp=rng.normal(size=n),
            next_obs=rng.normal(size=(n, spec.obs_dim)), terminated=np.zeros(n),
            reward=np.zeros(n))  # fmt: skip
    dyn = buf.sample(rng, cfg.dynamics_steps, cfg.batch_size)
    agent = buf.sample(rng, cfg.agent_steps, cfg.batch_size)
    key = jax.random.PRNGKey(1)
    skill = state[models.skill_key]
    return cfg, [
        ("init", jax.jit(models.init), (key,)),
        ("dynamics_phase", phases.dynamics, (skill, state["sac"].actor, dyn)),
        ("agent_phase", phases.agent, (state["sac"], skill, agent, key)),
    ]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--preset", default="point-mass")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--calls", type=int, default=5)
    args = p.parse_args()
    cfg, progs = programs(args.preset)
    res = {name: {o: {"compile_s": [], "call_s": []} for o in OPTIONS} for name, _, _ in progs}
    lowered = {name: fn.lower(*a) for name, fn, a in progs}  # once: only the compile is timed
    for r in range(args.rounds):
        for name, _, a in progs:
            for o, opts in (OPTIONS.items() if r % 2 == 0 else reversed(OPTIONS.items())):
                jax.clear_caches()  # else the second round's compile is a cache lookup
                t = time.perf_counter()
                compiled = lowered[name].compile(dict(opts))
                res[name][o]["compile_s"].append(time.perf_counter() - t)
                res[name][o]["call_s"].append(timeit(lambda c=compiled, a=a: jax.block_until_ready(c(*a)),
                                                     args.calls))  # fmt: skip
            print(r, name, {o: (round(v["compile_s"][-1], 2), round(v["call_s"][-1], 4))
                            for o, v in res[name].items()}, flush=True)  # fmt: skip
    out = {"preset": args.preset, "options": OPTIONS, "rounds": args.rounds,
           "dynamics_steps": cfg.dynamics_steps, "agent_steps": cfg.agent_steps, "batch_size": cfg.batch_size,
           "results": {name: {o: {"compile_s": statistics.median(v["compile_s"]),
                                  "call_s": statistics.median(v["call_s"])} for o, v in per.items()}
                       for name, per in res.items()}}  # fmt: skip
    save(f"xla_opt_level-{args.preset}", out)
    for name, per in out["results"].items():
        b = per["default"]
        print(name, "  ".join(f"{o}: compile {v['compile_s']:.2f}s ({v['compile_s'] / b['compile_s']:.2f}x) "
                              f"call {v['call_s'] * 1e3:.1f}ms ({v['call_s'] / b['call_s']:.2f}x)"
                              for o, v in per.items()))  # fmt: skip


if __name__ == "__main__":
    main()
