"""The switches between today's behaviour and the authors' code (good / bad split,
warm-up boundary, Adam form, replay sampling), each against an independent
reference: a Python model of the authors' sampler, the boundary by hand, Keras's
Adam formula in numpy, and counting / chi-square over many draws."""

from __future__ import annotations

import itertools
import math
import os

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from scipy import stats

from apfjax import apf, config, optim, replay
from apfjax import trajectory_queue as tq

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _queue_with(returns, capacity=None):
    q = tq.init(capacity or len(returns) + 2, 2, 3)
    for i, r in enumerate(returns):
        q = tq.insert(q, jnp.float32(r), jnp.full((2, 3), i, jnp.int32), jnp.int32(2))
    return q


# ----------------------------------------------------------------------------- split


def _authors_sampler_model(returns_desc, good_fraction):
    """The authors' rule over a queue's returns (sorted high to low), in plain Python:
    the good group is exactly the top ceil(f · count) entries, the bad group the rest,
    and a drawn bad entry whose return equals the last good one's is labelled good.
    Returns (good indices, bad indices, label(i) for a drawn bad index i)."""
    count = len(returns_desc)
    n_good = min(max(math.ceil(count * good_fraction), 1), count)
    threshold = returns_desc[n_good - 1]
    good = set(range(n_good))
    bad = set(range(n_good, count))
    return good, bad, (lambda i: returns_desc[i] == threshold)


@pytest.mark.parametrize("returns,fraction", [
    ([5.0, 4.0, 3.0, 3.0, 3.0, 1.0, 3.0], 0.5),   # ties straddle the cut
    ([2.0, 2.0, 2.0, 2.0, 1.0, 1.0], 0.25),       # the whole top is one tie
    ([6.0, 5.0, 4.0, 3.0, 2.0, 1.0], 0.5),        # no ties: nothing relabelled
])
def test_exact_relabel_split_matches_a_python_model_of_the_authors_sampler(returns, fraction):
    q = _queue_with(returns)
    rets = sorted(returns, reverse=True)
    good_set, bad_set, label = _authors_sampler_model(rets, fraction)
    good, bad = (np.flatnonzero(np.asarray(m)).tolist() for m in tq.split(q, fraction, "exact_relabel"))
    assert set(good) == good_set and set(bad) == bad_set
    n_good, n_bad = 2, 2
    sample = jax.jit(jax.vmap(lambda k: tq.sample(q, k, n_good, n_bad, fraction, "exact_relabel")))
    idx, valid, is_good = (np.asarray(x) for x in sample(jax.random.split(jax.random.PRNGKey(0), 300)))
    seen_bad = set()
    for row_idx, row_valid, row_good in zip(idx, valid, is_good):
        g_idx, b_idx = row_idx[:n_good], row_idx[n_good:]
        g_ok, b_ok = row_valid[:n_good], row_valid[n_good:]
        assert g_ok.sum() == min(n_good, len(good_set)) and b_ok.sum() == min(n_bad, len(bad_set))
        assert set(g_idx[g_ok]) <= good_set and len(set(g_idx[g_ok])) == g_ok.sum()
        assert set(b_idx[b_ok]) <= bad_set and len(set(b_idx[b_ok])) == b_ok.sum()
        assert row_good[:n_good].all()
        assert [bool(x) for x in row_good[n_good:][b_ok]] == [label(i) for i in b_idx[b_ok]]
        seen_bad |= set(b_idx[b_ok].tolist())
    assert seen_bad == bad_set  # tied entries below the cut are drawn from the bad group
    # today's rule on the same queue: ties with the threshold are in the good group
    tg, _ = tq.split(q, fraction, "ties_good")
    threshold = rets[len(good_set) - 1]
    assert np.flatnonzero(np.asarray(tg)).tolist() == [i for i, r in enumerate(rets) if r >= threshold]


def test_relabelled_draws_count_as_good_occurrences():
    q = _queue_with([5.0, 3.0, 3.0, 1.0])  # top half: 5, 3; the second 3 is bad but relabelled
    idx, valid, is_good = tq.sample(q, jax.random.PRNGKey(1), 2, 2, 0.5, "exact_relabel")
    _, occ_valid, occ_good = apf.gather_sample(q, idx, valid, is_good)
    rets = np.asarray(q.returns)[np.asarray(idx)]
    expect = np.repeat(rets >= 3.0, 2)  # 2 states per entry
    np.testing.assert_array_equal(np.asarray(occ_good)[np.asarray(occ_valid)], expect[np.asarray(occ_valid)])


# ----------------------------------------------------------------------------- warm-up


@pytest.mark.parametrize("rule,on_at_100,on_at_101", [("at_least", True, True), ("more_than", False, True)])
def test_warmup_boundary_at_100_and_101_updates(rule, on_at_100, on_at_101):
    f = jax.jit(lambda u, w: apf.warmed_up(u, w, rule))
    w = jnp.int32(100)
    assert bool(f(jnp.int32(99), w)) is False
    assert bool(f(jnp.int32(100), w)) is on_at_100
    assert bool(f(jnp.int32(101), w)) is on_at_101
    # per run, as in a batch with different warm-ups
    got = np.asarray(jax.vmap(f)(jnp.array([100, 100, 101]), jnp.array([100, 99, 101])))
    ref = [u >= w if rule == "at_least" else u > w for u, w in [(100, 100), (100, 99), (101, 101)]]
    np.testing.assert_array_equal(got, ref)


# ----------------------------------------------------------------------------- Adam


def _keras_adam_numpy(params, grads_seq, lr, b1=0.9, b2=0.999, eps=1e-7):
    """Keras's Adam, written out: lr_t = lr √(1 − β2^t)/(1 − β1^t), θ -= lr_t m/(√v + ε)."""
    theta = {k: v.astype(np.float64) for k, v in params.items()}
    m = {k: np.zeros_like(v) for k, v in theta.items()}
    v = {k: np.zeros_like(x) for k, x in theta.items()}
    for t, grads in enumerate(grads_seq, start=1):
        lr_t = lr * np.sqrt(1 - b2**t) / (1 - b1**t)
        for k in theta:
            g = grads[k].astype(np.float64)
            m[k] = b1 * m[k] + (1 - b1) * g
            v[k] = b2 * v[k] + (1 - b2) * g * g
            theta[k] = theta[k] - lr_t * m[k] / (np.sqrt(v[k]) + eps)
    return theta


def test_keras_adam_steps_match_keras_formula_by_hand():
    rng = np.random.default_rng(0)
    params = {"w": rng.normal(size=(3, 2)).astype(np.float32), "b": rng.normal(size=(2,)).astype(np.float32)}
    # small gradients, so that where ε enters (before or after the bias correction) shows
    grads_seq = [{k: (1e-6 * rng.normal(size=v.shape)).astype(np.float32) for k, v in params.items()}
                 for _ in range(3)]
    lr = 0.01
    ref = _keras_adam_numpy(params, grads_seq, lr)

    def run(form):
        tx = optim.make_optimizer(form)
        p = jax.tree.map(jnp.asarray, params)
        state = optim.init_with_lr(tx, p, lr)
        step = jax.jit(lambda g, s, p: tx.update(g, s, p))
        for g in grads_seq:
            upd, state = step(jax.tree.map(jnp.asarray, g), state, p)
            p = optax.apply_updates(p, upd)
        return p

    keras, plain = run("keras"), run("optax")
    for k in params:
        # compare the steps taken (θ − θ0), float32 against float64
        np.testing.assert_allclose(np.asarray(keras[k]) - params[k], ref[k] - params[k], rtol=1e-3, atol=1e-8)
        # optax's form takes visibly different steps here, so the check above can fail
        assert np.max(np.abs((np.asarray(plain[k]) - params[k]) - (ref[k] - params[k]))) > 1e-4


# ----------------------------------------------------------------------------- replay


def _indexed_buffer(capacity, size, obs=2, act=1):
    rows = np.zeros((capacity, replay.row_width(obs, act)), np.float32)
    rows[:, 0] = np.arange(capacity)  # obs[0] names the slot
    return replay.Replay(jnp.asarray(rows), jnp.int32(size % capacity), jnp.int32(size))


def _draw_slots(buffer, batch, n_draws, seed=0):
    f = jax.jit(jax.vmap(lambda k: replay.sample(buffer, k, batch, 2, "without_replacement").obs[:, 0]))
    return np.asarray(f(jax.random.split(jax.random.PRNGKey(seed), n_draws))).astype(int)


def test_replay_without_replacement_never_repeats_nor_reads_unfilled_slots_and_is_uniform():
    buffer = _indexed_buffer(capacity=50, size=20)
    slots = _draw_slots(buffer, batch=8, n_draws=4000)
    assert all(len(set(row)) == 8 for row in slots)
    assert slots.min() >= 0 and slots.max() < 20
    counts = np.bincount(slots.ravel(), minlength=20)
    # each slot is in a batch with probability 8 / 20
    chi2 = stats.chisquare(counts).statistic
    assert chi2 < stats.chi2.ppf(1 - 1e-4, df=19), counts
    # the batch as a set is uniform over the C(5, 2) = 10 subsets
    pairs = _draw_slots(_indexed_buffer(capacity=9, size=5), batch=2, n_draws=5000, seed=1)
    assert pairs.max() < 5 and (pairs[:, 0] != pairs[:, 1]).all()
    subsets = list(itertools.combinations(range(5), 2))
    freq = np.array([np.sum((np.sort(pairs, axis=1) == s).all(axis=1)) for s in subsets])
    assert freq.sum() == 5000
    assert stats.chisquare(freq).statistic < stats.chi2.ppf(1 - 1e-4, df=9), freq
    # a batch as large as the filled part is a permutation of it
    full = _draw_slots(_indexed_buffer(capacity=12, size=6), batch=6, n_draws=20, seed=2)
    assert all(sorted(row) == list(range(6)) for row in full)


def _floyd_python(t, n, k):
    """Floyd's algorithm as written: for j = n−k … n−1, take t, or j if t is taken."""
    chosen = []
    for i in range(k):
        chosen.append(n - k + i if t[i] in chosen else t[i])
    return chosen


@pytest.mark.parametrize("n,k", [(5, 2), (9, 9), (70, 64), (10_000, 64)])
def test_subset_indices_equal_floyds_sequential_algorithm(n, k):
    keys = jax.random.split(jax.random.PRNGKey(n), 200)
    got = np.asarray(jax.jit(jax.vmap(lambda key: replay.subset_indices(key, jnp.int32(n), k)))(keys))
    draws = np.asarray(jax.vmap(lambda key: jax.random.randint(key, (k,), 0, n - k + jnp.arange(k) + 1))(keys))
    for row, t in zip(got, draws):
        assert row.tolist() == _floyd_python(t.tolist(), n, k)


def test_floyd_picks_resolve_chains_as_long_as_the_batch():
    # t_i = j_{i-1}: step i is taken iff step i-1 took j_{i-1}, a chain of k-1 steps
    # (random draws rarely chain more than 8): the taken bit must travel all of it
    n, k = 70, 64
    base = n - k
    chain = base + np.maximum(np.arange(k) - 1, 0)  # t_0 = t_1 = j_0: step 1 is taken, so every later step
    broken = chain.copy()
    broken[0] = 0  # step 0 takes 0, not j_0: no step is taken
    mid = chain.copy()
    mid[31] = 0  # breaks the chain at step 31; 0 is free then, so steps 32.. take their t again
    rng = np.random.default_rng(0)
    high = base + np.array([rng.integers(0, i + 1, size=20) for i in range(k)]).T  # every t_i >= n-k
    rows = np.concatenate([np.stack([chain, broken, mid]), high]).astype(np.int32)
    got = np.asarray(jax.jit(jax.vmap(lambda t: replay.floyd_picks(t, jnp.int32(n))))(jnp.asarray(rows)))
    for row, t in zip(got, rows):
        assert row.tolist() == _floyd_python(t.tolist(), n, k)
        assert len(set(row.tolist())) == k
    assert got[0].tolist() == [base] + list(range(base + 1, n))
    assert got[1].tolist() == [0] + list(range(base, n - 1))


def test_replay_with_replacement_is_unchanged():
    buffer = _indexed_buffer(capacity=50, size=20)
    key = jax.random.PRNGKey(3)
    got = np.asarray(replay.sample(buffer, key, 64, 2).obs[:, 0])
    np.testing.assert_array_equal(got, np.asarray(jax.random.randint(key, (64,), 0, 20)))


# ----------------------------------------------------------------------------- configs


def test_presets_state_the_switches():
    load = lambda name: config.load(os.path.join(ROOT, "configs", name))  # noqa: E731
    paper, authors = load("paper.yaml"), load("authors_code.yaml")
    assert paper == config.Config()  # today's behaviour is the default
    assert (paper.apf.split, paper.apf.warmup_rule, paper.agent.adam, paper.apf.adam, paper.agent.replay_sampling) \
        == ("ties_good", "at_least", "optax", "optax", "with_replacement")
    assert (authors.apf.split, authors.apf.warmup_rule, authors.agent.adam, authors.apf.adam,
            authors.agent.replay_sampling) == ("exact_relabel", "more_than", "keras", "keras", "without_replacement")
    lr = load("paper_authors_lr.yaml")
    assert lr == paper.replace(**{"agent.actor_lr": 0.001, "agent.critic_lr": 0.002, "apf.lr": 0.002})
    kf = load("authors_code_kinematic_fixed.yaml")
    assert (kf.env.step_mode, kf.env.goal) == ("kinematic", "fixed")
    assert kf.replace(**{"env.step_mode": "dynamic", "env.goal": "box", "preset": "authors_code"}) == authors
    with pytest.raises(config.ConfigError, match="apf.split"):
        paper.replace(**{"apf.split": "ties"})


def test_collision_check_reaches_the_env_and_its_sweep_steps_dynamically():
    """env.collision_check: every_substep in the paper's preset, final_pose in the
    authors' presets, passed on to the env; its sweep varies it under dynamic stepping,
    where it matters."""
    from apfjax import sweep, train

    load = lambda name: config.load(os.path.join(ROOT, "configs", name))  # noqa: E731
    assert load("paper.yaml").env.collision_check == "every_substep"
    assert load("authors_code.yaml").env.collision_check == "final_pose"
    assert load("authors_code_kinematic_fixed.yaml").env.collision_check == "final_pose"
    for check in ("every_substep", "final_pose"):
        cfg = config.Config().replace(**{"env.step_mode": "dynamic", "env.collision_check": check})
        assert train.make_env(cfg).collision_check == check
    points = sweep.load_sweep(os.path.join(ROOT, "configs", "sweeps", "collision_check.yaml"))
    assert [(p.cfg.env.step_mode, p.cfg.env.collision_check) for p in points] == [
        ("dynamic", "every_substep"), ("dynamic", "final_pose")]
    assert points[0].cfg.replace(**{"env.collision_check": "final_pose"}) == points[1].cfg  # one factor
    with pytest.raises(config.ConfigError, match="env.collision_check='sometimes' is not allowed"):
        config.Config().replace(**{"env.collision_check": "sometimes"})


def test_authors_switches_train_a_few_tiny_episodes():
    """Every authors' switch inside the jitted program, on the paper's task."""
    from apfjax import train

    cfg = config.load(os.path.join(ROOT, "configs", "authors_code_kinematic_fixed.yaml"), {
        "env.max_steps": 8, "agent.actor_hidden": [8], "agent.critic_hidden": [8], "agent.batch_size": 4,
        "agent.buffer_size": 64, "apf.hidden": [8], "apf.queue_capacity": 4, "apf.good_batch": 1,
        "apf.bad_batch": 1, "apf.min_trajectories": 2, "apf.warmup_updates": 1, "train.seeds": 1,
        "train.episodes": 4, "train.chunk_episodes": 4,
    })
    _, m = jax.jit(train.train, static_argnums=0)(cfg, jax.random.PRNGKey(0))
    assert np.asarray(m.finite).all()
    assert np.asarray(m.env_return).shape == (4, 2)
    apf_run = np.asarray(m.apf_updates)[:, 1]
    # shaping starts only once APF updates exceed the warm-up of 1
    shaped, env = np.asarray(m.shaped_return)[:, 1], np.asarray(m.env_return)[:, 1]
    prev = np.concatenate([[0], apf_run[:-1]])  # updates done while each episode ran
    np.testing.assert_array_equal(shaped[prev <= 1], env[prev <= 1])
