"""benchmarks/following.py: the tracking error on moving targets and its table."""

import numpy as np
import pytest

from benchmarks import following


def test_the_summary_scores_only_the_steps_after_the_settling_time():
    errors = np.full((10, 4), 0.5)  # 0.5 m off for the settling steps: they must not count
    errors[3:] = np.array([0.001, 0.002, 0.004, 0.02])  # after them: three of four envs within 5 mm
    row = following.summarise(errors, settle_steps=3, radius=0.005)
    assert row["steps_scored"] == 7 * 4
    assert row["within_radius_share"] == pytest.approx(0.75)
    assert row["error_mm_median"] == pytest.approx(3.0)
    assert row["error_mm_p95"] == pytest.approx(np.percentile([1, 2, 4, 20] * 7, 95))


def test_the_table_names_policy_motion_and_the_three_figures():
    data = {"episodes": 8, "steps": 300, "settle_s": 1.0, "seed": 4242,
            "rows": [{"policy": "release", "motion": "glides", "error_mm_median": 2.4, "error_mm_p95": 43.0,
                      "within_radius_share": 0.746, "steps_scored": 1600}]}
    text = following.render_markdown(data)
    assert "| release | glides | 2.40 mm | 43.0 mm | 0.746 |" in text and "8 MJX episodes of 3 s" in text


def test_bad_sizes_are_refused_before_any_work(capsys):
    with pytest.raises(SystemExit) as exit_:
        following.main(["--checkpoint", "checkpoints/reacher3d_snn", "--steps", "100", "--settle-s", "2"])
    assert exit_.value.code == 2 and "--settle-s" in capsys.readouterr().err
