"""Looking at a run during and after training: TensorBoard scalars read back against
metrics.npz and the checkpoints' metrics, the checkpoints train.keep_checkpoints
keeps, `evaluate` against a Python loop over the Gymnasium env (C MuJoCo) driven by
the numpy policy, from the final actors and from a checkpoint whose actors are read
with orbax alone, over fixed and box goals, its statistics against hand formulas, and
the CLI of evaluate and of render / export --checkpoint (refusals write nothing).

One smoke run (2 seeds, 6 episodes in chunks of 2, 3 checkpoints kept) serves every
test; the CLI commands run in one process per batch (``cli_steps``).
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import shutil

import numpy as np
import pytest

from apfjax import config, io_utils, run_files
from apfjax.analysis import evaluation, stats
from apfjax.host import evaluate as host_evaluate, runner
from apfjax.policies import actors as policy, export

import tfevents
from test_cli import assert_refused, cli_steps, ok, tree

gymnasium = pytest.importorskip("gymnasium", reason="gymnasium is in the test extra: pip install -e '.[test]'")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMOKE = os.path.join(ROOT, "configs", "smoke.yaml")
SHAPE = {"train.episodes": 6, "train.chunk_episodes": 2, "train.keep_checkpoints": 3}
EVALUATION_GOAL_SEED = 20_250_925  # the evaluation's goal keys, as documented in rollout.py


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("monitoring")
    out, tb = root / "run", root / "tb"
    result = runner.train(config.load(SMOKE, SHAPE), str(out), tensorboard=str(tb), progress=False)
    return out, tb, result


def _raw_checkpoint(run_dir, step: int, item: str) -> dict:
    """One item of an orbax checkpoint read with orbax alone (no apfjax structure)."""
    import orbax.checkpoint as ocp

    return ocp.StandardCheckpointer().restore(os.path.join(run_dir, "checkpoints", str(step), item))


def _raw_actor_weights(run_dir, step: int, run: int) -> list[np.ndarray]:
    mlp = _raw_checkpoint(run_dir, step, "state")["agent"]["actor"]["params"]["MLP_0"]
    return [np.asarray(mlp[f"Affine_{i}"]["w"][run]) for i in range(len(mlp))]


def _gym_episodes(cfg, act, goals) -> dict:
    """``act(obs) -> action`` (a numpy policy) in a Python loop over the Gymnasium env,
    one episode per goal (None: the env's own fixed goal)."""
    from envs.gym import BaxterReachEnv

    env = BaxterReachEnv(cfg.env)
    out = {k: [] for k in evaluation.EPISODE_ARRAYS}
    for goal in goals:
        obs, info = env.reset(options=None if goal is None else {"goal": goal})
        total, steps, done = 0.0, 0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(act(obs))
            total, steps, done = total + reward, steps + 1, terminated or truncated
        for k, v in (("env_return", total), ("success", info["success"]), ("final_distance", info["distance"]),
                     ("length", steps)):
            out[k].append(v)
    return {k: np.asarray(v) for k, v in out.items()}


def _exported_act(folder):
    """``act`` of the numpy-only module that ``run.py export`` wrote into ``folder``."""
    spec = importlib.util.spec_from_file_location(f"exported_{abs(hash(str(folder)))}",
                                                  os.path.join(folder, export.MODULE))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.act


def _numpy_act(weights):
    return lambda obs: policy.numpy_act(weights, obs)


def _assert_episodes_equal(got: dict, want: dict, what: str) -> None:
    np.testing.assert_array_equal(got["length"], want["length"], err_msg=what)
    np.testing.assert_array_equal(got["success"], want["success"], err_msg=what)
    np.testing.assert_allclose(got["env_return"], want["env_return"], atol=1e-4, err_msg=what)
    np.testing.assert_allclose(got["final_distance"], want["final_distance"], atol=1e-4, err_msg=what)


def _run_episodes(result: dict, agent: str, seed: int) -> dict:
    entry = next(r for r in result["runs"] if r["agent"] == agent and r["seed"] == seed)
    return {k: np.asarray(v) for k, v in entry["per_episode"].items()}


# ------------------------------------------------------------------ checkpoints kept, TensorBoard
def test_keep_checkpoints_keeps_that_many_and_may_change_on_resume(run):
    out, _, _ = run
    assert run_files.checkpoint_steps(str(out)) == [2, 4, 6]  # the default, 2, would have deleted 2
    cfg = run_files.read_config(str(out))
    assert config.resume_conflicts(cfg, cfg.replace(**{"train.keep_checkpoints": 1})) == []
    assert config.resume_conflicts(cfg, cfg.replace(**{"train.keep_checkpoints": 1, "train.seeds": 3})) == [
        "train.seeds: 2 -> 3"]
    assert config.program_key(cfg) == config.program_key(cfg.replace(**{"train.keep_checkpoints": 9}))
    with pytest.raises(config.ConfigError, match="train.keep_checkpoints=0"):
        cfg.replace(**{"train.keep_checkpoints": 0})


def test_tensorboard_holds_each_seed_and_the_mean_over_seeds_of_every_episode(run):
    """Every metric of every episode, per seed and as the mean over seeds; the agent
    without APF (ddpg) has no apf_loss and apf_updates series (they would be all 0)."""
    out, tb, _ = run
    m = run_files.read_metrics(str(out))
    losses = _raw_checkpoint(out, 6, "episode_metrics")  # (runs, episodes), runs agent-major
    for a, agent in enumerate(m["agents"]):
        apf = agent.startswith("apf_")
        metric_names = [k for k in run_files.METRIC_NAMES if apf or k != "apf_updates"]
        loss_names = ["critic_loss", "apf_loss"] if apf else ["critic_loss"]
        seeds = [tfevents.scalars(tb / agent / f"seed_{s}") for s in range(2)]
        for s, got in enumerate(seeds):
            for k in metric_names:
                assert got[k] == {e: float(np.float32(m[k][a, s, e])) for e in range(6)}, (agent, s, k)
            for k in loss_names:
                assert got[k] == {e: float(np.float32(losses[k][a * 2 + s, e])) for e in range(6)}, (agent, s, k)
            assert ("apf_loss" in got, "apf_updates" in got) == (apf, apf), (agent, sorted(got))
        mean = tfevents.scalars(tb / agent / "mean")
        assert sorted(mean) == sorted(seeds[0])
        assert {"success", "shaped_return", "critic_loss"} <= set(mean)
        for k in metric_names:
            want = m[k][a].astype(np.float64).mean(axis=0)
            assert mean[k] == {e: float(np.float32(want[e])) for e in range(6)}, (agent, k)
        for k in loss_names:
            want = np.asarray(losses[k][a * 2:a * 2 + 2], np.float64).mean(axis=0)
            assert mean[k] == {e: float(np.float32(want[e])) for e in range(6)}, (agent, k)
    assert list(m["agents"]) == ["ddpg", "apf_ddpg"]  # one agent of each kind was checked



def test_live_logs_name_seeds_by_their_ids(tmp_path):
    """With train.seed=5 the seeds are ids 5 and 6 in metrics.csv and in the event
    folders, chunk after chunk (no training: made-up metrics of two chunks)."""
    from apfjax.host.live import ChunkLog

    cfg = config.load(SMOKE, {"train.seed": 5})
    rng = np.random.default_rng(0)
    metrics = {k: rng.integers(0, 3, (2, 2, 4)).astype(np.float32) for k in run_files.METRIC_NAMES}
    metrics["finite"] = np.ones((2, 2, 4), bool)
    out, tb = tmp_path / "run", tmp_path / "tb"
    out.mkdir()
    log = ChunkLog(str(out), cfg, tensorboard=str(tb))
    log.chunk(metrics, 0, 2)
    log.chunk(metrics, 2, 4)
    log.close()
    rows = [line.split(",") for line in (out / "metrics.csv").read_text().splitlines()[1:]]
    assert sorted({int(r[1]) for r in rows}) == [5, 6] and len(rows) == 2 * 2 * 4
    for a, agent in enumerate(cfg.agents):
        assert sorted(os.listdir(tb / agent)) == ["mean", "seed_5", "seed_6"]
        for s, seed_id in enumerate((5, 6)):
            got = tfevents.scalars(tb / agent / f"seed_{seed_id}")["env_return"]
            assert got == {e: float(metrics["env_return"][a, s, e]) for e in range(4)}, (agent, seed_id)

# ------------------------------------------------------------------ evaluate against independent computations
@pytest.fixture(scope="module")
def evaluated(run):
    out, _, _ = run
    final, _ = host_evaluate.evaluate(str(out), say=lambda line: None)
    early, _ = host_evaluate.evaluate(str(out), checkpoint=2, say=lambda line: None)
    return final, early


def test_evaluate_equals_a_gym_loop_with_the_exported_numpy_policy(run, evaluated, tmp_path):
    """Kinematic mode, the fixed goal: per run, evaluate's episode is the Python loop's
    over the Gymnasium env (C MuJoCo), driven by the numpy-only module that export
    writes for the final actors, and by the actors of checkpoint 2 read by orbax alone
    (actors.numpy_act)."""
    out, _, _ = run
    final, early = evaluated
    cfg = config.load(str(out / "config.yaml"))
    assert cfg.env.step_mode == "kinematic"
    assert final["episodes_done"] == 6 and early["episodes_done"] == 2 and early["policies"] == "checkpoint 2"
    for a, agent in enumerate(cfg.agents):
        for s in range(2):
            folder = tmp_path / f"{agent}_{s}"
            export.export(str(out), str(folder), agent, s)  # what `run.py export` calls
            _assert_episodes_equal(_run_episodes(final, agent, s), _gym_episodes(cfg, _exported_act(folder), [None]),
                                   f"{agent} seed {s}, final")
            raw = _raw_actor_weights(out, 2, a * 2 + s)
            _assert_episodes_equal(_run_episodes(early, agent, s), _gym_episodes(cfg, _numpy_act(raw), [None]),
                                   f"{agent} seed {s}, checkpoint 2")
    # the policies changed between the checkpoints (else the second comparison shows nothing)
    assert not np.array_equal(raw[0], _raw_actor_weights(out, 6, 3)[0])


def test_evaluate_towards_the_fixed_goal_repeats_the_greedy_evaluation(run, evaluated):
    out, _, _ = run
    final, _ = evaluated
    m = run_files.read_metrics(str(out))
    for a, agent in enumerate(m["agents"]):
        for s in range(2):
            got = _run_episodes(final, agent, s)
            np.testing.assert_array_equal(got["success"], m["greedy_success"][a, s])
            np.testing.assert_allclose(got["final_distance"], m["greedy_final_distance"][a, s], atol=1e-6)
    assert final["episodes_per_run"] == 1 and final["goals"] == "fixed"


def _box_run(out) -> config.Config:
    """A run directory ``out`` of untrained actors (their own initial weights) that
    observe the goal, trained towards box goals; returns its config."""
    import jax

    from apfjax.core.networks import Actor

    cfg = config.load(SMOKE, {"env.goal": "box", "env.observation": "authors_code"})
    out.mkdir()
    io_utils.write_text(str(out / "config.yaml"), config.dump(cfg))
    net = Actor(tuple(cfg.agent.actor_hidden), 3)
    params = jax.vmap(lambda k: net.init(k, np.zeros(9, np.float32)))(jax.random.split(jax.random.PRNGKey(3), 4))
    policy.write(str(out), cfg, cfg.agents, 2, params, cfg.agent.actor_hidden, 0, 9, 3)
    return cfg


def test_evaluate_over_box_goals_equals_a_gym_loop_towards_the_same_goals(tmp_path):
    """A run directory of untrained actors that observe the goal: N box goals, goal k
    from the documented key, the greedy evaluation's first N goals. Towards the fixed
    goal first: the box-goal evaluation, in a file of its own, keeps that one's."""
    import jax

    from apfjax.policies import rollout
    from envs.baxter_reach import BaxterReach

    out = tmp_path / "box"
    cfg = _box_run(out)
    fixed, fixed_path = host_evaluate.evaluate(str(out), goals="fixed", say=lambda line: None)
    assert fixed_path == str(out / "evaluate_fixed-goal.json") and fixed["goals"] == "fixed"
    kept = (out / "evaluate_fixed-goal.json").read_bytes()
    result, path = host_evaluate.evaluate(str(out), episodes=5, say=lambda line: None)
    assert result["goals"] == "box" and result["episodes_per_run"] == 5
    assert path == str(out / "evaluate_5-episodes.json") and (out / "evaluate_fixed-goal.json").read_bytes() == kept
    assert sorted(p.name for p in out.glob("evaluate*.json")) == ["evaluate_5-episodes.json",
                                                                  "evaluate_fixed-goal.json"]
    with open(out / "evaluate_fixed-goal.json") as fh:
        assert json.load(fh)["goals"] == "fixed" and len(fixed["runs"]) == 4

    env = BaxterReach(cfg.env)
    goals = np.stack([np.asarray(env.sample_goal(jax.random.fold_in(jax.random.PRNGKey(EVALUATION_GOAL_SEED), k)))
                      for k in range(5)])
    np.testing.assert_array_equal(goals, rollout.evaluation_goals(cfg)[:5])
    assert len({tuple(g) for g in goals}) == 5
    for a, agent in enumerate(cfg.agents):
        for s in range(2):
            weights = policy.layers(policy.load(str(out), agent, s).params)
            _assert_episodes_equal(_run_episodes(result, agent, s), _gym_episodes(cfg, _numpy_act(weights), goals),
                                   f"{agent} seed {s}")


def test_each_choice_of_an_evaluation_names_its_file(tmp_path):
    """evaluate.json for the defaults (every run's final policy, the run's own goals,
    their default episodes: 1 towards a fixed goal, 100 box goals); each choice that
    differs adds to the name, so no two evaluations share a file."""
    own = config.load(SMOKE, {"env.goal": "box", "env.observation": "authors_code"})
    fixed = own.replace(**{"env.goal": "fixed"})
    d = str(tmp_path)
    name = lambda cfg, agents, seeds, n, checkpoint=None: os.path.basename(run_files.evaluation_path(
        d, checkpoint, **host_evaluate.choices(own, cfg, agents, seeds, n, 100 if cfg.env.goal == "box" else 1)))
    both, seeds = ["ddpg", "apf_ddpg"], [0, 1]
    assert name(own, both, seeds, 100) == "evaluate.json"
    assert name(fixed, both, seeds, 1) == "evaluate_fixed-goal.json"
    assert name(own, both, seeds, 200) == "evaluate_200-episodes.json"
    assert name(own, both, [1], 100) == "evaluate_seed1.json"
    assert name(own, ["apf_ddpg"], seeds, 100, checkpoint=4) == "evaluate_checkpoint4_apf_ddpg.json"
    assert name(fixed, ["ddpg"], [0], 1, checkpoint=2) == "evaluate_checkpoint2_ddpg_seed0_fixed-goal.json"
    paper = config.load(SMOKE)  # a fixed goal of its own: --goals box on it is refused; fixed is the default
    assert host_evaluate.choices(paper, paper, both, seeds, 1, 1) == dict(agent=None, seed=None, goals=None,
                                                                          episodes=None)
    assert os.path.basename(run_files.evaluation_path(d, None, goals="box", episodes=200)) == \
        "evaluate_box-goals_200-episodes.json"


def test_evaluation_statistics_by_hand():
    z = 1.959963984540054  # the standard normal's 97.5% quantile

    def wilson(k, n):
        centre, half = (k + z * z / 2) / (n + z * z), z / (n + z * z) * math.sqrt(k * (n - k) / n + z * z / 4)
        return centre - half, centre + half

    for k, n in ((0, 1), (1, 1), (3, 10), (10, 10), (37, 100)):
        rate, lo, hi = stats.wilson_interval(k, n, 0.95)
        assert rate == k / n and (lo, hi) == pytest.approx(wilson(k, n), abs=1e-9), (k, n)
    settings = {"ci": 0.95, "bootstrap_samples": 500, "seed": 0}
    eps = {"env_return": np.array([-3.0, 5.0, 7.0, 1.0]), "success": np.array([False, True, True, False]),
           "final_distance": np.array([0.3, 0.05, 0.08, 0.2]), "length": np.array([30, 4, 6, 30])}
    entry = evaluation.run_entry(eps, settings)
    assert entry["mean_return"] == 2.5 and entry["successes"] == 2
    assert (entry["success_rate"]["ci_low"], entry["success_rate"]["ci_high"]) == pytest.approx(wilson(2, 4))
    draws = np.random.default_rng(0).integers(0, 4, size=(500, 4))  # the documented bootstrap draws
    boot = eps["final_distance"][draws].mean(axis=1)
    assert entry["final_distance"]["mean"] == pytest.approx(0.1575)
    assert (entry["final_distance"]["ci_low"], entry["final_distance"]["ci_high"]) == pytest.approx(
        tuple(np.quantile(boot, [0.025, 0.975])))
    one = {k: v[:1] for k, v in eps.items()}
    single = evaluation.run_entry(one, settings)
    assert single["final_distance"]["ci_low"] is None and single["episodes"] == 1
    # an agent: with one episode per seed, the seeds at the goal are binomial: Wilson over seeds
    seeds = [evaluation.run_entry({k: v[i:i + 1] for k, v in eps.items()}, settings) for i in range(4)]
    agent = evaluation.agent_entry(seeds, settings)
    assert agent["success_rate"]["interval"] == "wilson over seeds"
    assert (agent["success_rate"]["ci_low"], agent["success_rate"]["ci_high"]) == pytest.approx(wilson(2, 4))
    # with several episodes per seed, a bootstrap over the seeds' rates
    agent = evaluation.agent_entry([entry, single], settings)
    rates = np.array([0.5, 0.0])
    boot = rates[np.random.default_rng(0).integers(0, 2, size=(500, 2))].mean(axis=1)
    assert agent["success_rate"]["interval"] == "bootstrap over seeds" and agent["success_rate"]["mean"] == 0.25
    assert (agent["success_rate"]["ci_low"], agent["success_rate"]["ci_high"]) == pytest.approx(
        tuple(np.quantile(boot, [0.025, 0.975])))


# ------------------------------------------------------------------ the command line
def _gl_available() -> bool:
    try:
        import mujoco

        from apfjax.policies import render

        render.make_renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 16, 16).close()
    except Exception:
        return False
    return True


def test_evaluate_render_and_export_from_the_command_line(run, evaluated, tmp_path):
    out, _, _ = run
    unfinished = tmp_path / "unfinished"  # a run mid-training: checkpoints, no actors.npz yet
    shutil.copytree(out, unfinished, ignore=shutil.ignore_patterns("actors.npz", "evaluate*.json"))
    empty = tmp_path / "empty"
    empty.mkdir()
    held = tmp_path / "held"  # a run whose render files without --out are there already
    shutil.copytree(out, held, ignore=shutil.ignore_patterns("render_*"))
    from apfjax.policies.clip_files import clip_path

    clips = [clip_path(run_files.render_path(str(held), agent, seed, tag))
             for agent, seed, tag in (("apf_ddpg", 0, ""), ("ddpg", 1, "_checkpoint2"))]
    for clip in clips:
        io_utils.write_text(clip, "an earlier clip")
    exported = tmp_path / "exported"
    refusals = {
        "render_default_file_exists": (["render", held], [f"{clips[0]} already exists", "--force to overwrite it"]),
        "render_checkpoint_default_file_exists": (["render", held, "--checkpoint", 2, "--agent", "ddpg", "--seed", 1],
                                                  [f"{clips[1]} already exists", "--out another file"]),
        "missing_checkpoint": (["evaluate", out, "--checkpoint", 3], ["--checkpoint 3", "allowed: 2, 4, 6"]),
        "box_goals_unobserved": (["evaluate", out, "--goals", "box"],
                                 ["--goals box", "env.observation='paper'", "allowed: --goals fixed"]),
        "unknown_agent": (["evaluate", out, "--agent", "td3"], ["--agent 'td3'", "allowed: ['ddpg', 'apf_ddpg']"]),
        "seed_out_of_range": (["evaluate", out, "--seed", 2], ["--seed 2 is not a seed of this run; allowed: 0..1"]),
        "no_episodes": (["evaluate", out, "--episodes", 0], ["--episodes 0", ">= 1"]),
        "not_a_run": (["evaluate", empty], ["no config.yaml", "allowed: a run directory"]),
        "not_finished": (["evaluate", unfinished], ["no actors.npz", "--checkpoint with one of [2, 4, 6]"]),
        "export_missing_checkpoint": (["export", out, "--checkpoint", 5, "--out", tmp_path / "not_exported"],
                                      ["--checkpoint 5", "allowed: 2, 4, 6"]),
        "render_missing_checkpoint": (["render", out, "--checkpoint", 5], ["--checkpoint 5", "allowed: 2, 4, 6"]),
        "render_without_checkpoints": (["render", empty, "--checkpoint", 2], ["no config.yaml"]),
    }
    done, mid = tmp_path / "done", tmp_path / "mid"  # the commands that write, on copies
    steps = [("copy", out, done), ("copy", unfinished, mid),
             ["evaluate", done, "--episodes", 3],
             ["evaluate", mid, "--checkpoint", 4, "--agent", "apf_ddpg", "--seed", 1],
             ["export", done, "--checkpoint", 2, "--agent", "ddpg", "--seed", 1, "--out", exported]]
    before = [tree(d) for d in (out, unfinished, empty, held)]
    procs = cli_steps(tmp_path / "output", *(argv for argv, _ in refusals.values()), *steps)
    for (name, (_, needles)), proc in zip(refusals.items(), procs):
        assert_refused(proc, *needles)
    assert [tree(d) for d in (out, unfinished, empty, held)] == before and not (tmp_path / "not_exported").exists()
    procs = [ok(p) for p in procs[len(refusals):]]
    out, unfinished = done, mid

    text = procs[0].stdout
    assert "note: --episodes 3: the goal is fixed and the env deterministic" in text
    table = [line for line in text.splitlines() if line.startswith(("ddpg ", "apf_ddpg "))]
    assert len(table) == 6 and sum("all" in line.split()[1] for line in table) == 2, text
    with open(out / "evaluate.json") as fh:
        saved = json.load(fh)
    assert saved["episodes_per_run"] == 1 and saved["requested_episodes"] == 3 and len(saved["runs"]) == 4
    m = run_files.read_metrics(str(out))
    for r in saved["runs"]:
        a = list(m["agents"]).index(r["agent"])
        assert r["per_episode"]["final_distance"] == pytest.approx(m["greedy_final_distance"][a, r["seed"]],
                                                                   abs=1e-6)

    with open(unfinished / "evaluate_checkpoint4_apf_ddpg_seed1.json") as fh:
        picked = json.load(fh)
    assert [(r["agent"], r["seed"]) for r in picked["runs"]] == [("apf_ddpg", 1)]
    assert picked["episodes_done"] == 4 and not (unfinished / "evaluate.json").exists()

    with np.load(exported / "actor.npz") as npz:
        for i, w in enumerate(_raw_actor_weights(out, 2, 1)):  # ddpg seed 1 is run 1
            n_in = npz[f"w{i}"].shape[0]
            np.testing.assert_array_equal(npz[f"w{i}"], w[:n_in])
            np.testing.assert_array_equal(npz[f"b{i}"], w[n_in])
    with open(exported / "policy.json") as fh:
        assert json.load(fh)["episodes_done"] == 2
    assert "after 2 episodes" in (exported / "README.md").read_text()
    # the exported module, stepped in the Gymnasium env, plays evaluate --checkpoint 2's episode
    cfg = config.load(str(out / "config.yaml"))
    _assert_episodes_equal(_run_episodes(evaluated[1], "ddpg", 1), _gym_episodes(cfg, _exported_act(exported), [None]),
                           "run.py export --checkpoint 2, ddpg seed 1")


def test_render_from_a_checkpoint_shows_the_episode_that_evaluate_scores(run, evaluated):
    """render's actor loader for --checkpoint 2 (as the CLI passes it): the clip is named
    after the checkpoint and its episode is the one evaluate scored for that policy."""
    if not _gl_available():
        pytest.skip("no OpenGL backend for mujoco.Renderer")
    from apfjax.host.checkpoint_actors import actor_loader
    from apfjax.policies import render

    out, _, _ = run
    _, early = evaluated
    with actor_loader(str(out), 2) as load:
        path, eps = render.render_run(str(out), "apf_ddpg", 1, 1, None, 32, 24, max_frames=2, load=load,
                                      tag="_checkpoint2")
    assert os.path.basename(path).startswith("render_apf_ddpg_seed1_checkpoint2.") and os.path.getsize(path) > 0
    want = _run_episodes(early, "apf_ddpg", 1)
    np.testing.assert_array_equal(eps["length"], want["length"])
    np.testing.assert_allclose(eps["env_return"], want["env_return"], atol=1e-4)
