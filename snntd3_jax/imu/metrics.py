"""Orientation error as the BROAD benchmark scores it."""

from __future__ import annotations

import numpy as np

from snntd3_jax.imu import quaternion as Q


def orientation_errors(q_est, q_ref, mask=None):
    """(errors, offset): per-sample error angle (N,) in rad after removing one heading offset.

    The error of a sample is the angle of ``q_ref * conj(q_est)``; before taking it, the
    estimate is turned about earth z by the circular mean of the heading error over the
    scored samples (``mask`` (N,) bool, default all), since the heading of a 6-D estimate is
    only known up to a constant (Laidig et al., BROAD, Data 2021). Samples where either
    quaternion is NaN, or outside ``mask``, are NaN in ``errors``. ``offset`` is in rad.
    """
    q_est, q_ref = np.asarray(q_est, dtype=float), np.asarray(q_ref, dtype=float)
    scored = np.all(np.isfinite(q_ref), axis=-1) & np.all(np.isfinite(q_est), axis=-1)
    if mask is not None:
        scored &= np.asarray(mask, dtype=bool)
    if not np.any(scored):
        raise ValueError("no sample to score: every reference quaternion is NaN or masked out")
    aligned, offset = Q.remove_heading_offset(q_est[scored], q_ref[scored])
    errors = np.full(len(q_est), np.nan)
    errors[scored] = Q.angle(Q.multiply(q_ref[scored], Q.conjugate(aligned)))
    return errors, offset


def rms_error_deg(q_est, q_ref, mask=None) -> float:
    """RMS of ``orientation_errors`` over the scored samples, in degrees."""
    errors, _ = orientation_errors(q_est, q_ref, mask)
    return float(np.rad2deg(np.sqrt(np.nanmean(errors**2))))
