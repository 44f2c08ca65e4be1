"""VariBAD: the ELBO's terms, the prior at trial starts, the trial buffer, and the detached encoder."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hyperjax.config import Config, EncoderConfig
from hyperjax.encoders import varibad
from hyperjax.encoders.varibad import VAE, TrialRecord
from hyperjax.ppo.gae import gae
from hyperjax.train import METRIC_KEYS, make_train

# trials of 60 steps straddle rollouts of 50
CFG = Config(env="grid_world", encoder="varibad", frames=8 * 50 * 4, num_envs=8, num_steps=50, gru_size=16,
             latent_dim=3, action_embed_dim=8, reward_embed_dim=8, state_embed_dim=8, base_size="XS", num_minibatches=2,
             updates_per_chunk=1, vae_buffer_trials=24, vae_batch_trials=4)


@pytest.fixture(scope="module")
def trainer():
    return make_train(CFG)


@pytest.fixture(scope="module")
def state0(trainer):
    return jax.jit(trainer.init)(jax.random.PRNGKey(0))


def vae_of(trainer) -> VAE:
    """The VAE module the trainer's encoder runs (flax modules are definitions: an equal one is the same)."""
    trial = trainer.trial
    return VAE(EncoderConfig.of(trainer.config), trial.obs_dim, trial.action_dim, trial.discrete)


def leaves_equal(a, b) -> bool:
    return all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b),
                                                                               strict=True))


# --- the ELBO ---------------------------------------------------------------------------------


def test_kl_terms_match_closed_form_with_full_covariances():
    rng = np.random.default_rng(0)
    T1, B, D = 4, 2, 3
    mean, logvar = rng.normal(size=(T1, B, D)), rng.normal(size=(T1, B, D)) * 0.5
    got = np.asarray(varibad.kl_terms(jnp.asarray(mean, jnp.float32), jnp.asarray(logvar, jnp.float32)))

    def kl(m1, s1, m0, s0):  # KL(N(m1, S1) || N(m0, S0)) with full covariance matrices
        inv0 = np.linalg.inv(s0)
        d = m0 - m1
        return 0.5 * (np.trace(inv0 @ s1) + d @ inv0 @ d - len(m1) + np.log(np.linalg.det(s0) / np.linalg.det(s1)))

    for b in range(B):
        prev_m, prev_s = np.zeros(D), np.eye(D)  # q_{-1} = N(0, I)
        for t in range(T1):
            s = np.diag(np.exp(logvar[t, b]))
            np.testing.assert_allclose(got[t, b], kl(mean[t, b], s, prev_m, prev_s), rtol=1e-4, atol=1e-5)
            prev_m, prev_s = mean[t, b], s


def numpy_decoder(p, inputs: dict, out_dim):
    """The decoder MLP in numpy: first layer one kernel per input, ReLU hidden layers."""
    relu = lambda x: np.maximum(x, 0)
    h = p["hidden_0_latent"]["bias"] + sum(x @ p[f"hidden_0_{name}"]["kernel"] for name, x in inputs.items())
    h = relu(h)
    i = 1
    while f"hidden_{i}" in p:
        h = relu(h @ p[f"hidden_{i}"]["kernel"] + p[f"hidden_{i}"]["bias"])
        i += 1
    out = h @ p["out"]["kernel"] + p["out"]["bias"]
    return out if out_dim > 1 else out[0]


@pytest.mark.parametrize("discrete, decoder, subsample", [(True, "reward", False), (False, "reward", False),
                                                        (False, "state", False), (True, "reward", True),
                                                        (False, "state", True), (False, "reward+state", False),
                                                        (False, "reward+state", True)])
def test_elbo_terms_match_direct_numpy_computation(discrete, decoder, subsample):
    """The sums over (t, j) against a plain loop; with subsampling, over the drawn indices (with repeats)."""
    S, A, L, B, D = 3, 2, 5, 3, 2
    cfg = CFG.replace(decoder=decoder, latent_dim=D, vae_subsample_elbos=4 if subsample else 0,
                      vae_subsample_decodes=3 if subsample else 0)
    vae = VAE(EncoderConfig.of(cfg), S, A, discrete)
    rng = np.random.default_rng(1)
    lengths = np.array([5, 3, 1])
    action = rng.integers(0, A, (B, L)) if discrete else rng.uniform(-1, 1, (B, L, A))
    batch = TrialRecord(obs=rng.normal(size=(B, L, S)), action=action,
                        reward=np.where(rng.uniform(size=(B, L)) < 0.3, 1.0, -0.1),
                        next_obs=rng.normal(size=(B, L, S)), valid=np.arange(L)[None] < lengths[:, None])
    batch = jax.tree.map(lambda x: jnp.asarray(x, {"f": jnp.float32, "i": jnp.int32, "b": bool}[x.dtype.kind]), batch)
    state = varibad.init_state(vae, jax.random.PRNGKey(2), 1, L, 1)
    params = jax.tree.map(lambda x: x + 0.3 * jax.random.normal(jax.random.PRNGKey(3), x.shape), state.params)
    eps = jax.random.normal(jax.random.PRNGKey(4), (L + 1, B, D))
    key = jax.random.PRNGKey(5)
    rec, kl = map(np.asarray, varibad.elbo_terms(vae, params, batch, eps, key))

    seq = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), batch)
    mean, logvar = map(np.asarray, vae.apply(params, seq.action, seq.reward, seq.next_obs, method=VAE.posteriors))
    m = mean + np.exp(0.5 * logvar) * np.asarray(eps)
    kls = np.asarray(varibad.kl_terms(jnp.asarray(mean), jnp.asarray(logvar)))
    p = jax.tree.map(np.asarray, params["params"]["decoder"])  # the reward decoder, or the state decoder alone
    ps = p if decoder == "state" else jax.tree.map(np.asarray, params["params"].get("state_decoder"))
    relu = lambda x: np.maximum(x, 0)
    emb = lambda layer, x, q=p: relu(x @ q[layer]["kernel"] + q[layer]["bias"])
    b_np = jax.tree.map(np.asarray, batch)
    if subsample:
        t_idx, j_idx = map(np.asarray, varibad.subsample_indices(cfg, key, jnp.asarray(lengths)))
        assert t_idx.shape == (4, B) and j_idx.shape == (3, B)
        assert (t_idx <= lengths).all() and (j_idx < lengths).all() and (t_idx >= 0).all() and (j_idx >= 0).all()
    for b in range(B):
        n = lengths[b]
        elbo_steps = t_idx[:, b] if subsample else range(n + 1)  # posteriors after 0..n transitions
        decodes = j_idx[:, b] if subsample else range(n)  # every transition of the trial
        expected_rec = 0.0
        for t in elbo_steps:
            for j in decodes:
                a = np.eye(A)[b_np.action[b, j]] if discrete else b_np.action[b, j]
                s, s_next, r = b_np.obs[b, j], b_np.next_obs[b, j], b_np.reward[b, j]
                if decoder in ("state", "reward+state"):  # "reward+state": both NLLs summed
                    pred = numpy_decoder(ps, {"latent": m[t, b], "state": emb("state_embed", s, ps),
                                              "action": emb("action_embed", a, ps)}, S)
                    expected_rec += np.mean((pred - s_next) ** 2)
                    if decoder == "state":
                        continue
                inputs = {"latent": m[t, b], "next_state": emb("state_embed", s_next)}
                if not discrete:
                    inputs |= {"state": emb("state_embed", s), "action": emb("action_embed", a)}
                out = numpy_decoder(p, inputs, 1)
                if discrete:  # Bernoulli over "reached the goal" (r > 0)
                    prob = 1 / (1 + np.exp(-out))
                    y = float(r > 0)
                    expected_rec += -(y * np.log(prob) + (1 - y) * np.log(1 - prob))
                else:
                    expected_rec += (out - r) ** 2
        np.testing.assert_allclose(rec[b], expected_rec, rtol=1e-4)
        np.testing.assert_allclose(kl[b], kls[list(elbo_steps), b].sum(), rtol=1e-5)


def test_unrolled_gru_scan_gives_the_same_posteriors(trainer, state0):
    """`vae_gru_unroll` only changes how many GRU steps one loop iteration runs: 60-step trials, unroll 8
    (which leaves a remainder of 4 steps), must give the posteriors and their gradient of unroll 1."""
    seq = jax.tree.map(lambda x: jnp.swapaxes(x[:4, 0], 0, 1), state0.encoder.vae.buffer.trials)  # (60, 4, ...)
    k = jax.random.split(jax.random.PRNGKey(1), 3)  # inputs that change every step
    seq = seq._replace(action=jax.random.randint(k[0], seq.action.shape, 0, vae_of(trainer).action_dim),
                       reward=jax.random.normal(k[1], seq.reward.shape),
                       next_obs=jax.random.normal(k[2], seq.next_obs.shape))
    trial = trainer.trial
    vaes = [VAE(EncoderConfig.of(CFG.replace(vae_gru_unroll=u)), trial.obs_dim, trial.action_dim, trial.discrete)
            for u in (1, 8)]

    def loss(params, vae):
        mean, logvar = vae.apply(params, seq.action, seq.reward, seq.next_obs, method=VAE.posteriors)
        return jnp.sum(mean ** 2) + jnp.sum(jnp.exp(logvar)), (mean, logvar)

    (_, post1), g1 = jax.value_and_grad(loss, has_aux=True)(state0.encoder.vae.params, vaes[0])
    (_, post8), g8 = jax.value_and_grad(loss, has_aux=True)(state0.encoder.vae.params, vaes[1])
    assert post1[0].shape[0] == 61
    for a, b in zip(post1, post8, strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-6)
    for a, b in zip(jax.tree.leaves(g1), jax.tree.leaves(g8), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)


# --- the encoder in the rollout ----------------------------------------------------------------


def test_prior_at_every_trial_start_and_buffer_trials_reproduce_rollout_latents(trainer, state0):
    state = state0
    vae, params = vae_of(trainer), state.encoder.vae.params
    posteriors = jax.jit(lambda p, seq: vae.apply(p, seq.action, seq.reward, seq.next_obs, method=VAE.posteriors))
    zero_h = jnp.zeros((1, CFG.gru_size))
    prior = np.concatenate(vae.apply(params, zero_h, method=VAE.latent), axis=-1)[0]
    # the prior is the heads applied to the zero hidden state, whatever the trial holds
    b = state.encoder.vae.buffer.trials
    seq = jax.tree.map(lambda x: jnp.swapaxes(x[:4, 0], 0, 1), b)
    mean, logvar = posteriors(params, seq._replace(action=seq.action + 1, reward=seq.reward + 3.0,
                                                    next_obs=seq.next_obs - 1.0))
    np.testing.assert_allclose(np.concatenate([mean[0], logvar[0]], -1), np.broadcast_to(prior, (4, prior.size)),
                               atol=1e-6)

    latents, starts, trajs = [], [], []
    rollout = jax.jit(trainer.rollout)
    for _ in range(3):  # 150 steps per env: trials at steps 0..59, 60..119, 120..
        state, r = rollout(state)
        traj = r.traj
        latents.append(np.asarray(traj.latent))
        starts.append(np.asarray(traj.x.trial_start))
        trajs.append(traj)
    latents, starts = np.concatenate(latents), np.concatenate(starts)  # (150, E, 2D), (150, E)
    assert starts.sum() == 3 * CFG.num_envs
    np.testing.assert_allclose(latents[starts], np.broadcast_to(prior, latents[starts].shape), atol=1e-6)
    assert not np.allclose(latents[~starts], prior, atol=1e-3)  # later posteriors move away from it

    # two trials per env are complete, in slots 0 and 1 of each env's ring (K = 24 / 8 + 1 = 4 slots)
    buf = state.encoder.vae.buffer
    assert buf.length.shape == (CFG.num_envs, 4)
    np.testing.assert_array_equal(np.asarray(buf.complete()), np.broadcast_to([True, True, False, False], (8, 4)))
    obs = np.concatenate([np.asarray(t.x.obs) for t in trajs])
    reward = np.concatenate([np.asarray(t.reward) for t in trajs])
    action = np.concatenate([np.asarray(t.action) for t in trajs])
    envs = jnp.arange(CFG.num_envs)
    for trial in range(2):
        steps = slice(60 * trial, 60 * (trial + 1))
        assert np.all(np.asarray(buf.length[:, trial]) == 60)
        held = buf.records(envs, jnp.full_like(envs, trial))  # s_t rebuilt across the trial's 4 episode starts
        np.testing.assert_array_equal(np.asarray(held.obs), obs[steps].swapaxes(0, 1))
        np.testing.assert_array_equal(np.asarray(held.reward), reward[steps].swapaxes(0, 1))
        np.testing.assert_array_equal(np.asarray(held.action), action[steps].swapaxes(0, 1))
        seq = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), held)
        mean, logvar = posteriors(params, seq)
        recomputed = np.concatenate([mean, logvar], -1)[:60]  # q_0..q_59: what the policy saw at each step
        np.testing.assert_allclose(recomputed, latents[steps], atol=1e-5)
    # the trial in progress (30 steps) is written into slot 2, and is not complete
    assert np.array_equal(np.asarray(buf.position()), np.full(CFG.num_envs, 30))
    assert np.all(np.asarray(buf.current) == 2) and np.all(np.asarray(buf.length[:, 2]) == 30)
    np.testing.assert_array_equal(np.asarray(buf.records(envs, jnp.full_like(envs, 2)).obs[:, :30]),
                                  obs[120:].swapaxes(0, 1))


def test_trial_rings_keep_each_envs_latest_complete_trials_of_any_length_and_sample_only_those():
    E, L, N = 2, 4, 4
    K = varibad.slots_per_env(N, E)
    assert K == 3 and varibad.slots_per_env(5, E) == 4 and varibad.slots_per_env(1, E) == 2
    state = varibad.VAEState(None, None, varibad.empty_buffer(E, K, L, 1, 1, 2, True))
    for step in range(8):  # env 0 ends a trial every 2 steps, env 1 every 4
        done = jnp.array([step % 2 == 1, step % 4 == 3])
        state = varibad.record(state, jnp.full((E, 1), float(step)), jnp.zeros(E, jnp.int32), jnp.full(E, step * 1.0),
                               jnp.full((E, 1), step + 1.0), done)
    # env 0: steps 0-1 -> slot 0, 2-3 -> 1, 4-5 -> 2, 6-7 -> 0 (evicting 0-1), now writing slot 1 (evicting 2-3)
    # env 1: steps 0-3 -> slot 0, 4-7 -> 1, now writing slot 2
    buf = state.buffer
    np.testing.assert_array_equal(np.asarray(buf.current), [1, 2])
    np.testing.assert_array_equal(np.asarray(buf.position()), [0, 0])
    np.testing.assert_array_equal(np.asarray(buf.complete()), [[True, False, True], [True, True, False]])
    np.testing.assert_array_equal(np.asarray(buf.trials.reward[0, 0, :2]), [6, 7])
    np.testing.assert_array_equal(np.asarray(buf.trials.reward[0, 2, :2]), [4, 5])
    np.testing.assert_array_equal(np.asarray(buf.trials.reward[1, :2]), [[0, 1, 2, 3], [4, 5, 6, 7]])
    np.testing.assert_array_equal(np.asarray(buf.trials.next_obs[1, 0, :, 0]), [1, 2, 3, 4])
    # sampling draws the four complete trials, uniformly, each with its own valid mask
    drawn = varibad.sample_trials(buf, jax.random.PRNGKey(0), 4000)
    rewards = np.asarray(drawn.reward).astype(int)
    lengths = {(6, 7, 0, 0): 2, (4, 5, 0, 0): 2, (0, 1, 2, 3): 4, (4, 5, 6, 7): 4}  # the complete trials
    counts = {trial: 0 for trial in lengths}
    for r, valid in zip(rewards, np.asarray(drawn.valid), strict=True):
        counts[tuple(r)] += 1  # KeyError: an evicted or in-progress trial was drawn
        np.testing.assert_array_equal(valid, np.arange(L) < lengths[tuple(r)])
    assert all(850 < c < 1150 for c in counts.values()), counts


def test_buffer_keeps_each_state_once_and_gives_back_every_transition_exactly():
    """The buffer stores s_t only where it is not the previous s_{t+1} (trial and episode starts) and `records`
    rebuilds it: against a plain record of (s_t, a_t, r_t, s_{t+1}) over trials of 3 episodes of random
    lengths, rings wrapping, and episodes that end in the very state the next one starts from."""
    E, L, N, S = 3, 12, 3, 2
    rng = np.random.default_rng(0)
    K = varibad.slots_per_env(6, E)
    state = varibad.VAEState(None, None, varibad.empty_buffer(E, K, L, N, S, 2, True))
    plain = [[[]] for _ in range(E)]  # per env: its trials, each a list of (s, a, r, s')
    obs = rng.normal(size=(E, S)).astype(np.float32)
    episode, left = np.zeros(E, int), rng.integers(1, 5, E)  # episodes of 1-4 steps: trials of at most L
    record = jax.jit(varibad.record)
    for _ in range(60):
        action = rng.integers(0, 2, E)
        reward = rng.normal(size=E).astype(np.float32)
        nxt = rng.normal(size=(E, S)).astype(np.float32)
        left -= 1
        episode_done = left == 0
        done = episode_done & (episode == N - 1)
        reset = np.where(rng.uniform(size=(E, 1)) < 0.3, nxt, rng.normal(size=(E, S)).astype(np.float32))
        state = record(state, jnp.asarray(obs), jnp.asarray(action, jnp.int32), jnp.asarray(reward),
                       jnp.asarray(nxt), jnp.asarray(done))
        for e in range(E):
            plain[e][-1].append((obs[e].copy(), action[e], reward[e], nxt[e].copy()))
            if done[e]:
                plain[e].append([])
        obs = np.where(episode_done[:, None], reset, nxt)
        episode = np.where(done, 0, episode + episode_done)
        left = np.where(episode_done, rng.integers(1, 5, E), left)
    buf = state.buffer
    checked = 0
    for e in range(E):
        complete = plain[e][:-1][-(K - 1):]  # the ring keeps each env's latest K - 1 complete trials
        slots = [(int(buf.current[e]) - len(complete) + i) % K for i in range(len(complete))]
        for trial, k in zip(complete, slots, strict=True):
            held = buf.records(jnp.array([e]), jnp.array([k]))
            n = len(trial)
            assert int(buf.length[e, k]) == n and np.asarray(held.valid[0]).tolist() == [True] * n + [False] * (L - n)
            np.testing.assert_array_equal(np.asarray(held.obs[0, :n]), np.stack([x[0] for x in trial]))
            np.testing.assert_array_equal(np.asarray(held.action[0, :n]), [x[1] for x in trial])
            np.testing.assert_array_equal(np.asarray(held.reward[0, :n]), [x[2] for x in trial])
            np.testing.assert_array_equal(np.asarray(held.next_obs[0, :n]), np.stack([x[3] for x in trial]))
            checked += 1
    assert checked >= 2 * E
    assert buf.trials.start_obs.shape == (E, K, N, S) and not hasattr(buf.trials, "obs")


# --- the RL loss does not train the encoder ------------------------------------------------------


def test_ppo_loss_has_exactly_zero_gradient_wrt_vae_params_through_the_rollout(trainer, state0):
    state, _ = jax.jit(trainer.rollout)(state0)  # a trial in progress: latents are not just the prior

    def ppo_loss_of(vae_params):
        s = state._replace(encoder=state.encoder._replace(vae=state.encoder.vae._replace(params=vae_params)))
        s, rollout = trainer.rollout(s)
        traj, last_value = rollout.traj, rollout.last_value
        adv, returns = gae(traj.reward, traj.value, traj.done, last_value, CFG.gamma, CFG.gae_lambda)
        loss, _ = trainer.loss(s.params, s, traj, adv, returns)
        return loss, traj.latent

    grads, latents = jax.jit(jax.grad(ppo_loss_of, has_aux=True))(state.encoder.vae.params)
    assert all(np.all(np.asarray(g) == 0) for g in jax.tree.leaves(grads))
    # ... although the latents the loss sees do depend on the encoder
    moved = jax.tree.map(lambda x: x * 1.5 + 0.1, state.encoder.vae.params)
    assert not np.allclose(np.asarray(jax.jit(ppo_loss_of)(moved)[1]), np.asarray(latents))


def test_ppo_only_update_leaves_vae_unchanged_and_vae_steps_train_it(state0):
    state = state0
    two_updates = lambda cfg: jax.jit(make_train(cfg.replace(updates_per_chunk=2)).run_chunk)
    after, metrics = two_updates(CFG.replace(vae_updates=0))(state)
    assert int(after.encoder.vae.buffer.complete().sum()) == CFG.num_envs  # trials of 60 steps ended during update 2
    assert leaves_equal(after.encoder.vae.params, state.encoder.vae.params)
    assert not leaves_equal(after.params, state.params)
    assert float(metrics["vae_loss"]) == 0.0

    after, metrics = two_updates(CFG)(state)
    enc0, enc1 = state.encoder.vae.params["params"]["encoder"], after.encoder.vae.params["params"]["encoder"]
    assert not leaves_equal(enc0, enc1) and float(metrics["vae_loss"]) > 0
    assert set(METRIC_KEYS) <= set(metrics)


# --- learning -------------------------------------------------------------------------------------


def test_reward_reconstruction_falls_and_the_posterior_explains_the_trial_better_than_the_prior():
    cfg = CFG.replace(num_envs=16, num_steps=60, frames=16 * 60 * 48, updates_per_chunk=8, gru_size=32, latent_dim=5,
                      base_size="M", vae_buffer_trials=200, vae_batch_trials=16)
    trainer = make_train(cfg)
    state, metrics = jax.jit(trainer.train)(jax.random.PRNGKey(0))
    rec = np.asarray(metrics["vae_reconstruction"])  # per-trial sum over 61 x 60 decodes, per chunk
    # per decoded reward, under the mean of q_t: the prior (t = 0) vs the posterior after the whole trial
    vae, vae_state = vae_of(trainer), state.encoder.vae
    drawn = varibad.sample_trials(vae_state.buffer, jax.random.PRNGKey(5), 64)
    seq = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), drawn)
    mean, _ = vae.apply(vae_state.params, seq.action, seq.reward, seq.next_obs, method=VAE.posteriors)
    pred = vae.apply(vae_state.params, mean[:, None], seq.obs[None], seq.action[None], seq.next_obs[None],
                     method=VAE.decode)
    per_t = np.asarray(varibad.nll(cfg, True, pred, seq.reward[None], seq.next_obs[None]).mean((1, 2)))
    print("reconstruction per chunk", rec, "; per reward at t=0", per_t[0], "at t=L", per_t[-1])
    assert np.all(np.isfinite(rec)) and rec[-1] < 0.7 * rec[0]  # measured 998 -> 553
    assert per_t[-1] < 0.8 * per_t[0]  # measured 0.254 -> 0.159 (jax 0.10.2, 2-core CPU)


def test_varibad_trains_a_hypernetwork_policy():
    trainer = make_train(CFG.replace(architecture="hypernetwork", init="bias", lr=1e-4, frames=8 * 50 * 2))
    state, metrics = jax.jit(trainer.train)(jax.random.PRNGKey(0))
    assert all(np.all(np.isfinite(np.asarray(metrics[k]))) for k in METRIC_KEYS)
    assert float(metrics["vae_loss"][-1]) > 0  # the second update trained the VAE
    assert "heads" in str(jax.tree_util.tree_structure(state.params))
