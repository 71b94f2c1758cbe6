"""NIR export: the file read back and run by our simulator and by norse/snntorch reproduces the SAN."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

nir = pytest.importorskip("nir")

from snntd3_jax.config import TrainConfig  # noqa: E402
from snntd3_jax.policy.nir import ExportError, export_nir, main, san_to_nir  # noqa: E402
from snntd3_jax.learner.encoding import two_neuron_encode  # noqa: E402
from snntd3_jax.policy.nir_runner import NIRRunnerError, nir_policy, simulate  # noqa: E402
from snntd3_jax.policy.loader import Policy  # noqa: E402

HIDDEN, T = 64, 5


def make_policy(leak=1.0, reset="zero", actor="snn", seed=0, scale=3.0):
    """A SAN policy with random weights (std ``scale / sqrt(fan_in)``) and biases, so that both layers spike."""
    config = TrainConfig.of(actor=actor, hidden=HIDDEN, timesteps=T, leak=leak, reset=reset)
    rng = np.random.default_rng(seed)
    sizes = {"fc1": (36, HIDDEN), "fc2": (HIDDEN, HIDDEN), "fc3": (HIDDEN, 3)}
    params = {"params": {
        name: {"kernel": jnp.asarray(rng.normal(0, scale / np.sqrt(n_in), (n_in, n_out)), jnp.float32),
               "bias": jnp.asarray(rng.normal(0, 0.1, n_out), jnp.float32)}
        for name, (n_in, n_out) in sizes.items()
    }}
    return Policy(config=config, params=params, source="test", info={})


def observations(n=1000, seed=1):
    return np.asarray(jax.random.normal(jax.random.PRNGKey(seed), (n, 18)), np.float32)


def san_spikes(policy, obs):
    """The SAN's (action, spikes1, spikes2) from its JAX implementation."""
    apply = jax.jit(lambda params, obs: policy.module.apply(params, obs, policy.neuron, return_spikes=True))
    action, aux = apply(policy.params, obs)
    return np.asarray(action), np.asarray(aux["spikes1"]), np.asarray(aux["spikes2"])


def hand_policy():
    """1 observation -> 2 encoded inputs -> IF(3) -> IF(3) -> 3, T=3, with membranes hitting 1.0 exactly."""
    config = TrainConfig.of(actor="snn", hidden=3, timesteps=3)
    params = {"params": {
        "fc1": {"kernel": jnp.array([[2.0, 1.0, 0.5], [0.0, 0.0, 0.0]]), "bias": jnp.zeros(3)},
        "fc2": {"kernel": jnp.array([[0.5, 0.5, 0.0], [0.5, 0.0, 0.0], [9.0, 9.0, 9.0]]), "bias": jnp.zeros(3)},
        "fc3": {"kernel": jnp.array([[0.3, -0.2, 0.1], [0.1, 0.4, -0.3], [1.0, 1.0, 1.0]]), "bias": jnp.full(3, 0.05)},
    }}
    return Policy(config=config, params=params, source="hand", info={})


@dataclasses.dataclass
class Exported:
    policy: Policy
    graph: object  # the nir.NIRGraph read back from the file
    obs: np.ndarray  # (1000, 18)
    action: np.ndarray  # (1000, 3) the SAN's, from JAX
    spikes1: np.ndarray  # (T, 1000, H)
    spikes2: np.ndarray


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    policy = make_policy()
    path = tmp_path_factory.mktemp("nir") / "san.nir"
    export_nir(policy, path)
    obs = observations()
    return Exported(policy, nir.read(path), obs, *san_spikes(policy, obs))


def test_graph_structure_and_metadata(exported):
    policy, graph = exported.policy, exported.graph
    kinds = {name: type(node).__name__ for name, node in graph.nodes.items()}
    assert kinds == {"input": "Input", "fc1": "Affine", "if1": "IF", "fc2": "Affine", "if2": "IF",
                     "fc3": "Affine", "integrator": "I", "output": "Output"}
    assert graph.edges == [("input", "fc1"), ("fc1", "if1"), ("if1", "fc2"), ("fc2", "if2"),
                           ("if2", "fc3"), ("fc3", "integrator"), ("integrator", "output")]
    kernel = np.asarray(policy.params["params"]["fc2"]["kernel"])
    np.testing.assert_array_equal(graph.nodes["fc2"].weight, kernel.T)  # NIR: (out, in)
    assert graph.nodes["fc1"].weight.shape == (HIDDEN, 36)
    np.testing.assert_array_equal(graph.nodes["if1"].r, 1.0)
    np.testing.assert_array_equal(graph.nodes["if1"].v_reset, 0.0)
    # strict NIR threshold just below ours: v > 0.99999994 <=> v >= 1 in float32
    assert graph.nodes["if1"].v_threshold.dtype == np.float32
    assert np.all(graph.nodes["if1"].v_threshold < 1.0) and np.all(np.float32(1.0) > graph.nodes["if1"].v_threshold)
    meta = graph.metadata
    assert int(meta["timesteps"]) == T and float(meta["dt"]) == 1.0 and meta["reset"] == "zero"
    assert float(meta["leak"]) == 1.0 and "tanh" in meta["readout"] and "two_neuron" in meta["encoding"]


def test_runner_reproduces_san_on_1000_observations(exported):
    policy, graph, obs = exported.policy, exported.graph, exported.obs
    action, spikes1, spikes2 = exported.action, exported.spikes1, exported.spikes2
    run = simulate(graph, two_neuron_encode(obs), T, record=("if1", "if2"))
    assert 0.05 < spikes1.mean() < 0.95 and 0.05 < spikes2.mean() < 0.95  # both layers active
    np.testing.assert_array_equal(run["if1"], spikes1)  # every spike, bit for bit
    np.testing.assert_array_equal(run["if2"], spikes2)
    nir_action = nir_policy(graph)(obs)
    # only the order of float32 sums differs (integrator in time order vs XLA's reductions)
    np.testing.assert_allclose(nir_action, action, rtol=0, atol=2e-6)
    np.testing.assert_allclose(nir_action, np.asarray(policy.apply(obs)), rtol=0, atol=2e-6)


def test_threshold_ties_fire_as_in_the_san():
    policy = hand_policy()
    graph = san_to_nir(policy.config, policy.params)
    obs = np.array([[0.5]], np.float32)
    action, spikes1, spikes2 = san_spikes(policy, obs)
    # layer-1 neuron b: 0.5 + 0.5 = 1.0; layer-2 neuron b: 0.5 + 0.5 = 1.0 (exact in float32)
    np.testing.assert_array_equal(spikes1[:, 0], [[1, 0, 0], [1, 1, 0], [1, 0, 0]])
    np.testing.assert_array_equal(spikes2[:, 0], [[0, 0, 0], [1, 1, 0], [0, 0, 0]])
    run = simulate(graph, two_neuron_encode(obs), 3, record=("if1", "if2"))
    np.testing.assert_array_equal(run["if1"], spikes1)
    np.testing.assert_array_equal(run["if2"], spikes2)
    np.testing.assert_allclose(nir_policy(graph)(obs), action, atol=1e-7)
    # our threshold itself under NIR's strict v > v_threshold loses the ties: neuron a at t0
    # and t2 (v = 1.0), neuron b at t1, which then fires at t2 (v = 1.5)
    graph.nodes["if1"].v_threshold = np.ones(3, np.float32)
    strict = simulate(graph, two_neuron_encode(obs), 3, record=("if1",))["if1"]
    np.testing.assert_array_equal(strict[:, 0], [[0, 0, 0], [1, 0, 0], [0, 1, 0]])


def test_leaky_san_exports_as_lif_and_matches(tmp_path):
    policy = make_policy(leak=0.8)
    export_nir(policy, tmp_path / "leaky.nir")
    graph = nir.read(tmp_path / "leaky.nir")
    assert isinstance(graph.nodes["if1"], nir.LIF)
    np.testing.assert_allclose(graph.nodes["if1"].tau, 5.0, rtol=1e-6)  # 1 / (1 - 0.8)
    obs = observations(300)
    action, spikes1, spikes2 = san_spikes(policy, obs)
    run = simulate(graph, two_neuron_encode(obs), T, record=("if1", "if2"))
    np.testing.assert_array_equal(run["if1"], spikes1)
    np.testing.assert_array_equal(run["if2"], spikes2)
    np.testing.assert_allclose(nir_policy(graph)(obs), action, rtol=0, atol=2e-6)


def test_refuses_what_nir_cannot_express():
    policy = make_policy()
    with pytest.raises(ExportError, match="subtract") as err:
        san_to_nir(policy.config.replace(reset="subtract"), policy.params)
    assert "\n" not in str(err.value)
    with pytest.raises(ExportError, match="spiking actor"):
        san_to_nir(policy.config.replace(actor="mlp"), policy.params)
    graph = san_to_nir(policy.config, policy.params)
    graph.edges.append(("if2", "fc2"))
    with pytest.raises(NIRRunnerError, match="cycle"):
        simulate(graph, np.zeros((1, 36), np.float32), 2)


def test_cli_writes_a_readable_file(tmp_path, capsys):
    from snntd3_jax.policy.files import export_policy

    policy = make_policy()
    export_policy(tmp_path / "policy", policy.config, policy.params)
    assert main(["--checkpoint", str(tmp_path / "policy"), "--nir", str(tmp_path / "out.nir")]) == 0
    assert "IF(64)" in capsys.readouterr().out
    obs = observations(50)
    np.testing.assert_allclose(nir_policy(nir.read(tmp_path / "out.nir"))(obs), np.asarray(policy.apply(obs)), atol=2e-6)
    assert main(["--checkpoint", str(tmp_path / "missing"), "--nir", str(tmp_path / "x.nir")]) == 2
    assert "error" in capsys.readouterr().err


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # norse 1.1.0 loads through nirtorch.load
def test_norse_reproduces_the_spikes_and_actions(exported):
    """norse 1.1.0: IF -> IAFCell (v += I, z = v > v_th, v -> 0), the same dynamics; but it has no
    mapping for NIR's integrator ``I`` and drops that node, so its output at step t is the current
    W3 s2_t + b3 into the integrators. Summing those T outputs gives back the integrator."""
    torch = pytest.importorskip("torch")
    norse = pytest.importorskip("norse.torch")
    graph, obs, action = exported.graph, exported.obs, exported.action
    module = norse.from_nir(graph, dt=1.0)
    x, state, outputs, s1, s2 = torch.from_numpy(two_neuron_encode(obs)), None, [], [], []
    with torch.no_grad():
        for _ in range(T):
            y, state = module(x, state)
            outputs.append(y.numpy())
            s1.append(state.cache["if1"].numpy())
            s2.append(state.cache["if2"].numpy())
    np.testing.assert_array_equal(np.stack(s1), exported.spikes1)
    np.testing.assert_array_equal(np.stack(s2), exported.spikes2)
    outputs = np.stack(outputs)
    membrane = simulate(graph, two_neuron_encode(obs), T)["output"]
    assert np.abs(outputs[-1] - membrane[-1]).max() > 1.0  # the raw output is not the integrator
    np.testing.assert_allclose(np.tanh(outputs.sum(axis=0) / T), action, rtol=0, atol=1e-5)


def test_snntorch_if_semantics_differ_from_nir(exported):
    """snntorch 1.0.0 maps NIR's IF to ``Leaky(beta=0.9)`` with reset by subtraction (and has no
    mapping for ``I``). With those dynamics the actions are far off; with beta=1 and reset to zero
    (NIR's IF) snntorch reproduces the SAN."""
    torch = pytest.importorskip("torch")
    snn = pytest.importorskip("snntorch")
    nirtorch = pytest.importorskip("nirtorch")
    from snntorch.import_nir import _nir_to_snntorch_module

    graph, obs, action = exported.graph, exported.obs, exported.action
    stock = _nir_to_snntorch_module(graph.nodes["if1"])
    assert float(stock.beta) == pytest.approx(0.9) and stock.reset_mechanism == "subtract"

    class Integrator(torch.nn.Module):
        """NIR's I with r = 1: v += I (nirtorch passes and keeps the state)."""

        def forward(self, x, state=None):
            v = x if state is None else state + x
            return v, v

    def run(beta, reset, obs):
        def leaky(node):
            threshold = float(np.unique(node.v_threshold)[0])
            return snn.Leaky(beta=beta, threshold=threshold, reset_mechanism=reset, init_hidden=True, reset_delay=False)

        node_map = {nir.Affine: lambda n: _nir_to_snntorch_module(n), nir.IF: leaky, nir.I: lambda n: Integrator()}
        module, state = nirtorch.nir_to_torch(graph, node_map), None
        with torch.no_grad():
            for _ in range(T):
                y, state = module(torch.from_numpy(two_neuron_encode(obs)), state)
        return np.tanh(y.numpy() / T)

    np.testing.assert_allclose(run(1.0, "zero", obs), action, rtol=0, atol=1e-5)
    gap = np.abs(run(float(stock.beta), stock.reset_mechanism, obs) - action)
    assert gap.mean() > 0.05
