"""The greedy evaluation of a run's final policies: the arrays the runner writes, against
a Python loop over the C MuJoCo Gymnasium env driven by the exported numpy actor; its
goals (fixed key, the same for every train.seed, 100 inside the box); resumes, pooling;
and its statistics against a hand computation.

The smoke runs here share the smoke program that the other test modules compile (the
runner caches it per process; subprocesses through the persistent compile cache)."""

from __future__ import annotations

import json
import math
import os
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats as sps

from apfjax import agents, config, io_utils, run_files
from apfjax.training import hparams
from apfjax.training.train import agent_spec
from apfjax.policies import actors as policy, rollout
from apfjax.host import pooling, runner
from apfjax.analysis import greedy as greedy_stats_module
from apfjax.analysis import report
from envs.baxter_reach import CONTROLLED_JOINTS, FIXED_GOAL, GOAL_BOX_HIGH, GOAL_BOX_LOW
from envs.gym import BaxterReachEnv

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMOKE = os.path.join(ROOT, "configs", "smoke.yaml")
GREEDY = ("greedy_success", "greedy_final_distance")


@pytest.fixture(scope="module")
def smoke_cfg():
    return config.load(SMOKE)


@pytest.fixture(scope="module")
def extended(smoke_cfg, tmp_path_factory):
    """A 10-episode smoke run (finished: it has its greedy evaluation), then extended
    by a resume to the smoke config's 20 episodes. Returns (dir, metrics after 10,
    metrics after 20)."""
    out = str(tmp_path_factory.mktemp("greedy_extended"))
    runner.train(smoke_cfg.replace(**{"train.episodes": 10}), out, progress=False)
    ten = run_files.read_metrics(out)
    runner.train(smoke_cfg, out, progress=False, resume=True)
    return out, ten, run_files.read_metrics(out)


def _gym_env(cfg) -> BaxterReachEnv:
    e = cfg.env
    return BaxterReachEnv(step_mode=e.step_mode, goal=e.goal, observation=e.observation, collision=e.collision,
                          max_steps=e.max_steps, time_limit_quirk=e.time_limit_quirk)


def _gym_greedy(cfg, weights: list, goals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(success, final distance) (runs, goals) of greedy episodes in the C MuJoCo env,
    each run acting with ``policy.numpy_act`` on its actor's weight matrices."""
    env = _gym_env(cfg)
    success = np.zeros((len(weights), len(goals)), bool)
    distance = np.zeros((len(weights), len(goals)))
    for r, w in enumerate(weights):
        for g, goal in enumerate(goals):
            obs, info = env.reset(options={"goal": goal})
            done = False
            while not done:
                obs, _, terminated, truncated, info = env.step(policy.numpy_act(w, obs))
                done = terminated or truncated
            success[r, g], distance[r, g] = info["success"], info["distance"]
    return success, distance


# ------------------------------------------------------------------------ the runner's arrays
def test_a_finished_smoke_run_holds_greedy_arrays_equal_to_a_gym_loop(smoke_cfg, extended):
    out, _, final = extended
    assert final["greedy_success"].shape == final["greedy_final_distance"].shape == (2, 2, 1)
    assert final["greedy_success"].dtype == bool and final["greedy_final_distance"].dtype == np.float32
    np.testing.assert_array_equal(rollout.evaluation_goals(smoke_cfg), np.asarray([FIXED_GOAL], np.float32))
    meta = policy.read_meta(out)
    for a, agent in enumerate(meta["agents"]):
        weights = [policy.layers(policy.load(out, agent, s).params) for s in range(meta["seeds"])]
        success, distance = _gym_greedy(smoke_cfg, weights, np.asarray([FIXED_GOAL]))
        np.testing.assert_array_equal(final["greedy_success"][a], success, err_msg=agent)
        np.testing.assert_allclose(final["greedy_final_distance"][a], distance, atol=1e-4, err_msg=agent)
    # greedy.csv: one row per agent, seed and goal
    lines = open(os.path.join(out, "greedy.csv")).read().splitlines()
    assert lines[0] == "agent,seed,goal,greedy_success,greedy_final_distance" and len(lines) == 1 + 4
    row = lines[1 + 1].split(",")  # ddpg, seed 1
    assert row[:3] == ["ddpg", "1", "0"] and row[3] == str(int(final["greedy_success"][0, 1, 0]))
    assert float(row[4]) == pytest.approx(float(final["greedy_final_distance"][0, 1, 0]), rel=1e-5)


def test_an_extending_resume_evaluates_the_new_final_policies(extended):
    _, ten, final = extended
    assert ten["greedy_success"].shape == (2, 2, 1)
    # the 20-episode policies are not the 10-episode ones (the gym loop above checks the 20)
    assert not np.array_equal(ten["greedy_final_distance"], final["greedy_final_distance"])


def test_a_resume_with_nothing_to_train_keeps_them(smoke_cfg, extended, tmp_path):
    out = str(tmp_path / "finished")
    shutil.copytree(extended[0], out)
    before = open(os.path.join(out, "metrics.npz"), "rb").read()
    got = runner.train(smoke_cfg, out, progress=False, resume=True)
    assert open(os.path.join(out, "metrics.npz"), "rb").read() == before
    for k in GREEDY:
        np.testing.assert_array_equal(got[k], extended[2][k])


def test_another_train_seed_meets_the_same_goals(smoke_cfg, extended, tmp_path):
    """Seed id 1 is index 1 of the train.seed=0 run and index 0 of a train.seed=1 run:
    the same training, so the same final policy; the same goals give the same outcome."""
    other = runner.train(smoke_cfg.replace(**{"train.seed": 1}), str(tmp_path / "seed1"), progress=False)
    for k in GREEDY:
        np.testing.assert_array_equal(other[k][:, 0], extended[2][k][:, 1], err_msg=k)


def test_pooled_parts_concatenate_their_seeds(smoke_cfg, extended, tmp_path):
    a, b = extended[0], str(tmp_path / "seeds2-3")
    shutil.copytree(a, b)  # the same numbers, labelled as seed ids 2-3
    io_utils.write_text(os.path.join(b, "config.yaml"), config.dump(smoke_cfg.replace(**{"train.seed": 2})))
    relabelled = dict(run_files.read_metrics(b), seed_ids=np.asarray([2, 3], np.int32))
    np.savez(os.path.join(b, "metrics.npz"), **relabelled)
    st = pooling.pool([a, b], str(tmp_path / "pooled"))
    got = run_files.read_metrics(str(tmp_path / "pooled"))
    for k in GREEDY:
        np.testing.assert_array_equal(got[k], np.concatenate([extended[2][k]] * 2, axis=1), err_msg=k)
    assert st["greedy"]["seeds"] == 4 and st["greedy"]["goals"] == 1
    assert got["seed_ids"].tolist() == st["seed_ids"] == [0, 1, 2, 3]



def test_pooled_parts_keep_every_parts_notes(smoke_cfg, extended, tmp_path):
    """A caveat recorded in any part's run_info.json reaches the pooled run_info.json
    once (in the parts' order) and the pooled report.md."""
    a, b = str(tmp_path / "seeds0-1"), str(tmp_path / "seeds2-3")
    shutil.copytree(extended[0], a)
    shutil.copytree(extended[0], b)
    io_utils.write_text(os.path.join(b, "config.yaml"), config.dump(smoke_cfg.replace(**{"train.seed": 2})))
    np.savez(os.path.join(b, "metrics.npz"),
             **dict(run_files.read_metrics(b), seed_ids=np.asarray([2, 3], np.int32)))
    for d, notes in ((a, ["older collision model"]), (b, ["older collision model", "another caveat"])):
        with open(os.path.join(d, "run_info.json")) as fh:
            info = json.load(fh)
        io_utils.write_json(os.path.join(d, "run_info.json"), dict(info, notes=notes))
    out = str(tmp_path / "pooled")
    pooling.pool([a, b], out)
    with open(os.path.join(out, "run_info.json")) as fh:
        assert json.load(fh)["notes"] == ["older collision model", "another caveat"]
    report = open(os.path.join(out, "report.md")).read()
    assert report.index("older collision model") < report.index("another caveat") < report.index("## ")

# ------------------------------------------------------------------------ the evaluation itself
def _agent_states(cfg, n_runs: int):
    """A fresh DDPG state and HyperParams per run (leading axis (n_runs,))."""
    env = _gym_env(cfg)
    agent = agents.make(agent_spec(cfg), env.observation_space.shape[0], env.action_space.shape[0])
    hp = hparams.stack([cfg] * n_runs)
    keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(n_runs))
    return jax.jit(jax.vmap(agent.init))(keys, hp), hp


def _joint_servo_layers(hidden: tuple, obs_size: int, target: np.ndarray, gain: float) -> list[np.ndarray]:
    """Weight matrices of a ReLU MLP actor that computes tanh(gain (target - q)), q the
    observation's three joint angles (its last three entries): the hidden layers carry
    q+ = relu(q) and q- = relu(-q), the output layer gain (target - q+ + q-)."""
    sizes = [obs_size, *hidden]
    mats = [np.zeros((-(-(n + 1) // 8) * 8, m), np.float32) for n, m in zip(sizes, [*hidden, 3])]
    for j in range(3):
        q = obs_size - 3 + j
        mats[0][q, j], mats[0][q, 3 + j] = 1.0, -1.0
        for w in mats[1:-1]:
            w[j, j], w[3 + j, 3 + j] = 1.0, 1.0
        mats[-1][j, j], mats[-1][3 + j, j] = -gain, gain
        mats[-1][sizes[-1], j] = gain * target[j]  # the bias row
    return mats


def _with_actors(state, layer_lists: dict):
    """``state`` with run r's actor matrices replaced by ``layer_lists[r]``."""
    mlp = jax.tree.map(np.array, state.actor["params"]["MLP_0"])
    for r, mats in layer_lists.items():
        for i, w in enumerate(mats):
            mlp[f"Affine_{i}"]["w"][r] = w
    return state._replace(actor={"params": {"MLP_0": jax.tree.map(jnp.asarray, mlp)}})


def test_success_collision_and_time_limit_match_the_gym_loop(smoke_cfg):
    """Four hand-made actors: a joint servo to a pose at the goal (reaches it in a few
    steps), the same with a weaker gain, a constant action into the body (collides) and
    a fresh network; the evaluation's outcome equals the C MuJoCo loop's."""
    state, hp = _agent_states(smoke_cfg, 4)
    hidden, at_goal = tuple(smoke_cfg.agent.actor_hidden), np.array([-0.99, -1.35, 1.17])
    collide = _joint_servo_layers(hidden, 6, np.zeros(3), 0.0)
    collide[-1][hidden[-1]] = np.arctanh([-0.9, 0.0, 0.9])
    made = {0: _joint_servo_layers(hidden, 6, at_goal, 4.0), 1: _joint_servo_layers(hidden, 6, at_goal, 1.0),
            2: collide}
    state = _with_actors(state, made)
    success, distance = rollout.evaluate_agents(smoke_cfg, state, hp)
    weights = [made.get(r) or policy.layers(jax.tree.map(lambda x: np.asarray(x[r]), state.actor)) for r in range(4)]
    want_success, want_distance = _gym_greedy(smoke_cfg, weights, np.asarray([FIXED_GOAL]))
    assert want_success[:, 0].tolist() == [True, True, False, False]
    assert _gym_outcome_collides(smoke_cfg, collide)
    np.testing.assert_array_equal(success, want_success)
    np.testing.assert_allclose(distance, want_distance, atol=1e-4)


def _gym_outcome_collides(cfg, mats) -> bool:
    env = _gym_env(cfg)
    obs, info = env.reset()
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy.numpy_act(mats, obs))
        done = terminated or truncated
    return bool(info["collision"])


def test_box_goals_are_100_distinct_goals_in_the_box_whatever_the_train_seed(smoke_cfg):
    box = smoke_cfg.replace(**{"env.goal": "box", "env.observation": "authors_code"})
    goals = rollout.evaluation_goals(box)
    assert goals.shape == (rollout.BOX_GOALS, 3) == (100, 3)
    assert len({tuple(g) for g in goals}) == 100
    c = s = math.sqrt(0.5)  # the box is turned by +45° about z: turn back, then compare with its bounds
    local = np.stack([c * goals[:, 0] + s * goals[:, 1], -s * goals[:, 0] + c * goals[:, 1], goals[:, 2]], 1)
    assert np.all(local >= np.asarray(GOAL_BOX_LOW) - 1e-6) and np.all(local <= np.asarray(GOAL_BOX_HIGH) + 1e-6)
    for other in ({"train.seed": 7}, {"train.seeds": 5, "agent.actor_lr": 0.5}):
        np.testing.assert_array_equal(rollout.evaluation_goals(box.replace(**other)), goals)


def test_box_evaluation_runs_each_goal_like_the_gym_loop(smoke_cfg, monkeypatch):
    """Three runs × 100 goals, stepped (as on the CPU for many worlds) in blocks of at
    most 200 worlds: two blocks of two runs, the second padded with a copy."""
    monkeypatch.setattr(rollout, "CPU_WORLDS_PER_BLOCK", 200)
    monkeypatch.setattr(rollout, "_EVALUATORS", {})  # a program traced with that block size
    box = smoke_cfg.replace(**{"env.goal": "box", "env.observation": "authors_code"})
    assert rollout._runs_per_block(3, 100) == 2
    state, hp = _agent_states(box, 3)
    success, distance = rollout.evaluate_agents(box, state, hp)
    assert success.shape == distance.shape == (3, 100)
    weights = [policy.layers(jax.tree.map(lambda x: np.asarray(x[r]), state.actor)) for r in range(3)]
    want_success, want_distance = _gym_greedy(box, weights, rollout.evaluation_goals(box))
    np.testing.assert_array_equal(success, want_success)
    np.testing.assert_allclose(distance, want_distance, atol=1e-4)
    assert np.unique(np.round(distance, 3)).size > 50  # the episodes went to different goals


# ------------------------------------------------------------------------ statistics and the report
SETTINGS = {"bootstrap_samples": 500, "ci": 0.9, "seed": 3}


def _hand_ci(x: np.ndarray) -> tuple[float, float]:
    idx = np.random.default_rng(SETTINGS["seed"]).integers(0, x.size, (SETTINGS["bootstrap_samples"], x.size))
    return tuple(np.quantile(x[idx].mean(axis=1), [0.05, 0.95]))


def test_statistics_take_the_seed_as_the_unit():
    rng = np.random.default_rng(0)
    success = rng.random((2, 6, 10)) < np.array([0.3, 0.7])[:, None, None]
    distance = rng.random((2, 6, 10)).astype(np.float32)
    st = greedy_stats_module.greedy_stats(["ddpg", "apf_ddpg"], {"greedy_success": success,
                                                                 "greedy_final_distance": distance},
                                          [("ddpg", "apf_ddpg")], SETTINGS)
    assert (st["goals"], st["seeds"]) == (10, 6)
    for i, a in enumerate(["ddpg", "apf_ddpg"]):
        e = st["agents"][a]
        rate = success[i].mean(axis=1)
        np.testing.assert_allclose(e["success_rate_per_seed"], rate)
        np.testing.assert_allclose(e["final_distance_per_seed"], distance[i].astype(np.float64).mean(axis=1))
        assert e["success_rate"]["mean"] == pytest.approx(rate.mean())
        assert (e["success_rate"]["ci_low"], e["success_rate"]["ci_high"]) == pytest.approx(_hand_ci(rate))
        assert e["seeds_all_goals"] == int((rate == 1).sum()) and e["seeds_no_goal"] == int((rate == 0).sum())
    diff = success[1].mean(axis=1) - success[0].mean(axis=1)
    c = st["comparisons"][0]
    assert (c["a"], c["b"]) == ("ddpg", "apf_ddpg")
    assert c["success_rate"]["difference"] == pytest.approx(diff.mean())
    assert (c["success_rate"]["ci_low"], c["success_rate"]["ci_high"]) == pytest.approx(_hand_ci(diff))


def test_one_goal_success_is_a_proportion_over_seeds_with_the_wilson_interval_evaluate_gives():
    """Towards one goal each seed reached it or not: the report's interval is Wilson's
    for k of n seeds, by hand, and the same as ``evaluate``'s for those policies; 0 of 2
    seeds is [0%, 66%], not a bootstrap's [0%, 0%]."""
    from apfjax.analysis import evaluation

    z = sps.norm.ppf(0.95)  # SETTINGS: a 90% interval

    def wilson(k, n):
        p, half = k / n, z * np.sqrt(k / n * (1 - k / n) / n + z * z / (4 * n * n))
        return ((p + z * z / (2 * n) - half) / (1 + z * z / n), (p + z * z / (2 * n) + half) / (1 + z * z / n))

    success = np.array([[[False], [False]], [[True], [False]]])  # (agents, seeds, one goal)
    st = greedy_stats_module.greedy_stats(["ddpg", "apf_ddpg"], {"greedy_success": success,
                                                                 "greedy_final_distance": np.ones((2, 2, 1))},
                                          [("ddpg", "apf_ddpg")], SETTINGS)
    for i, a in enumerate(["ddpg", "apf_ddpg"]):
        sr = st["agents"][a]["success_rate"]
        k = int(success[i].sum())
        assert sr["interval"] == "wilson over seeds" and sr["mean"] == k / 2
        assert (sr["ci_low"], sr["ci_high"]) == pytest.approx(wilson(k, 2), abs=1e-9)
        runs = [evaluation.run_entry({"env_return": np.zeros(1), "success": success[i, s], "final_distance":
                                      np.ones(1), "length": np.ones(1)}, SETTINGS) for s in range(2)]
        same = evaluation.agent_entry(runs, SETTINGS)["success_rate"]
        assert (same["interval"], same["ci_low"], same["ci_high"]) == (sr["interval"], sr["ci_low"], sr["ci_high"])
    assert st["agents"]["ddpg"]["success_rate"]["ci_high"] > 0.5  # 0 of 2 seeds leaves most rates possible
    text = "\n".join(greedy_stats_module.greedy_lines({"agents": ["ddpg", "apf_ddpg"], "greedy": st}))
    assert "| DDPG | 0/2 (0% [0%, 57%])" in text and "Wilson interval" in text


def test_report_section_and_load_checks(extended, tmp_path):
    out = extended[0]
    st = report.write_report(out)
    g = st["greedy"]
    assert g["goals"] == 1 and set(g["agents"]) == {"ddpg", "apf_ddpg"}
    text = open(os.path.join(out, "report.md")).read()
    n_at_goal = int(extended[2]["greedy_success"][0].sum())
    assert "## Greedy evaluation of the final policies" in text
    assert f"| DDPG | {n_at_goal}/2 (" in text and "APF-DDPG − DDPG, paired by seed" in text
    box = {"agents": ["ddpg"], "greedy": {"goals": 100, "seeds": 4, "ci": 0.95, "comparisons": [], "agents": {
        "ddpg": {"success_rate": {"mean": 0.625, "ci_low": 0.5, "ci_high": 0.75}, "seeds_all_goals": 1,
                 "seeds_no_goal": 0, "final_distance": {"mean": 0.12, "ci_low": 0.1, "ci_high": 0.15}}}}}
    lines = greedy_stats_module.greedy_lines(box)
    assert "| DDPG | 62.5% [50.0%, 75.0%] | 1 / 0 of 4 | 0.120 [0.100, 0.150] |" in lines
    assert greedy_stats_module.greedy_lines({"agents": ["ddpg"]}) == []

    # load_run: greedy arrays are (agents, seeds, goals), both or neither
    metrics = dict(run_files.read_metrics(out))
    for i, (bad, needle) in enumerate((({"greedy_final_distance": None}, "but not 'greedy_final_distance'"),
                                       ({"greedy_success": np.zeros((2, 3, 1), bool)},
                                        "greedy_success has shape (2, 3, 1)"))):
        d = tmp_path / str(i)
        d.mkdir()
        np.savez(d / "metrics.npz", **{k: v for k, v in {**metrics, **bad}.items() if v is not None})
        with pytest.raises(ValueError) as err:
            report.load_run(d)
        assert needle in str(err.value)
