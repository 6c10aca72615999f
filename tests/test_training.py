"""End-to-end training on the smoke config: metrics against the task's own rules,
determinism, resume (in-process and after kill -9), NaN stop, config errors, the pure
``train`` function, and sharding over fake CPU devices.

The smoke program compiles once per session (the runner caches it; subprocesses
reuse it through the persistent compile cache set up in conftest.py)."""

from __future__ import annotations

import glob
import json
import os
import re
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest
import yaml

from apfjax import agents, config, run_files
from apfjax.host import provenance, runner
from apfjax.errors import UserError
from apfjax.training.train import train as pure_train

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMOKE = os.path.join(ROOT, "configs", "smoke.yaml")
KEYS = ("env_return", "shaped_return", "length", "success", "collision", "final_distance", "apf_updates")


@pytest.fixture(scope="module")
def smoke_cfg():
    return config.load(SMOKE)


@pytest.fixture(scope="module")
def smoke_run(smoke_cfg, tmp_path_factory):
    out = str(tmp_path_factory.mktemp("smoke"))
    metrics = runner.train(smoke_cfg, out, progress=False)
    return out, metrics


def _same(a: dict, b: dict, keys=KEYS):
    for k in keys:
        np.testing.assert_array_equal(np.asarray(a[k]), np.asarray(b[k]), err_msg=k)


def test_smoke_run_files_and_shapes(smoke_cfg, smoke_run):
    out, _ = smoke_run
    saved = run_files.read_metrics(out)
    assert saved["agents"].tolist() == ["ddpg", "apf_ddpg"]
    for k in KEYS:
        assert saved[k].shape == (2, 2, 20), k
    with open(os.path.join(out, "config.yaml")) as fh:
        assert config.from_dict(yaml.safe_load(fh)) == smoke_cfg
    with open(os.path.join(out, "metrics.csv")) as fh:
        lines = fh.read().strip().splitlines()
    assert len(lines) == 1 + 2 * 2 * 20 and lines[0].startswith("agent,seed,episode,env_return")
    assert glob.glob(os.path.join(out, "checkpoints", "20"))


def test_smoke_metrics_obey_the_task_rules(smoke_cfg, smoke_run):
    _check_task_rules(smoke_cfg, smoke_run[1])


def _check_task_rules(cfg, m):
    limit = cfg.env.max_steps
    ret, length = m["env_return"], m["length"].astype(int)
    success, collision, dist = m["success"].astype(bool), m["collision"].astype(bool), m["final_distance"]
    assert np.all((length >= 1) & (length <= limit))
    np.testing.assert_array_equal(success, dist < 0.1)
    assert not np.any(success & collision)
    ended_early = success | collision
    np.testing.assert_array_equal(length < limit, ended_early & (length < limit))
    plain = ~ended_early
    # every non-final reward is one of -0.5, -1, -5
    assert np.all(ret[plain] <= -0.5 * length[plain] + 1e-4) and np.all(ret[plain] >= -5 * length[plain] - 1e-4)
    assert np.all(ret[success] <= 1 - 0.5 * (length[success] - 1) + 1e-4)
    assert np.all(ret[collision] <= -limit - 0.5 * (length[collision] - 1) + 1e-4)
    # DDPG is never shaped; APF-DDPG is once Φ has been trained
    np.testing.assert_array_equal(m["shaped_return"][0], m["env_return"][0])
    trained = m["apf_updates"][1] > 0
    assert np.any(np.abs(m["shaped_return"][1][trained] - m["env_return"][1][trained]) > 1e-3)


def _expected_apf_updates(returns: np.ndarray, capacity: int, min_traj: int) -> np.ndarray:
    """Replay the queue rules in plain Python: an update happens after an episode
    once the queue holds min_traj entries and its best return beats its worst."""
    kept, updates, out = [], 0, []
    for r in returns:
        if len(kept) < capacity:
            kept.append(r)
        elif r > min(kept):
            kept.remove(min(kept))
            kept.append(r)
        if len(kept) >= min_traj and max(kept) > min(kept):
            updates += 1
        out.append(updates)
    return np.asarray(out)


def test_apf_updates_once_per_episode_when_the_queue_allows(smoke_cfg, smoke_run):
    _, m = smoke_run
    np.testing.assert_array_equal(m["apf_updates"][0], 0)
    for s in range(smoke_cfg.train.seeds):
        want = _expected_apf_updates(m["env_return"][1, s], smoke_cfg.apf.queue_capacity, smoke_cfg.apf.min_trajectories)
        np.testing.assert_array_equal(m["apf_updates"][1, s], want)
    assert m["apf_updates"][1, :, -1].min() > 0


def _first_compacted_episode(length: np.ndarray, sub_size: int) -> int:
    """The first episode in which the live runs came to fit in ``sub_size`` rows while
    some were still live: its runs' lengths, sorted, drop below the longest one at
    rank sub_size."""
    per_episode = np.sort(length.reshape(-1, length.shape[-1]), axis=0)[::-1]
    compacted = per_episode[sub_size] < per_episode[0]
    return int(np.argmax(compacted)) if compacted.any() else -1


def test_compaction_trains_by_the_same_rules(smoke_cfg, smoke_run, tmp_path):
    """The smoke experiment with compaction (4 runs: sub-batches of 3, then 2). Its
    numbers follow the task and queue rules, and they equal the uncompacted run's
    bitwise up to the first episode that compacts. From there XLA:CPU may round a run
    in the last bit differently at another row of a smaller batch, and the runs diverge
    as RL runs do (``test_compaction.py`` checks the mechanism exactly)."""
    _, plain = smoke_run
    # 3 of 4 rows: in the smoke runs, one run ending early is common, two rarely are
    cfg = smoke_cfg.replace(**{"train.compaction": [0.75, 0.5]})
    m = runner.train(cfg, str(tmp_path / "compact"), progress=False)
    _check_task_rules(cfg, m)
    for s in range(cfg.train.seeds):
        want = _expected_apf_updates(m["env_return"][1, s], cfg.apf.queue_capacity, cfg.apf.min_trajectories)
        np.testing.assert_array_equal(m["apf_updates"][1, s], want)
    first = _first_compacted_episode(m["length"], 3)
    assert 0 <= first < 5, first  # the test must exercise compaction
    _same({k: v[..., : first] for k, v in plain.items()}, {k: v[..., : first] for k, v in m.items()})
    assert _first_compacted_episode(plain["length"], 3) == first


def test_same_seed_same_numbers_and_other_seed_differs(smoke_cfg, smoke_run, tmp_path):
    _, first = smoke_run
    again = runner.train(smoke_cfg, str(tmp_path / "again"), progress=False)
    _same(first, again)
    other = runner.train(smoke_cfg.replace(**{"train.seed": 7}), str(tmp_path / "other"), progress=False)
    assert not np.array_equal(first["env_return"], other["env_return"])


def test_resume_gives_the_uninterrupted_numbers(smoke_cfg, smoke_run, tmp_path):
    _, full = smoke_run
    out = str(tmp_path / "resumed")
    part = runner.train(smoke_cfg, out, progress=False, stop_after_chunks=1)
    assert part["env_return"].shape[-1] == 10
    # unfinished: no greedy evaluation yet (that of the final policies comes at the end)
    assert "greedy_success" not in run_files.read_metrics(out) and "greedy_success" not in part
    with pytest.raises(UserError, match="pass --resume"):
        runner.train(smoke_cfg, out, progress=False)
    resumed = runner.train(smoke_cfg, out, progress=False, resume=True)
    _same(full, resumed)
    _same(full, run_files.read_metrics(out), KEYS + run_files.GREEDY_NAMES)
    with pytest.raises(UserError, match=r"differs from .* in agent\.actor_lr: 0\.01 -> 0\.5"):
        runner.train(smoke_cfg.replace(**{"agent.actor_lr": 0.5}), out, progress=False, resume=True)


def test_resume_after_kill_9(smoke_run, tmp_path):
    _, full = smoke_run
    out = str(tmp_path / "killed")
    cmd = [sys.executable, os.path.join(ROOT, "run.py"), "--config", SMOKE, "--out", out, "--quiet", "--no-report"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 240
    while not os.path.isdir(os.path.join(out, "checkpoints", "10")) and time.time() < deadline:
        if proc.poll() is not None:
            pytest.fail("training ended before its first checkpoint: " + proc.stderr.read().decode()[-2000:])
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = subprocess.run([*cmd, "--resume"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    _same(full, run_files.read_metrics(out))
    with open(os.path.join(out, "command.txt")) as f:
        assert f"source digest: {provenance.source_digest()}" in f.read()


def test_source_digest_names_the_code_not_its_caches(tmp_path):
    root = tmp_path / "tree"
    for rel, text in {"apfjax/a.py": "x = 1\n", "envs/b.py": "y = 2\n", "run.py": "", "pyproject.toml": ""}.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    before = provenance.source_digest(str(root))
    (root / "apfjax" / "__pycache__").mkdir()
    (root / "apfjax" / "__pycache__" / "a.cpython-311.pyc").write_bytes(b"\0")
    (root / "notes.txt").write_text("outside the code")
    assert provenance.source_digest(str(root)) == before
    (root / "envs" / "b.py").write_text("y = 3\n")
    assert provenance.source_digest(str(root)) != before
    (root / "envs" / "b.py").write_text("y = 2\n")
    (root / "envs" / "c.py").write_text("")
    assert provenance.source_digest(str(root)) != before


def test_nan_stops_the_run_naming_agent_seed_and_episode(smoke_cfg, tmp_path):
    bad = smoke_cfg.replace(**{"agent.critic_lr": 1e38, "agent.actor_lr": 1e38})
    with pytest.raises(runner.TrainingDiverged, match=r"agent (ddpg|apf_ddpg), seed \d+, episode \d+"):
        runner.train(bad, str(tmp_path / "nan"), progress=False)


def test_a_nan_mid_chunk_keeps_the_episodes_before_it_and_refuses_a_resume(smoke_cfg, tmp_path, monkeypatch):
    """The second chunk's flags say run 1 (DDPG, seed id 6 of ids 5, 6) went NaN in its
    4th episode, episode 13: the directory keeps checkpoint 10, config.yaml,
    command.txt and the metrics of episodes 0..12, exactly as the chunks returned
    them; run_info.json names the place; a resume or a new run there is refused."""
    cfg = smoke_cfg.replace(**{"train.seed": 5})
    real, seen = runner.parallel.fetch_metrics, []

    def fetch(m):
        got = real(m)
        if seen:
            finite = np.array(got.finite)
            finite[3, 1] = False
            got = got._replace(finite=finite)
        seen.append(got)
        return got

    monkeypatch.setattr(runner.parallel, "fetch_metrics", fetch)
    out = str(tmp_path / "nan")
    with pytest.raises(runner.TrainingDiverged) as stop:
        runner.train(cfg, out, progress=False)
    assert str(stop.value).startswith(f"NaN/inf in training: agent ddpg, seed 6, episode 13; {out} keeps "
                                      "config.yaml, command.txt and the metrics of episodes 0..12")
    assert "\n" not in str(stop.value) and stop.value.out == out
    saved = run_files.read_metrics(out)
    for k in KEYS:
        chunks = np.concatenate([np.asarray(getattr(c, k)) for c in seen]).T  # (runs, episodes)
        np.testing.assert_array_equal(saved[k].reshape(4, -1), chunks[:, :13].astype(saved[k].dtype), err_msg=k)
    assert saved["seed_ids"].tolist() == [5, 6]
    with open(os.path.join(out, "run_info.json")) as fh:
        assert json.load(fh)["diverged"] == {"agent": "ddpg", "seed": 6, "episode": 13}
    assert sorted(os.listdir(out)) == ["checkpoints", "command.txt", "config.yaml", "metrics.csv", "metrics.npz",
                                       "run_info.json"]
    assert os.listdir(os.path.join(out, "checkpoints")) == ["10"]
    with pytest.raises(UserError, match=r"^--resume: .* stopped on NaN/inf in training \(agent ddpg, seed 6, "
                                        r"episode 13\).*would diverge again"):
        runner.train(cfg, out, progress=False, resume=True)
    with pytest.raises(UserError, match=r"stopped on NaN/inf.*choose another --out"):
        runner.train(cfg, out, progress=False)


# ----------------------------------------------------------------------------- every registered agent

# Each agent's program compiles once (its 3-episode chunk serves both runs below).
AGENT_SMOKE = {"train.seeds": 1, "train.episodes": 6, "train.chunk_episodes": 3, "apf.min_trajectories": 2}


@pytest.fixture(scope="module", params=list(agents.REGISTRY))
def agent_run(request, smoke_cfg, tmp_path_factory):
    cfg = smoke_cfg.replace(**{"agent.algorithm": request.param, **AGENT_SMOKE})
    out = str(tmp_path_factory.mktemp(request.param))
    return cfg, out, runner.train(cfg, out, progress=False)


def test_each_agent_trains_on_the_smoke_task_with_and_without_apf(agent_run):
    cfg, out, m = agent_run
    algorithm = cfg.agent.algorithm
    saved = run_files.read_metrics(out)
    assert saved["agents"].tolist() == [algorithm, f"apf_{algorithm}"]
    for k in KEYS:
        assert saved[k].shape == (2, 1, 6), k
    _check_task_rules(cfg, m)
    want = _expected_apf_updates(m["env_return"][1, 0], cfg.apf.queue_capacity, cfg.apf.min_trajectories)
    np.testing.assert_array_equal(m["apf_updates"][1, 0], want)
    # the agents learn in every episode that ends with a batch in the buffer, and only there
    for a in range(2):
        learning = np.cumsum(m["length"][a, 0]) >= cfg.agent.batch_size
        assert learning.sum() >= 4
        assert np.all(m["critic_loss"][a, 0][learning] > 0) and np.all(m["critic_loss"][a, 0][~learning] == 0)
    # the final greedy actors, which export (and render) take for every agent
    from apfjax.policies import actors, export

    assert actors.read_meta(out)["episodes_done"] == 6
    greedy = actors.load(out, f"apf_{algorithm}", 0)
    with np.load(export.export(out, os.path.join(out, "exported"), f"apf_{algorithm}", 0)["weights"]) as npz:
        np.testing.assert_array_equal(npz["w0"], actors.layers(greedy.params)[0][:6])


def test_each_agent_gives_the_same_numbers_for_the_same_seed(agent_run, tmp_path):
    cfg, _, first = agent_run
    again = runner.train(cfg, str(tmp_path / "again"), progress=False)
    _same(first, again, KEYS + ("critic_loss", "apf_loss"))
    other = runner.train(cfg.replace(**{"train.seed": 3}), str(tmp_path / "other"), progress=False)
    assert not np.array_equal(first["env_return"], other["env_return"])


def test_agent_names_follow_the_algorithm(tmp_path):
    cfg = config.load(SMOKE, {"agent.algorithm": "td3"})
    assert cfg.agents == ("td3", "apf_td3") and cfg.train.apf == (False, True)
    assert config.load(SMOKE, {"agent.algorithm": "sac", "train.apf": [True]}).agents == ("apf_sac",)
    # a list of agent names is read as APF flags for the algorithm
    assert config.load(SMOKE, {"train.agents": ["apf_ddpg", "ddpg"]}).train.apf == (True, False)
    assert config.load(SMOKE, {"agent.algorithm": "td3", "train.agents": ["td3"]}).agents == ("td3",)
    paper_run = os.path.join(ROOT, "results", "gpu_paper", "config.yaml")
    if os.path.exists(paper_run):  # a config.yaml that names its agents
        with open(paper_run) as fh:
            assert config.from_dict(yaml.safe_load(fh)).agents == ("ddpg", "apf_ddpg")
    with pytest.raises(config.ConfigError, match=r"train\.agents=\['ddpg', 'apf_ddpg'\].*\['td3', 'apf_td3'\]"):
        config.load(SMOKE, {"agent.algorithm": "td3", "train.agents": ["ddpg", "apf_ddpg"]})
    # an override of either replaces the other one from the file; one mapping with both must agree
    assert config.load(SMOKE, {"train.agents": ["ddpg"], "train.apf": [True]}).agents == ("apf_ddpg",)
    assert config.from_dict({"train": {"agents": ["apf_ddpg"], "apf": [True]}}).agents == ("apf_ddpg",)
    child = tmp_path / "child.yaml"
    child.write_text(f"extends: {SMOKE}\nagent: {{algorithm: sac}}\ntrain: {{agents: [apf_sac]}}\n")
    assert config.load(str(child)).agents == ("apf_sac",)
    with pytest.raises(config.ConfigError, match=r"train\.agents.*train\.apf.*disagree"):
        config.from_dict({"train": {"agents": ["ddpg"], "apf": [True]}})
    for bad in ([], [True, True], ["on"], [1]):
        with pytest.raises(config.ConfigError, match=r"train\.apf=.*\[false, true\]"):
            config.load(SMOKE, {"train.apf": bad})
    with pytest.raises(config.ConfigError, match=r"agent\.algorithm='ppo'.*" + re.escape(str(list(agents.REGISTRY)))):
        config.load(SMOKE, {"agent.algorithm": "ppo"})
    with pytest.raises(config.ConfigError, match=r"sac\.log_std_min=2\.0 must be < sac\.log_std_max=2\.0"):
        config.load(SMOKE, {"sac.log_std_min": 2.0})
    with pytest.raises(config.ConfigError, match=r"unknown config key 'td3\.delay'.*policy_delay"):
        config.load(SMOKE, {"td3.delay": 3})


def test_bad_config_errors_name_the_key_and_allowed_values(tmp_path):
    with pytest.raises(config.ConfigError, match=r"agent\.actr_lr.*allowed keys in 'agent'.*actor_lr"):
        config.load(SMOKE, {"agent.actr_lr": 0.1})
    with pytest.raises(config.ConfigError, match=r"agent\.exploration='greedy'.*\['epsilon_greedy', 'gaussian'\]"):
        config.load(SMOKE, {"agent.exploration": "greedy"})
    with pytest.raises(config.ConfigError, match=r"agent\.gamma=1\.5 is out of range"):
        config.load(SMOKE, {"agent.gamma": 1.5})
    with pytest.raises(config.ConfigError, match=r"train\.seeds=.*must be of type int"):
        config.load(SMOKE, {"train.seeds": "two"})
    with pytest.raises(config.ConfigError, match=r"env\.goal='box'.*authors_code"):
        config.load(SMOKE, {"env.goal": "box"})
    for bad in ([0.25, 0.5], [1.0], [0.5, True], "half"):
        with pytest.raises(config.ConfigError, match=r"train\.compaction=.*(fractions in \(0, 1\).*strictly decreasing|type tuple)"):
            config.load(SMOKE, {"train.compaction": bad})
    assert config.load(SMOKE, {"train.compaction": [0.6, 0.3]}).train.compaction == (0.6, 0.3)
    with pytest.raises(config.ConfigError, match="unknown config key 'trian'"):
        config.from_dict({"trian": {}})
    path = tmp_path / "bad.yaml"
    path.write_text("extends: " + SMOKE + "\napf:\n  shaping: later\n")
    with pytest.raises(config.ConfigError, match=r"apf\.shaping='later'.*\['collection', 'update'\]"):
        config.load(str(path))
    cli = subprocess.run([sys.executable, "run.py", "--config", SMOKE, "--set", "env.collision=none"],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert cli.returncode != 0 and "env.collision='none'" in cli.stderr and "'authors', 'full'" in cli.stderr


def test_presets_load_and_differ_where_the_spec_says():
    paper = config.load(os.path.join(ROOT, "configs", "paper.yaml"))
    authors = config.load(os.path.join(ROOT, "configs", "authors_code.yaml"))
    assert paper == config.Config()  # the dataclass defaults are the paper's text
    assert (paper.agent.actor_lr, paper.agent.critic_lr, paper.apf.lr) == (0.01, 0.02, 0.02)
    assert (authors.agent.actor_lr, authors.agent.critic_lr, authors.apf.lr) == (0.001, 0.002, 0.002)
    assert (authors.apf.cell, authors.apf.potential_state, authors.apf.gamma_f) == (0.01, "tip_goal", 0.99)
    assert authors.apf.warmup_updates == 100 and authors.agent.exploration == "gaussian"
    assert (authors.env.goal, authors.env.observation, authors.env.step_mode) == ("box", "authors_code", "dynamic")


def test_pure_train_function_is_jittable_and_deterministic(smoke_cfg, smoke_run):
    """train(config, rng) is pure and jittable. It is a different XLA program from the
    runner's chunks (init and all episodes in one call), so it rounds differently in
    the last bit: it matches the runner exactly at first, then only statistically."""
    _, full = smoke_run
    cfg = smoke_cfg
    fn = jax.jit(pure_train, static_argnums=0)
    first = jax.device_get(fn(cfg, jax.random.PRNGKey(0))[1])
    second = jax.device_get(fn(cfg, jax.random.PRNGKey(0))[1])
    for a, b in zip(first, second):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    ret = np.asarray(first.env_return).T.reshape(2, cfg.train.seeds, cfg.train.episodes)
    np.testing.assert_array_equal(ret[..., :3], full["env_return"][..., :3])
    assert np.asarray(first.apf_updates)[-1].tolist() == full["apf_updates"][..., -1].reshape(-1).tolist()


SHARDED = r"""
import apfjax  # the XLA flags and the compile cache, before JAX starts
import jax, numpy as np
from apfjax import config
from apfjax.host import runner
assert len(jax.devices()) == 4, jax.devices()
cfg = config.load({smoke!r})
out = {out!r}
agents, seeds = list(cfg.agents), cfg.train.seeds

def alone(agent, first, n, name):
    one = cfg.replace(**{{"train.apf": [agent.startswith("apf_")], "train.seeds": n, "train.seed": first}})
    return runner.train(one, out + '/' + name, progress=False, n_devices=1)

def stack(parts):  # parts[agent][block] of (1, n, E) -> (A, S, E)
    return {{k: np.concatenate([np.concatenate([p[k] for p in row], axis=1) for row in parts], axis=0)
            for k in parts[0][0]}}

lone = stack([[alone(a, s, 1, f'lone_{{a}}_{{s}}') for s in range(seeds)] for a in agents])
pairs = stack([[alone(a, 0, seeds, f'pair_{{a}}')] for a in agents])
full = runner.train(cfg, out + '/d4', progress=False, n_devices=4)
runner.train(cfg, out + '/d4r', progress=False, n_devices=4, stop_after_chunks=1)
resumed = runner.train(cfg, out + '/d4r', progress=False, n_devices=4, resume=True)
padded = runner.train(cfg, out + '/d3', progress=False, n_devices=3)
runs = [('lone', lone), ('pairs', pairs), ('full', full), ('resumed', resumed), ('padded', padded)]
np.savez(out + '/sharded.npz', **{{f'{{n}}_{{k}}': v for n, m in runs for k, v in m.items()}})
"""


def test_sharded_runs_equal_single_device(tmp_path):
    """Sharding changes nothing but where a run computes. On XLA:CPU a run's last bits
    can depend on the size of the batch it is stepped in, so each sharded layout is
    compared, bitwise, with single-device runs of the same per-device batch: 4 fake CPU
    devices (1 run each), the same interrupted and resumed, against the runs trained
    alone; 3 devices (4 runs padded to 6, 2 per device: the two seeds of one agent)
    against each agent's two seeds trained together. The references run in the same
    process: XLA:CPU compiles for a 4-device client slightly differently from a
    1-device one, so numbers are compared within one client configuration."""
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4").strip()
    # A compile cache of its own: every entry comes from this 4-device client (never a
    # 1-device client's), and a program compiled here once is read back, not compiled
    # again, by the next layout that runs it (the 4-run init of the 4- and 3-device runs).
    env["APFJAX_CACHE_DIR"] = str(tmp_path / "cache")
    script = SHARDED.format(root=ROOT, smoke=SMOKE, out=str(tmp_path))
    proc = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    with np.load(tmp_path / "sharded.npz") as data:
        keys = KEYS + run_files.GREEDY_NAMES  # the greedy evaluation too: each device evaluates its own runs
        got = {n: {k: data[f"{n}_{k}"] for k in keys} for n in ("lone", "pairs", "full", "resumed", "padded")}
    assert got["lone"]["env_return"].shape == (2, 2, 20)
    for name, reference in (("full", "lone"), ("resumed", "lone"), ("padded", "pairs")):
        try:
            _same(got[reference], got[name], keys)
        except AssertionError as err:
            raise AssertionError(f"{name} run differs from the {reference} single-device runs: {err}") from None


def test_every_committed_results_config_still_loads():
    """`python run.py --config results/X/config.yaml` reruns each committed result: its
    config loads, and it states the switches it ran with rather than taking new defaults."""
    results = os.path.join(ROOT, "results")
    found = sorted(d for d in os.listdir(results) if os.path.isfile(os.path.join(results, d, "config.yaml")))
    assert found, "no committed results"
    for d in found:
        text = open(os.path.join(results, d, "config.yaml")).read()
        cfg = config.load(os.path.join(results, d, "config.yaml"))
        for field in ("split:", "matmul_precision:", "collision_check:"):
            assert field in text, (d, field)
        assert cfg.train.seeds >= 1, d
