"""The IMU pipeline: read a recording, fuse orientation, calibrate, map to targets, replay.

Numpy (h5py optionally for BROAD files, vqf optionally as a reference filter), no JAX; the
target constants and the replay come from ``envs``, which imports classic MuJoCo.

    rec = load_recording("arm.csv")                         # Myo exports, SI CSV or BROAD HDF5
    stream = imu_targets(rec, calibration="auto")           # calibrate, fuse, map, holds
    result = replay(policy, stream.t, stream.targets, stream.holds)
    plot_replay(result, "replay.png")

Live streams (Lab Streaming Layer, the optional pylsl): ``online.py`` has the pipeline in
incremental forms, ``live.py`` the follower, ``stream.py`` the sender, ``view.py`` the view.
"""

from snntd3_jax.imu.calibration import Calibration, CalibrationError, calibrate
from snntd3_jax.imu.fusion import FusionParams, estimate_orientation, roll_pitch_yaw, roll_pitch_yaw_deg
from snntd3_jax.imu.holds import detect_holds
from snntd3_jax.imu.io import CsvOptions, load_recording, write_myo_csv, write_si_csv
from snntd3_jax.imu.mapping import in_workspace, orientation_to_targets
from snntd3_jax.imu.metrics import orientation_errors, rms_error_deg
from snntd3_jax.imu.pipeline import ImuTargets, imu_targets
from snntd3_jax.imu.plot import plot_replay
from snntd3_jax.imu.recording import ImuFormatError, Recording, RecordingError, resample

# the function shadows its module's name here; import the module's other names with
# ``from snntd3_jax.imu.replay import ReplayResult``
from snntd3_jax.imu.replay import ReplayResult, replay
from snntd3_jax.imu.synthetic import SyntheticConfig, SyntheticTruth, synthetic_recording

__all__ = [
    "Calibration",
    "CalibrationError",
    "CsvOptions",
    "FusionParams",
    "ImuFormatError",
    "ImuTargets",
    "Recording",
    "RecordingError",
    "ReplayResult",
    "SyntheticConfig",
    "SyntheticTruth",
    "calibrate",
    "detect_holds",
    "estimate_orientation",
    "imu_targets",
    "in_workspace",
    "load_recording",
    "orientation_errors",
    "orientation_to_targets",
    "plot_replay",
    "replay",
    "resample",
    "rms_error_deg",
    "roll_pitch_yaw",
    "roll_pitch_yaw_deg",
    "synthetic_recording",
    "write_myo_csv",
    "write_si_csv",
]
