"""The typed training configuration, by layer.

``TrainConfig`` is frozen and made of sections, each owned by one layer, and each section has
one role, which says how the programs and the host treat every field in it:

=========  ===========  =====================================================================
section    role         what it holds
=========  ===========  =====================================================================
env        static       the MJX environment: envs, episode length, targets, start poses
network    static       the actor and the critics: sizes, T, reset, critic options
td3        static       the learner's fixed settings: batch, updates, buffer, warm-up, n-step
hyper      traced       the scalar hyperparameters (learning rates, tau, noises, discount,
                        threshold, surrogate beta, leak), passed to the programs as arrays
program    static       how the programs are built: chunk and evaluation sizes, matmul
                        precision, Triton GEMMs, loop forms
run        host         what the host loop does: seed, length, stopping, cadence
=========  ===========  =====================================================================

Static fields change array shapes or the compiled program, so a sweep compiles one program
per value; traced fields are arguments of the programs, so a sweep ``vmap``s over them; host
fields are never read by a program, so the executable cache ignores them (the seed enters the
programs only as the key they are given, which a sweep stacks). The CLI, the sweep and the
executable cache read these roles from the sections; nothing lists fields by role.

Field names are unique across sections, so a flat name (the CLI's ``--num-envs``, a sweep key,
a ``config.json`` of the earlier flat format) names one field: ``TrainConfig.from_flat`` and
``config.replace`` take such names.

TD3 defaults follow Fujimoto et al. (2018) and the spiking TD3 of Akl et al. (2023) that the
paper follows (Adam at 1e-3 for both networks, policy noise 0.2 clipped at 0.5, policy delay
2, tau 0.005, discount 0.99). The rest is the recipe of massively parallel TD3, FastTD3 (Seo
et al., arXiv 2505.22642, 2025), measured on this task: 1,024 envs, batches of 4,096, 2 updates
per iteration (each transition sampled about 8 times; 16 until 2026-12-25, which three fresh
seeds of one call trained more slowly), 3-step returns, per-env exploration
stds from [0.001, 0.4], TF32 networks and cuBLAS GEMMs, stopping at a confirmed 0.96 of TD3's
target actor (the Polyak average that the critics' targets already keep). Its other
options (a wider critic, observation normalisation, a distributional critic) are off by
default, so that they keep the earlier behaviour bit for bit; the defaults before 2026-12 are
the preset ``design``
(docs/learner.md says what each does). ``PRESETS`` holds the recipes a user can name.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import json
import math
import textwrap
from typing import Any, ClassVar

import jax.numpy as jnp
from flax import struct

LOOP_MODES = ("unroll", "scan")
CHUNK_LOOPS = ("auto", "scan", "host")  # ProgramConfig.chunk_loop
ACTORS = ("snn", "mlp")
EVAL_ACTORS = ("online", "target")  # which of TD3's actors a run scores and writes
RESETS = ("zero", "subtract")
TARGET_MOTIONS = ("fixed", "jumps", "glides")  # envs.reacher3d.TARGET_MOTIONS
TARGET_ELEVATIONS = ("volume", "angle", "top")  # envs.task.TARGET_ELEVATIONS
START_POSES = ("task", "wide", "elbow_up", "trap")  # envs.task.START_POSES
NETWORK_PRECISIONS = ("highest", "high", "default", "bfloat16")  # learner.networks.dense_layer
MATMUL_PRECISIONS = ("highest", "high", "default", "float32", "tensorfloat32", "bfloat16")
CONFIG_FORMAT = "snntd3_jax-config"
CONFIG_VERSION = 2  # 1: the flat format of the first releases, still read

STATIC, TRACED, HOST = "static", "traced", "host"
INT32_MAX = 2**31 - 1  # counters, positions and seeds are int32 on the device
FLOAT32_MAX = 3.4028234663852886e38  # traced values are float32 on the device
ARM_REACH_M = 0.21  # envs.task.REACH: an IMU target farther from the shoulder cannot be reached
MAX_UNROLLED = 1000  # loops traced once per step (SNN timesteps, n-step sums, critic updates of a block)


class Section:
    """A frozen group of fields with one role (``STATIC``, ``TRACED`` or ``HOST``)."""

    ROLE: ClassVar[str] = STATIC
    CHOICES: ClassVar[dict[str, tuple]] = {}  # fields with a fixed set of values
    POSITIVE: ClassVar[tuple[str, ...]] = ()  # ints that must be >= 1
    ABOVE_ZERO: ClassVar[tuple[str, ...]] = ()  # numbers that must be > 0
    NON_NEGATIVE: ClassVar[tuple[str, ...]] = ()  # numbers that must be >= 0
    AT_MOST: ClassVar[dict[str, float]] = {}  # upper bounds beyond the int32 and float32 ranges every field keeps

    def problems(self) -> list[str]:
        """What is wrong with the section's values, one line each (empty: nothing)."""
        errors = []
        for field in dataclasses.fields(self):
            value, kind = getattr(self, field.name), _type_name(field)
            if kind == "bool" and not isinstance(value, bool):
                errors.append(f"{field.name} must be true or false, got {value!r}")
            elif kind in ("int", "float") and (isinstance(value, bool) or not isinstance(value, (int, float))):
                errors.append(f"{field.name} must be a number, got {value!r}")
            elif kind == "float" and not math.isfinite(value):
                errors.append(f"{field.name} must be finite, got {value!r}")
            elif kind == "float" and abs(value) > FLOAT32_MAX:
                errors.append(f"{field.name} must fit a float32 (magnitude at most 3.4e38), got {value!r}")
            elif kind == "int" and not isinstance(value, int):
                errors.append(f"{field.name} must be a whole number, got {value!r}")
            elif kind == "int" and abs(value) > INT32_MAX:
                errors.append(f"{field.name} must fit an int32 (magnitude at most {INT32_MAX}), got {value!r}")
            elif kind == "str" and not isinstance(value, str):
                errors.append(f"{field.name} must be text, got {value!r}")
        if errors:  # the range checks below need the right types
            return errors
        for name, choices in self.CHOICES.items():
            if getattr(self, name) not in choices:
                errors.append(f"{name} must be one of {', '.join(choices)}, got {getattr(self, name)!r}")
        errors += [f"{n} must be >= 1, got {getattr(self, n)}" for n in self.POSITIVE if getattr(self, n) < 1]
        errors += [f"{n} must be > 0, got {getattr(self, n)}" for n in self.ABOVE_ZERO if not getattr(self, n) > 0]
        errors += [f"{n} must be >= 0, got {getattr(self, n)}" for n in self.NON_NEGATIVE if getattr(self, n) < 0]
        errors += [f"{n} must be at most {m:g}, got {getattr(self, n)}" for n, m in self.AT_MOST.items() if getattr(self, n) > m]
        return errors or self.more_problems()  # the checks across fields assume each field is in range

    def more_problems(self) -> list[str]:
        """Checks across the section's fields (after the per-field ones passed)."""
        return []

    @classmethod
    def field_docs(cls) -> dict[str, str]:
        """One line per field, from the attribute docstrings (for --help)."""
        return dict(_field_docs(cls))


@functools.cache
def _field_docs(cls: type) -> dict[str, str]:
    """``Section.field_docs``, read from the source once per class (parsing it takes tens of ms)."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    docs, body = {}, tree.body[0].body
    for node, nxt in zip(body, body[1:]):
        if isinstance(node, ast.AnnAssign) and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def _type_name(field: dataclasses.Field) -> str:
    return field.type if isinstance(field.type, str) else field.type.__name__


@dataclasses.dataclass(frozen=True)
class EnvConfig(Section):
    """The MJX environment the learner trains in (evaluation keeps the task's targets and starts)."""

    CHOICES = {"target_motion": TARGET_MOTIONS, "target_elevation": TARGET_ELEVATIONS, "start_poses": START_POSES}
    POSITIVE = ("num_envs", "episode_length")
    ABOVE_ZERO = ("success_radius",)

    num_envs: int = 1024
    """Parallel MJX environments (``train.py --num-envs N`` alone scales the updates per iteration,
    the batch and the chunk with it: ``scaled_to_envs``)."""
    episode_length: int = 500
    """Steps per episode before truncation."""
    success_radius: float = 0.005
    """Success radius in metres (the paper's 5 mm)."""
    target_motion: str = "fixed"
    """Training targets: 'fixed' per episode, or moving within one ('jumps', 'glides')."""
    target_elevation: str = "volume"
    """Training targets' elevation: 'volume' (uniform in the shell's volume, the task's), 'angle'
    (uniform in angle: about twice the share near the top) or 'top' (half as 'angle', half in the
    band from 50 degrees to the top: about twice again the targets the elbow-up pose cannot reach)."""
    start_poses: str = "task"
    """Training start poses: 'task', 'wide' (bent postures over most of the joint ranges) or
    'elbow_up' (half the episodes near the elbow-up pose nearest their target) or 'trap' (the
    episodes whose target that pose cannot reach start near it; the others as the task's)."""


@dataclasses.dataclass(frozen=True)
class NetworkConfig(Section):
    """The actor (spiking or MLP) and the twin critics."""

    CHOICES = {"actor": ACTORS, "reset": RESETS}
    POSITIVE = ("timesteps", "hidden")
    AT_MOST = {"timesteps": MAX_UNROLLED}

    actor: str = "snn"
    """Actor network: 'snn' (spiking actor network) or 'mlp' (non-spiking baseline)."""
    timesteps: int = 5
    """SNN timesteps T per action."""
    hidden: int = 256
    """Neurons per hidden layer (actor and critics)."""
    reset: str = "zero"
    """IF reset after a spike: 'zero' or 'subtract' (the threshold)."""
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

    @property
    def critic_hidden_sizes(self) -> tuple[int, ...]:
        """Hidden widths of each critic (``critic_widths``, or two layers of ``hidden``)."""
        if not self.critic_widths.strip():
            return (self.hidden, self.hidden)
        return tuple(int(w) for w in self.critic_widths.split(","))

    def more_problems(self) -> list[str]:
        errors = []
        try:
            widths = self.critic_hidden_sizes
        except ValueError:
            widths = ()
        if not widths or min(widths) < 1:
            errors.append(f"critic_widths must be a comma list of positive integers, got {self.critic_widths!r}")
        if self.critic_atoms == 1 or self.critic_atoms < 0:
            errors.append(f"critic_atoms must be 0 (scalar critics) or >= 2, got {self.critic_atoms}")
        if not self.critic_v_min < self.critic_v_max:
            errors.append(f"critic_v_min ({self.critic_v_min}) must be below critic_v_max ({self.critic_v_max})")
        return errors


@dataclasses.dataclass(frozen=True)
class TD3Config(Section):
    """The learner's fixed settings: what shapes the update and the replay buffer."""

    POSITIVE = ("policy_delay", "updates_per_iter", "batch_size", "buffer_size", "n_step")
    NON_NEGATIVE = ("warmup_steps", "exploration_noise_min", "exploration_noise_max")
    AT_MOST = {"policy_delay": MAX_UNROLLED, "n_step": MAX_UNROLLED}

    policy_delay: int = 2
    """Critic updates per actor and target update."""
    updates_per_iter: int = 2
    """Critic gradient updates K per iteration (one env step in every env)."""
    batch_size: int = 4096
    """Transitions per gradient update."""
    buffer_size: int = 1_000_000
    """Replay buffer capacity (rounded up to a multiple of num_envs), on the device."""
    warmup_steps: int = 25_600
    """Env steps of uniformly random actions before learning starts."""
    n_step: int = 3
    """Steps of the n-step return (1: one-step TD3); the sum stops at an episode's end."""
    exploration_noise_min: float = 0.001
    """Lower end of the per-env exploration stds (used when exploration_noise_max > 0)."""
    exploration_noise_max: float = 0.4
    """> 0: each env draws its noise std from [min, max], redrawn when its episode ends (0: one std)."""

    @property
    def exploration_range(self) -> bool:
        """Per-env exploration stds drawn from [exploration_noise_min, exploration_noise_max]."""
        return self.exploration_noise_max > 0

    def more_problems(self) -> list[str]:
        errors = []
        if self.updates_per_iter % self.policy_delay:
            errors.append(f"updates_per_iter ({self.updates_per_iter}) must be a multiple of policy_delay ({self.policy_delay})")
        if self.exploration_noise_max > 0 and self.exploration_noise_min > self.exploration_noise_max:
            errors.append(f"exploration_noise_min ({self.exploration_noise_min}) exceeds exploration_noise_max "
                          f"({self.exploration_noise_max})")
        return errors


@dataclasses.dataclass(frozen=True)
class HyperConfig(Section):
    """The scalar hyperparameters: traced arrays in the programs, so a sweep can vmap them."""

    ROLE = TRACED
    ABOVE_ZERO = ("actor_lr", "critic_lr", "tau", "threshold", "surrogate_beta")
    NON_NEGATIVE = ("exploration_noise", "policy_noise", "noise_clip")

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

    def more_problems(self) -> list[str]:
        errors = []
        if not 0 < self.gamma < 1:
            errors.append(f"gamma must be in (0, 1), got {self.gamma}")
        if not 0 < self.leak <= 1:
            errors.append(f"leak must be in (0, 1], got {self.leak}")
        if not 0 < self.tau <= 1:
            errors.append(f"tau must be in (0, 1], got {self.tau}")
        return errors

    def traced(self) -> "HyperParams":
        """The fields as float32 arrays, the programs' argument."""
        return HyperParams(**{f.name: jnp.float32(getattr(self, f.name)) for f in dataclasses.fields(self)})


@dataclasses.dataclass(frozen=True)
class ProgramConfig(Section):
    """How the compiled programs are built; none of it changes what a run computes, except the
    matmul precisions (to rounding) and the chunk and evaluation sizes."""

    CHOICES = {"matmul_precision": MATMUL_PRECISIONS, "network_precision": NETWORK_PRECISIONS,
               "delay_loop": LOOP_MODES, "time_loop": LOOP_MODES, "eval_compile": ("auto", "background", "upfront"),
               "chunk_loop": CHUNK_LOOPS}
    POSITIVE = ("iters_per_chunk", "eval_episodes")

    iters_per_chunk: int = 100
    """Iterations per compiled chunk, between host-side logging."""
    eval_episodes: int = 1000
    """Fresh random targets per evaluation."""
    matmul_precision: str = "highest"
    """jax_default_matmul_precision: 'highest' keeps float32 matmuls (no TF32) on the GPU."""
    network_precision: str = "default"
    """Precision of the actor's and critics' matmuls alone (the physics keeps matmul_precision):
    'highest' float32; 'high' or 'default' let a GPU use TF32 tensor cores; 'bfloat16' multiplies
    bfloat16 copies of the operands and sums in float32 (parameters and optimiser stay float32)."""
    triton_gemm: bool = False
    """XLA's Triton GEMM kernels on a GPU (XLA's own default); false (ours) leaves the matmuls to
    cuBLAS, which XLA does not autotune per fusion, so a cold compile takes a fraction of the time. A
    process-wide XLA flag, set before JAX starts its backend (train.py does that)."""
    delay_loop: str = "unroll"
    """The policy_delay critic updates of one actor-update block: 'unroll' (a traced copy each) or 'scan'."""
    time_loop: str = "unroll"
    """The SNN's T-timestep loop: 'unroll' (a traced copy per timestep) or 'scan' (one body)."""
    share_env_step: bool = False
    """Trace the env's step and reset once, as jitted calls shared by init, chunk and evaluation."""
    eval_compile: str = "auto"
    """When the evaluation program compiles (one device): 'background', in a thread while the
    first chunks train (its first call waits for it if it must; compile_s then counts init and
    chunk alone); 'upfront', with the others before the first chunk; 'auto' (the default),
    background on a GPU, where the chunks run on the device beside the host's compile, and
    upfront on a CPU, where both would share the same cores."""
    chunk_loop: str = "auto"
    """How a chunk's iterations run: 'scan', one compiled program (a lax.scan); 'host', two
    programs per iteration (the env step, the updates) that the host calls in turn, which XLA
    compiles at the same time on two threads (one device only; snntd3_jax.training.host_loop);
    'auto' (the default), host on one accelerator, where it compiles about a quarter faster and
    runs as fast, and scan on a CPU, where each call's overhead is not hidden behind the device,
    and for sweeps and meshes."""


@dataclasses.dataclass(frozen=True)
class RunConfig(Section):
    """What the host loop does between chunks; no compiled program reads these."""

    ROLE = HOST
    POSITIVE = ("total_steps",)
    NON_NEGATIVE = ("seed", "eval_every", "stop_success", "eval_gate", "checkpoint_every", "checkpoint_every_s",
                    "time_budget_s")
    AT_MOST = {"stop_success": 1.0, "eval_gate": 1.0}
    CHOICES = {"eval_actor": EVAL_ACTORS}

    seed: int = 0
    """Seed of the run (parameters, envs, exploration, replay sampling)."""
    total_steps: int = 20_000_000
    """Env steps (summed over envs) after which training stops, rounded up to whole chunks."""
    time_budget_s: float = 0.0
    """Stop after this many seconds of training, compile and evaluation excluded (0: no limit)."""
    eval_every: int = 4
    """Chunks between deterministic evaluations (0: only at the end)."""
    stop_success: float = 0.96
    """Stop once an evaluation reaches this reached and held rate (0: never)."""
    stop_confirm: bool = True
    """Before stopping (and before counting a first success), evaluate again on as many fresh
    targets; both evaluations must reach the rate, so that one lucky draw does not end a run."""
    eval_gate: float = 0.9
    """A run that stops at stop_success starts its scheduled evaluations once the training
    episodes of a chunk have held at least this share (0: from the first chunk); the last
    chunk's evaluation always runs. The training episodes' held rate is known every chunk at
    no cost and runs a little below the evaluation's, so this skips the evaluations that
    could not stop the run."""
    eval_actor: str = "target"
    """The actor that the evaluations score and that policy/, policy_best/ and each checkpoint's
    actor hold: 'target' (TD3's target actor, the Polyak average of the trained one, tau per
    actor update, that the critics' targets use; it holds more often at the same point of
    training, docs/learner.md) or 'online' (the actor the updates train, the design's choice).
    The online actor always acts in training. A stored config without this field (written
    before it existed) reads as 'online', the actor such runs scored."""
    checkpoint_every: int = 0
    """Chunks between checkpoints (0: by time alone, see checkpoint_every_s; the last one is always written)."""
    checkpoint_every_s: float = 60.0
    """Seconds of wall clock after which the next chunk is checkpointed (0: by chunks alone)."""



SECTIONS: dict[str, type[Section]] = {
    "env": EnvConfig, "network": NetworkConfig, "td3": TD3Config, "hyper": HyperConfig,
    "program": ProgramConfig, "run": RunConfig,
}


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Everything a training run needs, by section (see the module docstring)."""

    env: EnvConfig = EnvConfig()
    network: NetworkConfig = NetworkConfig()
    td3: TD3Config = TD3Config()
    hyper: HyperConfig = HyperConfig()
    program: ProgramConfig = ProgramConfig()
    run: RunConfig = RunConfig()

    def __post_init__(self):
        errors = []
        for name, cls in SECTIONS.items():
            section = getattr(self, name)
            if not isinstance(section, cls):
                errors.append(f"{name} must be a {cls.__name__}, got {type(section).__name__}")
            else:
                errors += section.problems()
        if not errors:
            errors += self._count_problems()
        if errors:
            raise ValueError("; ".join(errors))

    def _count_problems(self) -> list[str]:
        """Checks across sections: the buffer and the int32 counters of env steps on the device."""
        errors = []
        if self.td3.n_step > 1 and self.td3.n_step * self.env.num_envs > self.buffer_capacity:
            errors.append(f"n_step ({self.td3.n_step}) iterations of {self.env.num_envs} envs do not fit the buffer")
        counts = {"the buffer's rows": self.buffer_capacity,
                  "the env steps of the run": self.total_chunks * self.program.iters_per_chunk * self.env.num_envs,
                  "the warm-up's env steps": self.warmup_iters * self.env.num_envs}
        errors += [f"{what} ({count:,}) must fit an int32 ({INT32_MAX:,}): fewer envs, steps or buffer rows"
                   for what, count in counts.items() if count > INT32_MAX]
        return errors

    # -- flat names (CLI options, sweep keys, the flat config.json format) -------------
    @classmethod
    def section_of(cls, name: str) -> str:
        """The section that holds the field ``name`` (ValueError if none does)."""
        for section, section_cls in SECTIONS.items():
            if name in section_cls.__dataclass_fields__:
                return section
        raise ValueError(f"unknown config field {name!r}")

    @classmethod
    def from_flat(cls, values: dict[str, Any]) -> "TrainConfig":
        """A config from ``{field name: value}``, any section's fields; the rest are defaults."""
        return cls().replace(**values)

    @classmethod
    def of(cls, **values) -> "TrainConfig":
        """``TrainConfig.of(num_envs=1024, n_step=3)``: the defaults with these fields (flat names)."""
        return cls.from_flat(values)

    def replace(self, **values) -> "TrainConfig":
        """This config with the named fields (flat names, any section) changed."""
        unknown = sorted(k for k in values if k not in FIELD_SECTIONS)
        if unknown:
            raise ValueError(f"unknown config fields: {', '.join(unknown)}")
        by_section: dict[str, dict[str, Any]] = {}
        for name, value in values.items():
            by_section.setdefault(FIELD_SECTIONS[name], {})[name] = value
        return dataclasses.replace(self, **{s: dataclasses.replace(getattr(self, s), **v) for s, v in by_section.items()})

    def flat(self) -> dict[str, Any]:
        """``{field name: value}`` over all sections."""
        return {k: v for section in SECTIONS for k, v in dataclasses.asdict(getattr(self, section)).items()}

    def fields_with_role(self, role: str) -> dict[str, Any]:
        """``{field name: value}`` of the sections with ``role``."""
        return {k: v for s, c in SECTIONS.items() if c.ROLE == role for k, v in dataclasses.asdict(getattr(self, s)).items()}

    def program_identity(self) -> "TrainConfig":
        """This config with its traced and host sections at their defaults: two configs equal here
        compile to the same programs (the traced values are arguments, the host ones unread)."""
        defaults = TrainConfig()
        return dataclasses.replace(self, hyper=defaults.hyper, run=defaults.run)

    # -- derived values ----------------------------------------------------------------
    @property
    def buffer_capacity(self) -> int:
        """Replay capacity rounded up to whole iterations."""
        return -(-self.td3.buffer_size // self.env.num_envs) * self.env.num_envs

    @property
    def warmup_iters(self) -> int:
        return -(-self.td3.warmup_steps // self.env.num_envs)

    @property
    def total_iters(self) -> int:
        """Iterations (one env step in every env each), warm-up included."""
        return -(-self.run.total_steps // self.env.num_envs)

    @property
    def total_chunks(self) -> int:
        return -(-self.total_iters // self.program.iters_per_chunk)

    def without_end(self) -> "TrainConfig":
        """This config with no time budget and the longest run its int32 step counters allow, for
        a caller whose own hook ends the run (a timer, a scorer); the programs are unchanged."""
        per_chunk = self.program.iters_per_chunk * self.env.num_envs
        return self.replace(total_steps=INT32_MAX // per_chunk * per_chunk, time_budget_s=0.0)

    def hyperparams(self) -> "HyperParams":
        """The traced hyperparameters, the programs' argument."""
        return self.hyper.traced()

    # -- JSON (never pickle) -----------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {"format": CONFIG_FORMAT, "version": CONFIG_VERSION,
                **{name: dataclasses.asdict(getattr(self, name)) for name in SECTIONS}}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "TrainConfig":
        """A config from ``to_dict``'s output, or from the flat format of version 1 (a field per
        key, as written before the sections); ValueError for anything else."""
        if not isinstance(values, dict):
            raise ValueError(f"a config is a JSON object, got {type(values).__name__}")
        if "format" not in values and "version" not in values:
            return cls.from_flat({**BEFORE_TARGET_ACTOR, **values})  # version 1: flat
        if values.get("format") != CONFIG_FORMAT or values.get("version") != CONFIG_VERSION:
            raise ValueError(f"config format {values.get('format')!r} version {values.get('version')!r}; "
                             f"this code reads {CONFIG_FORMAT!r} versions 1 and {CONFIG_VERSION}")
        unknown = sorted(set(values) - set(SECTIONS) - {"format", "version"})
        if unknown:
            raise ValueError(f"unknown config sections: {', '.join(unknown)}")
        flat = {}
        for name, section in ((n, values.get(n, {})) for n in SECTIONS):
            if not isinstance(section, dict):
                raise ValueError(f"config section {name!r} must be an object, got {type(section).__name__}")
            misplaced = sorted(k for k in section if FIELD_SECTIONS.get(k) != name)
            if misplaced:
                raise ValueError(f"unknown fields in config section {name!r}: {', '.join(misplaced)}")
            flat.update(section)
        return cls.from_flat({**BEFORE_TARGET_ACTOR, **flat})


FIELD_SECTIONS: dict[str, str] = {f.name: s for s, c in SECTIONS.items() for f in dataclasses.fields(c)}

# What a stored config that predates a field's default change meant by leaving it out
BEFORE_TARGET_ACTOR = {"eval_actor": "online"}


# The recipes a user can name (train.py --preset NAME); options given beside one win.
PRESETS: dict[str, dict[str, Any]] = {
    # The defaults: FastTD3's shape (1,024 envs, batches of 4,096, 2 updates per iteration, so 8
    # replays of each transition (16 until 2026-12-25), 3-step returns, per-env exploration stds) with TF32 networks and
    # cuBLAS GEMMs, stopping at a confirmed 0.96 (docs/learner.md; benchmarks/pages/recipe.md has its
    # runs), evaluating once the training episodes hold 0.9 and scoring and writing TD3's target
    # actor (since 2026-12-24); its batch, updates and chunk follow --num-envs (scaled_to_envs)
    "fast": dict(n_step=3, exploration_noise_min=0.001, exploration_noise_max=0.4, network_precision="default",
                 triton_gemm=False, stop_success=0.96, stop_confirm=True, eval_gate=0.9, eval_actor="target"),
    # The design's recipe, the defaults until 2026-12: 256 envs, batches of 1,024, 8 updates per
    # iteration (32 replays of each transition), one-step returns, one exploration std of 0.1,
    # float32 networks, XLA's Triton GEMMs, training to total_steps, scoring the online actor
    "design": dict(num_envs=256, batch_size=1024, updates_per_iter=8, iters_per_chunk=250, n_step=1,
                   exploration_noise_min=0.0, exploration_noise_max=0.0, network_precision="highest",
                   triton_gemm=True, stop_success=0.0, stop_confirm=False, eval_gate=0.0, eval_actor="online"),
    # For a laptop's CPU, where gradient updates cost most: smaller networks (128 neurons, T = 3),
    # 1,024 envs and 2 updates of 512 transitions per env step of all of them, 3-step returns,
    # per-env exploration stds; few, small evaluations of the online actor (the quick start's
    # measured figures; --eval-actor target held more, docs/quickstart.md); stops after 330 s of training, so that
    # the README's quick start ends within 10 minutes on 2 cores (docs/quickstart.md)
    "cpu": dict(num_envs=1024, hidden=128, timesteps=3, batch_size=512, updates_per_iter=2, n_step=3,
                exploration_noise_min=0.001, exploration_noise_max=0.4, iters_per_chunk=50, eval_every=20,
                eval_episodes=200, checkpoint_every_s=120.0, time_budget_s=330.0, total_steps=1_000_000_000,
                network_precision="highest", stop_success=0.0, stop_confirm=False, eval_gate=0.0, eval_actor="online"),
}

# What the defaults keep when ``num_envs`` changes (``scaled_to_envs``)
REPLAYS_PER_TRANSITION = 8  # updates_per_iter * batch_size / num_envs, where the actor's delay allows
ENV_STEPS_PER_CHUNK = 102_400  # iters_per_chunk * num_envs: evaluations as far apart in env steps
MAX_BATCH = 4096


def scaled_to_envs(fields: dict[str, Any]) -> dict[str, Any]:
    """``fields`` (flat names) with the defaults' updates_per_iter, batch_size and iters_per_chunk
    scaled to its ``num_envs``, for those of the three it does not set: each transition is still
    replayed about 8 times and evaluations stay ~0.1M env steps apart. Batches of 8 per env up to
    4,096, then more updates, an even number and at least 2 (the actor's policy delay of 2), so
    that with 512 envs or fewer each transition is replayed 16 times: 256 envs give 2 updates of 2,048
    and chunks of 400 iterations (as before 2026-12-25); 4,096 envs give 8 updates of 4,096 and
    chunks of 25; 1,024 gives the defaults' own values. Without ``num_envs``, ``fields`` unchanged.
    ``train.py`` applies it to a ``--num-envs`` given there; ``TrainConfig.of`` takes fields as they are."""
    num_envs = fields.get("num_envs")
    if num_envs is None or isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        return dict(fields)  # nothing to scale; the config's checks name a bad value
    batch = fields.get("batch_size", min(MAX_BATCH, 8 * num_envs))  # a batch given is kept, the updates follow it
    per_iter = REPLAYS_PER_TRANSITION * num_envs / batch if isinstance(batch, int) and batch > 0 else 2
    updates = max(2, 2 * round(per_iter / 2))
    scaled = {"batch_size": batch, "updates_per_iter": updates,
              "iters_per_chunk": max(1, round(ENV_STEPS_PER_CHUNK / num_envs))}
    return {**{k: v for k, v in scaled.items() if k not in fields}, **fields}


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
