"""Export the trained spiking actor network (SAN) as a NIR graph.

    python -m snntd3_jax.policy.nir --checkpoint checkpoints/reacher3d_snn --nir san.nir

NIR, the neuromorphic intermediate representation (Pedersen et al., "Neuromorphic
intermediate representation: a unified instruction set for interoperable brain-inspired
computing", Nature Communications 2024), describes a network as continuous-time nodes joined
by edges. The graph written here (package ``nir``, checked against version 1.0.8) is

    input (36) -> fc1: Affine -> if1: IF (H) -> fc2: Affine -> if2: IF (H)
               -> fc3: Affine -> integrator: I (3) -> output (3)

How our discrete network maps onto NIR's definitions:

* ``Affine``: ``y = W x + b``, ``W`` of shape (out, in): the flax kernel (in, out) transposed.
* ``IF``: ``dv/dt = R I``; ``z = 1`` where ``v > v_threshold``, and then ``v = v_reset``.
  Forward Euler with step ``dt = 1`` and ``r = 1`` gives ``v_t = v_{t-1} + I_t``, our IF
  update (leak 1.0) with no rounding, since multiplying by 1.0 is exact. ``v_reset = 0`` is
  our reset to zero.
* Our spike condition is ``v >= threshold``, NIR's is strict (``v > v_threshold``). The graph
  stores ``v_threshold`` as the largest float32 below our threshold, ``nextafter(thr, -inf)``;
  for float32 membranes ``v > nextafter(thr, -inf)`` holds exactly when ``v >= thr``, so a
  float32 simulator that follows NIR's definition reproduces our spikes, ties included (a
  membrane reaching exactly 1.0 happens, e.g. three steps of 0.33333334). The nominal
  threshold is kept in the metadata.
* Leaky IF (``leak < 1``): ``v_t = leak * v_{t-1} + I_t`` becomes a ``LIF`` node,
  ``tau dv/dt = (v_leak - v) + R I``, with ``v_leak = 0``, ``tau = 1 / (1 - leak)`` and
  ``r = tau``: forward Euler at ``dt = 1`` gives ``v += (1/tau) (-v + tau I)``, i.e.
  ``(1 - 1/tau) v + I``. This holds for forward Euler only (an exact exponential integrator
  would need ``tau = -1 / ln(leak)`` and ``r = 1 / (1 - leak)``); tau and r are stored in
  float64 so that ``1 - dt/tau`` and ``dt r / tau`` round back to our float32 leak and 1.0.
* Reset by subtraction cannot be written: NIR's IF and LIF set the membrane to ``v_reset``
  after a spike, they do not lower it by the threshold. ``san_to_nir`` refuses such a
  checkpoint (``ExportError``) rather than export a different network.
* The output neurons (never spike, no decay, no reset) are NIR's integrator ``I``,
  ``dv/dt = R I``, with ``r = 1``: ``v_t = v_{t-1} + (W3 s2_t + b3)``.
* Edges carry no delay: at every step, all nodes are updated in graph order, so the spikes of
  layer 1 at step t drive layer 2 at the same step t.

What NIR cannot hold, and a consumer must do itself (all of it is also in the graph's
metadata): the two-neuron encoding ``x = concat(max(obs, 0), max(-obs, 0))`` (NIR has no
rectifier node), so the graph's input is the 36 encoded values; the input held constant
(injected as the same current) at each of ``T`` steps of ``dt = 1``, all states starting at
0; and the readout ``action = tanh(v_integrator / T)`` after the T-th step.
``snntd3_jax.policy.nir_runner`` does exactly this.
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np

from snntd3_jax.config import TrainConfig

ENCODING = "two_neuron: x = concat(max(obs, 0), max(-obs, 0)), applied before the input node"
READOUT = "action = tanh(v_integrator / timesteps), v after the last step"
INJECTION = "the input is held constant (the same current) at each of the timesteps; all states start at 0"
INTEGRATION = "forward Euler, dt = 1, zero-delay edges, nodes updated in graph order at each step"


class ExportError(ValueError):
    """A policy that NIR cannot represent exactly; the message is one line."""


def nir_threshold(threshold: float, size: int) -> np.ndarray:
    """NIR's ``v_threshold`` (float32, (size,)) for our ``v >= threshold``: the next float32 below it."""
    below = np.nextafter(np.float32(threshold), np.float32(-np.inf))
    return np.full((size,), below, np.float32)


def _affine(kernel, bias):
    import nir

    return nir.Affine(
        weight=np.ascontiguousarray(np.asarray(kernel, np.float32).T), bias=np.asarray(bias, np.float32).copy()
    )


def _spiking_layer(config: TrainConfig, size: int):
    import nir

    v_threshold = nir_threshold(config.hyper.threshold, size)
    v_reset = np.zeros((size,), np.float32)
    if config.hyper.leak == 1.0:
        return nir.IF(r=np.ones((size,), np.float32), v_threshold=v_threshold, v_reset=v_reset)
    leak = float(np.float32(config.hyper.leak))
    tau = np.full((size,), 1.0 / (1.0 - leak), np.float64)
    return nir.LIF(tau=tau, r=tau.copy(), v_leak=np.zeros((size,), np.float64), v_threshold=v_threshold, v_reset=v_reset)


def check_exportable(config: TrainConfig) -> None:
    """Raises ``ExportError`` for the actors that NIR cannot express exactly."""
    if config.network.actor != "snn":
        raise ExportError(f"only the spiking actor can be exported to NIR, this policy's actor is {config.network.actor!r}")
    if config.network.reset != "zero":
        raise ExportError(
            f"reset {config.network.reset!r} cannot be expressed in NIR (its IF/LIF reset the membrane to v_reset); "
            "export a checkpoint trained with reset 'zero'"
        )
    if config.network.obs_normalization:
        raise ExportError("a policy trained with obs_normalization normalises its input by running statistics, which "
                          "this export does not write as NIR nodes; export a policy trained without it")
    if not 0.0 <= config.hyper.leak <= 1.0:
        raise ExportError(f"leak must lie in [0, 1] to be a NIR IF or LIF node, got {config.hyper.leak}")


def graph_metadata(config: TrainConfig) -> dict:
    """What the consumer needs beyond the nodes (plain values, kept by ``nir.write``)."""
    return {
        "producer": "snntd3_jax",
        "timesteps": int(config.network.timesteps),
        "dt": 1.0,
        "threshold": float(config.hyper.threshold),
        "spike_condition": "v >= threshold (stored as v > nextafter(threshold, -inf) in float32)",
        "reset": config.network.reset,
        "leak": float(config.hyper.leak),
        "encoding": ENCODING,
        "input_injection": INJECTION,
        "integration": INTEGRATION,
        "readout": READOUT,
    }


def san_to_nir(config: TrainConfig, params):
    """The SAN with flax parameters ``params`` as a ``nir.NIRGraph`` (float32 weights)."""
    import nir

    check_exportable(config)
    p = params["params"]
    fc1, fc2, fc3 = (_affine(p[name]["kernel"], p[name]["bias"]) for name in ("fc1", "fc2", "fc3"))
    inputs, hidden, outputs = fc1.weight.shape[1], fc1.weight.shape[0], fc3.weight.shape[0]
    nodes = {
        "input": nir.Input(input_type={"input": np.array([inputs])}),
        "fc1": fc1,
        "if1": _spiking_layer(config, hidden),
        "fc2": fc2,
        "if2": _spiking_layer(config, hidden),
        "fc3": fc3,
        "integrator": nir.I(r=np.ones((outputs,), np.float32)),
        "output": nir.Output(output_type={"output": np.array([outputs])}),
    }
    names = list(nodes)
    edges = list(itertools.pairwise(names))
    return nir.NIRGraph(nodes=nodes, edges=edges, metadata=graph_metadata(config))


def export_nir(policy, path: str | Path):
    """Writes ``policy`` (a ``snntd3_jax.policy.loader.Policy`` of the SAN) to the NIR file ``path``; returns the graph."""
    import jax
    import nir

    graph = san_to_nir(policy.config, jax.device_get(policy.params))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    nir.write(path, graph)
    return graph


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Write a trained spiking actor as a NIR graph.", allow_abbrev=False)
    parser.add_argument("--checkpoint", type=Path, required=True, help="policy directory, run directory or one checkpoint step")
    parser.add_argument("--nir", type=Path, required=True, help="output NIR file (HDF5), e.g. san.nir")
    args = parser.parse_args(argv)
    from snntd3_jax.files import CheckpointError
    from snntd3_jax.paths import file_problem
    from snntd3_jax.policy.loader import load_policy

    if problem := file_problem(args.nir):
        print(f"snntd3_jax.policy.nir: error: --nir: {problem}", file=sys.stderr)
        return 2
    try:
        graph = export_nir(load_policy(args.checkpoint), args.nir)
    except (CheckpointError, ExportError) as err:
        print(f"snntd3_jax.policy.nir: error: {err}", file=sys.stderr)
        return 2
    except ImportError as err:
        print(f"snntd3_jax.policy.nir: error: {err} (pip install nir)", file=sys.stderr)
        return 2
    meta = graph.metadata
    outputs, hidden = graph.nodes["fc3"].weight.shape
    inputs = graph.nodes["fc1"].weight.shape[1]
    kind = type(graph.nodes["if1"]).__name__
    layers = f"{inputs} -> {kind}({hidden}) -> {kind}({hidden}) -> I({outputs})"
    print(f"wrote {args.nir}: {layers}, T={meta['timesteps']}, dt={meta['dt']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
