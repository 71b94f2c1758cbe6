"""What the tests share: the repository's paths and a CPU-sized training config."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]  # the repository
DATA = ROOT / "tests" / "data"


def tiny_config(**overrides):
    """A TrainConfig small enough to compile and run in seconds on a CPU."""
    from snntd3_jax.config import TrainConfig

    values = dict(
        num_envs=4, hidden=16, timesteps=2, batch_size=16, updates_per_iter=2, buffer_size=256,
        warmup_steps=16, iters_per_chunk=4, total_steps=16 + 4 * 4 * 3, eval_every=2, eval_episodes=4,
        checkpoint_every=1, episode_length=20,
    )
    values.update(overrides)
    return TrainConfig.of(**values)
