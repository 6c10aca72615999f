"""The switches between the paper's text and the authors' code (good / bad split,
warm-up boundary, Adam form, replay sampling), each against an independent
reference: the authors' queue modelled on Python's heapq, the boundary by hand,
Keras's Adam formula in numpy, and counting / chi-square over many draws."""

from __future__ import annotations

import heapq
import itertools
import math
import os

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from scipy import stats

from apfjax.core import apf, networks, optim, replay
from apfjax import config
from apfjax.config import reference as config_reference
from apfjax.host import sweep_file
from apfjax.core import trajectory_queue as tq

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _queue_with(returns, capacity=None, heap_order=True):
    """A queue after inserting ``returns`` in order; entry i's states are all i."""
    q = tq.init(capacity or len(returns) + 2, 2, 3, heap_order)
    insert = jax.jit(tq.insert)
    for i, r in enumerate(returns):
        q = insert(q, jnp.float32(r), jnp.full((2, 3), i, jnp.int32), jnp.int32(2))
    return q


def _ids(q, mask):
    """The insertion ids of the entries a (K,) mask over sorted slots selects."""
    return set(np.asarray(q.states)[np.flatnonzero(np.asarray(mask)), 0, 0].tolist())


# ----------------------------------------------------------------------------- split
# The authors' queue, modelled in plain Python on ``heapq`` itself: entries compare by
# return alone; a full heap pops its root and pushes the newcomer if strictly higher,
# else the root back; good = heapq.nlargest(int(count * fraction)) over the array,
# bad = the other positions in array order; an update needs count >= good_batch /
# fraction and a best return above that of the last bad position.


class _Entry:
    def __init__(self, ret, ident):
        self.ret, self.ident = ret, ident

    def __lt__(self, other):
        return self.ret < other.ret


def _authors_add(heap, entry, capacity):
    if len(heap) == capacity:
        lowest = heapq.heappop(heap)
        heapq.heappush(heap, entry if lowest.ret < entry.ret else lowest)
    else:
        heapq.heappush(heap, entry)


def _authors_split(heap, fraction):
    """(good positions, bad positions in array order, threshold, update?). At least
    one is good (their start rule keeps int(count * fraction) >= 1 anyway)."""
    good = heapq.nlargest(max(int(len(heap) * fraction), 1), enumerate(heap), key=lambda x: x[1])
    good_pos = [p for p, _ in good]
    bad_pos = [p for p in range(len(heap)) if p not in good_pos]
    best, threshold = good[0][1].ret, good[-1][1].ret
    return good_pos, bad_pos, threshold, bool(bad_pos) and best != heap[bad_pos[-1]].ret


def _first_ties_are_nlargests(heap, n_good, threshold):
    """Whether no entry above ``threshold`` follows, in the array, the point where
    ``n_good`` entries >= threshold have been seen (then nlargest keeps the tied
    entries at the lowest positions, as ``tq.split`` does)."""
    at_least = np.cumsum([e.ret >= threshold for e in heap])
    after = np.flatnonzero(at_least >= n_good)[0] + 1
    return not any(e.ret > threshold for e in heap[after:])


@pytest.mark.parametrize("seed,capacity,fraction", [(0, 16, 0.5), (1, 13, 0.5), (2, 24, 0.25), (3, 9, 0.3)])
def test_heap_order_split_and_skip_follow_the_authors_heapq_queue(seed, capacity, fraction):
    rng = np.random.default_rng(seed)
    # few distinct returns: ties everywhere, at the cut and across the heap's tail
    returns = rng.choice([-100.0, -50.0, -50.0, -20.5, -3.0, -3.0], size=140).astype(np.float32)
    q = tq.init(capacity, 2, 3, True)
    insert = jax.jit(tq.insert)
    decide = jax.jit(lambda q: (*tq.split(q, fraction, "exact_relabel"), tq.has_signal(q, 1, fraction, "exact_relabel")))
    heap, seen, same_ties = [], {True: 0, False: 0}, 0
    for i, r in enumerate(returns.tolist()):
        _authors_add(heap, _Entry(r, i), capacity)
        q = insert(q, jnp.float32(r), jnp.full((2, 3), i, jnp.int32), jnp.int32(2))
        n = int(q.count)
        ids = np.asarray(q.states)[np.asarray(q.heap.slots)[:n], 0, 0]
        assert np.asarray(q.heap.returns)[:n].tolist() == [e.ret for e in heap], f"insert {i}"
        assert ids.tolist() == [e.ident for e in heap], f"insert {i}"
        assert sorted(np.asarray(q.returns)[:n].tolist(), reverse=True) == np.asarray(q.returns)[:n].tolist()
        if n < 2:
            continue
        good_pos, bad_pos, threshold, update = _authors_split(heap, fraction)
        good, bad, signal = decide(q)
        assert bool(signal) == update, f"insert {i}"
        seen[update] += 1
        assert sorted(np.asarray(q.returns)[np.asarray(good)].tolist()) == sorted(heap[p].ret for p in good_pos)
        assert _ids(q, good) | _ids(q, bad) == {e.ident for e in heap} and not _ids(q, good) & _ids(q, bad)
        assert float(q.returns[len(good_pos) - 1]) == threshold
        if _first_ties_are_nlargests(heap, len(good_pos), threshold):
            assert _ids(q, good) == {heap[p].ident for p in good_pos}, f"insert {i}"
            same_ties += 1
    assert min(seen.values()) > 10  # both decisions occur, many times
    assert same_ties > 0.5 * sum(seen.values())


@pytest.mark.parametrize("returns,fraction", [
    ([5.0, 4.0, 3.0, 3.0, 3.0, 1.0, 3.0], 0.5),   # ties straddle the cut
    ([2.0, 2.0, 2.0, 2.0, 1.0, 1.0], 0.25),       # the whole top is one tie
    ([6.0, 5.0, 4.0, 3.0, 2.0, 1.0], 0.5),        # no ties: nothing relabelled
    ([4.0, 3.0, 2.0, 1.0, 0.0], 0.5),             # count 5: floor keeps 2 good (ceil would keep 3)
])
def test_exact_relabel_sampler_matches_the_authors_queue(returns, fraction):
    q = _queue_with(returns)
    heap = []
    for i, r in enumerate(returns):
        _authors_add(heap, _Entry(r, i), len(returns) + 2)
    good_pos, bad_pos, threshold, _ = _authors_split(heap, fraction)
    good_set, bad_set = {heap[p].ident for p in good_pos}, {heap[p].ident for p in bad_pos}
    assert len(good_set) == max(int(len(returns) * fraction), 1)
    good, bad = tq.split(q, fraction, "exact_relabel")
    assert _ids(q, good) == good_set and _ids(q, bad) == bad_set
    n_good, n_bad = 2, 2
    sample = jax.jit(jax.vmap(lambda k: tq.sample(q, k, n_good, n_bad, fraction, "exact_relabel")))
    idx, valid, is_good = (np.asarray(x) for x in sample(jax.random.split(jax.random.PRNGKey(0), 300)))
    ident = np.asarray(q.states)[:, 0, 0]
    seen_bad = set()
    for row_idx, row_valid, row_good in zip(idx, valid, is_good):
        g_idx, b_idx = ident[row_idx[:n_good]], ident[row_idx[n_good:]]
        g_ok, b_ok = row_valid[:n_good], row_valid[n_good:]
        assert g_ok.sum() == min(n_good, len(good_set)) and b_ok.sum() == min(n_bad, len(bad_set))
        assert set(g_idx[g_ok]) <= good_set and len(set(g_idx[g_ok])) == g_ok.sum()
        assert set(b_idx[b_ok]) <= bad_set and len(set(b_idx[b_ok])) == b_ok.sum()
        assert row_good[:n_good].all()
        # the authors label a drawn entry good iff its return is not below the threshold
        assert [bool(x) for x in row_good[n_good:][b_ok]] == [returns[j] >= threshold for j in b_idx[b_ok]]
        seen_bad |= set(b_idx[b_ok].tolist())
    assert seen_bad == bad_set  # tied entries below the cut are drawn from the bad group


def _sorted_returns_rule(returns_desc, fraction, rule):
    """top_fraction and ties_good by hand over returns sorted high to low: (good
    indices, bad indices)."""
    count = len(returns_desc)
    if rule == "top_fraction":
        n_good = min(max(math.floor(count * fraction), 1), count)
        return set(range(n_good)), set(range(n_good, count))
    n_good = min(max(math.ceil(count * fraction), 1), count)
    good = {i for i, r in enumerate(returns_desc) if r >= returns_desc[n_good - 1]}
    return good, set(range(count)) - good


@pytest.mark.parametrize("returns,fraction", [
    ([5.0, 4.0, 3.0, 3.0, 3.0, 1.0, 3.0], 0.5),
    ([2.0, 2.0, 2.0, 2.0, 1.0, 1.0], 0.25),
    ([4.0, 3.0, 2.0, 1.0, 0.0], 0.5),
])
@pytest.mark.parametrize("rule", ["top_fraction", "ties_good"])
def test_sorted_splits_by_hand_and_they_never_relabel(returns, fraction, rule):
    q = _queue_with(returns, heap_order=False)
    rets = sorted(returns, reverse=True)
    good_set, bad_set = _sorted_returns_rule(rets, fraction, rule)
    good, bad = (set(np.flatnonzero(np.asarray(m)).tolist()) for m in tq.split(q, fraction, rule))
    assert (good, bad) == (good_set, bad_set)
    idx, valid, is_good = (np.asarray(x) for x in tq.sample(q, jax.random.PRNGKey(1), 3, 3, fraction, rule))
    assert set(idx[:3][valid[:3]]) <= good_set and set(idx[3:][valid[3:]]) <= bad_set
    assert is_good.tolist() == [True] * 3 + [False] * 3
    # no signal while the best return equals the worst
    assert bool(tq.has_signal(q, 1, fraction, rule)) == (rets[0] > rets[-1])
    assert not bool(tq.has_signal(_queue_with([2.0, 2.0, 2.0], heap_order=False), 1, fraction, rule))


def test_exact_relabel_skips_on_the_last_bad_heap_entry_not_the_worst():
    # heap array after these pushes: [1, 3, 2, 3]; good (floor(4 / 2) = 2): the 3s;
    # bad in array order: 1, 2; its last (2) is not the worst (1)
    q = _queue_with([1.0, 3.0, 2.0, 3.0], capacity=4)
    np.testing.assert_array_equal(np.asarray(q.heap.returns), [1.0, 3.0, 2.0, 3.0])
    assert bool(tq.has_signal(q, 1, 0.5, "exact_relabel"))  # best 3 > 2
    # [3, 3, 3, 1] pushes to the array [1, 3, 3, 3]: good = positions 1, 2; the last
    # bad position is 3 (a 3): the authors skip, although the best beats the worst
    q = _queue_with([3.0, 3.0, 3.0, 1.0], capacity=4)
    np.testing.assert_array_equal(np.asarray(q.heap.returns), [1.0, 3.0, 3.0, 3.0])
    assert not bool(tq.has_signal(q, 1, 0.5, "exact_relabel"))
    assert bool(tq.has_signal(_queue_with([3.0, 3.0, 3.0, 1.0], 4, False), 1, 0.5, "top_fraction"))
    # a queue without the heap order refuses the rule
    with pytest.raises(ValueError, match="heap_order=True"):
        tq.split(_queue_with([1.0, 2.0], heap_order=False), 0.5, "exact_relabel")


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


def test_the_paper_preset_shapes_only_after_the_first_apf_update():
    """Every stored transition of an APF run before its first Φ update carries exactly
    its environment reward; after it, shaping changes some of them. The replay buffer
    holds every step of the run (transition i is step i), and episode e's steps are
    shaped by the Φ of the updates that ended episodes 0 .. e-1."""
    from apfjax.training import train

    cfg = config.load(os.path.join(ROOT, "configs", "paper.yaml"), {
        "env.max_steps": 10, "agent.actor_hidden": [8], "agent.critic_hidden": [8], "agent.batch_size": 4,
        "agent.buffer_size": 200, "apf.hidden": [8], "apf.queue_capacity": 4, "apf.good_batch": 1,
        "apf.bad_batch": 1, "apf.min_trajectories": 3, "train.seeds": 1, "train.episodes": 12,
        "train.chunk_episodes": 12,
    })
    assert (cfg.apf.warmup_updates, cfg.apf.warmup_rule) == (1, "at_least")
    runs, m = jax.jit(train.train, static_argnums=0)(cfg, jax.random.PRNGKey(0))
    run = list(cfg.agents).index("apf_ddpg")  # one seed: the run index is the agent's
    updates, lengths = np.asarray(m.apf_updates)[:, run], np.asarray(m.length)[:, run]
    first = int(np.argmax(updates >= 1))  # the episode whose end brought the first update
    assert updates[first] == 1 and 0 < first < cfg.train.episodes - 2, updates
    steps, before = int(lengths.sum()), int(lengths[: first + 1].sum())
    assert int(runs.replay.size[run]) == steps <= cfg.agent.buffer_size
    stored = replay.unpack(runs.replay.rows[run], train.make_env(cfg).observation_size)
    env_r, shaped = np.asarray(stored.env_reward)[:steps], np.asarray(stored.reward)[:steps]
    np.testing.assert_array_equal(shaped[:before], env_r[:before])
    assert (shaped[before:] != env_r[before:]).any()
    ret, shaped_ret = np.asarray(m.env_return)[:, run], np.asarray(m.shaped_return)[:, run]
    np.testing.assert_array_equal(shaped_ret[: first + 1], ret[: first + 1])
    assert (shaped_ret[first + 1:] != ret[first + 1:]).any()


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
    assert paper == config.Config()  # the paper's text is the default
    assert (paper.apf.split, paper.apf.warmup_rule, paper.agent.adam, paper.apf.adam, paper.agent.replay_sampling,
            paper.apf.min_trajectories) == ("top_fraction", "at_least", "optax", "optax", "with_replacement", 64)
    assert (authors.apf.split, authors.apf.warmup_rule, authors.agent.adam, authors.apf.adam,
            authors.agent.replay_sampling, authors.apf.min_trajectories) \
        == ("exact_relabel", "more_than", "keras", "keras", "without_replacement", "auto")
    # full fp32 matmuls (the paper's 2080 Ti has no tf32) in every shipped preset
    for name in sorted(os.listdir(os.path.join(ROOT, "configs"))):
        if name.endswith(".yaml"):
            assert load(name).train.matmul_precision == "highest", name
    lr = load("paper_authors_lr.yaml")
    assert lr == paper.replace(**{"agent.actor_lr": 0.001, "agent.critic_lr": 0.002, "apf.lr": 0.002})
    kf = load("authors_code_kinematic_fixed.yaml")
    assert (kf.env.step_mode, kf.env.goal) == ("kinematic", "fixed")
    assert kf.replace(**{"env.step_mode": "dynamic", "env.goal": "box", "preset": "authors_code"}) == authors
    with pytest.raises(config.ConfigError, match="apf.split"):
        paper.replace(**{"apf.split": "ties"})
    split_sweep = [p.cfg.apf.split for p in sweep_file.load_sweep(os.path.join(ROOT, "configs", "sweeps", "split.yaml"))]
    assert split_sweep == list(tq.SPLITS)


def test_min_trajectories_takes_a_number_or_auto_with_one_line_errors():
    paper = config.Config()
    assert paper.replace(**{"apf.min_trajectories": "auto"}).apf.min_trajectories == "auto"
    assert paper.replace(**{"apf.min_trajectories": 64.0}).apf.min_trajectories == 64
    for bad, match in [("automatic", r"apf\.min_trajectories='automatic' is not allowed; allowed: a number >= 1 or 'auto'"),
                       (0, r"apf\.min_trajectories=0 is out of range"), (True, "not a bool"), (2.5, "type int")]:
        with pytest.raises(config.ConfigError, match=match):
            paper.replace(**{"apf.min_trajectories": bad})
    # auto is checked against the queue's capacity with the config's own good_fraction
    with pytest.raises(config.ConfigError, match=r"good_batch / apf\.good_fraction = 640 entries; it must be <= "
                                                 r"apf\.queue_capacity=500"):
        paper.replace(**{"apf.min_trajectories": "auto", "apf.queue_capacity": 500, "apf.good_fraction": 0.05})
    # a valid config whose default good_fraction (0.5) would not fit still has a program key
    odd = paper.replace(**{"apf.min_trajectories": "auto", "apf.queue_capacity": 50, "apf.good_batch": 32,
                           "apf.bad_batch": 8, "apf.good_fraction": 0.8})
    assert config.program_key(odd) == config.program_key(odd.replace(**{"apf.good_fraction": 0.7}))
    assert config.program_key(odd) != config.program_key(odd.replace(**{"apf.min_trajectories": 40}))
    row = next(line for line in config_reference.as_text().splitlines() if line.startswith("| apf.min_trajectories |"))
    assert "| 64 | >= 1 or auto |" in row
    # the queue sweep's points share a call per capacity with auto
    points = sweep_file.load_sweep(os.path.join(ROOT, "configs", "sweeps", "queue.yaml"))
    assert {p.cfg.apf.min_trajectories for p in points} == {"auto"} and sweep_file.groups(points) == [[0, 1], [2, 3]]


def test_auto_start_is_computed_per_run_inside_one_jitted_call():
    """Runs with good fractions 0.5 and 0.25 in one vmap start at 4 / f = 8 and 16
    entries, the authors' count >= good_batch / good_fraction."""
    net = networks.Potential((4,))
    state = apf.init(jax.random.PRNGKey(0), net, 3, jnp.float32(0.01))
    fractions = jnp.array([0.5, 0.25], jnp.float32)

    @jax.jit
    def did_update(q):
        def one(f):
            return apf.update(state, net, q, jax.random.PRNGKey(1), enabled=True, good_fraction=f, n_good=4,
                              n_bad=4, min_trajectories="auto", cell=0.1, split="exact_relabel")[2]
        return jax.vmap(one)(fractions)

    got = {n: np.asarray(did_update(_queue_with(np.arange(n, dtype=np.float32), capacity=20))).tolist()
           for n in (7, 8, 15, 16)}
    assert got == {7: [False, False], 8: [True, False], 15: [True, False], 16: [True, True]}


def test_collision_check_reaches_the_env_and_its_sweep_steps_dynamically():
    """env.collision_check: every_substep in the paper's preset, final_pose in the
    authors' presets, passed on to the env; its sweep varies it under dynamic stepping,
    where it matters."""
    from apfjax.host import sweep_file
    from apfjax.training import train

    load = lambda name: config.load(os.path.join(ROOT, "configs", name))  # noqa: E731
    assert load("paper.yaml").env.collision_check == "every_substep"
    assert load("authors_code.yaml").env.collision_check == "final_pose"
    assert load("authors_code_kinematic_fixed.yaml").env.collision_check == "final_pose"
    for check in ("every_substep", "final_pose"):
        cfg = config.Config().replace(**{"env.step_mode": "dynamic", "env.collision_check": check})
        assert train.make_env(cfg).collision_check == check
    points = sweep_file.load_sweep(os.path.join(ROOT, "configs", "sweeps", "collision_check.yaml"))
    assert [(p.cfg.env.step_mode, p.cfg.env.collision_check) for p in points] == [
        ("dynamic", "every_substep"), ("dynamic", "final_pose")]
    assert points[0].cfg.replace(**{"env.collision_check": "final_pose"}) == points[1].cfg  # one factor
    with pytest.raises(config.ConfigError, match="env.collision_check='sometimes' is not allowed"):
        config.Config().replace(**{"env.collision_check": "sometimes"})


def test_authors_switches_train_a_few_tiny_episodes():
    """Every authors' switch inside the jitted program, on the paper's task."""
    from apfjax.training import train

    cfg = config.load(os.path.join(ROOT, "configs", "authors_code_kinematic_fixed.yaml"), {
        "env.max_steps": 8, "agent.actor_hidden": [8], "agent.critic_hidden": [8], "agent.batch_size": 4,
        "agent.buffer_size": 64, "apf.hidden": [8], "apf.queue_capacity": 4, "apf.good_batch": 1,
        "apf.bad_batch": 1, "apf.warmup_updates": 1, "train.seeds": 1,
        "train.episodes": 10, "train.chunk_episodes": 10,
    })
    assert cfg.apf.min_trajectories == "auto"  # 1 / 0.5 = 2 entries
    _, m = jax.jit(train.train, static_argnums=0)(cfg, jax.random.PRNGKey(0))
    assert np.asarray(m.finite).all()
    assert np.asarray(m.env_return).shape == (10, 2)
    apf_run = np.asarray(m.apf_updates)[:, 1]
    # the APF updates follow the authors' queue replayed over the run's returns
    heap, want = [], []
    for i, r in enumerate(np.asarray(m.env_return)[:, 1].tolist()):
        _authors_add(heap, _Entry(r, i), 4)
        update = len(heap) >= 1 / 0.5 and _authors_split(heap, 0.5)[3]
        want.append((want[-1] if want else 0) + int(update))
    np.testing.assert_array_equal(apf_run, want)
    # shaping starts only once APF updates exceed the warm-up of 1
    shaped, env = np.asarray(m.shaped_return)[:, 1], np.asarray(m.env_return)[:, 1]
    prev = np.concatenate([[0], apf_run[:-1]])  # updates done while each episode ran
    np.testing.assert_array_equal(shaped[prev <= 1], env[prev <= 1])
