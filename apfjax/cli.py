"""apfjax command line.

  python run.py [train] [--config FILE] [--set KEY=VALUE ...] [--out DIR] [--resume] [--no-report]
                [--devices N] [--quiet] [--tensorboard DIR]
  python run.py report RUN_DIR [--clips]
  python run.py report RUN_DIR RUN_DIR ... --out DIR
  python run.py sweep SWEEP_FILE [--config FILE] [--set KEY=VALUE ...] [--points LIST] [--part K] [--out DIR]
                [--resume] [--devices N] [--quiet] [--tensorboard DIR]
                [--ray [ADDRESS] [--task-gpus G] [--task-cpus C]]
  python run.py report SWEEP_DIR
  python run.py render RUN_DIR [--agent NAME] [--seed ID] [--episodes N] [--checkpoint K] [--out FILE] [--force]
  python run.py export RUN_DIR [--agent NAME] [--seed ID] [--checkpoint K] --out DIR [--force]
  python run.py evaluate RUN_DIR [--agent NAME] [--seed ID] [--episodes N] [--goals box|fixed] [--checkpoint K]
  python run.py config [--list]
  python run.py --version

Without --config, train runs the paper experiment (configs/paper.yaml); with
--resume and no --config, it continues the run in --out with its own config.yaml.
A refused command (exit status 2, one line naming what is wrong) writes nothing. Training
that goes NaN/inf stops with one line and exit status 3; the run directory keeps its
config, command.txt and the metrics of the episodes before (it can't be resumed). A sweep
on a Ray cluster goes on past a part that fails, names it, and ends with exit status 3.
"""

from __future__ import annotations

import argparse
import errno
import os
import sys
import time
from typing import Callable, NamedTuple

from apfjax import settings  # importing apfjax applies the XLA flags and the compile cache
from apfjax.errors import Interrupted, TrainingDiverged, UserError
from apfjax.host.progress import say as _say  # no JAX: only the standard library

HERE = settings.ROOT
SMOKE = os.path.join("configs", "smoke.yaml")
CPU_WARN_RUN_STEPS = 10**6  # runs x episodes x max_steps above which a CPU run takes hours


def _start_jax():
    """Apply the XLA flags and compile cache, then import JAX: only once the checks that
    need no JAX have passed, so a refused command answers at once."""
    settings.apply_before_jax()
    import jax

    return jax


class _Parser(argparse.ArgumentParser):
    """argparse with its errors in one line (and exit status 2, as argparse has)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class Command(NamedTuple):
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace, list], int]


COMMANDS: dict[str, Command] = {}


def command(name: str, help: str, add_arguments: Callable):
    """Register ``run(args, argv) -> exit status`` as subcommand ``name``."""
    def register(run):
        COMMANDS[name] = Command(help, add_arguments, run)
        return run
    return register


def _run_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config field (numbers such as 1e-3 are numbers)")
    p.add_argument("--out", metavar="DIR", help="output directory")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out: the same config, but for report.*, train.keep_checkpoints and a "
                        "larger train.episodes")
    p.add_argument("--devices", type=int, default=None, metavar="N", help="use the first N devices (default: all)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--tensorboard", metavar="DIR", default=None,
                   help="TensorBoard event files of every episode's metrics, per agent (mean over seeds) and seed, "
                        "into DIR (a sweep: DIR/<point>); needs the [tb] extra")


def _check_devices(n: int | None) -> int:
    if n is not None and n < 1:
        raise UserError(f"--devices {n} is not allowed; allowed: 1 or more, up to the devices present")
    jax = _start_jax()
    available = len(jax.devices())
    if n is not None and not 1 <= n <= available:
        raise UserError(f"--devices {n} is not allowed; allowed: 1..{available} ({jax.default_backend()})")
    return available if n is None else n


def _stamp() -> str:
    return time.strftime("%Y%m%d-%H%M%S")


# ---------------------------------------------------------------------------- train
def _train_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", default=None, metavar="FILE", help="config file (default: configs/paper.yaml, or "
                                                                  "with --resume the run's own config.yaml)")
    p.add_argument("--no-report", action="store_true", help="skip the report at the end")
    _run_flags(p)


def _cpu_warning(configs, what: str = "this protocol", quick: str = f"python run.py --config {SMOKE}") -> None:
    """One line when ``configs`` (about to train) take hours without a GPU."""
    import jax

    runs = sum(len(c.agents) * c.train.seeds for c in configs)
    steps = sum(len(c.agents) * c.train.seeds * c.train.episodes * c.env.max_steps for c in configs)
    if jax.default_backend() == "cpu" and steps > CPU_WARN_RUN_STEPS:
        episodes = sorted({c.train.episodes for c in configs})
        each = f"{episodes[0]}" if len(episodes) == 1 else f"{episodes[0]}-{episodes[-1]}"
        _say(f"warning: no GPU found; {what} ({runs} runs x {each} episodes) takes hours on the CPU (for a quick "
             f"check: {quick}); continuing")


def _devices_note(found, n_devices: int) -> None:
    """One line when the run in ``found`` (a ``rundir.RunDir``) used other devices so far."""
    from apfjax.host import rundir

    before = rundir.devices_used(found)
    if before is not None and before != n_devices:
        _say(f"note: this run used {before} device(s) so far and continues on {n_devices}; on a GPU that can "
             "change its numbers (on the CPU they stay bitwise equal)")


@command("train", "train agent.algorithm without and with APF (the default command)", _train_arguments)
def cmd_train(args, argv) -> int:
    from apfjax import config
    from apfjax.host import rundir

    _check_tensorboard(args)
    overrides = config.parse_overrides(args.set)
    if args.resume and not args.out:
        raise UserError("--resume needs --out DIR (the run directory to continue)")
    cfg = None
    if args.config is not None or not args.resume:
        from apfjax.config import presets

        cfg = config.load(presets.find_config(args.config) if args.config else presets.default_config(), overrides)
    # the directory's checks, once, before JAX starts
    if args.resume:
        found = rundir.found_run(args.out)
        cfg = found.config.replace(**overrides) if cfg is None else cfg  # without --config: the run's own
        rundir.check_resume(cfg, found)
    else:
        found = rundir.check_new(args.out or os.path.join("runs", f"{cfg.preset}-{_stamp()}"))
    out = found.out
    if args.tensorboard:
        from apfjax.host import tensorboard

        tensorboard.check_directory(args.tensorboard, cfg.agents, args.resume)
    n_devices = _check_devices(args.devices)
    from apfjax.host import runner

    plan = runner.prepare(cfg, found, tensorboard=args.tensorboard)
    if args.resume:
        _devices_note(found, n_devices)
    wrote = True
    if plan.finished:  # a command that changes nothing writes nothing
        wrote = runner.finish_without_training(plan, argv, report=not args.no_report)
        kept = "the same config" + ("" if args.no_report else ", a report there")
        _say(f"{out}: all {plan.start} episodes are done; nothing to train"
             + ("" if wrote else f", and nothing written ({kept})"))
    else:
        _cpu_warning([cfg])
        try:
            runner.run_plans([plan], argv=argv, progress=not args.quiet, n_devices=args.devices)
        except Interrupted as stop:
            if stop.episodes_saved is None and not args.resume:
                _say(f"interrupted before the first checkpoint; nothing was written. Start again with: {_cmd(argv)}")
            else:
                done = stop.episodes_saved if stop.episodes_saved is not None else plan.start
                tb = f" --tensorboard {args.tensorboard}" if args.tensorboard else ""
                _say(f"interrupted; {out} holds a checkpoint at episode {done}. "
                     f"Resume with: python run.py --out {out} --resume{tb}")
            return 130
    if wrote and not args.no_report:
        _report_one(out)
    _summary(out)
    return 0


def _check_tensorboard(args) -> None:
    """--tensorboard needs the [tb] extra: refused at once without it."""
    if args.tensorboard is not None:
        from apfjax.host import tensorboard

        tensorboard.check_available()


def _cmd(argv) -> str:
    return " ".join(["python", *map(str, argv)])


def _summary(out: str) -> None:
    """The run's time over all its segments, split into compile, training and greedy
    evaluation (run_info.json's ``seconds``), and where its files are."""
    from apfjax import run_files
    from apfjax.host.provenance import total_seconds

    info = run_files.read_run_info(out)
    try:
        t = total_seconds(info)
        total = (f"{info['episodes_done']} episodes in {sum(t.values()):.1f} s over {info['segments_count']} "
                 f"segment(s): compile {t['compile']:.1f} s, training {t['train']:.1f} s, greedy evaluation "
                 f"{t['greedy']:.1f} s")
    except (AttributeError, KeyError, TypeError, ValueError):
        total = "no run info"
    names = [n for n in (run_files.REPORT, run_files.STATS, run_files.METRICS, run_files.METRICS_CSV,
                         run_files.GREEDY_CSV, run_files.RUN_INFO, run_files.COMMAND) if run_files.has(out, n)]
    print(f"done: {total}; results in {out}/ ({', '.join(names)})")


def _report_one(out: str) -> dict:
    from apfjax import run_files
    from apfjax.analysis.report import write_report

    metrics = run_files.read_metrics(out)  # once: a missing or damaged file is refused in one line
    try:
        stats = write_report(out, metrics=metrics)
    except ValueError as err:  # the data can't be analysed (shapes, NaN): say so in one line
        raise UserError(f"report {out}: {str(err).splitlines()[0]}") from None
    _print_stats(stats)
    print(f"report written to {run_files.path(out, run_files.REPORT)}")
    return stats


def _print_stats(stats: dict) -> None:
    from apfjax.analysis.markdown import summary_lines

    for line in summary_lines(stats):
        print(line)


# ---------------------------------------------------------------------------- report
def _report_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR",
                   help="a run directory; several (with --out) to pool; or a sweep directory")
    p.add_argument("--out", metavar="DIR",
                   help="pool the run directories (one config, other seeds) into this new directory")
    p.add_argument("--clips", action="store_true", help="add a clip of the best and the worst seed of each agent")


@command("report", "figures, stats.json and report.md for a run directory, or several pooled, or a sweep "
                   "directory's points and comparison", _report_arguments)
def cmd_report(args, argv) -> int:
    from apfjax.host import sweep

    if len(args.run_dirs) == 1 and not args.out and sweep.is_sweep_dir(args.run_dirs[0]):
        if args.clips:
            raise UserError(f"report --clips {args.run_dirs[0]}: a sweep directory; allowed: --clips with a run "
                            "directory (one of its points)")
        rows, notes = sweep.report_sweep(args.run_dirs[0], argv)
        _sweep_summary(args.run_dirs[0], rows, notes)
        return 0
    if len(args.run_dirs) == 1 and not args.out:
        _report_one(args.run_dirs[0])
        if args.clips:
            _clips(args.run_dirs[0])
        _record(args.run_dirs[0], argv)
        return 0
    if not args.out:
        raise UserError("report with several run directories pools them: it needs --out POOLED")
    from apfjax.host import pooling

    stats = pooling.pool(args.run_dirs, args.out, argv)
    _print_stats(stats)
    print(f"pooled {len(args.run_dirs)} run directories ({stats.get('seeds')} seeds) into {args.out}/ "
          "(report.md, stats.json, metrics.npz, config.yaml)")
    if args.clips:
        _clips(args.out)
    return 0


# ---------------------------------------------------------------------------- sweep
def _sweep_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", metavar="SWEEP_FILE", help="a sweep file, e.g. configs/sweeps/gamma_f.yaml")
    p.add_argument("--config", default=None, metavar="FILE",
                   help="a config file (or shipped preset, e.g. configs/smoke.yaml) in place of the sweep file's "
                        "base: (points with their own config: keep it)")
    p.add_argument("--points", default=None, metavar="LIST",
                   help="run only these points: comma-separated numbers or names, e.g. 0,3 or paper,td3")
    p.add_argument("--part", type=int, default=None, metavar="K",
                   help="train only part K of each of --points (points with 'parts:' in the sweep file); once "
                        "every part of a point has finished, the parts are pooled into DIR/<point>/")
    p.add_argument("--ray", nargs="?", const="auto", default=None, metavar="ADDRESS",
                   help="one Ray task per unfinished point or part, on the Ray cluster at ADDRESS (default: auto, "
                        "the running cluster, else a new local one); --out must be storage every node sees; needs "
                        "the [ray] extra")
    p.add_argument("--task-gpus", type=int, default=None, metavar="G",
                   help="with --ray: GPUs per task (default: 1 where the cluster has GPUs, else 0)")
    p.add_argument("--task-cpus", type=int, default=None, metavar="C", help="with --ray: CPUs per task (default 1)")
    _run_flags(p)


def _check_ray_flags(args) -> None:
    """--task-gpus/--task-cpus need --ray; --ray can't honour --devices."""
    if args.ray is None:
        given = [f for f, v in (("--task-gpus", args.task_gpus), ("--task-cpus", args.task_cpus)) if v is not None]
        if given:
            raise UserError(f"{given[0]} needs --ray (the resources of each task on a Ray cluster); allowed: "
                            f"{given[0]} with --ray")
        return
    if args.devices is not None:
        raise UserError(f"--devices {args.devices} with --ray: each task uses the GPUs Ray assigns it; allowed: "
                        "--task-gpus G in place of --devices")
    from apfjax.host import cluster

    cluster.check_task_resources(args.task_gpus, args.task_cpus)


@command("sweep", "run a sweep file (all its points, or --points), here or on a Ray cluster (--ray)", _sweep_arguments)
def cmd_sweep(args, argv) -> int:
    from apfjax import config

    _check_ray_flags(args)
    if args.ray is not None:
        from apfjax.host import cluster

        cluster.import_ray()  # first: without Ray, nothing else is worth checking
    _check_tensorboard(args)
    overrides = config.parse_overrides(args.set)
    if args.resume and not args.out:
        raise UserError("--resume needs --out DIR (the sweep directory to continue)")
    if args.devices is not None and args.devices < 1:
        _check_devices(args.devices)
    name = os.path.splitext(os.path.basename(args.file))[0]
    out = args.out or os.path.join("runs", f"sweep-{name}-{_stamp()}")
    quick = f"python run.py sweep {args.file} --config {SMOKE} ..."
    warn = lambda cfgs: _cpu_warning(cfgs, "this sweep", quick)  # noqa: E731
    common = dict(resume=args.resume, progress=not args.quiet, overrides=overrides, points=args.points, part=args.part,
                  argv=argv, base=args.config, tensorboard=args.tensorboard)
    failed = []
    try:
        if args.ray is None:
            from apfjax.host.sweep import run_sweep

            rows, notes = run_sweep(args.file, out, n_devices=args.devices, before_training=warn, **common)
        else:
            rows, notes, failed = cluster.run_sweep(
                args.file, out, address=args.ray, task_gpus=args.task_gpus, task_cpus=args.task_cpus or 1,
                before_training=warn, **common)
    except Interrupted as stop:
        ray = [] if args.ray is None else ["--ray", args.ray]
        ray += [] if args.task_gpus is None else ["--task-gpus", str(args.task_gpus)]
        ray += [] if args.task_cpus is None else ["--task-cpus", str(args.task_cpus)]
        again = " ".join(["python run.py sweep", args.file, *(["--config", args.config] if args.config else []),
                          *(f"--set {s}" for s in args.set), *(["--points", args.points] if args.points else []),
                          *(["--part", str(args.part)] if args.part is not None else []), "--out", out,
                          *(["--tensorboard", args.tensorboard] if args.tensorboard else []), *ray])
        kept = stop.checkpointed
        if not kept:
            _say("interrupted before any run directory of this command held a checkpoint. Start again with: "
                 f"{again}{' --resume' if args.resume else ''}")
        else:
            names = ", ".join(os.path.basename(d) for d in kept)
            _say(f"interrupted; {len(kept)} run director{'y holds' if len(kept) == 1 else 'ies hold'} checkpoints "
                 f"({names}). Resume with: {again} --resume")
        return 130
    _sweep_summary(out, rows, notes, failed)
    return 3 if failed else 0


def _sweep_summary(out: str, rows: list, notes: list, failed: list = ()) -> None:
    for line in failed:
        print(f"failed: {line}")
    for note in notes:
        print(f"incomplete: {note}")
    points = len({r["point"] for r in rows})
    from apfjax.host import comparison

    print(f"done: {points} point(s) with results; comparison in {os.path.join(out, comparison.MARKDOWN)}")


# ---------------------------------------------------------------------------- render, export, config
def _run_dir(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run directory (with actors.npz or checkpoints)")


def _pick(p: argparse.ArgumentParser) -> None:
    _run_dir(p)
    p.add_argument("--agent", metavar="NAME", help="agent name in the run (default: the last one, e.g. apf_ddpg)")
    p.add_argument("--seed", type=int, default=None, metavar="ID",
                   help="seed id: train.seed onwards, as metrics.csv and the report name seeds (default: the run's "
                        "first)")
    _checkpoint_flag(p)


def _check_writable_file(path: str) -> None:
    """Refuse, before any work, an output file that could not be written: a directory,
    or one below a file or in a directory without write permission."""
    from apfjax.host import rundir

    allowed = "allowed: a file path in a directory you can write to (made if missing)"
    if os.path.isdir(path):
        raise UserError(f"--out {path}: a directory; {allowed}")
    rundir.check_creatable(path, allowed, folder=os.path.dirname(os.path.abspath(path)))


def _check_new_clip(path: str, force: bool) -> None:
    """Refuse, before any work, a clip that would replace an existing file (unless
    ``force``): the file asked for, or the GIF written in its place without a video
    encoder."""
    from apfjax.policies.clip_files import clip_path

    target = clip_path(path)
    if os.path.exists(target) and not force:
        what = path if target == path else f"{path}: {target} (without a video encoder the clip is a GIF)"
        raise UserError(f"--out {what} already exists; allowed: another file, or --force to overwrite it")


def _check_new_default_clip(args, tag: str) -> None:
    """Without --out, render writes RUN_DIR/render_AGENT_seedID[TAG].mp4 (or .gif) for the
    agent and seed it picks: refuse, before any work, to replace that file (unless
    --force). Reads the actors file's meta, or for --checkpoint the run's config."""
    from apfjax import run_files
    from apfjax.host.checkpoint_actors import checkpoint_meta
    from apfjax.policies import actors
    from apfjax.policies.clip_files import clip_path

    try:
        meta = actors.read_meta(args.run_dir) if args.checkpoint is None else checkpoint_meta(args.run_dir,
                                                                                               args.checkpoint)
        agent, seed = actors.pick(meta, args.agent, args.seed)
    except actors.PolicyFileError as err:
        raise UserError(str(err)) from None
    target = clip_path(run_files.render_path(args.run_dir, agent, seed, tag))
    if os.path.exists(target) and not args.force:
        raise UserError(f"{target} already exists (render's file without --out); allowed: --out another file, "
                        "or --force to overwrite it")


def _checkpoint_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", type=int, default=None, metavar="K",
                   help="the policy of checkpoint K (episodes done; see checkpoints/ and train.keep_checkpoints) "
                        "instead of the final one")


def _loader(args):
    """The actors' source: the run's final actors, or those of --checkpoint K (a
    missing K is refused before JAX starts)."""
    from apfjax.host.checkpoint_actors import actor_loader

    return actor_loader(args.run_dir, args.checkpoint)


def _render_arguments(p: argparse.ArgumentParser) -> None:
    _pick(p)
    p.add_argument("--episodes", type=int, default=1, metavar="N", help="greedy episodes to show (default 1)")
    p.add_argument("--out", metavar="FILE", help="output file, .mp4 or .gif (default RUN_DIR/render_AGENT_seedID.mp4)")
    p.add_argument("--force", action="store_true",
                   help="overwrite the output file (--out's, or the default one) if it exists")


@command("render", "a video of one run's final greedy policy", _render_arguments)
def cmd_render(args, argv) -> int:
    if args.episodes < 1:
        raise UserError(f"--episodes {args.episodes}: allowed values are integers >= 1")
    if args.out and os.path.splitext(args.out)[1].lower() not in (".mp4", ".gif"):
        raise UserError(f"--out {args.out}: allowed file types are .mp4 and .gif")
    tag = "" if args.checkpoint is None else f"_checkpoint{args.checkpoint}"
    if args.out:
        _check_writable_file(args.out)
        _check_new_clip(args.out, args.force)
    else:
        _check_new_default_clip(args, tag)
    from apfjax.policies import render  # first: it picks the OpenGL backend before mujoco loads
    from apfjax.policies.actors import PolicyFileError

    try:
        with _loader(args) as load:
            path, eps = render.render_run(args.run_dir, args.agent, args.seed, args.episodes, args.out, load=load,
                                          tag=tag)
    except (PolicyFileError, render.RenderUnavailable) as err:
        raise UserError(str(err)) from None
    if os.path.samefile(os.path.dirname(os.path.abspath(path)), args.run_dir):
        _record(args.run_dir, argv)  # the clip went into the run directory
    if args.out and path != args.out:
        print("no video encoder (pip install 'apfjax[render]'): wrote a GIF instead")
    print(f"{path}: {len(eps['length'])} episode(s), lengths {eps['length'].tolist()}, "
          f"returns {[round(float(r), 2) for r in eps['env_return']]}")
    return 0


def _export_arguments(p: argparse.ArgumentParser) -> None:
    _pick(p)
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--force", action="store_true", help="overwrite the export files that --out already holds")


@command("export", "one run's policy as numpy weights, a numpy-only module and a README", _export_arguments)
def cmd_export(args, argv) -> int:
    from apfjax.host import rundir
    from apfjax.policies.export import FILES, export
    from apfjax.policies.actors import PolicyFileError

    rundir.check_writable(args.out)
    held = [n for n in FILES if os.path.exists(os.path.join(args.out, n))]
    if held and not args.force:
        raise UserError(f"--out {args.out} already holds {', '.join(held)} (an export); allowed: another "
                        "directory, or --force to overwrite them")
    try:
        with _loader(args) as load:
            paths = export(args.run_dir, args.out, args.agent, args.seed, load=load)
    except PolicyFileError as err:
        raise UserError(str(err)) from None
    print("wrote " + ", ".join(paths.values()))
    return 0


def _evaluate_arguments(p: argparse.ArgumentParser) -> None:
    _run_dir(p)
    p.add_argument("--agent", metavar="NAME", help="only this agent (default: every agent of the run)")
    p.add_argument("--seed", type=int, default=None, metavar="ID",
                   help="only this seed id (train.seed onwards; default: every seed)")
    p.add_argument("--episodes", type=int, default=None, metavar="N",
                   help="greedy episodes per run (default: 1 towards a fixed goal, 100 for box goals)")
    p.add_argument("--goals", choices=("box", "fixed"), default=None,
                   help="the goals (default: the run's own env.goal); box needs a policy that observes the goal")
    _checkpoint_flag(p)


@command("evaluate", "greedy episodes of a run's policies: mean return, success rate (Wilson CI), final distance "
                     "(bootstrap CI), as a table and a JSON file in RUN_DIR named by what differs from the defaults "
                     "(evaluate.json: nothing)", _evaluate_arguments)
def cmd_evaluate(args, argv) -> int:
    from apfjax.host import evaluate

    from apfjax.policies.actors import PolicyFileError

    try:
        evaluate.evaluate(args.run_dir, args.agent, args.seed, args.episodes, args.goals, args.checkpoint)
    except PolicyFileError as err:
        raise UserError(str(err)) from None
    _record(args.run_dir, argv)  # the evaluation's file went into the run directory
    return 0


def _config_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--list", action="store_true",
                   help="every field: type, default, allowed values, meaning (what config alone prints too)")


@command("config", "the config reference: every field, its type, default, allowed values and meaning",
         _config_arguments)
def cmd_config(args, argv) -> int:
    from apfjax.config.reference import as_text

    print(as_text(), end="")
    return 0


def _record(run_dir: str, argv) -> None:
    """Add this command to RUN_DIR/command.txt, which lists every command that wrote there."""
    from apfjax.host import provenance

    provenance.record_command(run_dir, argv)


def _clips(run_dir: str) -> None:
    """report --clips: clips beside the figures, or one line saying why not."""
    try:
        from apfjax.policies import render

        record = render.report_clips(run_dir)
    except Exception as err:  # no GL backend, no actors file: the report itself stands
        print(f"clips skipped: {str(err).splitlines()[0] if str(err) else type(err).__name__}")
        return
    from apfjax.analysis import clips

    clips.add_to_report(run_dir, record)
    print("clips: " + ", ".join(os.path.join(run_dir, c["file"]) for c in record["clips"]))


# ---------------------------------------------------------------------------- main
class _Version(argparse.Action):
    """--version: the package version and the digest of the code that runs
    (``apfjax.source.source_digest``, as command.txt records it), then exit 0."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=argparse.SUPPRESS, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from apfjax import __version__
        from apfjax.source import source_digest

        print(f"apfjax {__version__} (source digest {source_digest()})")
        parser.exit(0)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="apfjax", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action=_Version, help="print the package version and the source digest, and exit")
    sub = p.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND",
                           title="commands (without one: train)")
    for name, cmd in COMMANDS.items():
        cmd.add_arguments(sub.add_parser(name, help=cmd.help, description=cmd.help))
    # the default command's flags, in the top-level help too
    p.epilog = "the default command, train:\n" + sub.choices["train"].format_help()
    return p


_WRITE_ERRORS = (errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOSPC, errno.EDQUOT, errno.ENOTDIR, errno.EEXIST)


def main(argv=None) -> int:
    launched = time.time()
    given = list(sys.argv[1:] if argv is None else argv)
    args_list = given
    if given and not given[0].startswith("-") and given[0] not in COMMANDS:
        print(f"error: {given[0]!r} is not a command; allowed: {', '.join(COMMANDS)} "
              "(without one, train: python run.py --help)", file=sys.stderr)
        return 2
    if not given or given[0] not in (*COMMANDS, "-h", "--help", "--version"):
        args_list = ["train", *given]
    args = _parser().parse_args(args_list)
    from apfjax.host import provenance

    provenance.mark_launch(launched)  # command.txt's started: (until this command returns)
    record = [sys.argv[0] if sys.argv and sys.argv[0] else "run.py", *given]
    try:
        return COMMANDS[args.command].run(args, record)
    except UserError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except TrainingDiverged as err:  # the run directory keeps what came before (see runner)
        print(f"error: {err}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:  # outside training (which handles Ctrl-C itself): nothing was written
        print("[apfjax] interrupted before training started; nothing was written", file=sys.stderr)
        return 130
    except OSError as err:
        if err.errno not in _WRITE_ERRORS:
            raise
        print(f"error: {err.filename or ''}: {err.strerror}; allowed: a path you can write to", file=sys.stderr)
        return 2
    finally:
        provenance.mark_launch(None)
