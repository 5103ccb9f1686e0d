"""Every preset trains for a few hundred steps from the command line (in a subprocess)."""

import json

import pytest
from cli_helpers import TINY, dads

from dads.config import PRESETS

VARIANTS_OF_TRAINED_PRESETS = ("ant-xy-discrete-offpolicy", "point-mass-discrete", "ant-xy-fast",
                               "ant-xy-diayn-discrete-offpolicy", "point-mass-diayn-discrete")
"""Presets that only swap the skill prior (discrete skills are trained on the point-mass in
test_cli_planning, a discrete DIAYN discriminator in test_diayn) or the width and alternative
sharing of a preset trained here; their configs are validated in test_config."""


@pytest.mark.parametrize("preset", [p for p in PRESETS if p not in VARIANTS_OF_TRAINED_PRESETS])
def test_every_preset_trains_a_few_hundred_steps(preset, tmp_path):
    run = tmp_path / "run"
    r = dads("train", "--preset", preset, "--run-dir", str(run), *TINY)
    assert r.returncode == 0, r.stderr[-2000:]
    summary = json.loads(r.stdout[r.stdout.index("{"):])
    assert summary["env_steps"] >= 300
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["hidden"] == PRESETS[preset]["hidden"] and cfg["env"] == PRESETS[preset]["env"]
    rows = (run / "metrics.csv").read_text().splitlines()
    assert len(rows) >= 3 and rows[0].startswith("iteration,env_steps")
    assert list((run / "checkpoints").glob("ckpt_*.npz"))
    assert (run / "plots" / "traces_final.png").stat().st_size > 1000
    assert list((run / "tb").iterdir())
