"""snntd3_jax: a spiking actor network trained with TD3 on MuJoCo MJX."""
