"""Helpers of benchmarks/gpu.sh (a support module, not a benchmark): what travels to a
GPU machine and what comes back.

  python benchmarks/lib/gpu_tools.py size [--limit-mib 60]   # tracked + untracked files + .whl/: one line, exit 1 above
  python benchmarks/lib/gpu_tools.py probe                  # import what a study run imports, save and restore one
                                                        # checkpoint; the distributions it loads
  python benchmarks/lib/gpu_tools.py image                  # on the GPU image, before installing: the wheels it has
  python benchmarks/lib/gpu_tools.py trim [--image-has A,B] # delete the wheels in .whl/ that the probe does not load
                                                        # (and those the image has), then strip
  python benchmarks/lib/gpu_tools.py strip                  # drop the data no run reads from the wheels in .whl/
  python benchmarks/lib/gpu_tools.py state RUN_DIR          # done, unfinished or missing
  python benchmarks/lib/gpu_tools.py pack RUN_DIR [--best-actors]   # shrink a run directory for the trip back
  python benchmarks/lib/gpu_tools.py actors RUN_DIR DEST    # actors.npz of the first, best and worst seed of each agent

``pack`` leaves what a study keeps: ``metrics.npz`` compressed (every array kept),
no ``metrics.csv`` (``metrics.npz`` holds the same numbers), and ``actors.npz`` only
with ``--best-actors``, then holding the seed with the best last-window mean return
of each agent (``meta.kept_seeds`` names them by seed id). Checkpoints stay; gpu.sh leaves them
out of the archive.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # the repository
sys.path.insert(0, ROOT)  # the functions below import apfjax from this checkout, lazily
MIB = 2 ** 20


# ------------------------------------------------------------------------ size
def _git_files(*flags: str) -> list[str]:
    out = subprocess.run(["git", "-C", ROOT, "ls-files", "-z", *flags], capture_output=True, check=True).stdout
    return [f for f in out.decode().split("\0") if f]


def _bytes(paths) -> int:
    return sum(os.path.getsize(os.path.join(ROOT, p)) for p in paths if os.path.isfile(os.path.join(ROOT, p)))


def travel_size() -> dict:
    """Bytes of what travels to the device: tracked files, untracked files git does
    not ignore, and the wheels in .whl/ (carried)."""
    wheels = os.path.join(ROOT, ".whl")
    return {
        "tracked": _bytes(_git_files()),
        "untracked": _bytes(_git_files("--others", "--exclude-standard")),
        ".whl": _bytes(os.path.relpath(os.path.join(wheels, n), ROOT) for n in os.listdir(wheels))
        if os.path.isdir(wheels) else 0,
    }


def cmd_size(args) -> int:
    sizes = travel_size()
    total = sum(sizes.values())
    parts = ", ".join(f"{k} {v / MIB:.1f}" for k, v in sizes.items())
    verdict = "ok" if total <= args.limit_mib * MIB else "REFUSED: over the limit"
    print(f"travel size {total / MIB:.1f} MiB ({parts}), limit {args.limit_mib} MiB: {verdict}")
    return 0 if total <= args.limit_mib * MIB else 1


# ------------------------------------------------------------------------ the import probe
def study_distributions() -> set[str]:
    """Normalised names of the installed distributions whose modules a study run loads:
    the command line, the sweep, training (the env and the train step built), checkpoints,
    pooling and the report."""
    import importlib.metadata as md

    import apfjax.analysis.report  # noqa: F401
    import apfjax.host.checkpoint  # noqa: F401
    import apfjax.cli  # noqa: F401
    import apfjax.policies.actors  # noqa: F401
    import apfjax.host.pooling  # noqa: F401
    import apfjax.host.runner  # noqa: F401
    import apfjax.host.sweep  # noqa: F401
    from apfjax import config
    from apfjax.training import train

    train.make_train(config.load(os.path.join(ROOT, "configs", "smoke.yaml")))  # imports the env and agents
    owners = md.packages_distributions()
    return {_norm(d) for name in list(sys.modules) for d in owners.get(name.split(".")[0], [])}


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "_", name).lower()


def checkpoint_round_trip() -> None:
    """Save and restore one small state through apfjax's checkpoints (orbax on
    tensorstore) and check it comes back bitwise: a tensorstore or orbax that imports
    but can't write stops the job here, not at a part's first checkpoint."""
    import tempfile

    import numpy as np

    from apfjax.host import checkpoint

    state = {"w": np.arange(12, dtype=np.float32).reshape(3, 4), "step": np.int32(7)}
    metrics = {"env_return": np.linspace(-1.0, 0.0, 6, dtype=np.float32)}
    with tempfile.TemporaryDirectory() as folder:
        checkpoint.save(checkpoint.manager(folder), 1, state, metrics, {"episodes": 1})
        got_state, got_metrics, progress = checkpoint.restore(checkpoint.manager(folder, create=False), 1, state, metrics)
    same = all(np.array_equal(np.asarray(got_state[k]), state[k]) for k in state)
    if not (same and np.array_equal(np.asarray(got_metrics["env_return"]), metrics["env_return"])
            and progress == {"episodes": 1}):
        raise RuntimeError("a checkpoint did not come back bitwise")


def cmd_probe(args) -> int:
    import importlib.metadata as md

    try:
        used = study_distributions()
    except ImportError as err:
        print(f"import probe failed: {err}", file=sys.stderr)
        return 1
    try:
        checkpoint_round_trip()
    except Exception as err:  # noqa: BLE001 - any failure here means the job can't keep checkpoints
        print(f"checkpoint probe failed ({type(err).__name__}: {str(err)[:200]})", file=sys.stderr)
        return 1
    import jax

    store = md.version("tensorstore"), md.version("orbax-checkpoint")
    print(f"import probe ok on {jax.devices()}, checkpoint round trip ok "
          f"(tensorstore {store[0]}, orbax-checkpoint {store[1]}): {' '.join(sorted(used))}")
    return 0


def _wheels() -> list[str]:
    folder = os.path.join(ROOT, ".whl")
    return sorted(n for n in os.listdir(folder) if n.endswith(".whl")) if os.path.isdir(folder) else []


def _distribution(wheel: str) -> str:
    """A wheel file name's distribution, normalised (``mujoco_mjx-3.17.0-py3-none-any.whl`` -> ``mujoco_mjx``)."""
    return _norm(wheel.split("-")[0])


def cmd_image(args) -> int:
    """Which wheels of .whl/ the running Python has already (run it on the GPU image
    before the wheels are installed)."""
    import importlib.metadata as md

    have = []
    for name in _wheels():
        try:
            have.append(f"{_distribution(name)}=={md.version(name.split('-')[0])}")
        except md.PackageNotFoundError:
            pass
    print("image has: " + (" ".join(have) or "none of the wheels"))
    return 0


def cmd_trim(args) -> int:
    """Delete the wheels of .whl/ whose distribution the probe does not load or the
    GPU image has (they come back with `bash benchmarks/gpu.sh wheels`)."""
    wheels = os.path.join(ROOT, ".whl")
    used = study_distributions() - {_norm(n.split("==")[0]) for n in (args.image_has or "").split(",") if n}
    dropped = []
    for name in _wheels():
        if _distribution(name) not in used:
            dropped.append(name)
            os.remove(os.path.join(wheels, name))
    kept = _wheels()
    print(f"deleted {len(dropped)} wheel(s) a study run does not import or the image has: "
          f"{' '.join(dropped) or 'none'}")
    print(f"kept {len(kept)}: {' '.join(n.split('-')[0] for n in kept)}")
    return cmd_strip(args)


# Folders inside a wheel that no study run reads, by distribution: mujoco-mjx's test
# models are 6.2 MiB of its 7.3 MiB wheel and only its own tests load them.
UNREAD_IN_WHEELS = {"mujoco_mjx": ("mujoco/mjx/test_data/",)}


def strip_wheel(path: str, prefixes) -> int:
    """Rewrite the wheel at ``path`` without its entries under ``prefixes`` (and their
    RECORD lines); every other entry is copied as it was (bytes, date, compression).
    Returns the bytes saved, 0 (the file untouched) where nothing matched."""
    import zipfile

    prefixes = tuple(prefixes)
    with zipfile.ZipFile(path) as src:
        infos = src.infolist()
        keep = [i for i in infos if not i.filename.startswith(prefixes)]
        if len(keep) == len(infos):
            return 0
        before = os.path.getsize(path)
        tmp = path + ".part"
        with zipfile.ZipFile(tmp, "w") as dst:
            for info in keep:
                data = src.read(info)
                if info.filename.endswith(".dist-info/RECORD"):
                    lines = data.decode().splitlines(keepends=True)
                    data = "".join(ln for ln in lines if not ln.startswith(prefixes)).encode()
                dst.writestr(info, data, compress_type=info.compress_type)
    os.replace(tmp, path)
    return before - os.path.getsize(path)


def cmd_strip(args) -> int:
    """Strip ``UNREAD_IN_WHEELS`` from the wheels of .whl/ (idempotent)."""
    folder = os.path.join(ROOT, ".whl")
    saved = {name: strip_wheel(os.path.join(folder, name), UNREAD_IN_WHEELS[_distribution(name)])
             for name in _wheels() if _distribution(name) in UNREAD_IN_WHEELS}
    done = [f"{n.split('-')[0]} -{b / MIB:.1f} MiB" for n, b in saved.items() if b]
    print("stripped what no run reads: " + (", ".join(done) or "nothing left to strip"))
    return 0


# ------------------------------------------------------------------------ run directories
def run_state(run_dir: str) -> str:
    """"done" (every configured episode), "unfinished" or "missing" (no metrics)."""
    from apfjax import run_files

    if not run_files.has(run_dir, run_files.METRICS):
        return "missing"
    episodes = run_files.read_config_mapping(run_dir)["train"]["episodes"]
    return "done" if run_files.read_metrics(run_dir)["env_return"].shape[-1] >= episodes else "unfinished"


def cmd_state(args) -> int:
    print(run_state(args.run_dir))
    return 0


def seed_picks(run_dir: str, which=("best",), metrics: dict | None = None) -> dict:
    """{agent: [seed ids]} of ``run_dir``: per agent, its first seed and/or those with
    the best and the worst mean return over the last ``report.last_window`` episodes.
    ``metrics``: its metrics.npz arrays, when the caller has read them already."""
    import numpy as np

    from apfjax import run_files, seeds

    metrics = run_files.read_metrics(run_dir) if metrics is None else metrics
    raw = run_files.read_config_mapping(run_dir, required=False)
    ids = seeds.of_metrics(metrics, seeds.of_raw_config(raw), metrics["env_return"].shape[1])
    window = int((raw.get("report") or {}).get("last_window", 100))  # the run's report.last_window
    last = metrics["env_return"][..., -window:].mean(-1)  # (agents, seeds)
    pick = {"first": lambda row: 0, "best": lambda row: int(np.argmax(row)), "worst": lambda row: int(np.argmin(row))}
    return {str(a): sorted({ids[pick[w](last[i])] for w in which}) for i, a in enumerate(metrics["agents"])}


def pack(run_dir: str, best_actors: bool) -> list[str]:
    """Shrink ``run_dir`` in place as the module docstring says; returns what it did."""
    from apfjax import run_files
    from apfjax.policies import actors as policy

    done, best = [], {}
    if run_files.has(run_dir, run_files.METRICS):
        arrays = run_files.read_metrics(run_dir)
        run_files.write_metrics_file(run_dir, arrays, compressed=True)
        size = os.path.getsize(run_files.path(run_dir, run_files.METRICS)) / MIB
        done.append(f"{run_files.METRICS} compressed ({size:.2f} MiB)")
        best = seed_picks(run_dir, ("best",), arrays)
    if run_files.has(run_dir, run_files.METRICS_CSV):
        os.remove(run_files.path(run_dir, run_files.METRICS_CSV))
        done.append(f"{run_files.METRICS_CSV} removed")
    actors = run_files.actors_path(run_dir)
    if os.path.exists(actors) and not best_actors:
        os.remove(actors)
        done.append(f"{run_files.ACTORS} removed")
    elif os.path.exists(actors) and best:
        policy.prune(actors, actors, best)
        done.append(f"{run_files.ACTORS}: the best seed of each agent (seed ids {best})")
    return done


def cmd_actors(args) -> int:
    """The first, best and worst seed of each agent of RUN_DIR/actors.npz into DEST."""
    from apfjax import run_files
    from apfjax.policies import actors as policy

    keep = seed_picks(args.run_dir, ("first", "best", "worst"))
    policy.prune(run_files.actors_path(args.run_dir), args.dest, keep)
    print(f"{args.dest}: seed ids {keep}")
    return 0


def cmd_pack(args) -> int:
    print(f"{args.run_dir}: " + "; ".join(pack(args.run_dir, args.best_actors) or ["nothing to do"]))
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="gpu_tools.py", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("size")
    s.add_argument("--limit-mib", type=float, default=60.0)
    s.set_defaults(run=cmd_size)
    sub.add_parser("probe").set_defaults(run=cmd_probe)
    sub.add_parser("image").set_defaults(run=cmd_image)
    s = sub.add_parser("trim")
    s.add_argument("--image-has", default="", help="comma-separated distributions the GPU image has (from `image`)")
    s.set_defaults(run=cmd_trim)
    sub.add_parser("strip").set_defaults(run=cmd_strip)
    s = sub.add_parser("state")
    s.add_argument("run_dir")
    s.set_defaults(run=cmd_state)
    s = sub.add_parser("pack")
    s.add_argument("run_dir")
    s.add_argument("--best-actors", action="store_true", help="keep the best seed of each agent in actors.npz")
    s.set_defaults(run=cmd_pack)
    s = sub.add_parser("actors")
    s.add_argument("run_dir")
    s.add_argument("dest")
    s.set_defaults(run=cmd_actors)
    args = p.parse_args(argv)
    return args.run(args)


if __name__ == "__main__":
    sys.exit(main())
