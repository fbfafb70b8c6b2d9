"""MuJoCo's warnings go to the run's log and a counter, never to MUJOCO_LOG.TXT in the cwd (issue 15, item 7)."""

from __future__ import annotations

import threading

import mujoco
import numpy as np
from mujoco import rollout

from bidexhd.sim.mujoco_warnings import MujocoWarnings

BALL = '<mujoco><worldbody><body><freejoint/><geom size=".1"/></body></worldbody></mujoco>'


def blow_up_state(model: mujoco.MjModel) -> np.ndarray:
    data = mujoco.MjData(model)
    data.qvel[:] = 1e30  # MuJoCo warns "Nan, Inf or huge value in QVEL" and resets the world
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.zeros(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state, spec)
    return state


def test_warnings_are_logged_and_counted_not_written_to_the_cwd(tmp_path, monkeypatch, capfd):
    monkeypatch.chdir(tmp_path)
    model = mujoco.MjModel.from_xml_string(BALL)
    previous = mujoco.get_mju_user_warning()
    with MujocoWarnings(tmp_path / "run" / "mujoco.log") as warnings:
        data = mujoco.MjData(model)
        data.qvel[:] = 1e30
        mujoco.mj_step(model, data)
    assert warnings.count == 1 and "huge value in QVEL" in warnings.first
    assert "MuJoCo warning: Nan, Inf or huge value in QVEL" in (tmp_path / "run" / "mujoco.log").read_text()
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert "QVEL" not in capfd.readouterr().err
    assert "MuJoCo warned 1 time(s)" in warnings.summary()
    assert mujoco.get_mju_user_warning() is previous


def test_warnings_from_rollout_threads_reach_the_handler(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    model = mujoco.MjModel.from_xml_string(BALL)
    state = blow_up_state(model)
    with MujocoWarnings() as warnings:
        def run():
            rollout.rollout([model], [mujoco.MjData(model)], state[None], nstep=2)

        threads = [threading.Thread(target=run) for _ in range(4)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    assert warnings.count == 4
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
