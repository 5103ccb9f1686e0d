import dataclasses

import pytest

from dads.config import PRESETS, ConfigError, TrainConfig, field_docs, preset_config
from dads.method import method_configs

SPEC_TABLE = {
    # preset: (ep len, skill dim, hidden, collect, dyn steps, agent steps, batch, gamma, IS)
    "ant-xy-onpolicy": (200, 2, 512, 2000, 32, 64, 256, 0.995, False),
    "ant-xy-offpolicy": (200, 2, 512, 500, 8, 64, 256, 0.99, True),
    "humanoid-onpolicy": (1000, 5, 1024, 4000, 32, 64, 256, 0.995, False),
    "humanoid-offpolicy": (1000, 5, 1024, 2000, 16, 128, 256, 0.995, False),
}


@pytest.mark.parametrize("name", list(SPEC_TABLE))
def test_presets_reproduce_the_spec_table(name):
    c = preset_config(name).validate()
    got = (c.episode_length, c.skill_dim, c.hidden, c.collect_steps, c.dynamics_steps,
           c.agent_steps, c.batch_size, c.gamma, c.importance_sampling)  # fmt: skip
    assert got == SPEC_TABLE[name]
    assert c.method.num_alt_skills == 100 and c.reward_scale == 10.0 and c.target_entropy_scale == 0.5
    assert c.xy_prior == name.startswith("ant")


def test_off_policy_presets():
    a = preset_config("ant-xy-offpolicy")
    assert (a.on_policy, a.initial_collect_steps, a.buffer_size, a.is_clip) == (False, 2000, 10000, 10)
    h = preset_config("humanoid-offpolicy")
    assert (h.on_policy, h.initial_collect_steps, h.buffer_size) == (False, 5000, 10000)
    assert preset_config("ant-xy-onpolicy").on_policy


def test_the_fast_ant_preset_changes_only_alternatives_width_and_budget():
    """ant-xy-fast = the released off-policy schedule with L = 500 shared alternatives, 256 wide,
    2M steps (the schedule of pretrained/ant-xy); nothing else differs."""
    fast, released = preset_config("ant-xy-fast").validate(), preset_config("ant-xy-offpolicy").validate()
    a, b = fast.flat(), released.flat()
    differ = {n for n in a if a[n] != b[n]}
    assert differ == {"alt_sharing", "num_alt_skills", "hidden", "total_env_steps"}
    got = (a["alt_sharing"], a["num_alt_skills"], fast.hidden, fast.total_env_steps)
    assert got == ("batch", 500, 256, 2_002_000)


def test_every_field_has_a_docstring():
    for cls in (TrainConfig, *method_configs().values()):
        docs = field_docs(cls)
        for f in dataclasses.fields(cls):
            assert docs.get(f.name), f"field {f.name} of {cls.__name__} has no docstring"


def test_every_preset_validates():
    for name in PRESETS:
        preset_config(name).validate()


@pytest.mark.parametrize(
    "override,match",
    [({"num_alt_skills": 0}, "num-alt-skills"), ({"is_clip": 0.5}, "is-clip"),
     ({"batch_size": -3}, "batch-size"), ({"skill_type": "gaussian"}, "skill-type"),
     ({"gamma": 1.0}, "gamma"), ({"reward_form": "kl"}, "reward-form"),
     ({"skill_type": "discrete", "skill_dim": 129}, "128"), ({"sac_dtype": "float16"}, "sac-dtype"),
     ({"reward_dtype": "fp8"}, "reward-dtype")],
)  # fmt: skip
def test_bad_values_are_rejected(override, match):
    with pytest.raises(ConfigError, match=match):
        preset_config("point-mass", **override).validate()


def test_unknown_preset_and_field():
    with pytest.raises(ConfigError, match="unknown preset"):
        preset_config("ant-xyz")
    with pytest.raises(ConfigError, match="unknown config field"):
        TrainConfig.from_dict({"nope": 1})
