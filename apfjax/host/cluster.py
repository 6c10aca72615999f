"""A sweep on a Ray cluster: each unfinished point or part is one Ray task that trains
its run directory with the serial sweep's code (``sweep.train_unit``) on whichever node
has the resources it asks for. The driver (this process) makes every check first,
writes the sweep directory's own files, shows a bar over the parts, pools each split
point as its last part finishes and writes the comparison with ``sweep.compare``, as
the serial sweep does. Ray is imported only when a command asks for it (the ``[ray]``
extra installs it).

**Before anything is written** the driver refuses, in one line: Ray missing, an
address where no cluster answers, task resources that no node has, and an ``--out``
(or ``--tensorboard``) that a node does not see. For the last, one probe task per node
writes a marker file into the directory (or its nearest existing parent) and the
driver reads it back and removes it; the probe also compares the node's apfjax
source digest with the driver's, since a node running other code gives other numbers.

**Faults.** A task whose worker process dies (killed, out of memory, its node lost)
is retried by Ray, up to ``MAX_RETRIES`` times; the retry resumes from the unit's newest
checkpoint with the ``--resume`` checks and restore, so the unit ends bitwise as an
uninterrupted one. An error inside the program (a refusal, NaN/inf) is not retried:
the task returns it, and the driver names the unit and goes on with the others.
Ctrl-C cancels every task: a running one gets SIGINT, which the runner handles as in a
serial run (a save under way finishes, then it stops); a second Ctrl-C, or a task still
running after ``CANCEL_GRACE_S``, is killed. Either way each unit keeps its newest
complete checkpoint, which ``--resume`` continues.
"""

from __future__ import annotations

import logging
import os
import socket
import sys
import tempfile
import time
import uuid
from typing import NamedTuple

from apfjax import io_utils, run_files
from apfjax.errors import Interrupted, TrainingDiverged, UserError
from apfjax.host import sweep
from apfjax.host.progress import say

RAY_EXTRA = "pip install 'apfjax[ray]'"
MAX_RETRIES = 3  # retries of a task whose worker died; errors inside the program are never retried
CANCEL_GRACE_S = 120.0  # after Ctrl-C, how long running tasks get to stop at their next chunk
CONNECT_TIMEOUT_S = 5.0
MARKER_PREFIX = ".apfjax-probe-"

# Read on the workers, by tests only (no real cluster sets them):
HIDDEN_ENV = "APFJAX_TEST_HIDDEN_FROM_WORKERS"  # a path that the probe finds on the node's own disk instead
PID_DIR_ENV = "APFJAX_TEST_TASK_PIDS"  # a directory where each task writes <its unit's directory name>.pid


class Result(NamedTuple):
    """A cluster sweep's outcome: the comparison rows and notes (as ``sweep.run_sweep``
    returns them) and one line per unit that failed (its label and why)."""

    rows: list
    notes: list
    failed: list


def import_ray():
    """The ``ray`` module, or a one-line refusal naming the extra that installs it."""
    try:
        import ray
    except ImportError:
        raise UserError(f"--ray needs Ray, which is not installed; allowed: {RAY_EXTRA} (the [ray] extra), or "
                        "the sweep without --ray") from None
    return ray


def check_task_resources(task_gpus: int | None, task_cpus: int | None) -> None:
    """Refuse (one line) ``--task-gpus`` below 0 or ``--task-cpus`` below 1 (None: the default)."""
    if task_gpus is not None and task_gpus < 0:
        raise UserError(f"--task-gpus {task_gpus}: allowed: an integer >= 0")
    if task_cpus is not None and task_cpus < 1:
        raise UserError(f"--task-cpus {task_cpus}: allowed: an integer >= 1")


# ------------------------------------------------------------------------ the cluster
def connect(ray, address: str) -> bool:
    """Connect to the cluster at ``address`` (``auto``: the running one this host
    knows, else a new local one). An existing connection of this process (a script's
    own ``ray.init``) is used as it is, whatever ``address`` names. Returns whether
    this call connected (and so should disconnect)."""
    host, _, port = address.rpartition(":")
    if address != "auto" and (not host or not port.isdigit()):
        raise UserError(f"--ray {address}: not an address; allowed: auto, or HOST:PORT of the cluster's head node "
                        "(ray start --head prints it)")
    if ray.is_initialized():
        return False
    quiet = {"logging_level": logging.WARNING}
    if address == "auto":
        try:
            ray.init(address="auto", **quiet)
            say(f"joined the running Ray cluster ({describe(_live_nodes(ray))})")
            return True
        except ConnectionError:  # no running cluster on this host
            ray.init(address="local", include_dashboard=False, **quiet)
            say(f"started a local Ray cluster on this host ({describe(_live_nodes(ray))})")
            return True
    try:
        socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as err:
        raise UserError(f"--ray {address}: no Ray cluster answers there ({err.strerror or err}); allowed: auto, or "
                        "HOST:PORT of a running cluster's head node (ray start --head prints it)") from None
    try:
        ray.init(address=address, **quiet)
    except (ConnectionError, RuntimeError) as err:
        raise UserError(f"--ray {address}: no Ray cluster answers there ({str(err).splitlines()[0]}); allowed: "
                        "auto, or HOST:PORT of a running cluster's head node") from None
    return True


def _live_nodes(ray) -> list[dict]:
    return [n for n in ray.nodes() if n.get("Alive")]


def _resource(node: dict, name: str) -> float:
    return float(node.get("Resources", {}).get(name, 0))


def _node_label(node: dict) -> str:
    host, ip = node.get("NodeManagerHostname"), node.get("NodeManagerAddress")
    return f"{host} ({ip})" if host and host != ip else str(ip)


def describe(nodes: list[dict]) -> str:
    """'2 node(s): 32 CPUs, 8 GPUs', for messages and command.txt."""
    cpus, gpus = sum(_resource(n, "CPU") for n in nodes), sum(_resource(n, "GPU") for n in nodes)
    return f"{len(nodes)} node(s): {cpus:g} CPUs, {gpus:g} GPUs"


def nodes_for(nodes: list[dict], gpus: int, cpus: int) -> list[dict]:
    """The live nodes where a task of ``gpus`` GPUs and ``cpus`` CPUs fits; refuses
    when none does (the task would wait for ever)."""
    fit = [n for n in nodes if _resource(n, "GPU") >= gpus and _resource(n, "CPU") >= cpus]
    if not fit:
        most = max(nodes, key=lambda n: (_resource(n, "GPU"), _resource(n, "CPU")))
        raise UserError(f"--task-gpus {gpus} --task-cpus {cpus}: no node of the cluster ({describe(nodes)}) has "
                        f"that many; allowed: at most what one node has (e.g. --task-gpus "
                        f"{_resource(most, 'GPU'):g} --task-cpus {_resource(most, 'CPU'):g})")
    return fit


# ------------------------------------------------------------------------ the probe
def _nearest_folder(path: str) -> str:
    """``path``, or its nearest existing parent: where the probe's marker goes."""
    folder = os.path.abspath(path)
    while not os.path.exists(folder):
        folder = os.path.dirname(folder)
    return folder


def _as_this_node_sees(path: str) -> str:
    """``path`` on this node. Under ``HIDDEN_ENV`` (tests) it stands for a folder of the
    node's own disk, which the driver can't see: a folder under the temporary directory."""
    hidden = os.environ.get(HIDDEN_ENV)
    if hidden and (path == hidden or path.startswith(hidden.rstrip(os.sep) + os.sep)):
        local = os.path.join(tempfile.gettempdir(), f"apfjax-node-disk-{os.getpid()}") + path
        os.makedirs(local, exist_ok=True)
        return local
    return path


def _write_markers(folders: list[str], names: list[str], token: str) -> dict:
    """A probe task: ``token`` into ``folder/name`` for each folder and name, as this
    node sees the folder. Returns the files written, this node's host name and source
    digest, and an error (None, or (the folder's index, why it could not be written))."""
    from apfjax.source import source_digest

    written, error = [], None
    for folder, name in zip(folders, names):
        here = _as_this_node_sees(folder)
        if not os.path.isdir(here):
            error = (len(written), f"{folder} does not exist there")
            break
        path = os.path.join(here, name)
        try:
            with open(path, "w") as fh:
                fh.write(token)
        except OSError as err:
            error = (len(written), f"{folder} can't be written there ({err.strerror})")
            break
        written.append(path)
    return {"written": written, "host": socket.gethostname(), "digest": source_digest(), "error": error}


def _remove(paths: list[str]) -> None:
    """A task on a node whose markers the driver did not see: remove them there."""
    for path in paths:
        if os.path.exists(path):
            os.remove(path)


def probe(ray, nodes: list[dict], dirs: list[tuple[str, str]]) -> None:
    """Refuse (one line) unless every node in ``nodes`` sees the directories ``dirs``
    ((flag, path) pairs) as this process does and runs the same apfjax code. Leaves
    no file behind."""
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    from apfjax.source import source_digest

    folders = [_nearest_folder(path) for _, path in dirs]
    token = uuid.uuid4().hex
    task = ray.remote(num_cpus=0, max_retries=0)(_write_markers)
    # one name per node and directory: two directories may share their nearest folder
    names = [[f"{MARKER_PREFIX}{token}-{i}-{j}" for j in range(len(dirs))] for i in range(len(nodes))]
    refs = [task.options(scheduling_strategy=NodeAffinitySchedulingStrategy(n["NodeID"], soft=False))
            .remote(folders, node_names, token) for n, node_names in zip(nodes, names)]
    try:
        results = ray.get(refs)
    except ray.exceptions.RayError as err:
        raise UserError(f"--ray: the probe task that checks --out on every node failed "
                        f"({str(err).strip().splitlines()[-1]}); allowed: a cluster whose nodes run tasks") from None
    unseen: dict = {}  # flag -> labels of the nodes that do not see its directory
    leftovers = []  # (node, the markers it wrote that did not appear here)
    for node, node_names, result in zip(nodes, names, results):
        for (flag, _), folder, name, written in zip(dirs, folders, node_names, result["written"] + [None] * len(dirs)):
            marker = os.path.join(folder, name)
            seen = _read(marker) == token
            if os.path.exists(marker):
                os.remove(marker)
            if not seen:
                unseen.setdefault(flag, []).append(_node_label(node))
                leftovers += [(node, written)] if written else []
    _remove_leftovers(ray, leftovers)
    for node, result in zip(nodes, results):
        if result["error"] is not None:
            index, why = result["error"]
            flag, path = dirs[index]
            raise UserError(f"{flag} {path}: on node {_node_label(node)}, {why}; allowed: a directory on storage "
                            "that every node mounts at the same path")
    for (flag, path), folder in zip(dirs, folders):
        if flag in unseen:
            raise UserError(f"{flag} {path}: node(s) {', '.join(unseen[flag])} do not see it (a marker file a task "
                            f"wrote into {folder} there did not appear here); allowed: a directory on storage that "
                            "every node mounts at the same path (NFS, a cluster file system)")
    here = source_digest()
    other = [f"{_node_label(n)} ({r['digest']})" for n, r in zip(nodes, results) if r["digest"] != here]
    if other:
        raise UserError(f"--ray: node(s) {', '.join(other)} run other apfjax code than this one (source digest "
                        f"{here}); allowed: a copy of the same apfjax checkout on every node")


def _read(path: str) -> str | None:
    try:
        with open(path) as fh:
            return fh.read()
    except OSError:
        return None


def _remove_leftovers(ray, leftovers: list) -> None:
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    task = ray.remote(num_cpus=0, max_retries=0)(_remove)
    refs = [task.options(scheduling_strategy=NodeAffinitySchedulingStrategy(node["NodeID"], soft=False))
            .remote([path]) for node, path in leftovers]
    ray.get(refs)


# ------------------------------------------------------------------------ the tasks
def _train_task(unit: sweep.Unit, all_points: list, argv: list, tensorboard: str | None, on_cpu: bool) -> str | None:
    """One Ray task: train ``unit`` into its directory, resuming from its newest
    checkpoint if it has one. Returns None, or the one-line error that stopped it
    inside the program (a refusal, NaN/inf), which is not worth a retry."""
    if on_cpu:  # --task-gpus 0: Ray leaves the node's GPUs visible; JAX must not take them
        os.environ["JAX_PLATFORMS"] = "cpu"
        if "jax" in sys.modules:
            sys.modules["jax"].config.update("jax_platforms", "cpu")
    pids = os.environ.get(PID_DIR_ENV)
    if pids:
        io_utils.write_text(os.path.join(pids, os.path.basename(unit.dir) + ".pid"), str(os.getpid()))
    try:
        sweep.train_unit(unit, all_points, argv, tensorboard=tensorboard)
    except (UserError, TrainingDiverged) as err:
        return str(err)
    return None


def _outcome(ray, ref) -> str | None:
    """A finished task's error (None: its unit trained), as one line."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as err:  # an exception inside the task: a bug, not retried
        cause = getattr(err, "cause", None) or err
        lines = str(cause).strip().splitlines()
        return f"{type(cause).__name__}: {lines[0] if lines else ''} (the traceback is in the worker's log)"
    except ray.exceptions.RayError as err:  # the worker died MAX_RETRIES + 1 times, its node was lost, ...
        lines = str(err).strip().splitlines()
        return (f"{type(err).__name__} after {MAX_RETRIES} retries: {lines[0] if lines else ''}; its newest "
                "checkpoint stays, for --resume")


def _cancel(ray, refs: list) -> None:
    """Ctrl-C: SIGINT to the running tasks (each stops after a save under way), then,
    after ``CANCEL_GRACE_S`` or a second Ctrl-C, kill those still running."""
    say("interrupted: stopping the tasks; each keeps its newest checkpoint (Ctrl-C again to kill them now)")
    for ref in refs:
        ray.cancel(ref, force=False)
    deadline = time.time() + CANCEL_GRACE_S
    try:
        while refs and time.time() < deadline:  # short waits, so that a second Ctrl-C is seen
            _, refs = ray.wait(refs, num_returns=len(refs), timeout=1.0)
    except KeyboardInterrupt:
        pass
    for ref in refs:
        ray.cancel(ref, force=True)


def _keep_jax_off_the_gpus() -> None:
    """The driver trains nothing; what it computes (command.txt's device line, pooling,
    reports) stays on the CPU, leaving this host's GPUs to the tasks."""
    import jax

    jax.config.update("jax_platforms", "cpu")


# ------------------------------------------------------------------------ the driver
def run_sweep(path: str, out_dir: str, *, address: str = "auto", task_gpus: int | None = None, task_cpus: int = 1,
              resume: bool = False, progress: bool = True, overrides: dict | None = None, points=None,
              part: int | None = None, argv=None, base: str | None = None, tensorboard: str | None = None,
              before_training=None) -> Result:
    """``sweep.run_sweep`` on the Ray cluster at ``address``: one task per unit of
    ``task_gpus`` GPUs (None: 1 where the cluster has GPUs, else 0) and ``task_cpus``
    CPUs. Refusals raise ``UserError`` before anything is written; a unit that fails
    is named in ``Result.failed``; Ctrl-C raises ``Interrupted`` with ``checkpointed``.
    ``before_training(configs)`` is called only when the tasks train on the CPU."""
    argv = list(sys.argv if argv is None else argv)
    check_task_resources(task_gpus, task_cpus)
    ray = import_ray()
    out_dir = os.path.abspath(out_dir)  # the tasks' working directories differ from this one
    tensorboard = os.path.abspath(tensorboard) if tensorboard else None
    checked = sweep.check_sweep(path, out_dir, resume=resume, overrides=overrides, points=points, part=part, base=base,
                                tensorboard=tensorboard)
    owned = connect(ray, address)
    try:
        nodes = _live_nodes(ray)
        if task_gpus is None:
            task_gpus = 1 if any(_resource(n, "GPU") > 0 for n in nodes) else 0
        fit = nodes_for(nodes, task_gpus, task_cpus)
        probe(ray, fit, [("--out", out_dir)] + ([("--tensorboard", tensorboard)] if tensorboard else []))
        _keep_jax_off_the_gpus()
        return _run(ray, checked, out_dir, argv, task_gpus, task_cpus, progress, tensorboard, before_training,
                    device=f"Ray cluster, {describe(nodes)}; each task {task_gpus} GPU(s), {task_cpus} CPU(s)")
    finally:
        if owned:
            ray.shutdown()


def _run(ray, checked: sweep.Checked, out_dir: str, argv, task_gpus: int, task_cpus: int, progress: bool,
         tensorboard: str | None, before_training, device: str) -> Result:
    points, todo = checked.points, checked.todo
    episodes = {u.dir: (checked.found[u.dir].steps or [0])[-1] for u in todo}
    finished = [u for u in todo if episodes[u.dir] >= u.cfg.train.episodes]
    unfinished = [u for u in todo if u not in finished]
    plans = sweep.prepare_units(finished, checked.found, points, tensorboard)  # no checkpoint is read for these
    if before_training is not None and task_gpus == 0:
        before_training([u.cfg for u in unfinished])
    # every check has passed: from here on, write
    sweep.write_sweep_files(out_dir, checked.sweep_yaml, argv, device=device)
    for u in finished:
        sweep.train_batch([u], plans, points, argv, False, None)
    task = ray.remote(num_cpus=task_cpus, num_gpus=task_gpus, max_retries=MAX_RETRIES, retry_exceptions=False,
                      # a GPU task's process ends with it: JAX keeps the devices it started with
                      max_calls=1 if task_gpus else 0)(_train_task)
    pending = {task.remote(u, points, argv, tensorboard, task_gpus == 0): u for u in unfinished}
    failed, pooled = [], set()
    bar = _bar(len(todo), len(finished), progress)
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)  # Ctrl-C is seen between waits
            for ref in ready:
                unit = pending.pop(ref)
                error = _outcome(ray, ref)
                if error is not None:
                    name = sweep.label(points, unit)
                    failed.append(error if error.startswith(name) else f"{name}: {error}")
                    if bar is not None:
                        bar.write(f"[apfjax] failed: {failed[-1]}", file=sys.stderr)
                elif unit.part is not None and sweep.pool_if_finished(out_dir, points[unit.point], argv):
                    pooled.add(unit.point)
                if bar is not None:
                    bar.set_postfix_str(f"{len(pending)} to go, {len(failed)} failed", refresh=False)
                    bar.update(1)
    except KeyboardInterrupt:
        _cancel(ray, list(pending))
        stop = Interrupted(None)
        stop.checkpointed = [u.dir for u in todo if run_files.checkpoint_steps(u.dir)]
        raise stop from None
    finally:
        if bar is not None:
            bar.close()
    trained = {u.point for u in todo}
    rows, notes = sweep.compare(points, out_dir, argv, fresh=trained - pooled, report=True)
    return Result(rows, notes, failed)


def _bar(total: int, done: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=done, unit="part", desc="parts", file=sys.stderr, dynamic_ncols=True,
                mininterval=0)
