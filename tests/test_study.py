"""The study's decision rule (configs/sweeps/study.yaml's co-primary hypotheses under
Holm's step-down, as comparison.md applies it), and what a study part brings back
from the GPU machine (benchmarks/lib/gpu_tools.py): compressed metrics with every
array, no metrics.csv, the best actor of each agent only where asked, the size check
of what travels and the stripping of the wheels that travel. No training: the run
directory is written by hand."""

from __future__ import annotations

import importlib.util
import json
import os
import zipfile

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from apfjax import config, io_utils, run_files
from apfjax.core.networks import Actor
from apfjax.policies import actors as policy

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
_spec = importlib.util.spec_from_file_location("gpu_tools", os.path.join(ROOT, "benchmarks", "lib", "gpu_tools.py"))
gpu_tools = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(gpu_tools)


# ------------------------------------------------------------------------ the co-primary hypotheses
@pytest.mark.parametrize("p1,p2,rejected", [
    (0.02, 0.04, (True, True)),    # the smaller at 0.025, then the other at 0.05
    (0.04, 0.02, (True, True)),    # whichever is smaller goes first
    (0.03, 0.04, (False, False)),  # 0.03 > 0.025: the other is not tested
    (0.01, 0.2, (True, False)),
    (0.2, 0.024, (False, True)),
    (0.026, 0.026, (False, False)),
])
def test_the_study_decides_its_two_hypotheses_by_holm_at_0_05(p1, p2, rejected):
    from apfjax.host import comparison, sweep_file

    path = os.path.join(ROOT, "configs", "sweeps", "study.yaml")
    points = sweep_file.load_sweep(path)
    plan = comparison.confirmatory_plan(sweep_file.read_sweep(path)["confirmatory"],
                                        {p.name: p.cfg.train.seeds for p in points})
    rows = [{"point": point, "agent": agent, "pair": "ddpg/apf_ddpg", "decided_by": "mcnemar", "mcnemar_p": p,
             "fisher_p": 0.5, "failure_rate_diff": -0.2, "seeds": 100}
            for point, p in (("authors_kinematic", p1), ("authors_kinematic_clean", p2))
            for agent in ("ddpg", "apf_ddpg")]
    got = comparison.holm_decisions(plan, rows)
    assert [(e["label"], e["point"], e["p"], e["test"]) for e in got] == [
        ("H1", "authors_kinematic", p1, "mcnemar"), ("H2", "authors_kinematic_clean", p2, "mcnemar")]
    assert tuple(e["rejected"] for e in got) == rejected
    # by hand: the smaller p at 0.05 / 2, the larger at 0.05 only after a rejection
    small, large = sorted((p1, p2))
    assert sorted(e["level"] for e in got) == [0.025, 0.05]
    assert sum(rejected) == (small <= 0.025) * (1 + (large <= 0.05))
    for e in got:  # each at 100 seeds per agent: at least 0.889 at the first step, 0.929 at 0.05
        assert e["seeds"] == 100 and round(e["power"]["first_step"], 3) == 0.889
        assert round(e["power"]["family_alpha"], 3) == 0.929
    md = "\n".join(comparison.confirmatory_lines(plan, rows))
    assert "## Confirmatory hypotheses (Holm, family-wise α = 0.05)" in md and "tested at 0.025, 0.05 in turn" in md
    for e in got:
        assert f"| {e['label']} | {e['point']} | {e['states']} | 100 | {e['p']:.2g} (mcnemar) |" in md
        assert ("rejected: APF-X fails less often than X" if e["rejected"] else "not rejected") in md
    assert "≥ 0.889 · ≥ 0.929" in md


def test_the_study_waits_for_both_hypotheses_before_deciding():
    from apfjax.host import comparison

    plan = comparison.confirmatory_plan({"hypotheses": [{"point": "a", "states": "A"}, {"point": "b", "states": "B"}]},
                                        {"a": 100, "b": 100})
    rows = [{"point": "a", "agent": "ddpg", "pair": "ddpg/apf_ddpg", "decided_by": "mcnemar", "mcnemar_p": 0.001,
             "seeds": 100}]
    got = comparison.holm_decisions(plan, rows)
    assert [e["p"] for e in got] == [0.001, None] and [e["rejected"] for e in got] == [None, None]


def _run_dir(path, last_window: int = 3) -> tuple[dict, dict]:
    """A finished 2-agent, 5-episode run of seed ids 4, 5, 6 with metrics.npz, metrics.csv
    and actors.npz (greedy actors of 6 inputs, 4 hidden units and 3 outputs)."""
    cfg = config.load(os.path.join(ROOT, "configs", "smoke.yaml"),
                      {"train.seed": 4, "train.seeds": 3, "train.episodes": 5, "train.chunk_episodes": 5,
                       "report.last_window": last_window})
    rng = np.random.default_rng(0)
    shape = (2, 3, 5)
    arrays = {k: rng.normal(size=shape) for k in run_files.METRIC_NAMES}
    arrays["env_return"][0, 2, -last_window:] += 50.0  # ddpg: seed 2 best over the last window only
    arrays["env_return"][1, 1, :2] += 500.0  # apf_ddpg: seed 1 best early, ...
    arrays["env_return"][1, 0, -last_window:] += 50.0  # ... seed 0 over the last window
    os.makedirs(path)
    run_files.write_metrics(str(path), list(cfg.agents), arrays, 5, seed_ids=[4, 5, 6])
    io_utils.write_text(os.path.join(path, "config.yaml"), config.dump(cfg))
    actor = jax.vmap(lambda k: Actor((4,), 3).init(k, jnp.zeros((6,))))(jax.random.split(jax.random.PRNGKey(0), 6))
    policy.write(str(path), cfg, list(cfg.agents), 3, actor, (4,), 5, 6, 3)
    with np.load(os.path.join(path, "metrics.npz")) as npz:
        saved = {k: npz[k] for k in npz.files}
    with np.load(os.path.join(path, "actors.npz")) as npz:
        actors = {k: npz[k] for k in npz.files}
    return saved, actors


def test_pack_compresses_metrics_drops_the_csv_and_keeps_the_best_actors(tmp_path):
    saved, actors = _run_dir(tmp_path / "run")
    gpu_tools.pack(str(tmp_path / "run"), best_actors=True)
    with zipfile.ZipFile(tmp_path / "run" / "metrics.npz") as z:
        assert {i.compress_type for i in z.infolist()} == {zipfile.ZIP_DEFLATED}
    with np.load(tmp_path / "run" / "metrics.npz") as npz:
        assert sorted(npz.files) == sorted(saved)
        for k in saved:
            np.testing.assert_array_equal(npz[k], saved[k])
            assert npz[k].dtype == saved[k].dtype
    assert not (tmp_path / "run" / "metrics.csv").exists()
    with np.load(tmp_path / "run" / "actors.npz") as npz:
        kept = {k: npz[k] for k in npz.files}
    meta = json.loads(str(kept.pop("meta")))
    # by the last-window mean return: positions 2 and 0 on the seed axis, seed ids 6 and 4
    assert meta["kept_seeds"] == {"ddpg": [6], "apf_ddpg": [4]}
    assert sorted(kept) == sorted(k for k in actors if k.startswith(("ddpg/6/", "apf_ddpg/4/")))
    for k in kept:
        np.testing.assert_array_equal(kept[k], actors[k])
    np.testing.assert_array_equal(policy.layers(policy.load(str(tmp_path / "run"), "ddpg", 6).params)[0],
                                  actors["ddpg/6/params/MLP_0/Affine_0/w"])
    with pytest.raises(policy.PolicyFileError, match=r"--seed 5 is not a seed of this run; allowed: 6 .*keeps"):
        policy.load(str(tmp_path / "run"), "ddpg", 5)
    assert gpu_tools.run_state(str(tmp_path / "run")) == "done"

    _run_dir(tmp_path / "other")
    gpu_tools.pack(str(tmp_path / "other"), best_actors=False)
    assert sorted(os.listdir(tmp_path / "other")) == ["config.yaml", "metrics.npz"]
    assert gpu_tools.run_state(str(tmp_path / "missing")) == "missing"


def test_the_gpu_jobs_actors_file_keeps_the_first_best_and_worst_seed_by_id(tmp_path):
    """benchmarks/gpu.sh's NAME_actors.npz (``gpu_tools.py actors``): per agent the seed
    ids of its first seed and of its best and worst last-window mean return, as the
    CSV and the report name them."""
    saved, actors = _run_dir(tmp_path / "run")
    import csv

    with open(tmp_path / "run" / "metrics.csv") as fh:
        assert {int(row["seed"]) for row in csv.DictReader(fh)} == {4, 5, 6}
    last = saved["env_return"][..., -3:].mean(-1)
    want = {a: sorted({4, 4 + int(last[i].argmax()), 4 + int(last[i].argmin())}) for i, a in enumerate(["ddpg", "apf_ddpg"])}
    assert gpu_tools.main(["actors", str(tmp_path / "run"), str(tmp_path / "kept.npz")]) == 0
    with np.load(tmp_path / "kept.npz") as npz:
        meta = json.loads(str(npz["meta"]))
        keys = sorted(k for k in npz.files if k != "meta")
    assert meta["kept_seeds"] == want and meta["seed_ids"] == [4, 5, 6]
    assert keys == sorted(k for k in actors if k.split("/")[0] in want and int(k.split("/")[1]) in want[k.split("/")[0]])


def test_the_size_check_counts_what_travels_and_refuses_above_the_limit(tmp_path, monkeypatch, capsys):
    """Tracked files, untracked files git does not ignore, and .whl/ (ignored, carried)."""
    import subprocess

    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    files = {".gitignore": b"/.whl/\nignored.txt\n", "tracked.txt": b"t" * 1000, "untracked.txt": b"u" * 500,
             "ignored.txt": b"i" * 300, ".whl/x-1.0-py3-none-any.whl": b"w" * 200}
    for name, data in files.items():
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_bytes(data)
    subprocess.run(["git", "-C", str(tmp_path), "add", ".gitignore", "tracked.txt"], check=True)
    monkeypatch.setattr(gpu_tools, "ROOT", str(tmp_path))
    assert gpu_tools.travel_size() == {"tracked": 1000 + len(files[".gitignore"]), "untracked": 500, ".whl": 200}
    assert gpu_tools.main(["size", "--limit-mib", "0.01"]) == 0  # 1,719 bytes
    assert gpu_tools.main(["size", "--limit-mib", "0.001"]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and lines[0].endswith(": ok") and "REFUSED" in lines[1]


def test_the_gpu_jobs_checkpoint_probe_passes_here_and_catches_a_changed_restore(monkeypatch):
    """gpu_tools.checkpoint_round_trip (the GPU job's probe) saves and restores through
    apfjax's checkpoints; a restore that hands back other numbers stops it."""
    from apfjax.host import checkpoint

    gpu_tools.checkpoint_round_trip()
    real = checkpoint.restore

    def off_by_one(*args):
        state, metrics, progress = real(*args)
        return {**state, "step": np.int32(state["step"] + 1)}, metrics, progress

    monkeypatch.setattr(checkpoint, "restore", off_by_one)
    with pytest.raises(RuntimeError, match="did not come back bitwise"):
        gpu_tools.checkpoint_round_trip()


def test_stripping_a_wheel_drops_only_the_named_folder_and_its_record_lines(tmp_path, monkeypatch, capsys):
    """gpu_tools.strip_wheel against the zip read back: the other entries keep their
    bytes, dates and compression, RECORD loses exactly the dropped files' lines, and a
    second pass leaves the file as it is."""
    record = "pkg/__init__.py,sha256=a,3\npkg/test_data/m.xml,sha256=b,900\npkg_x-1.0.dist-info/RECORD,,\n"
    entries = {"pkg/__init__.py": (b"x=1", zipfile.ZIP_STORED), "pkg/test_data/m.xml": (b"<m/>" * 225, zipfile.ZIP_DEFLATED),
               "pkg_x-1.0.dist-info/RECORD": (record.encode(), zipfile.ZIP_DEFLATED)}
    wheel = tmp_path / ".whl" / "pkg_x-1.0-py3-none-any.whl"
    wheel.parent.mkdir()
    with zipfile.ZipFile(wheel, "w") as z:
        for name, (data, how) in entries.items():
            z.writestr(zipfile.ZipInfo(name, date_time=(2020, 1, 2, 3, 4, 6)), data, compress_type=how)
    assert gpu_tools.strip_wheel(str(wheel), ("pkg/test_data/",)) > 0
    with zipfile.ZipFile(wheel) as z:
        assert z.namelist() == ["pkg/__init__.py", "pkg_x-1.0.dist-info/RECORD"]
        assert z.read("pkg/__init__.py") == b"x=1" and z.getinfo("pkg/__init__.py").compress_type == zipfile.ZIP_STORED
        assert z.getinfo("pkg/__init__.py").date_time == (2020, 1, 2, 3, 4, 6)
        assert z.read("pkg_x-1.0.dist-info/RECORD").decode() == "pkg/__init__.py,sha256=a,3\npkg_x-1.0.dist-info/RECORD,,\n"
    before = wheel.read_bytes()
    assert gpu_tools.strip_wheel(str(wheel), ("pkg/test_data/",)) == 0 and wheel.read_bytes() == before
    # the command strips only the distributions it names
    monkeypatch.setattr(gpu_tools, "ROOT", str(tmp_path))
    monkeypatch.setattr(gpu_tools, "UNREAD_IN_WHEELS", {"other": ("pkg/",)})
    assert gpu_tools.main(["strip"]) == 0 and wheel.read_bytes() == before
    assert capsys.readouterr().out.strip() == "stripped what no run reads: nothing left to strip"
