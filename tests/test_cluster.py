"""``sweep --ray`` on a local Ray cluster of 2 CPUs (``ray.init(num_cpus=2)``, one for
the module): the parts' metrics bitwise equal to the serial sweep's, a worker killed
with SIGKILL after its part's first checkpoint retried and resumed, a diverging point
named while the others finish, Ctrl-C leaving every part resumable, and the refusals
(Ray missing, no cluster at the address, an --out the workers don't see, flags --ray
can't honour), each one line with nothing written.

Workers see what a real cluster never sets (``cluster.HIDDEN_ENV``,
``cluster.PID_DIR_ENV``): a folder that the probe finds on each node's own disk
instead, which stands for storage the workers don't share, and a folder where each
task writes its PID, so that a test can kill the process that trains a given part.
``-m "not ray"`` skips the tests that need the cluster."""

from __future__ import annotations

import glob
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np
import pytest
import yaml

from apfjax import cli, run_files
from apfjax.host import cluster, sweep

import foreground

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMOKE = os.path.join(ROOT, "configs", "smoke.yaml")


def _sweep_file(folder, points: list, episodes: int = 30) -> str:
    path = os.path.join(str(folder), "sweep.in.yaml")
    with open(path, "w") as fh:
        yaml.safe_dump({"base": SMOKE, "seed": 0, "set": {"train.episodes": episodes, "train.chunk_episodes": 10},
                        "points": points}, fh)
    return path


# Two points, one of them in two parts; every unit holds one seed per agent, so that all
# train with the same compiled programs. b's parts run long enough after their first
# checkpoint for a test to kill one mid-training.
POINTS = [{"name": "a", "train.seeds": 1, "agent.actor_lr": 0.002},
          {"name": "b", "train.seeds": 2, "parts": 2, "train.episodes": 100}]
UNITS = ("a", "b_part0", "b_part1", "b")


@pytest.fixture(scope="module")
def ray_cluster(tmp_path_factory):
    ray = pytest.importorskip("ray")
    hidden = str(tmp_path_factory.mktemp("unshared"))
    pids = str(tmp_path_factory.mktemp("pids"))
    ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level="WARNING",  # never another's
             runtime_env={"env_vars": {cluster.HIDDEN_ENV: hidden, cluster.PID_DIR_ENV: pids}})
    yield {"hidden": hidden, "pids": pids}
    ray.shutdown()


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    """The serial sweep of POINTS, in this process."""
    folder = tmp_path_factory.mktemp("serial")
    path = _sweep_file(folder, POINTS)
    sweep.run_sweep(path, str(folder / "out"), progress=False, argv=["run.py", "sweep", path])
    return path, str(folder / "out")


def _kill_after_first_checkpoint(run_dir: str, pid_file: str, killed: list) -> threading.Thread:
    """A thread that SIGKILLs the process named in ``pid_file`` once ``run_dir`` holds
    its first checkpoint, and notes the PID in ``killed``."""
    def watch():
        deadline = time.time() + 300
        while time.time() < deadline and not run_files.checkpoint_steps(run_dir):
            time.sleep(0.01)
        with open(pid_file) as fh:
            pid = int(fh.read())
        os.kill(pid, signal.SIGKILL)
        killed.append((pid, run_files.checkpoint_steps(run_dir)))

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    return thread


@pytest.fixture(scope="module")
def on_ray(ray_cluster, serial, tmp_path_factory):
    """The same sweep with --ray, b_part1's worker killed after its first checkpoint."""
    path, _ = serial
    out = str(tmp_path_factory.mktemp("ray") / "out")
    killed: list = []
    watcher = _kill_after_first_checkpoint(os.path.join(out, "b_part1"),
                                           os.path.join(ray_cluster["pids"], "b_part1.pid"), killed)
    status = cli.main(["sweep", path, "--ray", "--out", out, "--quiet"])
    watcher.join(timeout=5)
    return status, out, killed


def _without_wall_times(text: str) -> str:
    return re.sub(r"\| (\d+|n/a) s \|", "| s |", text)


@pytest.mark.ray
def test_a_ray_sweep_gives_the_serial_sweeps_numbers_and_comparison(on_ray, serial):
    status, out, _ = on_ray
    _, reference = serial
    assert status == 0
    for unit in UNITS:
        ours, theirs = run_files.read_metrics(os.path.join(out, unit)), run_files.read_metrics(
            os.path.join(reference, unit))
        assert sorted(ours) == sorted(theirs), unit
        for k, v in theirs.items():
            np.testing.assert_array_equal(ours[k], v, err_msg=f"{unit}: {k}")
    with open(os.path.join(out, "comparison.md")) as fh, open(os.path.join(reference, "comparison.md")) as gh:
        ours, theirs = fh.read(), gh.read()
    assert _without_wall_times(ours) == _without_wall_times(theirs)
    assert "| b | ddpg · apf_ddpg | 2 |" in ours
    # the driver wrote the sweep directory's own files, once
    with open(os.path.join(out, "command.txt")) as fh:
        text = fh.read()
    assert text.count("command: ") == 1 and "--ray" in text and "device: Ray cluster, 1 node(s): 2 CPUs, 0 GPUs" in text
    with open(os.path.join(out, "b", "stats.json")) as fh:
        assert json.load(fh)["seeds"] == 2  # the parts pooled into b/


@pytest.mark.ray
def test_a_killed_worker_is_retried_and_resumes_from_its_checkpoint(on_ray, serial):
    status, out, killed = on_ray
    assert status == 0 and len(killed) == 1, killed
    pid, steps_then = killed[0]
    assert steps_then and steps_then[-1] < 100  # killed mid-training, after a checkpoint
    info = run_files.read_run_info(os.path.join(out, "b_part1"))
    assert info["segments_count"] == 2 and info["segments"][1]["episodes"][0] >= steps_then[0]
    assert info["episodes_done"] == 100
    # the unit's command.txt names both attempts; the metrics are the uninterrupted run's (previous test)
    with open(os.path.join(out, "b_part1", "command.txt")) as fh:
        assert fh.read().count("command: ") == 2
    ours = run_files.read_metrics(os.path.join(out, "b_part1"))
    theirs = run_files.read_metrics(os.path.join(serial[1], "b_part1"))
    np.testing.assert_array_equal(ours["env_return"], theirs["env_return"])
    np.testing.assert_array_equal(ours["greedy_final_distance"], theirs["greedy_final_distance"])
    assert pid != os.getpid()


@pytest.mark.ray
def test_a_diverging_point_is_named_and_the_others_finish(ray_cluster, tmp_path, capsys):
    path = _sweep_file(tmp_path, [{"name": "bad", "train.seeds": 1, "agent.actor_lr": 1e38, "agent.critic_lr": 1e38},
                                  {"name": "good", "train.seeds": 1}], episodes=20)
    out = str(tmp_path / "out")
    assert cli.main(["sweep", path, "--ray", "--out", out, "--quiet"]) == 3
    printed = capsys.readouterr().out.splitlines()
    failed = [line for line in printed if line.startswith("failed: ")]
    assert len(failed) == 1 and failed[0].startswith("failed: sweep point 0 (bad): NaN/inf in training: agent "), failed
    assert any(re.fullmatch(r"incomplete: bad: unfinished \(\d+ of 20 episodes\)", line) for line in printed), printed
    assert run_files.read_metrics(os.path.join(out, "good"))["env_return"].shape == (2, 1, 20)
    assert run_files.read_run_info(os.path.join(out, "bad"))["diverged"]["seed"] == 0
    with open(os.path.join(out, "comparison.md")) as fh:
        table = fh.read()
    assert "| good | ddpg · apf_ddpg | 1 |" in table and "| bad |" not in table


@pytest.mark.ray
def test_ctrl_c_cancels_the_tasks_and_resume_finishes_them_bitwise(ray_cluster, serial, tmp_path):
    """The driver runs as its own process, as from a terminal, and gets SIGINT once b's
    first part holds a checkpoint; a resume then finishes every part bitwise."""
    import ray

    path, reference = serial
    out = str(tmp_path / "out")
    address = ray.get_runtime_context().gcs_address  # the module's cluster
    proc = foreground.popen([sys.executable, os.path.join(ROOT, "run.py"), "sweep", path, "--ray", address,
                             "--out", out, "--quiet"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.time() + 300
    while proc.poll() is None and time.time() < deadline and not run_files.checkpoint_steps(
            os.path.join(out, "b_part0")):
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)  # Ctrl-C, as the terminal sends it to the driver
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    said = [line for line in err.splitlines() if line.startswith("[apfjax] interrupted; ")]
    assert len(said) == 1 and re.fullmatch(r"\[apfjax\] interrupted; \d run director(y holds|ies hold) checkpoints "
                                           r"\(.*b_part0.*\)\. Resume with: python run\.py sweep .* --ray \S+ "
                                           r"--resume", said[0]), said
    assert not os.path.exists(os.path.join(out, "b", "metrics.npz"))  # nothing pooled from unfinished parts
    assert cli.main(["sweep", path, "--ray", "--out", out, "--quiet", "--resume"]) == 0
    for unit in UNITS:
        ours, theirs = (run_files.read_metrics(os.path.join(d, unit)) for d in (out, reference))
        for k, v in theirs.items():
            np.testing.assert_array_equal(ours[k], v, err_msg=f"{unit}: {k}")


@pytest.mark.ray
def test_the_probe_refuses_an_out_that_the_workers_do_not_see(ray_cluster, tmp_path, capsys):
    """The workers find ``hidden`` on their own disk (``cluster.HIDDEN_ENV``): the
    marker a probe task writes there never appears where the driver reads it back."""
    path = _sweep_file(tmp_path, POINTS)
    out = os.path.join(ray_cluster["hidden"], "sweep")
    assert cli.main(["sweep", path, "--ray", "--out", out]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: --out {out}: node(s) ") and "do not see it" in err[0], err
    assert os.listdir(ray_cluster["hidden"]) == []  # nothing written, marker removed
    assert glob.glob(os.path.join(tempfile.gettempdir(), "apfjax-node-disk-*", "**", cluster.MARKER_PREFIX + "*"),
                     recursive=True) == []  # nor left on the workers' own disks
    import ray

    # the same probe passes where the workers see the folder, also for two directories
    # whose nearest existing folder is the same one
    nodes = [n for n in ray.nodes() if n["Alive"]]
    cluster.probe(ray, nodes, [("--out", str(tmp_path / "out")), ("--tensorboard", str(tmp_path / "events"))])
    assert os.listdir(tmp_path) == ["sweep.in.yaml"]


@pytest.mark.ray
def test_task_resources_no_node_has_are_refused(ray_cluster, tmp_path, capsys):
    path = _sweep_file(tmp_path, POINTS)
    out = str(tmp_path / "out")
    assert cli.main(["sweep", path, "--ray", "--task-gpus", "1", "--out", out]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: --task-gpus 1 --task-cpus 1: no node of the cluster (1 node(s): 2 CPUs, 0 GPUs) has that "
                   "many; allowed: at most what one node has (e.g. --task-gpus 0 --task-cpus 2)"]
    assert not os.path.exists(out)


@pytest.mark.ray
def test_an_address_where_no_cluster_answers_is_refused(tmp_path):
    path = _sweep_file(tmp_path, POINTS)
    import socket

    with socket.socket() as s:  # a free port, closed again: nothing listens there
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = str(tmp_path / "out")
    done = subprocess.run([sys.executable, os.path.join(ROOT, "run.py"), "sweep", path, "--ray", f"127.0.0.1:{port}",
                           "--out", out], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [
        f"error: --ray 127.0.0.1:{port}: no Ray cluster answers there (Connection refused); allowed: auto, or "
        "HOST:PORT of a running cluster's head node (ray start --head prints it)"]
    assert not os.path.exists(out)


def test_without_ray_the_refusal_names_the_extra(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError, as where it is not installed
    path = _sweep_file(tmp_path, POINTS)
    assert cli.main(["sweep", path, "--ray", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'apfjax[ray]'" in err[0] and err[0].startswith("error: --ray needs Ray")
    assert not os.path.exists(tmp_path / "out")


@pytest.mark.parametrize("flags, message", [
    (["--ray", "--devices", "1"], "error: --devices 1 with --ray: each task uses the GPUs Ray assigns it; allowed: "
                                  "--task-gpus G in place of --devices"),
    (["--task-gpus", "1"], "error: --task-gpus needs --ray (the resources of each task on a Ray cluster); allowed: "
                           "--task-gpus with --ray"),
    (["--task-cpus", "2"], "error: --task-cpus needs --ray (the resources of each task on a Ray cluster); allowed: "
                           "--task-cpus with --ray"),
    (["--ray", "--task-cpus", "0"], "error: --task-cpus 0: allowed: an integer >= 1"),
    (["--ray", "--task-gpus", "-1"], "error: --task-gpus -1: allowed: an integer >= 0"),
    (["--ray", "head-node"], "error: --ray head-node: not an address; allowed: auto, or HOST:PORT of the cluster's "
                             "head node (ray start --head prints it)"),
])
def test_flags_that_ray_cannot_honour_are_refused(tmp_path, capsys, flags, message):
    path = _sweep_file(tmp_path, POINTS)
    if "head-node" in flags:
        pytest.importorskip("ray")
    assert cli.main(["sweep", path, *flags, "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [message]
    assert not os.path.exists(tmp_path / "out")
