"""The typed training configuration.

``TrainConfig`` is frozen and static: whatever changes array shapes or the program (number
of envs, hidden size, T, batch size, updates per iteration) lives here. The scalar
hyperparameters that a scan may ``vmap`` over (learning rates, tau, noises, discount,
threshold, surrogate beta, leak) are the fields listed in ``HYPERPARAMETERS``; the trainer
passes them as traced arrays (``HyperParams``).

TD3 defaults follow Fujimoto et al. (2018) and the spiking TD3 of Akl et al. (2023) that the
paper follows (Adam at 1e-3 for both networks, policy noise 0.2 clipped at 0.5, policy delay
2, tau 0.005, discount 0.99, exploration noise 0.1). Changes for many parallel envs: a
larger batch (1024 instead of 256), since each iteration brings ``num_envs`` new
transitions, and 8 gradient updates per iteration of 256 envs (each transition is then
sampled about 32 times), so that the learner keeps up with 256 envs' worth of data. These two
were chosen, not tuned: benchmarks/RESULTS.md section 4 has the runs made with them and what
else was tried.

Options from the recipe of massively parallel TD3, FastTD3 (Seo, Sferrazza, Geng, Nauman,
Yin, Abbeel, arXiv 2505.22642, 2025; values from fast_td3/hyperparams.py and fast_td3.py of
github.com/younggyoseo/FastTD3): many parallel envs (1,024 on MuJoCo Playground, 4,096 on
IsaacLab), large batches (32,768), few gradient updates per iteration (2), n-step returns
(3 on several tasks, 1 by default), per-env exploration noise stds drawn uniformly from
[0.001, 0.4] and redrawn for an env whose episode ended, a wider critic (1024 -> 512 -> 256 units), observation normalisation,
and a distributional critic (101 atoms). The options below switch on each piece; their
defaults keep this project's earlier behaviour bit for bit. The distributional critic's
support, [-300, 400] by default, spans this task's returns at gamma 0.99: 4.0 per step (the
most the reward gives) forever is 400, and -3 per step (30 cm away, no bonus) forever is -300.
Layer norm in the critic (``critic_layer_norm``) is not in FastTD3's defaults; its code
notes that it sometimes helped on DeepMind Control tasks.

Compile-time options (``delay_loop``, ``time_loop``, ``share_env_step``) change how the
program is traced, not what it computes: ``"scan"`` traces one copy of the loop body instead
of one per iteration, and a shared env step is traced once per process instead of once per
program (tests/test_compile_options.py checks that the variants give the same numbers).
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import jax.numpy as jnp
from flax import struct

HYPERPARAMETERS = (
    "actor_lr",
    "critic_lr",
    "tau",
    "gamma",
    "exploration_noise",
    "policy_noise",
    "noise_clip",
    "threshold",
    "surrogate_beta",
    "leak",
)
LOOP_MODES = ("unroll", "scan")
TARGET_MOTIONS = ("fixed", "jumps", "glides")  # envs.reacher3d.TARGET_MOTIONS
TARGET_ELEVATIONS = ("volume", "angle")  # envs.task.TARGET_ELEVATIONS
START_POSES = ("task", "wide", "elbow_up")  # envs.task.START_POSES


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Everything a training run needs; one docstring line per field."""

    num_envs: int = 256
    """Parallel MJX environments."""
    total_steps: int = 20_000_000
    """Env steps (summed over envs) after which training stops, rounded up to whole chunks."""
    seed: int = 0
    """Seed of the run (parameters, envs, exploration, replay sampling)."""
    actor: str = "snn"
    """Actor network: 'snn' (spiking actor network) or 'mlp' (non-spiking baseline)."""
    timesteps: int = 5
    """SNN timesteps T per action."""
    hidden: int = 256
    """Neurons per hidden layer (actor and critics)."""
    reset: str = "zero"
    """IF reset after a spike: 'zero' or 'subtract' (the threshold)."""
    actor_lr: float = 1e-3
    """Adam learning rate of the actor."""
    critic_lr: float = 1e-3
    """Adam learning rate of the critics."""
    tau: float = 0.005
    """Polyak factor of the target networks."""
    gamma: float = 0.99
    """Discount factor."""
    exploration_noise: float = 0.1
    """Std of the Gaussian exploration noise on actions."""
    policy_noise: float = 0.2
    """Std of the target-policy smoothing noise."""
    noise_clip: float = 0.5
    """Clip of the target-policy smoothing noise."""
    threshold: float = 1.0
    """Firing threshold of the IF neurons."""
    surrogate_beta: float = 100.0
    """Steepness beta of the fast-sigmoid surrogate gradient."""
    leak: float = 1.0
    """Membrane decay per timestep (1.0: IF, no leak; < 1: leaky IF)."""
    policy_delay: int = 2
    """Critic updates per actor and target update."""
    updates_per_iter: int = 8
    """Critic gradient updates K per iteration (one env step in every env)."""
    batch_size: int = 1024
    """Transitions per gradient update."""
    buffer_size: int = 1_000_000
    """Replay buffer capacity (rounded up to a multiple of num_envs), on the device."""
    warmup_steps: int = 25_600
    """Env steps of uniformly random actions before learning starts."""
    iters_per_chunk: int = 250
    """Iterations per jitted chunk between host-side logging."""
    eval_every: int = 4
    """Chunks between deterministic evaluations (0: only at the end)."""
    eval_episodes: int = 1000
    """Fresh random targets per evaluation."""
    stop_success: float = 0.0
    """Stop once an evaluation reaches this reached and held rate (0: never)."""
    stop_confirm: bool = False
    """Before stopping (and before counting a first success), evaluate again on as many fresh targets;
    both evaluations must reach the rate, so that one lucky draw does not end a run."""
    checkpoint_every: int = 0
    """Chunks between checkpoints (0: by time alone, see checkpoint_every_s; the last one is always written)."""
    checkpoint_every_s: float = 60.0
    """Seconds of wall clock after which the next chunk is checkpointed (0: by chunks alone). A
    checkpoint holds the replay buffer (170 MB at 1,024 envs) and takes about 0.5 s to write."""
    time_budget_s: float = 0.0
    """Stop after this many seconds of training, compile and evaluation excluded (0: no limit)."""
    success_radius: float = 0.005
    """Success radius in metres (the paper's 5 mm)."""
    episode_length: int = 500
    """Steps per episode before truncation."""
    target_motion: str = "fixed"
    """Training targets: 'fixed' per episode, or moving within one ('jumps', 'glides'); evaluation keeps them fixed."""
    target_elevation: str = "volume"
    """Training targets' elevation: 'volume' (uniform in the shell's volume, the task's) or 'angle'
    (uniform in angle: about twice the share near the top); evaluation keeps 'volume'."""
    start_poses: str = "task"
    """Training start poses: 'task' (the task's), 'wide' (bent postures over most of the joint
    ranges, collision-free) or 'elbow_up' (half the episodes near the elbow-up pose nearest their
    target, the other half the task's); evaluation keeps 'task'."""
    matmul_precision: str = "highest"
    """jax_default_matmul_precision: 'highest' keeps float32 matmuls (no TF32) on the GPU."""
    network_precision: str = "highest"
    """Precision of the actor's and critics' matmuls alone (the physics keeps matmul_precision):
    'highest' float32; 'high' or 'default' let a GPU use TF32 tensor cores."""

    triton_gemm: bool = True
    """XLA's Triton GEMM kernels on a GPU (its default). False leaves the matmuls to cuBLAS, which
    XLA does not autotune per fusion: a cold compile takes a fraction of the time. A process-wide
    XLA flag, so it must be set before JAX starts its backend: train.py does that
    (``runtime.configure``)."""

    delay_loop: str = "unroll"
    """The policy_delay critic updates of one actor-update block: 'unroll' (a traced copy each) or 'scan'."""
    time_loop: str = "unroll"
    """The SNN's T-timestep loop: 'unroll' (a traced copy per timestep) or 'scan' (one body)."""
    share_env_step: bool = False
    """Trace the env's step and reset once, as jitted calls shared by init, chunk and evaluation."""
    n_step: int = 1
    """Steps of the n-step return (1: one-step TD3); the sum stops at an episode's end."""
    exploration_noise_min: float = 0.0
    """Lower end of the per-env exploration stds (used when exploration_noise_max > 0)."""
    exploration_noise_max: float = 0.0
    """> 0: each env draws its noise std from [min, max], redrawn when its episode ends (0: one std)."""
    critic_widths: str = ""
    """Hidden widths of each critic, e.g. '1024,512,256' ('': two layers of `hidden`)."""
    critic_layer_norm: bool = False
    """Layer norm after each hidden layer of the critics, before the ReLU."""
    obs_normalization: bool = False
    """Normalise observations by a running mean and variance of those collected (actor and critics)."""
    critic_atoms: int = 0
    """0: scalar critics; >= 2: distributional (C51) critics over this many atoms (FastTD3: 101)."""
    critic_v_min: float = -300.0
    """Lowest return value of the distributional critics' atoms."""
    critic_v_max: float = 400.0
    """Highest return value of the distributional critics' atoms."""

    def __post_init__(self):
        errors = []
        positive = ("num_envs", "total_steps", "timesteps", "hidden", "policy_delay", "updates_per_iter",
                    "batch_size", "buffer_size", "iters_per_chunk", "eval_episodes", "episode_length")
        for name in positive:
            if getattr(self, name) < 1:
                errors.append(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.actor not in ("snn", "mlp"):
            errors.append(f"actor must be 'snn' or 'mlp', got {self.actor!r}")
        if self.target_motion not in TARGET_MOTIONS:
            errors.append(f"target_motion must be 'fixed', 'jumps' or 'glides', got {self.target_motion!r}")
        if self.target_elevation not in TARGET_ELEVATIONS:
            errors.append(f"target_elevation must be 'volume' or 'angle', got {self.target_elevation!r}")
        if self.start_poses not in START_POSES:
            errors.append(f"start_poses must be one of {', '.join(START_POSES)}, got {self.start_poses!r}")
        if self.reset not in ("zero", "subtract"):
            errors.append(f"reset must be 'zero' or 'subtract', got {self.reset!r}")
        if self.updates_per_iter % self.policy_delay:
            errors.append(f"updates_per_iter ({self.updates_per_iter}) must be a multiple of policy_delay ({self.policy_delay})")
        for name in ("actor_lr", "critic_lr", "tau", "threshold", "surrogate_beta", "success_radius"):
            if not getattr(self, name) > 0:
                errors.append(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0 < self.gamma < 1:
            errors.append(f"gamma must be in (0, 1), got {self.gamma}")
        if not 0 < self.leak <= 1:
            errors.append(f"leak must be in (0, 1], got {self.leak}")
        if min(self.warmup_steps, self.eval_every, self.checkpoint_every, self.checkpoint_every_s, self.time_budget_s) < 0:
            errors.append("warmup_steps, eval_every, checkpoint_every, checkpoint_every_s and time_budget_s must be >= 0")
        if self.matmul_precision not in ("highest", "high", "default", "float32", "tensorfloat32", "bfloat16"):
            errors.append(f"matmul_precision {self.matmul_precision!r} is not a JAX precision")
        if self.network_precision not in ("highest", "high", "default"):
            errors.append(f"network_precision must be 'highest', 'high' or 'default', got {self.network_precision!r}")
        for name in ("delay_loop", "time_loop"):
            if getattr(self, name) not in LOOP_MODES:
                errors.append(f"{name} must be 'unroll' or 'scan', got {getattr(self, name)!r}")
        if self.n_step < 1:
            errors.append(f"n_step must be >= 1, got {self.n_step}")
        elif self.n_step > 1 and self.num_envs >= 1 and self.n_step * self.num_envs > self.buffer_capacity:
            errors.append(f"n_step ({self.n_step}) iterations of {self.num_envs} envs do not fit the buffer")
        if self.exploration_noise_max < 0 or self.exploration_noise_min < 0:
            errors.append("exploration_noise_min and exploration_noise_max must be >= 0")
        elif self.exploration_noise_max > 0 and self.exploration_noise_min > self.exploration_noise_max:
            errors.append(f"exploration_noise_min ({self.exploration_noise_min}) exceeds exploration_noise_max ({self.exploration_noise_max})")
        try:
            widths = self.critic_hidden_sizes
        except ValueError:
            errors.append(f"critic_widths must be a comma list of positive integers, got {self.critic_widths!r}")
        else:
            if not widths or min(widths) < 1:
                errors.append(f"critic_widths must be a comma list of positive integers, got {self.critic_widths!r}")
        if self.critic_atoms == 1 or self.critic_atoms < 0:
            errors.append(f"critic_atoms must be 0 (scalar critics) or >= 2, got {self.critic_atoms}")
        if not self.critic_v_min < self.critic_v_max:
            errors.append(f"critic_v_min ({self.critic_v_min}) must be below critic_v_max ({self.critic_v_max})")
        for name in ("critic_layer_norm", "obs_normalization", "share_env_step"):
            if not isinstance(getattr(self, name), bool):
                errors.append(f"{name} must be true or false, got {getattr(self, name)!r}")
        if errors:
            raise ValueError("; ".join(errors))

    # -- derived values ----------------------------------------------------------------
    @property
    def buffer_capacity(self) -> int:
        """Replay capacity rounded up to whole iterations."""
        return -(-self.buffer_size // self.num_envs) * self.num_envs

    @property
    def critic_hidden_sizes(self) -> tuple[int, ...]:
        """Hidden widths of each critic (``critic_widths``, or two layers of ``hidden``)."""
        if not self.critic_widths.strip():
            return (self.hidden, self.hidden)
        return tuple(int(w) for w in self.critic_widths.split(","))

    @property
    def exploration_range(self) -> bool:
        """Per-env exploration stds drawn from [exploration_noise_min, exploration_noise_max]."""
        return self.exploration_noise_max > 0

    @property
    def warmup_iters(self) -> int:
        return -(-self.warmup_steps // self.num_envs)

    @property
    def total_iters(self) -> int:
        """Iterations (one env step in every env each), warm-up included."""
        return -(-self.total_steps // self.num_envs)

    @property
    def total_chunks(self) -> int:
        return -(-self.total_iters // self.iters_per_chunk)

    def hyperparams(self) -> "HyperParams":
        return HyperParams(**{name: jnp.float32(getattr(self, name)) for name in HYPERPARAMETERS})

    # -- JSON (never pickle) -----------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "TrainConfig":
        known = {f.name: f.type for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise ValueError(f"unknown config fields: {', '.join(unknown)}")
        return cls(**values)

    @classmethod
    def field_docs(cls) -> dict[str, str]:
        """One line per field, from the attribute docstrings above (for --help)."""
        import ast
        import inspect
        import textwrap

        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
        docs, body = {}, tree.body[0].body
        for node, nxt in zip(body, body[1:]):
            if isinstance(node, ast.AnnAssign) and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant):
                docs[node.target.id] = nxt.value.value
        return docs


@struct.dataclass
class HyperParams:
    """The traced scalar hyperparameters (each a float32 array, batched under a scan)."""

    actor_lr: Any
    critic_lr: Any
    tau: Any
    gamma: Any
    exploration_noise: Any
    policy_noise: Any
    noise_clip: Any
    threshold: Any
    surrogate_beta: Any
    leak: Any
