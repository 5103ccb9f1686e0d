# Two commands do everything on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test lint docs docs-check bench clean lock

# The install: requirements.lock pins every package of the closure of the core and the dev, sweep and
# docs extras (pyproject.toml has ranges, so `pip install .` into an existing environment works),
# then the package itself without dependencies. uv (one pinned wheel, put into the venv by pip)
# installs the lock in ~35 s, its bytecode included, where pip takes ~65 s (2 cores); where uv
# cannot be had or fails, pip installs the same lock. uv compiles the packages' bytecode as pip
# does (`--compile-bytecode`; uv leaves it out by default): where PYTHONDONTWRITEBYTECODE is set no
# process writes a .pyc, and each Python process would compile JAX, Flax, gymnasium, MuJoCo's
# bindings, matplotlib and SciPy from source again (importing them: 11-14 s of CPU without the .pyc
# files, 4.5-5 s with them; the suite starts ~80 such processes); `compileall` does the same for
# this package's own sources. `make lock` rewrites the lock after a change of pyproject.toml's
# dependencies (the versions already in the lock are kept where they still fit; `make lock
# LOCK_FLAGS=--upgrade` moves everything to the newest releases in range).
UV_VERSION := 0.13.8
LOCK       := requirements.lock

$(STAMP): pyproject.toml $(LOCK)
	@test -x $(PY) || $(PYTHON) -m venv $(VENV) || python3 -m venv $(VENV)
	( $(PY) -m pip install -q uv==$(UV_VERSION) \
	  && $(VENV)/bin/uv pip install -q --compile-bytecode --python $(PY) -r $(LOCK) \
	  && $(VENV)/bin/uv pip install -q --python $(PY) --no-deps -e . ) \
	  || ( $(PY) -m pip install -q --upgrade pip && $(PY) -m pip install -q -r $(LOCK) \
	       && $(PY) -m pip install -q --no-deps -e . )
	$(PY) -m compileall -q src >/dev/null
	@touch $(STAMP)

# --universal: one lock for every Python >= 3.11 and platform (markers where they differ), so the
# same file serves .ci/run's 3.13 install.
lock: $(STAMP)
	$(VENV)/bin/uv pip compile -q pyproject.toml --extra dev --extra sweep --extra docs --universal \
	  $(LOCK_FLAGS) -o $(LOCK)

demo: $(STAMP)
	$(VENV)/bin/dads demo --run-dir runs/demo

test: lint docs-check
	$(PY) -m pytest -n 2 --dist loadfile --no-loadscope-reorder -q --durations=15

# The lint half of `make test`. The layout is by hand (ruff format would rewrap 740 lines of 41
# files; the lines it must not touch carry `# fmt: skip`), so `ruff format` is not a check here.
lint: $(STAMP)
	$(PY) -m ruff check src tests $(wildcard bench) docs/hooks examples
	$(VENV)/bin/lint-imports

# The documentation site (mkdocs.yml): `--strict` turns every warning (a broken link or anchor, a
# page missing from the nav, an unresolved `::: name` of the API reference) into a failure.
export NO_MKDOCS_2_WARNING := 1
docs: $(STAMP)
	$(VENV)/bin/mkdocs build --strict --site-dir site

docs-check: $(STAMP)
	$(VENV)/bin/mkdocs build --strict --quiet --site-dir site

# Benchmarks (not tests): a separate venv with Stable-Baselines3 (torch CPU) as the SAC baseline;
# bench/check.py then fails on any number below its floor. pip, not uv as in $(STAMP): on the
# project's machines torch 2.13.0's CPU wheel lies in pip's find-links (PIP_FIND_LINKS=/opt/wheels),
# which uv does not read, so uv would download a CUDA build of several GB from PyPI. The lock
# constrains the rest to the versions `make test` runs on.
BENCH_VENV := .venv-bench
$(BENCH_VENV)/.installed: pyproject.toml $(LOCK)
	@test -x $(BENCH_VENV)/bin/python || $(PYTHON) -m venv $(BENCH_VENV) || python3 -m venv $(BENCH_VENV)
	$(BENCH_VENV)/bin/python -m pip install -q --upgrade pip
	$(BENCH_VENV)/bin/python -m pip install -q -c $(LOCK) torch==2.13.0 stable-baselines3==2.9.2 -e .
	@touch $@

bench: $(BENCH_VENV)/.installed
	$(BENCH_VENV)/bin/python bench/run_all.py
	$(BENCH_VENV)/bin/python bench/check.py

clean:
	rm -rf $(VENV) $(BENCH_VENV) runs site .pytest_cache

# The multi-node Ray tests (pytest marker `cluster`, deselected by default in pyproject.toml's
# addopts, so not in `make test`): a two-node Ray cluster on this machine, a node lost mid-trial
# (docs/sweeps.md, on a Ray cluster).
.PHONY: cluster-test
cluster-test: $(STAMP)
	$(PY) -m pytest -m cluster -q --durations=5
