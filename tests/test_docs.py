"""The front door: README.md as a landing page, the documentation's nav, the claims table as
data, and no lab notebook (dates, issue numbers) in the README, docs or bench/. The site itself
is built and checked by `make test` (`mkdocs build --strict`, the Makefile's docs-check)."""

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
    (re.compile(r"\bsession \d+"), "a session"),
]
# the reliability page belongs to its own owner's clean-up
EXEMPT = {"docs/reliability.md"}


def _product_files():
    yield ROOT / "README.md"
    yield from DOCS.rglob("*.md")
    for ext in ("*.py", "*.sh", "*.md"):
        yield from (ROOT / "bench").glob(ext)


def test_no_lab_notebook_in_the_readme_docs_or_bench():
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


def test_the_cli_reference_hook_renders_every_subcommand():
    spec = importlib.util.spec_from_file_location("cli_reference", DOCS / "hooks" / "cli_reference.py")
    hook = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hook)
    text = hook.cli_reference()
    for command in ("train", "plan", "evaluate", "analyze", "hierarchical", "gcrl", "mbrl", "reproduce",
                    "sweep", "export", "demo"):  # fmt: skip
        assert f"## dads {command}\n" in text, command
    assert "--total-env-steps" in text
