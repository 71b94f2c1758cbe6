"""The arm's solver options (envs/assets/reacher3d.xml) stay close to MuJoCo's defaults.

Classic MuJoCo, 20 episodes of 500 steps from collision-free starts under the same random
torques (about a third of the steps in floor or base contact): the fingertip of the arm with
the shipped options against the arm with 100 iterations, 50 line-search iterations and warm
start (benchmarks/env_throughput.py's accuracy line). Two iterations with warm start gave a
0.58 mm mean gap and 51 mm at worst, which these bounds reject.
"""

from benchmarks.env_throughput import accuracy_gap


def test_fingertip_gap_to_default_solver_options_is_small():
    gap = accuracy_gap(episodes=20, steps=500)
    assert gap["steps_with_contact_fraction"] > 0.2, "the episodes should exercise the contacts"
    assert gap["fingertip_gap_mm_mean"] < 0.3
    assert gap["fingertip_gap_mm_max"] < 15.0
