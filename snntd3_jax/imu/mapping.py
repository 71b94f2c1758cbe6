"""From the forearm's orientation to reaching targets the arm was trained on.

The forearm axis (a fixed axis of the sensor, +x by default: a Myo armband's x runs along the
forearm) is turned into the earth frame. Its azimuth, relative to the reference pose of the
calibration (no magnetometer: absolute heading is unknown), is the target's azimuth about the
robot's shoulder; its elevation above the horizontal (absolute: gravity is observed) is the
target's elevation. In terms of yaw-pitch-roll angles, azimuth is the forearm's yaw and
elevation its negative pitch. The target is ``SHOULDER + r * (cos el cos az, cos el sin az,
sin el)``, clamped into the shell of ``envs.task``: ``TARGET_R_MIN <= r <= TARGET_R_MAX``,
elevation at most ``TARGET_MAX_ELEVATION`` and the target at least ``TARGET_MIN_HEIGHT``
above the floor, which is exactly the set ``task.target_from_uniform`` samples from in
training.
"""

from __future__ import annotations

import math

import numpy as np

from envs import task
from snntd3_jax.imu import quaternion as Q

SHOULDER = np.asarray(task.SHOULDER, dtype=float)
DEFAULT_RADIUS = 0.5 * (task.TARGET_R_MIN + task.TARGET_R_MAX)  # m, the middle of the shell


def _wrap(angle):
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def forearm_angles(quat, reference_quat=None, forearm_axis=(1.0, 0.0, 0.0)):
    """(azimuth, elevation), each (N,) in rad, of the forearm axis for orientations (N, 4).

    Azimuth is about earth z, relative to the forearm's azimuth in ``reference_quat`` (or
    absolute if None), wrapped to [-pi, pi); elevation is above the horizontal.
    """
    axis = np.asarray(forearm_axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    d = Q.rotate(np.asarray(quat, dtype=float), axis)
    azimuth = np.arctan2(d[..., 1], d[..., 0])
    if reference_quat is not None:
        ref = Q.rotate(np.asarray(reference_quat, dtype=float), axis)
        azimuth = azimuth - np.arctan2(ref[1], ref[0])
    elevation = np.arcsin(np.clip(d[..., 2], -1.0, 1.0))
    return _wrap(azimuth), elevation


def lowest_elevation(radius):
    """Lowest elevation (rad) that keeps a target at ``radius`` (m) TARGET_MIN_HEIGHT above the floor."""
    return np.arcsin(np.clip((task.TARGET_MIN_HEIGHT - SHOULDER[2]) / np.asarray(radius, dtype=float), -1.0, 1.0))


def spherical_to_target(radius, azimuth, elevation):
    """Targets (..., 3) m at ``radius`` (m), ``azimuth`` and ``elevation`` (rad) about the shoulder, clamped."""
    r = np.clip(np.asarray(radius, dtype=float), task.TARGET_R_MIN, task.TARGET_R_MAX)
    el = np.clip(np.asarray(elevation, dtype=float), lowest_elevation(r), task.TARGET_MAX_ELEVATION)
    az = np.asarray(azimuth, dtype=float)
    r, az, el = np.broadcast_arrays(r, az, el)
    offset = np.stack([r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az), r * np.sin(el)], axis=-1)
    return offset + SHOULDER


def clamp_to_workspace(xyz):
    """Points (..., 3) m moved into the target shell (radius, elevation and height clamped)."""
    d = np.asarray(xyz, dtype=float) - SHOULDER
    r = np.linalg.norm(d, axis=-1)
    az = np.arctan2(d[..., 1], d[..., 0])
    el = np.arcsin(np.clip(d[..., 2] / np.maximum(r, 1e-12), -1.0, 1.0))
    return spherical_to_target(r, az, el)


def in_workspace(xyz, tol: float = 1e-9):
    """(...) bool: whether targets lie in the shell that training samples targets from."""
    d = np.asarray(xyz, dtype=float) - SHOULDER
    r = np.linalg.norm(d, axis=-1)
    sin_el = d[..., 2] / np.maximum(r, 1e-12)
    return (
        (r >= task.TARGET_R_MIN - tol)
        & (r <= task.TARGET_R_MAX + tol)
        & (d[..., 2] + SHOULDER[2] >= task.TARGET_MIN_HEIGHT - tol)
        & (sin_el <= np.sin(task.TARGET_MAX_ELEVATION) + tol)
    )


def orientation_to_targets(
    quat,
    reference_quat=None,
    *,
    radius: float = DEFAULT_RADIUS,
    forearm_axis=(1.0, 0.0, 0.0),
    azimuth_offset: float = 0.0,
    azimuth_gain: float = 1.0,
    elevation_offset: float = 0.0,
    elevation_gain: float = 1.0,
):
    """Targets (N, 3) in metres, world frame of the arm, for forearm orientations (N, 4).

    ``azimuth = azimuth_offset + azimuth_gain * forearm azimuth`` (relative to the reference
    pose, so the reference points along the robot's +x when the offset is 0) and
    ``elevation = elevation_offset + elevation_gain * forearm elevation``, both in rad; the
    target at ``radius`` m from the shoulder, clamped into the trained workspace.
    """
    az, el = forearm_angles(quat, reference_quat, forearm_axis)
    return spherical_to_target(
        radius, _wrap(azimuth_offset + azimuth_gain * az), elevation_offset + elevation_gain * el
    )


class TargetMap:
    """``orientation_to_targets`` for one orientation at a time, in plain floats (a live stream's
    per-sample cost: a tenth of the array version's on one row). Same arguments; calling it
    with an orientation (4,) w, x, y, z returns the target (3,) m."""

    def __init__(self, reference_quat=None, *, radius: float = DEFAULT_RADIUS, forearm_axis=(1.0, 0.0, 0.0),
                 azimuth_offset: float = 0.0, azimuth_gain: float = 1.0, elevation_offset: float = 0.0,
                 elevation_gain: float = 1.0):  # fmt: skip
        axis = np.asarray(forearm_axis, dtype=float)
        self.axis = tuple(float(v) for v in axis / np.linalg.norm(axis))
        self.ref_azimuth = 0.0
        if reference_quat is not None:
            ref = Q.rotate(np.asarray(reference_quat, dtype=float), np.asarray(self.axis))
            self.ref_azimuth = float(np.arctan2(ref[1], ref[0]))
        self.r = min(max(float(radius), task.TARGET_R_MIN), task.TARGET_R_MAX)
        self.el_min, self.el_max = float(lowest_elevation(self.r)), float(task.TARGET_MAX_ELEVATION)
        self.az = (float(azimuth_offset), float(azimuth_gain))
        self.el = (float(elevation_offset), float(elevation_gain))

    def __call__(self, quat) -> np.ndarray:
        w, x, y, z = (float(v) for v in quat)
        ux, uy, uz = self.axis
        # the forearm axis in the earth frame: the rotation matrix of q times the axis
        dx = (1 - 2 * (y * y + z * z)) * ux + 2 * (x * y - w * z) * uy + 2 * (x * z + w * y) * uz
        dy = 2 * (x * y + w * z) * ux + (1 - 2 * (x * x + z * z)) * uy + 2 * (y * z - w * x) * uz
        dz = 2 * (x * z - w * y) * ux + 2 * (y * z + w * x) * uy + (1 - 2 * (x * x + y * y)) * uz
        azimuth = _wrap_float(math.atan2(dy, dx) - self.ref_azimuth)
        elevation = math.asin(min(max(dz, -1.0), 1.0))
        az = _wrap_float(self.az[0] + self.az[1] * azimuth)
        el = min(max(self.el[0] + self.el[1] * elevation, self.el_min), self.el_max)
        r = self.r
        return np.array([r * math.cos(el) * math.cos(az), r * math.cos(el) * math.sin(az), r * math.sin(el)]) + SHOULDER


def _wrap_float(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
