"""MkDocs hook: pages generated from the code at build time, so they cannot drift from it.

- ``<!-- dads:cli -->`` (docs/cli.md) becomes the help of ``dads`` and of every subcommand, as
  ``dads.cli.build_parser()`` formats it (the same text ``dads COMMAND --help`` prints).
- ``<!-- dads:claims -->`` becomes the paper's claims table of results/claims.json
  (``claims.py`` beside this file, which also writes README.md's copy).
- ``<!-- dads:columns MODULE:NAME -->`` becomes the list of metric columns held by the list
  ``NAME`` of module ``MODULE`` (e.g. ``dads.metrics:COLUMNS``), in the order of metrics.csv.

- ``<!-- dads:results NAME -->`` becomes the table of results/NAME.json (its ``columns`` and
  ``rows``, as the command that measured them wrote them; the file keeps the provenance);
  ``<!-- dads:results NAME:KEY -->`` the table the file holds under ``KEY`` (its own ``columns``
  and ``rows``, e.g. a second measurement the same command wrote).

An unknown marker, module, name or results file fails the build (mkdocs reports the exception).
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys
from pathlib import Path

WIDTH = "100"  # argparse wraps help at $COLUMNS
MARKER = re.compile(r"<!-- dads:(\w+)(?: ([\w.:-]+))? -->")


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _help_block(parser: argparse.ArgumentParser) -> str:
    text = parser.format_help().rstrip()
    return "```text\n" + text + "\n```"


def cli_reference() -> str:
    os.environ["COLUMNS"] = WIDTH
    from dads.cli import build_parser

    parser = build_parser()
    subs = _subcommands(parser)
    out = ["## dads", "", _help_block(parser), ""]
    for name, sub in subs.items():
        out += [f"## dads {name}", "", _help_block(sub), ""]
    return "\n".join(out)


def columns(ref: str) -> str:
    module, _, name = ref.partition(":")
    cols = getattr(importlib.import_module(module), name)
    return ", ".join(f"`{c}`" for c in cols)


def claims_table(page) -> str:
    sys.path.insert(0, str(Path(__file__).parent))
    import claims

    depth = page.file.src_uri.count("/")
    return claims.table("../" * depth, commands=True)


def results_data(ref: str) -> dict:
    """The table ``ref`` names: results/NAME.json for ``NAME``, its ``KEY`` entry for ``NAME:KEY``
    (ValueError naming the file when it has no such table)."""
    import json

    name, _, key = ref.partition(":")
    path = Path(__file__).parents[2] / "results" / f"{name}.json"
    data = json.loads(path.read_text())
    if key:
        if not isinstance(data.get(key), dict) or "columns" not in data[key]:
            raise ValueError(f"{path}: no table under {key!r} (a dict of columns and rows)")
        data = data[key]
    return data


def results_table(ref: str) -> str:
    data = results_data(ref)
    for row in data["rows"]:
        if len(row) != len(data["columns"]):
            raise ValueError(f"results {ref}: a row of {len(row)} cells under {len(data['columns'])} columns")
    lines = ["| " + " | ".join(data["columns"]) + " |", "|" + "---|" * len(data["columns"])]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in data["rows"]]
    return "\n".join(lines)


def on_page_markdown(markdown: str, page, config, files) -> str:
    def replace(m: re.Match) -> str:
        kind, arg = m.group(1), m.group(2)
        if kind == "cli":
            return cli_reference()
        if kind == "claims":
            return claims_table(page)
        if kind == "columns" and arg:
            return columns(arg)
        if kind == "results" and arg:
            return results_table(arg)
        raise ValueError(f"{page.file.src_uri}: unknown marker {m.group(0)}")

    return MARKER.sub(replace, markdown)
