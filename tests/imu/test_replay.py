"""The replay end to end: a competent scripted controller succeeds, a zero policy does not."""

import json
import os
import sys

import mujoco
import numpy as np
import pytest

from envs import task
from envs.model import load_model
from snntd3_jax.imu import imu_targets, plot_replay, replay, synthetic_recording
from snntd3_jax.imu.replay import zero_order_hold
from snntd3_jax.imu.video import open_video


class IkPdController:
    """A scripted policy on the observation: analytic inverse kinematics, joint PD, gravity compensation.

    From the obs: q = atan2(sin q, cos q), qdot = obs[6:9] / 0.1, target = shoulder + 0.21 *
    obs[9:12]. The yaw faces the target; shoulder and elbow solve the planar two-link problem
    (0.1 m and 0.11 m). Torque = kp (q_des - q) - kd qdot + gravity load (from a
    private MjData of the same model), sent as action = torque / gear.
    """

    def __init__(self, kp=3.0, kd=0.08):
        self.model = load_model()
        self.data = mujoco.MjData(self.model)
        self.kp, self.kd = kp, kd
        self.gear = float(self.model.actuator_gear[0, 0])
        self.branch = -1.0  # elbow up

    def __call__(self, obs):
        obs = np.asarray(obs, dtype=float)
        q = np.arctan2(obs[3:6], obs[0:3])
        qdot = obs[6:9] / task.VELOCITY_SCALE
        q_des = self.inverse_kinematics(obs[9:12] * task.REACH)
        error = q_des - q
        error[0] = (error[0] + np.pi) % (2 * np.pi) - np.pi
        self.data.qpos[:] = q
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
        torque = self.kp * error - self.kd * qdot + self.data.qfrc_bias
        return np.clip(torque / self.gear, -1.0, 1.0).astype(np.float32)

    def inverse_kinematics(self, d):
        """Joint angles (3,) putting the fingertip at d (3,) m from the shoulder.

        Elbow up (clear of the floor) unless a high target would push the shoulder past its
        limit (+-1.9 rad), then elbow down; a hysteresis band keeps the arm from flipping back
        and forth between the two branches."""
        rho, h = np.hypot(d[0], d[1]), d[2]
        l1, l2 = task.LINK1_LENGTH, task.FINGERTIP_OFFSET
        cos_bend = np.clip((rho**2 + h**2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)

        def solve(branch):
            bend = branch * np.arccos(cos_bend)
            lift = np.arctan2(h, rho) - np.arctan2(l2 * np.sin(bend), l1 + l2 * np.cos(bend))
            return np.array([np.arctan2(d[1], d[0]), -lift, -bend])

        up = solve(-1.0)
        if abs(up[1]) > 1.8:
            self.branch = 1.0
        elif abs(up[1]) < 1.6:
            self.branch = -1.0
        return up if self.branch < 0 else solve(1.0)


@pytest.fixture(scope="module")
def stream():
    rec, truth = synthetic_recording(seed=1, n_holds=8)
    return imu_targets(rec), truth


@pytest.fixture(scope="module")
def scripted(stream):
    s, _ = stream
    return replay(IkPdController(), s.t, s.targets, s.holds)


def test_competent_controller_succeeds(stream, scripted):
    s, truth = stream
    assert scripted.trials == len(truth.holds) == len(s.holds)
    assert scripted.success_rate >= 0.9
    assert scripted.held_rate >= 0.8
    assert scripted.hold_tracking_error_mm_median < 1.0
    assert all(r.reached == (r.min_error_mm < 5.0) for r in scripted.per_trial)
    assert scripted.warnings == ()


def test_zero_policy_fails(stream):
    s, _ = stream
    result = replay(lambda obs: np.zeros(3, dtype=np.float32), s.t, s.targets, s.holds)
    assert result.success_rate <= 0.2
    assert result.tracking_error_mm_median > 20.0


def test_series_and_summary(stream, scripted):
    s, _ = stream
    series = scripted.series
    n = scripted.steps + 1
    assert series.t.shape == (n,) and series.target.shape == (n, 3) and series.fingertip.shape == (n, 3)
    np.testing.assert_allclose(np.diff(series.t), task.CONTROL_DT, atol=1e-9)
    np.testing.assert_allclose(series.error, np.linalg.norm(series.target - series.fingertip, axis=1))
    # zero-order hold: the target at each control step is the latest IMU target
    np.testing.assert_array_equal(series.target, zero_order_hold(s.t, s.targets, series.t))
    assert set(np.unique(series.trial)) == set(range(scripted.trials)) | {-1}
    assert scripted.exec_time_ms.shape == (scripted.steps,)
    assert 0.0 < scripted.exec_time_ms_median <= scripted.exec_time_ms_p95 < 50.0
    summary = json.loads(json.dumps(scripted.summary()))
    assert summary["trials"] == scripted.trials and summary["success_rate"] == scripted.success_rate


def test_target_moves_at_the_imu_rate():
    t = np.arange(0.0, 1.0, 0.02)
    targets = np.tile([0.12, 0.0, 0.1], (len(t), 1))
    targets[:, 1] = np.linspace(-0.05, 0.05, len(t))
    result = replay(lambda obs: np.zeros(3), t, targets, np.zeros((0, 2)))
    changes = np.flatnonzero(np.any(np.diff(result.series.target, axis=0) != 0, axis=1)) + 1
    phase = result.series.t[changes] / 0.02
    np.testing.assert_allclose(phase, np.round(phase), atol=1e-6)  # only at IMU sample times
    assert len(changes) == len(t) - 1 and result.trials == 0


def test_bad_inputs():
    t = np.arange(0.0, 0.5, 0.02)
    targets = np.tile([0.12, 0.0, 0.1], (len(t), 1))
    with pytest.raises(ValueError, match="expected 3 finite numbers"):
        replay(lambda obs: np.zeros(2), t, targets, [])
    with pytest.raises(ValueError, match="steps 0.01 s per action"):
        replay(lambda obs: np.zeros(3), t, targets, [], control_dt=0.02)
    with pytest.raises(ValueError, match="strictly increasing"):
        replay(lambda obs: np.zeros(3), t[::-1], targets, [])


def test_plot(scripted, tmp_path):
    path = tmp_path / "replay.png"
    fig = plot_replay(scripted, path, title="scripted")
    assert path.stat().st_size > 10_000
    assert len(fig.axes) == 2


def test_video_falls_back_without_imageio(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio", None)
    monkeypatch.setitem(sys.modules, "imageio.v2", None)
    writer = open_video(tmp_path / "replay.mp4", fps=10)
    assert "pip install imageio" in writer.note
    writer.append(np.zeros((24, 32, 3), dtype=np.uint8))
    folder = writer.close()
    assert (folder / "frame_00000.png").is_file()


def test_video_of_a_short_replay(tmp_path):
    os.environ.setdefault("MUJOCO_GL", "egl")
    t = np.arange(0.0, 0.3, 0.02)
    targets = np.tile([0.12, 0.05, 0.1], (len(t), 1))
    result = replay(
        IkPdController(), t, targets, [], video_path=tmp_path / "replay.gif", video_fps=10, video_size=(160, 120)
    )
    if any("video stopped" in w for w in result.warnings):
        pytest.skip(f"no offscreen OpenGL here: {result.warnings}")
    from PIL import Image

    with Image.open(result.video_path) as gif:
        assert gif.n_frames == 3 and gif.size == (160, 120)
