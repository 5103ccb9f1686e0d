"""Property: no command line, however malformed, produces a traceback. Commands run in-process
with the heavy work (training, planning, analysis) replaced by stubs, so only parsing and
validation run; a rejected command exits 2 with one line on stderr."""

import contextlib
import io

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dads import cli
from dads.config import TrainConfig

FLAGS = ["--" + f.replace("_", "-") for f in TrainConfig.__dataclass_fields__] + [
    "--preset", "--resume", "--print-config", "--run", "--goal", "--sparse", "--steps", "--seed",
    "--video", "--protocol", "--reward", "--seeds", "--scale", "--num-random", "--out",
    "--deterministic", "--random-baseline", "--total-env-steps", "--no-xy-prior", "--help",
]  # fmt: skip
VALUES = st.one_of(
    st.sampled_from(["0", "-1", "1", "nan", "inf", "-inf", "1e400", "", "x", "10,10", "1,2,3",
                     "ant", "point-mass", "ant-xy-offpolicy", "paper-goals", "both", "/dev/null/x",
                     "discrete", "code", "paper", "0.5", "3"]),  # fmt: skip
    st.integers(-10, 10).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(str),
    st.text(max_size=8),
)
ARGV = st.tuples(
    st.sampled_from(["train", "plan", "evaluate", "analyze", "demo", "bogus", ""]),
    st.lists(st.one_of(st.sampled_from(FLAGS), VALUES), max_size=8),
).map(lambda t: [t[0], *t[1]])


@pytest.fixture(autouse=True)
def stub_heavy_work(monkeypatch, tmp_path):
    import dads.analysis
    import dads.demo
    import dads.protocols
    import dads.trainer
    import dads.zero_shot

    monkeypatch.chdir(tmp_path)
    done = lambda *a, **k: {}  # noqa: E731
    monkeypatch.setattr(dads.trainer, "train", done)
    monkeypatch.setattr(dads.demo, "run_demo", done)
    monkeypatch.setattr(dads.protocols, "evaluate_protocol", lambda *a, **k: {"results": {}})
    monkeypatch.setattr(dads.analysis, "analyze", done)
    monkeypatch.setattr(dads.zero_shot, "navigate", done)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(ARGV)
def test_random_command_lines_never_raise(argv):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = cli.main(argv)
        except SystemExit as e:  # argparse: --help (0) or a usage error (2)
            code = e.code
    assert code in (0, 2), (argv, code, err.getvalue())
    if code == 2:
        lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("dads: error:"), (argv, err.getvalue())
