"""Every preset trains for a few hundred steps from the command line (the first in a subprocess,
the others through ``dads.cli.main`` in the test's process)."""

import json

import pytest
from cli_helpers import TINY, TINY_DIAYN, ran

from dads.config import PRESETS

VARIANTS_OF_TRAINED_PRESETS = ("ant-xy-discrete-offpolicy", "point-mass-discrete", "ant-xy-fast",
                               "ant-xy-diayn-discrete-offpolicy", "point-mass-diayn-discrete")
"""Presets that only swap the skill prior (discrete skills are trained on the point-mass in
test_training, a discrete DIAYN discriminator in test_diayn) or the width and alternative
sharing of a preset trained here; their configs are validated in test_config."""


TRAINED = [p for p in PRESETS if p not in VARIANTS_OF_TRAINED_PRESETS]


@pytest.mark.parametrize("preset", TRAINED)
def test_every_preset_trains_a_few_hundred_steps(preset, tmp_path, capsys):
    run = tmp_path / "run"
    first = preset == TRAINED[0]  # the first in a subprocess, the others in this process
    tiny = TINY_DIAYN if PRESETS[preset].get("algorithm") == "diayn" else TINY
    out = ran(capsys, "train", "--preset", preset, "--run-dir", run, *tiny, in_subprocess=first)
    summary = json.loads(out[out.index("{"):])
    assert summary["env_steps"] >= 300
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["hidden"] == PRESETS[preset]["hidden"] and cfg["env"] == PRESETS[preset]["env"]
    rows = (run / "metrics.csv").read_text().splitlines()
    assert len(rows) >= 3 and rows[0].startswith("iteration,env_steps")
    assert list((run / "checkpoints").glob("ckpt_*.npz"))
    assert (run / "plots" / "traces_final.png").stat().st_size > 1000
    assert list((run / "tb").iterdir())
