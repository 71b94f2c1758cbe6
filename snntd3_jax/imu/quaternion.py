"""Unit quaternions as numpy arrays (..., 4) ordered w, x, y, z.

Convention: a quaternion ``q`` maps sensor (body) coordinates to earth coordinates,
``v_earth = q * v_body * conj(q)``; the earth frame is z-up (gravity along -z). Gyroscope
rates are body-frame, so integration right-multiplies: ``q_next = q * exp(omega * dt)``.
Angles are radians. Everything here is vectorised over leading axes.
"""

from __future__ import annotations

import numpy as np

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def multiply(a, b):
    """Hamilton product a * b (..., 4)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def conjugate(q):
    """The inverse of a unit quaternion (..., 4)."""
    return np.asarray(q, dtype=float) * np.array([1.0, -1.0, -1.0, -1.0])


def normalize(q):
    """q scaled to unit norm (..., 4)."""
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def positive_w(q):
    """The same rotations with w >= 0 (q and -q are the same rotation)."""
    q = np.asarray(q, dtype=float)
    return np.where(q[..., :1] < 0.0, -q, q)


def from_rotvec(r):
    """Quaternion (..., 4) of the rotation vector r (..., 3): axis times angle in rad."""
    r = np.asarray(r, dtype=float)
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    # sin(a/2)/a -> 1/2 as a -> 0; the series keeps small angles exact to double precision.
    small = angle < 1e-8
    safe = np.where(small, 1.0, angle)
    scale = np.where(small, 0.5 - angle**2 / 48.0, np.sin(0.5 * safe) / safe)
    return np.concatenate([np.cos(0.5 * angle), r * scale], axis=-1)


def to_rotvec(q):
    """Rotation vector (..., 3) in rad of q, with the angle in [0, pi]."""
    q = positive_w(q)
    vec = q[..., 1:]
    s = np.linalg.norm(vec, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    small = s < 1e-12
    return vec * np.where(small, 2.0, angle / np.where(small, 1.0, s))


def angle(q):
    """Rotation angle (...) in rad, in [0, pi], of q."""
    q = np.asarray(q, dtype=float)
    return 2.0 * np.arctan2(np.linalg.norm(q[..., 1:], axis=-1), np.abs(q[..., 0]))


def angle_between(a, b):
    """Angle (...) in rad of the rotation that takes orientation a to orientation b."""
    return angle(multiply(conjugate(a), b))


def rotate(q, v):
    """v (..., 3) rotated by q (..., 4): body to earth coordinates."""
    return np.einsum("...ij,...j->...i", to_matrix(q), np.asarray(v, dtype=float))


def to_matrix(q):
    """Rotation matrix (..., 3, 3) of a unit quaternion."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=-2,
    )


def from_tilt(acc):
    """Orientation (..., 4) whose body frame measures ``acc`` (..., 3) as gravity at rest.

    An accelerometer at rest measures +g along the earth's up axis, so this is the smallest
    rotation taking the direction of ``acc`` (body frame) onto +z: a pure tilt, whose twist
    about the vertical is zero. That fixes the otherwise unobservable heading by convention.
    """
    a = np.asarray(acc, dtype=float)
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    # half-way vector trick: q = (1 + a.z, a x z) normalised; degenerate when a = -z.
    w = 1.0 + a[..., 2]
    xyz = np.stack([a[..., 1], -a[..., 0], np.zeros_like(w)], axis=-1)
    q = np.concatenate([w[..., None], xyz], axis=-1)
    upside_down = w < 1e-9
    q = np.where(upside_down[..., None], np.array([0.0, 1.0, 0.0, 0.0]), q)
    return normalize(q)


def heading(q):
    """Heading (...) in rad: the rotation about earth z in a yaw-pitch-roll decomposition."""
    return to_euler(q)[..., 2]


def about_z(psi):
    """Quaternion (..., 4) of a rotation by psi (...) rad about the earth z axis."""
    psi = np.asarray(psi, dtype=float)
    zero = np.zeros_like(psi)
    return np.stack([np.cos(0.5 * psi), zero, zero, np.sin(0.5 * psi)], axis=-1)


def to_euler(q):
    """Roll, pitch, yaw (..., 3) in rad of q, intrinsic z-y'-x'' (yaw, then pitch, then roll).

    ``q = about_z(yaw) * about_y(pitch) * about_x(roll)``; pitch is in [-pi/2, pi/2], and a
    positive pitch turns the body x axis downwards (right-hand rule about y), so the
    elevation of the body x axis above the horizontal is ``-pitch``. Euler angles are an
    output format only: every filter here works on quaternions, since Euler angles are
    singular at pitch = +-90 degrees.
    """
    w, x, y, z = np.moveaxis(normalize(q), -1, 0)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - x * z), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def from_euler(roll, pitch, yaw):
    """Quaternion (..., 4) from roll, pitch, yaw in rad (the inverse of ``to_euler``)."""
    roll, pitch, yaw = (np.asarray(v, dtype=float) for v in (roll, pitch, yaw))
    cr, sr = np.cos(0.5 * roll), np.sin(0.5 * roll)
    cp, sp = np.cos(0.5 * pitch), np.sin(0.5 * pitch)
    cy, sy = np.cos(0.5 * yaw), np.sin(0.5 * yaw)
    return np.stack(
        [
            cy * cp * cr + sy * sp * sr,
            cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr,
            sy * cp * cr - cy * sp * sr,
        ],
        axis=-1,
    )


def make_continuous(q):
    """q (N, 4) with signs flipped so that neighbours are on the same hemisphere.

    Interpolating between q and -q (the same rotation) would pass through zero; NaN rows
    are kept and do not break the chain.
    """
    q = np.array(q, dtype=float, copy=True)
    last = None
    for i in range(len(q)):
        if not np.all(np.isfinite(q[i])):
            continue
        if last is not None and np.dot(q[i], last) < 0.0:
            q[i] = -q[i]
        last = q[i]
    return q


def interpolate(t_src, q_src, t_dst):
    """Orientations (M, 4) at times t_dst, by normalised linear interpolation of q_src (N, 4).

    Between samples a few milliseconds apart, normalised lerp and slerp differ by far less
    than the sensors resolve. A NaN neighbour gives NaN.
    """
    q = make_continuous(q_src)
    out = np.stack([np.interp(t_dst, t_src, q[:, i]) for i in range(4)], axis=-1)
    return normalize(out)


def mean(q):
    """Average orientation (4,) of q (N, 4): the normalised sum after sign alignment.

    Good for orientations that are close together (a rest period); NaN rows are ignored.
    """
    q = np.asarray(q, dtype=float)
    q = q[np.all(np.isfinite(q), axis=-1)]
    if len(q) == 0:
        raise ValueError("mean of no finite quaternions")
    q = np.where((q @ q[0])[:, None] < 0.0, -q, q)
    return normalize(q.sum(axis=0))


def remove_heading_offset(q_est, q_ref):
    """q_est (N, 4) turned about earth z by the constant heading that best matches q_ref.

    The offset is the circular mean of the heading of the error ``q_ref * conj(q_est)``, as
    in the BROAD evaluation (Laidig et al., Data 2021): without a magnetometer the heading
    is only known up to a constant. Rows where either input is NaN are ignored for the mean.
    """
    err = multiply(q_ref, conjugate(q_est))
    ok = np.all(np.isfinite(err), axis=-1)
    # the heading of a rotation about z alone is 2 atan2(z, w); for a general error
    # quaternion this is the twist about z (swing-twist decomposition).
    psi = 2.0 * np.arctan2(err[ok, 3], err[ok, 0])
    offset = np.arctan2(np.mean(np.sin(psi)), np.mean(np.cos(psi)))
    return multiply(about_z(offset), q_est), float(offset)
