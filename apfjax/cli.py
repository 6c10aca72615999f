"""apfjax command line.

  python run.py [train] [--config FILE] [--set key=value ...] [--out DIR] [--resume]
  python run.py report OUT
  python run.py sweep FILE [--out DIR] [--resume]

Without --config, ``train`` runs the paper experiment (configs/paper.yaml).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import envs  # noqa: F401  (sets the XLA:CPU flag before JAX starts)
from apfjax import settings

HERE = settings.ROOT

settings.apply_before_jax()


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", help="output directory")
    p.add_argument("--resume", action="store_true", help="continue from the last checkpoint in --out")
    p.add_argument("--devices", type=int, default=None, help="use the first N devices (default: all)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="apfjax", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command")
    t = sub.add_parser("train", help="train DDPG and APF-DDPG (the default command)")
    t.add_argument("--config", default=os.path.join(HERE, "configs", "paper.yaml"))
    t.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config field")
    t.add_argument("--no-report", action="store_true", help="skip the report at the end")
    _common(t)
    r = sub.add_parser("report", help="figures, stats.json and report.md for a run directory")
    r.add_argument("run_dir")
    s = sub.add_parser("sweep", help="run a sweep file")
    s.add_argument("file")
    _common(s)
    return p


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in ("train", "report", "sweep", "-h", "--help"):
        argv = ["train", *argv]
    args = _parser().parse_args(argv)
    if args.command == "report":
        from apfjax.analysis.report import write_report

        stats = write_report(args.run_dir)
        print(f"report written to {os.path.join(args.run_dir, 'report.md')}")
        print(f"t-test: {stats.get('ttest')}\nfailures: {stats.get('failures', {}).get('criterion')}")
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

    from apfjax import runner

    try:
        cfg = config.load(args.config, config.parse_overrides(args.set))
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
        print("failures: " + ", ".join(f"{a}={fails.get(a)}" for a in cfg.agents))
        print(f"criterion: {fails.get('criterion')}")
    return 0

