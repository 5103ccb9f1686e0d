"""The paper's claims table, generated from results/claims.json.

    python docs/hooks/claims.py           # rewrite the table between the markers in README.md
    python docs/hooks/claims.py --check   # exit 1 when README.md's table is not the data's

The documentation's copy (the marker ``<!-- dads:claims -->`` on the Reproduction page) is
rendered by the mkdocs hook at build time; tests/test_docs.py checks README.md's.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "results" / "claims.json"
START, END = "<!-- claims:start (generated from results/claims.json) -->", "<!-- claims:end -->"
BADGE = {"reproduced": "**reproduced**", "partial": "partial", "contradicted": "**contradicted**",
         "untested": "untested"}  # fmt: skip


def load() -> list[dict]:
    data = json.loads(DATA.read_text())
    for row in data["claims"]:
        if row["verdict"] not in data["verdicts"]:
            raise ValueError(f"{DATA}: unknown verdict {row['verdict']!r} for {row['claim']!r}")
    return data["claims"]


def table(link_prefix: str, commands: bool = False) -> str:
    """The markdown table, one short row per claim; the claim links to ``link_prefix +
    row['page']`` (its detail). ``commands``: with the command column (the Reproduction page)."""
    head = ["the paper's claim", "fig.", "ours, per training seed", "IQM [95%]", "verdict", "CPU-h"]
    head += ["command"] if commands else []
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in load():
        cells = [f"[{r['claim']}]({link_prefix}{r['page']})", r["figure"], r["per_seed"], r["iqm"] or "—",
                 BADGE[r["verdict"]], r["cpu_hours"] or "—"]  # fmt: skip
        cells += [f"`{r['command']}`"] if commands else []
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


NUMBER = re.compile(r"(?<![\d.])-?\d+\.\d+")  # a range "0.7-1.8" is two numbers


def unsourced(row: dict) -> list[str]:
    """The numbers of a row's values (``per_seed``, ``iqm``) that none of its ``sources`` holds
    (a source's number rounded to as many decimals as the row writes)."""
    found: list[float] = []
    for name in row["sources"]:
        found += [float(x) for x in NUMBER.findall((ROOT / name).read_text())]
    missing = []
    for text in NUMBER.findall(f"{row['per_seed']} {row['iqm']}"):
        decimals = len(text.split(".")[1])
        if not any(round(v, decimals) == float(text) for v in found):
            missing.append(text)
    return missing


def readme_block() -> str:
    return f"{START}\n{table('docs/')}\n{END}"


def current_readme_block(text: str) -> str:
    a, b = text.index(START), text.index(END) + len(END)
    return text[a:b]


def main(argv: list[str]) -> int:
    path = ROOT / "README.md"
    text = path.read_text()
    if "--check" in argv:
        ok = current_readme_block(text) == readme_block()
        if not ok:
            print("README.md's claims table differs from results/claims.json: "
                  "run python docs/hooks/claims.py")
        return 0 if ok else 1
    path.write_text(text.replace(current_readme_block(text), readme_block()))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
