import csv
import zipfile

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dads import checkpoint
from dads.checkpoint import CheckpointError
from dads.metrics import DIAYN_COLUMNS, HIERARCHICAL_COLUMNS, MetricsLogger, truncate_metrics
from dads.replay import ReplayBuffer
from dads.sac import SAC


def _tree(hidden=8):
    sac = SAC(obs_dim=3, skill_dim=2, act_dim=2, hidden=hidden)
    return {"sac": jax.jit(sac.init)(jax.random.PRNGKey(0)),  # jitted: op by op ~100 programs compile
            "key": jax.random.PRNGKey(1)}  # fmt: skip


def test_round_trip(tmp_path):
    tree = _tree()
    checkpoint.save(tmp_path / "c.npz", tree, {"iteration": 3}, extra={"buf": np.arange(5)})
    back, meta, extra = checkpoint.load(tmp_path / "c.npz", _tree())
    assert meta["iteration"] == 3 and meta["format_version"] == checkpoint.FORMAT_VERSION
    np.testing.assert_array_equal(extra["buf"], np.arange(5))
    for a, b in zip(jax.tree_util.tree_leaves(tree), jax.tree_util.tree_leaves(back), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert not list(tmp_path.glob(".*tmp"))  # atomic write leaves no temporary file


def test_mismatched_architecture_is_a_clear_error(tmp_path):
    checkpoint.save(tmp_path / "c.npz", _tree(hidden=8), {})
    with pytest.raises(CheckpointError, match="does not fit this model.*shape"):
        checkpoint.load(tmp_path / "c.npz", _tree(hidden=16))


def test_truncated_and_tampered_files_are_detected(tmp_path):
    p = tmp_path / "c.npz"
    checkpoint.save(p, _tree(), {})
    data = p.read_bytes()
    (tmp_path / "t.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="cannot read"):
        checkpoint.load(tmp_path / "t.npz", _tree())
    # same structure, one value changed: the checksum catches it
    tree = _tree()
    arrays = checkpoint._flatten(tree)
    name = sorted(arrays)[0]
    with np.load(p, allow_pickle=False) as f:
        stored = {k: f[k] for k in f.files}
    stored[name] = stored[name] + 1
    np.savez(tmp_path / "x.npz", **stored)
    with pytest.raises(CheckpointError, match="checksum"):
        checkpoint.load(tmp_path / "x.npz", _tree())


def test_a_checkpoint_never_unpickles(tmp_path):
    # an .npz holding a pickled object array is refused, not executed
    np.savez(tmp_path / "evil.npz", a=np.array([{"x": 1}], dtype=object))
    with pytest.raises(CheckpointError):
        checkpoint.load(tmp_path / "evil.npz", {"a": jnp.zeros(1)})
    p = tmp_path / "c.npz"
    checkpoint.save(p, _tree(), {})
    with zipfile.ZipFile(p) as z:
        for name in z.namelist():
            with z.open(name) as f:
                header = f.read(128)
            assert b"'descr': '|O'" not in header  # no object arrays stored


def test_replay_keeps_the_env_reward_and_restores_old_buffers_without_it():
    buf = ReplayBuffer(10, obs_dim=3, skill_dim=2, act_dim=2)
    batch = {k: np.ones((4, *v.shape[1:]), np.float32) for k, v in buf.data.items()}
    batch["reward"] = np.array([-1.0, -2.0, -3.0, -4.0], np.float32)
    buf.add(**batch)
    np.testing.assert_array_equal(buf.contents()["reward"], [-1, -2, -3, -4])
    old = {k: v for k, v in buf.state_dict().items() if k != "reward"}  # a checkpoint from before
    fresh = ReplayBuffer(10, obs_dim=3, skill_dim=2, act_dim=2)
    fresh.load_state_dict(old)
    assert len(fresh) == 4 and not fresh.contents()["reward"].any()
    np.testing.assert_array_equal(fresh.contents()["obs"], buf.contents()["obs"])


@pytest.mark.parametrize("columns", [DIAYN_COLUMNS, HIERARCHICAL_COLUMNS])
def test_truncating_metrics_keeps_the_runs_own_columns(tmp_path, columns):
    logger = MetricsLogger(tmp_path, tensorboard=False, columns=columns)
    for i in range(1, 5):
        logger.log({"iteration": i, "env_steps": 100 * i})
    logger.close()
    truncate_metrics(tmp_path, 2)
    rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
    assert list(rows[0]) == columns and [r["iteration"] for r in rows] == ["1", "2"]


@pytest.mark.parametrize("method", ["dads", "diayn", "mbrl"])
def test_the_jitted_init_of_a_run_gives_the_op_by_op_numbers_exactly(method):
    """Training starts from ``Models.init_fast`` (one jitted program, seconds faster to start),
    so a seed must give exactly the parameters the op-by-op ``init`` gave earlier runs (SAC, skill
    dynamics, discriminator, ensemble; GCRL's SAC is the same module on a goal input)."""
    import dataclasses

    from dads.config import preset_config
    from dads.envs import EnvSpec
    from dads.runs import Models

    cfg = preset_config("ant-xy-offpolicy")
    cfg = dataclasses.replace(cfg, hidden=32, **({} if method == "dads" else {"algorithm": method}))
    models = Models.build(cfg, EnvSpec("ant", 31, 8, (0, 1), (0, 1)))
    eager, jitted = models.init(jax.random.PRNGKey(3)), models.init_fast(jax.random.PRNGKey(3))
    a, b = jax.tree_util.tree_leaves(eager), jax.tree_util.tree_leaves(jitted)
    assert len(a) == len(b) > 10
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    template = models.template()  # what loading a run reads a checkpoint into: the same tree, no values
    assert jax.tree_util.tree_structure(template) == jax.tree_util.tree_structure(jitted)
    shapes = [(t.shape, t.dtype) for t in jax.tree_util.tree_leaves(template)]
    assert shapes == [(y.shape, y.dtype) for y in b]
    assert all(isinstance(t, jax.ShapeDtypeStruct) for t in jax.tree_util.tree_leaves(template))


def test_the_jitted_init_is_traced_once_per_models_and_gives_each_key_its_own_numbers(monkeypatch):
    """``Models.init_fast`` keeps one jitted program per ``Models``: a call with another key runs
    it again (a fresh ``jax.jit`` of the bound method per call traced and lowered it every time,
    ~1 s each) and gives the numbers of a fresh jitted init of that key."""
    from dads.config import preset_config
    from dads.envs import EnvSpec
    from dads.runs import Models

    traced, real_init = [], Models.init

    def counting_init(self, key):
        traced.append(1)  # runs only while jax.jit traces
        return real_init(self, key)

    monkeypatch.setattr(Models, "init", counting_init)
    models = Models.build(preset_config("point-mass", hidden=16), EnvSpec("point-mass", 2, 2, (0, 1), (0, 1)))
    a, b = models.init_fast(jax.random.PRNGKey(1)), models.init_fast(jax.random.PRNGKey(2))
    assert len(traced) == 1
    for key, got in ((1, a), (2, b)):
        want = jax.jit(models.init)(jax.random.PRNGKey(key))
        for x, y in zip(jax.tree_util.tree_leaves(want), jax.tree_util.tree_leaves(got), strict=True):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    leaves = zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True)
    assert any(not np.array_equal(x, y) for x, y in leaves)  # another key, other numbers
