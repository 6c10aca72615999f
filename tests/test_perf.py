"""The speed levers and the HLO proxy that measures them: ``train.adam_layout`` (flat
moments and Polyak targets against the per-leaf ones: within 2 ulp per step), the
replay's masked write (bitwise against numpy), compaction by run counts, and
``benchmarks/lib/hlo_stats.py`` on programs whose structure is known."""

from __future__ import annotations

import importlib.util
import os
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from apfjax import config
from apfjax.agents import ddpg, td3
from apfjax.analysis import work
from apfjax.core import compaction, optim, replay, schedule
from apfjax.training import hparams
from apfjax.training.train import agent_spec
from test_agents import ACT, OBS, _batch  # (B,) batches of one seed each

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
_spec = importlib.util.spec_from_file_location("hlo_stats", os.path.join(ROOT, "benchmarks", "lib", "hlo_stats.py"))
hlo_stats = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(hlo_stats)


# ----------------------------------------------------------------------------- Adam layouts


def _train(module, cfg, layout, steps=4):
    """A few masked updates of 3 runs (the middle one masked off at step 1)."""
    cfg = cfg.replace(**{"train.adam_layout": layout})
    obs_size, act_size, runs = OBS, ACT, 3
    agent = module.make(agent_spec(cfg), obs_size, act_size)
    hp = hparams.stack([cfg] * runs)
    state = jax.vmap(agent.init)(jax.random.split(jax.random.PRNGKey(0), runs), hp)
    update = jax.jit(jax.vmap(agent.update))
    for i in range(steps):
        batch = jax.tree.map(lambda *x: jnp.stack(x), *[_batch(runs * i + r) for r in range(runs)])
        mask = jnp.asarray([True, i != 1, True])
        state, _ = update(state, batch, hp, mask, jax.random.split(jax.random.PRNGKey(i), runs))
    return state


@pytest.mark.parametrize("form", optim.ADAM_FORMS)
def test_flat_adam_step_is_the_per_leaf_step_within_two_ulp(form):
    """One Adam step from the same state on the same gradients, both layouts: the
    documented tolerance (XLA:CPU vectorises a leaf and a longer vector differently)."""
    rng = np.random.default_rng(0)
    params = {f"l{i}": jnp.asarray(rng.normal(size=s), jnp.float32) for i, s in enumerate([(9, 6), (8, 5), (3,)])}
    grads = [jax.tree.map(lambda x: jnp.asarray(rng.normal(size=x.shape) * 10.0 ** rng.integers(-6, 1), jnp.float32),
                          params) for _ in range(3)]
    out = {}
    for layout in optim.LAYOUTS:
        tx = optim.make_optimizer(form, layout)
        state, p = optim.init_with_lr(tx, params, 1e-3), params
        step = jax.jit(lambda g, s, p: tx.update(g, s, p))
        for g in grads:
            upd, state = step(g, state, p)
            p = optax.apply_updates(p, upd)
        out[layout] = p
    for k in params:
        np.testing.assert_array_max_ulp(np.asarray(out["leaves"][k]), np.asarray(out["flat"][k]), maxulp=2)
        assert not np.array_equal(np.asarray(out["flat"][k]), np.asarray(params[k]))


@pytest.mark.parametrize("module, adam", [(ddpg, "optax"), (ddpg, "keras"), (td3, "optax")])
def test_flat_adam_layout_trains_as_the_per_leaf_one(module, adam):
    cfg = config.Config().replace(**{"agent.actor_hidden": [6, 4], "agent.critic_hidden": [5], "agent.adam": adam,
                                     "agent.algorithm": module.__name__.rsplit(".", 1)[1]})
    leaves, flat = _train(module, cfg, "leaves"), _train(module, cfg, "flat")
    # the networks and targets are trees either way, equal up to the last bits
    close = lambda a, b: np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)  # noqa: E731
    critics = "critic" if module is ddpg else "critics"
    for name in ("actor", "target_actor", critics):
        jax.tree.map(close, getattr(leaves, name), getattr(flat, name))
    # the flat moments are the per-leaf ones raveled (per run)
    for opt in ("actor_opt", "critic_opt"):
        tree_state, flat_state = getattr(leaves, opt), getattr(flat, opt)
        tree_inner = tree_state.inner_state[0] if adam == "optax" else tree_state.inner_state
        flat_inner = flat_state.inner_state[0] if adam == "optax" else flat_state.inner_state
        for moment in ("mu", "nu"):
            raveled = jax.vmap(lambda t: jax.flatten_util.ravel_pytree(t)[0])(getattr(tree_inner, moment))
            close(getattr(flat_inner, moment), raveled)
            assert getattr(flat_inner, moment).ndim == 2  # (runs, P): one vector per network
        if opt == "critic_opt":  # (TD3's actor steps every policy_delay updates)
            np.testing.assert_array_equal(np.asarray(tree_inner.count), [4, 3, 4])  # the masked step counted nothing
        assert any(np.any(np.asarray(x)) for x in jax.tree.leaves(tree_inner.mu))


def test_polyak_layouts_agree_with_the_formula():
    rng = np.random.default_rng(0)
    new = {"a": jnp.asarray(rng.normal(size=(3, 2)), jnp.float32), "b": jnp.asarray(rng.normal(size=4), jnp.float32)}
    old = jax.tree.map(lambda x: x * 0.5 + 1.0, new)
    want = jax.tree.map(lambda n, o: 0.1 * np.asarray(n, np.float64) + 0.9 * np.asarray(o, np.float64), new, old)
    for layout in optim.LAYOUTS:
        got = optim.polyak(new, old, 0.1, layout)
        jax.tree.map(lambda g, w: np.testing.assert_allclose(np.asarray(g), w, rtol=1e-6), got, want)
    jax.tree.map(np.testing.assert_array_equal, optim.polyak(new, old, 0.1, "flat"), optim.polyak(new, old, 0.1))
    with pytest.raises(ValueError, match="adam_layout='rows'"):
        optim.make_optimizer("optax", "rows")


def test_adam_layout_is_a_listed_setting_with_a_one_line_error():
    assert config.Config().train.adam_layout == "leaves"
    with pytest.raises(config.ConfigError, match="train.adam_layout"):
        config.Config().replace(**{"train.adam_layout": "rows"})


# ----------------------------------------------------------------------------- replay write


def test_vmapped_masked_replay_writes_touch_only_their_slot():
    runs, cap, obs, act = 3, 4, 2, 1
    bufs = jax.vmap(lambda _: replay.init(cap, obs, act))(jnp.arange(runs))
    add = jax.jit(jax.vmap(replay.add))
    ref = np.zeros((runs, cap, replay.row_width(obs, act)), np.float32)
    ptr, size = np.zeros(runs, int), np.zeros(runs, int)
    rng = np.random.default_rng(0)
    for i in range(11):
        mask = rng.random(runs) < 0.6
        item = replay.Transition(*(jnp.asarray(rng.normal(size=(runs,) + shape), jnp.float32)
                                   for shape in ((obs,), (act,), (), (), (obs,), ())))
        bufs = add(bufs, item, jnp.asarray(mask))
        rows = np.asarray(replay.pack(item))
        for r in np.flatnonzero(mask):
            ref[r, ptr[r]] = rows[r]
            ptr[r], size[r] = (ptr[r] + 1) % cap, min(size[r] + 1, cap)
        np.testing.assert_array_equal(np.asarray(bufs.rows), ref)
        np.testing.assert_array_equal(np.asarray(bufs.ptr), ptr)
        np.testing.assert_array_equal(np.asarray(bufs.size), size)


# ----------------------------------------------------------------------------- compaction by run counts


def test_compaction_counts_and_fractions():
    assert schedule.sizes(40, (20, 10)) == schedule.sizes(40, (0.5, 0.25)) == (20, 10)
    assert schedule.sizes(120, (16, 4)) == (16, 4)
    assert schedule.sizes(12, (16, 4)) == (4,)  # 16 would not shrink 12 runs
    assert schedule.sizes(40, (0.5, 8)) == (20, 8)
    assert not schedule.is_count(0.5) and not schedule.is_count(True) and schedule.is_count(3)
    cfg = config.Config().replace(**{"train.compaction": (16, 4)})
    assert cfg.train.compaction == (16, 4)
    for bad in ((4, 16), (0.25, 0.5), (0,), (1.5,), (True,)):
        with pytest.raises(config.ConfigError, match="train.compaction"):
            config.Config().replace(**{"train.compaction": bad})
    assert work.parse_schedule("0.5,8") == (0.5, 8)
    with pytest.raises(Exception):
        work.parse_schedule("8,16")


def test_batch_sizes_replay_the_batch_in_use():
    lengths = np.asarray([[3, 1], [5, 1], [2, 0], [5, 2]])  # (runs, episodes)
    got = schedule.batch_sizes(lengths, (2, 1))
    # episode 0: live 4,4,3,2,2 -> batches 4,4,4,2,2; episode 1: live 3,1 -> 4,1
    np.testing.assert_array_equal(got[:, 0], [4, 4, 4, 2, 2])
    np.testing.assert_array_equal(got[:, 1], [4, 1, 0, 0, 0])
    np.testing.assert_array_equal(got.sum(axis=0), schedule.rows_stepped(lengths, (2, 1)))


# ----------------------------------------------------------------------------- the HLO proxy


class _Carry(NamedTuple):
    t: jax.Array
    active: jax.Array
    a: jax.Array
    b: jax.Array


def _swap_loop(carry, sub_sizes=()):
    """A step loop whose body swaps two carried buffers: XLA must copy one of them."""
    def step(c):
        return c._replace(t=c.t + 1, a=c.b * 2.0, b=c.a + 1.0, active=c.active & (c.t < 3))
    return compaction.step_until_done(carry, step, lambda c: jnp.any(c.active) & (c.t < 5), sub_sizes)


def test_hlo_stats_finds_the_step_loops_and_their_copies():
    carry = _Carry(jnp.zeros((), jnp.int32), jnp.ones(4, bool), jnp.ones((4, 64, 32)), jnp.zeros((4, 64, 32)))
    text = jax.jit(_swap_loop).lower(carry).compile().as_text()
    stats = hlo_stats.loop_stats(text, param_shapes={(64, 32)})
    (level,) = stats["levels"]
    assert level["ops"] >= 1 and level["nested_loops"] == 0
    assert level["param_copies"] >= 1 and level["param_copy_bytes"] >= 4 * 64 * 32 * 4
    assert level["bytes_written"] >= 2 * 4 * 64 * 32 * 4  # both buffers are rewritten every step
    # one step loop per compaction level
    text = jax.jit(lambda c: _swap_loop(c, (2, 1))).lower(carry).compile().as_text()
    assert len(hlo_stats.loop_stats(text)["levels"]) == 3


def test_hlo_shapes_and_in_place_writes():
    assert hlo_stats.nbytes("f32[4,520,512]{2,1,0}") == 4 * 520 * 512 * 4
    assert hlo_stats.nbytes("(s32[], pred[3]{0}, f64[2,2]{1,0})") == 4 + 3 + 32
    text = jax.jit(lambda x, i: jax.lax.dynamic_update_slice(x, jnp.ones((1, 8)), (i, 0))).lower(
        jnp.zeros((1000, 8)), 3).compile().as_text()
    comps = hlo_stats.parse(text)
    updates = [(i, c) for c in comps.values() for i in c
               if i.opcode in ("fusion", "dynamic-update-slice") and i.shape.startswith("f32[1000,8]")]
    assert updates
    for ins, comp in updates:  # the fusion whose root updates in place, and that root itself
        assert hlo_stats._written(ins, comps, {i.name: i.shape for i in comp}) == 8 * 4  # the row, not the buffer
