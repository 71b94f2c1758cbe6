"""Writes the small Myo exports in tests/data/ (run from the repository root; deterministic).

One synthetic 2 s forearm stream (0.3 s still, a 0.7 s reach, a 1 s hold; gyroscope noise
3 deg/s, so there is no 1 s rest) written the ways common Myo recorders write it (see the
docstring of ``snntd3_jax.imu.io``): the common recorders' Myo CSV, a Myo Data Capture set, a raw-integer
myo-raw style log, and a pyomyo-style CSV as a European spreadsheet saves it (semicolons,
decimal commas, BOM, CRLF, milliseconds). The device quaternion is given in a world frame of
its own (turned 70 degrees from the earth frame), as an armband's is.

    python tests/data/make_myo_exports.py
"""

from pathlib import Path

import numpy as np

from snntd3_jax.imu import quaternion as Q
from snntd3_jax.imu.recording import GRAVITY
from snntd3_jax.imu.synthetic import SyntheticConfig, synthetic_stream

DATA = Path(__file__).resolve().parent
SEED = 11
CONFIG = SyntheticConfig(n_holds=1, rest_s=0.3, hold_s=(1.0, 1.0), reach_s=(0.7, 0.7), gyro_noise_dps=3.0)
EPOCH_US = 1_541_872_381_000_000  # Myo SDK timestamps: microseconds on the hub's own clock
DEVICE_WORLD = Q.from_rotvec(np.deg2rad(70.0) * np.array([0.3, -0.2, 0.93]) / np.linalg.norm([0.3, -0.2, 0.93]))


def stream():
    """(t s from 0, gyr deg/s, acc g, device quaternion w,x,y,z) of the 2 s stream."""
    raw, _, _ = synthetic_stream(SEED, CONFIG)
    quat = Q.positive_w(Q.multiply(DEVICE_WORLD, raw.quat))
    quat = np.round(quat * 16384) / 16384
    return raw.t - raw.t[0], np.rad2deg(raw.gyr), raw.acc / GRAVITY, quat


def main():
    t, gyr, acc, quat = stream()
    us = EPOCH_US + np.round(t * 1e6).astype(np.int64)
    w, x, y, z = quat.T
    rows = ["index,timestamp,orientation_x,orientation_y,orientation_z,orientation_w,gyroscope_x,gyroscope_y,"
            "gyroscope_z,acceleration_x,acceleration_y,acceleration_z"]  # fmt: skip
    for i in range(len(t)):
        rows.append(
            f"{i},{us[i]},{x[i]:.6f},{y[i]:.6f},{z[i]:.6f},{w[i]:.6f},"
            + ",".join(f"{v:.4f}" for v in gyr[i]) + "," + ",".join(f"{v:.6f}" for v in acc[i])
        )
    (DATA / "myo_spec_2s.csv").write_text("\n".join(rows) + "\n")

    cap = DATA / "myo_capture"
    cap.mkdir(exist_ok=True)
    stamp = EPOCH_US // 1_000_000
    for name, header, values in (
        ("gyro", "timestamp,x,y,z", gyr),
        ("accelerometer", "timestamp,x,y,z", acc),
        ("orientation", "timestamp,x,y,z,w", np.stack([x, y, z, w], axis=1)),
    ):
        lines = [header] + [f"{us[i]}," + ",".join(f"{v:.6g}" for v in values[i]) for i in range(len(t))]
        (cap / f"{name}-{stamp}.csv").write_text("\n".join(lines) + "\n")

    lines = ["timestamp,ori_w,ori_x,ori_y,ori_z,accel_1,accel_2,accel_3,gyro_1,gyro_2,gyro_3"]
    for i in range(len(t)):
        q = np.round(quat[i] * 16384).astype(int)
        a = np.round(acc[i] * 2048).astype(int)
        g = np.round(gyr[i] * 16).astype(int)
        lines.append(f"{1541872381.0 + t[i]:.6f}," + ",".join(str(v) for v in (*q, *a, *g)))
    (DATA / "myo_raw_log.csv").write_text("\n".join(lines) + "\n")

    lines = ["Timestamp;Quat_w;Quat_x;Quat_y;Quat_z;Acc_x;Acc_y;Acc_z;Gyro_x;Gyro_y;Gyro_z"]
    for i in range(len(t)):
        cells = [f"{t[i] * 1e3:.3f}"] + [f"{v:.6f}" for v in quat[i]] + [f"{v:.6f}" for v in acc[i]] + [f"{v:.4f}" for v in gyr[i]]
        lines.append(";".join(c.replace(".", ",") for c in cells))
    (DATA / "myo_pyomyo_semicolon.csv").write_bytes(("\ufeff" + "\r\n".join(lines) + "\r\n").encode("utf-8"))


if __name__ == "__main__":
    main()
