"""The front door: README.md as a landing page, the documentation's nav, the claims table as
data, the results tables as data (results/*.json), and no lab notebook (dates, issue numbers) in
the README, docs, bench/ or the shipped cards (src/dads/pretrained/*/README.md). The site itself is
built and checked by `make test` (`mkdocs build --strict`, the Makefile's docs-check)."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _claims_module():
    spec = importlib.util.spec_from_file_location("claims", DOCS / "hooks" / "claims.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_readme_is_a_landing_page():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    for needed in ("https://arxiv.org/abs/1907.01657", "https://github.com/google-research/dads",
                   "@inproceedings", "make demo", "make test", "LICENSE"):  # fmt: skip
        assert needed in text, needed
    head = "\n".join(text.splitlines()[:80])  # the claims table starts on the first screens
    assert "## The paper's claims" in head


def test_license_and_citation_are_present():
    assert "Apache License" in (ROOT / "LICENSE").read_text()
    assert "Version 2.0" in (ROOT / "LICENSE").read_text()
    cff = (ROOT / "CITATION.cff").read_text()
    assert "cff-version:" in cff and "preferred-citation:" in cff
    assert "Dynamics-Aware Unsupervised Discovery of Skills" in cff


def test_the_readmes_claims_table_is_generated_from_its_data():
    claims = _claims_module()
    text = (ROOT / "README.md").read_text()
    assert claims.current_readme_block(text) == claims.readme_block(), (
        "README.md's claims table differs from results/claims.json: run python docs/hooks/claims.py")


def test_every_claim_has_a_known_verdict_and_an_existing_evidence_page():
    data = json.loads((ROOT / "results" / "claims.json").read_text())
    assert data["claims"]
    for row in data["claims"]:
        assert row["verdict"] in ("reproduced", "partial", "contradicted", "untested"), row
        page = row["page"].split("#")[0]
        assert (DOCS / page).is_file(), row["page"]


def test_every_number_of_a_claims_row_is_in_its_sources_and_a_made_up_one_is_not():
    claims = _claims_module()
    rows = claims.load()
    for row in rows:
        assert row["per_seed"] and row["command"] and row["sources"], row["claim"]
        for name in row["sources"]:
            assert (ROOT / name).is_file(), name
        assert claims.unsourced(row) == [], row["claim"]
    made_up = {**rows[0], "per_seed": rows[0]["per_seed"] + "; 0.123456"}
    assert claims.unsourced(made_up) == ["0.123456"]


def test_the_claims_table_fails_on_an_unknown_verdict(tmp_path, monkeypatch):
    claims = _claims_module()
    data = json.loads((ROOT / "results" / "claims.json").read_text())
    data["claims"][0]["verdict"] = "sort of"
    bad = tmp_path / "claims.json"
    bad.write_text(json.dumps(data))
    monkeypatch.setattr(claims, "DATA", bad)
    with pytest.raises(ValueError, match="unknown verdict"):
        claims.table("")


def _nav_pages() -> set[str]:
    nav = (ROOT / "mkdocs.yml").read_text().split("\nnav:\n", 1)[1]
    return set(re.findall(r":\s*([\w/.-]+\.md)\s*$", nav, flags=re.M))


def test_every_page_is_in_the_nav():
    pages = {p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md")}
    pages = {p for p in pages if not p.startswith(("reproduction/", "hooks/"))}  # data, the build's code
    nav = _nav_pages()
    assert pages - nav == set(), "pages missing from mkdocs.yml's nav"
    assert nav - pages == set(), "nav entries without a page"


NOTEBOOK = [
    (re.compile(r"\b20\d\d-\d\d-\d\d\b"), "a date"),
    (re.compile(r"\b[Ii]ssue \d+"), "an issue number"),
    (re.compile(r"\bspec sections? \d"), "a spec section"),
    (re.compile(r"\b[Ss]ession \d+"), "a session"),
]
# the reliability page belongs to its own owner's clean-up
EXEMPT = {"docs/reliability.md"}


def _product_files():
    yield ROOT / "README.md"
    yield from DOCS.rglob("*.md")
    for ext in ("*.py", "*.sh", "*.md"):
        yield from (ROOT / "bench").glob(ext)
    yield from (ROOT / "src" / "dads" / "pretrained").glob("*/README.md")  # the shipped cards


def test_no_lab_notebook_in_the_readme_docs_bench_or_the_cards():
    found = []
    for path in _product_files():
        rel = path.relative_to(ROOT).as_posix()
        if rel in EXEMPT:
            continue
        for n, line in enumerate(path.read_text().splitlines(), 1):
            for pattern, what in NOTEBOOK:
                if pattern.search(line):
                    found.append(f"{rel}:{n}: {what}: {line.strip()[:80]}")
    assert not found, "\n".join(found)


def _hook():
    spec = importlib.util.spec_from_file_location("cli_reference", DOCS / "hooks" / "cli_reference.py")
    hook = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hook)
    return hook


def test_the_cli_reference_hook_renders_every_subcommand():
    text = _hook().cli_reference()
    for command in ("train", "plan", "evaluate", "analyze", "hierarchical", "gcrl", "mbrl", "reproduce",
                    "sweep", "export", "demo"):  # fmt: skip
        assert f"## dads {command}\n" in text, command
    assert "--total-env-steps" in text


# Results as data: every table of results in the docs is a `<!-- dads:results NAME -->` marker,
# rendered at build time from results/NAME.json (the command that measured it, its budget, CPU
# and the commit that recorded it live there, not in the page).
RESULTS = ROOT / "results"
RESULTS_MARKER = re.compile(r"<!-- dads:results ([\w.:-]+) -->")
# the pages whose results tables were moved into results/*.json: each must keep its markers
# fmt: off
CONVERTED = {
    "methods/off-dads.md": ["ant-xy-paper-goals"],
    "pretrained.md": ["pretrained"],
    "reproduction.md": [
        "ant-claims", "figures-status", "fig8-gcrl-quick", "fig8-gcrl-ant", "fig8-gcrl-ant-training",
        "fig8-gcrl-ant-along", "fig7-mbrl-quick", "fig7-mbrl-ant", "fig7-mbrl-ant-training",
        "fig7-mbrl-ant-reduced", "ant-1.5m-continuous-vs-discrete", "fig5-skill-space-quick",
        "fig6-variance-quick", "fig6-variance-ant", "fig6-variance-ant-no-prior", "diayn-ant-settings",
        "fig8-hierarchical-quick", "fig8-hierarchical-ant",
    ],
    "benchmarks.md": [
        "cli_startup", "bench-sac-throughput", "bench-reward-throughput", "bench-loop-throughput",
        "bench-planner-latency", "bench-mbrl-planner", "bench-memory", "bench-scaling",
        "bench-bf16-effect", "bench-alt-sharing-learning", "bench-sweep-wallclock",
    ],
    "methods/hierarchical.md": ["hierarchical-point-mass"],
    "methods/diayn.md": ["diayn-ant-discriminator-options"],
}
# fmt: on


def _doc_pages():
    return [p for p in DOCS.rglob("*.md") if "hooks" not in p.relative_to(DOCS).parts]


def _results_markers() -> list[tuple[str, str]]:
    return [(p.relative_to(DOCS).as_posix(), name) for p in _doc_pages()
            for name in RESULTS_MARKER.findall(p.read_text())]  # fmt: skip


def _results_tables() -> dict[str, dict]:
    tables = {}
    for path in sorted(RESULTS.glob("*.json")):
        data = json.loads(path.read_text())
        if "columns" in data:
            tables[path.stem] = data
    return tables


def _cells(line: str) -> tuple[str, ...]:
    return tuple(c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1])


def test_every_results_marker_names_a_consistent_results_file():
    markers = _results_markers()
    assert markers
    for page, ref in markers:
        name, _, key = ref.partition(":")
        path = RESULTS / f"{name}.json"
        assert path.is_file(), f"docs/{page}: <!-- dads:results {ref} --> has no results/{name}.json"
        data = json.loads(path.read_text())
        assert data.get("command"), f"results/{name}.json: no command that measured it"
        if key:
            assert isinstance(data.get(key), dict), f"docs/{page}: results/{name}.json has no table {key!r}"
            data = data[key]
        columns, rows = data["columns"], data["rows"]
        assert columns and all(isinstance(c, str) for c in columns), name
        assert rows, name
        for row in rows:
            assert isinstance(row, list) and len(row) == len(columns), (ref, row)
        if "cpu_per_row" in data:
            assert len(data["cpu_per_row"]) == len(rows), name


def test_every_results_table_is_shown_in_the_docs():
    shown, tables = {ref for _, ref in _results_markers()}, _results_tables()
    assert set(tables) - shown == set(), "results files no docs page shows"
    inner = {f"{name}:{key}" for name, data in tables.items()
             for key, v in data.items() if isinstance(v, dict) and "columns" in v}  # fmt: skip
    assert inner - shown == set(), "tables inside results files no docs page shows"


def test_a_results_marker_renders_the_files_table_or_the_table_under_its_key(tmp_path, monkeypatch):
    hook = _hook()
    table = {"command": "x", "columns": ["a", "b"], "rows": [[1, 2]],
             "more": {"columns": ["c"], "rows": [["3"], ["4"]]}, "note": {"text": "not a table"}}  # fmt: skip
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "t.json").write_text(json.dumps(table))
    monkeypatch.setattr(hook, "__file__", str(tmp_path / "docs" / "hooks" / "cli_reference.py"))
    assert hook.results_table("t") == "| a | b |\n|---|---|\n| 1 | 2 |"
    assert hook.results_table("t:more") == "| c |\n|---|\n| 3 |\n| 4 |"
    for ref in ("t:note", "t:absent"):
        with pytest.raises(ValueError, match="no table under"):
            hook.results_table(ref)


def test_the_converted_pages_show_their_tables_from_the_data():
    for page, names in CONVERTED.items():
        text = (DOCS / page).read_text()
        for name in names:
            assert f"<!-- dads:results {name} -->" in text, f"docs/{page} lost its table {name}"


def test_no_page_copies_a_results_table_by_hand():
    # docs/reproduction/*.md are the summaries `dads reproduce` wrote (data, out of the nav)
    pages = [p for p in _doc_pages() if p.relative_to(DOCS).parts[0] != "reproduction"]
    rows = {tuple(str(c) for c in row): name for name, data in _results_tables().items()
            for row in data["rows"] if sum(1 for c in row if str(c).strip()) >= 2}  # fmt: skip
    assert rows
    found = []
    for path in [ROOT / "README.md", *pages]:
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if line.startswith("|") and _cells(line) in rows:
                rel = path.relative_to(ROOT).as_posix()
                found.append(f"{rel}:{n}: a row of results/{rows[_cells(line)]}.json: use its marker")
    assert not found, "\n".join(found)


def test_the_results_hook_renders_the_data_and_refuses_a_bad_file(tmp_path, monkeypatch):
    hook = _hook()
    data = json.loads((RESULTS / "ant-xy-paper-goals.json").read_text())
    table = hook.results_table("ant-xy-paper-goals").splitlines()
    assert _cells(table[0]) == tuple(data["columns"])
    assert [_cells(line) for line in table[2:]] == [tuple(r) for r in data["rows"]]
    with pytest.raises(FileNotFoundError):
        hook.results_table("no-such-results")
