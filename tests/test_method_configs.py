"""Per-method configs: ``TrainConfig`` holds the shared fields, each method its own
(``Method.config``, ``cfg.method``); flags stay flat, ``--help`` groups them by method, another
method's flag is refused in one line, config.json nests the method's own fields under "method",
and every flat config.json of an older run (every method's fields at the top) still loads, resumes
included."""

import dataclasses
import json
from pathlib import Path

import pytest
from cli_helpers import TINY, dads, refused

from dads.config import TrainConfig
from dads.experiment import resolve_config
from dads.method import method_configs
from dads.run_files import load_config_file

PRETRAINED = sorted((Path(__file__).parents[1] / "pretrained").glob("*/config.json"))


def _flat_file(cfg: TrainConfig) -> dict:
    """``cfg`` as a config.json before per-method configs: every method's fields at the top, the
    other methods' at their defaults."""
    every = {}
    for cls in method_configs().values():
        every.update(dataclasses.asdict(cls()))
    return {**every, **cfg.flat()}


@pytest.mark.parametrize("path", PRETRAINED, ids=lambda p: p.parent.name)
def test_every_shipped_config_json_loads_with_its_own_values(path):
    old = json.loads(path.read_text())
    cfg = load_config_file(path)
    if "method" in old:  # the nested format: the method's own fields under "method", read as written
        assert json.loads(cfg.to_json()) == old
        assert set(old["method"]) == {f.name for f in dataclasses.fields(method_configs()[cfg.algorithm])}
        return
    # the flat format: every method's fields (of its day) at the top
    own = {f.name for f in dataclasses.fields(method_configs()[cfg.algorithm])}
    assert type(cfg.method) is method_configs()[cfg.algorithm]
    flat = cfg.flat()
    assert {k: flat[k] for k in flat if k in old} == {k: old[k] for k in flat if k in old}  # nothing changed
    dropped = set(old) - set(flat)  # only other methods' fields
    assert not dropped & own and all(  # older files lack the fields added since
        any(k in {f.name for f in dataclasses.fields(c)} for c in method_configs().values()) for k in dropped)
    assert TrainConfig.from_dict(json.loads(cfg.to_json())) == cfg  # and the new format reads back


def test_old_flat_files_of_every_method_load():
    skills = str(PRETRAINED[0].parent)
    for cfg in [resolve_config("point-mass"), resolve_config("point-mass-diayn"),
                resolve_config(algorithm="gcrl", env="point-mass"),
                resolve_config(algorithm="mbrl", env="point-mass", mbrl_variant="strong-oracle", goal="3,3"),
                resolve_config(algorithm="hierarchical", skills_run=skills, goal="3,3")]:  # fmt: skip
        assert TrainConfig.from_dict(_flat_file(cfg), legacy=True) == cfg
        with pytest.raises(Exception, match="field"):
            TrainConfig.from_dict(_flat_file(cfg))  # outside an old file: another method's field is refused


def test_config_json_nests_the_methods_own_fields_and_carries_no_other_methods():
    saved = json.loads(resolve_config("point-mass").to_json())
    assert set(saved["method"]) == {f.name for f in dataclasses.fields(method_configs()["dads"])}
    assert saved["method"]["num_alt_skills"] == 100
    for other in ("plan_horizon", "ensemble_size", "goal_range", "skills_run", "hold_steps", "goal",
                  "discriminator_noise", "num_alt_skills"):  # fmt: skip
        assert other not in saved
    mbrl = json.loads(resolve_config(algorithm="mbrl", env="point-mass").to_json())
    assert mbrl["method"]["plan_horizon"] == 20 and "num_alt_skills" not in json.dumps(mbrl)


def test_another_methods_field_is_refused_in_one_line(tmp_path, capsys):
    run = tmp_path / "run"
    assert refused(capsys, "--plan-horizon is an MBRL field; a DADS run has none", "train", "--run-dir", run,
                   "--plan-horizon", "5")  # fmt: skip
    assert refused(capsys, "--num-alt-skills is a DADS field; a DIAYN run has none", "train", "--preset",
                   "point-mass-diayn", "--run-dir", run, "--num-alt-skills", "5")  # fmt: skip
    assert refused(capsys, "--goal-range is a GCRL and MBRL field; a DADS run has none", "train",
                   "--run-dir", run, "--goal-range", "3")  # fmt: skip
    assert not run.exists()
    with pytest.raises(Exception, match="--discriminator-noise is a DIAYN field; a DADS run has none"):
        resolve_config("point-mass", discriminator_noise=1.0)
    with pytest.raises(Exception, match="unknown config field"):
        resolve_config("point-mass", no_such_field=1)


def test_help_groups_the_flags_by_method():
    r = dads("train", "--help")
    assert r.returncode == 0
    text = r.stdout
    heads = ["fields of every method:", "DADS fields (--algorithm dads):",
             "DIAYN fields (--algorithm diayn):",
             "meta-controller fields (--algorithm hierarchical):", "GCRL fields (--algorithm gcrl):",
             "MBRL fields (--algorithm mbrl):"]  # fmt: skip
    at = [text.index(h) for h in heads]
    assert at == sorted(at)
    for flag, group in [("--total-env-steps", 0), ("--num-alt-skills", 1), ("--discriminator-noise", 2),
                        ("--hold-steps", 3), ("--goal-reward", 4), ("--plan-horizon", 5)]:  # fmt: skip
        where = text.index(f"  {flag} ")
        assert at[group] < where < (at[group + 1] if group + 1 < len(at) else len(text)), flag


def test_an_old_format_run_resumes(tmp_path, capsys):
    from dads.cli import main

    run = tmp_path / "old"
    assert main(["train", "--run-dir", str(run), *TINY, "--checkpoint-every", "1"]) == 0
    cfg = load_config_file(run / "config.json")
    (run / "config.json").write_text(json.dumps(_flat_file(cfg), indent=2, sort_keys=True))  # as before
    assert load_config_file(run / "config.json") == cfg
    capsys.readouterr()
    assert refused(capsys, "--plan-horizon is an MBRL field", "train", "--resume", run, "--plan-horizon", "5")
    assert main(["train", "--resume", str(run), "--total-env-steps", "500", "--no-progress"]) == 0
    rows = (run / "metrics.csv").read_text().splitlines()
    assert int(rows[-1].split(",")[1]) >= 500
    resumed = load_config_file(run / "config.json")
    assert resumed.replace(total_env_steps=cfg.total_env_steps) == cfg
    assert "plan_horizon" not in json.loads((run / "config.json").read_text())  # rewritten nested


def test_replace_keeps_the_methods_own_fields_and_a_new_algorithm_starts_from_its_defaults():
    from dads.config import ConfigError, preset_config
    from dads.methods.configs import DADSConfig, DIAYNConfig

    cfg = preset_config("point-mass", num_alt_skills=7)
    assert cfg.replace(hidden=8).method == cfg.method and cfg.replace(hidden=8).hidden == 8
    assert cfg.replace(algorithm="dads").method.num_alt_skills == 7  # the same method: kept
    diayn = cfg.replace(algorithm="diayn")
    assert diayn.method == DIAYNConfig() and diayn.hidden == cfg.hidden
    assert diayn.replace(algorithm="dads").method == DADSConfig()  # back: DADS's defaults, not 7
    with pytest.raises(ConfigError, match="--algorithm must be one of"):
        cfg.replace(algorithm="nope").validate()
    with pytest.raises(ConfigError, match="num_alt_skills|num-alt-skills"):
        diayn.replace(num_alt_skills=3)
