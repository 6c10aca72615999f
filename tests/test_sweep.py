"""A two-point sweep on the smoke config: vectorised into one call, reproducible
from its file, with per-point run directories and a comparison across points."""

from __future__ import annotations

import csv
import os

import numpy as np
import pytest
import yaml

from apfjax import io_utils, sweep

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _write_sweep(tmp_path) -> str:
    path = tmp_path / "gamma.yaml"
    path.write_text(yaml.safe_dump({
        "base": os.path.join(ROOT, "configs", "smoke.yaml"),
        "seed": 0,
        "set": {"train.seeds": 1},  # 2 points x 2 agents x 1 seed: the smoke run's shape
        "grid": {"apf.gamma_f": [1.0, 0.5]},
    }))
    return str(path)


def test_every_shipped_sweep_file_expands():
    files = sorted(os.listdir(os.path.join(ROOT, "configs", "sweeps")))
    assert len(files) >= 8
    for name in files:
        points = sweep.load_sweep(os.path.join(ROOT, "configs", "sweeps", name))
        assert len(points) >= 2 and len({p.name for p in points}) == len(points), name
        assert len({p.cfg for p in points}) == len(points), name  # the points really differ


def test_two_point_sweep_is_vectorised_and_reproducible(tmp_path):
    path = _write_sweep(tmp_path)
    points = sweep.load_sweep(path)
    assert [p.cfg.apf.gamma_f for p in points] == [1.0, 0.5]
    assert sweep.groups(points) == [[0, 1]]  # only a vmappable field differs: one call

    rows = sweep.run_sweep(path, str(tmp_path / "a"), progress=False)
    again = sweep.run_sweep(path, str(tmp_path / "b"), progress=False)
    for name in ("gamma_f=1.0", "gamma_f=0.5"):
        first = io_utils.load_metrics(str(tmp_path / "a" / name))
        second = io_utils.load_metrics(str(tmp_path / "b" / name))
        for k in ("env_return", "shaped_return", "apf_updates"):
            np.testing.assert_array_equal(first[k], second[k])
        with open(tmp_path / "a" / name / "config.yaml") as fh:
            assert yaml.safe_load(fh)["apf"]["gamma_f"] == float(name.split("=")[1])
        assert (tmp_path / "a" / name / "stats.json").exists()
    one = io_utils.load_metrics(str(tmp_path / "a" / "gamma_f=1.0"))
    half = io_utils.load_metrics(str(tmp_path / "a" / "gamma_f=0.5"))
    # common random numbers: DDPG ignores γ_F, so its runs are identical across points;
    # APF-DDPG's shaping (and so its shaped returns) differs once Φ is trained
    np.testing.assert_array_equal(one["env_return"][0], half["env_return"][0])
    assert not np.array_equal(one["shaped_return"][1], half["shaped_return"][1])
    # each point holds the greedy evaluation of its own final policies
    assert one["greedy_final_distance"].shape == half["greedy_final_distance"].shape == (2, 1, 1)
    np.testing.assert_array_equal(one["greedy_final_distance"][0], half["greedy_final_distance"][0])
    assert not np.array_equal(one["greedy_final_distance"][1], half["greedy_final_distance"][1])

    assert rows == again
    with open(tmp_path / "a" / "comparison.csv") as fh:
        table = list(csv.DictReader(fh))
    assert [(r["point"], r["agent"]) for r in table] == [
        ("gamma_f=1.0", "ddpg"), ("gamma_f=1.0", "apf_ddpg"), ("gamma_f=0.5", "ddpg"), ("gamma_f=0.5", "apf_ddpg")]
    last = one["env_return"][1][:, -5:].mean()
    assert float(table[1]["last_mean"]) == pytest.approx(float(last), rel=1e-6)
    assert (tmp_path / "a" / "fig_sweep.png").stat().st_size > 0
    assert "| gamma_f=0.5 | apf_ddpg |" in (tmp_path / "a" / "comparison.md").read_text()


def test_the_copy_a_sweep_directory_keeps_expands_to_the_same_points(tmp_path):
    """sweep.yaml in a sweep directory has its base inline and --set merged: it gives
    the same points from anywhere, for every shipped sweep and with overrides."""
    over = {"train.seeds": 1, "train.episodes": 4, "train.chunk_episodes": 2}
    for name in sorted(os.listdir(os.path.join(ROOT, "configs", "sweeps"))):
        path = os.path.join(ROOT, "configs", "sweeps", name)
        copy = tmp_path / "elsewhere" / name
        copy.parent.mkdir(exist_ok=True)
        copy.write_text(yaml.safe_dump(sweep.self_contained(path, over), sort_keys=False))
        want = [(p.name, p.cfg) for p in sweep.load_sweep(path, over)]
        assert [(p.name, p.cfg) for p in sweep.load_sweep(str(copy))] == want, name
        assert all(cfg.train.seeds == 1 and cfg.train.episodes == 4 for _, cfg in want)


def test_set_applies_to_every_point_but_not_to_a_varied_key(tmp_path):
    path = _write_sweep(tmp_path)
    points = sweep.load_sweep(path, {"agent.actor_lr": 1e-3, "train.seed": 3})
    assert [(p.cfg.agent.actor_lr, p.cfg.train.seed) for p in points] == [(1e-3, 3), (1e-3, 3)]
    with pytest.raises(sweep.config.ConfigError, match=r"--set apf\.gamma_f: the sweep .* varies this key"):
        sweep.load_sweep(path, {"apf.gamma_f": 0.9})
    assert sweep.parse_points("1,0,1", 2) == [0, 1] and sweep.parse_points(None, 2) is None
    for bad in ("2", "a", "", "-1"):
        with pytest.raises(sweep.UserError, match="--points"):
            sweep.parse_points(bad, 2)


def test_one_rule_decides_which_points_share_a_call(tmp_path):
    """config.batch_key: points share a call when they differ only in vmappable fields,
    the report, the preset or an unused algorithm's section; an algorithm per call."""
    from apfjax import config

    path = tmp_path / "mixed.yaml"
    path.write_text(yaml.safe_dump({
        "base": os.path.join(ROOT, "configs", "smoke.yaml"),
        "points": [
            {"name": "ddpg"},
            {"name": "ddpg_lr", "agent.actor_lr": 0.001, "report.last_window": 3},
            {"name": "ddpg_sac_field", "sac.log_std_min": -5.0},  # static for sac, unused by ddpg
            {"name": "td3", "agent.algorithm": "td3"},
            {"name": "td3_noise", "agent.algorithm": "td3", "td3.target_noise": 0.1},
            {"name": "sac", "agent.algorithm": "sac"},
            {"name": "sac_clip", "agent.algorithm": "sac", "sac.log_std_min": -5.0},
            {"name": "ddpg_apf_only", "train.apf": [True]},
            {"name": "ddpg_nets", "agent.actor_hidden": [8]},
        ],
    }))
    points = sweep.load_sweep(str(path))
    assert sweep.groups(points) == [[0, 1, 2], [3, 4], [5], [6], [7], [8]]
    assert config.program_key(points[0].cfg) == config.program_key(points[7].cfg)  # the same program...
    assert config.batch_key(points[0].cfg) != config.batch_key(points[7].cfg)  # ...but other runs
    assert [p.cfg.agents for p in points[3:8]] == [("td3", "apf_td3")] * 2 + [("sac", "apf_sac")] * 2 + [("apf_ddpg",)]
