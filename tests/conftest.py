import os

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("JAX_PLATFORMS", "cpu")

# The longest test files first: `pytest -n 2 --dist loadfile` hands files to the two workers in
# collection order, so a long file collected last would run alone at the end while the other
# worker idles. Measured per-file times (clean clone, 2 cores), longest first.
LONG_FILES = ("test_reliability", "test_reproduce", "test_cli_planning", "test_diayn", "test_mbrl",
              "test_training", "test_cli", "test_sac", "test_hierarchical", "test_cli_presets",
              "test_gcrl")  # fmt: skip


def pytest_collection_modifyitems(session, config, items):
    def rank(item):
        name = item.path.stem
        return LONG_FILES.index(name) if name in LONG_FILES else len(LONG_FILES)

    items.sort(key=rank)  # stable: the order inside a file is kept
