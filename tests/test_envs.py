import subprocess
import sys

import jax
import numpy as np
import pytest

from dads.collect import Collector
from dads.config import ConfigError, preset_config
from dads.envs import PointMass, make_env
from dads.runs import Models
from dads.skills import SkillPrior


@pytest.mark.parametrize(
    "preset,obs_dim,global_dims,xy_dims",
    [("ant-xy-offpolicy", 29, (0, 1), (0, 1)), ("humanoid-onpolicy", 47, (0, 1), (0, 1)),
     ("halfcheetah", 18, (0,), (0,)), ("point-mass", 3, (0, 1), (0, 1))],
)  # fmt: skip
def test_observation_layouts(preset, obs_dim, global_dims, xy_dims):
    cfg = preset_config(preset, num_envs=1)
    venv, spec = make_env(cfg)
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (1, obs_dim) and spec.obs_dim == obs_dim
    assert spec.global_dims == global_dims and spec.xy_dims == xy_dims
    if preset != "point-mass":
        # x, y (or x) are qpos[0:2] (qpos[0]): the global coordinates come first
        data = venv.envs[0].unwrapped.data
        np.testing.assert_allclose(obs[0, : len(xy_dims)], data.qpos[: len(xy_dims)], atol=1e-6)
    venv.close()


def test_ant_does_not_terminate_when_flipped():
    venv, _ = make_env(preset_config("ant-xy-offpolicy", num_envs=1, episode_length=200))
    env = venv.envs[0].unwrapped
    venv.reset(seed=0)
    qpos, qvel = env.data.qpos.copy(), env.data.qvel.copy()
    qpos[2] = 0.3
    qpos[3:7] = [0.0, 1.0, 0.0, 0.0]  # upside down
    env.set_state(qpos, qvel)
    for _ in range(100):
        _, _, term, trunc, _ = venv.step(np.zeros((1, 8), np.float32))
        assert not term[0] and not trunc[0]
    venv.close()


def test_ant_physics_constants():
    venv, _ = make_env(preset_config("ant-xy-offpolicy", num_envs=1))
    env = venv.envs[0].unwrapped
    assert env.frame_skip == 5 and env.model.opt.timestep == pytest.approx(0.01)
    assert np.all(env.model.actuator_gear[:, 0] == 150)
    venv.close()


def test_point_mass_dynamics():
    env = PointMass(arena_size=2.0)
    env.reset()
    obs, *_ = env.step(np.array([1.0, 0.25]))
    np.testing.assert_allclose(obs, [0.2 * np.cos(0.25), 0.2 * np.sin(0.25), 0.25], rtol=1e-6)
    obs, *_ = env.step(np.array([5.0, 5.0]))  # actions are clipped to their box
    assert obs[2] == pytest.approx(0.5)
    for _ in range(50):
        obs, *_ = env.step(np.array([1.0, 0.0]))
    assert np.all(np.abs(obs[:2]) <= 2.0)


def test_policy_and_critic_never_see_global_coordinates():
    cfg = preset_config("ant-xy-offpolicy", hidden=16)
    venv, spec = make_env(cfg, num_envs=1)
    venv.close()
    m = Models.build(cfg, spec)
    st = jax.eval_shape(m.sac.init, jax.random.PRNGKey(0))  # shapes only
    assert spec.local_dims == tuple(range(2, 29))
    assert st.actor["MLP_0"]["Dense_0"]["kernel"].shape[0] == 27 + 2  # obs without x,y + skill
    assert st.critic["MLP_0"]["Dense_0"]["kernel"].shape[0] == 27 + 2 + 8


def test_global_dims_none_lets_policy_and_critic_see_every_observation():
    # DIAYN as published: its policy saw the Ant's full state, x-y included (opt-in here)
    cfg = preset_config("ant-xy-diayn-discrete-offpolicy", hidden=16, global_dims="none").validate()
    venv, spec = make_env(cfg, num_envs=1)
    venv.close()
    assert spec.global_dims == () and spec.local_dims == tuple(range(29)) and spec.xy_dims == (0, 1)
    st = jax.eval_shape(Models.build(cfg, spec).sac.init, jax.random.PRNGKey(0))
    assert st.actor["MLP_0"]["Dense_0"]["kernel"].shape[0] == 29 + 20  # x, y and the one-hot skill
    assert st.critic["MLP_0"]["Dense_0"]["kernel"].shape[0] == 29 + 20 + 8
    with pytest.raises(ConfigError, match="--xy-dims must be comma-separated"):
        preset_config("ant-xy-offpolicy", xy_dims="none").validate()
    with pytest.raises(ConfigError, match=r"--global-dims must be comma-separated .* \(or 'none'"):
        preset_config("ant-xy-offpolicy", global_dims="nothing").validate()


def test_any_gymnasium_env_with_declared_dims():
    cfg = preset_config("point-mass", env="Pendulum-v1", xy_dims="0,1", global_dims="")
    venv, spec = make_env(cfg, num_envs=2)
    assert spec.obs_dim == 3 and spec.xy_dims == (0, 1) and spec.global_dims == ()
    venv.close()
    with pytest.raises(ConfigError, match="xy-dims"):
        make_env(preset_config("point-mass", env="Pendulum-v1"))
    with pytest.raises(ConfigError, match="unknown env"):
        make_env(preset_config("point-mass", env="NoSuchEnv-v9"))
    with pytest.raises(ConfigError, match="out of range"):
        make_env(preset_config("point-mass", env="Pendulum-v1", xy_dims="0,7"))


def _collector(cfg):
    venv, spec = make_env(cfg)
    m = Models.build(cfg, spec)
    st = jax.jit(m.sac.init)(jax.random.PRNGKey(0))
    return Collector(venv, spec, m.prior, m.sac.act, seed=0, resample_prob=cfg.resample_prob,
                     resample_min_steps=cfg.resample_min_steps), st  # fmt: skip


def test_collection_keeps_episodes_apart_and_holds_the_skill():
    cfg = preset_config("point-mass", num_envs=3, episode_length=10, hidden=16)
    col, st = _collector(cfg)
    tr = col.collect(st.actor, 35, jax.random.PRNGKey(0))
    assert tr.obs.shape == (105, 3) and tr.episodes == 9
    # a transition across an episode boundary would jump back to the origin
    step = np.linalg.norm(tr.next_obs[:, :2] - tr.obs[:, :2], axis=-1)
    assert np.all(step <= 0.2 + 1e-5)
    # per env (rows are time-major), the skill changes only at episode starts
    skills = tr.skill.reshape(35, 3, 2)
    starts = np.linalg.norm(tr.obs.reshape(35, 3, 3)[:, :, :2], axis=-1) == 0
    changed = np.any(skills[1:] != skills[:-1], -1)
    assert np.all(changed <= starts[1:])
    assert changed.sum() == 9  # a fresh skill at every new episode
    assert np.all(tr.terminated == 0)


def test_skill_resampling_inside_episodes():
    cfg = preset_config("point-mass", num_envs=2, episode_length=1000, hidden=16,
                        resample_prob=1.0, resample_min_steps=5)  # fmt: skip
    col, st = _collector(cfg)
    tr = col.collect(st.actor, 20, jax.random.PRNGKey(0))
    skills = tr.skill.reshape(20, 2, 2)
    changed = np.any(skills[1:] != skills[:-1], -1)
    assert changed[:4].sum() == 0 and changed.sum() == 6  # every 5 steps per env


def test_skill_priors():
    rng = np.random.default_rng(0)
    cont = SkillPrior("continuous", 3).sample_np(rng, 1000)
    assert cont.min() >= -1 and cont.max() <= 1 and abs(cont.mean()) < 0.1
    disc = SkillPrior("discrete", 20).sample(jax.random.PRNGKey(0), (500,))
    assert disc.shape == (500, 20) and np.all(np.asarray(disc).sum(-1) == 1)
    assert len(np.unique(np.asarray(disc).argmax(-1))) == 20


def test_point_mass_render_draws_arena_goal_and_trail():
    from dads.envs import PointMass, render_frame

    env = PointMass(10.0, render_mode="rgb_array")
    env.reset()
    for _ in range(20):
        env.step(np.array([1.0, 0.0]))  # 4 m along x
    img = render_frame(env, goal=(-5.0, 5.0), trail=[(x * 0.2, 0.0) for x in range(21)])
    assert img.shape == (320, 320, 3) and img.dtype == np.uint8
    rgb = img.astype(int)
    wall = (rgb.sum(-1) < 250).sum()
    assert wall > 4 * 300  # the arena's border
    assert (rgb[..., 1] - rgb[..., 0] > 60).sum() > 30  # the green goal marker
    assert ((rgb[..., 2] - rgb[..., 0] > 80) & (rgb[..., 2] > 150)).sum() > 20  # the blue trail
    goal_px = np.argwhere(rgb[..., 1] - rgb[..., 0] > 60).mean(0)
    assert goal_px[1] < 160 and goal_px[0] < 160  # top left: x < 0, y > 0


def test_mujoco_frames_follow_the_body_and_show_the_goal():
    from dataclasses import replace

    from dads.config import preset_config
    from dads.envs import make_env, render_frame

    venv, _ = make_env(replace(preset_config("ant-xy-offpolicy"), episode_length=5), num_envs=1,
                       render_mode="rgb_array")  # fmt: skip
    try:
        venv.reset(seed=0)
        base = venv.envs[0].unwrapped
        qpos, qvel = base.data.qpos.copy(), base.data.qvel.copy()
        qpos[:2] = (30.0, -20.0)  # far from the origin: a fixed camera would show only the floor
        base.set_state(qpos, qvel)
        near = render_frame(venv.envs[0], goal=(31.0, -19.0)).astype(int)
        tan = (near[..., 0] - near[..., 2] > 60) & (near[..., 0] > 120)
        assert near.shape == (320, 320, 3) and tan.sum() > 200  # the Ant, in frame
        assert (near[..., 1] - near[..., 0] > 60).sum() > 100  # the goal's green disc and post
    finally:
        venv.close()


def test_recorded_frames_stop_with_the_episode():
    from dataclasses import replace

    from dads.config import preset_config
    from dads.zero_shot import record_episodes, xy_reached

    venv, spec = make_env(replace(preset_config("point-mass"), episode_length=12), num_envs=2,
                          render_mode="rgb_array")  # fmt: skip
    obs, _ = venv.reset(seed=0)
    act = lambda t, obs: np.tile([1.0, 0.0], (2, 1))  # noqa: E731 - straight along x, 0.2 m a step
    positions, frames = record_episodes(venv, obs, obs[:, :2].copy(), act, 15, xy_reached(spec.xy_dims),
                                        render=True, goal=np.array([3.0, 0.0]))  # fmt: skip
    venv.close()
    assert positions.shape == (16, 2, 2) and len(frames) == 12  # u_0..u_11: none after the episode's end
    blue = [((f[..., 2].astype(int) - f[..., 0] > 80) & (f[..., 2] > 150)).sum() for f in frames]
    assert blue[0] == 0 and blue[-1] > blue[6] > 0  # the trail grows; no frame of the reset pose


def _python(cwd, code: str, *flags: str) -> subprocess.CompletedProcess:
    """``python FLAGS -c CODE`` in ``cwd``, which must exit 0 (its stderr's tail if not)."""
    r = subprocess.run([sys.executable, *flags, "-c", code], cwd=cwd, capture_output=True, text=True,
                       timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    return r


def test_mujoco_warnings_reach_python_warnings_not_a_log_file_in_the_cwd(tmp_path):
    """MuJoCo's own handler prints "WARNING: ..." and appends to MUJOCO_LOG.TXT in the current
    directory (HalfCheetah-v5's asset warns at every load); dads routes them to ``warnings``: a
    deprecation of an upstream asset is a DeprecationWarning (hidden by default), the rest a
    MujocoWarning."""
    code = ("from dads.config import preset_config; from dads.envs import make_env\n"
            "for cfg in (preset_config('halfcheetah', num_envs=1, env='HalfCheetah-v5', xy_dims='0'),\n"
            "            preset_config('halfcheetah', num_envs=1)):  # gymnasium's id, then dads's name\n"
            "    venv, _ = make_env(cfg); venv.reset(seed=0); venv.close()")  # fmt: skip
    r = _python(tmp_path, code)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert "settotalmass" not in r.stdout + r.stderr


def test_mujoco_warnings_made_errors_are_printed_not_an_abort(tmp_path):
    """With -W error a warning raises, and an exception inside MuJoCo's C code aborts the process
    ("libc++abi: terminating"): the handler prints what it could not raise instead."""
    code = ("from dads.config import preset_config; from dads.envs import make_env; "
            "venv, _ = make_env(preset_config('halfcheetah', num_envs=1)); venv.reset(seed=0)")  # fmt: skip
    r = _python(tmp_path, code, "-W", "error")
    assert "DeprecationWarning: MuJoCo: compiler attribute 'settotalmass' is deprecated" in r.stderr


def test_an_unstable_mujoco_simulation_warns_with_mujocos_message():
    from dads.envs import MujocoWarning

    venv, _ = make_env(preset_config("ant-xy-offpolicy", num_envs=1))
    venv.reset(seed=0)
    venv.envs[0].unwrapped.data.qvel[:] = np.inf
    with pytest.warns(MujocoWarning, match="simulation is unstable"):
        venv.step(np.zeros((1, 8), np.float32))
    venv.close()
