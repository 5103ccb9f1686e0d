"""Command line: ``dads train`` and ``dads demo``.

Every TrainConfig field is a flag (``--total-env-steps 200000``); booleans take
``--flag``/``--no-flag``. Bad input gives one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path

from dads.config import PRESETS, ConfigError, TrainConfig, field_docs, preset_config

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, no usage dump
        self.exit(EXIT_USAGE, f"dads: error: {message}\n")


def _add_config_flags(p: argparse.ArgumentParser) -> None:
    docs = field_docs()
    for f in dataclasses.fields(TrainConfig):
        flag = "--" + f.name.replace("_", "-")
        kw = {"help": docs.get(f.name, ""), "default": argparse.SUPPRESS, "dest": f.name}
        if f.type in (bool, "bool"):
            p.add_argument(flag, action=argparse.BooleanOptionalAction, **kw)
        else:
            typ = {"int": int, "float": float, "str": str}.get(str(f.type), f.type)
            p.add_argument(flag, type=typ, metavar=f.name.upper(), **kw)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="dads", description="DADS skill discovery and zero-shot planning.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    t = sub.add_parser("train", help="learn skills and their skill dynamics")
    t.add_argument("--preset", default="point-mass", choices=list(PRESETS),
                   help="named configuration of the released code (default: point-mass)")
    _add_config_flags(t)
    t.add_argument("--print-config", action="store_true", help="print the resolved config and exit")
    d = sub.add_parser("demo", help="train point-mass skills (<5 min on 2 cores) and plot them")
    d.add_argument("--run-dir", default="runs/demo")
    d.add_argument("--total-env-steps", type=int, default=None)
    d.add_argument("--seed", type=int, default=0)
    return p


def _overrides(ns: argparse.Namespace) -> dict:
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    return {k: v for k, v in vars(ns).items() if k in names}


def cmd_train(ns: argparse.Namespace) -> int:
    cfg = preset_config(ns.preset, **_overrides(ns)).validate()
    if ns.print_config:
        print(cfg.to_json())
        return 0
    from dads.trainer import train

    summary = train(cfg)
    print(json.dumps(summary, indent=2))
    return 0


def cmd_demo(ns: argparse.Namespace) -> int:
    from dads.demo import run_demo

    run_demo(Path(ns.run_dir), total_env_steps=ns.total_env_steps, seed=ns.seed)
    return 0


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MPLBACKEND", "Agg")
    ns = build_parser().parse_args(argv)
    try:
        return {"train": cmd_train, "demo": cmd_demo}[ns.command](ns)
    except ConfigError as e:
        print(f"dads: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("dads: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
