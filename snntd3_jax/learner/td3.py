"""TD3 (Fujimoto et al., ICML 2018): losses and updates over one named learner state.

Twin critics with clipped double-Q targets, target-policy smoothing, delayed actor and
target updates, Polyak averaging. Every scalar hyperparameter arrives as a traced array in
``HyperParams``; the optimisers are built from them inside the traced update, so a scan can
``vmap`` over learning rates too.

Options: n-step returns (``n_step`` > 1: the replayed reward is the discounted sum over up to
n steps of one episode and the bootstrap discount gamma^m, see ``buffer_sample_nstep``);
observation normalisation (the actor carries the statistics, the critics get the same
normalised observations); ``delay_loop="scan"`` traces the critic updates of a block once;
a distributional critic (``values``, the atoms of snntd3_jax.learner.distributional, given when the
critic returns logits): each critic learns the projected distribution of r + discount Z' by
cross-entropy, where Z' is the distribution of whichever target critic has the lower mean at
the smoothed target action (clipped double Q on the means), and the actor ascends the mean of
the first critic.
"""

from __future__ import annotations

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from snntd3_jax.learner import distributional, normalization
from snntd3_jax.learner.buffer import ReplayBuffer, Transition, buffer_sample, buffer_sample_nstep
from snntd3_jax.config import EVAL_ACTORS, HyperParams
from snntd3_jax.learner.spiking import NeuronParams


@struct.dataclass
class LearnerState:
    """Actor, critics, their targets and optimiser states."""

    actor_params: dict
    critic_params: dict
    target_actor_params: dict
    target_critic_params: dict
    actor_opt_state: optax.OptState
    critic_opt_state: optax.OptState
    critic_updates: jax.Array  # () int32

    def actor(self, which: str = "online") -> dict:
        """The parameters of the online actor, or of the target actor for ``which="target"``
        (``RunConfig.eval_actor``)."""
        if which not in EVAL_ACTORS:
            raise ValueError(f"which must be one of {', '.join(EVAL_ACTORS)}, got {which!r}")
        return self.target_actor_params if which == "target" else self.actor_params


@struct.dataclass
class UpdateInfo:
    critic_loss: jax.Array  # ()
    actor_loss: jax.Array  # ()
    q_mean: jax.Array  # ()


def neuron_params(hp: HyperParams) -> NeuronParams:
    return NeuronParams(threshold=hp.threshold, surrogate_beta=hp.surrogate_beta, leak=hp.leak)


def _adam(learning_rate):
    return optax.adam(learning_rate)


class TD3:
    """TD3 around an actor and a twin critic (flax modules); all methods are pure."""

    def __init__(self, actor: nn.Module, critic: nn.Module, policy_delay: int, batch_size: int,
                 delay_loop: str = "unroll", n_step: int = 1, num_envs: int = 1, values: jax.Array | None = None,
                 batch_sharding=None):
        self.actor = actor
        self.critic = critic
        self.values = values  # the atoms' return values of a distributional critic; None: scalar critics
        self.policy_delay = int(policy_delay)
        self.batch_size = int(batch_size)
        if delay_loop not in ("unroll", "scan"):
            raise ValueError(f"delay_loop must be 'unroll' or 'scan', got {delay_loop!r}")
        self.delay_loop = delay_loop
        self.n_step = int(n_step)
        self.num_envs = int(num_envs)  # rows the buffer gets per iteration (n-step sampling reads its layout)
        # On a mesh of devices (snntd3_jax.training.programs.DeviceMesh): each replayed batch is
        # split over the devices, so each computes the gradient of its share and XLA sums them.
        self.batch_sharding = batch_sharding

    def init(self, key: jax.Array, obs_size: int, action_size: int) -> LearnerState:
        k_actor, k_critic = jax.random.split(key)
        obs = jnp.zeros((1, obs_size), jnp.float32)
        actor_params = self.actor.init(k_actor, obs, NeuronParams.default())
        critic_params = self.critic.init(k_critic, obs, jnp.zeros((1, action_size), jnp.float32))
        return LearnerState(
            actor_params=actor_params,
            critic_params=critic_params,
            target_actor_params=actor_params,
            target_critic_params=critic_params,
            actor_opt_state=_adam(1.0).init(actor_params),
            critic_opt_state=_adam(1.0).init(critic_params),
            critic_updates=jnp.zeros((), jnp.int32),
        )

    def act(self, actor_params, obs, hp: HyperParams) -> jax.Array:
        """The deterministic policy: actions (..., 3) in [-1, 1]."""
        return self.actor.apply(actor_params, obs, neuron_params(hp))

    def critic_obs(self, state: LearnerState, obs: jax.Array) -> jax.Array:
        """What the critics see: ``obs``, normalised by the actor's statistics where it has them."""
        if normalization.has_stats(state.actor_params):
            return normalization.normalize(state.actor_params[normalization.COLLECTION], obs)
        return obs

    def sample(self, buffer: ReplayBuffer, key: jax.Array, hp: HyperParams):
        """A replayed batch and its bootstrap discount (None: ``hp.gamma``, the one-step case)."""
        if self.n_step == 1:
            batch, discount = buffer_sample(buffer, key, self.batch_size), None
        else:
            batch, discount = buffer_sample_nstep(buffer, key, self.batch_size, self.n_step, self.num_envs, hp.gamma)
        if self.batch_sharding is not None:
            batch = jax.lax.with_sharding_constraint(batch, self.batch_sharding)
        return batch, discount

    def value(self, critic_output: jax.Array) -> jax.Array:
        """A critic's value: its output, or the mean of its distribution."""
        if self.values is None:
            return critic_output
        return distributional.expected_value(critic_output, self.values)

    def td_target(self, state: LearnerState, batch: Transition, key: jax.Array, hp: HyperParams,
                  discount: jax.Array | None = None) -> jax.Array:
        """Clipped double-Q target r + discount (1 - terminal) min(Q1', Q2') at a smoothed target action.

        ``discount`` is gamma (None) or, for n-step batches, gamma^m per row. For a
        distributional critic, the projected distribution (batch, atoms) of the same sum.
        """
        next_action = self.actor.apply(state.target_actor_params, batch.next_obs, neuron_params(hp))
        noise = jnp.clip(hp.policy_noise * jax.random.normal(key, next_action.shape), -hp.noise_clip, hp.noise_clip)
        next_action = jnp.clip(next_action + noise, -1.0, 1.0)
        q1, q2 = self.critic.apply(state.target_critic_params, self.critic_obs(state, batch.next_obs), next_action)
        discount = (hp.gamma if discount is None else discount) * (1.0 - batch.terminal)
        if self.values is None:
            return batch.reward + discount * jnp.minimum(q1, q2)
        lower = jnp.where((self.value(q1) <= self.value(q2))[..., None], q1, q2)
        probs = jax.nn.softmax(lower, axis=-1)
        return distributional.project(probs, batch.reward, jnp.broadcast_to(discount, batch.reward.shape), self.values)

    def critic_loss(self, q1: jax.Array, q2: jax.Array, target: jax.Array) -> jax.Array:
        """Squared TD errors of both critics, or their cross-entropies to the target distribution."""
        if self.values is None:
            return jnp.mean((q1 - target) ** 2) + jnp.mean((q2 - target) ** 2)
        return jnp.mean(distributional.cross_entropy(target, q1)) + jnp.mean(distributional.cross_entropy(target, q2))

    def critic_update(self, state: LearnerState, batch: Transition, key: jax.Array, hp: HyperParams,
                      discount: jax.Array | None = None):
        target = jax.lax.stop_gradient(self.td_target(state, batch, key, hp, discount))
        obs = self.critic_obs(state, batch.obs)

        def loss_fn(params):
            q1, q2 = self.critic.apply(params, obs, batch.action)
            return self.critic_loss(q1, q2, target), jnp.mean(self.value(q1))

        (loss, q_mean), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.critic_params)
        updates, opt_state = _adam(hp.critic_lr).update(grads, state.critic_opt_state, state.critic_params)
        state = state.replace(
            critic_params=optax.apply_updates(state.critic_params, updates),
            critic_opt_state=opt_state,
            critic_updates=state.critic_updates + 1,
        )
        return state, loss, q_mean

    def actor_update(self, state: LearnerState, batch: Transition, hp: HyperParams):
        """Deterministic policy gradient on Q1, then Polyak averaging of both targets."""

        obs = self.critic_obs(state, batch.obs)

        def loss_fn(params):
            action = self.actor.apply(params, batch.obs, neuron_params(hp))
            q1, _ = self.critic.apply(state.critic_params, obs, action)
            return -jnp.mean(self.value(q1))

        loss, grads = jax.value_and_grad(loss_fn)(state.actor_params)
        if normalization.has_stats(grads):  # the statistics are not learned: zero gradient, zero Adam step
            grads = normalization.set_stats(grads, jax.tree.map(jnp.zeros_like, grads[normalization.COLLECTION]))
        updates, opt_state = _adam(hp.actor_lr).update(grads, state.actor_opt_state, state.actor_params)
        actor_params = optax.apply_updates(state.actor_params, updates)
        polyak = lambda online, target: hp.tau * online + (1.0 - hp.tau) * target  # noqa: E731
        state = state.replace(
            actor_params=actor_params,
            actor_opt_state=opt_state,
            target_actor_params=jax.tree.map(polyak, actor_params, state.target_actor_params),
            target_critic_params=jax.tree.map(polyak, state.critic_params, state.target_critic_params),
        )
        return state, loss

    def update(self, state: LearnerState, buffer: ReplayBuffer, key: jax.Array, hp: HyperParams, num_updates: int):
        """``num_updates`` critic updates, with an actor and target update after every ``policy_delay``."""
        blocks, delay = num_updates // self.policy_delay, self.policy_delay

        def block(state, key):
            keys = jax.random.split(key, 2 * delay)
            if self.delay_loop == "unroll":  # one traced copy per critic update
                losses, q_means = [], []
                for i in range(delay):
                    batch, discount = self.sample(buffer, keys[2 * i], hp)
                    state, loss, q_mean = self.critic_update(state, batch, keys[2 * i + 1], hp, discount)
                    losses.append(loss)
                    q_means.append(q_mean)
                losses, q_means = jnp.stack(losses), jnp.stack(q_means)
            else:  # one traced copy in a scan, on the same keys

                def critic_step(state, pair):
                    batch, discount = self.sample(buffer, pair[0], hp)
                    state, loss, q_mean = self.critic_update(state, batch, pair[1], hp, discount)
                    return state, (loss, q_mean)

                state, (losses, q_means) = jax.lax.scan(critic_step, state, keys.reshape((delay, 2) + keys.shape[1:]))
                batch, _ = self.sample(buffer, keys[2 * (delay - 1)], hp)  # the last critic batch, drawn again
            state, actor_loss = self.actor_update(state, batch, hp)
            info = UpdateInfo(critic_loss=jnp.mean(losses), actor_loss=actor_loss, q_mean=jnp.mean(q_means))
            return state, info

        state, infos = jax.lax.scan(block, state, jax.random.split(key, blocks))
        return state, jax.tree.map(jnp.mean, infos)
