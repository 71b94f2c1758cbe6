"""A small numpy simulator of NIR graphs with our discrete semantics, and the SAN's policy from one.

``simulate(graph, inputs, timesteps)`` steps a feedforward NIR graph (as ``nir.read`` returns
it) for ``timesteps`` steps of forward Euler with step ``dt``, every node updated in graph
(topological) order at each step, so edges carry no delay; the input is held constant, every
state starts at 0, and a node with several incoming edges sums them. Everything is float32,
as in the trained network. The neuron nodes follow NIR's definitions (Pedersen et al.,
Nature Communications 2024) discretised this way:

* ``IF``:  ``v += dt r I``; ``z = v > v_threshold``; ``v = v_reset`` where ``z``.
* ``LIF``: ``v = (1 - dt/tau) v + dt (v_leak / tau) + (dt r / tau) I``; spike and reset as IF.
* ``I``:   ``v += dt r I``, output ``v``.  ``LI``: as LIF without spikes, output ``v``.
* ``Affine`` ``W x + b``, ``Linear`` ``W x``, ``Scale`` ``s * x``, ``Threshold`` ``x > thr``.

The coefficients ``1 - dt/tau``, ``dt r / tau`` and ``dt r`` are formed in float64 and then
rounded to float32, so that the exported SAN's (``dt r = 1`` and, for a leaky SAN, ``dt r /
tau = 1``) become exactly 1.0 and the update is the trained network's own float32 arithmetic.

``nir_policy(graph)`` wraps that with what the graph's metadata (written by
``snntd3_jax.policy.nir``) says lies outside the nodes: the two-neuron encoding before the input
node, T steps of dt, and ``tanh(v / T)`` of the integrator after the last step.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np

from snntd3_jax.learner.encoding import two_neuron_encode


class NIRRunnerError(ValueError):
    """A graph that this simulator cannot run; the message is one line."""


def _f32(value) -> np.ndarray:
    return np.asarray(value, np.float32)


def _coefficient(value) -> np.ndarray:
    """A float64 product rounded once to float32 (see the module docstring)."""
    return np.asarray(value, np.float64).astype(np.float32)


def topological_order(graph) -> list[str]:
    """Node names so that every edge goes forward; ``NIRRunnerError`` for a cycle."""
    indegree = {name: 0 for name in graph.nodes}
    successors = {name: [] for name in graph.nodes}
    for source, target in graph.edges:
        successors[source].append(target)
        indegree[target] += 1
    ready = deque(name for name in graph.nodes if indegree[name] == 0)
    order = []
    while ready:
        name = ready.popleft()
        order.append(name)
        for target in successors[name]:
            indegree[target] -= 1
            if indegree[target] == 0:
                ready.append(target)
    if len(order) != len(graph.nodes):
        raise NIRRunnerError("the graph has a cycle (recurrent edges); only feedforward graphs are supported")
    return order


class _Node:
    """One NIR node as a stateful float32 step function."""

    def __init__(self, node, dt: float):
        import nir

        self.kind = type(node).__name__
        self.state = None
        if isinstance(node, nir.NIRGraph):
            raise NIRRunnerError("nested NIR graphs are not supported")
        if isinstance(node, nir.Affine):
            self.kernel, self.bias = np.ascontiguousarray(_f32(node.weight).T), _f32(node.bias)
        elif isinstance(node, nir.Linear):
            self.kernel, self.bias = np.ascontiguousarray(_f32(node.weight).T), None
        elif isinstance(node, nir.Scale):
            self.scale = _f32(node.scale)
        elif isinstance(node, nir.Threshold):
            self.threshold = _f32(node.threshold)
        elif isinstance(node, (nir.IF, nir.I)):
            self.decay, self.offset, self.gain = None, None, _coefficient(dt * np.asarray(node.r, np.float64))
        elif isinstance(node, (nir.LIF, nir.LI)):
            tau = np.asarray(node.tau, np.float64)
            self.decay = _coefficient(1.0 - dt / tau)
            self.offset = _coefficient(dt * np.asarray(node.v_leak, np.float64) / tau)
            self.gain = _coefficient(dt * np.asarray(node.r, np.float64) / tau)
        elif not isinstance(node, (nir.Input, nir.Output)):
            raise NIRRunnerError(f"NIR node type {self.kind} is not supported")
        if isinstance(node, (nir.IF, nir.LIF)):
            self.v_threshold, self.v_reset = _f32(node.v_threshold), _f32(node.v_reset)

    def step(self, x: np.ndarray) -> np.ndarray:
        kind = self.kind
        if kind in ("Input", "Output"):
            return x
        if kind in ("Affine", "Linear"):
            y = x @ self.kernel
            return y + self.bias if self.bias is not None else y
        if kind == "Scale":
            return x * self.scale
        if kind == "Threshold":
            return (x > self.threshold).astype(np.float32)
        v = np.zeros_like(x) if self.state is None else self.state
        # v + gain * I, with gain exactly 1.0 for our graphs: the trained network's own sums
        v = (v if self.decay is None else self.decay * v + self.offset) + self.gain * x
        if kind in ("I", "LI"):
            self.state = v
            return v
        spikes = (v > self.v_threshold).astype(np.float32)
        self.state = np.where(spikes > 0, self.v_reset, v).astype(np.float32)
        return spikes


def simulate(
    graph, inputs, timesteps: int, dt: float = 1.0, per_step: bool = False, record: tuple[str, ...] = ()
) -> dict[str, np.ndarray]:
    """Runs ``graph`` for ``timesteps`` steps of ``dt``; returns {name: (T, ..., n)} float32.

    ``inputs`` is one array (..., n) for a graph with one input node, or {input name: array};
    it is held constant over the steps, or, with ``per_step``, has a leading axis of length T
    read step by step. The result has every output node's values at each step, and those of
    the nodes named in ``record`` (e.g. an IF node's spikes).
    """
    if not isinstance(inputs, dict):
        if len(graph.inputs) != 1:
            raise NIRRunnerError(f"the graph has {len(graph.inputs)} input nodes: pass inputs as a dict")
        inputs = {next(iter(graph.inputs)): inputs}
    missing = set(graph.inputs) - set(inputs)
    if missing:
        raise NIRRunnerError(f"no values for the input nodes {sorted(missing)}")
    inputs = {name: _f32(x) for name, x in inputs.items()}
    if per_step and any(x.shape[0] != timesteps for x in inputs.values()):
        raise NIRRunnerError(f"per_step inputs need a leading axis of length {timesteps}")
    order = topological_order(graph)
    units = {name: _Node(graph.nodes[name], dt) for name in order}
    sources = {name: [] for name in order}
    for source, target in graph.edges:
        sources[target].append(source)
    unknown = set(record) - set(graph.nodes)
    if unknown:
        raise NIRRunnerError(f"no nodes named {sorted(unknown)} to record")
    keep = list(graph.outputs) + [name for name in record if name not in graph.outputs]
    traces = {name: [] for name in keep}
    for t in range(timesteps):
        values = {}
        for name in order:
            if name in graph.inputs:
                x = inputs[name][t] if per_step else inputs[name]
            else:
                incoming = [values[s] for s in sources[name]]
                x = incoming[0] if len(incoming) == 1 else np.sum(incoming, axis=0, dtype=np.float32)
            values[name] = units[name].step(x)
        for name in keep:
            traces[name].append(values[name])
    return {name: np.stack(trace) for name, trace in traces.items()}


def encode_f32(obs: np.ndarray) -> np.ndarray:
    """(..., n) -> (..., 2n) float32: the SAN's two-neuron encoding of ``obs``."""
    return two_neuron_encode(_f32(obs))


def nir_policy(graph, timesteps: int | None = None) -> Callable[[np.ndarray], np.ndarray]:
    """obs (..., 18) -> action (..., 3): the exported SAN run by ``simulate``, as its metadata says.

    ``timesteps`` overrides the metadata's T (needed for graphs without our metadata).
    """
    meta = graph.metadata or {}
    steps = int(timesteps if timesteps is not None else meta.get("timesteps", 0))
    if steps < 1:
        raise NIRRunnerError("the graph's metadata has no 'timesteps': pass timesteps")
    dt = float(meta.get("dt", 1.0))
    if len(graph.outputs) != 1:
        raise NIRRunnerError(f"expected one output node, the graph has {len(graph.outputs)}")
    output = next(iter(graph.outputs))

    def policy(obs):
        membrane = simulate(graph, encode_f32(obs), steps, dt)[output][-1]
        return np.tanh(membrane / np.float32(steps))

    return policy
