"""VariBAD's task encoder: a recurrent VAE over the transitions of a trial (Zintgraf et al., 2020).

    encoder  h_0 = 0 at every trial start;  h_{t+1} = GRU(h_t, [relu(W_a a_t), relu(W_r r_t), relu(W_s s_{t+1})])
             q_t(m) = N(mean(h_t), diag(exp(logvar(h_t))))     two linear heads; q_0 = heads(0) is the prior
    decoder  "reward", discrete actions (Grid-World): p(r_j | m, s_{j+1}), Bernoulli over 1[r_j > 0]
                 (the reference's `rew_pred_type="bernoulli"` with target `reward == 1`; its multi-head
                 decoder has one logit per cell, here the cell s_{j+1} is an input instead)
             "reward", continuous actions (MuJoCo): p(r_j | m, s_{j+1}, s_j, a_j), Gaussian with unit
                 variance: squared error (the reference's "deterministic", input_prev_state and
                 input_action on)
             "state" (Walker): p(s_{j+1} | m, s_j, a_j), Gaussian, unit variance: squared error averaged
                 over state dimensions (the reference's "deterministic" state decoder)
             "reward+state" (ML10): both decoders, their NLLs summed per transition (the reference's
                 `decode_reward` and `decode_state` with both loss coefficients 1)
             Each input is embedded (Linear -> ReLU; `state_embed_dim`, `action_embed_dim`), then a ReLU MLP
             (`DECODER_LAYERS`).
             Every Linear layer of the VAE has PyTorch's default initialisation, as the reference's.
             `config.reward_likelihood` overrides the per-env choice ("auto").
    ELBO     for every t = 0..L (L transitions in the trial), one reparameterised sample m_t ~ q_t decodes
             all L transitions of the trial:
                 loss = sum_t sum_j NLL(x_j | m_t) + kl_weight * sum_t KL(q_t || q_{t-1}),  q_{-1} = N(0, I)
             summed over the trial and averaged over trials, as the reference; optionally over a random
             subset of t and j per trial (`vae_subsample_elbos`, `vae_subsample_decodes`).

The VAE trains on its own: its parameters and Adam state (`vae_lr`) live in `VAEState`, apart from the
policy's, and it sees raw (unnormalised) states and rewards; s_{t+1} is the state the transition
reached (`TimeStep.next_obs`, before any episode reset) and a_t the action the env received. The
policy gets (mean, logvar) of q_t as a constant (`stop_gradient` in the rollout; PPO uses the latents
stored during the rollout).

Data. Every env owns a ring of `K = ceil(vae_buffer_trials / E) + 1` trial slots, `(E, K, L_max)` with
`L_max = max_trial_length`: it writes its trial in progress one step at a time into its current slot, at its
position in the trial, and moves to the next slot (evicting that env's oldest trial) when the trial ends.
The other K - 1 slots hold its most recent complete trials, so the buffer keeps at least
`vae_buffer_trials` of them (`E * (K - 1)`), and each VAE step samples `vae_batch_trials` uniformly among
the complete ones. Each step writes E transitions in place; no trial is ever copied. Trials may
straddle rollouts and have any length (MuJoCo terminations end episodes early), and nothing depends on
`num_steps`: a trial is sampled only once complete.

A slot stores s_t only where it differs from the previous step's s_{t+1} (trial and episode starts,
`StoredTrials`); elsewhere s_t is read from that step's next_obs. A trial so costs one state per transition
plus one per episode instead of two per transition, and `TrialBuffer.records` gives back the same
`TrialRecord` bit for bit. Deviation, in storage only: the reference keeps both (VariBAD's
`RolloutStorageVAE`: prev_state and next_state); what that saves is in BENCHMARKS.md ("The training state").
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import linen as nn

from hyperjax.config import ConfigError, EncoderConfig
from hyperjax.encoders.base import TaskEncoder
from hyperjax.encoders.rl2 import TransitionGRU, embed_widths, encode_action
from hyperjax.networks.linear import TorchLinear
from hyperjax.ppo.normalisation import RunningStats, init_stats, normalise, update_stats

VAE_METRIC_KEYS = ("vae_loss", "vae_reconstruction", "vae_kl")
# hidden widths of the decoder MLP, from the reference's Grid-World and MuJoCo configs
DECODER_LAYERS = {True: (32, 32), False: (64, 32)}  # keyed by `discrete`


# --- the model -------------------------------------------------------------------------------


class Encoder(nn.Module):
    """GRU over embedded (a_t, r_t, s_{t+1}) and the heads of q(m | h)."""

    hidden_size: int
    widths: tuple[int, int, int]  # action, reward, state embedding widths
    latent_dim: int

    def setup(self):
        self.core = TransitionGRU(self.hidden_size, self.widths)
        self.mean = TorchLinear(self.latent_dim)
        self.logvar = TorchLinear(self.latent_dim)

    def heads(self, h: jax.Array) -> tuple[jax.Array, jax.Array]:
        """`h (..., H)` -> mean, logvar `(..., latent_dim)`."""
        return self.mean(h), self.logvar(h)

    def __call__(self, h, action, reward, next_obs):
        return self.core(h, action, reward, next_obs)


def _embed(x: jax.Array, width: int, name: str) -> jax.Array:
    return nn.relu(TorchLinear(width, name=name)(x))


def _mlp(parts: dict[str, jax.Array], layers, out: int) -> jax.Array:
    """ReLU MLP over the concatenation of `parts`, broadcast over their leading axes.

    The first layer is one kernel per part (`hidden_0_<part>`; the bias sits on the first part),
    which is a Dense layer over the concatenation, but computed before broadcasting: decoding
    (L + 1) latents x L transitions embeds each latent and each transition once."""
    fan_in = sum(p.shape[-1] for p in parts.values())  # of the Linear layer over the concatenation
    x = nn.relu(sum(TorchLinear(layers[0], use_bias=i == 0, fan_in=fan_in, name=f"hidden_0_{name}")(p)
                    for i, (name, p) in enumerate(parts.items())))
    for i, w in enumerate(layers[1:], start=1):
        x = nn.relu(TorchLinear(w, name=f"hidden_{i}")(x))
    return TorchLinear(out, name="out")(x)


class RewardDecoder(nn.Module):
    """p(r_j | m, s_{j+1}) (or also s_j, a_j): one output per (m, transition), `(...)`."""

    layers: tuple[int, ...]
    widths: tuple[int, int, int]  # action, reward, state embedding widths (action 0: no action input)
    condition_on_transition: bool  # also s_j and a_j (MuJoCo)

    @nn.compact
    def __call__(self, m, obs, action, next_obs):
        state_embed = TorchLinear(self.widths[2], name="state_embed")  # shared by s_j and s_{j+1}
        parts = {"latent": m, "next_state": nn.relu(state_embed(next_obs))}
        if self.condition_on_transition:
            parts["state"] = nn.relu(state_embed(obs))
            if self.widths[0]:
                parts["action"] = _embed(action, self.widths[0], "action_embed")
        return _mlp(parts, self.layers, 1)[..., 0]


class StateDecoder(nn.Module):
    """p(s_{j+1} | m, s_j, a_j): the predicted mean of s_{j+1}, `(..., S)`."""

    layers: tuple[int, ...]
    widths: tuple[int, int, int]  # action, reward, state embedding widths (action 0: no action input)
    obs_dim: int

    @nn.compact
    def __call__(self, m, obs, action, next_obs):
        del next_obs
        parts = {"latent": m, "state": _embed(obs, self.widths[2], "state_embed")}
        if self.widths[0]:
            parts["action"] = _embed(action, self.widths[0], "action_embed")
        return _mlp(parts, self.layers, self.obs_dim)


def reward_likelihood(config: EncoderConfig, discrete: bool) -> str:
    """The reward decoder's likelihood, bernoulli or gaussian; `config.reward_likelihood="auto"` takes the
    reference's per-env choice (Bernoulli for discrete-action Grid-World, Gaussian for MuJoCo)."""
    name = config.reward_likelihood
    if name == "auto":
        return "bernoulli" if discrete else "gaussian"
    if name not in ("bernoulli", "gaussian"):
        raise ConfigError(f"invalid value for reward_likelihood={name!r}: choose auto, bernoulli or gaussian")
    return name


class VAE(nn.Module):
    """The encoder and the decoder; params `{"params": {"encoder": ..., "decoder": ...}}`."""

    config: EncoderConfig
    obs_dim: int
    action_dim: int
    discrete: bool

    def setup(self):
        cfg, widths = self.config, embed_widths(self.config)
        self.encoder = Encoder(cfg.gru_size, widths, cfg.latent_dim)
        layers = DECODER_LAYERS[self.discrete]
        if cfg.decoder == "state":
            self.decoder = StateDecoder(layers, widths, self.obs_dim)
        else:
            self.decoder = RewardDecoder(layers, widths, condition_on_transition=not self.discrete)
        if cfg.decoder == "reward+state":
            self.state_decoder = StateDecoder(layers, widths, self.obs_dim)

    def _action(self, action):
        return encode_action(action, self.action_dim, self.discrete)

    def latent(self, h: jax.Array) -> tuple[jax.Array, jax.Array]:
        """q_t from the GRU state: `h (B, H)` -> mean, logvar `(B, latent_dim)`."""
        return self.encoder.heads(h)

    def step(self, h, action, reward, next_obs) -> jax.Array:
        """Fold one transition `(a_t, r_t, s_{t+1})` (batch `(B, ...)`) into `h (B, H)`."""
        return self.encoder(h, self._action(action), reward, next_obs)

    def posteriors(self, action, reward, next_obs):
        """q_0..q_L for trials `(L, B, ...)` from a zero hidden state -> mean, logvar `(L + 1, B, latent_dim)`.

        Index t is the posterior after t transitions; t = 0 is the prior."""
        embedded = self.encoder.core.embed(self._action(action), reward, next_obs)
        h0 = jnp.zeros((embedded.shape[1], self.config.gru_size))

        def gru(mdl, h, e):
            h = mdl.encoder.core.step(h, e)
            return h, h

        _, hs = nn.scan(gru, variable_broadcast="params", split_rngs={"params": False},
                        unroll=self.config.vae_gru_unroll)(self, h0, embedded)
        return self.encoder.heads(jnp.concatenate([h0[None], hs], axis=0))

    def decode(self, m, obs, action, next_obs):
        """The decoder's output for latents `m` and transitions, broadcast over leading axes; with
        "reward+state" the pair (reward prediction, state prediction)."""
        action = self._action(action)
        if self.config.decoder == "reward+state":
            return self.decoder(m, obs, action, next_obs), self.state_decoder(m, obs, action, next_obs)
        return self.decoder(m, obs, action, next_obs)

    def __call__(self, h, action, reward, next_obs):  # for init: touches every parameter
        h = self.step(h, action, reward, next_obs)
        mean, _ = self.latent(h)
        return self.decode(mean, next_obs, action, next_obs)


# --- the ELBO --------------------------------------------------------------------------------


def gaussian_kl(mean, logvar, mean_p, logvar_p) -> jax.Array:
    """KL(N(mean, diag e^logvar) || N(mean_p, diag e^logvar_p)), summed over the last axis."""
    return 0.5 * jnp.sum(logvar_p - logvar - 1.0 + jnp.exp(logvar - logvar_p)
                         + (mean - mean_p) ** 2 * jnp.exp(-logvar_p), axis=-1)


def kl_terms(mean, logvar) -> jax.Array:
    """KL(q_t || q_{t-1}) for t = 0..L with q_{-1} = N(0, I): `(L + 1, B, D)` -> `(L + 1, B)`."""
    prev_mean = jnp.concatenate([jnp.zeros_like(mean[:1]), mean[:-1]], axis=0)
    prev_logvar = jnp.concatenate([jnp.zeros_like(logvar[:1]), logvar[:-1]], axis=0)
    return gaussian_kl(mean, logvar, prev_mean, prev_logvar)


def nll(config: EncoderConfig, discrete: bool, prediction, reward, next_obs) -> jax.Array:
    """Negative log-likelihood (up to constants) of each decoded transition, `(...)`."""
    if config.decoder == "reward+state":
        reward_part, state_part = prediction
        return (nll(dataclasses.replace(config, decoder="reward"), discrete, reward_part, reward, next_obs)
                + nll(dataclasses.replace(config, decoder="state"), discrete, state_part, reward, next_obs))
    if config.decoder == "state":
        return jnp.mean((prediction - next_obs) ** 2, axis=-1)
    if reward_likelihood(config, discrete) == "bernoulli":
        target = (reward > 0).astype(prediction.dtype)
        return jax.nn.softplus(prediction) - target * prediction  # binary cross-entropy on logits
    return (prediction - reward) ** 2


class TrialRecord(NamedTuple):
    """Trials, `(..., L_max, ...)`: the t-th transition (s_t, a_t, r_t, s_{t+1}) of each."""

    obs: jax.Array  # (..., L, S) s_t, raw
    action: jax.Array  # (..., L) int32 or (..., L, A): the action the env received
    reward: jax.Array  # (..., L) raw r_t
    next_obs: jax.Array  # (..., L, S) the state s_{t+1} the transition reached (before any reset)
    valid: jax.Array  # (..., L) bool: t < trial length


def subsample_indices(config: EncoderConfig, key: jax.Array, length: jax.Array):
    """The ELBO terms t (0..length) and decoded transitions j (0..length - 1) that `elbo_terms` sums, each
    `(n, B)` drawn per trial uniformly with replacement; None where the config uses all of them."""
    k_elbo, k_decode = jax.random.split(key)
    t = j = None
    if config.vae_subsample_elbos:
        t = jax.random.randint(k_elbo, (config.vae_subsample_elbos, length.shape[0]), 0, length + 1)
    if config.vae_subsample_decodes:
        j = jax.random.randint(k_decode, (config.vae_subsample_decodes, length.shape[0]), 0, jnp.maximum(length, 1))
    return t, j


def _take(x: jax.Array, idx: jax.Array) -> jax.Array:
    """x (L, B, ...) at idx (n, B) along the time axis -> (n, B, ...)."""
    return jnp.take_along_axis(x, idx.reshape(idx.shape + (1,) * (x.ndim - 2)), axis=0)


def elbo_terms(vae: VAE, params, batch: TrialRecord, eps: jax.Array, key: jax.Array | None = None):
    """Per-trial reconstruction and KL sums for a batch `(B, L, ...)` and noise `eps (L + 1, B, D)`.

    Returns (reconstruction (B,), kl (B,)): reconstruction = sum over t <= length, j < length of
    NLL(x_j | m_t) with m_t = mean_t + exp(logvar_t / 2) eps_t; kl = sum over t <= length of KL terms.
    With `vae_subsample_elbos` / `vae_subsample_decodes` > 0 the sums run instead over the t (and j)
    of `subsample_indices(config, key, length)`, summed without rescaling, as the reference's options
    of those names (its MuJoCo configs use 50 / 50)."""
    cfg = vae.config
    seq = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), batch)  # time-major (L, B, ...)
    mean, logvar = vae.apply(params, seq.action, seq.reward, seq.next_obs, method=VAE.posteriors)
    m = mean + jnp.exp(0.5 * logvar) * eps  # (L + 1, B, D)
    kl = kl_terms(mean, logvar)  # (L + 1, B)
    valid = seq.valid.astype(m.dtype)  # (L, B)
    elbo_valid = jnp.concatenate([jnp.ones_like(valid[:1]), valid], axis=0)  # t <= length
    decoded = seq
    if cfg.vae_subsample_elbos or cfg.vae_subsample_decodes:
        t, j = subsample_indices(cfg, key, jnp.sum(seq.valid, axis=0))
        if t is not None:
            m, kl, elbo_valid = _take(m, t), _take(kl, t), jnp.ones(t.shape, m.dtype)
        if j is not None:
            decoded = jax.tree.map(lambda x: _take(x, j), seq)
            valid = jnp.ones(j.shape, m.dtype)
    decoded = jax.tree.map(lambda x: x[None], decoded)  # decode axis j after the ELBO axis t
    prediction = vae.apply(params, m[:, None], decoded.obs, decoded.action, decoded.next_obs, method=VAE.decode)
    per_pair = nll(cfg, vae.discrete, prediction, decoded.reward, decoded.next_obs)  # (T, J, B)
    reconstruction = jnp.einsum("tjb,tb,jb->b", per_pair, elbo_valid, valid)
    return reconstruction, jnp.sum(kl * elbo_valid, axis=0)


def elbo_loss(vae: VAE, params, batch: TrialRecord, key: jax.Array):
    """The negative ELBO averaged over trials, and its parts."""
    B, L = batch.reward.shape[:2]
    eps = jax.random.normal(key, (L + 1, B, vae.config.latent_dim))
    reconstruction, kl = elbo_terms(vae, params, batch, eps, jax.random.fold_in(key, 1))
    loss = jnp.mean(reconstruction + vae.config.kl_weight * kl)
    return loss, {"vae_loss": loss, "vae_reconstruction": reconstruction.mean(), "vae_kl": kl.mean()}


# --- trial buffer ----------------------------------------------------------------------------


class StoredTrials(NamedTuple):
    """Trials as a buffer keeps them, `(E, K, L, ...)` per step and `(E, K, N, S)` per episode.

    s_t is `next_obs[t - 1]` except at the steps flagged `restart` (t = 0 and every episode start), whose
    states are `start_obs[j]`, j the number of restarts before t."""

    action: jax.Array  # (E, K, L) int32 or (E, K, L, A)
    reward: jax.Array  # (E, K, L)
    next_obs: jax.Array  # (E, K, L, S)
    restart: jax.Array  # (E, K, L) bool: s_t is not next_obs[t - 1]
    start_obs: jax.Array  # (E, K, N, S): the states of the restarts, in order (N: episodes per trial)


class TrialBuffer(NamedTuple):
    """Each env's ring of K trial slots; slot `current[e]` holds env e's trial in progress."""

    trials: StoredTrials
    length: jax.Array  # (E, K) int32, transitions written into each slot (0: unused; the current slot's: the
    #                    env's position in its trial in progress)
    current: jax.Array  # (E,) int32, the slot each env is writing
    restarts: jax.Array  # (E,) int32, restarts written into each env's trial in progress

    def complete(self) -> jax.Array:
        """(E, K) bool: the slots that hold a complete trial."""
        K = self.length.shape[1]
        return (self.length > 0) & (jnp.arange(K) != self.current[:, None])

    def position(self) -> jax.Array:
        """(E,) int32: index of each env's next transition within its trial in progress."""
        return self.length[jnp.arange(self.current.shape[0]), self.current]

    def records(self, e: jax.Array, k: jax.Array) -> TrialRecord:
        """The trials in slots (e, k) (index arrays of one shape), `(*e.shape, L, ...)`, with s_t filled in and
        `valid` masking the steps past each slot's length."""
        stored = jax.tree.map(lambda x: x[e, k], self.trials)
        episode = jnp.clip(jnp.cumsum(stored.restart, axis=-1) - 1, 0, stored.start_obs.shape[-2] - 1)
        starts = jnp.take_along_axis(stored.start_obs, episode[..., None], axis=-2)  # (..., L, S)
        successors = jnp.concatenate([stored.next_obs[..., :1, :], stored.next_obs[..., :-1, :]], axis=-2)
        obs = jnp.where(stored.restart[..., None], starts, successors)
        L = stored.reward.shape[-1]
        return TrialRecord(obs, stored.action, stored.reward, stored.next_obs,
                           jnp.arange(L) < self.length[e, k][..., None])


class VAEState(NamedTuple):
    params: Any
    opt_state: Any
    buffer: TrialBuffer


def empty_trials(shape: tuple[int, ...], length: int, obs_dim: int, action_dim: int, discrete: bool) -> TrialRecord:
    """All-zero trials of batch shape `shape` (e.g. (E, K)), `length` transitions each."""
    s = (*shape, length)
    action = jnp.zeros(s, jnp.int32) if discrete else jnp.zeros((*s, action_dim))
    return TrialRecord(jnp.zeros((*s, obs_dim)), action, jnp.zeros(s), jnp.zeros((*s, obs_dim)), jnp.zeros(s, bool))


def empty_buffer(num_envs: int, slots: int, length: int, episodes: int, obs_dim: int, action_dim: int,
                 discrete: bool) -> TrialBuffer:
    """An empty buffer of `slots` trials of at most `length` transitions and `episodes` episodes per env."""
    shape = (num_envs, slots)
    empty = empty_trials(shape, length, obs_dim, action_dim, discrete)
    trials = StoredTrials(empty.action, empty.reward, empty.next_obs, jnp.zeros((*shape, length), bool),
                          jnp.zeros((*shape, episodes, obs_dim)))
    return TrialBuffer(trials, jnp.zeros(shape, jnp.int32), jnp.zeros(num_envs, jnp.int32),
                       jnp.zeros(num_envs, jnp.int32))


def slots_per_env(buffer_trials: int, num_envs: int) -> int:
    """K: enough complete trials per env for `buffer_trials` in all, plus the slot in progress."""
    return -(-buffer_trials // num_envs) + 1


def record(state: VAEState, obs, action, reward, next_obs, done) -> VAEState:
    """Write one step of every env `(E, ...)` into its current slot; envs whose trial ended (`done (E,)`) move on.

    s_t (`obs`) is kept only where it differs from the slot's previous next_obs (t = 0, an episode start), into
    the next of the slot's `N` episode states; a trial must restart at most N times (the trainer's trials
    restart once per episode)."""
    buffer = state.buffer
    trials = buffer.trials
    E, K = buffer.length.shape
    env, slot, t = jnp.arange(E), buffer.current, buffer.position()
    previous = trials.next_obs[env, slot, jnp.maximum(t - 1, 0)]
    restart = (t == 0) | jnp.any(obs != previous, axis=-1)
    j = jnp.minimum(buffer.restarts, trials.start_obs.shape[2] - 1)
    start_obs = trials.start_obs.at[env, slot, j].set(
        jnp.where(restart[:, None], obs, trials.start_obs[env, slot, j]))
    trials = StoredTrials(trials.action.at[env, slot, t].set(action), trials.reward.at[env, slot, t].set(reward),
                          trials.next_obs.at[env, slot, t].set(next_obs), trials.restart.at[env, slot, t].set(restart),
                          start_obs)
    length = buffer.length.at[env, slot].set(t + 1)
    current = jnp.where(done, (slot + 1) % K, slot)
    length = length.at[env, current].set(jnp.where(done, 0, t + 1))  # a new trial starts empty (evicting the slot)
    restarts = jnp.where(done, 0, buffer.restarts + restart)
    return state._replace(buffer=TrialBuffer(trials, length, current, restarts))


def sample_trials(buffer: TrialBuffer, key: jax.Array, n: int) -> TrialRecord:
    """`n` complete trials drawn uniformly with replacement, `(n, L, ...)` with their `valid` masks."""
    E, K = buffer.length.shape
    complete = buffer.complete().reshape(-1)
    idx = jax.random.choice(key, E * K, (n,), p=complete / jnp.maximum(jnp.sum(complete), 1))
    return buffer.records(idx // K, idx % K)


# --- training --------------------------------------------------------------------------------


def make_optimizer(config: EncoderConfig) -> optax.GradientTransformation:
    return optax.adam(config.vae_lr)


def init_state(vae: VAE, key: jax.Array, num_envs: int, max_trial_length: int, episodes: int) -> VAEState:
    cfg = vae.config
    one = empty_trials((1,), 1, vae.obs_dim, vae.action_dim, vae.discrete)
    params = vae.init(key, jnp.zeros((1, cfg.gru_size)), one.action[:, 0], one.reward[:, 0], one.next_obs[:, 0])
    buffer = empty_buffer(num_envs, slots_per_env(cfg.vae_buffer_trials, num_envs), max_trial_length, episodes,
                          vae.obs_dim, vae.action_dim, vae.discrete)
    return VAEState(params, make_optimizer(cfg).init(params), buffer)


def train_steps(vae: VAE, state: VAEState, key: jax.Array):
    """`vae_updates` Adam steps on batches drawn from the buffer (none while it is empty).

    Returns (state, metrics averaged over the steps; zeros if no step was taken)."""
    cfg = vae.config
    optimizer = make_optimizer(cfg)
    grad_fn = jax.value_and_grad(lambda p, batch, k: elbo_loss(vae, p, batch, k), has_aux=True)
    zeros = dict.fromkeys(VAE_METRIC_KEYS, jnp.float32(0))
    if cfg.vae_updates == 0:
        return state, zeros

    def one_step(carry, k):
        params, opt_state = carry
        k_batch, k_eps = jax.random.split(k)
        (_, metrics), grads = grad_fn(params, sample_trials(state.buffer, k_batch, cfg.vae_batch_trials), k_eps)
        updates, opt_state = optimizer.update(grads, opt_state, params)
        return (optax.apply_updates(params, updates), opt_state), metrics

    def train(carry):
        carry, metrics = jax.lax.scan(one_step, carry, jax.random.split(key, cfg.vae_updates))
        return carry, jax.tree.map(jnp.mean, metrics)

    (params, opt_state), metrics = jax.lax.cond(jnp.any(state.buffer.complete()), train, lambda c: (c, zeros),
                                                (state.params, state.opt_state))
    return state._replace(params=params, opt_state=opt_state), metrics


# --- as the trainer's task encoder -------------------------------------------------------------


class EncoderState(NamedTuple):
    vae: VAEState
    latent_stats: RunningStats  # of the rollouts' (mean, logvar), for the policy's input


def task_encoder(vae: VAE) -> TaskEncoder:
    """VariBAD as a `TaskEncoder`: the VAE's weights live in its own state and train on the ELBO only; the
    policy gets q_t's (mean, logvar) as a constant (stop_gradient), normalised with running statistics when
    `normalise_latent`, and the PPO loss reuses the rollout's latents."""
    cfg = vae.config

    def init(key, num_envs, trial_length, episodes):
        return EncoderState(init_state(vae, key, num_envs, trial_length, episodes),
                            init_stats((2 * cfg.latent_dim,)))

    def latent(params, state, h, x):
        mean, logvar = vae.apply(state.vae.params, h, method=VAE.latent)  # q_t; the prior at a trial start
        return h, jax.lax.stop_gradient(jnp.concatenate([mean, logvar], axis=-1))

    def policy_input(state, latent):
        return normalise(state.latent_stats, latent) if cfg.normalise_latent else latent

    def observe(state, h, action, reward, next_obs, done):
        h = vae.apply(state.vae.params, h, action, reward, next_obs, method=VAE.step)
        return jnp.where(done[:, None], 0.0, h)

    def update(state, latents, key):
        latent_stats = state.latent_stats
        if cfg.normalise_latent:
            latent_stats = update_stats(latent_stats, latents.reshape(-1, latents.shape[-1]))
        vae_state, metrics = train_steps(vae, state.vae, key)
        return EncoderState(vae_state, latent_stats), metrics

    return TaskEncoder(
        init=init,
        latent=latent,
        policy_input=policy_input,
        observe=observe,
        record=lambda state, *step: state._replace(vae=record(state.vae, *step)),
        loss_latents=lambda params, state, h0, xs, latents: latents,
        update=update,
        hidden_size=cfg.gru_size,
        latent_size=2 * cfg.latent_dim,
        metric_keys=VAE_METRIC_KEYS,
    )
