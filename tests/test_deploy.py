"""A trained policy outside training: the actors file, the numpy export (actor, FK,
the Δq rule against the JAX actor and env), rendering, the CLI commands' errors, the
config reference and the shipped configs."""

from __future__ import annotations

import calendar
import dataclasses
import importlib.util
import os
import shutil
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from apfjax import config
from apfjax.config import reference as config_reference, presets
from apfjax.policies import export, actors as policy, rollout
from apfjax.host import runner
from apfjax.core.networks import Actor

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMOKE = os.path.join(ROOT, "configs", "smoke.yaml")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A 10-episode smoke run of seed ids 3 and 4 (the smoke program, compiled once per
    session: train.seed is a per-run number)."""
    out = str(tmp_path_factory.mktemp("deploy_run"))
    runner.train(config.load(SMOKE, {"train.episodes": 10, "train.seed": 3}), out, progress=False)
    return out


@pytest.fixture(scope="module")
def exported(run_dir, tmp_path_factory):
    out = str(tmp_path_factory.mktemp("exported"))
    export.export(run_dir, out, "apf_ddpg", 4)
    spec = importlib.util.spec_from_file_location("baxter_policy_test", os.path.join(out, export.MODULE))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return out, module


def test_actors_file_holds_each_runs_final_actor(run_dir):
    import orbax.checkpoint as ocp

    meta = policy.read_meta(run_dir)
    assert meta["agents"] == ["ddpg", "apf_ddpg"] and meta["seeds"] == 2 and meta["episodes_done"] == 10
    assert meta["format"] == 3 and meta["seed_ids"] == [3, 4]
    assert (meta["obs_size"], meta["action_size"], meta["actor_hidden"]) == (6, 3, [32, 32])
    assert meta["env"]["step_mode"] == "kinematic" and meta["env"]["collision_check"] == "every_substep"
    # the same numbers as the final checkpoint's actors (runs agent-major), keyed by seed id
    state = ocp.StandardCheckpointer().restore(os.path.join(run_dir, "checkpoints", "10", "state"))
    ckpt = state["agent"]["actor"]["params"]["MLP_0"]
    with np.load(os.path.join(run_dir, policy.FILE)) as npz:
        assert {k.split("/")[1] for k in npz.files if k != "meta"} == {"3", "4"}
    for a, agent in enumerate(meta["agents"]):
        for s in range(2):
            mats = policy.layers(policy.load(run_dir, agent, 3 + s).params)
            for i, w in enumerate(mats):
                np.testing.assert_array_equal(w, np.asarray(ckpt[f"Affine_{i}"]["w"][a * 2 + s]))
    size = os.path.getsize(os.path.join(run_dir, policy.FILE))
    assert size < 60_000, size
    with pytest.raises(policy.PolicyFileError, match="allowed"):
        policy.load(run_dir, "td3", 0)
    with pytest.raises(policy.PolicyFileError, match=r"--seed 2 is not a seed of this run; allowed: 3\.\.4"):
        policy.load(run_dir, "ddpg", 2)
    assert policy.load(run_dir, "ddpg").seed == 3  # the run's first seed by default


def test_numpy_actor_equals_the_jax_actor(run_dir, exported):
    _, bp = exported
    actor = policy.load(run_dir, "apf_ddpg", 4)
    obs = np.random.default_rng(0).normal(0.0, 1.0, (256, 6)).astype(np.float32)
    want = np.asarray(Actor(actor.hidden, 3).apply(jax.tree.map(jnp.asarray, actor.params), jnp.asarray(obs)))
    np.testing.assert_allclose(bp.act(obs), want, atol=1e-5)
    np.testing.assert_allclose(policy.numpy_act(policy.layers(actor.params), obs), want, atol=1e-5)
    assert np.all(np.abs(bp.act(obs * 50)) <= 1.0)


def test_numpy_fk_equals_the_env_fk(exported):
    from envs.baxter_reach import BaxterReach, tip_position

    _, bp = exported
    env = BaxterReach()
    low, high = np.asarray(env.joint_low), np.asarray(env.joint_high)
    q7 = np.random.default_rng(1).uniform(low, high, (64, 7))
    q7[0] = 0.0  # the start pose
    np.testing.assert_allclose(bp.tip_position(q7), np.asarray(tip_position(q7)), atol=1e-5)
    np.testing.assert_allclose(bp.tip_position(q7[5]), bp.tip_position(q7)[5], atol=1e-12)


def test_exported_module_is_numpy_only_and_the_readme_shows_the_loop(exported):
    out, _ = exported
    src = open(os.path.join(out, export.MODULE)).read()
    imports = {line.split()[1].split(".")[0] for line in src.splitlines() if line.startswith(("import ", "from "))}
    assert imports == {"os", "numpy"}, imports
    with np.load(os.path.join(out, export.WEIGHTS)) as npz:
        assert sorted(npz.files) == ["b0", "b1", "b2", "w0", "w1", "w2"]
        assert npz["w0"].shape == (6, 32) and npz["b2"].shape == (3,)
    readme = open(os.path.join(out, "README.md")).read()
    for needed in ("bp.observation(q7", "bp.act(obs)", "bp.joint_targets(q7, action)", "pi/16"):
        assert needed in readme, needed
    # it runs with numpy alone, in a fresh interpreter, from its own directory
    code = "import sys, numpy as np; import baxter_policy as bp; " \
           "print(bp.act(bp.observation(bp.START_JOINTS)).shape, bp.collides(bp.START_JOINTS), " \
           "bp.collides(np.zeros((4, 7))).shape); print(sorted(m for m in sys.modules " \
           "if m.split('.')[0] in ('jax', 'jaxlib', 'mujoco', 'apfjax', 'envs', 'scipy')))"
    res = subprocess.run([sys.executable, "-c", code], cwd=out, capture_output=True, text=True, timeout=60,
                         env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})
    assert res.returncode == 0, res.stderr
    assert res.stdout.split("\n")[:2] == ["(3,) False (4,)", "[]"], res.stdout


def _control_step(readme: str, folder: str, q7, sent: list | None = None) -> dict:
    """Run the README's control-loop snippet as written, from ``folder`` (where
    baxter_policy.py is), with stub robot I/O: ``read_joint_angles`` returns ``q7``,
    ``send_joint_positions`` records the targets (in ``sent``). Returns the snippet's
    variables."""
    import re

    blocks = re.findall(r"```python\n(.*?)```", readme, re.S)
    assert len(blocks) == 1, blocks
    sent = [] if sent is None else sent
    namespace = {"read_joint_angles": lambda: list(q7), "send_joint_positions": sent.append}
    sys.path.insert(0, folder)
    try:
        sys.modules.pop("baxter_policy", None)
        exec(compile(blocks[0], "README.md", "exec"), namespace)
    finally:
        sys.path.remove(folder)
        sys.modules.pop("baxter_policy", None)
    namespace["sent"] = sent
    return namespace


def test_the_readmes_control_step_runs_as_written(run_dir, exported, tmp_path):
    """The exported README's snippet, executed: it sends the module's joint targets for
    the policy's action at the goal it names, for a fixed-goal run (the scene's goal)
    and, with the README a box-goal run gets, for a goal of the user's."""
    out, bp = exported
    q7 = np.array([0.1, -0.2, 0.0, 0.3, 0.0, 0.0, 0.0])
    ns = _control_step(open(os.path.join(out, "README.md")).read(), out, q7)
    np.testing.assert_array_equal(ns["goal"], bp.FIXED_GOAL)
    want = bp.joint_targets(q7, bp.act(bp.observation(q7, bp.FIXED_GOAL)))
    assert len(ns["sent"]) == 1
    np.testing.assert_array_equal(ns["sent"][0], want)
    assert ns["done"] == (np.linalg.norm(bp.tip_position(want) - bp.FIXED_GOAL) < 0.1)
    meta = policy.read_meta(run_dir)
    box = export.readme(dict(meta, env=dict(meta["env"], goal="box")), "apf_ddpg", 4, run_dir)
    ns = _control_step(box, out, q7)
    assert ns["goal"].shape == (3,) and not np.array_equal(ns["goal"], bp.FIXED_GOAL)
    np.testing.assert_array_equal(ns["sent"][0], bp.joint_targets(q7, bp.act(bp.observation(q7, ns["goal"]))))


def test_the_readmes_control_step_refuses_a_step_into_an_obstacle(exported):
    """A reading from which the policy's next joint targets collide (by the exported
    model, and by the MJX env's verdict on them): the snippet raises, sending nothing."""
    from envs.baxter_reach import BaxterReach

    out, bp = exported
    rng = np.random.default_rng(2)
    readings = rng.uniform(bp.JOINT_LOW, bp.JOINT_HIGH, (400, 7))
    targets = np.stack([bp.joint_targets(q, bp.act(bp.observation(q))) for q in readings])
    q7 = readings[np.argmin(bp.clearance(targets))]  # the deepest into an obstacle
    nxt = bp.joint_targets(q7, bp.act(bp.observation(q7)))
    assert bp.clearance(nxt) < -0.01 and _mjx_collides(BaxterReach(), nxt[None])[0]
    path = bp.collides(np.linspace(q7, nxt, 8))  # the README's check of the path there
    assert path.shape == (8,) and path[-1] and path.any()
    sent = []
    with pytest.raises(RuntimeError, match=r"^refused: joint targets \[.*\] collide$"):
        _control_step(open(os.path.join(out, "README.md")).read(), out, q7, sent)
    assert sent == []


def _mjx_collides(env, poses: np.ndarray) -> np.ndarray:
    """The MJX env's collision verdict (N,) bool on joint poses (N, 7) rad: one step
    with a zero action from each pose (the controlled joints stay put, the others are
    kept), its goal out of reach so that no step ends in success."""
    far = jnp.full(3, 10.0)

    def one(q):
        state = env.reset(jax.random.key(0))
        state = state.replace(data=state.data.replace(qpos=q), info=dict(state.info, goal=far))
        return env.step(state, jnp.zeros(3)).metrics["collision"] > 0

    return np.asarray(jax.jit(jax.vmap(one))(jnp.asarray(poses, jnp.float32)))


def _module_for(collision: str):
    """The exported module for a kinematic env with ``collision``, executed in a fresh namespace."""
    from envs.baxter_reach import FIXED_GOAL, load_model
    from envs.options import EnvOptions

    source = export.module_source(load_model(collision), EnvOptions(collision=collision), FIXED_GOAL)
    namespace: dict = {"__file__": os.path.join("/nowhere", export.MODULE)}
    exec(compile(source, export.MODULE, "exec"), namespace)
    return namespace


@pytest.mark.parametrize("collision", ["authors", "full"])
def test_exported_collision_check_agrees_with_the_env_on_10000_poses(collision):
    """10,000 random poses (5000 of all seven joints within their limits, 5000 of the
    task's S0, S1, E1 with the others at 0): ``collides`` is the MJX env's verdict on
    each. The poses are float32, as the env holds them; a disagreement could come only
    from float32 rounding in MJX, within micrometres of contact."""
    from envs.baxter_reach import BaxterReach

    env = BaxterReach(collision=collision)
    bp = _module_for(collision)
    low, high = np.asarray(env.joint_low, np.float64), np.asarray(env.joint_high, np.float64)
    poses = np.random.default_rng(7).uniform(low, high, (10_000, 7)).astype(np.float32)
    poses[5000:, [2, 4, 5, 6]] = 0.0
    want = _mjx_collides(env, poses)
    gap = bp["clearance"](poses.astype(np.float64))
    got = bp["collides"](poses.astype(np.float64))
    np.testing.assert_array_equal(got, gap < 0)
    differ = np.flatnonzero(got != want)
    print(f"\n{collision}: collides agrees with the MJX env on {10_000 - differ.size} of 10,000 poses "
          f"({int(want[:5000].sum())} + {int(want[5000:].sum())} collide); least |gap| {np.abs(gap).min():.2e} m")
    assert np.all(np.abs(gap[differ]) < 1e-5) and differ.size <= 2, (differ, gap[differ])
    assert 400 < want[:5000].sum() < 4000 and 400 < want[5000:].sum() < 4000  # both verdicts are common
    assert not bp["collides"](bp["START_JOINTS"]) and bp["collides"](poses[want][0].astype(np.float64)) is True


def test_files_a_user_reads_name_the_seed_by_its_id(run_dir, exported):
    """Seed ids 3 and 4 (train.seed=3): metrics.csv, greedy.csv, the export's README and
    policy.json say 4 for the exported seed, not its position 1."""
    import csv
    import json

    out, _ = exported
    for name in ("metrics.csv", "greedy.csv"):
        with open(os.path.join(run_dir, name)) as fh:
            assert {int(row["seed"]) for row in csv.DictReader(fh)} == {3, 4}, name
    assert open(os.path.join(out, "README.md")).read().startswith("# Exported policy: apf_ddpg, seed 4\n")
    with open(os.path.join(out, "policy.json")) as fh:
        assert json.load(fh)["seed"] == 4


def test_the_export_holds_the_tasks_start_joints(run_dir, exported):
    """START_JOINTS, in baxter_policy.py and policy.json, is the pose the env resets to
    (all seven joints at 0, docs/task.md), where the exported FK gives the JAX episode's
    first tip."""
    import json

    from envs.baxter_reach import BaxterReach

    out, bp = exported
    reset = np.asarray(BaxterReach().reset(jax.random.key(0)).data.qpos, np.float64)
    np.testing.assert_array_equal(bp.START_JOINTS, np.zeros(7))
    np.testing.assert_array_equal(bp.START_JOINTS, reset)
    with open(os.path.join(out, "policy.json")) as fh:
        assert json.load(fh)["START_JOINTS"] == [0.0] * 7
    eps = rollout.greedy_episodes(rollout.run_config(run_dir), policy.load(run_dir, "apf_ddpg", 4), 1)
    np.testing.assert_allclose(bp.tip_position(bp.START_JOINTS), eps["tip"][0, 0], atol=1e-5)


def test_export_readme_says_how_the_arm_moved_in_training():
    env = {"observation": "authors_code", "goal": "box", "step_mode": "dynamic", "collision_check": "final_pose"}
    text = export.readme({"episodes_done": 5, "env": env}, "apf_ddpg", 0, "/runs/a")
    assert "step mode `dynamic`" in text and "collision check `final_pose`" in text and "0.35 s" in text
    assert "sets the joints exactly" not in text
    older = {k: v for k, v in env.items() if k != "collision_check"}  # an actors file without the key
    assert "collision check `every_substep`" in export.readme({"episodes_done": 5, "env": older}, "ddpg", 0, "/r")
    kinematic = dict(env, step_mode="kinematic")
    text = export.readme({"episodes_done": 5, "env": kinematic}, "ddpg", 0, "/r")
    assert "sets the joints exactly" in text and "collision check" not in text


def test_numpy_policy_reproduces_the_jax_tip_path(run_dir, exported):
    _, bp = exported
    cfg = rollout.run_config(run_dir)
    actor = policy.load(run_dir, "apf_ddpg", 4)
    eps = rollout.greedy_episodes(cfg, actor, 1)
    n = int(eps["length"][0])
    assert n >= 1
    q = np.zeros(7)
    np.testing.assert_allclose(bp.tip_position(q), eps["tip"][0, 0], atol=1e-4)
    for t in range(n):
        action = bp.act(bp.observation(q))
        q = bp.joint_targets(q, action)
        np.testing.assert_allclose(q, eps["qpos"][0, t + 1], atol=1e-4, err_msg=f"step {t}")
        np.testing.assert_allclose(bp.tip_position(q), eps["tip"][0, t + 1], atol=1e-4, err_msg=f"step {t}")
    # the Δq rule by hand: π/16 per unit, clipped actions, joint limits
    q0 = np.zeros(7)
    np.testing.assert_allclose(bp.joint_targets(q0, [0.5, -2.0, 1.0])[[0, 1, 3]], [np.pi / 32, -np.pi / 16, np.pi / 16])
    np.testing.assert_allclose(bp.joint_targets(np.full(7, 1.7), [1, 1, 1])[[0, 1, 3]], [bp.JOINT_HIGH[0], 1.047, 1.7 + np.pi / 16])


def _gl_available() -> str | None:
    try:
        from apfjax.policies import render

        import mujoco

        render.make_renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 16, 16).close()
    except Exception as err:
        return str(err).splitlines()[0]
    return None


def test_render_draws_the_scene_and_writes_a_clip(run_dir, tmp_path):
    why = _gl_available()
    if why:
        pytest.skip(f"no OpenGL backend for mujoco.Renderer: {why}")
    from PIL import Image

    from apfjax.policies import render

    cfg = rollout.run_config(run_dir)
    eps = rollout.greedy_episodes(cfg, policy.load(run_dir, "ddpg", 3), 1)
    frames = render.frames(cfg, eps, 64, 48, max_frames=3)
    assert len(frames) == 3 and frames[0].shape == (48, 64, 3) and frames[0].dtype == np.uint8
    assert frames[0].std() > 5  # a scene, not a blank buffer
    assert not np.array_equal(frames[0][:8], frames[0][-8:])  # the text bar differs from the floor
    gif = render.write_clip(frames, str(tmp_path / "clip.gif"))
    with Image.open(gif) as im:
        assert im.n_frames == 3 and im.size == (64, 48)
    if render.video_encoder_available():
        mp4 = render.write_clip(frames, str(tmp_path / "clip.mp4"))
        assert mp4.endswith(".mp4") and os.path.getsize(mp4) > 0


def _cli(*args, cwd=ROOT):
    env = dict(os.environ, PYTHONPATH=ROOT)
    return subprocess.run([sys.executable, os.path.join(ROOT, "run.py"), *args], cwd=cwd, capture_output=True,
                          text=True, timeout=300, env=env)


def test_cli_user_errors_are_one_line_with_status_2(run_dir, tmp_path):
    res = _cli("export", str(tmp_path / "nothing"), "--out", str(tmp_path / "x"))
    assert res.returncode == 2 and "actors.npz not found" in res.stderr and "Traceback" not in res.stderr
    res = _cli("render", run_dir, "--agent", "sac")
    assert res.returncode == 2 and "allowed: ['ddpg', 'apf_ddpg']" in res.stderr and "Traceback" not in res.stderr
    res = _cli("render", run_dir, "--out", str(tmp_path / "a.avi"))
    assert res.returncode == 2 and ".mp4 and .gif" in res.stderr
    res = _cli("export", run_dir, "--seed", "1", "--out", str(tmp_path / "y"))  # a position, not an id
    assert res.returncode == 2 and "--seed 1 is not a seed of this run; allowed: 3..4" in res.stderr
    assert "Traceback" not in res.stderr and not os.path.exists(tmp_path / "y")


def test_render_refuses_an_unwritable_out_before_loading_anything(run_dir, tmp_path):
    """With MUJOCO_GL set to nonsense, importing mujoco (the renderer) fails: the path's
    one-line refusal shows that --out is checked before any of it."""
    (tmp_path / "a_file").write_text("")
    env = dict(os.environ, PYTHONPATH=ROOT, MUJOCO_GL="no_such_backend")
    for out, why in [(tmp_path / "a_file" / "clip.mp4", "is a file, not a directory"),
                     (tmp_path / "a_dir.mp4", "a directory")]:
        if why == "a directory":
            out.mkdir()
        res = subprocess.run([sys.executable, os.path.join(ROOT, "run.py"), "render", run_dir, "--out", str(out)],
                             cwd=ROOT, capture_output=True, text=True, timeout=300, env=env)
        assert res.returncode == 2, res.stderr[-1500:]
        assert res.stderr.splitlines() == [f"error: --out {out}: " + (f"{tmp_path / 'a_file'} " if "file" in why else "")
                                           + f"{why}; allowed: a file path in a directory you can write to "
                                           "(made if missing)"], res.stderr


def test_mp4_clips_are_encoded_without_jaxs_fork_warning(tmp_path):
    """JAX warns when the process forks with Python fork hooks running; encoding an MP4
    after JAX started must not (a fresh interpreter, with warnings shown)."""
    from apfjax.policies import render

    if not render.video_encoder_available():
        pytest.skip("no video encoder (pip install 'apfjax[render]')")
    import imageio_ffmpeg

    clip = tmp_path / "clip.mp4"
    code = ("import numpy as np, apfjax, jax.numpy as jnp; jnp.ones(3).block_until_ready(); "
            "from apfjax.policies import render; "
            f"render.write_clip([np.full((48, 64, 3), 30 * i, np.uint8) for i in range(6)], {str(clip)!r})")
    res = subprocess.run([sys.executable, "-W", "always", "-c", code], cwd=ROOT, capture_output=True, text=True,
                         timeout=300, env=dict(os.environ, PYTHONPATH=ROOT))
    assert res.returncode == 0, res.stderr[-1500:]
    assert "fork" not in res.stderr, res.stderr
    assert imageio_ffmpeg.count_frames_and_secs(str(clip))[0] == 6


def test_only_the_peer_extra_pulls_torch_and_the_readme_says_how_much():
    """No extra but [peer] requires torch, directly or through what it requires (followed
    through the installed distributions' metadata); the README's lines on [peer] give
    its size."""
    import importlib.metadata as md
    import re
    import tomllib

    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as fh:
        extras = tomllib.load(fh)["project"]["optional-dependencies"]

    def name(requirement: str) -> str:
        return re.split(r"[\s<>=!~;\[(]", requirement, maxsplit=1)[0].lower().replace("_", "-")

    def pulls_torch(requirements, seen) -> bool:
        for req in requirements:
            if ";" in req and "extra ==" in req:
                continue  # a dependency's own optional extra
            dist = name(req)
            if dist == "torch":
                return True
            if dist in seen:
                continue
            seen.add(dist)
            try:
                deeper = md.requires(dist) or []
            except md.PackageNotFoundError:
                continue
            if pulls_torch(deeper, seen):
                return True
        return False

    assert "stable-baselines3" in map(name, extras["peer"])
    for extra, requirements in extras.items():
        if extra != "peer":
            assert not pulls_torch(requirements, set()), extra
    with open(os.path.join(ROOT, "README.md")) as fh:
        peer_lines = [line for line in fh if "`[peer]`" in line]
    assert peer_lines and all(re.search(r"about \d+ GB", line) for line in peer_lines), peer_lines


def test_command_txt_says_when_the_command_started(tmp_path):
    """``started:`` is the command's launch (the CLI marks it; here the mark is the epoch),
    not the time of the first checkpoint, when command.txt is written."""
    from apfjax.host import provenance

    provenance.mark_launch(0.0)
    try:
        runner.train(config.load(SMOKE, {"train.episodes": 10, "train.seed": 3}), str(tmp_path / "run"),
                     progress=False, argv=["run.py", "--out", "run"])
    finally:
        provenance.mark_launch(None)
    text = (tmp_path / "run" / "command.txt").read_text()
    assert "\nstarted: 1970-01-01T00:00:00Z\n" in text, text


def test_report_clips_and_render_into_the_run_are_recorded_in_command_txt(run_dir, tmp_path, capsys):
    from apfjax.cli import main

    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    before = (run / "command.txt").read_text().count("command: ")
    commands = [["report", str(run)], ["report", str(run), "--clips"], ["render", str(run)]]
    if _gl_available():
        commands.pop()  # render needs OpenGL; report --clips goes on without its clips
    t0 = time.time()
    for argv in commands:
        assert main(argv) == 0, capsys.readouterr()
    blocks = (run / "command.txt").read_text().split("\n\n")[-len(commands):]
    assert (run / "command.txt").read_text().count("command: ") == before + len(commands)
    for argv, block in zip(commands, blocks):
        line, started = block.splitlines()[:2]
        assert line.endswith(" ".join(argv)), (line, argv)
        stamp = calendar.timegm(time.strptime(started, "started: %Y-%m-%dT%H:%M:%SZ"))
        assert t0 - 1 <= stamp <= time.time(), (started, t0)


def test_export_onto_an_export_is_refused_unless_forced(run_dir, exported, tmp_path, capsys):
    from apfjax.cli import main

    out = tmp_path / "policy"
    shutil.copytree(exported[0], out)
    before = {n: (out / n).read_bytes() for n in export.FILES}
    (out / export.WEIGHTS).write_bytes(b"older")
    assert main(["export", run_dir, "--seed", "3", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"error: --out {out} already holds actor.npz, baxter_policy.py, README.md, policy.json "
                   "(an export); allowed: another directory, or --force to overwrite them"), err
    assert (out / export.WEIGHTS).read_bytes() == b"older"
    assert main(["export", run_dir, "--seed", "4", "--agent", "apf_ddpg", "--out", str(out), "--force"]) == 0
    assert {n: (out / n).read_bytes() for n in export.FILES} == before  # the same export again


def test_render_onto_an_existing_file_is_refused_unless_forced(run_dir, tmp_path, capsys, monkeypatch):
    """As export --out: an existing clip file is refused in one line before any work
    (nothing rendered, the file unchanged); without a video encoder the file checked
    is the GIF written in place of the .mp4 asked for."""
    from apfjax.cli import main
    from apfjax.policies import clip_files

    clip, mp4 = tmp_path / "clip.gif", tmp_path / "clip.mp4"
    clip.write_bytes(b"older")
    assert main(["render", run_dir, "--out", str(clip)]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"error: --out {clip} already exists; allowed: another file, or --force to overwrite it"]
    monkeypatch.setattr(clip_files, "video_encoder_available", lambda: False)
    assert main(["render", run_dir, "--out", str(mp4)]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"error: --out {mp4}: {clip} (without a video encoder the clip is a GIF) already exists; allowed: another "
        "file, or --force to overwrite it"]
    assert clip.read_bytes() == b"older" and not mp4.exists()
    monkeypatch.undo()
    if clip_files.video_encoder_available():  # with an encoder the .mp4 itself is written, so no refusal
        assert clip_files.clip_path(str(mp4)) == str(mp4)
    why = _gl_available()
    if why:
        pytest.skip(f"--force renders, which needs an OpenGL backend for mujoco.Renderer: {why}")
    assert main(["render", run_dir, "--out", str(clip), "--force", "--seed", "4"]) == 0
    assert clip.read_bytes()[:6] == b"GIF89a"


def test_an_unknown_command_lists_the_commands(capsys):
    from apfjax.cli import COMMANDS, main

    assert main(["foo"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("error: 'foo' is not a command; allowed: " + ", ".join(COMMANDS)
                   + " (without one, train: python run.py --help)"), err
    assert list(COMMANDS) == ["train", "report", "sweep", "render", "export", "evaluate", "config"]


def test_config_list_says_what_ttest_on_compares():
    row = [r for r in config_reference.fields() if r["key"] == "report.ttest_on"][0]["meaning"]
    for needle in ("seed-averaged per-episode env return", "report.smooth_window", "trailing mean",
                   "not a test of the study"):
        assert needle in row, (needle, row)


def test_config_list_names_every_field_with_its_default():
    res = _cli("config", "--list", cwd="/")
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    for section, cls in config.SECTIONS.items():
        for f in dataclasses.fields(cls):
            key = f"{section}.{f.name}"
            row = [line for line in lines if line.startswith(f"| {key} |")]
            assert len(row) == 1, key
            cells = [c.strip() for c in row[0].strip("|").split("|")]
            assert cells[1] == str(f.type).replace(" | ", " or ") or cells[1] == getattr(f.type, "__name__", "")
            assert cells[2] == config_reference._default_text(f.default), key
            assert cells[4], f"{key} has no meaning line: add doc= to its setting"
            if f.metadata.get("choices"):
                assert cells[3] == ", ".join(map(str, f.metadata["choices"])), key
    n_fields = sum(len(dataclasses.fields(c)) for c in config.SECTIONS.values())
    assert len(lines) == n_fields + 2


def test_shipped_configs_are_found_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert presets.default_config() == os.path.join(ROOT, "configs", "paper.yaml")
    for name in ("configs/smoke.yaml", "smoke.yaml", "smoke"):
        assert presets.find_config(name) == os.path.join(ROOT, "configs", "smoke.yaml")
    assert config.load(presets.find_config("configs/sweeps/../smoke.yaml")).preset == "smoke"
    (tmp_path / "mine.yaml").write_text("preset: mine\n")
    assert presets.find_config("mine.yaml") == "mine.yaml"  # an existing path wins
    # an installed package: no checkout configs/, the copy inside the package
    inside = tmp_path / "site" / "apfjax" / "configs"
    inside.mkdir(parents=True)
    (inside / "paper.yaml").write_text("preset: paper\n")
    monkeypatch.setattr(presets, "_CHECKOUT", str(tmp_path / "site" / "configs"))
    monkeypatch.setattr(presets, "_INSTALLED", str(inside))
    assert presets.default_config() == str(inside / "paper.yaml")


def test_extends_takes_a_path_next_to_the_file_then_a_shipped_preset(tmp_path, monkeypatch):
    """``extends: smoke.yaml`` in a user's file: the shipped preset (from any working
    directory); a file of that name next to it wins; neither is one line naming both."""
    monkeypatch.chdir(tmp_path)
    mine = tmp_path / "mine.yaml"
    smoke = config.load(SMOKE)
    for name in ("smoke.yaml", "smoke", "configs/smoke.yaml"):
        mine.write_text(f"extends: {name}\nagent:\n  tau: 0.01\n")
        assert config.load(str(mine)) == smoke.replace(**{"agent.tau": 0.01}), name
    (tmp_path / "smoke.yaml").write_text(f"extends: {SMOKE}\ntrain:\n  seeds: 3\n")  # beside it: this one
    mine.write_text("extends: smoke.yaml\n")
    assert config.load(str(mine)) == smoke.replace(**{"train.seeds": 3})
    mine.write_text("extends: nowhere.yaml\n")
    with pytest.raises(config.ConfigError, match=r"extends: nowhere.yaml is neither a file next to it nor a shipped "
                                                 r"preset"):
        config.load(str(mine))


def test_wheel_build_puts_the_configs_inside_the_package(tmp_path):
    """setup.py's build_py copies configs/ (sweeps included) into apfjax/configs."""
    res = subprocess.run([sys.executable, "setup.py", "-q", "build_py", "--build-lib", str(tmp_path)], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    want = sorted(os.path.relpath(os.path.join(d, n), os.path.join(ROOT, "configs"))
                  for d, _, names in os.walk(os.path.join(ROOT, "configs")) for n in names if n.endswith(".yaml"))
    got = sorted(os.path.relpath(os.path.join(d, n), tmp_path / "apfjax" / "configs")
                 for d, _, names in os.walk(tmp_path / "apfjax" / "configs") for n in names)
    assert got == want and "sweeps/step_mode.yaml" in got
    assert (tmp_path / "apfjax" / "config" / "presets.py").exists() and (tmp_path / "envs" / "assets" / "baxter.xml").exists()


def test_report_clips_best_and_worst_seed_of_each_agent(run_dir, tmp_path, capsys):
    """report --clips: a clip of the best and the worst seed (by id) of each agent; a
    later rewrite of report.md (a resume of the finished run, report, report --clips
    again) keeps one Clips section listing the clips on disk."""
    import shutil

    from apfjax import cli, run_files
    from apfjax.analysis import clips
    from apfjax.analysis.report import write_report

    why = _gl_available()
    if why:
        pytest.skip(f"no OpenGL backend for mujoco.Renderer: {why}")
    from apfjax.policies import render

    work = tmp_path / "run"
    shutil.copytree(run_dir, work, ignore=shutil.ignore_patterns("checkpoints"))
    write_report(str(work))
    record = render.report_clips(str(work), 32, 24)
    clips.add_to_report(str(work), record)
    paths = [work / c["file"] for c in record["clips"]]
    returns = run_files.read_metrics(str(work))["env_return"][..., -5:].mean(-1)  # smoke: last_window 5
    assert len(paths) == 4 and all(os.path.getsize(p) > 0 for p in paths)
    md = (work / "report.md").read_text()
    for a, agent in enumerate(["ddpg", "apf_ddpg"]):
        assert f"{agent} best seed {3 + int(np.argmax(returns[a]))} " in md  # seed ids 3, 4
        assert f"{agent} worst seed {3 + int(np.argmin(returns[a]))} " in md
    assert "of the policies after 10 training episodes" in md
    write_report(str(work))  # what a resume of the finished run, or `report`, does
    assert (work / "report.md").read_text() == md
    os.remove(paths[0])
    write_report(str(work))
    again = (work / "report.md").read_text()
    assert again.count("## Clips") == 1 and paths[0].name not in again and f"]({paths[1].name})" in again
    # without an actors file the report still comes out, with one line about the clips
    os.remove(work / "actors.npz")
    assert cli.main(["report", str(work), "--clips"]) == 0
    out = capsys.readouterr().out
    assert [line for line in out.splitlines() if line.startswith("clips skipped: ")], out
    assert (work / "report.md").read_text() == again


def test_an_actors_file_of_format_1_reads_or_is_refused_in_one_line(run_dir, tmp_path):
    """Format 1 (no ``greedy`` key, fewer env fields, seeds keyed by position, no
    ``seed_ids``) reads where its actors are in the greedy form, its seed ids from the
    run's config.yaml; an actor of another width (a Gaussian actor's mean and log σ) is
    refused."""
    import json
    import shutil

    old = tmp_path / "old"
    shutil.copytree(run_dir, old, ignore=shutil.ignore_patterns("checkpoints"))
    with np.load(old / policy.FILE, allow_pickle=False) as npz:
        meta = json.loads(str(npz["meta"]))
        by_id = {k: npz[k] for k in npz.files if k != "meta"}
    position = {str(i): str(p) for p, i in enumerate(meta["seed_ids"])}
    arrays = {"/".join([a, position[s], *rest]): v for (a, s, *rest), v in ((k.split("/"), v) for k, v in by_id.items())}
    meta = {k: v for k, v in meta.items() if k not in ("greedy", "seed_ids")}
    meta["format"] = 1
    meta["env"] = {k: meta["env"][k] for k in ("step_mode", "goal", "observation", "collision", "max_steps",
                                               "time_limit_quirk")}
    np.savez(old / policy.FILE, meta=np.asarray(json.dumps(meta)), **arrays)
    got, want = policy.load(str(old), "ddpg", 4), policy.load(run_dir, "ddpg", 4)
    assert got.meta["seed_ids"] == [3, 4] and got.seed == 4
    for a, b in zip(policy.layers(got.params), policy.layers(want.params)):
        np.testing.assert_array_equal(a, b)
    assert policy.env_options(got.meta) == config.load(SMOKE).env
    meta["algorithm"] = "sac"
    wide = {k: (np.concatenate([v, v], axis=-1) if k.endswith("Affine_2/w") else v) for k, v in arrays.items()}
    np.savez(old / policy.FILE, meta=np.asarray(json.dumps(meta)), **wide)
    with pytest.raises(policy.PolicyFileError, match=r"'sac' run \(format 1\): its actor has 6 outputs; allowed: "
                                                      r"a greedy actor with 3"):
        policy.load(str(old))
    res = _cli("export", str(old), "--out", str(tmp_path / "exp"))
    assert res.returncode == 2 and "its actor has 6 outputs" in res.stderr and "Traceback" not in res.stderr
    meta["format"] = 4
    np.savez(old / policy.FILE, meta=np.asarray(json.dumps(meta)), **arrays)
    with pytest.raises(policy.PolicyFileError, match=r"format 4; allowed: \[1, 2, 3\]"):
        policy.load(str(old))
