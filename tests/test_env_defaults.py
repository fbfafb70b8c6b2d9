"""A run config saved under older EnvConfig defaults is rebuilt with the defaults it ran under
(env_config.ENV_DEFAULTS): session 24 made the tracking clock 1.5× slower than real time, and a checkpoint trained
at real time must still be evaluated at real time."""

from __future__ import annotations

from bidexhd.algorithms.bc_config import BCConfig
from bidexhd.algorithms.teacher_config import TeacherConfig
from bidexhd.sim.env_config import ENV_DEFAULTS, EnvConfig, former_defaults

GRAB_FPS = 50.0


def _saved_before_env_defaults(config) -> dict:
    data = config.to_dict()
    del data["env_defaults"]
    return data


def test_a_new_run_has_todays_defaults_and_keeps_them_through_a_round_trip():
    config = TeacherConfig(env_overrides={"episode_length": 200})
    assert config.env_defaults == ENV_DEFAULTS and former_defaults(ENV_DEFAULTS) == {}
    again = TeacherConfig.from_dict(config.to_dict())
    assert again.env_defaults == ENV_DEFAULTS
    assert again.env_config().tracking_slowdown == EnvConfig().tracking_slowdown == 1.5
    assert again.env_config().tracking_frequency(GRAB_FPS) == 2


def test_a_run_saved_before_the_slower_clock_is_evaluated_at_real_time():
    old = TeacherConfig.from_dict(_saved_before_env_defaults(TeacherConfig(env_overrides={"episode_length": 200})))
    assert old.env_defaults == 1
    env = old.env_config()
    assert env.tracking_slowdown == 1.0 and env.tracking_frequency(GRAB_FPS) == 1 and env.episode_length == 200
    # its own overrides still win over the restored defaults
    explicit = TeacherConfig.from_dict(_saved_before_env_defaults(TeacherConfig(env_overrides={"f": 3})))
    assert explicit.env_config().tracking_frequency(GRAB_FPS) == 3
    bc = BCConfig.from_dict(_saved_before_env_defaults(BCConfig()))
    assert bc.env_config().tracking_frequency(GRAB_FPS) == 1
    assert BCConfig.from_dict(BCConfig().to_dict()).env_config().tracking_frequency(GRAB_FPS) == 2
