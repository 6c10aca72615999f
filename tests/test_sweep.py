"""A two-point sweep on the smoke config: vectorised into one call, reproducible
from its file, with per-point run directories and a comparison across points."""

from __future__ import annotations

import csv
import json
import os

import numpy as np
import pytest
import yaml

from apfjax import config, run_files
from apfjax.errors import UserError
from apfjax.host import sweep, sweep_file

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
        points = sweep_file.load_sweep(os.path.join(ROOT, "configs", "sweeps", name))
        assert len(points) >= 2 and len({p.name for p in points}) == len(points), name
        assert len({p.cfg for p in points}) == len(points), name  # the points really differ


def test_two_point_sweep_is_vectorised_and_reproducible(tmp_path):
    path = _write_sweep(tmp_path)
    points = sweep_file.load_sweep(path)
    assert [p.cfg.apf.gamma_f for p in points] == [1.0, 0.5]
    assert sweep_file.groups(points) == [[0, 1]]  # only a vmappable field differs: one call

    rows, _ = sweep.run_sweep(path, str(tmp_path / "a"), progress=False)
    again, _ = sweep.run_sweep(path, str(tmp_path / "b"), progress=False)
    for name in ("gamma_f=1.0", "gamma_f=0.5"):
        first = run_files.read_metrics(str(tmp_path / "a" / name))
        second = run_files.read_metrics(str(tmp_path / "b" / name))
        for k in ("env_return", "shaped_return", "apf_updates"):
            np.testing.assert_array_equal(first[k], second[k])
        with open(tmp_path / "a" / name / "config.yaml") as fh:
            assert yaml.safe_load(fh)["apf"]["gamma_f"] == float(name.split("=")[1])
        assert (tmp_path / "a" / name / "stats.json").exists()
    one = run_files.read_metrics(str(tmp_path / "a" / "gamma_f=1.0"))
    half = run_files.read_metrics(str(tmp_path / "a" / "gamma_f=0.5"))
    # common random numbers: DDPG ignores γ_F, so its runs are identical across points;
    # APF-DDPG's shaping (and so its shaped returns) differs once Φ is trained
    np.testing.assert_array_equal(one["env_return"][0], half["env_return"][0])
    assert not np.array_equal(one["shaped_return"][1], half["shaped_return"][1])
    # each point holds the greedy evaluation of its own final policies
    assert one["greedy_final_distance"].shape == half["greedy_final_distance"].shape == (2, 1, 1)
    np.testing.assert_array_equal(one["greedy_final_distance"][0], half["greedy_final_distance"][0])
    assert not np.array_equal(one["greedy_final_distance"][1], half["greedy_final_distance"][1])

    timing = ("wall_s", "devices")  # each call's own
    assert [{k: v for k, v in r.items() if k not in timing} for r in rows] == [
        {k: v for k, v in r.items() if k not in timing} for r in again]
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
    for name in sorted(os.listdir(os.path.join(ROOT, "configs", "sweeps"))):
        path = os.path.join(ROOT, "configs", "sweeps", name)
        over = {"train.seeds": 1, "train.episodes": 4, "train.chunk_episodes": 2}
        over = {k: v for k, v in over.items() if k not in sweep_file._varied(sweep_file.read_sweep(path))}
        copy = tmp_path / "elsewhere" / name
        copy.parent.mkdir(exist_ok=True)
        copy.write_text(yaml.safe_dump(sweep_file.self_contained(path, over), sort_keys=False))
        want = [(p.name, p.cfg, p.parts) for p in sweep_file.load_sweep(path, over)]
        assert [(p.name, p.cfg, p.parts) for p in sweep_file.load_sweep(str(copy))] == want, name
        assert all(cfg.train.episodes == 4 and cfg.train.seeds == over.get("train.seeds", cfg.train.seeds)
                   for _, cfg, _ in want)


def test_set_applies_to_every_point_but_not_to_a_varied_key(tmp_path):
    path = _write_sweep(tmp_path)
    points = sweep_file.load_sweep(path, {"agent.actor_lr": 1e-3, "train.seed": 3})
    assert [(p.cfg.agent.actor_lr, p.cfg.train.seed) for p in points] == [(1e-3, 3), (1e-3, 3)]
    with pytest.raises(config.ConfigError, match=r"--set apf\.gamma_f: the sweep .* varies this key"):
        sweep_file.load_sweep(path, {"apf.gamma_f": 0.9})
    assert sweep_file.parse_points("1,0", 2) == [0, 1] and sweep_file.parse_points(None, 2) is None
    for bad in ("2", "a", "", "-1", "1,0,1"):
        with pytest.raises(UserError, match="--points"):
            sweep_file.parse_points(bad, 2)


def test_one_rule_decides_which_points_share_a_call(tmp_path):
    """config.batch_key: points share a call when they differ only in vmappable fields,
    the report, the preset or an unused algorithm's section; an algorithm per call."""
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
    points = sweep_file.load_sweep(str(path))
    assert sweep_file.groups(points) == [[0, 1, 2], [3, 4], [5], [6], [7], [8]]
    assert config.program_key(points[0].cfg) == config.program_key(points[7].cfg)  # the same program...
    assert config.batch_key(points[0].cfg) != config.batch_key(points[7].cfg)  # ...but other runs
    assert [p.cfg.agents for p in points[3:8]] == [("td3", "apf_td3")] * 2 + [("sac", "apf_sac")] * 2 + [("apf_ddpg",)]


# ------------------------------------------------------------------------ parts, own configs, names
def _parts_sweep(tmp_path, seeds=3, parts=2) -> str:
    (tmp_path / "own.yaml").write_text(f"extends: {os.path.join(ROOT, 'configs', 'smoke.yaml')}\n"
                                       "agent:\n  actor_lr: 0.001\n")
    (tmp_path / "other.yaml").write_text(f"extends: {os.path.join(ROOT, 'configs', 'smoke.yaml')}\n"
                                         "agent:\n  batch_size: 8\n")
    path = tmp_path / "parts.yaml"
    path.write_text(yaml.safe_dump({
        "base": os.path.join(ROOT, "configs", "smoke.yaml"),
        "seed": 5,
        "set": {"train.episodes": 4, "train.chunk_episodes": 2},
        "points": [{"name": "split", "train.seeds": seeds, "parts": parts},
                   {"name": "own", "config": "own.yaml"},
                   {"name": "other", "config": "other.yaml"},
                   {"name": "plain"}],
    }))
    return str(path)


def test_parts_hold_consecutive_seed_ids_and_points_may_name_their_config(tmp_path):
    """Part K of S seeds in N parts: seed ids seed + K·ceil(S/N) onwards, the last the
    rest; a point's own config file replaces base; a vmappable difference between two
    config files still shares a call."""
    points = sweep_file.load_sweep(_parts_sweep(tmp_path))
    assert [(p.name, p.parts) for p in points] == [("split", 2), ("own", 1), ("other", 1), ("plain", 1)]
    ids = [(c.train.seed, c.train.seeds) for c in (sweep_file.part_config(points[0], k) for k in range(2))]
    assert ids == [(5, 2), (7, 1)]  # seed ids 5, 6 and 7
    for seeds, parts, sizes in ((100, 3, [34, 34, 32]), (70, 2, [35, 35]), (7, 7, [1] * 7), (5, 1, [5])):
        got = [sweep_file.part_range(seeds, parts, k) for k in range(parts)]
        assert [n for _, n in got] == sizes and [f for f, _ in got] == list(np.cumsum([0] + sizes[:-1]))
    assert points[1].cfg.agent.actor_lr == 0.001 and points[0].cfg.agent.actor_lr == 0.01
    assert points[2].cfg.agent.batch_size == 8 and points[1].cfg.train.episodes == 4  # `set` reaches them
    assert sweep_file.groups(points) == [[0], [1, 3], [2]]  # own.yaml and base differ in a learning rate only
    units = sweep.units(points, [0, 1], None, "D")
    assert [(u.point, u.part, u.dir, u.cfg.train.seed) for u in units] == [
        (0, 0, os.path.join("D", "split_part0"), 5), (0, 1, os.path.join("D", "split_part1"), 7),
        (1, None, os.path.join("D", "own"), 5)]
    # the parts of one point train in turn, never in one call
    assert [[(u.point, u.part) for u in b] for b in sweep._batches(units)] == [[(0, 0)], [(0, 1)], [(1, None)]]
    assert sweep_file.parse_points("own,split", [p.name for p in points]) == [0, 1]

    (tmp_path / "empty_part").mkdir()
    with pytest.raises(config.ConfigError, match=r"point 0 \(split\): parts: 3 leaves the last part"):
        sweep_file.load_sweep(_parts_sweep(tmp_path / "empty_part", seeds=4, parts=3))  # 2, 2 and none
    no_base = tmp_path / "no_base.yaml"
    no_base.write_text(yaml.safe_dump({"points": [{"name": "own", "config": "own.yaml"}]}))
    assert sweep_file.load_sweep(str(no_base))[0].cfg == points[1].cfg.replace(**{"train.seed": 0, "train.episodes": 20,
                                                                              "train.chunk_episodes": 10})
    no_base.write_text(yaml.safe_dump({"points": [{"name": "own", "config": "own.yaml"}, {"name": "b"}]}))
    with pytest.raises(config.ConfigError, match="unless every point names its own 'config:'"):
        sweep_file.load_sweep(str(no_base))
    clash = tmp_path / "clash.yaml"
    clash.write_text(yaml.safe_dump({"base": os.path.join(ROOT, "configs", "smoke.yaml"),
                                     "points": [{"name": "a", "parts": 2}, {"name": "a_part1"}]}))
    with pytest.raises(config.ConfigError, match="would both write the directory 'a_part1'"):
        sweep_file.load_sweep(str(clash))


def test_part_refusals_write_nothing(tmp_path):
    path = _parts_sweep(tmp_path)
    out = tmp_path / "out"
    cases = {
        r"--part 0: sweep point 1 \(own\) is not split": dict(points="split,own", part=0),
        r"--part 2: sweep point 0 \(split\) has 2 parts; allowed: --part 0..1": dict(points="split", part=2),
        r"--part -1": dict(points="split", part=-1),
        r"point 0 \(split\) is given twice": dict(points="split,0", part=0),
        "'nope' is not a point of the sweep": dict(points="nope"),
    }
    for message, kwargs in cases.items():
        with pytest.raises(UserError, match=message):
            sweep.run_sweep(path, str(out), progress=False, **kwargs)
        assert not out.exists()
    # a later split of a point that a sweep directory holds
    out.mkdir()
    (out / "sweep.yaml").write_text(yaml.safe_dump(sweep_file.self_contained(path)))
    other = tmp_path / "parts3.yaml"
    other.write_text(open(path).read().replace("parts: 2", "parts: 3"))
    before = sorted(os.listdir(out))
    with pytest.raises(UserError, match=r"point 0 \(split\) has parts: 2 there and 3 here"):
        sweep.run_sweep(str(other), str(out), progress=False, points="split", part=0)
    assert sorted(os.listdir(out)) == before


def test_the_study_file_states_its_plan_and_order():
    path = os.path.join(ROOT, "configs", "sweeps", "study.yaml")
    points = sweep_file.load_sweep(path)
    names = [p.name for p in points]
    assert names[:6] == ["authors_kinematic", "authors_kinematic_clean", "paper_authors_lr", "paper", "td3", "sac"]
    assert names[-1] == "authors_dynamic" and all(n.startswith("factor_") for n in names[6:-1])
    seeds = {p.name: (p.cfg.train.seeds, p.parts) for p in points}
    assert seeds["authors_kinematic"] == seeds["authors_kinematic_clean"] == (100, 3)
    assert seeds["paper_authors_lr"] == (70, 2) and all(seeds[n] == (20, 1) for n in names[3:])
    assert points[0].cfg.preset == "authors_code_kinematic_fixed" and points[-1].cfg.env.step_mode == "dynamic"
    # H1 trains the authors' code as published; H2 differs from it in the done rule alone
    authors, clean = points[0].cfg, points[1].cfg
    assert authors.agent.done_quirk and authors.apf.warmup_updates == 100 and authors.apf.warmup_rule == "more_than"
    assert list(config.differences(authors, clean)) == [("agent.done_quirk", True, False)]
    # each one-factor point is paper_authors_lr with some of authors_kinematic's values
    base = points[2].cfg
    for p in points[6:-1]:
        changed = [(k, b) for k, a, b in config.differences(base, p.cfg) if k != "train.seeds"]
        assert changed and all(getattr(getattr(authors, k.split(".")[0]), k.split(".")[1]) == v for k, v in changed), p.name
    raw = sweep_file.read_sweep(path)
    # the co-primary hypotheses, in order, under Holm's step-down at a family-wise 0.05
    plan = raw["confirmatory"]
    assert (plan["family_alpha"], plan["correction"]) == (0.05, "holm")
    assert [h["point"] for h in plan["hypotheses"]] == ["authors_kinematic", "authors_kinematic_clean"]
    text = " ".join(raw["description"].split())
    for needle in ("below 50%", "exact McNemar test, two-sided", "Fisher's exact test, two-sided", "Boschloo",
                   "secondary tests", "log-rank", "right-censored", "Holm's correction at a family-wise 0.05",
                   "H1, authors_kinematic", "H2, authors_kinematic_clean", "tested at 0.025, the other at 0.05 only if "
                   "the first is rejected", "Every other point and test is exploratory",
                   "30% without APF, 10% with it", "power 0.889 at 100 seeds per agent and α = 0.025",
                   "paired t-test", "revised before any part ran"):
        assert needle in text, needle
    for wrong in ("device", "Welch", "Only the primary test of authors_kinematic"):
        assert wrong not in open(path).read(), wrong
    # the plan's figures are what the code computes
    from apfjax.analysis import stats

    assert round(stats.mcnemar_exact_power(0.3, 0.1, 100, 0.025), 3) == 0.889
    assert round(stats.mcnemar_exact_power(0.3, 0.1, 100, 0.05), 3) == 0.929
    assert round(stats.fisher_exact_power(0.3, 0.1, 100, 0.025), 3) == 0.891
    assert round(stats.mcnemar_exact_power(0.3, 0.1, 70, 0.05), 2) == 0.80


def test_a_sweeps_confirmatory_section_is_checked(tmp_path):
    def load(section):
        path = tmp_path / "sweep.yaml"
        path.write_text(yaml.safe_dump({"base": os.path.join(ROOT, "configs", "smoke.yaml"), "points": [
            {"name": "a"}, {"name": "b", "agent.tau": 0.01}], "confirmatory": section}))
        return sweep_file.load_sweep(str(path))

    assert len(load({"hypotheses": [{"point": "a", "states": "x"}]})) == 2
    for section, needle in (
            ({"hypotheses": [{"point": "c", "states": "x"}]}, r"point='c' is not a point of the sweep; allowed: one of \['a', 'b'\]"),
            ({"hypotheses": [{"point": "a", "states": "x"}, {"point": "a", "states": "y"}]}, "is named twice"),
            ({"hypotheses": []}, "non-empty list"),
            ({"family_alpha": 1.5, "hypotheses": [{"point": "a", "states": "x"}]}, r"family_alpha=1.5; allowed"),
            ({"correction": "bonferroni", "hypotheses": [{"point": "a", "states": "x"}]}, "allowed: holm"),
            ({"alpha": 0.05}, "unknown key 'alpha'")):
        with pytest.raises(config.ConfigError, match=needle):
            load(section)


# ------------------------------------------------------------------------ the comparison, without training
def _fake_run(run_dir, cfg, seed: int, wall_s: float, device: str = "gpu:NVIDIA H100 80GB HBM3") -> None:
    """A finished run directory of ``cfg`` with random metrics, as the runner leaves it."""
    from apfjax.host import provenance

    rng = np.random.default_rng(seed)
    shape = (len(cfg.agents), cfg.train.seeds, cfg.train.episodes)
    arrays = {k: rng.normal(size=shape).cumsum(-1) for k in run_files.METRIC_NAMES}  # curves that wander
    arrays.update(success=rng.random(shape) < 0.5, collision=rng.random(shape) < 0.1,
                  length=rng.integers(1, 30, shape), apf_updates=np.zeros(shape, int))
    os.makedirs(run_dir)
    run_files.write_metrics(str(run_dir), list(cfg.agents), arrays, cfg.train.episodes,
                           seed_ids=range(cfg.train.seed, cfg.train.seed + cfg.train.seeds))
    run_files.write_config(str(run_dir), cfg)
    segment = {"episodes": [0, cfg.train.episodes], "wall_s": wall_s, "device_kind": device}
    provenance.write_run_info(str(run_dir), [segment], len(cfg.agents) * cfg.train.seeds, cfg.train.episodes)


def test_the_endpoint_table_reads_the_reports_endpoints_or_says_n_a(tmp_path):
    from apfjax.host import comparison

    cfg = config.load(os.path.join(ROOT, "configs", "smoke.yaml"), {"train.seeds": 4, "train.episodes": 6, "train.chunk_episodes": 3})
    for k, wall in ((0, 500.0), (1, 700.0)):
        _fake_run(tmp_path / f"p_part{k}", cfg.replace(**{"train.seeds": 2, "train.seed": 2 * k}), k, wall,
                  "gpu:NVIDIA H100 80GB HBM3" if k == 0 else "gpu:NVIDIA H200")
    _fake_run(tmp_path / "p", cfg, 2, 0.0)
    pair = {"a": "ddpg", "b": "apf_ddpg",
            "primary": {"decided_by": "mcnemar", "mcnemar": {"p": 0.0039}, "fisher": {"p": 0.00071},
                        "boschloo": {"p": 0.00043},
                        "rate_difference": {"difference": -0.5, "ci_low": -0.81, "ci_high": 0.09}},
            "log_rank": {"p": 0.012}, "ttest": {"t": -19.1, "p": 5.8e-78}}
    stats = {  # shaped as analysis.report.compute_stats writes them
        "pairs": [["ddpg", "apf_ddpg"]], "comparisons": [pair],
        "primary": {"definition": "a seed fails when X", "out_of": 4, "failed": {"ddpg": 3, "apf_ddpg": 1}},
        "never_learned": {"count": {"ddpg": 2, "apf_ddpg": 1}}, "collapsed": {"count": {"ddpg": 1, "apf_ddpg": 0}},
        "time_to_success": {"definition": "episodes until Y",
                            "agents": {"ddpg": {"median_episodes": 812.0, "events": 3},
                                       "apf_ddpg": {"median_episodes": None, "events": 1}}},
        "greedy": {"agents": {"ddpg": {"success_rate": {"mean": 0.85, "ci_low": 0.8, "ci_high": 0.9}},
                              "apf_ddpg": {"success_rate": {"mean": 0.9, "ci_low": None, "ci_high": None}}}},
    }
    full = comparison.PointResult("p", {"train.seeds": 4}, str(tmp_path / "p"),
                                  [str(tmp_path / "p_part0"), str(tmp_path / "p_part1")], 5, stats)
    # a report without the endpoints (older, or without a success array): n/a, not an error
    bare = comparison.PointResult("q", {}, str(tmp_path / "p"), [str(tmp_path / "missing")], 5,
                                  {"pairs": stats["pairs"], "comparisons": [{"a": "ddpg", "b": "apf_ddpg"}]})
    rows = comparison.agent_rows(full) + comparison.agent_rows(bare)
    comparison.write_comparison(str(tmp_path), rows, ["r: part 1 of 2 missing"], comparison.criteria([bare, full]))
    md = (tmp_path / "comparison.md").read_text().splitlines()
    p_row = next(line for line in md if line.startswith("| p |"))
    assert p_row == ("| p | ddpg · apf_ddpg | 4 | 3/4 · 1/4 | 0.0039 (decides) | 0.00071 | 0.00043 | "
                     "-0.50 [-0.81, +0.09] | "
                     "812 (3/4) · not reached (1/4) | 0.012 | 2/1 · 1/0 | 85% [80, 90] · 90% | "
                     "t = -19.1, p = 5.8e-78 | 1200 s | "
                     "gpu:NVIDIA H100 80GB HBM3; gpu:NVIDIA H200 |")
    q_row = next(line for line in md if line.startswith("| q |"))
    assert q_row == "| q | ddpg · apf_ddpg | 4 | n/a | n/a | n/a | n/a | n/a | n/a | n/a | n/a | n/a | n/a | n/a | n/a |"
    assert "- r: part 1 of 2 missing" in md
    legend = next(line for line in md if line.startswith("Cells with two values"))
    assert "Primary endpoint: a seed fails when X;" in legend and "Secondary endpoint: episodes until Y;" in legend
    with open(tmp_path / "comparison.csv") as fh:
        table = list(csv.DictReader(fh))
    assert [(r["point"], r["agent"], r["primary_failed"], r["greedy_success"], r["mcnemar_p"], r["fisher_p"])
            for r in table] == [("p", "ddpg", "3", "0.85", "0.0039", "0.00071"),
                                ("p", "apf_ddpg", "1", "0.9", "0.0039", "0.00071"),
                                ("q", "ddpg", "", "", "", ""), ("q", "apf_ddpg", "", "", "", "")]


def test_report_on_a_sweep_directory_pools_finished_parts_and_again_when_one_changes(tmp_path):
    """The pooled directory is pooling.pool of the parts (the same arrays and report as
    pooling by hand); a current one is kept, one whose part changed is replaced."""
    from apfjax.host import pooling

    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"base": os.path.join(ROOT, "configs", "smoke.yaml"), "seed": 0,
                                    "set": {"train.episodes": 6, "train.chunk_episodes": 3},
                                    "points": [{"name": "split", "train.seeds": 3, "parts": 2}, {"name": "idle"}],
                                    "confirmatory": {"hypotheses": [{"point": "split", "states": "S"},
                                                                    {"point": "idle", "states": "I"}]}}))
    points = sweep_file.load_sweep(str(path))
    out = tmp_path / "out"
    out.mkdir()
    (out / "sweep.yaml").write_text(yaml.safe_dump(sweep_file.self_contained(str(path))))
    _fake_run(out / "split_part0", sweep_file.part_config(points[0], 0), 0, 10.0)
    rows, notes = sweep.report_sweep(str(out), argv=["run.py", "report", str(out)])
    assert rows == [] and notes == ["split: part 1 of 2 missing; part 0 alone is not reported as the point",
                                    "idle: not run"]
    assert not (out / "split").exists()

    _fake_run(out / "split_part1", sweep_file.part_config(points[0], 1), 1, 20.0)
    rows, notes = sweep.report_sweep(str(out), argv=["run.py", "report", str(out)])
    assert notes == ["idle: not run"] and [(r["point"], r["seeds"], r["wall_s"]) for r in rows] == [
        ("split", 3, 30.0)] * 2
    # the table reads the keys the report writes
    st = json.loads((out / "split" / "stats.json").read_text())
    assert [(r["primary_failed"], r["never_learned"], r["seeds_reached"]) for r in rows] == [
        (st["primary"]["failed"][a], st["never_learned"]["count"][a], st["time_to_success"]["agents"][a]["events"])
        for a in ("ddpg", "apf_ddpg")]
    assert rows[0]["fisher_p"] == st["comparisons"][0]["primary"]["fisher"]["p"] is not None
    assert rows[0]["log_rank_p"] == st["comparisons"][0]["log_rank"]["p"]
    assert rows[0]["paper_t"] == st["ttest"]["t"] is not None
    # the sweep's hypotheses lead comparison.md: H1 has its McNemar p, H2 (not run) none, so no decision yet
    md = (out / "comparison.md").read_text().splitlines()
    assert md[2] == "## Confirmatory hypotheses (Holm, family-wise α = 0.05)"
    h1 = next(line for line in md if line.startswith("| H1 |"))
    mcnemar = st["comparisons"][0]["primary"]["mcnemar"]["p"]
    assert h1.startswith(f"| H1 | split | S | 3 | {mcnemar:.2g} (mcnemar) | n/a | n/a | pending: waits for every "
                         "hypothesis's result | ≥ ")
    assert "| H2 | idle | I | 2 | n/a | n/a | n/a | pending: no result yet | ≥ " in "\n".join(md)
    by_hand = tmp_path / "by_hand"
    pooling.pool([str(out / "split_part0"), str(out / "split_part1")], str(by_hand))
    for k, v in run_files.read_metrics(str(by_hand)).items():
        np.testing.assert_array_equal(run_files.read_metrics(str(out / "split"))[k], v, err_msg=k)
    assert (out / "split" / "stats.json").read_text() == (by_hand / "stats.json").read_text()
    assert run_files.read_config(str(out / "split")) == points[0].cfg

    kept = (out / "split" / "metrics.npz").stat().st_mtime_ns
    sweep.report_sweep(str(out), argv=["run.py", "report", str(out)])
    assert (out / "split" / "metrics.npz").stat().st_mtime_ns == kept  # current: not pooled again
    import shutil

    shutil.rmtree(out / "split_part1")
    _fake_run(out / "split_part1", sweep_file.part_config(points[0], 1), 7, 20.0)  # the part trained again
    sweep.report_sweep(str(out), argv=["run.py", "report", str(out)])
    pooled = run_files.read_metrics(str(out / "split"))
    np.testing.assert_array_equal(pooled["env_return"][:, 2:], run_files.read_metrics(str(out / "split_part1"))["env_return"])
    assert not [n for n in os.listdir(out) if n.startswith(".")]  # no staging directory left behind
    assert (out / "command.txt").read_text().count("command: ") == 4


def test_config_replaces_the_sweep_files_base_only(tmp_path):
    """``sweep FILE --config FILE``: the points start from the given config (a shipped
    preset's name works too) instead of ``base:``; a point with its own ``config:``
    keeps it; the directory's copy of the sweep expands to the same points."""
    smoke = os.path.join(ROOT, "configs", "smoke.yaml")
    (tmp_path / "own.yaml").write_text(f"extends: {smoke}\nagent:\n  gamma: 0.95\n")
    path = tmp_path / "s.yaml"
    path.write_text(f"base: {os.path.join(ROOT, 'configs', 'paper.yaml')}\nseed: 3\nset: {{train.seeds: 1}}\n"
                    "points:\n  - {name: tau, agent.tau: 0.01}\n  - {name: own, config: own.yaml}\n")
    tau, own = sweep_file.load_sweep(str(path), base="smoke.yaml")
    overrides = {"train.seed": 3, "train.seeds": 1}
    assert tau.cfg == config.load(smoke, {**overrides, "agent.tau": 0.01})
    assert own.cfg == config.load(str(tmp_path / "own.yaml"), overrides)
    assert sweep_file.load_sweep(str(path))[0].cfg.train.episodes == 2000  # without it: the file's base
    copy = tmp_path / "copy.yaml"
    copy.write_text(yaml.safe_dump(sweep_file.self_contained(str(path), base="smoke.yaml")))
    assert [p.cfg for p in sweep_file.load_sweep(str(copy))] == [tau.cfg, own.cfg]
    no_base = tmp_path / "no_base.yaml"  # a base is needed only for points without their own config
    no_base.write_text("points:\n  - {name: a, agent.tau: 0.01}\n")
    with pytest.raises(config.ConfigError, match="needs 'base:'"):
        sweep_file.load_sweep(str(no_base))
    assert sweep_file.load_sweep(str(no_base), base=smoke)[0].cfg.preset == "smoke"


def test_a_full_size_sweep_warns_on_the_cpu_and_an_interruption_names_what_holds_checkpoints(tmp_path, monkeypatch,
                                                                                             capsys):
    """The README's full-size sweep without a GPU: the CPU warning before training;
    interrupted while it compiles (here: the training call raises as Ctrl-C would), it
    says that no run directory holds a checkpoint, also with --resume; when one does,
    it names it and says how to resume."""
    from apfjax import cli
    from apfjax.errors import Interrupted
    from apfjax.host import runner

    made = []

    def interrupted(plans, **_):
        if len(made) == 2:  # the third call: interrupted after its first checkpoint
            os.makedirs(os.path.join(plans[0].out, "checkpoints", "10"))
        made.append(1)
        raise Interrupted(None)

    monkeypatch.setattr(runner, "run_plans", interrupted)
    out = str(tmp_path / "g")
    argv = ["sweep", os.path.join(ROOT, "configs", "sweeps", "gamma_f.yaml"), "--points", "0", "--out", out]
    assert cli.main(argv) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2, err
    assert err[0].startswith("[apfjax] warning: no GPU found; this sweep (40 runs x 2000 episodes) takes hours")
    assert "--config configs/smoke.yaml" in err[0]
    assert "before any run directory of this command held a checkpoint" in err[1] and "--resume" not in err[1]
    assert cli.main([*argv, "--resume"]) == 130
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "before any run directory of this command held a checkpoint" in err and err.endswith("--resume"), err
    assert cli.main([*argv, "--resume"]) == 130
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "interrupted; 1 run directory holds checkpoints (gamma_f=1.0). Resume with: " in err, err
    assert err.endswith(f"--points 0 --out {out} --resume")


def test_every_shipped_sweeps_comparison_reads_back_with_its_header(tmp_path):
    """comparison.csv of every shipped sweep, each point a finished run directory at
    smoke size (1 seed, 2 episodes, random arrays): csv.DictReader gets the header's
    fields in every row, no more and no fewer, and the point names come back whole
    (a grid point's name holds commas: "cell=0.1,potential_state=tip")."""
    from apfjax.host import comparison

    folder = os.path.join(ROOT, "configs", "sweeps")
    with_commas = 0
    for name in sorted(os.listdir(folder)):
        points = sweep_file.load_sweep(os.path.join(folder, name))
        out = tmp_path / name
        results = []
        for i, p in enumerate(points):
            run_dir = sweep_file.point_dir(str(out), p)
            small = p.cfg.replace(**{"train.seeds": 1, "train.episodes": 2, "train.chunk_episodes": 1})
            _fake_run(run_dir, small, i, 1.0)
            results.append(comparison.PointResult(p.name, p.overrides, run_dir, [run_dir], 1, None))
        rows = [row for r in results for row in comparison.agent_rows(r)]
        comparison.write_comparison(str(out), rows)
        with open(out / "comparison.csv", newline="") as fh:
            reader = csv.DictReader(fh)
            table = list(reader)
        header = list(dict.fromkeys(k for row in rows for k in row))
        assert reader.fieldnames == header, name
        assert len(table) == len(rows) == sum(len(p.cfg.agents) for p in points), name
        for row in table:
            assert None not in row and None not in row.values(), (name, row)  # no extra field, none missing
        assert [(r["point"], r["agent"]) for r in table] == [(r["point"], r["agent"]) for r in rows], name
        with_commas += sum("," in p.name for p in points)
    assert with_commas >= 8  # potential_state.yaml's and queue.yaml's grid points


def test_a_sweep_report_reads_each_metrics_file_once(tmp_path, monkeypatch, capsys):
    """``report`` on a sweep directory (a point of 2 parts, pooled, and a plain point)
    loads each metrics.npz once, also when the pooling is current; ``report RUN_DIR``
    once; pooling two directories reads each part once and the pooled file not at all."""
    from apfjax import cli

    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"base": os.path.join(ROOT, "configs", "smoke.yaml"), "seed": 0,
                                    "set": {"train.episodes": 6, "train.chunk_episodes": 3},
                                    "points": [{"name": "split", "train.seeds": 3, "parts": 2}, {"name": "plain"}]}))
    points = sweep_file.load_sweep(str(path))
    out = tmp_path / "out"
    out.mkdir()
    (out / "sweep.yaml").write_text(yaml.safe_dump(sweep_file.self_contained(str(path))))
    for k in range(2):
        _fake_run(out / f"split_part{k}", sweep_file.part_config(points[0], k), k, 10.0)
    _fake_run(out / "plain", points[1].cfg, 2, 10.0)
    loads: dict = {}
    real_load = np.load

    def counting(file, *args, **kwargs):
        if str(file).endswith("metrics.npz"):
            where = os.path.relpath(os.path.dirname(os.path.abspath(file)), tmp_path)
            loads[where] = loads.get(where, 0) + 1
        return real_load(file, *args, **kwargs)

    monkeypatch.setattr(np, "load", counting)
    each_once = {"out/split_part0": 1, "out/split_part1": 1, "out/split": 1, "out/plain": 1}
    for _ in range(2):  # pooling, then with the pooling current
        loads.clear()
        rows, notes = sweep.report_sweep(str(out), argv=["run.py", "report", str(out)])
        assert notes == [] and len(rows) == 4
        assert loads == each_once
    loads.clear()
    assert cli.main(["report", str(out / "plain")]) == 0
    assert loads == {"out/plain": 1}
    loads.clear()
    assert cli.main(["report", str(out / "split_part0"), str(out / "split_part1"), "--out", str(tmp_path / "p")]) == 0
    assert loads == {"out/split_part0": 1, "out/split_part1": 1}
    capsys.readouterr()


def test_a_plain_point_short_of_its_episodes_is_noted_not_compared(tmp_path):
    """A point's own directory that holds fewer episodes than its config asks for (it
    stopped on NaN/inf, or was interrupted) is noted as unfinished, as a part would be,
    and stays out of the comparison."""
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"base": os.path.join(ROOT, "configs", "smoke.yaml"), "seed": 0,
                                    "set": {"train.episodes": 6, "train.chunk_episodes": 3},
                                    "points": [{"name": "short"}, {"name": "whole"}]}))
    short, whole = sweep_file.load_sweep(str(path))
    out = tmp_path / "out"
    out.mkdir()
    (out / "sweep.yaml").write_text(yaml.safe_dump(sweep_file.self_contained(str(path))))
    _fake_run(out / "short", short.cfg.replace(**{"train.episodes": 4}), 0, 10.0)
    _fake_run(out / "whole", whole.cfg, 1, 10.0)
    rows, notes = sweep.report_sweep(str(out), argv=["run.py", "report", str(out)])
    assert notes == ["short: unfinished (4 of 6 episodes)"]
    assert [(r["point"], r["agent"]) for r in rows] == [("whole", "ddpg"), ("whole", "apf_ddpg")]
    assert "| short |" not in (out / "comparison.md").read_text()
