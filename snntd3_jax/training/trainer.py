"""The training run as pure functions over one named state.

``make_train(config)`` returns a ``Trainer``. Its pieces are pure and jittable:

- ``init(key, hp) -> TrainState``: networks, optimisers, envs, an empty replay buffer;
- ``chunk(state, hp) -> (state, ChunkMetrics)``: ``lax.scan`` over ``iters_per_chunk``
  iterations, each one env step in all ``num_envs`` envs followed by ``updates_per_iter``
  gradient updates (the first ``warmup_steps`` env steps use random actions and no updates);
- ``evaluate(actor_params, key, hp) -> EvalMetrics``;
- ``train(key, hp) -> (state, ChunkMetrics per chunk)``: the whole run in one function, which
  ``vmap`` turns into a scan over seeds and hyperparameters.

The host loop (``snntd3_jax.training.driver``) only calls these between chunks to log and checkpoint.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from envs import EnvState, Reacher3D
from snntd3_jax.learner import distributional, normalization
from snntd3_jax.learner.buffer import ReplayBuffer, Transition, buffer_add, buffer_init
from snntd3_jax.config import HyperParams, TrainConfig
from snntd3_jax.policy.evaluation import EvalMetrics, evaluate_mjx
from snntd3_jax.learner.networks import TwinCritic, make_actor
from snntd3_jax.learner.td3 import TD3, LearnerState, UpdateInfo


@struct.dataclass
class TrainState:
    """Everything that evolves during training (checkpointed whole)."""

    learner: LearnerState
    env_state: EnvState  # batched over num_envs
    buffer: ReplayBuffer
    key: jax.Array
    iteration: jax.Array  # () int32, iterations done (warm-up included)
    env_steps: jax.Array  # () int32, env steps summed over envs, warm-up included
    exploration_std: jax.Array | None = None  # (num_envs,) per-env noise stds (TrainConfig.exploration_noise_max > 0)


@struct.dataclass
class ChunkMetrics:
    """Means over one chunk; episode figures over the episodes that ended in it."""

    critic_loss: jax.Array
    actor_loss: jax.Array
    q_mean: jax.Array
    episodes: jax.Array  # () episodes finished in the chunk
    episode_return: jax.Array
    reached_rate: jax.Array
    held_rate: jax.Array
    final_distance: jax.Array  # metres
    env_steps: jax.Array  # () after the chunk
    finite: jax.Array  # () bool: losses and all parameters finite


def _all_finite(tree) -> jax.Array:
    leaves = jax.tree.leaves(tree)
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in leaves]))


class SharedStepEnv:
    """An env whose ``step`` and ``reset`` are jitted functions, traced once per input shape.

    Under ``vmap`` the unbatched step is traced once, whatever the batch, so the chunk and
    the evaluation (and the reset in init) reuse one trace of MJX's step instead of tracing
    it again; XLA inlines the calls, so each program still compiles its own copy. Every other
    attribute is the wrapped env's.
    """

    def __init__(self, env: Reacher3D):
        self.wrapped = env
        self.step = jax.jit(env.step)
        self.reset = jax.jit(env.reset)

    def __getattr__(self, name):
        return getattr(self.wrapped, name)


class Trainer:
    """Binds a config to the env and the TD3 learner; see the module docstring."""

    def __init__(self, config: TrainConfig, env: Reacher3D | None = None, batch_sharding=None):
        self.config = config
        self.given_env = env  # None: the env the config describes
        e, net, program = config.env, config.network, config.program
        self.env = env or Reacher3D(episode_length=e.episode_length, success_radius=e.success_radius,
                                    target_motion=e.target_motion, target_elevation=e.target_elevation,
                                    start_poses=e.start_poses)
        # Evaluation is the paper's metric, on fixed targets drawn uniformly in volume from the
        # task's start poses, whatever the training episodes do.
        self.eval_env = self.env
        training = tuple(getattr(self.env, name, default) for name, default in
                         (("target_motion", "fixed"), ("target_elevation", "volume"), ("start_poses", "task")))
        if training != ("fixed", "volume", "task"):
            self.eval_env = Reacher3D(episode_length=self.env.episode_length, success_radius=self.env.success_radius)
        if program.share_env_step:
            shared = SharedStepEnv(self.env)
            self.eval_env = shared if self.eval_env is self.env else SharedStepEnv(self.eval_env)
            self.env = shared
        precision = program.network_precision
        actor = make_actor(net.actor, net.hidden, net.timesteps, net.reset, precision,
                           time_loop=program.time_loop, obs_norm=net.obs_normalization)
        critic = TwinCritic(net.hidden, precision, widths=net.critic_hidden_sizes, layer_norm=net.critic_layer_norm,
                            atoms=net.critic_atoms)
        values = distributional.support(net.critic_atoms, net.critic_v_min, net.critic_v_max) if net.critic_atoms else None
        self.td3 = TD3(actor, critic, config.td3.policy_delay, config.td3.batch_size, delay_loop=program.delay_loop,
                       n_step=config.td3.n_step, num_envs=e.num_envs, values=values, batch_sharding=batch_sharding)

    # -- state -------------------------------------------------------------------------
    def init(self, key: jax.Array, hp: HyperParams) -> TrainState:
        del hp  # the initial state does not depend on the hyperparameters
        k_learner, k_env, key = jax.random.split(key, 3)
        cfg = self.config
        learner = self.td3.init(k_learner, self.env.observation_size, self.env.action_size)
        k_env, k_phase = jax.random.split(k_env)
        env_state = jax.vmap(self.env.reset)(jax.random.split(k_env, cfg.env.num_envs))
        # Spread the envs over the episode, so that episodes do not all end at once and the
        # buffer sees every phase of an episode from the start.
        phase = jax.random.randint(k_phase, (cfg.env.num_envs,), 0, self.env.episode_length, jnp.int32)
        env_state = env_state.replace(steps=phase)
        buffer = buffer_init(cfg.buffer_capacity, self.env.observation_size, self.env.action_size, episode_ends=cfg.td3.n_step > 1)
        zero = jnp.zeros((), jnp.int32)
        std = self._draw_stds(jax.random.fold_in(k_phase, 1)) if cfg.td3.exploration_range else None
        return TrainState(learner=learner, env_state=env_state, buffer=buffer, key=key, iteration=zero, env_steps=zero,
                          exploration_std=std)

    def _draw_stds(self, key: jax.Array) -> jax.Array:
        """(num_envs,) exploration stds, uniform in [exploration_noise_min, exploration_noise_max]."""
        cfg = self.config
        return jax.random.uniform(key, (cfg.env.num_envs,), jnp.float32, cfg.td3.exploration_noise_min, cfg.td3.exploration_noise_max)

    # -- acting ------------------------------------------------------------------------
    def _collect(self, state: TrainState, hp: HyperParams):
        """One env step in every env; the transitions go into the buffer.

        During the warm-up the actions are uniformly random, afterwards the actor's plus
        Gaussian exploration noise (of std ``exploration_noise``, or each env's own std with
        ``exploration_noise_max`` > 0, redrawn when its episode ends). Both are computed and
        one is selected, so that warm-up and learning are one compiled program. With
        observation normalisation the statistics first take in this step's observations.
        """
        cfg = self.config
        key, k_random, k_noise = jax.random.split(state.key, 3)
        obs = state.env_state.obs
        shape = (cfg.env.num_envs, self.env.action_size)
        if cfg.network.obs_normalization:
            state = state.replace(learner=_with_obs_stats(state.learner, obs))
        std = hp.exploration_noise if state.exploration_std is None else state.exploration_std[:, None]
        policy_action = self.td3.act(state.learner.actor_params, obs, hp)
        policy_action = jnp.clip(policy_action + std * jax.random.normal(k_noise, shape), -1.0, 1.0)
        random_action = jax.random.uniform(k_random, shape, minval=-1.0, maxval=1.0)
        action = jnp.where(state.env_steps < cfg.warmup_iters * cfg.env.num_envs, random_action, policy_action)
        env_state = jax.vmap(self.env.step)(state.env_state, action)
        transition = Transition(
            obs=obs,
            action=action,
            reward=env_state.reward,
            next_obs=env_state.final_obs,
            terminal=env_state.done.astype(jnp.float32),
            episode_end=env_state.episode_done.astype(jnp.float32) if cfg.td3.n_step > 1 else None,
        )
        if state.exploration_std is not None:
            fresh = self._draw_stds(jax.random.fold_in(k_noise, 1))
            state = state.replace(exploration_std=jnp.where(env_state.episode_done, fresh, state.exploration_std))
        state = state.replace(
            env_state=env_state,
            buffer=buffer_add(state.buffer, transition),
            key=key,
            env_steps=state.env_steps + cfg.env.num_envs,
        )
        return state, _episode_sums(env_state)

    # -- learning ----------------------------------------------------------------------
    def iteration(self, state: TrainState, hp: HyperParams):
        """Act in every env, then ``updates_per_iter`` gradient updates once the warm-up is over."""
        state, episode_sums = self._collect(state, hp)
        state, info = self._learn(state, hp)
        return state, (info, episode_sums)

    def _learn(self, state: TrainState, hp: HyperParams):
        """The second half of an iteration: ``updates_per_iter`` gradient updates (none in the warm-up)."""
        key, k_update = jax.random.split(state.key)
        cfg = self.config

        def learn(learner):
            return self.td3.update(learner, state.buffer, k_update, hp, cfg.td3.updates_per_iter)

        def wait(learner):
            zero = jnp.zeros((), jnp.float32)
            return learner, UpdateInfo(critic_loss=zero, actor_loss=zero, q_mean=zero)

        learning = state.env_steps > cfg.warmup_iters * cfg.env.num_envs
        learner, info = jax.lax.cond(learning, learn, wait, state.learner)
        state = state.replace(learner=learner, key=key, iteration=state.iteration + 1)
        return state, info

    def chunk(self, state: TrainState, hp: HyperParams):
        """``iters_per_chunk`` iterations in one ``lax.scan``; returns (state, ChunkMetrics)."""
        state, (info, sums) = jax.lax.scan(
            lambda s, _: self.iteration(s, hp), state, None, length=self.config.program.iters_per_chunk
        )
        return state, self._metrics(state, jax.tree.map(jnp.sum, info), jax.tree.map(jnp.sum, sums),
                                    finite=_all_finite(info))

    # -- the chunk as host-loop pieces (ProgramConfig.chunk_loop "host") ------------------
    # The same iteration as ``chunk``'s scan body, cut in two programs that the host calls in
    # turn (snntd3_jax.training.host_loop), each adding its figures to running sums.
    def collect_into(self, state: TrainState, sums: dict[str, jax.Array], hp: HyperParams):
        """The first half of an iteration (one env step in every env); ``sums`` gains its episode figures."""
        state, episode_sums = self._collect(state, hp)
        return state, jax.tree.map(jnp.add, sums, episode_sums)

    def learn_into(self, state: TrainState, totals: UpdateInfo, hp: HyperParams):
        """The second half of an iteration (the gradient updates); ``totals`` gains its losses."""
        state, info = self._learn(state, hp)
        return state, jax.tree.map(jnp.add, totals, info)

    def zero_sums(self) -> tuple[UpdateInfo, dict[str, jax.Array]]:
        """The running sums of a chunk before its first iteration: (update totals, episode sums)."""
        zero = jnp.zeros((), jnp.float32)
        return UpdateInfo(critic_loss=zero, actor_loss=zero, q_mean=zero), {name: zero for name in _EPISODE_SUMS}

    def chunk_metrics(self, state: TrainState, totals: UpdateInfo, sums: dict[str, jax.Array]) -> ChunkMetrics:
        """The ``ChunkMetrics`` of a chunk run as host-loop pieces, from its running sums."""
        return self._metrics(state, totals, sums, finite=_all_finite(totals))

    def _metrics(self, state: TrainState, totals: UpdateInfo, sums: dict[str, jax.Array], finite) -> ChunkMetrics:
        """Per-iteration means of the losses, per-episode means of the episode figures."""
        iters = self.config.program.iters_per_chunk
        count = jnp.maximum(sums["episodes"], 1.0)
        return ChunkMetrics(
            critic_loss=totals.critic_loss / iters,
            actor_loss=totals.actor_loss / iters,
            q_mean=totals.q_mean / iters,
            episodes=sums["episodes"],
            episode_return=sums["episode_return"] / count,
            reached_rate=sums["reached"] / count,
            held_rate=sums["held"] / count,
            final_distance=sums["final_distance"] / count,
            env_steps=state.env_steps,
            finite=finite & _all_finite((state.learner.actor_params, state.learner.critic_params)),
        )

    def evaluate(self, actor_params, key: jax.Array, hp: HyperParams, episodes: int | None = None) -> EvalMetrics:
        """The deterministic policy on ``episodes`` fresh random targets, fixed within each episode
        (also when training uses ``target_motion`` "jumps" or "glides")."""
        episodes = episodes or self.config.program.eval_episodes
        return evaluate_mjx(self.eval_env, lambda obs: self.td3.act(actor_params, obs, hp), key, episodes)

    def train(self, key: jax.Array, hp: HyperParams):
        """The whole run: init and ``total_chunks`` chunks. Returns (state, metrics per chunk)."""
        state = self.init(key, hp)
        return jax.lax.scan(lambda s, _: self.chunk(s, hp), state, None, length=self.config.total_chunks)


def _with_obs_stats(learner: LearnerState, obs: jax.Array) -> LearnerState:
    """The learner with its actor's (and target actor's) observation statistics updated by ``obs``."""
    stats = normalization.update_stats(learner.actor_params[normalization.COLLECTION], obs)
    return learner.replace(
        actor_params=normalization.set_stats(learner.actor_params, stats),
        target_actor_params=normalization.set_stats(learner.target_actor_params, stats),
    )


_EPISODE_SUMS = ("episodes", "episode_return", "reached", "held", "final_distance")


def _episode_sums(env_state: EnvState) -> dict[str, jax.Array]:
    done = env_state.episode_done.astype(jnp.float32)
    last = env_state.last_episode
    return {
        "episodes": jnp.sum(done),
        "episode_return": jnp.sum(done * last.episode_return),
        "reached": jnp.sum(done * last.reached),
        "held": jnp.sum(done * last.held),
        "final_distance": jnp.sum(done * last.distance),
    }


def make_train(config: TrainConfig, env: Reacher3D | None = None, batch_sharding=None) -> Trainer:
    """The training functions for ``config`` (see the module docstring); ``batch_sharding`` splits
    each replayed batch over devices (``programs.DeviceMesh`` passes it)."""
    return Trainer(config, env, batch_sharding)


__all__ = ["ChunkMetrics", "TrainState", "Trainer", "UpdateInfo", "make_train"]
