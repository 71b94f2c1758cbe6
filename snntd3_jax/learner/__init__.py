"""The learner: spiking layers, the two-neuron encoder, networks, the replay buffer and TD3."""
