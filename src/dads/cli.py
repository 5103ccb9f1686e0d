"""Command line: ``dads train``, ``dads plan``, ``dads evaluate``, ``dads analyze``, ``dads export``,
``dads hierarchical``, ``dads gcrl``, ``dads mbrl``, ``dads reproduce``, ``dads sweep``, ``dads demo``.

Every TrainConfig field is a flag (``--total-env-steps 200000``), and so is every method's own
config field (``Method.config``: ``--num-alt-skills 500``), grouped by method in ``--help``; a flag
of another method than the run's is refused in one line. Booleans take ``--flag``/``--no-flag``.
Bad input gives one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import sys
from pathlib import Path

from dads.config import PRESETS, TrainConfig, field_docs, field_owners
from dads.errors import (
    DISK_FULL_ERRNOS,
    CheckpointError,
    ConfigError,
    DiskFullError,
    Interrupted,
    NumericsError,
    disk_full,
    disk_full_output,
)
from dads.method import get_method, method_configs, method_for, method_title

EXIT_USAGE = 2
EXIT_NUMERICS = 3
EXIT_DISK_FULL = 4
EXIT_BROKEN_PIPE = 141
"""The reader of stdout went away (``dads train --print-config | head``): no traceback, the shell's
status of a process stopped by SIGPIPE (128 + 13)."""
"""No space left on the device (or quota) writing a run file: the last good checkpoint stays, no
temporary file is left; free space and ``--resume``. For the commands that write outputs and train
nothing (``OUTPUT_COMMANDS``) the line speaks of the command (``errors.disk_full_output``)."""
OUTPUT_COMMANDS = ("plan", "evaluate", "analyze", "export")


def dumps(obj, **kwargs) -> str:
    """``dads.jsonio.dumps``, imported when first used (it imports numpy: parsing does not)."""
    from dads.jsonio import dumps as _dumps

    return _dumps(obj, **kwargs)


def _one_line(message: str) -> str:
    """The message on one line: control characters (newlines included) escaped."""
    return "".join(c if c.isprintable() else ascii(c)[1:-1] for c in str(message))


_RST = re.compile(r"``(.+?)``")


def _plain(text: str) -> str:
    """Help text as the terminal shows it: docstrings' ``literal`` markup dropped, and argparse's
    %-formatting escaped."""
    return _RST.sub(r"\1", text).replace("%", "%%")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, no usage dump
        m = re.match(r"argument (--[\w-]+)(?:/--[\w-]+)?: expected one argument", message)
        if m:  # e.g. --goal -5,3: argparse reads a value starting with '-' as a flag
            flag = m.group(1)
            example = "--goal=-5,3" if flag == "--goal" else f"{flag}=-VALUE"
            message += f" (a value starting with '-' must be attached with '=': write {example})"
        self.exit(EXIT_USAGE, f"dads: error: {_one_line(message)}\n")


_BASELINE_DEFAULTS = ("The defaults shown are TrainConfig's; {what} replace many of them (e.g. the "
                      "episode length and widths), and any flag given overrides both: --print-config "
                      "shows what a run gets.")  # fmt: skip


_CHECKPOINT_HELP = ("a checkpoint of RUN to use instead of its newest (e.g. "
                    "checkpoints/kept/ckpt_002496.npz, one kept by dads train --keep-every; relative to "
                    "RUN or to here)")


def _shown_default(value) -> str:
    if isinstance(value, bool):
        return "on" if value else "off"
    if value == "":
        return "''"
    return f"{value:g}" if isinstance(value, float) else str(value)


def _config_fields(cls: type) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(cls) if f.init and f.name != "method"]


def _add_field_flag(p, f: dataclasses.Field, doc: str, note: str = "", flag: str = "",
                    default=dataclasses.MISSING) -> None:  # fmt: skip
    """The flag of the config field ``f`` (``flag``: another name than --FIELD-NAME; ``default``:
    the one its command shows instead of the field's)."""
    shown = _shown_default(f.default if default is dataclasses.MISSING else default)
    help_text = _plain(f"{doc}{' ' if doc else ''}{note}(default: {shown})")
    kw = {"help": help_text, "default": argparse.SUPPRESS, "dest": f.name}
    flag = flag or "--" + f.name.replace("_", "-")
    if f.type in (bool, "bool"):
        p.add_argument(flag, action=argparse.BooleanOptionalAction, **kw)
    else:
        typ = {"int": int, "float": float, "str": str}.get(str(f.type), f.type)
        p.add_argument(flag, type=typ, metavar=flag[2:].upper().replace("-", "_"), **kw)


def _add_config_flags(p: argparse.ArgumentParser) -> None:
    """One flag per config field, its docstring as help with the field's default appended
    (parsing keeps ``argparse.SUPPRESS``: an absent flag leaves the preset's value): every
    TrainConfig field, then one argument group per method with its own fields (a field several
    methods have, once, in the first one's group), from ``method_configs`` (no method is imported)."""
    shared = p.add_argument_group("fields of every method")
    docs = field_docs()
    for f in _config_fields(TrainConfig):
        _add_field_flag(shared, f, docs.get(f.name, ""))
    added = {f.name for f in _config_fields(TrainConfig)}
    for name, cls in method_configs().items():
        fields = [f for f in _config_fields(cls) if f.name not in added]
        if not fields:
            continue
        about = " ".join((cls.__doc__ or "").split()) if "__doc__" in cls.__dict__ else ""
        also = [f"--{f.name.replace('_', '-')}" for f in _config_fields(cls) if f.name in added]
        about += f" Also {', '.join(also)} (above)." if also else ""
        group = p.add_argument_group(f"{method_title(name)} fields (--algorithm {name})",
                                     _plain(f"{about} A run of another method refuses them.".strip()))
        docs = field_docs(cls)
        for f in fields:
            owners = field_owners(f.name)
            note = f"({' and '.join(method_title(m) for m in owners)}) " if len(owners) > 1 else ""
            _add_field_flag(group, f, docs.get(f.name, ""), note)
            added.add(f.name)


def _add_method_command(sub, name: str, help_text: str, description: str) -> None:
    """The parser of a method's own command (``dads hierarchical|gcrl|mbrl``), generated from its
    config dataclass's ``COMMAND`` (``dads.methods.configs.CommandFlags``) and fields: its shared
    fields, then its own (renamed where ``COMMAND`` says), ``--resume`` and ``--print-config``."""
    cls = method_configs()[name]
    command = cls.COMMAND
    p = sub.add_parser(name, help=help_text, description=description)
    shared_docs, own_docs = field_docs(), field_docs(cls)
    for f in _config_fields(TrainConfig):
        if f.name in command.shared:
            shown = {"env": command.default_env, "run_dir": command.run_dir}.get(f.name)
            _add_field_flag(p, f, shared_docs.get(f.name, ""), default=shown or dataclasses.MISSING)
    for f in _config_fields(cls):
        _add_field_flag(p, f, own_docs.get(f.name, ""), flag=command.flag(f.name))
    p.add_argument("--resume", metavar="RUN", default=None,
                   help=f"continue the {method_title(name)} run in RUN from its newest good checkpoint, "
                        "with its config.json")  # fmt: skip
    p.add_argument("--print-config", action="store_true", help="print the resolved config and exit")


def build_parser(reproduce_details: bool = True) -> argparse.ArgumentParser:
    """The ``dads`` parser. ``reproduce_details=False`` leaves out what only ``dads reproduce``
    needs (its figure names and hours, from ``dads.reproduce``, which imports JAX), so that every
    other command parses, and refuses a bad flag, before JAX is imported."""
    p = _Parser(prog="dads", description="DADS skill discovery and zero-shot planning.",
                epilog="Compiled programs are cached in $XDG_CACHE_HOME/dads/jax (~/.cache/dads/jax): "
                "DADS_JAX_CACHE=DIR moves the cache, DADS_JAX_CACHE=off turns it off.")  # fmt: skip
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_train(sub)
    _add_plan(sub)
    _add_evaluate(sub)
    _add_analyze(sub)
    _add_method_commands(sub)
    _add_reproduce(sub, reproduce_details)
    _add_sweep(sub)
    _add_export_demo(sub)
    return p


def _add_train(sub) -> None:
    """``dads train``."""
    t = sub.add_parser("train", help="learn skills and their skill dynamics",
                       description="Learn skills and their skill dynamics. The defaults shown are "
                       "TrainConfig's; --preset (default point-mass) sets some fields to its own "
                       "values first (dads train --preset P --print-config shows them all), and any "
                       "flag given overrides both.")  # fmt: skip
    t.add_argument("--preset", default=None, choices=list(PRESETS),
                   help="named configuration of the released code (default: point-mass; not with "
                        "--resume, which keeps the run's config)")
    _add_config_flags(t)
    t.add_argument("--print-config", action="store_true", help="print the resolved config and exit")
    t.add_argument("--resume", metavar="RUN", default=None,
                   help="continue the run in RUN from its newest good checkpoint with its config.json; "
                        "only --total-env-steps, --checkpoint-every, --keep-every, --eval-every, "
                        "--stop-when-flat and --progress may change (recorded in RUN/resumes.jsonl)")


def _add_plan(sub) -> None:
    """``dads plan``."""
    pl = sub.add_parser("plan", help="zero-shot: plan in skill space to a goal and execute it")
    pl.add_argument("--run", required=True, help="a training run directory")
    pl.add_argument("--goal", required=True, help="goal x,y, e.g. 10,10 (write --goal=-5,3 for a minus)")
    pl.add_argument("--sparse", action="store_true",
                    help="sparse reward (default the released planner's 5 * 1[||u-g|| < 2])")
    pl.add_argument("--sparse-reward", default="released", choices=["released", "unit"],
                    help="sparse planning reward: 'released' 5 * 1[d < 2] (default) or 'unit' "
                         "1[d <= 1.5]; success is measured at 1.5 either way")
    pl.add_argument("--steps", type=int, default=200, help="episode length (default 200, at most 100,000)")
    pl.add_argument("--seed", type=int, default=0)
    pl.add_argument("--deterministic", action="store_true", help="policy mean instead of sampling")
    pl.add_argument("--video", action="store_true", help="also write an MP4 of the episode")
    pl.add_argument("--out", default=None, help="output directory (default RUN/plans)")


def _add_evaluate(sub) -> None:
    """``dads evaluate``."""
    ev = sub.add_parser("evaluate", help="the paper's navigation protocols, dense and sparse")
    ev.add_argument("--run", required=True, help="a training run directory")
    ev.add_argument("--protocol", required=True, choices=["paper-goals", "random-goals", "distance-sweep"])
    ev.add_argument("--reward", default="both", choices=["dense", "sparse", "both"])
    ev.add_argument("--sparse-reward", default="released", choices=["released", "unit", "both"],
                    help="sparse planning reward: 'released' 5 * 1[d < 2] (default), 'unit' "
                         "1[d <= 1.5], or both (results 'sparse' and 'sparse-unit')")
    ev.add_argument("--seeds", type=int, default=3, help="seeds per goal (default 3, at most 1,000)")
    ev.add_argument("--steps", type=int, default=200, help="episode length (default 200, at most 100,000)")
    ev.add_argument("--scale", type=float, default=1.0, help="multiply every goal (small arenas)")
    ev.add_argument("--num-random", type=int, default=20, help="goals of random-goals (at most 1,000)")
    ev.add_argument("--random-baseline", action="store_true",
                    help="also run random skills instead of the planner")
    ev.add_argument("--along", action="store_true",
                    help="every checkpoint kept along the run (dads train --keep-every) and the newest: "
                         "the curve of Delta and reached against env steps and training hours in "
                         "RUN/eval/along-PROTOCOL/ (curve.csv|json|png); checkpoints evaluated before "
                         "with the same options are not evaluated again")  # fmt: skip
    ev.add_argument("--checkpoint", default=None, metavar="CKPT",
                    help=_CHECKPOINT_HELP)
    ev.add_argument("--out", default=None, help="output directory (default RUN/eval/PROTOCOL, with --along "
                    "RUN/eval/along-PROTOCOL, with --checkpoint RUN/eval/PROTOCOL-CKPT)")  # fmt: skip


def _add_analyze(sub) -> None:
    """``dads analyze``."""
    an = sub.add_parser("analyze", help="figures about the skills (paper fig. 5, 6, appendix)")
    an.add_argument("--run", default=None, help="a training run directory")
    an.add_argument("--checkpoint", default=None, metavar="CKPT", help="with --run: " + _CHECKPOINT_HELP)
    an.add_argument("--at", type=int, default=None, metavar="ENV_STEPS",
                    help="each run at the first checkpoint kept along it (dads train --keep-every) at "
                         "or past ENV_STEPS env steps, instead of its newest: runs compared at equal "
                         "env steps (with --run: out defaults to RUN/analysis-CKPT)")  # fmt: skip
    an.add_argument("--compare", nargs="+", metavar="RUN", default=None,
                    help="instead of --run: skill variance and traces of several runs side by side "
                         "(paper fig. 6); runs with the same label are averaged")
    an.add_argument("--labels", default=None,
                    help="with --compare: comma-separated labels, one per run (default: each run's "
                         "--algorithm)")
    an.add_argument("--steps", type=int, default=None, help="rollout length (default: episode length)")
    an.add_argument("--seed", type=int, default=0)
    an.add_argument("--out", default=None, help="output directory (default RUN/analysis)")
    an.add_argument("--video-skills", default=None, metavar="Z;Z;...",
                    help="with --run: also an MP4 (OUT/skills.mp4) of one episode per skill, one after "
                         "another: continuous skills as 'z0,z1' separated by ';' (e.g. '0.9,0.9;-0.9,-0.9'), "
                         "discrete ones by index ('3;7')")  # fmt: skip
    an.add_argument("--figure", default=None, choices=["hierarchical"],
                    help="with --compare: 'hierarchical' plots Delta against meta-training env "
                         "steps of meta-controller runs, grouped by label (default: the skills "
                         "run's algorithm), with zero-shot MPPI and random skills on the DADS "
                         "skills runs for reference")
    an.add_argument("--seeds", type=int, default=3, help="--figure hierarchical: seeds of the "
                    "reference MPPI and random-skills episodes (default 3)")


def _add_method_commands(sub) -> None:
    """``dads hierarchical``, ``dads gcrl`` and ``dads mbrl``, generated from their config dataclasses."""
    meta = _BASELINE_DEFAULTS.format(what="the skills run and the meta-controller's defaults")
    _add_method_command(sub, "hierarchical", "train a meta-controller that composes a run's frozen skills "
                        "to reach a goal (paper fig. 8 left)",
                        f"Train a meta-controller on a run's frozen skills. {meta}")  # fmt: skip
    gcrl = _BASELINE_DEFAULTS.format(what="GCRL's defaults for --env")
    _add_method_command(sub, "gcrl", "train goal-conditioned SAC on goals in [-10, 10]^2 (paper fig. 8 "
                        "right)", f"Train goal-conditioned SAC. {gcrl}")  # fmt: skip
    mbrl = _BASELINE_DEFAULTS.format(what="MBRL's defaults for --env")
    _add_method_command(sub, "mbrl", "train a PETS-style model-based RL baseline (paper fig. 7)",
                        f"Train a PETS-style model-based RL baseline. {mbrl}")  # fmt: skip


def _add_reproduce(sub, details: bool) -> None:
    """``dads reproduce``; its figure names and hours only with ``details`` (they import JAX)."""
    if details:  # the figures and their hours come from dads.reproduce (it imports JAX)
        from dads.reproduce import FIGURES, HOURS

        hours, figures = ", ".join(f"{f} ~{h} h" for f, h in HOURS.items()), list(FIGURES)
    else:
        hours, figures = "see dads reproduce --help", None
    rp = sub.add_parser("reproduce", help="one paper figure: train what is missing, evaluate every method "
                        "the same way, write PNG + CSV + summary.md")  # fmt: skip
    rp.add_argument("figure", choices=figures)
    rp.add_argument("--scale", default="quick", choices=["quick", "paper"],
                    help="quick: the point-mass, minutes on 2 cores; paper: Ant at the budgets of "
                         f"dads.reproduce.SCALES, per seed on 2 CPU cores: {hours}")  # fmt: skip
    rp.add_argument("--seeds", type=int, default=1, help="training seeds per method (default 1)")
    rp.add_argument("--out", default=None, help="output directory (default results/FIGURE); runs "
                    "already under OUT/runs are reused, interrupted ones resumed")  # fmt: skip
    rp.add_argument("--budget-factor", type=float, default=1.0,
                    help="multiply every training budget (e.g. 0.1 for a smoke test)")
    rp.add_argument("--use", action="append", default=[], metavar="METHOD=RUN",
                    help="an existing skills run standing for METHOD's seed 0 instead of training it, "
                         "METHOD in dads, dads-d, diayn, diayn-d, dads-noxy, diayn-noxy (e.g. "
                         "--use dads=pretrained/ant-xy); repeatable")  # fmt: skip
    rp.add_argument("--goals", type=int, default=None,
                    help="test goals of fig7-mbrl (one SO-MBRL run each, at most 2 at --scale paper) and "
                         "fig8-hierarchical (default: quick 3, paper 6)")  # fmt: skip


def _add_sweep(sub) -> None:
    """``dads sweep``."""
    sw = sub.add_parser("sweep", help="configs x seeds as Ray Tune trials (one machine or a Ray cluster), "
                        "each an ordinary run directory; --report: statistics over seeds")  # fmt: skip
    sw.add_argument("--preset", default="point-mass", choices=list(PRESETS),
                    help="the trials' base config (default point-mass)")
    sw.add_argument("--seeds", default="0", help="seeds of every grid point: A-B or a comma list (default 0)")
    sw.add_argument("--grid", action="append", default=[], metavar="FIELD=V1,V2",
                    help="a TrainConfig field and its values; repeated: the product (e.g. --grid "
                         "num_alt_skills=50,100)")  # fmt: skip
    sw.add_argument("--set", action="append", default=[], metavar="FIELD=V",
                    help="a TrainConfig field fixed for every trial (e.g. --set total_env_steps=20000, "
                         "--set algorithm=diayn)")  # fmt: skip
    sw.add_argument("--algorithm", default=None,
                    help="the same as --set algorithm=... (a baseline takes its own defaults): dads, diayn, "
                         "hierarchical, gcrl, mbrl or a method you registered")  # fmt: skip
    sw.add_argument("--run-dir", default=None, help="the sweep's directory: one run directory per trial")
    sw.add_argument("--address", default=None, help="a running Ray cluster: auto or HOST:PORT (default: "
                    "start Ray on this machine for the sweep)")  # fmt: skip
    sw.add_argument("--cpus-per-trial", type=float, default=1.0,
                    help="CPUs Ray reserves per trial (default 1)")
    sw.add_argument("--gpus-per-trial", type=float, default=0.0,
                    help="GPUs Ray reserves per trial (default 0)")
    sw.add_argument("--max-concurrent", type=int, default=None,
                    help="trials at once (default: as many as the CPUs allow)")
    sw.add_argument("--max-failures", type=int, default=3,
                    help="retries of a trial whose worker dies, each from its newest checkpoint (default 3)")
    sw.add_argument("--report", metavar="DIR", default=None,
                    help="instead of running: the table and learning curves of the sweep in DIR")
    sw.add_argument("--metric", default="eval_reward", help="--report: the metrics.csv column (default "
                    "eval_reward; baselines: eval_delta)")  # fmt: skip
    sw.add_argument("--by", action="append", default=None, metavar="FIELD",
                    help="--report: group by these fields (default: the sweep's --grid fields)")
    sw.add_argument("--out", default=None, help="--report: output directory (default DIR/report)")


def _add_export_demo(sub) -> None:
    """``dads export`` and ``dads demo``."""
    ex = sub.add_parser("export", help="write a run's policy and skill dynamics as a small, "
                        "plan-only run directory (what pretrained/ holds)")
    ex.add_argument("--run", required=True, help="a training run directory")
    ex.add_argument("--checkpoint", default=None, metavar="CKPT",
                    help=_CHECKPOINT_HELP)
    ex.add_argument("--out", required=True, help="output run directory (created; an existing non-empty "
                    "one only with --force, and never one that holds a run)")
    ex.add_argument("--force", action="store_true",
                    help="write into an existing non-empty --out (its files of the same names replaced)")
    d = sub.add_parser("demo", help="learn point-mass skills and plan with them (~2 min on 2 cores)")
    d.add_argument("--run-dir", default="runs/demo")
    d.add_argument("--total-env-steps", type=int, default=None)
    d.add_argument("--seed", type=int, default=0)

def _overrides(ns: argparse.Namespace) -> dict:
    names = {f.name for cls in (TrainConfig, *method_configs().values()) for f in _config_fields(cls)}
    return {k: v for k, v in vars(ns).items() if k in names and v is not None}


def _resume_config(resume: str, overrides: dict) -> TrainConfig:
    """The config of ``--resume RUN``: its config.json with the flags given, of which only
    ``config.CHANGEABLE_ON_RESUME`` may change a value (any other: one line naming it)."""
    cfg_path = Path(resume) / "config.json"
    if not cfg_path.is_file():
        from dads.run_files import stopped_before_config

        if stopped_before_config(resume):  # killed between its lock and its config.json
            raise ConfigError(f"--resume {resume}: this run was stopped before it wrote its config.json "
                              f"(nothing was trained): start it again with dads train --run-dir {resume}")
        raise ConfigError(f"--resume {resume}: not a dads run directory (no config.json)")
    from dads.config import resume_changes
    from dads.run_files import load_config_file

    saved = load_config_file(cfg_path)  # damaged or hand-edited: one line
    run_dir = overrides.pop("run_dir", resume)
    try:  # the same directory however it is written (runs/../runs/f1)
        same = Path(run_dir).resolve() == Path(resume).resolve()
    except (OSError, RuntimeError, ValueError):  # a symlink loop, a NUL byte
        same = False
    if not same:
        raise ConfigError("--run-dir cannot differ from --resume RUN")
    cfg = saved.replace(**{**overrides, "run_dir": resume})  # another method's flag: one line
    resume_changes(saved, cfg, f"--resume {resume}")
    return cfg.validate()


def _run_training(cfg: TrainConfig, ns: argparse.Namespace) -> int:
    if ns.print_config:
        print(cfg.to_json())
        return 0
    from dads.trainer import train

    summary = train(cfg, resume=ns.resume is not None)
    print(dumps(summary, indent=2))
    return 0


def cmd_train(ns: argparse.Namespace) -> int:
    overrides = _overrides(ns)
    if ns.resume is not None:
        if ns.preset is not None:
            raise ConfigError(f"--preset cannot be given with --resume: the run keeps its config.json "
                              f"(dads train --resume {ns.resume} without --preset)")  # fmt: skip
        cfg = _resume_config(ns.resume, overrides)
    else:
        from dads.experiment import DEFAULT_PRESET, resolve_config

        preset = PRESETS[ns.preset or DEFAULT_PRESET]
        algorithm = overrides.get("algorithm") or preset.get("algorithm", "dads")
        if get_method(algorithm).trained_by:  # a method with its own command
            raise ConfigError(get_method(algorithm).trained_by)
        cfg = resolve_config(ns.preset, **overrides)  # the resolver of dads.train: the same config
    return _run_training(cfg, ns)


def _resume_method_run(ns: argparse.Namespace, algorithm: str, given: dict) -> TrainConfig:
    """The config of ``dads hierarchical|gcrl|mbrl --resume RUN``: its method's fields and env come
    from its config.json (given ones are refused in one line), the rest as ``dads train --resume``."""
    cls = method_configs()[algorithm]
    fixed = {f.name for f in _config_fields(cls)} | {"env"}
    dropped = [cls.COMMAND.flag(k) for k in given if k in fixed]
    if dropped:
        raise ConfigError(f"--resume takes {', '.join(dropped)} from the run's config.json; "
                          f"drop {' and '.join(dropped)}")  # fmt: skip
    cfg = _resume_config(ns.resume, given)
    if method_for(cfg) is not get_method(algorithm):
        raise ConfigError(f"--resume {ns.resume}: not a {method_title(algorithm)} run (resume it with "
                          f"dads {method_for(cfg).command})")  # fmt: skip
    return cfg


def _method_config(algorithm: str, given: dict) -> TrainConfig:
    """A new run of ``dads ALGORITHM``: the method's defaults for ``--env`` with the flags given."""
    command = method_configs()[algorithm].COMMAND
    values = {"run_dir": command.run_dir, **given}
    env = values.pop("env", command.default_env)
    return get_method(algorithm).defaults(env, values).validate()


def cmd_hierarchical(ns: argparse.Namespace) -> int:
    given = _overrides(ns)
    if ns.resume is not None:
        return _run_training(_resume_method_run(ns, "hierarchical", given), ns)
    if "skills_run" not in given or "goal" not in given:
        raise ConfigError("dads hierarchical needs --run SKILLS_RUN and --goal X,Y (or --resume RUN)")
    if not Path(given["skills_run"]).is_dir():
        raise ConfigError(f"--run {given['skills_run']}: no such run directory")
    cfg = _method_config("hierarchical", given)
    _goal_reachable(cfg)
    return _run_training(cfg, ns)


def cmd_gcrl(ns: argparse.Namespace) -> int:
    given = _overrides(ns)
    if ns.resume is not None:
        return _run_training(_resume_method_run(ns, "gcrl", given), ns)
    return _run_training(_method_config("gcrl", given), ns)


def cmd_mbrl(ns: argparse.Namespace) -> int:
    given = _overrides(ns)
    if ns.resume is not None:
        return _run_training(_resume_method_run(ns, "mbrl", given), ns)
    cfg = _method_config("mbrl", given)
    _goal_reachable(cfg)
    return _run_training(cfg, ns)


def _goal_reachable(cfg: TrainConfig) -> None:
    """A training goal (meta-controller, SO-MBRL) the point-mass cannot reach is refused at once."""
    goal = getattr(cfg.method, "goal", "")
    if goal:
        from dads.tasks import parse_goal

        _reachable(cfg.flat(), [parse_goal(goal)], f"--goal {goal}")


def _positive(name: str, value: float, at_most: float | None = None) -> None:
    if not value > 0:
        raise ConfigError(f"--{name} must be > 0, got {value}")
    if at_most is not None and value > at_most:  # a documented upper bound (dads.tasks)
        raise ConfigError(f"--{name} must be <= {at_most:,}, got {value:,}")


def _load(run: str, checkpoint: Path | None = None):
    """The run (its newest checkpoint, or ``checkpoint``: ``_checkpoint_file``'s)."""
    from dads.runs import load_run

    if not Path(run).is_dir():
        raise ConfigError(f"--run {run}: no such run directory")
    return load_run(run, checkpoint)


def _checkpoint_file(run: str, checkpoint: str | None) -> Path | None:
    """``--checkpoint`` as a file: the path as given, else relative to the run; refused in one line
    when it is neither, or not a checkpoint of this run (outside its checkpoints/)."""
    if checkpoint is None:
        return None
    given = Path(checkpoint)
    path = given if given.is_file() else Path(run) / given
    if not path.is_file():
        raise ConfigError(f"--checkpoint {checkpoint}: no such file (here or in {run})")
    from dads.runs import checkpoint_dir

    if not path.resolve().is_relative_to(checkpoint_dir(Path(run)).resolve()):
        raise ConfigError(f"--checkpoint {checkpoint}: not one of {run}'s checkpoints (they are under "
                          f"{checkpoint_dir(Path(run))})")  # fmt: skip
    return path


def _kept_at(run: str, env_steps: int) -> Path:
    """``--at``: the run's first kept checkpoint at or past ``env_steps`` (``runs.kept_at``)."""
    _positive("at", env_steps)
    from dads.runs import kept_at

    return kept_at(Path(run), env_steps)


def _shipped_run(ns: argparse.Namespace) -> None:
    """``--run NAME`` of a shipped skill set (``dads.shipped``): the run is the package's copy, and
    the outputs go to ``dads-out/NAME/`` (``_out_base``), never into the installed package."""
    from dads.shipped import OUT_ROOT, find

    run = getattr(ns, "run", None)
    found = find(run) if isinstance(run, str) and run else None
    if found is not None:
        ns.out_base, ns.run = OUT_ROOT / run, str(found)
    skills_run = getattr(ns, "skills_run", None)  # dads hierarchical --run NAME: its frozen skills
    if isinstance(skills_run, str) and skills_run:
        ns.skills_run = str(find(skills_run) or skills_run)
    if getattr(ns, "compare", None):  # dads analyze --compare NAME ...
        ns.compare = [str(find(r) or r) for r in ns.compare]


def _out_base(ns: argparse.Namespace) -> Path:
    """Where a command's default outputs go: the run directory, or for a shipped skill set
    ``dads-out/NAME``."""
    return Path(getattr(ns, "out_base", None) or ns.run)


def _peek(run: str) -> dict:
    """A run's config.json alone, read before anything is loaded (so that what it settles is
    refused at once), as a flat dict of its fields: the same one-line errors as loading the run."""
    from dads.run_files import load_config_file

    path = Path(run)
    if not path.is_dir():
        raise ConfigError(f"--run {run}: no such run directory")
    if not (path / "config.json").is_file():
        raise ConfigError(f"{run} is not a dads run directory (no config.json)")
    return load_config_file(path / "config.json").flat()


def _can_plan(run: str, cfg: dict) -> None:
    """plan and evaluate need a run whose method acts towards goals (``Method.navigator``)."""
    navigator = get_method(cfg.get("algorithm", "dads")).navigator
    if isinstance(navigator, str):
        raise ConfigError(f"{run}: this is {navigator}")


def _reachable(cfg: dict, goals, what: str) -> None:
    from dads.tasks import arena_refusal

    why = arena_refusal(goals, cfg.get("env", ""), float(cfg.get("arena_size", 10.0)))
    if why is not None:
        raise ConfigError(f"{what}: {why}")


def cmd_plan(ns: argparse.Namespace) -> int:
    from dads.tasks import MAX_STEPS, parse_goal

    try:
        goal = parse_goal(ns.goal)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    _positive("steps", ns.steps, MAX_STEPS)
    saved = _peek(ns.run)
    _can_plan(ns.run, saved)
    _reachable(saved, [goal], f"--goal {ns.goal}")
    out = Path(ns.out or _out_base(ns) / "plans")
    _writable(out)
    from dads.zero_shot import plan

    report = plan(_load(ns.run), goal, out, sparse=ns.sparse, sparse_reward=ns.sparse_reward, steps=ns.steps,
                  seed=ns.seed, deterministic=ns.deterministic, video=ns.video, run_dir=ns.run)  # fmt: skip
    print(dumps(report, indent=2))
    return 0


def cmd_evaluate(ns: argparse.Namespace) -> int:
    from dads.tasks import MAX_GOALS, MAX_SEEDS, MAX_STEPS

    bounds = {"seeds": MAX_SEEDS, "steps": MAX_STEPS, "scale": None, "num_random": MAX_GOALS}
    for name, bound in bounds.items():
        _positive(name.replace("_", "-"), getattr(ns, name), bound)
    saved = _peek(ns.run)
    _can_plan(ns.run, saved)
    from dads.protocols import goal_set

    goals = goal_set(ns.protocol, num_random=ns.num_random) * ns.scale
    arena = float(saved.get("arena_size", 10.0))
    far = float(abs(goals).max()) if len(goals) else 0.0
    hint = f" (--scale {arena / (far / ns.scale):.2g} fits them in)" if far else ""
    _reachable(saved, goals, f"--protocol {ns.protocol} --scale {ns.scale:g}{hint}")
    rewards = ("dense", "sparse") if ns.reward == "both" else (ns.reward,)
    sparse = {"released": ("sparse",), "unit": ("sparse-unit",), "both": ("sparse", "sparse-unit")}
    rewards = tuple(x for r in rewards for x in (sparse[ns.sparse_reward] if r == "sparse" else (r,)))
    if ns.along and ns.checkpoint is not None:
        raise ConfigError("--checkpoint names one checkpoint, --along every kept one: give one of them")
    if ns.along:
        from dads.protocols import along_checkpoints, evaluate_along

        checkpoints = along_checkpoints(Path(ns.run))  # refused in one line before any work
        out = Path(ns.out or _out_base(ns) / "eval" / f"along-{ns.protocol}")
        _writable(out)
        curve = evaluate_along(Path(ns.run), ns.protocol, out, rewards, tuple(range(ns.seeds)), ns.steps,
                               ns.scale, ns.random_baseline, ns.num_random, checkpoints,
                               log=lambda m: print(m, file=sys.stderr))  # fmt: skip
        print(dumps({"out": str(out), **curve}, indent=2))
        return 0
    checkpoint = _checkpoint_file(ns.run, ns.checkpoint)
    default = ns.protocol if checkpoint is None else f"{ns.protocol}-{checkpoint.stem}"
    out = Path(ns.out or _out_base(ns) / "eval" / default)
    _writable(out)
    run = _load(ns.run, checkpoint)
    from dads.protocols import evaluate_protocol

    summary = evaluate_protocol(run, ns.protocol, out, rewards, tuple(range(ns.seeds)), ns.steps,
                                ns.scale, ns.random_baseline, ns.num_random)  # fmt: skip
    print(dumps({"out": str(out), "env_steps": run.meta.get("env_steps"), **summary["results"]}, indent=2))
    return 0


def cmd_analyze(ns: argparse.Namespace) -> int:
    if ns.steps is not None:
        _positive("steps", ns.steps)
    if (ns.run is None) == (ns.compare is None):
        raise ConfigError("give either --run RUN or --compare RUN [RUN ...]")
    if ns.figure is not None and ns.compare is None:
        raise ConfigError("--figure needs --compare RUN [RUN ...]")
    if ns.compare is not None:
        if ns.video_skills is not None:
            raise ConfigError("--video-skills needs --run RUN (one run's skills)")
        if ns.checkpoint is not None:
            raise ConfigError("--checkpoint needs --run RUN (one run's checkpoint)")
        return _compare(ns)
    if ns.at is not None and ns.checkpoint is not None:
        raise ConfigError("--checkpoint names one checkpoint, --at the one kept at ENV_STEPS: give one of "
                          "them")  # fmt: skip
    saved = _peek(ns.run)
    _skills_run_only(ns.run, saved.get("algorithm", "dads"))
    from dads.analysis import analyze, parse_skills, skills_video
    from dads.skills import SkillPrior

    video_skills = None  # settled by config.json alone, before the run loads
    if ns.video_skills is not None:
        try:
            prior = SkillPrior(str(saved.get("skill_type", "continuous")), int(saved.get("skill_dim", 2)))
        except (TypeError, ValueError):
            prior = None  # a config.json that loading refuses below, in one line
        video_skills = None if prior is None else parse_skills(ns.video_skills, prior)
    checkpoint = _checkpoint_file(ns.run, ns.checkpoint) if ns.at is None else _kept_at(ns.run, ns.at)
    default = "analysis" if checkpoint is None else f"analysis-{checkpoint.stem}"
    out = Path(ns.out or _out_base(ns) / default)
    _writable(out)
    run = _load(ns.run, checkpoint)
    if ns.video_skills is not None and video_skills is None:
        video_skills = parse_skills(ns.video_skills, run.models.prior)
    report = {"out": str(out), **analyze(run, out, ns.steps, ns.seed)}
    if video_skills is not None:
        steps = ns.steps or run.models.cfg.episode_length
        report["video"] = str(skills_video(run, video_skills, steps, out / "skills.mp4", ns.seed))
    print(dumps(report, indent=2))
    return 0


def _skills_run_only(path: str, algorithm: str) -> None:
    """analyze and --compare read skills; the runs of methods with none are refused in one line."""
    no_skills = get_method(algorithm).no_skills
    if no_skills:
        raise ConfigError(f"{path} is {no_skills}")


def cmd_export(ns: argparse.Namespace) -> int:
    no_export = get_method(_peek(ns.run).get("algorithm", "dads")).no_export
    if no_export:  # settled by config.json alone, before anything loads
        raise ConfigError(no_export)
    out = Path(ns.out)
    if out.resolve() == Path(ns.run).resolve():
        raise ConfigError("--out must differ from --run")
    from dads.run_files import holds_run

    held = holds_run(out)
    if held:
        raise ConfigError(f"--out {out} holds a run ({held}): dads export never writes into a run "
                          "directory; choose a new --out")  # fmt: skip
    if out.is_dir() and any(out.iterdir()) and not ns.force:
        raise ConfigError(f"--out {out} exists and is not empty; choose a new --out, or --force to write "
                          "into it")  # fmt: skip
    checkpoint = _checkpoint_file(ns.run, ns.checkpoint)
    _writable(out)
    run = _load(ns.run, checkpoint)  # a run with no loadable checkpoint is refused here, in one line
    from dads.runs import export_run

    path = export_run(ns.run, out, checkpoint, run=run)
    print(dumps({"out": str(out), "model": str(path), "bytes": path.stat().st_size}, indent=2))
    return 0


def _compare(ns: argparse.Namespace) -> int:
    if ns.figure == "hierarchical":
        return _hierarchical_figure(ns)
    saved = [_peek(r) for r in ns.compare]  # everything below is settled before a model loads
    for path, cfg in zip(ns.compare, saved, strict=True):
        _skills_run_only(path, cfg.get("algorithm", "dads"))
    labels = ns.labels.split(",") if ns.labels else [cfg.get("algorithm", "dads") for cfg in saved]
    if len(labels) != len(saved) or not all(labels):
        raise ConfigError(f"--labels must give one non-empty label per run ({len(saved)}), got {ns.labels!r}")
    if ns.out is None:
        raise ConfigError("--compare needs --out DIR")
    checkpoints = [None if ns.at is None else _kept_at(r, ns.at) for r in ns.compare]
    out = Path(ns.out)
    _writable(out)
    runs = [_load(r, c) for r, c in zip(ns.compare, checkpoints, strict=True)]
    from dads.analysis import compare

    print(dumps({"out": str(out), **compare(runs, labels, out, ns.steps, ns.seed)}, indent=2))
    return 0


def _hierarchical_figure(ns: argparse.Namespace) -> int:
    _positive("seeds", ns.seeds)
    if ns.at is not None:
        raise ConfigError("--at picks a skills run's checkpoint; --figure hierarchical reads the "
                          "meta-controllers' metrics.csv")  # fmt: skip
    for r in ns.compare:  # their configs and metrics are all the figure reads (no checkpoints)
        if not Path(r).is_dir():
            raise ConfigError(f"--run {r}: no such run directory")
    labels = ns.labels.split(",") if ns.labels else None
    if labels is not None and (len(labels) != len(ns.compare) or not all(labels)):
        raise ConfigError(f"--labels must give one non-empty label per run ({len(ns.compare)}), "
                          f"got {ns.labels!r}")  # fmt: skip
    if ns.out is None:
        raise ConfigError("--compare needs --out DIR")
    out = Path(ns.out)
    _writable(out)
    from dads.analysis import hierarchical_figure

    result = hierarchical_figure([Path(r) for r in ns.compare], out, labels, seeds=tuple(range(ns.seeds)))
    print(dumps({"out": str(out), **result}, indent=2))
    return 0


def _writable(path: Path) -> None:
    """Create the output directory and check that a file can be written in it (before any work)."""
    import tempfile

    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as e:
        raise ConfigError(f"cannot write output directory {path}: {e.strerror}") from None


def cmd_reproduce(ns: argparse.Namespace) -> int:
    from dads.reproduce import Reproduction, reproduce

    out = Path(ns.out or Path("results") / ns.figure)
    use = {}
    for item in ns.use:
        method, sep, run = item.partition("=")
        if not sep or not run:
            raise ConfigError(f"--use takes METHOD=RUN, got {item!r}")
        from dads.shipped import find

        use[method] = str(find(run) or run)  # a shipped skill set by name, as --run NAME
    Reproduction(ns.figure, ns.scale, ns.seeds, out, ns.budget_factor, goals=ns.goals, use=use)  # validates
    _writable(out)
    result = reproduce(ns.figure, ns.scale, ns.seeds, out, ns.budget_factor,
                       log=lambda m: print(m, file=sys.stderr), goals=ns.goals, use=use)  # fmt: skip
    print(dumps({"out": str(out), **{k: v for k, v in result.items() if k != "runs"}}, indent=2,
                     default=float))  # fmt: skip
    return 0


def cmd_sweep(ns: argparse.Namespace) -> int:
    from dads.sweep import Sweep, report, run_sweep

    if ns.report is not None:
        if ns.run_dir is not None or ns.grid or ns.set:
            raise ConfigError("--report DIR reads a finished sweep; drop --run-dir, --grid and --set")
        print(dumps(report(Path(ns.report), ns.metric, ns.by, ns.out and Path(ns.out)), indent=2))
        return 0
    if ns.run_dir is None:
        raise ConfigError("dads sweep needs --run-dir DIR (or --report DIR)")
    sets = ns.set + ([f"algorithm={ns.algorithm}"] if ns.algorithm else [])
    sweep = Sweep.from_args(ns.preset, ns.seeds, ns.grid, sets, ns.run_dir)
    log = lambda m: print(m, file=sys.stderr)  # noqa: E731
    result = run_sweep(sweep, ns.address, ns.cpus_per_trial, ns.gpus_per_trial, ns.max_concurrent,
                       ns.max_failures, log=log)  # fmt: skip
    if not result["failed"]:
        try:
            result["report"] = report(sweep.run_dir, ns.metric, ns.by, ns.out and Path(ns.out))["out"]
        except ConfigError as e:
            log(f"no report: {e}")
    print(dumps(result, indent=2))
    for name, why in result["failed"].items():
        print(f"dads: error: trial {name} failed: {_one_line(why)}", file=sys.stderr)
    return 1 if result["failed"] else 0


def cmd_demo(ns: argparse.Namespace) -> int:
    from dads.demo import run_demo

    run_demo(Path(ns.run_dir), total_env_steps=ns.total_env_steps, seed=ns.seed)
    return 0


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MPLBACKEND", "Agg")
    args = sys.argv[1:] if argv is None else list(argv)
    ns = build_parser(reproduce_details="reproduce" in args).parse_args(args)
    _shipped_run(ns)
    from dads.jax_cache import enable

    enable()  # before anything compiles: DADS_JAX_CACHE=DIR moves it, =off turns it off
    try:
        commands = {"train": cmd_train, "plan": cmd_plan, "evaluate": cmd_evaluate,
                    "analyze": cmd_analyze, "export": cmd_export, "demo": cmd_demo,
                    "hierarchical": cmd_hierarchical, "gcrl": cmd_gcrl, "mbrl": cmd_mbrl,
                    "reproduce": cmd_reproduce, "sweep": cmd_sweep}  # fmt: skip
        code = commands[ns.command](ns)
        sys.stdout.flush()  # a reader that went away (dads ... | head) shows here, not at exit
        return code
    except BrokenPipeError:  # nothing is lost: the command's files were written before its output
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # the exit's flush writes nowhere
        return EXIT_BROKEN_PIPE
    except (ConfigError, CheckpointError) as e:
        print(f"dads: error: {_one_line(e)}", file=sys.stderr)
        return EXIT_USAGE
    except NumericsError as e:  # a diverged run; its last good checkpoint is kept
        print(f"dads: error: {_one_line(e)}", file=sys.stderr)
        return EXIT_NUMERICS
    except OSError as e:  # DiskFullError, or a write that ran out of space outside the atomic writers
        if e.errno not in DISK_FULL_ERRNOS:
            raise
        if ns.command in OUTPUT_COMMANDS:  # no training run: the line speaks of the command
            e = disk_full_output(ns.command, getattr(e, "path", None) or e.filename)
        elif not isinstance(e, DiskFullError):
            e = disk_full(e.filename, getattr(ns, "resume", None) or getattr(ns, "run_dir", None))
        print(f"dads: error: {_one_line(e)}", file=sys.stderr)
        return EXIT_DISK_FULL
    except Interrupted as e:  # SIGINT/SIGTERM during training: its checkpoint was written
        print(f"dads: {_one_line(e)}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("dads: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
