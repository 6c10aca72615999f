"""Running a sweep: one run directory per point of a sweep file (``sweep_file``), the
points that share a ``config.batch_key`` trained as one batch, then the comparison.

A sweep directory holds ``sweep.yaml`` (the file made self-contained: every config
inline, command-line overrides in ``set``, so it reruns in place or anywhere),
``command.txt``, one run directory per point (or per part, plus the pooled one), and
the comparison (``apfjax.host.comparison``) across every point with a complete result.
``points`` selects some points; a later call (same file and overrides) runs others
into the same directory.

**Parts.** Each part of a point with ``parts: N`` is a normal run directory
(resumable, with its own ``command.txt``). ``--part K`` trains part K of the selected
points, so that one command is one bounded call; without it a parts point trains its
parts one call after another. Once every part has finished, the parts are pooled
(``pooling.pool``, as ``report A B --out POOLED``) into ``<point>/``, by the sweep
command that finished the last one or by ``report`` on the sweep directory; that
directory is the point's result. A part gets no report of its own (``report
DIR/<point>_part<K>`` writes one), so that no part is read as the point. Runs depend only on their seed id, so on one device
the pooled point has the unsplit point's numbers (up to last-bit rounding that can
depend on the batch size, see docs/design.md, Determinism).

**Two ways to train.** ``run_sweep`` trains here, batch after batch (``train_batch``);
``cluster.run_sweep`` makes one Ray task per unit, each ``train_unit``: the same checks
(``check_units``), checkpoint read (``prepare_units``) and training, for one unit,
resuming from its newest checkpoint if it has one. Both write the sweep directory's own
files once (``write_sweep_files``), and pool and compare with ``compare``.
"""

from __future__ import annotations

import os
import shutil
import sys
from typing import NamedTuple, Sequence

import numpy as np

from apfjax import config, io_utils, run_files
from apfjax.host import comparison, provenance, rundir
from apfjax.host.progress import say
from apfjax.host.sweep_file import (
    Point, dir_name, load_sweep, parse_points, part_config, part_dir, point_dir, read_sweep, self_contained,
)
from apfjax.errors import Interrupted, TrainingDiverged, UserError
from apfjax.metric_names import NAMES as METRIC_NAMES

SWEEP_FILE = "sweep.yaml"  # a sweep directory's copy of its sweep file


class Unit(NamedTuple):
    """One run directory to train: a point, or one part of a point."""

    point: int  # index into the sweep's points
    part: int | None  # None for a point that is not split
    cfg: config.Config
    dir: str


def _check_part(part: int | None, points: list[Point], picked: list[int]) -> None:
    if part is None:
        return
    split = [p.name for p in points if p.parts > 1]
    for i in picked:
        p = points[i]
        if p.parts < 2:
            which = f"points with parts: {', '.join(split)}" if split else "none in this sweep"
            raise UserError(f"--part {part}: sweep point {i} ({p.name}) is not split into parts (no 'parts:' of "
                            f"2 or more); allowed: --part with {which}")
        if not 0 <= part < p.parts:
            raise UserError(f"--part {part}: sweep point {i} ({p.name}) has {p.parts} parts; allowed: "
                            f"--part 0..{p.parts - 1}")


def units(points: list[Point], picked: Sequence[int], part: int | None, out_dir: str) -> list[Unit]:
    """The run directories that training ``picked`` points (part ``part`` of each, or
    every part) writes, in the sweep's order."""
    out = []
    for i in picked:
        p = points[i]
        if p.parts < 2:
            out.append(Unit(i, None, p.cfg, point_dir(out_dir, p)))
            continue
        for k in ([part] if part is not None else range(p.parts)):
            out.append(Unit(i, k, part_config(p, k), part_dir(out_dir, p, k)))
    return out


def label(points: list[Point], unit: Unit) -> str:
    part = "" if unit.part is None else f" part {unit.part}"
    return f"sweep point {unit.point} ({points[unit.point].name}){part}"


def _stored_points(out_dir: str) -> list[Point]:
    """The points of the sweep directory's own sweep.yaml; an unreadable one is refused."""
    try:
        return load_sweep(os.path.join(out_dir, SWEEP_FILE))
    except config.ConfigError as err:
        raise UserError(f"{out_dir} holds a sweep.yaml that can't be read: {err}") from None


def _check_against_stored(out_dir: str, points: list[Point], resume: bool) -> None:
    stored = _stored_points(out_dir)
    if [p.name for p in stored] != [p.name for p in points]:
        raise UserError(f"{out_dir} holds another sweep: its points are {[p.name for p in stored]}, "
                        f"the requested ones {[p.name for p in points]}; choose another --out")
    for i, (old, new) in enumerate(zip(stored, points)):
        if old.parts != new.parts:
            raise UserError(f"{out_dir}: point {i} ({new.name}) has parts: {old.parts} there and {new.parts} "
                            f"here; allowed: parts: {old.parts} (the parts there hold other seed ranges)")
        if resume:
            problems = config.resume_conflicts(old.cfg, new.cfg)
        else:
            problems = config.changes(old.cfg, new.cfg)
        if problems:
            allowed = f"{config.RESUME_ALLOWED}, with --resume" if resume else "none without --resume"
            raise UserError(f"{out_dir}: point {i} ({new.name}) differs from the sweep there in "
                            + "; ".join(problems) + f" (allowed to differ: {allowed})")


def _check_pooled_dirs(out_dir: str, points: list[Point]) -> None:
    """A split point's own directory is its parts' pooling; refuse one holding a trained run."""
    for i, p in enumerate(points):
        if p.parts > 1 and run_files.checkpoint_steps(point_dir(out_dir, p)):
            raise UserError(f"sweep point {i} ({p.name}): {point_dir(out_dir, p)} holds a trained run (checkpoints), "
                            "where the pooled parts go; allowed: a directory without checkpoints")


class Checked(NamedTuple):
    """A sweep command checked, nothing written yet: the sweep's points, ``sweep.yaml``'s
    text (the file made self-contained), the run directories this command trains
    (``todo``) and what each held (``found``: unit directory -> ``rundir.RunDir``)."""

    points: list[Point]
    sweep_yaml: str
    todo: list[Unit]
    found: dict


def check_sweep(path: str, out_dir: str, *, resume: bool = False, overrides: dict | None = None,
                points: str | Sequence[int] | None = None, part: int | None = None, base: str | None = None,
                tensorboard: str | None = None) -> Checked:
    """Every check of a sweep command that needs no JAX (the file, the sweep directory,
    each run directory's files); writes nothing and raises ``UserError`` on a refusal.
    Arguments as ``run_sweep``'s."""
    all_points = load_sweep(path, overrides, base)
    copy = self_contained(path, overrides, base)
    names = [p.name for p in all_points]
    picked = parse_points(points, names) if isinstance(points, (str, type(None))) else list(points)
    picked = list(range(len(all_points))) if picked is None else picked
    _check_part(part, all_points, picked)
    rundir.check_writable(out_dir)
    has_files = os.path.isdir(out_dir) and bool(os.listdir(out_dir))
    if os.path.exists(os.path.join(out_dir, SWEEP_FILE)):
        _check_against_stored(out_dir, all_points, resume)
    elif resume:
        raise UserError(f"--resume: {out_dir} holds no sweep (no sweep.yaml); allowed: a sweep directory")
    elif has_files:
        raise UserError(f"{out_dir} is not empty and holds no sweep; allowed: a new or empty directory")
    _check_pooled_dirs(out_dir, all_points)
    todo = units(all_points, picked, part, out_dir)
    return Checked(all_points, _yaml_dump(copy), todo, check_units(todo, all_points, resume, tensorboard))


def check_units(todo: list[Unit], all_points: list[Point], resume: bool, tensorboard: str | None) -> dict:
    """The file-level checks of each run directory in ``todo`` (no JAX): a new run, or
    (one with checkpoints, only if ``resume``) a resume. Returns unit directory ->
    ``rundir.RunDir``."""
    found = {}
    for u in todo:
        resumed = bool(run_files.checkpoint_steps(u.dir))
        if resumed and not resume:
            raise UserError(f"{label(all_points, u)} already has results in {u.dir}; "
                            "pass --resume to continue it, or leave it out of --points")
        try:
            found[u.dir] = rundir.check(u.cfg, u.dir, resumed)
            if tensorboard is not None:
                from apfjax.host import tensorboard as tb

                tb.check_directory(tensorboard_dir(tensorboard, u), u.cfg.agents, resumed)
        except UserError as err:
            raise UserError(f"{label(all_points, u)}: {err}") from None
    return found


def prepare_units(todo: list[Unit], found: dict, all_points: list[Point], tensorboard: str | None) -> dict:
    """Each unit's ``runner.Plan``: a resumed directory's newest readable checkpoint is
    read here (JAX starts). Returns unit directory -> plan; writes nothing."""
    from apfjax.host import runner

    plans = {}
    for u in todo:
        try:
            plans[u.dir] = runner.prepare(u.cfg, found[u.dir],
                                          tensorboard=tensorboard_dir(tensorboard, u) if tensorboard else None)
        except UserError as err:
            raise UserError(f"{label(all_points, u)}: {err}") from None
    return plans


def write_sweep_files(out_dir: str, sweep_yaml: str, argv, device: str | None = None) -> None:
    """The sweep directory's own files, once per command: sweep.yaml and command.txt
    (``device``: where the runs train, if not on this process's device)."""
    os.makedirs(out_dir, exist_ok=True)
    io_utils.write_text(os.path.join(out_dir, SWEEP_FILE), sweep_yaml)
    provenance.record_command(out_dir, argv, rerun=provenance.RERUN_SWEEP, device=device)


def run_sweep(path: str, out_dir: str, *, resume: bool = False, progress: bool = True,
              n_devices: int | None = None, report: bool = True, overrides: dict | None = None,
              points: str | Sequence[int] | None = None, part: int | None = None, argv=None,
              base: str | None = None, before_training=None,
              tensorboard: str | None = None) -> tuple[list[dict], list[str]]:
    """Train the sweep's points (all, or ``points``: indices or a ``--points`` text;
    part ``part`` of each, or every part) into ``out_dir`` (TensorBoard event files of
    each into ``tensorboard``/<its directory's name>, if given), pool every split point whose
    parts have all finished, and write the comparison (``comparison.md``, ``.csv``,
    ``.json``, ``fig_sweep.png``) over every point with a complete result. Returns
    (the comparison rows, one per point and agent; a note on each point without a
    complete result), as ``report_sweep`` does. ``base``: a config file in place of the
    sweep file's ``base:`` (``--config``); ``before_training(configs)``: called with
    the configs about to train once every check has passed (the CLI's CPU warning).

    Every check (the file, the directory, each run directory) runs before anything is
    written; a refusal raises ``UserError`` and changes nothing. Ctrl-C raises
    ``Interrupted`` with ``checkpointed``: the run directories of this command that
    hold a checkpoint then; NaN/inf raises ``TrainingDiverged`` naming the point."""
    argv = list(sys.argv if argv is None else argv)
    checked = check_sweep(path, out_dir, resume=resume, overrides=overrides, points=points, part=part, base=base,
                          tensorboard=tensorboard)
    todo = checked.todo
    plans = prepare_units(todo, checked.found, checked.points, tensorboard)
    if before_training is not None:
        before_training([plans[u.dir].cfg for u in todo if not plans[u.dir].finished])
    from apfjax.host import rundir_write

    kept = {u.dir for u in todo if plans[u.dir].finished and rundir_write.unchanged(plans[u.dir], report=False)}
    if resume and len(kept) == len(todo):  # a command that changes nothing writes nothing
        result = _unchanged_result(checked.points, out_dir, checked.sweep_yaml, report)
        if result is not None:
            say(f"{out_dir}: every run directory of these points is done; nothing to train, and nothing written "
                "(the same sweep, its results there)")
            return result
    # every check has passed: from here on, write
    write_sweep_files(out_dir, checked.sweep_yaml, argv)
    try:
        for batch in _batches(todo):
            train_batch(batch, plans, checked.points, argv, progress, n_devices)
    except Interrupted as stop:
        stop.checkpointed = [u.dir for u in todo if run_files.checkpoint_steps(u.dir)]
        raise
    trained = {u.point for u in todo if u.dir not in kept}  # a finished directory left as it was keeps its report
    return compare(checked.points, out_dir, argv, fresh=trained if report else set(), report=report)


def _unchanged_result(points: list[Point], out_dir: str, copy_text: str, report: bool):
    """What ``run_sweep`` returns, read without writing, when the sweep directory
    already holds it: the same sweep.yaml (``copy_text``), a comparison, and every
    point's result current (no pooling due, its statistics there); else None."""
    stored = os.path.join(out_dir, SWEEP_FILE)
    with open(stored) as fh:
        if fh.read() != copy_text:
            return None
    if not os.path.exists(os.path.join(out_dir, comparison.MARKDOWN)):
        return None
    return compare(points, out_dir, None, fresh=set(), report=report, write=False)


def train_batch(batch: list[Unit], plans: dict, all_points: list[Point], argv, progress: bool,
                n_devices: int | None) -> None:
    """Train the run directories of one batch (``_batches``; their ``plans``) as one
    jitted call per start episode, or record the command in those with nothing left
    to train. NaN/inf raises ``TrainingDiverged`` naming the point."""
    from apfjax.host import runner

    by_start: dict = {}
    for u in batch:
        by_start.setdefault(plans[u.dir].start, []).append(plans[u.dir])
    for same_start in by_start.values():
        if same_start[0].finished:
            for plan in same_start:
                runner.finish_without_training(plan, argv)
            continue
        try:
            runner.run_plans(same_start, argv=argv, progress=progress, n_devices=n_devices)
        except TrainingDiverged as err:  # stop here, naming the point
            unit = next(u for u in batch if u.dir == err.out)
            raise TrainingDiverged(f"{label(all_points, unit)}: {err}", err.out) from None


def train_unit(unit: Unit, all_points: list[Point], argv, *, progress: bool = False, n_devices: int | None = None,
               tensorboard: str | None = None) -> None:
    """Train one unit (a point, or a part) into its directory, resuming from its newest
    checkpoint if it has one: the same checks, checkpoint read and training as a sweep
    command's, for one unit (a cluster task's work, and its retry's)."""
    found = check_units([unit], all_points, True, tensorboard)
    train_batch([unit], prepare_units([unit], found, all_points, tensorboard), all_points, argv, progress, n_devices)


def tensorboard_dir(tensorboard: str, unit: Unit) -> str:
    """Where a unit's event files go under the sweep's ``--tensorboard`` directory."""
    return os.path.join(tensorboard, os.path.basename(unit.dir))


def _batches(todo: list[Unit]) -> list[list[Unit]]:
    """Units that train in one call: the same ``config.batch_key`` and the same part
    number, so that the parts of one point always train in turn."""
    out: dict = {}
    for u in todo:
        out.setdefault((config.batch_key(u.cfg), u.part), []).append(u)
    return list(out.values())


def report_sweep(out_dir: str, argv=None) -> tuple[list[dict], list[str]]:
    """``report`` on a sweep directory: pool every split point whose parts have all
    finished (again if a part changed), rewrite the report of every point with a
    complete result and the comparison. Returns (comparison rows, notes on the points
    without a complete result)."""
    argv = list(sys.argv if argv is None else argv)
    points = _stored_points(out_dir)
    rundir.check_writable(out_dir)
    _check_pooled_dirs(out_dir, points)
    provenance.record_command(out_dir, argv, rerun=provenance.RERUN_SWEEP)
    return compare(points, out_dir, argv, fresh=set(range(len(points))), report=True)


def is_sweep_dir(path: str) -> bool:
    """A sweep directory: it holds sweep.yaml and is not itself a run directory."""
    return os.path.isfile(os.path.join(path, SWEEP_FILE)) and not run_files.has(path, run_files.METRICS)


# ------------------------------------------------------------------------ parts and pooling
def part_states(point: Point, parts: list) -> list[str]:
    """Per run directory of ``point`` (its parts, or the point's own; ``parts``: each one's
    metrics.npz arrays, None where it has none): "done" (all its episodes), "missing" (no
    metrics yet) or "unfinished (E of N episodes)"."""
    out = []
    total = point.cfg.train.episodes
    for metrics in parts:
        if metrics is None:
            out.append("missing")
            continue
        done = metrics["env_return"].shape[-1]
        out.append("done" if done >= total else f"unfinished ({done} of {total} episodes)")
    return out


def _missing_note(point: Point, states: list[str]) -> str:
    missing = [k for k, s in enumerate(states) if s == "missing"]
    unfinished = [(k, s) for k, s in enumerate(states) if s.startswith("unfinished")]
    done = [k for k, s in enumerate(states) if s == "done"]
    said = []
    if missing:
        said.append(f"part{'s' if len(missing) > 1 else ''} {', '.join(map(str, missing))} of {point.parts} missing")
    said += [f"part {k} of {point.parts} {s}" for k, s in unfinished]
    if done:
        alone = f"part{'s' if len(done) > 1 else ''} {', '.join(map(str, done))} alone {'are' if len(done) > 1 else 'is'}"
        said.append(f"{alone} not reported as the point")
    return f"{point.name}: " + "; ".join(said)


def _read_if_there(run_dir: str) -> dict | None:
    """``run_dir``'s metrics.npz arrays, or None where it has none."""
    return run_files.read_metrics(run_dir) if run_files.has(run_dir, run_files.METRICS) else None


def _current_pooling(dest: str, parts: list[str], metrics: list[dict], point_cfg: config.Config) -> dict | None:
    """``dest``'s metrics.npz arrays if ``dest`` holds the pooling of ``parts`` (their
    arrays: ``metrics``) as they are now: the same arrays and the config of the whole
    point (the parts' config with all their seeds); else None."""
    if not run_files.has(dest, run_files.CONFIG):
        return None
    pooled = _read_if_there(dest)
    if pooled is None:
        return None
    try:
        pooled_cfg = run_files.read_config(dest)
        first = run_files.read_config(parts[0])
    except config.ConfigError:
        return None
    if pooled_cfg != first.replace(**{"train.seeds": point_cfg.train.seeds}):
        return None
    for k in METRIC_NAMES:
        if k not in pooled or not np.array_equal(pooled[k], np.concatenate([m[k] for m in metrics], axis=1)):
            return None
    return pooled


def pool_point(out_dir: str, point: Point, metrics: list[dict], argv) -> tuple[dict | None, dict | None]:
    """Pool the finished parts of ``point`` (their arrays: ``metrics``) into its own
    directory unless it holds their current pooling. Returns (the new report's
    statistics, None) when it pooled, else (None, the current pooling's arrays). The
    pooling is written beside the directory and then renamed, so the directory is the
    old pooling or the new one, never half of either."""
    from apfjax.host import pooling

    parts = [part_dir(out_dir, point, k) for k in range(point.parts)]
    dest = point_dir(out_dir, point)
    current = _current_pooling(dest, parts, metrics, point.cfg)
    if current is not None:
        return None, current
    staging = os.path.join(out_dir, f".{dir_name(point.name)}.pooling")
    shutil.rmtree(staging, ignore_errors=True)
    stats = pooling.pool(parts, staging, argv, csv=False, recorded=[os.path.relpath(d, dest) for d in parts],
                         metrics=metrics)
    if os.path.exists(dest):
        shutil.rmtree(dest)
    os.replace(staging, dest)
    return stats, None


def _pool(out_dir: str, point: Point, parts: list[dict], argv) -> tuple[dict | None, dict | None]:
    """``pool_point``, saying so when it pooled."""
    stats, current = pool_point(out_dir, point, parts, argv)
    if stats is not None:
        say(f"pooled the {point.parts} parts of {point.name} into {point_dir(out_dir, point)}")
    return stats, current


def pool_if_finished(out_dir: str, point: Point, argv) -> bool:
    """Pool ``point``'s parts into its directory once every one has finished (unless
    it holds their current pooling): what a cluster sweep does as a point's last part
    finishes. True when it pooled."""
    parts = [_read_if_there(part_dir(out_dir, point, k)) for k in range(point.parts)]
    if not all(s == "done" for s in part_states(point, parts)):
        return False
    return _pool(out_dir, point, parts, argv)[0] is not None


def compare(points: list[Point], out_dir: str, argv, *, fresh: set, report: bool,
            write: bool = True) -> tuple[list[dict], list[str]] | None:
    """Pool what can be pooled, then write the comparison over every point with a
    complete result. ``fresh``: points whose report is rewritten (the others' is read).
    Each metrics.npz is read once. ``write`` False: the rows and notes alone, read from
    the directory as it is, or None where a pooling or a report is due."""
    results, notes = [], []
    for i, p in enumerate(points):
        run_dir = point_dir(out_dir, p)
        if p.parts < 2:
            metrics = _read_if_there(run_dir)
            state = "not run" if metrics is None else part_states(p, [metrics])[0]
            if state != "done":  # e.g. stopped on NaN/inf, or interrupted: not a result yet
                notes.append(f"{p.name}: {state}")
                continue
            stats, timed, point_fresh = None, [run_dir], i in fresh
        else:
            timed = [part_dir(out_dir, p, k) for k in range(p.parts)]
            parts = [_read_if_there(d) for d in timed]
            states = part_states(p, parts)
            if not all(s == "done" for s in states):
                notes.append(_missing_note(p, states))
                continue
            if not write:
                stats, metrics = None, _current_pooling(run_dir, timed, parts, p.cfg)
                if metrics is None:
                    return None
            else:
                stats, metrics = _pool(out_dir, p, parts, argv)
            point_fresh = i in fresh and stats is None
        if report and stats is None:
            if not write and not run_files.has(run_dir, run_files.STATS):
                return None
            stats = _stats(run_dir, point_fresh, metrics)
        results.append(comparison.PointResult(p.name, p.overrides, run_dir, timed, p.cfg.report.last_window,
                                              stats if report else None, metrics))
    rows = [row for r in results for row in comparison.agent_rows(r)]
    plan = comparison.confirmatory_plan(read_sweep(os.path.join(out_dir, SWEEP_FILE)).get("confirmatory"),
                                        {p.name: p.cfg.train.seeds for p in points})
    if write:
        comparison.write_comparison(out_dir, rows, notes, comparison.criteria(results), plan)
    return rows, notes


def _stats(run_dir: str, fresh: bool, metrics: dict | None) -> dict:
    """The point's report statistics: recomputed for a point of this call (from
    ``metrics``, its arrays as read already), else read."""
    if not fresh and run_files.has(run_dir, run_files.STATS):
        return run_files.read_stats(run_dir)
    from apfjax.analysis.report import write_report

    return write_report(run_dir, metrics=metrics)


def _yaml_dump(raw: dict) -> str:
    import yaml

    return yaml.safe_dump(raw, sort_keys=False)
