"""The two-neuron encoder of the spiking actor: the one implementation, for JAX and numpy arrays.

Each state value s becomes two input currents, (max(s, 0), max(-s, 0)), so that a signed value
drives one of two non-negative neurons: (..., n) -> (..., 2n), the positive parts first. The
networks (JAX), the numpy forward pass of a trained policy, the NIR simulator and the energy
proxy all call this function, with whichever array type they hold.
"""

from __future__ import annotations

import numpy as np


def two_neuron_encode(state):
    """(..., n) -> (..., 2n): (max(s, 0), max(-s, 0)); JAX arrays (and tracers) in, JAX out, else numpy."""
    if type(state).__module__.startswith(("jax", "jaxlib")):
        import jax.numpy as xp
    else:
        xp = np
    return xp.concatenate([xp.maximum(state, 0.0), xp.maximum(-state, 0.0)], axis=-1)
