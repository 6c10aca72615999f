"""Replay, trajectory queue, APF targets and shaping, and one DDPG update, each
checked against an independent reference (deque, heapq, numpy, hand-derived
gradients). No MJX here: these compile in seconds."""

from __future__ import annotations

import collections
import heapq

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from apfjax.core import apf, networks, replay
from apfjax import config
from apfjax.training import hparams
from apfjax.training.train import agent_spec
from apfjax.core import trajectory_queue as tq
from apfjax.agents import ddpg
from apfjax.core.networks import Potential

# ----------------------------------------------------------------------------- replay


def test_replay_is_fifo_over_the_most_recent_and_masked_adds_are_noops():
    cap, rng = 5, np.random.default_rng(0)
    buf = replay.init(cap, 2, 1)
    add = jax.jit(replay.add)
    ref = collections.deque(maxlen=cap)
    for i in range(13):
        mask = bool(rng.random() < 0.7)
        item = replay.Transition(
            jnp.full((2,), i, jnp.float32), jnp.full((1,), i, jnp.float32), jnp.float32(i),
            jnp.float32(-i), jnp.full((2,), i + 0.5, jnp.float32), jnp.float32(i % 2),
        )
        buf = add(buf, item, jnp.asarray(mask))
        if mask:
            ref.append(i)
        stored = np.asarray(replay.stored(buf, 2).env_reward)[: int(buf.size)]
        assert int(buf.size) == len(ref)
        assert sorted(stored.tolist()) == sorted(ref), f"step {i}"
        # the next write goes over the oldest entry
        if len(ref) == cap:
            assert stored[int(buf.ptr)] == ref[0]
    batch = replay.sample(buf, jax.random.PRNGKey(1), 256, 2)
    assert set(np.asarray(batch.env_reward).tolist()) <= set(ref)
    np.testing.assert_array_equal(np.asarray(batch.next_obs)[:, 0], np.asarray(batch.env_reward) + 0.5)


# ----------------------------------------------------------------------------- queue


def _heap_reference(returns, capacity):
    """Keep the top-K by return; a newcomer must beat the lowest strictly; among equal
    lowest returns the newest is evicted first. Returns [(return, id)] best first."""
    heap = []  # (return, -id): heap[0] is the lowest return, newest among ties
    for i, r in enumerate(returns):
        if len(heap) < capacity:
            heapq.heappush(heap, (r, -i))
        elif r > heap[0][0]:
            heapq.heapreplace(heap, (r, -i))
    return sorted(((r, -neg) for r, neg in heap), key=lambda x: (-x[0], x[1]))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_queue_keeps_top_k_sorted_like_heapq(seed):
    rng = np.random.default_rng(seed)
    capacity, horizon = 16, 5
    returns = np.round(rng.normal(size=120), 1).astype(np.float32)  # rounding makes ties
    q = tq.init(capacity, horizon, 3)
    insert = jax.jit(tq.insert)
    for i, r in enumerate(returns):
        states = jnp.full((horizon, 3), i, jnp.int32)
        q = insert(q, jnp.float32(r), states, jnp.int32(1 + i % horizon))
        ref = _heap_reference(returns[: i + 1].tolist(), capacity)
        n = int(q.count)
        assert n == len(ref)
        got = list(zip(np.asarray(q.returns)[:n].tolist(), np.asarray(q.states)[:n, 0, 0].tolist()))
        assert got == [(float(np.float32(r_)), j) for r_, j in ref], f"after insert {i}"
        assert np.all(np.diff(np.asarray(q.returns)[:n]) <= 0)
        np.testing.assert_array_equal(np.asarray(q.lengths)[:n], [1 + j % horizon for _, j in ref])


def _queue_with(returns):
    q = tq.init(8, 2, 3)
    for i, r in enumerate(returns):
        q = tq.insert(q, jnp.float32(r), jnp.full((2, 3), i, jnp.int32), jnp.int32(2))
    return q


def test_split_ties_at_the_threshold_count_as_good():
    q = _queue_with([3.0, 5.0, 1.0, 3.0, 4.0, 3.0])  # sorted: 5 4 3 3 3 1
    good, bad = tq.split(q, 0.5, "ties_good")  # top 3 → threshold 3 → every 3 is good
    np.testing.assert_array_equal(np.asarray(q.returns)[:6], [5, 4, 3, 3, 3, 1])
    np.testing.assert_array_equal(np.asarray(good), [1, 1, 1, 1, 1, 0, 0, 0])
    np.testing.assert_array_equal(np.asarray(bad), [0, 0, 0, 0, 0, 1, 0, 0])
    good, bad = tq.split(_queue_with([4.0, 3.0, 2.0, 1.0]), 0.5, "ties_good")
    np.testing.assert_array_equal(np.asarray(good)[:4], [1, 1, 0, 0])
    np.testing.assert_array_equal(np.asarray(bad)[:4], [0, 0, 1, 1])


def test_sampler_never_repeats_and_respects_good_and_bad():
    q = _queue_with([8.0, 7.0, 6.0, 5.0, 4.0, 3.0, 2.0, 1.0])
    good, bad = (np.asarray(m) for m in tq.split(q, 0.5))
    sample = jax.jit(lambda k: tq.sample(q, k, 3, 3, 0.5))
    for i in range(50):
        idx, valid, is_good = (np.asarray(x) for x in sample(jax.random.PRNGKey(i)))
        assert valid.all() and len(set(idx.tolist())) == 6
        assert good[idx[is_good]].all() and bad[idx[~is_good]].all()
    # asking for more than a group holds: the extra draws are flagged invalid, never repeated
    idx, valid, is_good = (np.asarray(x) for x in tq.sample(q, jax.random.PRNGKey(0), 6, 2, 0.5))
    assert valid[:6].sum() == 4 and good[idx[:6][valid[:6]]].all()
    assert len(set(idx[valid].tolist())) == valid.sum()
    assert not bool(tq.has_signal(_queue_with([2.0, 2.0, 2.0]), 2))
    assert bool(tq.has_signal(_queue_with([2.0, 2.0, 1.0]), 2))
    assert not bool(tq.has_signal(_queue_with([2.0, 1.0]), 3))


# ----------------------------------------------------------------------------- APF


def _numpy_apf_loss(phi, states, valid, is_good):
    cells = [tuple(s) for s, v in zip(states.tolist(), valid) if v]
    goods = [g for g, v in zip(is_good, valid) if v]
    counts = collections.defaultdict(lambda: [0, 0])
    for c, g in zip(cells, goods):
        counts[c][0 if g else 1] += 1
    errs = [(phi(np.asarray(c)) - (ng - nb) / (ng + nb)) ** 2 for c, (ng, nb) in counts.items()]
    return float(np.mean(errs)), {c: (ng - nb) / (ng + nb) for c, (ng, nb) in counts.items()}


@pytest.mark.parametrize("seed", range(4))
def test_apf_targets_and_loss_match_numpy(seed):
    rng = np.random.default_rng(seed)
    n = 300
    states = rng.integers(-2, 3, size=(n, 3)).astype(np.int32)  # few cells: many repeats
    valid = rng.random(n) < 0.8
    is_good = rng.random(n) < 0.5
    cells, target, weight, n_unique = apf.cell_targets(jnp.asarray(states), jnp.asarray(valid), jnp.asarray(is_good))
    net = Potential((8, 4))
    params = net.init(jax.random.PRNGKey(seed), jnp.zeros(3))
    phi = lambda z: float(net.apply(params, jnp.asarray(z, jnp.float32) * 0.1))  # noqa: E731
    ref_loss, ref_targets = _numpy_apf_loss(phi, states, valid, is_good)
    assert int(round(float(n_unique))) == len(ref_targets)
    cells, target, weight = np.asarray(cells), np.asarray(target), np.asarray(weight)
    for c, t, w in zip(cells, target, weight):
        if w > 0:
            assert t == pytest.approx(ref_targets[tuple(c)], abs=1e-6)
    loss = apf.loss_fn(params, net, jnp.asarray(cells), jnp.asarray(target), jnp.asarray(weight), n_unique, 0.1)
    assert float(loss) == pytest.approx(ref_loss, rel=1e-5)


def test_potential_state_floors_to_cells():
    obs = jnp.asarray([[0.19, -0.01, 1.0, 9.0, 9.0, 9.0], [-0.25, 0.3, 0.0999, 0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(np.asarray(apf.potential_state(obs, 3, 0.1)), [[1, -1, 10], [-3, 3, 0]])
    np.testing.assert_array_equal(np.asarray(apf.potential_state(obs, 6, 0.5))[0], [0, -1, 2, 18, 18, 18])


def test_shaping_is_gamma_phi_next_minus_phi():
    net = Potential((16, 8))
    params = net.init(jax.random.PRNGKey(3), jnp.zeros(3))
    z, z_next = jnp.asarray([[1, 2, 3], [0, 0, 0]]), jnp.asarray([[1, 2, 4], [5, -1, 2]])
    phi = lambda c: np.asarray(net.apply(params, np.asarray(c, np.float32) * 0.1))  # noqa: E731
    for gamma_f in (1.0, 0.99):
        got = np.asarray(apf.shaping(net, params, z, z_next, gamma_f, 0.1))
        np.testing.assert_allclose(got, gamma_f * phi(z_next) - phi(z), rtol=1e-6, atol=1e-7)


# ----------------------------------------------------------------------------- DDPG


def _mlp(p, x):
    """numpy one-hidden-layer ReLU MLP on our layout (each layer's W = [kernel; bias;
    zero rows up to a multiple of 8]); returns the output and the hidden pre-activation."""
    w0, w1 = p["Affine_0"]["w"], p["Affine_1"]["w"]
    n0, n1 = x.shape[1], w0.shape[1]
    pre = x @ w0[:n0] + w0[n0]
    return np.maximum(pre, 0) @ w1[:n1] + w1[n1], pre


def _mlp_backward(p, x, pre, dout):
    """Gradients of sum(dout * out) w.r.t. params and input (zero on the pad rows)."""
    w0, w1 = p["Affine_0"]["w"], p["Affine_1"]["w"]
    n0, n1 = x.shape[1], w0.shape[1]
    h = np.maximum(pre, 0)
    dpre = (dout @ w1[:n1].T) * (pre > 0)
    pad = lambda g, w: np.vstack([g, np.zeros((w.shape[0] - g.shape[0], w.shape[1]))])  # noqa: E731
    grads = {
        "Affine_0": {"w": pad(np.vstack([x.T @ dpre, dpre.sum(0)]), w0)},
        "Affine_1": {"w": pad(np.vstack([h.T @ dout, dout.sum(0)]), w1)},
    }
    return grads, dpre @ w0[:n0].T


def _adam_first_step(p, g, lr, b1=0.9, b2=0.999, eps=1e-8):
    m, v = (1 - b1) * g, (1 - b2) * g**2
    return p - lr * (m / (1 - b1)) / (np.sqrt(v / (1 - b2)) + eps)


def _tree(f, *trees):
    return jax.tree.map(f, *trees)


def test_one_ddpg_update_matches_hand_computed_reference():
    cfg = config.Config().replace(**{"agent.actor_hidden": [5], "agent.critic_hidden": [4], "agent.tau": 0.1})
    obs_size, act_size, batch_size = 3, 2, 6
    agent = ddpg.make(agent_spec(cfg), obs_size, act_size)
    hp = hparams.of(cfg)
    state = agent.init(jax.random.PRNGKey(0), hp)
    # distinct targets so that the target networks matter
    state = state._replace(
        target_actor=_tree(lambda x: x * 0.5, state.target_actor),
        target_critic=_tree(lambda x: x + 0.05, state.target_critic),
    )
    rng = np.random.default_rng(0)
    batch = replay.Transition(
        obs=rng.normal(size=(batch_size, obs_size)).astype(np.float32),
        action=rng.uniform(-1, 1, (batch_size, act_size)).astype(np.float32),
        env_reward=np.zeros(batch_size, np.float32),
        reward=rng.normal(size=batch_size).astype(np.float32),
        next_obs=rng.normal(size=(batch_size, obs_size)).astype(np.float32),
        terminal=np.asarray([0, 1, 0, 0, 1, 0], np.float32),
    )
    with jax.default_matmul_precision("highest"):
        new, info = jax.jit(agent.update)(state, jax.tree.map(jnp.asarray, batch), hp)

    P = lambda t: jax.tree.map(lambda x: np.asarray(x, np.float64), t["params"]["MLP_0"])  # noqa: E731
    actor, critic, t_actor, t_critic = P(state.actor), P(state.critic), P(state.target_actor), P(state.target_critic)
    b = jax.tree.map(lambda x: np.asarray(x, np.float64), batch)
    gamma, tau = cfg.agent.gamma, cfg.agent.tau

    # critic: y = r + γ (1 − d) Q̂(s', μ̂(s'))
    next_a = np.tanh(_mlp(t_actor, b.next_obs)[0])
    q_next = _mlp(t_critic, np.concatenate([b.next_obs, next_a], 1))[0][:, 0]
    y = b.reward + gamma * (1 - b.terminal) * q_next
    x = np.concatenate([b.obs, b.action], 1)
    q, pre = _mlp(critic, x)
    loss = np.mean((q[:, 0] - y) ** 2)
    g_critic, _ = _mlp_backward(critic, x, pre, (2 * (q[:, 0] - y) / batch_size)[:, None])
    critic_new = _tree(lambda p, g: _adam_first_step(p, g, cfg.agent.critic_lr), critic, g_critic)

    # actor: maximise Q_new(s, μ(s))
    out, a_pre = _mlp(actor, b.obs)
    a = np.tanh(out)
    xa = np.concatenate([b.obs, a], 1)
    qa, c_pre = _mlp(critic_new, xa)
    _, dx = _mlp_backward(critic_new, xa, c_pre, np.full((batch_size, 1), -1.0 / batch_size))
    d_out = dx[:, obs_size:] * (1 - a**2)
    g_actor, _ = _mlp_backward(actor, b.obs, a_pre, d_out)
    actor_new = _tree(lambda p, g: _adam_first_step(p, g, cfg.agent.actor_lr), actor, g_actor)

    close = lambda got, want: np.testing.assert_allclose(np.asarray(got), want, rtol=2e-4, atol=2e-6)  # noqa: E731
    assert float(info["critic_loss"]) == pytest.approx(loss, rel=1e-5)
    assert float(info["actor_loss"]) == pytest.approx(-qa.mean(), rel=1e-4, abs=1e-6)
    jax.tree.map(close, P(new.critic), critic_new)
    jax.tree.map(close, P(new.actor), actor_new)
    jax.tree.map(close, P(new.target_critic), _tree(lambda t, p: (1 - tau) * t + tau * p, t_critic, critic_new))
    jax.tree.map(close, P(new.target_actor), _tree(lambda t, p: (1 - tau) * t + tau * p, t_actor, actor_new))
    # the GEMM-alignment rows (networks.padded_rows) start and stay exactly zero
    inputs = {"actor": (obs_size, 5), "critic": (obs_size + act_size, 4)}
    # (the target critic's pad rows were made non-zero above, on purpose for the targets)
    for name, params in [("actor", new.actor), ("critic", new.critic), ("actor", new.target_actor)]:
        for n_in, layer in zip(inputs[name], params["params"]["MLP_0"].values()):
            w = np.asarray(layer["w"])
            assert w.shape[0] == networks.padded_rows(n_in) == 8
            assert np.any(w[n_in]) and not np.any(w[n_in + 1:]), "bias row trained, pad rows exactly zero"


def test_padded_product_equals_sliced_product(monkeypatch):
    """What a GPU computes ([x, 1, 0...] @ W) against what the CPU computes
    ([x, 1] @ W[:in + 1]), forward and gradient, on the same parameters."""
    net = networks.MLP((12,), 3)
    x = jax.random.normal(jax.random.PRNGKey(1), (5, 9))
    params = net.init(jax.random.PRNGKey(0), x)
    layers = params["params"]
    for name, n_in in (("Affine_0", 9), ("Affine_1", 12)):  # a non-zero bias row, zero pad rows
        w = layers[name]["w"]
        assert w.shape[0] == networks.padded_rows(n_in) == 16
        layers[name]["w"] = w.at[n_in].set(0.1).at[n_in + 1:].set(0.0)

    def loss(p):
        return jnp.sum(jnp.sin(net.apply(p, x)))

    with jax.default_matmul_precision("highest"):
        sliced = jax.value_and_grad(loss)(params)
        monkeypatch.setattr(networks, "_padded_product", lambda: True)
        padded = jax.value_and_grad(loss)(params)
    jax.tree.map(lambda a, b: np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-6),
                 sliced, padded)


def test_exploration_modes():
    cfg = config.Config().replace(**{"agent.actor_hidden": [8], "agent.epsilon": 0.3})
    hp = hparams.of(cfg)
    agent = ddpg.make(agent_spec(cfg), 6, 3)
    state = agent.init(jax.random.PRNGKey(0), hp)
    obs = jnp.ones(6)
    greedy = np.asarray(agent.act(state, obs, jax.random.PRNGKey(0), hp, False))
    acts = np.asarray(jax.vmap(lambda k: agent.act(state, obs, k, hp, True))(jax.random.split(jax.random.PRNGKey(1), 4000)))
    is_greedy = np.all(np.isclose(acts, greedy, atol=1e-6), axis=1)
    assert abs((1 - is_greedy.mean()) - 0.3) < 0.03 and np.abs(acts).max() <= 1.0
    gauss = config.Config().replace(**{"agent.actor_hidden": [8], "agent.exploration": "gaussian", "agent.noise_sigma": 0.2})
    hp_g = hparams.of(gauss)
    agent_g = ddpg.make(agent_spec(gauss), 6, 3)
    acts = np.asarray(jax.vmap(lambda k: agent_g.act(state, obs, k, hp_g, True))(jax.random.split(jax.random.PRNGKey(2), 4000)))
    inside = np.abs(acts) < 0.999
    noise = (acts - greedy)[inside]
    assert abs(noise.std() - 0.2) < 0.02 and np.abs(acts).max() <= 1.0


# ----------------------------------------------------------------------------- TD3 and SAC


class _NumpyAdam:
    """optax.adam on a pytree of float64 arrays (bias-corrected, eps outside the root)."""

    def __init__(self, params, lr, b1=0.9, b2=0.999, eps=1e-8):
        self.m = _tree(np.zeros_like, params)
        self.v = _tree(np.zeros_like, params)
        self.t, self.lr, self.b1, self.b2, self.eps = 0, lr, b1, b2, eps

    def step(self, params, grads):
        self.t += 1
        b1, b2, t = self.b1, self.b2, self.t
        self.m = _tree(lambda m, g: b1 * m + (1 - b1) * g, self.m, grads)
        self.v = _tree(lambda v, g: b2 * v + (1 - b2) * g**2, self.v, grads)
        return _tree(lambda p, m, v: p - self.lr * (m / (1 - b1**t)) / (np.sqrt(v / (1 - b2**t)) + self.eps),
                     params, self.m, self.v)


def _two_updates(agent, state, hp, seed, first_key, batch_size, obs_size, act_size):
    """Two jitted updates in float32-exact matmuls on random batches from ``seed``, with
    keys PRNGKey(first_key) and PRNGKey(first_key + 1). Returns (the jitted update,
    batches, keys, (state, info) after the first, (state, info) after the second)."""
    rng = np.random.default_rng(seed)
    batches = [_batch(rng, batch_size, obs_size, act_size) for _ in range(2)]
    keys = [jax.random.PRNGKey(first_key), jax.random.PRNGKey(first_key + 1)]
    update = jax.jit(agent.update)
    with jax.default_matmul_precision("highest"):
        first = update(state, jax.tree.map(jnp.asarray, batches[0]), hp, True, keys[0])
        second = update(first[0], jax.tree.map(jnp.asarray, batches[1]), hp, True, keys[1])
    return update, batches, keys, first, second


def _batch(rng, batch_size, obs_size, act_size):
    return replay.Transition(
        obs=rng.normal(size=(batch_size, obs_size)).astype(np.float32),
        action=rng.uniform(-1, 1, (batch_size, act_size)).astype(np.float32),
        env_reward=np.zeros(batch_size, np.float32),
        reward=rng.normal(size=batch_size).astype(np.float32),
        next_obs=rng.normal(size=(batch_size, obs_size)).astype(np.float32),
        terminal=(rng.random(batch_size) < 0.3).astype(np.float32),
    )


def _np(t):
    """Flax params -> the float64 numpy tree of their MLP (tuples of them kept)."""
    if isinstance(t, tuple):
        return tuple(_np(x) for x in t)
    return jax.tree.map(lambda x: np.asarray(x, np.float64), t["params"]["MLP_0"])


def _close(got, want):
    jax.tree.map(lambda a, b: np.testing.assert_allclose(np.asarray(a), b, rtol=2e-4, atol=2e-6), got, want)


def _critic_step(critics, adam, x, y, batch_size):
    """MSE(Q1) + MSE(Q2) regression on y: (new critics, mean of the two MSEs)."""
    grads, mses = [], []
    for p in critics:
        q, pre = _mlp(p, x)
        mses.append(np.mean((q[:, 0] - y) ** 2))
        grads.append(_mlp_backward(p, x, pre, (2 * (q[:, 0] - y) / batch_size)[:, None])[0])
    return adam.step(critics, tuple(grads)), float(np.mean(mses))


def _dq_da(critic, obs, action, weight):
    """Q (B,) of one critic and d(sum weight·Q)/d action (B, A)."""
    x = np.concatenate([obs, action], 1)
    q, pre = _mlp(critic, x)
    _, dx = _mlp_backward(critic, x, pre, weight[:, None])
    return q[:, 0], dx[:, obs.shape[1]:]


def test_two_td3_updates_match_hand_computed_reference_with_the_delayed_actor_step():
    """Update 1 moves only the critics (1 % 2 != 0); update 2 moves the critics, then
    the actor under the new Q1, then every target. Target noise and the action clip
    both bite (σ̃ = 0.6 clipped to ±0.3; targets pushed towards ±1)."""
    from apfjax.agents import td3

    cfg = config.Config().replace(**{
        "agent.algorithm": "td3", "agent.actor_hidden": [5], "agent.critic_hidden": [4], "agent.tau": 0.1,
        "td3.target_noise": 0.6, "td3.noise_clip": 0.3, "td3.policy_delay": 2,
    })
    obs_size, act_size, batch_size = 3, 2, 6
    agent, hp = td3.make(agent_spec(cfg), obs_size, act_size), hparams.of(cfg)
    state = agent.init(jax.random.PRNGKey(0), hp)
    state = state._replace(
        target_actor=_tree(lambda x: x * 3.0, state.target_actor),
        target_critics=(_tree(lambda x: x + 0.05, state.target_critics[0]),
                        _tree(lambda x: x - 0.05, state.target_critics[1])),
    )
    assert not np.allclose(_np(state.critics[0])["Affine_0"]["w"], _np(state.critics[1])["Affine_0"]["w"])
    update, batches, keys, (s1, info1), (s2, info2) = _two_updates(
        agent, state, hp, 0, 10, batch_size, obs_size, act_size)

    a, tau, gamma = cfg.agent, cfg.agent.tau, cfg.agent.gamma
    actor, critics = _np(state.actor), _np(state.critics)
    t_actor, t_critics = _np(state.target_actor), _np(state.target_critics)
    adam_c, adam_a = _NumpyAdam(critics, a.critic_lr), _NumpyAdam(actor, a.actor_lr)
    clipped = []
    for i, (batch, key) in enumerate(zip(batches, keys)):
        b = jax.tree.map(lambda x: np.asarray(x, np.float64), batch)
        eps = np.asarray(jax.random.normal(key, (batch_size, act_size)), np.float64) * 0.6
        clipped.append(np.mean(np.abs(eps) > 0.3))
        smoothed = np.tanh(_mlp(t_actor, b.next_obs)[0]) + np.clip(eps, -0.3, 0.3)
        clipped.append(np.mean(np.abs(smoothed) > 1))
        x_next = np.concatenate([b.next_obs, np.clip(smoothed, -1, 1)], 1)
        q_next = np.minimum(*(_mlp(p, x_next)[0][:, 0] for p in t_critics))
        y = b.reward + gamma * (1 - b.terminal) * q_next
        critics, c_loss = _critic_step(critics, adam_c, np.concatenate([b.obs, b.action], 1), y, batch_size)
        # actor: minimise −mean Q1_new(s, μ(s))
        out, a_pre = _mlp(actor, b.obs)
        act = np.tanh(out)
        q1, dq = _dq_da(critics[0], b.obs, act, np.full(batch_size, -1.0 / batch_size))
        info = (info1, info2)[i]
        assert float(info["critic_loss"]) == pytest.approx(c_loss, rel=1e-5)
        assert float(info["actor_loss"]) == pytest.approx(-q1.mean(), rel=1e-4, abs=1e-6)
        assert float(info["actor_step"]) == float(i == 1)
        if i == 1:
            g_actor, _ = _mlp_backward(actor, b.obs, a_pre, dq * (1 - act**2))
            actor = adam_a.step(actor, g_actor)
            t_actor = _tree(lambda t, p: (1 - tau) * t + tau * p, t_actor, actor)
            t_critics = _tree(lambda t, p: (1 - tau) * t + tau * p, t_critics, critics)
        got = (s1, s2)[i]
        _close(_np(got.critics), critics)
        _close(_np(got.actor), actor)
        _close(_np(got.target_actor), t_actor)
        _close(_np(got.target_critics), t_critics)
        assert int(got.updates) == i + 1
    assert min(clipped) > 0, "the noise clip and the action clip must both be exercised"
    # the critic-only step leaves the actor, its optimizer and the targets bitwise as they were
    for field in ("actor", "actor_opt", "target_actor", "target_critics"):
        for x, y in zip(jax.tree.leaves(getattr(s1, field)), jax.tree.leaves(getattr(state, field))):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=field)
    held, _ = update(state, jax.tree.map(jnp.asarray, batches[0]), hp, False, keys[0])
    for x, y in zip(jax.tree.leaves(held), jax.tree.leaves(state)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def _np_squashed_log_prob(u, mean, log_std):
    from scipy.stats import norm

    return np.sum(norm.logpdf(u, mean, np.exp(log_std)) - np.log(1 - np.tanh(u) ** 2), axis=-1)


def test_sac_log_probability_is_the_squashed_gaussian():
    from apfjax.agents import sac

    rng = np.random.default_rng(0)
    mean = rng.normal(size=(200, 3)) * 2
    log_std = rng.uniform(-3, 1, (200, 3))
    u = mean + np.exp(log_std) * rng.normal(size=(200, 3))
    u[:5] = [[6.0, -7.0, 8.5]] * 5  # far out on the tanh tails
    got = np.asarray(sac.squashed_log_prob(*(jnp.asarray(x, jnp.float32) for x in (u, mean, log_std))))
    np.testing.assert_allclose(got, _np_squashed_log_prob(u, mean, log_std), rtol=1e-5, atol=1e-4)
    # sample: a = tanh(mean + σ ε) with ε = normal(rng), and its log π
    key = jax.random.PRNGKey(3)
    m, ls = jnp.asarray(mean[:8], jnp.float32), jnp.asarray(log_std[:8], jnp.float32)
    action, logp = sac.sample(m, ls, key)
    u_ref = mean[:8] + np.exp(log_std[:8]) * np.asarray(jax.random.normal(key, (8, 3)), np.float64)
    np.testing.assert_allclose(np.asarray(action), np.tanh(u_ref), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(logp), _np_squashed_log_prob(u_ref, mean[:8], log_std[:8]), rtol=1e-5, atol=1e-4)
    # a density over actions in (-1, 1): it integrates to one (1-D, trapezoid in a)
    a = np.linspace(-1 + 1e-9, 1 - 1e-9, 400_001)
    dens = np.exp(np.asarray(sac.squashed_log_prob(jnp.asarray(np.arctanh(a)[:, None]), jnp.float32(0.3)[None],
                                                   jnp.float32(np.log(0.5))[None]), np.float64))
    assert np.trapezoid(dens, a) == pytest.approx(1.0, abs=1e-4)


def test_two_sac_updates_match_hand_computed_reference_with_the_temperature_loss():
    """Critics on y = r + γ (1 − d)(min Q̂(s', a') − α log π(a'|s')), the actor on
    α log π − min Q_new, then log α on α (H − H̄), then the critic targets; twice, so
    Adam's second step (which sees gradient magnitudes) is checked too. The log σ
    clip bites ([-0.3, 0.3])."""
    from apfjax.agents import sac

    cfg = config.Config().replace(**{
        "agent.algorithm": "sac", "agent.actor_hidden": [5], "agent.critic_hidden": [4], "agent.tau": 0.1,
        "agent.actor_lr": 0.01, "agent.critic_lr": 0.02, "sac.init_temperature": 0.5, "sac.temperature_lr": 0.05,
        "sac.target_entropy": -1.0, "sac.log_std_min": -0.3, "sac.log_std_max": 0.3,
    })
    obs_size, act_size, batch_size = 3, 2, 6
    agent, hp = sac.make(agent_spec(cfg), obs_size, act_size), hparams.of(cfg)
    state = agent.init(jax.random.PRNGKey(1), hp)
    state = state._replace(target_critics=(_tree(lambda x: x + 0.05, state.target_critics[0]),
                                           _tree(lambda x: x - 0.05, state.target_critics[1])))
    assert float(jnp.exp(state.log_alpha)) == pytest.approx(0.5)
    update, batches, keys, (s1, info1), (s2, info2) = _two_updates(
        agent, state, hp, 1, 20, batch_size, obs_size, act_size)

    a, tau, gamma = cfg.agent, cfg.agent.tau, cfg.agent.gamma
    actor, critics, t_critics = _np(state.actor), _np(state.critics), _np(state.target_critics)
    log_alpha = np.log(0.5)
    adam_c, adam_a, adam_t = _NumpyAdam(critics, a.critic_lr), _NumpyAdam(actor, a.actor_lr), _NumpyAdam(log_alpha, 0.05)
    target_entropy = -1.0 * act_size
    clip_hits = []

    def policy(obs, eps):
        out, pre = _mlp(actor, obs)
        mean, raw = out[:, :act_size], out[:, act_size:]
        log_std = np.clip(raw, -0.3, 0.3)
        clip_hits.append(np.mean(raw != log_std))
        u = mean + np.exp(log_std) * eps
        return u, mean, log_std, raw, pre

    for i, (batch, key) in enumerate(zip(batches, keys)):
        b = jax.tree.map(lambda x: np.asarray(x, np.float64), batch)
        k_next, k_pi = jax.random.split(key)
        eps_next, eps_pi = (np.asarray(jax.random.normal(k, (batch_size, act_size)), np.float64) for k in (k_next, k_pi))
        alpha = np.exp(log_alpha)
        # critics
        u, mean, log_std, _, _ = policy(b.next_obs, eps_next)
        x_next = np.concatenate([b.next_obs, np.tanh(u)], 1)
        v_next = np.minimum(*(_mlp(p, x_next)[0][:, 0] for p in t_critics)) - alpha * _np_squashed_log_prob(u, mean, log_std)
        y = b.reward + gamma * (1 - b.terminal) * v_next
        critics, c_loss = _critic_step(critics, adam_c, np.concatenate([b.obs, b.action], 1), y, batch_size)
        # actor: L = mean(α log π(a|s) − min_i Q_i(s, a)), a = tanh(u), u = m + σ ε
        u, mean, log_std, raw, pre = policy(b.obs, eps_pi)
        act = np.tanh(u)
        logp = _np_squashed_log_prob(u, mean, log_std)
        (q1, dq1), (q2, dq2) = (_dq_da(p, b.obs, act, np.full(batch_size, -1.0 / batch_size)) for p in critics)
        loss = np.mean(alpha * logp - np.minimum(q1, q2))
        dl_da = np.where((q1 <= q2)[:, None], dq1, dq2)
        dl_du = dl_da * (1 - act**2) + (alpha / batch_size) * 2 * act  # d/du −log(1 − tanh²u) = 2 tanh u
        dl_dlogstd = (dl_du * np.exp(log_std) * eps_pi - alpha / batch_size) * (raw == log_std)
        g_actor, _ = _mlp_backward(actor, b.obs, pre, np.concatenate([dl_du, dl_dlogstd], 1))
        actor = adam_a.step(actor, g_actor)
        # temperature: J = α (H − H̄), differentiated in log α
        entropy = -logp.mean()
        t_loss = alpha * (entropy - target_entropy)
        log_alpha = adam_t.step(log_alpha, t_loss)
        t_critics = _tree(lambda t, p: (1 - tau) * t + tau * p, t_critics, critics)

        info, got = (info1, info2)[i], (s1, s2)[i]
        assert float(info["critic_loss"]) == pytest.approx(c_loss, rel=1e-5)
        assert float(info["actor_loss"]) == pytest.approx(loss, rel=1e-4, abs=1e-6)
        assert float(info["entropy"]) == pytest.approx(entropy, rel=1e-5, abs=1e-6)
        assert float(info["temperature"]) == pytest.approx(alpha, rel=1e-6)
        assert float(info["temperature_loss"]) == pytest.approx(t_loss, rel=1e-5, abs=1e-6)
        _close(_np(got.critics), critics)
        _close(_np(got.actor), actor)
        _close(_np(got.target_critics), t_critics)
        assert float(got.log_alpha) == pytest.approx(log_alpha, rel=1e-5, abs=1e-7)
    assert 0 < min(clip_hits) and max(clip_hits) < 1, "the log σ clip must bite on some entries only"
    held, _ = update(state, jax.tree.map(jnp.asarray, batches[0]), hp, False, keys[0])
    for x, y in zip(jax.tree.leaves(held), jax.tree.leaves(state)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_sac_acts_greedy_as_tanh_mean_and_explores_by_sampling():
    from apfjax.agents import sac

    cfg = config.Config().replace(**{"agent.algorithm": "sac", "agent.actor_hidden": [8]})
    agent, hp = sac.make(agent_spec(cfg), 6, 3), hparams.of(cfg)
    state = agent.init(jax.random.PRNGKey(0), hp)
    obs = jnp.ones(6)
    mean, log_std = sac.GaussianActor((8,), 3, -20.0, 2.0).apply(state.actor, obs)
    np.testing.assert_allclose(np.asarray(agent.act(state, obs, jax.random.PRNGKey(0), hp, False)), np.tanh(mean), rtol=1e-6)
    acts = np.asarray(jax.vmap(lambda k: agent.act(state, obs, k, hp, True))(jax.random.split(jax.random.PRNGKey(1), 4000)))
    u = np.arctanh(np.clip(acts, -1 + 1e-7, 1 - 1e-7))
    np.testing.assert_allclose(u.mean(0), mean, atol=4 * np.exp(log_std).max() / np.sqrt(4000))
    np.testing.assert_allclose(u.std(0), np.exp(log_std), rtol=0.05)
