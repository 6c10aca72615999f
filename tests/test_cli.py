"""The command line as a user meets it: refusals write nothing (the directory's bytes
are hashed before and after) and say one line with exit status 2; --resume continues
only the same run (extending a finished one gives the longer run's numbers, bitwise);
damaged checkpoints, Ctrl-C, progress, run info, sweeps with --set and --points, and
pooling of run directories.

Runs are tiny (1 seed, 6 episodes in chunks of 2) and share the persistent compile
cache set up in conftest.py, so each program compiles once per test session. A run
whose first compile or signals are checked has a process of its own; commands whose
process start is not what is checked (the refusals, a resume after a resume, the
steps of a sweep or a pooling) run one after another in one process (``cli_steps``),
each with its own exit status, stdout and stderr, so they trace each program once.
"""

from __future__ import annotations

import csv
import glob
import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from apfjax import run_files

import foreground
import tfevents

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RUN = os.path.join(ROOT, "run.py")
SMOKE = os.path.join(ROOT, "configs", "smoke.yaml")
TINY = ["--set", "train.seeds=1", "--set", "train.chunk_episodes=2", "--set", "agent.actor_lr=1E-3"]
KEYS = run_files.METRIC_NAMES


def cli(*args, env=None, timeout=900) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, RUN, *map(str, args)], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout, env=env)


# Runs commands one after another in one interpreter as run.py would (sys.argv set,
# main's status), with file descriptors 1 and 2 redirected per command, so whatever a
# command prints (C libraries included) is its own; an uncaught exception prints its
# traceback there, as the interpreter would. ("copy", SRC, DST) keeps a directory as it
# is between two commands.
STEPS = r"""
import json, os, shutil, sys, traceback
steps, work = json.loads(sys.argv[1]), sys.argv[2]
results = []
for i, step in enumerate(steps):
    if step[0] == "copy":
        shutil.copytree(step[1], step[2])
        continue
    out, err = os.path.join(work, f"{i}.out"), os.path.join(work, f"{i}.err")
    sys.stdout.flush(); sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with open(out, "w") as fo, open(err, "w") as fe:
        os.dup2(fo.fileno(), 1); os.dup2(fe.fileno(), 2)
        sys.argv = [step[1], *step[2]]
        try:
            from apfjax.cli import main
            status = main()
        except SystemExit as stop:
            status = stop.code
            if isinstance(status, str):
                print(status, file=sys.stderr)
                status = 1
        except BaseException:
            traceback.print_exc()
            status = 1
        sys.stdout.flush(); sys.stderr.flush()
        os.dup2(saved[0], 1); os.dup2(saved[1], 2)
    os.close(saved[0]); os.close(saved[1])
    results.append({"argv": step[2], "status": 0 if status is None else status, "out": out, "err": err})
    with open(os.path.join(work, "results.json"), "w") as fh:  # after each: a crash still shows the last
        json.dump(results, fh)
"""


def cli_steps(work, *steps, env=None, timeout=1800) -> list[subprocess.CompletedProcess]:
    """Run ``steps`` in one process: each an argv list for run.py, or ("copy", SRC, DST).
    Returns one CompletedProcess per command, in order. ``work``: a new folder for the
    captured output."""
    os.makedirs(work)
    plan = [("copy", str(s[1]), str(s[2])) if s[0] == "copy" else ("argv", RUN, list(map(str, s))) for s in steps]
    driver = subprocess.run([sys.executable, "-c", STEPS, json.dumps(plan), str(work)], cwd=ROOT,
                            capture_output=True, text=True, timeout=timeout, env=env)
    results = []
    if os.path.exists(os.path.join(work, "results.json")):
        with open(os.path.join(work, "results.json")) as fh:
            results = json.load(fh)
    last = open(results[-1]["err"]).read()[-2000:] if results else ""
    assert driver.returncode == 0 and not driver.stdout and not driver.stderr, (
        driver.returncode, driver.stdout[-2000:], driver.stderr[-3000:], "last command's stderr:", last)
    procs = []
    for r in results:
        with open(r["out"]) as out, open(r["err"]) as err:
            procs.append(subprocess.CompletedProcess([sys.executable, RUN, *r["argv"]], r["status"], out.read(),
                                                     err.read()))
    return procs


def ok(proc: subprocess.CompletedProcess) -> subprocess.CompletedProcess:
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    return proc


def tree(path) -> dict:
    """Every file and folder under ``path`` -> sha256 of its bytes (None for folders)."""
    out = {}
    if not os.path.exists(path):
        return out
    for folder, dirs, files in os.walk(path):
        for d in dirs:
            out[os.path.relpath(os.path.join(folder, d), path) + "/"] = None
        for f in files:
            with open(os.path.join(folder, f), "rb") as fh:
                out[os.path.relpath(os.path.join(folder, f), path)] = hashlib.sha256(fh.read()).hexdigest()
    return out


def assert_refused(proc: subprocess.CompletedProcess, *needles: str) -> None:
    err = proc.stderr.strip()
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    for needle in needles:
        assert needle in err, (needle, err)


def metrics(run_dir) -> dict:
    return run_files.read_metrics(str(run_dir))


def same(a: dict, b: dict) -> None:
    for k in KEYS:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def run_info(run_dir) -> dict:
    with open(os.path.join(run_dir, "run_info.json")) as fh:
        return json.load(fh)


# ------------------------------------------------------------------------ shared runs
@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return tmp_path_factory.mktemp("cli")


@pytest.fixture(scope="module")
def base(root):
    """The reference: 6 episodes, uninterrupted, with the progress bar (stderr) shown
    and TensorBoard event files in tb_base."""
    out = root / "base"
    proc = ok(cli("--config", SMOKE, *TINY, "--set", "train.episodes=6", "--out", out, "--no-report",
                  "--tensorboard", root / "tb_base"))
    return out, proc


@pytest.fixture(scope="module")
def interrupted(root):
    """A 4-episode run stopped by Ctrl-C that arrives while its first checkpoint is being
    written (the save is patched to send SIGINT to its own process first)."""
    out = root / "interrupted"
    driver = (
        "import os, signal, sys\n"
        "from apfjax.host import checkpoint\n"
        "real = checkpoint.save\n"
        "def save(*a, **k):\n"
        "    os.kill(os.getpid(), signal.SIGINT)\n"
        "    return real(*a, **k)\n"
        "checkpoint.save = save\n"
        "from apfjax.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n"
    )
    args = ["--config", SMOKE, *TINY, "--set", "train.episodes=4", "--out", str(out), "--quiet", "--no-report",
            "--tensorboard", str(root / "tb_resumed")]
    proc = subprocess.run([sys.executable, "-c", driver, *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=900)
    return out, proc


# ------------------------------------------------------------------------ a run
def test_progress_names_compile_eta_and_window_and_the_end_says_time_and_place(base):
    out, proc = base
    err = proc.stderr
    assert "compiling" in err
    assert "ETA after the next chunk" in err  # no ETA from the chunk that compiled
    assert "ETA 0:00" in err and "ep/s" in err  # then one from the later chunks
    assert "last 2 ep: ddpg R=" in err and "success=" in err  # the window of the figures
    last = proc.stdout.strip().splitlines()[-1]
    t = run_info(out)["seconds"]
    # one timing, split: compile, training, greedy evaluation (run_info.json's seconds)
    assert last.startswith(f"done: 6 episodes in {sum(t.values()):.1f} s over 1 segment(s): compile "
                           f"{t['compile']:.1f} s, training {t['train']:.1f} s, greedy evaluation "
                           f"{t['greedy']:.1f} s; results in {out}/"), last
    timings = [line for line in (proc.stdout + proc.stderr).splitlines() if re.search(r"episodes.* in [0-9.]+ s", line)]
    assert timings == [last], timings


def test_numbers_parse_as_numbers(base, tmp_path):
    out, _ = base
    with open(out / "config.yaml") as fh:
        assert yaml.safe_load(fh)["agent"]["actor_lr"] == 0.001  # --set agent.actor_lr=1E-3
    path = tmp_path / "exp.yaml"
    path.write_text(f"extends: {SMOKE}\nagent:\n  actor_lr: 1e-3\n  critic_lr: 5e+2\ntrain:\n  episodes: 2e+1\n")
    from apfjax import config

    cfg = config.load(str(path), config.parse_overrides(["apf.lr=1E-3", "agent.tau=-0e-0"]))
    assert (cfg.agent.actor_lr, cfg.agent.critic_lr, cfg.apf.lr, cfg.train.episodes) == (1e-3, 500.0, 1e-3, 20)
    assert isinstance(cfg.train.episodes, int) and cfg.agent.tau == 0.0


def test_command_txt_reruns_from_the_directory_and_names_the_code(base):
    out, _ = base
    from apfjax.host import provenance

    text = (out / "command.txt").read_text()
    assert text.splitlines()[0].startswith("# rerun: python run.py --config DIR/config.yaml --out NEW_DIR")
    assert str(out) not in text.splitlines()[0]
    assert f"source digest: {provenance.source_digest()}" in text and "command: " in text


def test_run_info_of_one_segment(base):
    out, _ = base
    info = run_info(out)
    m = metrics(out)
    assert info["segments_count"] == 1 and info["episodes_done"] == 6 and info["runs"] == 2
    assert info["loop_steps"] == int(m["length"].reshape(-1, 6).max(axis=0).sum())
    assert info["run_steps_taken"] == int(m["length"].sum())
    assert 0 < info["compile_s"] <= info["wall_s"] and info["segments"][0]["episodes"] == [0, 6]
    # the wall time split three ways: compile (the greedy evaluation's too), training, greedy evaluation
    seconds = info["seconds"]
    assert sorted(seconds) == ["compile", "greedy", "train"] and min(seconds.values()) > 0
    assert seconds["compile"] == info["compile_s"] and sum(seconds.values()) == pytest.approx(info["wall_s"])
    assert info["segments"][0]["seconds"] == seconds
    assert info["first_chunk_s_incl_compile"] < info["wall_s"]


# ------------------------------------------------------------------------ resume
def test_ctrl_c_finishes_the_save_under_way_then_says_how_to_resume(interrupted):
    out, proc = interrupted
    err = proc.stderr.strip()
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert f"Resume with: python run.py --out {out} --resume" in err
    assert os.path.isdir(out / "checkpoints" / "2")  # the save under way completed
    assert metrics(out)["env_return"].shape == (2, 1, 2)


def test_metrics_csv_holds_each_saved_chunk_while_training(interrupted):
    """Stopped after its first checkpoint, metrics.csv holds that chunk's rows, episode
    by episode (each: every agent and seed), with metrics.npz's numbers."""
    out, _ = interrupted
    m = metrics(out)
    with open(out / "metrics.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["episode"], r["agent"], r["seed"]) for r in rows] == [
        (str(e), a, "0") for e in range(2) for a in ("ddpg", "apf_ddpg")]
    for r in rows:
        a, e = list(m["agents"]).index(r["agent"]), int(r["episode"])
        for k in KEYS:
            assert float(r[k]) == pytest.approx(float(m[k][a, 0, e]), rel=1e-5, abs=1e-6), (k, r)


@pytest.fixture(scope="module")
def extended(base, interrupted, root):
    """The interrupted run resumed to its 4 episodes (kept as ``four``), then
    extended to 6 episodes (two commands, one process)."""
    out, _ = interrupted
    tb = ["--tensorboard", root / "tb_resumed"]
    resumed, proc = map(ok, cli_steps(root / "extended_output",
                                      ["--out", out, "--resume", "--quiet", "--no-report", *tb],
                                      ("copy", out, root / "four"),
                                      ["--out", out, "--resume", "--set", "train.episodes=6", "--quiet", "--no-report",
                                       *tb]))
    return out, root / "four", resumed, proc


def test_resume_after_ctrl_c_gives_the_uninterrupted_numbers(base, extended):
    _, four, resumed, _ = extended
    same(metrics(four), {k: v[..., :4] for k, v in metrics(base[0]).items()})
    assert "done: 4 episodes" in resumed.stdout and "2 segment(s)" in resumed.stdout


def test_extending_a_finished_run_equals_the_longer_run_and_run_info_adds_up(base, extended):
    out, four, _, proc = extended
    same(metrics(out), metrics(base[0]))
    info = run_info(out)
    segs = info["segments"]
    assert [s["episodes"] for s in segs] == [[0, 2], [2, 4], [4, 6]]
    assert segs[:2] == run_info(four)["segments"]
    for k in ("wall_s", "compile_s", "loop_steps", "run_steps_taken"):
        assert info[k] == pytest.approx(sum(s[k] for s in segs)), k
    for k in ("compile", "train", "greedy"):
        assert info["seconds"][k] == pytest.approx(sum(s["seconds"][k] for s in segs)), k
    # a greedy evaluation where a segment reached train.episodes (4, then 6), none before
    assert segs[0]["seconds"]["greedy"] == 0 and min(s["seconds"]["greedy"] for s in segs[1:]) > 0
    assert info["loop_steps"] == run_info(base[0])["loop_steps"]
    assert yaml.safe_load((out / "config.yaml").read_text())["train"]["episodes"] == 6
    assert (out / "command.txt").read_text().count("command: ") == 3
    assert "done: 6 episodes" in proc.stdout and "3 segment(s)" in proc.stdout


def test_metrics_csv_and_tensorboard_after_resumes_equal_the_uninterrupted_runs(base, extended, root):
    """Interrupted, resumed and extended, the run's metrics.csv is the uninterrupted
    run's, byte for byte; its TensorBoard folders hold one event file per segment, each
    later one starting at its first episode (purging what the earlier ones hold from
    there), and read back give the uninterrupted run's scalars."""
    out = extended[0]
    assert (out / "metrics.csv").read_bytes() == (base[0] / "metrics.csv").read_bytes()
    for agent in ("ddpg", "apf_ddpg"):
        for run in ("mean", "seed_0"):
            folder = root / "tb_resumed" / agent / run
            paths = tfevents.files(folder)
            assert len(paths) == 3, paths
            for path, start in zip(paths[1:], (2, 4)):
                starts = [ev.step for ev in tfevents.events(path) if ev.HasField("session_log")]
                assert starts == [start], (path, starts)
            assert tfevents.scalars(folder) == tfevents.scalars(root / "tb_base" / agent / run)


def test_tensorboard_scalars_are_the_metrics_of_every_episode(base, root):
    out, _ = base
    m = metrics(out)
    for a, agent in enumerate(m["agents"]):
        got = tfevents.scalars(root / "tb_base" / agent / "seed_0")
        shown = [*KEYS, "critic_loss", "apf_loss"] if agent.startswith("apf_") else \
            [*(k for k in KEYS if k != "apf_updates"), "critic_loss"]
        assert sorted(got) == sorted(shown), agent
        for k in (k for k in KEYS if k in shown):
            assert got[k] == {e: float(np.float32(m[k][a, 0, e])) for e in range(6)}, k


def test_tensorboard_without_its_package_is_refused_before_anything(root, monkeypatch, capsys):
    from apfjax import cli

    monkeypatch.setitem(sys.modules, "tensorboardX", None)  # import tensorboardX raises ImportError
    out, tb = root / "no_tensorboardx", root / "tb_none"
    for argv in (["--config", SMOKE, *TINY, "--out", str(out), "--tensorboard", str(tb)],
                 ["sweep", os.path.join(ROOT, "configs", "sweeps", "gamma_f.yaml"), "--out", str(out),
                  "--tensorboard", str(tb)]):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "--tensorboard needs tensorboardX" in err, err
        assert "pip install 'apfjax[tb]'" in err
    assert not out.exists() and not tb.exists()


def test_unreadable_latest_checkpoint_falls_back_and_gives_the_same_numbers(base, extended, root):
    out = root / "damaged"
    shutil.copytree(extended[0], out)  # checkpoints 4 and 6
    files = glob.glob(str(out / "checkpoints" / "6" / "**" / "d" / "*"), recursive=True)
    assert files
    for f in files:
        with open(f, "r+b") as fh:
            fh.truncate(os.path.getsize(f) // 2)
    # a finished run has nothing to read; extended, it must read a checkpoint
    proc = ok(cli("--out", out, "--resume", "--set", "train.episodes=8", "--quiet", "--no-report"))
    lines = [ln for ln in proc.stderr.splitlines() if "can't be read" in ln]
    assert len(lines) == 1 and "checkpoint 6" in lines[0] and "resuming from checkpoint 4" in lines[0], proc.stderr
    same({k: v[..., :6] for k, v in metrics(out).items()}, metrics(base[0]))
    assert sorted(os.listdir(out / "checkpoints")) == ["6", "8"]


def test_resume_of_a_finished_run_changes_only_report_fields_and_notes_devices(base, root):
    out = root / "finished"
    shutil.copytree(base[0], out)
    before = tree(out)
    env = dict(os.environ, XLA_FLAGS=(os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"))
    proc = ok(cli("--out", out, "--resume", "--devices", "2", "--set", "report.last_window=3", "--no-report", env=env))
    assert "used 1 device(s) so far and continues on 2; on a GPU that can change its numbers" in proc.stderr
    assert "nothing to train" in proc.stderr
    after = tree(out)
    changed = {k for k in before.keys() | after.keys() if before.get(k) != after.get(k)}
    assert changed == {"config.yaml", "command.txt"}, changed
    assert yaml.safe_load((out / "config.yaml").read_text())["report"]["last_window"] == 3


def test_a_resume_with_nothing_to_do_writes_nothing(base, root, capsys):
    """A finished run resumed with its own config (with or without the report) leaves
    every byte of its directory as it was; without a report yet, the resume writes the
    report and says so in command.txt, and nothing else."""
    from apfjax import cli as cli_module

    out = root / "finished_unchanged"
    shutil.copytree(base[0], out)  # trained with --no-report
    before = tree(out)
    assert cli_module.main(["--out", str(out), "--resume"]) == 0
    after = tree(out)
    changed = {k for k in before.keys() | after.keys() if before.get(k) != after.get(k)}
    assert changed == {"command.txt", "report.md", "stats.json"} | {f for f in after if f.startswith("fig_")}, changed
    assert "nothing to train" in capsys.readouterr().err
    for argv in (["--out", str(out), "--resume"], ["--out", str(out), "--resume", "--no-report", "--quiet"]):
        assert cli_module.main(argv) == 0
        assert tree(out) == after, argv
        err = capsys.readouterr().err
        assert "all 6 episodes are done; nothing to train, and nothing written" in err, err


def test_a_resume_checks_its_directory_once(base, root, monkeypatch, capsys):
    """``train --resume`` reads config.yaml and run_info.json once for its checks (the
    command line and the runner share them); the closing summary reads the run info
    the command leaves."""
    from apfjax import cli as cli_module

    out = root / "checked_once"
    shutil.copytree(base[0], out)
    reads = {"config": 0, "run_info": 0}
    real_config, real_info = run_files.read_config_mapping, run_files.read_run_info

    def config_mapping(run_dir, *args, **kwargs):
        reads["config"] += os.path.samefile(run_dir, out)
        return real_config(run_dir, *args, **kwargs)

    def run_info(run_dir):
        reads["run_info"] += os.path.samefile(run_dir, out)
        return real_info(run_dir)

    monkeypatch.setattr(run_files, "read_config_mapping", config_mapping)
    monkeypatch.setattr(run_files, "read_run_info", run_info)
    assert cli_module.main(["--out", str(out), "--resume", "--no-report"]) == 0
    assert "nothing to train" in capsys.readouterr().err
    assert reads == {"config": 1, "run_info": 2}


# ------------------------------------------------------------------------ NaN
@pytest.fixture(scope="module")
def diverged(root):
    """Learning rates of 1e30: a run, its resume, and a sweep's point 'hot' (of two,
    run alone with --points) and the sweep's resume, in one process."""
    sweep = root / "hot.yaml"
    sweep.write_text(f"base: {SMOKE}\npoints:\n  - {{name: calm}}\n"
                     "  - {name: hot, agent.critic_lr: 1.0e+30, agent.actor_lr: 1.0e+30}\n")
    small = ["--set", "train.seeds=1", "--set", "train.chunk_episodes=2", "--set", "train.episodes=4", "--quiet"]
    run, swept = root / "nan", root / "nan_sweep"
    procs = cli_steps(root / "nan_output",
                      ["--config", SMOKE, *TINY, "--set", "train.episodes=4", "--set", "agent.critic_lr=1e30",
                       "--set", "agent.actor_lr=1e30", "--out", run, "--quiet"],
                      ["--out", run, "--resume", "--quiet"],
                      ["sweep", sweep, *small, "--points", "hot", "--out", swept],
                      ["sweep", sweep, *small, "--points", "hot", "--out", swept, "--resume"])
    return run, swept, procs


def _one_line(proc, status: int) -> str:
    err = proc.stderr.strip()
    assert proc.returncode == status, (proc.returncode, err[-2000:])
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err


def test_a_nan_stop_is_one_line_with_status_3_and_keeps_the_run_directory(diverged):
    run, _, (train, resume, _, _) = diverged
    err = _one_line(train, 3)
    assert err.startswith("error: NaN/inf in training: agent ddpg, seed 0, episode 0;") and str(run) in err, err
    assert sorted(os.listdir(run)) == ["command.txt", "config.yaml", "metrics.csv", "metrics.npz", "run_info.json"]
    assert metrics(run)["env_return"].shape == (2, 1, 0)  # it diverged in the first episode
    assert run_info(run)["diverged"] == {"agent": "ddpg", "seed": 0, "episode": 0}
    assert "command: " in (run / "command.txt").read_text()
    assert yaml.safe_load((run / "config.yaml").read_text())["agent"]["critic_lr"] == 1e30
    before = tree(run)
    assert "stopped on NaN/inf in training (agent ddpg, seed 0, episode 0)" in _one_line(resume, 2)
    assert tree(run) == before


def test_a_nan_in_a_sweep_stops_it_naming_the_point(diverged):
    _, swept, (_, _, sweep, resume) = diverged
    err = _one_line(sweep, 3)
    assert err.startswith("error: sweep point 1 (hot): NaN/inf in training: agent ddpg, seed 0, episode 0;"), err
    assert run_info(swept / "hot")["diverged"]["episode"] == 0 and not (swept / "calm").exists()
    before = tree(swept)
    err = _one_line(resume, 2)
    assert "sweep point 1 (hot)" in err and "stopped on NaN/inf" in err, err
    assert tree(swept) == before


# ------------------------------------------------------------------------ refusals
def _refusal_cases(root, base_dir):
    """name -> (argv, expected substrings, directories that must not change)."""
    empty = root / "empty"
    empty.mkdir(exist_ok=True)
    no_ckpt = root / "no_ckpt"
    no_ckpt.mkdir(exist_ok=True)
    shutil.copy(base_dir / "config.yaml", no_ckpt / "config.yaml")
    bad_yaml = root / "bad.yaml"
    bad_yaml.write_text("train:\n  seeds: [1, 2\n")
    corrupt = root / "corrupt"
    corrupt.mkdir(exist_ok=True)
    (corrupt / "metrics.npz").write_bytes(b"PK\x03\x04 not a zip")
    a_file = root / "a_file"
    a_file.write_text("x")
    read_only = root / "read_only"
    read_only.mkdir(exist_ok=True)
    os.chmod(read_only, 0o555)
    sweep = root / "sweep_bad.yaml"
    sweep.write_text(f"base: {SMOKE}\ngrid:\n  apf.gamma_f: [1.0, 0.5]\n")
    sweep_unknown = root / "sweep_unknown.yaml"
    sweep_unknown.write_text(f"base: {SMOKE}\npoints: [{{agent.gamma: 0.9}}]\ngird: {{}}\n")
    sweep_value = root / "sweep_value.yaml"
    sweep_value.write_text(f"base: {SMOKE}\npoints: [{{name: hot, agent.gamma: 1.5}}, {{}}]\n")
    split = root / "sweep_split.yaml"
    split.write_text(f"base: {SMOKE}\npoints:\n  - {{name: split, train.seeds: 4, parts: 2}}\n  - {{name: whole}}\n")
    split_empty = root / "sweep_split_empty.yaml"  # 4 seeds in 3 parts: 2, 2 and none
    split_empty.write_text(f"base: {SMOKE}\npoints: [{{name: split, train.seeds: 4, parts: 3}}]\n")
    damaged_info = root / "damaged_info"  # a run whose run_info.json was cut short
    shutil.copytree(base_dir, damaged_info, ignore=shutil.ignore_patterns("checkpoints"))
    (damaged_info / "checkpoints" / "6").mkdir(parents=True)
    (damaged_info / "run_info.json").write_text('{"episodes_done": 6, "segm')
    damaged_config = root / "damaged_config"
    shutil.copytree(base_dir, damaged_config, ignore=shutil.ignore_patterns("checkpoints"))
    (damaged_config / "config.yaml").write_text("train: [1, 2\n")
    new = root / "never_written"
    cfg = ["--config", SMOKE, *TINY, "--set", "train.episodes=6"]
    return {
        "resume_with_a_damaged_run_info": (["--out", damaged_info, "--resume"],
                                           [f"{damaged_info / 'run_info.json'} can't be read"], [damaged_info]),
        "new_run_over_a_damaged_run_info": ([*cfg, "--out", damaged_info], ["run_info.json can't be read"],
                                            [damaged_info]),
        "report_with_a_damaged_run_info": (["report", damaged_info], ["run_info.json can't be read"], [damaged_info]),
        "resume_with_a_damaged_config": (["--out", damaged_config, "--resume"],
                                         [f"{damaged_config / 'config.yaml'}: malformed YAML"], [damaged_config]),
        "tensorboard_of_another_run": ([*cfg, "--out", new, "--tensorboard", root / "tb_base"],
                                       ["--tensorboard", "already holds event files of ddpg, apf_ddpg"],
                                       [new, root / "tb_base"]),
        "tensorboard_is_a_file": ([*cfg, "--out", new, "--tensorboard", a_file], ["--tensorboard", "is a file"],
                                  [new, a_file]),
        "out_exists_without_resume": (
            [*cfg, "--set", "agent.actor_lr=0.5", "--out", base_dir], ["holds a run", "pass --resume"], [base_dir]),
        "resume_with_another_config": (
            ["--out", base_dir, "--resume", "--set", "agent.actor_lr=0.5", "--set", "agent.gamma=0.9"],
            ["agent.actor_lr: 0.001 -> 0.5", "agent.gamma: 0.99 -> 0.9", "allowed to differ"], [base_dir]),
        "resume_with_fewer_episodes": (
            ["--out", base_dir, "--resume", "--set", "train.episodes=4"], ["train.episodes: 6 -> 4"], [base_dir]),
        "resume_with_the_original_file": (
            ["--config", SMOKE, "--out", base_dir, "--resume"], ["train.seeds: 1 -> 2", "train.chunk_episodes"],
            [base_dir]),
        "resume_without_a_run": (["--out", empty, "--resume"], ["no config.yaml"], [empty]),
        "resume_without_checkpoints": ([*cfg, "--out", no_ckpt, "--resume"], ["no checkpoint"], [no_ckpt]),
        "resume_a_missing_directory": (["--out", new, "--resume"], ["does not exist"], [new]),
        "resume_without_out": ([*cfg, "--resume"], ["--resume needs --out"], []),
        "devices_0": ([*cfg, "--devices", "0", "--out", new], ["--devices 0 is not allowed"], [new]),
        "devices_too_many": ([*cfg, "--devices", "5", "--out", new], ["--devices 5 is not allowed; allowed: 1..1"],
                             [new]),
        "malformed_yaml": (["--config", bad_yaml, "--out", new], ["malformed YAML at line 3"], [new]),
        "config_is_a_directory": (["--config", root, "--out", new], ["is a directory"], [new]),
        "config_missing": (["--config", root / "nope.yaml", "--out", new], ["not found"], [new]),
        "bad_value": ([*cfg, "--set", "env.collision=none", "--out", new], ["env.collision='none'", "'full'"], [new]),
        "unknown_key": ([*cfg, "--set", "agent.actr_lr=1", "--out", new], ["agent.actr_lr", "actor_lr"], [new]),
        "set_without_equals": ([*cfg, "--set", "agent.actor_lr", "--out", new], ["--set expects key=value"], [new]),
        "unknown_flag": ([*cfg, "--frobnicate"], ["unrecognized arguments: --frobnicate"], []),
        "out_is_a_file": ([*cfg, "--out", a_file], ["is a file"], [a_file]),
        "out_is_read_only": ([*cfg, "--out", read_only / "run"], ["not writable"], [read_only]),
        "report_without_metrics": (["report", empty], ["metrics.npz not found"], [empty]),
        "report_corrupt_metrics": (["report", corrupt], ["can't be read", "BadZipFile"], [corrupt]),
        "pool_without_out": (["report", base_dir, corrupt], ["needs --out"], [base_dir, corrupt]),
        "sweep_missing_file": (["sweep", root / "nope.yaml", "--out", new], ["sweep file not found"], [new]),
        "sweep_malformed": (["sweep", bad_yaml, "--out", new], ["malformed YAML"], [new]),
        "sweep_unknown_key": (["sweep", sweep_unknown, "--out", new], ["unknown key 'gird'"], [new]),
        "sweep_bad_point_value": (["sweep", sweep_value, "--out", new], ["point 0 (hot)", "agent.gamma=1.5"], [new]),
        "sweep_set_of_a_varied_key": (["sweep", sweep, "--set", "apf.gamma_f=0.9", "--out", new],
                                      ["--set apf.gamma_f", "varies"], [new]),
        "sweep_bad_points": (["sweep", sweep, "--points", "0,7", "--out", new], ["--points 0,7", "0..1"], [new]),
        "sweep_resume_nothing": (["sweep", sweep, "--out", empty, "--resume"], ["no sweep.yaml"], [empty]),
        "sweep_unknown_point_name": (["sweep", split, "--points", "split,nope", "--out", new],
                                     ["'nope' is not a point", "names: split, whole"], [new]),
        "sweep_point_twice": (["sweep", split, "--points", "split,0", "--part", "0", "--out", new],
                              ["point 0 (split) is given twice"], [new]),
        "sweep_part_of_a_whole_point": (["sweep", split, "--points", "split,whole", "--part", "0", "--out", new],
                                        ["--part 0: sweep point 1 (whole) is not split", "points with parts: split"],
                                        [new]),
        "sweep_part_out_of_range": (["sweep", split, "--points", "split", "--part", "2", "--out", new],
                                    ["has 2 parts; allowed: --part 0..1"], [new]),
        "sweep_part_without_seeds": (["sweep", split_empty, "--out", new],
                                     ["point 0 (split): parts: 3 leaves the last part without seeds"], [new]),
    }


@pytest.fixture(scope="module")
def refusals(root, base):
    """Every refusal, one after another in one process (they only read), with the
    hashes of the directories each may touch before and after all of them."""
    cases = _refusal_cases(root, base[0])
    if os.geteuid() == 0:  # root may write into a read-only directory: that case would train
        del cases["out_is_read_only"]
    before = {name: [tree(d) for d in dirs] for name, (_, _, dirs) in cases.items()}
    procs = dict(zip(cases, cli_steps(root / "refusals_output", *(argv for argv, _, _ in cases.values()))))
    after = {name: [tree(d) for d in dirs] for name, (_, _, dirs) in cases.items()}
    os.chmod(root / "read_only", 0o755)
    return cases, procs, before, after


@pytest.mark.parametrize("name", [
    "resume_with_a_damaged_run_info", "new_run_over_a_damaged_run_info", "report_with_a_damaged_run_info",
    "resume_with_a_damaged_config", "tensorboard_of_another_run", "tensorboard_is_a_file", "out_exists_without_resume", "resume_with_another_config", "resume_with_fewer_episodes",
    "resume_with_the_original_file", "resume_without_a_run", "resume_without_checkpoints",
    "resume_a_missing_directory", "resume_without_out", "devices_0", "devices_too_many", "malformed_yaml", "config_is_a_directory",
    "config_missing", "bad_value", "unknown_key", "set_without_equals", "unknown_flag", "out_is_a_file",
    "out_is_read_only", "report_without_metrics", "report_corrupt_metrics", "pool_without_out",
    "sweep_missing_file", "sweep_malformed", "sweep_unknown_key", "sweep_bad_point_value",
    "sweep_set_of_a_varied_key", "sweep_bad_points", "sweep_resume_nothing", "sweep_unknown_point_name",
    "sweep_point_twice", "sweep_part_of_a_whole_point", "sweep_part_out_of_range", "sweep_part_without_seeds"])
def test_refusal_is_one_line_and_writes_nothing(refusals, name):
    cases, procs, before, after = refusals
    if name not in cases:
        pytest.skip("root may write into a read-only directory")
    assert_refused(procs[name], *cases[name][1])
    assert after[name] == before[name], name


def test_ctrl_c_before_the_first_checkpoint_writes_nothing(root):
    out = root / "stopped_early"
    cmd = [sys.executable, RUN, "--config", SMOKE, *TINY, "--set", "train.episodes=4", "--out", str(out)]
    proc = foreground.popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 300
    seen = ""
    while "compiling" not in seen and time.time() < deadline:
        seen += proc.stderr.read(1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err and "nothing was written" in err
    assert not out.exists()


def test_no_gpu_warns_in_one_line_then_continues(root):
    out = root / "paper_on_cpu"
    proc = subprocess.Popen([sys.executable, RUN, "--out", str(out), "--quiet"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stderr.readline()
        assert "no GPU" in line and "takes hours" in line and "configs/smoke.yaml" in line, line
        time.sleep(1.0)
        assert proc.poll() is None  # it goes on training the full protocol
    finally:
        proc.kill()
        proc.wait()


# ------------------------------------------------------------------------ sweeps
def test_sweep_points_set_command_txt_and_its_copy_reruns_in_place(base, root):
    sweep = root / "gamma.yaml"
    sweep.write_text(f"base: {SMOKE}\nseed: 0\ngrid:\n  apf.gamma_f: [1.0, 0.5]\n")
    other = root / "gamma2.yaml"
    other.write_text(f"base: {SMOKE}\nseed: 0\ngrid:\n  apf.gamma_f: [1.0, 0.9]\n")
    out = root / "sweep"
    first, before, after = root / "sweep_point_0", root / "sweep_before_refusals", root / "sweep_after_refusals"
    sets = [*TINY, "--set", "train.episodes=6"]
    procs = cli_steps(
        root / "sweep_output",
        ["sweep", sweep, *sets, "--points", "0", "--out", out, "--quiet", "--tensorboard", root / "tb_sweep"],
        ("copy", out, first),  # the directory after point 0 alone
        # the directory's own sweep.yaml, run in place, adds the other point
        ["sweep", out / "sweep.yaml", "--points", "1", "--out", out, "--quiet"],
        ("copy", out, before),
        ["sweep", sweep, *sets, "--points", "0", "--out", out],
        ["sweep", other, *sets, "--out", out, "--resume"],
        ["sweep", sweep, *sets, "--set", "agent.tau=0.5", "--out", out, "--resume"],
        ("copy", out, after),
        ["sweep", out / "sweep.yaml", "--out", out, "--resume", "--quiet"],  # all done: checks pass, no training
    )
    run0, run1, refused_done, refused_other, refused_tau, resumed = procs

    ok(run0)
    assert sorted(p.name for p in first.iterdir() if p.is_dir()) == ["gamma_f=1.0"]
    same(metrics(first / "gamma_f=1.0"), metrics(base[0]))  # --set reached the point: it is the base run
    for d in (first, first / "gamma_f=1.0"):
        assert (d / "command.txt").read_text().count("command: ") == 1
    assert [r["point"] for r in json.loads((first / "comparison.json").read_text())] == ["gamma_f=1.0"] * 2
    assert sorted(os.listdir(root / "tb_sweep")) == ["gamma_f=1.0"]  # DIR/<point>/<agent>/<mean or seed_s>
    assert (tfevents.scalars(root / "tb_sweep" / "gamma_f=1.0" / "apf_ddpg" / "seed_0")
            == tfevents.scalars(root / "tb_base" / "apf_ddpg" / "seed_0"))  # the point is the base run

    ok(run1)
    half = metrics(before / "gamma_f=0.5")
    np.testing.assert_array_equal(half["env_return"][0], metrics(base[0])["env_return"][0])  # DDPG ignores γ_F
    rows = json.loads((before / "comparison.json").read_text())
    assert [(r["point"], r["agent"]) for r in rows] == [
        ("gamma_f=1.0", "ddpg"), ("gamma_f=1.0", "apf_ddpg"), ("gamma_f=0.5", "ddpg"), ("gamma_f=0.5", "apf_ddpg")]
    assert (before / "command.txt").read_text().count("command: ") == 2

    assert_refused(refused_done, "already has results", "--resume")
    assert_refused(refused_other, "another sweep")
    assert_refused(refused_tau, "point 0 (gamma_f=1.0)", "agent.tau: 0.005 -> 0.5")
    assert tree(after) == tree(before)
    ok(resumed)  # a finished sweep resumed with nothing to do: not one byte changes
    assert "nothing to train, and nothing written" in resumed.stderr
    assert tree(out) == tree(after)


# ------------------------------------------------------------------------ pooling
@pytest.fixture(scope="module")
def seed_ranges(base, root):
    """Runs of one config over seed ids 0-1, 2-3 and 0-3, the first two pooled by hand,
    and a sweep whose point ``split`` has those 4 seeds in 2 parts, one command each,
    plus a point ``own`` with its own config file; all in one process with two host
    devices. XLA:CPU may round an 8-run batch differently in the last bit from a 4-run
    one, so the 4-seed run is spread over the 2 devices and the rest runs on one:
    every run computes in a batch of 4, as in the parts."""
    exp = root / "ten.yaml"
    exp.write_text(f"extends: {SMOKE}\ntrain:\n  episodes: 1e+1\n")  # a number, also in a YAML file
    (root / "ten_lr.yaml").write_text(f"extends: {exp}\nagent:\n  actor_lr: 0.001\n")  # vmappable: same program
    study = root / "study.yaml"
    study.write_text(f"base: {exp}\nseed: 0\npoints:\n  - {{name: split, train.seeds: 4, parts: 2}}\n"
                     "  - {name: own, config: ten_lr.yaml}\n")
    common = ["--config", exp, "--quiet", "--no-report"]
    env = dict(os.environ, XLA_FLAGS=(os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"))
    d = {name: root / name for name in ("seeds0-1", "seeds2-3", "seeds0-3", "pooled", "pool_refused", "study",
                                        "study_part0", "study_refused", "study_part1")}
    part = lambda k: ["sweep", study, "--points", "split", "--part", k, "--devices", "1", "--out", d["study"], "--quiet"]
    procs = cli_steps(
        root / "pooling_output",
        [*common, "--devices", "1", "--out", d["seeds0-1"]],
        [*common, "--devices", "1", "--set", "train.seed=2", "--out", d["seeds2-3"]],
        [*common, "--devices", "2", "--set", "train.seeds=4", "--out", d["seeds0-3"]],
        ["report", d["seeds0-1"], d["seeds2-3"], "--out", d["pooled"]],
        ["report", d["seeds0-3"]],
        ["report", d["seeds0-1"], d["seeds0-3"], "--out", d["pool_refused"]],
        ["report", d["seeds0-1"], base[0], "--out", d["pool_refused"]],
        part(0),
        ("copy", d["study"], d["study_part0"]),
        part(0),  # refused: it has results
        ("copy", d["study"], d["study_refused"]),
        part(1),  # the last part: pooled
        ("copy", d["study"], d["study_part1"]),
        ["sweep", study, "--points", "own", "--devices", "1", "--out", d["study"], "--quiet"],
        ["report", d["study"]],
        env=env)
    return d, procs


def test_pooling_two_runs_equals_one_run_of_their_seeds(seed_ranges):
    """Two 2-seed runs (seed ids 0-1 and 2-3) pooled give the 4-seed run's numbers and
    statistics."""
    d, procs = seed_ranges
    a, b, four, pooled, dest = d["seeds0-1"], d["seeds2-3"], d["seeds0-3"], d["pooled"], d["pool_refused"]
    for proc in procs[:5]:
        ok(proc)
    got = metrics(pooled)
    for k in KEYS:
        np.testing.assert_array_equal(got[k], np.concatenate([metrics(a)[k], metrics(b)[k]], axis=1), err_msg=k)
    same(got, metrics(four))
    assert json.loads((pooled / "stats.json").read_text()) == json.loads((four / "stats.json").read_text())
    cfg = yaml.safe_load((pooled / "config.yaml").read_text())
    assert [(p["dir"], p["train.seed"], p["train.seeds"]) for p in cfg.pop("pooled_from")] == [
        (str(a), 0, 2), (str(b), 2, 2)]
    assert cfg == yaml.safe_load((four / "config.yaml").read_text())
    for f in ("report.md", "fig_returns.png", "metrics.csv"):
        assert (pooled / f).exists()

    assert_refused(procs[5], "overlaps", "disjoint seed ranges")
    assert_refused(procs[6], "differ in", "agent.actor_lr: 0.01 -> 0.001")
    assert not dest.exists()


def test_sweep_parts_hold_their_seeds_and_pool_when_the_last_one_ends(seed_ranges):
    """`sweep --points split --part K`: part K holds seed ids 2K, 2K+1 (the runs of those
    seeds, bitwise), the comparison names the missing part until the last one ends,
    that command pools the parts into split/ (as pooling by hand does), and `report` on
    the sweep directory keeps a current pooling. A point named by name trains its own
    config file."""
    d, procs = seed_ranges
    first, again, last, own, report = procs[7:]
    after0, after1 = d["study_part0"], d["study_part1"]

    ok(first)
    assert sorted(p.name for p in after0.iterdir() if p.is_dir()) == ["split_part0"]
    same(metrics(after0 / "split_part0"), metrics(d["seeds0-1"]))
    train = yaml.safe_load((after0 / "split_part0" / "config.yaml").read_text())["train"]
    assert (train["seed"], train["seeds"]) == (0, 2)
    assert "--part 0" in (after0 / "split_part0" / "command.txt").read_text()
    note = "split: part 1 of 2 missing; part 0 alone is not reported as the point"
    assert f"- {note}" in (after0 / "comparison.md").read_text() and "- own: not run" in (after0 / "comparison.md").read_text()
    assert f"incomplete: {note}" in first.stdout
    assert json.loads((after0 / "comparison.json").read_text()) == []

    assert_refused(again, "sweep point 0 (split) part 0 already has results")
    assert tree(d["study_refused"]) == tree(after0)

    ok(last)
    assert "pooled the 2 parts of split" in last.stderr
    same(metrics(after1 / "split_part1"), metrics(d["seeds2-3"]))
    pooled = after1 / "split"
    same(metrics(pooled), metrics(d["pooled"]))
    assert json.loads((pooled / "stats.json").read_text()) == json.loads((d["pooled"] / "stats.json").read_text())
    cfg = yaml.safe_load((pooled / "config.yaml").read_text())
    assert [(p["dir"], p["train.seed"], p["train.seeds"]) for p in cfg.pop("pooled_from")] == [
        ("../split_part0", 0, 2), ("../split_part1", 2, 2)]
    by_hand = yaml.safe_load((d["pooled"] / "config.yaml").read_text())
    assert cfg == {k: v for k, v in by_hand.items() if k != "pooled_from"}
    assert not (pooled / "metrics.csv").exists()
    rows = json.loads((after1 / "comparison.json").read_text())
    assert [(r["point"], r["agent"], r["seeds"]) for r in rows] == [("split", "ddpg", 4), ("split", "apf_ddpg", 4)]
    parts_wall = sum(run_info(after1 / f"split_part{k}")["wall_s"] for k in (0, 1))
    assert rows[0]["wall_s"] == pytest.approx(parts_wall)

    ok(own)
    assert yaml.safe_load((d["study"] / "own" / "config.yaml").read_text())["agent"]["actor_lr"] == 0.001
    assert yaml.safe_load((d["study"] / "split_part0" / "config.yaml").read_text())["agent"]["actor_lr"] == 0.01
    ok(report)
    assert tree(d["study"] / "split")["metrics.npz"] == tree(pooled)["metrics.npz"]  # current: not pooled again
    rows = json.loads((d["study"] / "comparison.json").read_text())
    assert [(r["point"], r["agent"]) for r in rows] == [
        ("split", "ddpg"), ("split", "apf_ddpg"), ("own", "ddpg"), ("own", "apf_ddpg")]
    assert "Points without a complete result" not in (d["study"] / "comparison.md").read_text()
