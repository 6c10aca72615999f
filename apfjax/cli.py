"""apfjax command line.

  python run.py [train] [--config FILE] [--set key=value ...] [--out DIR] [--resume]
  python run.py report OUT
  python run.py sweep FILE [--out DIR] [--resume]
  python run.py render RUN_DIR [--agent NAME] [--seed N] [--episodes K] [--out FILE]
  python run.py export RUN_DIR [--agent NAME] [--seed N] --out DIR
  python run.py config --list

Without --config, ``train`` runs the paper experiment (configs/paper.yaml).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from apfjax import settings  # importing apfjax applies the XLA flags and the compile cache

HERE = settings.ROOT


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", help="output directory")
    p.add_argument("--resume", action="store_true", help="continue from the last checkpoint in --out")
    p.add_argument("--devices", type=int, default=None, help="use the first N devices (default: all)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="apfjax", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command")
    t = sub.add_parser("train", help="train DDPG and APF-DDPG (the default command)")
    t.add_argument("--config", default=None, help="config file (default: the shipped configs/paper.yaml)")
    t.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config field")
    t.add_argument("--no-report", action="store_true", help="skip the report at the end")
    _common(t)
    r = sub.add_parser("report", help="figures, stats.json and report.md for a run directory")
    r.add_argument("run_dir")
    r.add_argument("--clips", action="store_true", help="add a clip of the best and the worst seed of each agent")
    s = sub.add_parser("sweep", help="run a sweep file")
    s.add_argument("file")
    _common(s)
    v = sub.add_parser("render", help="a video of one run's final greedy policy")
    v.add_argument("run_dir")
    _pick(v)
    v.add_argument("--episodes", type=int, default=1, help="greedy episodes to show (default 1)")
    v.add_argument("--out", help="output file, .mp4 or .gif (default RUN_DIR/render_AGENT_seedN.mp4)")
    e = sub.add_parser("export", help="one run's policy as numpy weights, a numpy-only module and a README")
    e.add_argument("run_dir")
    _pick(e)
    e.add_argument("--out", required=True, help="output directory")
    c = sub.add_parser("config", help="the config reference")
    c.add_argument("--list", action="store_true", help="every field: type, default, allowed values, meaning")
    return p


def _pick(p: argparse.ArgumentParser) -> None:
    p.add_argument("--agent", help="agent name in the run (default: the last one, e.g. apf_ddpg)")
    p.add_argument("--seed", type=int, default=0, help="seed index (default 0)")


def _user_error(message: str) -> int:
    """One line on stderr, exit status 2 (a usage error)."""
    print(message, file=sys.stderr)
    return 2


def _render(args) -> int:
    from apfjax import render  # first: it picks the OpenGL backend before mujoco loads
    from apfjax.policy import PolicyFileError

    if args.episodes < 1:
        return _user_error(f"--episodes {args.episodes}: allowed values are integers >= 1")
    if args.out and os.path.splitext(args.out)[1].lower() not in (".mp4", ".gif"):
        return _user_error(f"--out {args.out}: allowed file types are .mp4 and .gif")
    try:
        path, eps = render.render_run(args.run_dir, args.agent, args.seed, args.episodes, args.out)
    except (PolicyFileError, render.RenderUnavailable) as err:
        return _user_error(str(err))
    if args.out and path != args.out:
        print(f"no video encoder (pip install 'apfjax[render]'): wrote a GIF instead")
    print(f"{path}: {len(eps['length'])} episode(s), lengths {eps['length'].tolist()}, "
          f"returns {[round(float(r), 2) for r in eps['env_return']]}")
    return 0


def _export(args) -> int:
    from apfjax.export import export
    from apfjax.policy import PolicyFileError

    try:
        paths = export(args.run_dir, args.out, args.agent, args.seed)
    except PolicyFileError as err:
        return _user_error(str(err))
    print("wrote " + ", ".join(paths.values()))
    return 0


def _config(args) -> int:
    from apfjax.config_reference import as_text

    if not args.list:
        return _user_error("config: pass --list (the only action); allowed: apfjax config --list")
    print(as_text(), end="")
    return 0


def _clips(run_dir: str) -> None:
    """report --clips: clips beside the figures, or one line saying why not."""
    try:
        from apfjax import render

        paths = render.report_clips(run_dir)
    except Exception as err:  # no GL backend, no actors file: the report itself stands
        print(f"clips skipped: {str(err).splitlines()[0] if str(err) else type(err).__name__}")
        return
    print("clips: " + ", ".join(paths))


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in ("train", "report", "sweep", "render", "export", "config", "-h", "--help"):
        argv = ["train", *argv]
    args = _parser().parse_args(argv)
    if args.command in ("render", "export", "config"):
        return {"render": _render, "export": _export, "config": _config}[args.command](args)
    if args.command == "report":
        from apfjax.analysis.report import write_report

        stats = write_report(args.run_dir)
        print(f"report written to {os.path.join(args.run_dir, 'report.md')}")
        print(f"t-test: {stats.get('ttest')}\nfailures: {stats.get('failures', {}).get('criterion')}")
        if args.clips:
            _clips(args.run_dir)
        return 0

    from apfjax import config

    stamp = time.strftime("%Y%m%d-%H%M%S")
    if args.command == "sweep":
        from apfjax.sweep import run_sweep

        if args.resume and not args.out:
            raise SystemExit("--resume needs --out DIR (the sweep directory to continue)")
        name = os.path.splitext(os.path.basename(args.file))[0]
        out = args.out or os.path.join("runs", f"sweep-{name}-{stamp}")
        rows = run_sweep(args.file, out, resume=args.resume, progress=not args.quiet, n_devices=args.devices)
        print(f"{len(rows)} rows; comparison in {os.path.join(out, 'comparison.md')}")
        return 0

    from apfjax import presets, runner

    try:
        path = presets.find_config(args.config) if args.config else presets.default_config()
        cfg = config.load(path, config.parse_overrides(args.set))
    except config.ConfigError as err:
        raise SystemExit(f"config error: {err}") from None
    if args.resume and not args.out:
        raise SystemExit("--resume needs --out DIR (the run directory to continue)")
    out = args.out or os.path.join("runs", f"{cfg.preset}-{stamp}")
    settings.record_command(out, sys.argv)
    runner.train(cfg, out, resume=args.resume, progress=not args.quiet, n_devices=args.devices)
    if not args.no_report:
        from apfjax.analysis.report import write_report

        stats = write_report(out)
        fails = stats.get("failures", {})
        print(f"\nrun directory: {out}")
        print(f"t-test ({stats['ttest'].get('on')}): t={stats['ttest'].get('t')}, p={stats['ttest'].get('p')}"
              if stats.get("ttest") else "t-test: unavailable")
        print("failures: " + ", ".join(f"{a}={fails.get(a)}" for a in cfg.train.agents))
        print(f"criterion: {fails.get('criterion')}")
    return 0

