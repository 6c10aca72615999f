"""The agent contract (``agents/base.py``), checked for every agent in ``REGISTRY``:
masked updates change nothing, bitwise; the info keys are the declared ones and
finite; init / act / update keep shapes and dtypes; the greedy actor comes back from
``actors.npz`` and acts as ``act(explore=False)``. Then a throw-away agent, added the
way the README's recipe says, trains, reports, renders and exports.

Small networks, no MJX: each agent compiles in seconds. (Training on the smoke task,
with and without APF, is ``test_training.py``'s ``agent_run``, also over REGISTRY.)"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

from apfjax import agents, config
from apfjax.agents.base import INFO_KEYS
from apfjax.core import replay
from apfjax.policies import actors as policy
from apfjax.training import hparams
from apfjax.training.train import agent_spec

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMOKE = os.path.join(ROOT, "configs", "smoke.yaml")
OBS, ACT, BATCH, RUNS = 5, 3, 8, 2


def _batch(seed: int) -> replay.Transition:
    rng = np.random.default_rng(seed)
    return replay.Transition(
        obs=jnp.asarray(rng.normal(size=(BATCH, OBS)), jnp.float32),
        action=jnp.asarray(rng.uniform(-1, 1, (BATCH, ACT)), jnp.float32),
        env_reward=jnp.zeros(BATCH, jnp.float32),
        reward=jnp.asarray(rng.normal(size=BATCH), jnp.float32),
        next_obs=jnp.asarray(rng.normal(size=(BATCH, OBS)), jnp.float32),
        terminal=jnp.asarray(rng.random(BATCH) < 0.3, jnp.float32),
    )


def _leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


@pytest.fixture(scope="module", params=list(agents.REGISTRY))
def agent_case(request):
    """(cfg, agent, hp, state, jitted update) of one registered agent, small networks."""
    cfg = config.load(SMOKE, {"agent.algorithm": request.param, "agent.actor_hidden": [8, 8],
                              "agent.critic_hidden": [8]})
    agent, hp = agents.make(agent_spec(cfg), OBS, ACT), hparams.of(cfg)
    state = jax.jit(agent.init)(jax.random.PRNGKey(0), hp)
    return cfg, agent, hp, state, jax.jit(agent.update)


def test_a_masked_update_is_a_bitwise_no_op(agent_case):
    _, _, hp, state, update = agent_case
    held, _ = update(state, _batch(0), hp, jnp.asarray(False), jax.random.PRNGKey(1))
    for got, want in zip(_leaves(held), _leaves(state)):
        np.testing.assert_array_equal(got, want)
    moved, _ = update(state, _batch(0), hp, jnp.asarray(True), jax.random.PRNGKey(1))
    assert any(not np.array_equal(a, b) for a, b in zip(_leaves(moved), _leaves(state)))


def test_info_has_the_declared_keys_all_finite(agent_case):
    _, agent, hp, state, update = agent_case
    assert agent.info_keys[: len(INFO_KEYS)] == INFO_KEYS
    for step in range(3):  # TD3's delayed actor step is the second
        state, info = update(state, _batch(step), hp, jnp.asarray(True), jax.random.PRNGKey(step))
        assert sorted(info) == sorted(agent.info_keys)
        for key, value in info.items():
            assert value.shape == () and value.dtype == jnp.float32, key
            assert np.isfinite(float(value)), (key, step)


def test_init_act_and_update_keep_shapes_and_dtypes(agent_case):
    _, agent, hp, state, update = agent_case

    def spec(tree):
        return jax.tree.structure(tree), [(x.shape, x.dtype) for x in jax.tree.leaves(tree)]

    new, _ = update(state, _batch(1), hp, jnp.asarray(True), jax.random.PRNGKey(2))
    assert spec(new) == spec(state)
    batched = jax.vmap(agent.init, (0, None))(jax.random.split(jax.random.PRNGKey(3), RUNS), hp)
    assert spec(jax.tree.map(lambda x: x[0], batched)) == spec(state)
    obs = jnp.asarray(np.random.default_rng(4).normal(size=(OBS,)) * 3, jnp.float32)
    for explore in (False, True):
        action = agent.act(state, obs, jax.random.PRNGKey(5), hp, explore)
        assert action.shape == (ACT,) and action.dtype == jnp.float32
        assert np.all(np.abs(np.asarray(action)) <= 1.0)


def test_the_greedy_actor_round_trips_through_the_actors_file(agent_case, tmp_path):
    cfg, agent, hp, _, _ = agent_case
    assert agent.greedy is not None, "every shipped agent has a greedy actor"
    states = jax.vmap(agent.init, (0, None))(jax.random.split(jax.random.PRNGKey(6), len(cfg.agents) * RUNS), hp)
    policy.write_from_state(str(tmp_path), cfg, cfg.agents, RUNS, agent, states, 0, 7, OBS, ACT)
    obs = jnp.asarray(np.random.default_rng(7).normal(size=(64, OBS)) * 2, jnp.float32)
    for a, name in enumerate(cfg.agents):
        for s in range(RUNS):
            loaded = policy.load(str(tmp_path), name, s)
            assert (loaded.hidden, loaded.obs_size, loaded.action_size) == (agent.greedy.hidden, OBS, ACT)
            state = jax.tree.map(lambda x: x[a * RUNS + s], states)
            want = jax.vmap(lambda o: agent.act(state, o, jax.random.PRNGKey(0), hp, False))(obs)
            net = agent.greedy.module(ACT).apply(jax.tree.map(jnp.asarray, loaded.params), obs)
            np.testing.assert_allclose(np.asarray(net), np.asarray(want), rtol=0, atol=1e-6)
            np.testing.assert_allclose(policy.numpy_act(policy.layers(loaded.params), np.asarray(obs)),
                                       np.asarray(want), rtol=0, atol=1e-5)


def test_an_agent_without_a_greedy_actor_is_refused_in_one_line(tmp_path):
    cfg = config.load(SMOKE)
    no_greedy = agents.make(agent_spec(cfg), OBS, ACT)._replace(greedy=None)
    policy.write_from_state(str(tmp_path), cfg, cfg.agents, 1, no_greedy, None, 0, 3, OBS, ACT)
    assert policy.read_meta(str(tmp_path))["greedy"] is False
    with pytest.raises(policy.PolicyFileError, match=r"'ddpg' run holds no actor.*no greedy actor"):
        policy.load(str(tmp_path))


# ----------------------------------------------------------------------------- a new agent, the recipe's way

VARIANT = '''\
"""TD3 with twice the target-policy noise by default: a variant on top of its parent."""

from dataclasses import dataclass

from apfjax.agents import td3
from apfjax.fields import setting


@dataclass(frozen=True)
class NoisyTD3Config(td3.TD3Config):
    target_noise: float = setting(0.4, vmap=True, low=0.0, doc="std of the target-policy smoothing noise")


CONFIG = NoisyTD3Config
make = td3.make
'''

# The recipe's one registry line, run after the config has been imported and has
# built a config (the registry is read whenever a config is built), then the CLI.
BOOT = '''\
import importlib, sys
sys.path.insert(0, {folder!r})
from apfjax import cli, config
config.load({smoke!r})
from apfjax import agents
agents.REGISTRY["noisy_td3"] = importlib.import_module("noisy_td3")
for argv in {commands!r}:
    status = cli.main(argv)
    print("STATUS", argv[0], status, flush=True)
    if status:
        sys.exit(status)
'''


def test_an_agent_added_by_the_recipe_trains_reports_renders_and_exports(tmp_path):
    """A module in a temporary folder (not in apfjax/agents/), one registry line made
    after a config was loaded: the CLI trains it with and without APF at smoke size
    (config.yaml holding its own section only), reports, renders and exports it."""
    (tmp_path / "noisy_td3.py").write_text(VARIANT)
    run, exported, clip = tmp_path / "run", tmp_path / "exported", tmp_path / "clip.gif"
    commands = [
        ["--config", SMOKE, "--out", str(run), "--quiet", *[arg for kv in ("agent.algorithm=noisy_td3",
         "train.seeds=1", "train.episodes=6", "train.chunk_episodes=3", "apf.min_trajectories=2") for arg in ("--set", kv)]],
        ["render", str(run), "--out", str(clip)],
        ["export", str(run), "--out", str(exported)],
    ]
    proc = subprocess.run([sys.executable, "-c", BOOT.format(folder=str(tmp_path), smoke=SMOKE, commands=commands)], cwd=ROOT,
                          capture_output=True, text=True, timeout=600, env=dict(os.environ, MUJOCO_GL="egl"))
    statuses = [line.split()[1:] for line in proc.stdout.splitlines() if line.startswith("STATUS ")]
    if proc.returncode != 0 and ["render", "2"] in statuses and "OpenGL" in proc.stderr:
        pytest.skip(f"no OpenGL backend for mujoco.Renderer: {proc.stderr.strip().splitlines()[-1]}")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    saved = np.load(run / "metrics.npz")
    assert saved["agents"].tolist() == ["noisy_td3", "apf_noisy_td3"] and saved["env_return"].shape == (2, 1, 6)
    assert (run / "report.md").exists() and "noisy_td3" in (run / "report.md").read_text()
    cfg_text = (run / "config.yaml").read_text()
    assert "noisy_td3:\n  target_noise: 0.4" in cfg_text  # its own section, under its own name
    assert [k for k in yaml.safe_load(cfg_text) if k in agents.REGISTRY or k == "noisy_td3"] == ["noisy_td3"]
    assert "- `noisy_td3`: `target_noise=0.4`, `noise_clip=0.5`, `policy_delay=2`" in (run / "report.md").read_text()
    meta = policy.read_meta(str(run))
    assert meta["algorithm"] == "noisy_td3" and meta["greedy"] is True
    assert clip.exists() and clip.stat().st_size > 0
    with np.load(exported / "actor.npz") as npz:
        assert npz["w0"].shape == (6, 32) and npz["b2"].shape == (3,)
    assert json.loads((exported / "policy.json").read_text())["agent"] == "apf_noisy_td3"

