"""Videos of a trained policy with MuJoCo's own renderer (``mujoco.Renderer``).

Headless machines need an offscreen OpenGL: ``MUJOCO_GL=egl`` (set here by default;
``osmesa`` is the software fallback where its library is installed). The variable is
read when mujoco is first imported, so import this module before anything that
imports mujoco, or set ``MUJOCO_GL`` in the environment.

A frame shows the arm, the obstacles, the goal sphere (radius = the success radius,
0.1 m), the tip's path so far, and a text line: step, distance to the goal, reward.
Clips are MP4 (imageio + imageio-ffmpeg, the ``render`` extra) or, without a video
encoder, GIF (Pillow).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from apfjax.policies.clip_files import clip_path, video_encoder_available  # noqa: E402,F401 (part of this API)

WIDTH, HEIGHT = 640, 480  # the MJCF's offscreen buffer (visual/global offwidth, offheight)
FPS = 10
_NO_PREEXEC = "IMAGEIO_FFMPEG_NO_PREVENT_SIGINT"  # imageio-ffmpeg's switch (see write_clip)


class RenderUnavailable(RuntimeError):
    """No OpenGL context could be made (no EGL / OSMesa), so nothing can be drawn."""


def make_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as err:  # mujoco raises FatalError / RuntimeError / ImportError by backend
        raise RenderUnavailable(
            f"no OpenGL renderer (MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}): {str(err).splitlines()[0]}"
        ) from None


def camera_for(model: mujoco.MjModel, data: mujoco.MjData, goal_world: np.ndarray) -> mujoco.MjvCamera:
    """A free camera in front of the robot's right side that frames the right arm's
    reach (about 1.2 m around the shoulder) and the goal."""
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    shoulder = data.site_xpos[model.site("origin").id]
    cam.lookat[:] = 0.5 * (shoulder + goal_world) + np.array([0.0, 0.0, -0.15])
    cam.distance = 3.3
    cam.azimuth = 150.0
    cam.elevation = -20.0
    return cam


def _add_geom(scene: mujoco.MjvScene, kind, size, pos, rgba) -> mujoco.MjvGeom | None:
    if scene.ngeom >= scene.maxgeom:
        return None
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, kind, np.asarray(size, np.float64), np.asarray(pos, np.float64),
                        np.eye(3).ravel(), np.asarray(rgba, np.float32))
    scene.ngeom += 1
    return g


def _overlay(frame: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw, ImageFont

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img)
    size = max(8, frame.shape[0] // 24)
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        font = ImageFont.load_default()
    box = draw.textbbox((4, 4), text, font=font)
    draw.rectangle((box[0] - 2, box[1] - 2, box[2] + 2, box[3] + 2), fill=(0, 0, 0))
    draw.text((4, 4), text, fill=(255, 255, 255), font=font)
    return np.asarray(img)


def frames(cfg, episodes: dict, width: int = WIDTH, height: int = HEIGHT, max_frames: int | None = None,
           title: str = "") -> list[np.ndarray]:
    """RGB frames (height, width, 3) uint8 of the episodes from ``rollout.greedy_episodes``:
    frame t shows the pose after t steps, for t = 0..length, episode after episode."""
    from envs.baxter_reach import SUCCESS_RADIUS, load_model

    model = load_model(cfg.env.collision, "kinematic")
    data = mujoco.MjData(model)
    renderer = make_renderer(model, width, height)
    origin = model.site("origin").id
    mujoco.mj_kinematics(model, data)
    origin_pos, origin_rot = data.site_xpos[origin].copy(), data.site_xmat[origin].reshape(3, 3).copy()
    option = mujoco.MjvOption()
    option.geomgroup[2] = 0  # the MJCF's goal cube: the success sphere is drawn instead
    out = []
    try:
        for k in range(len(episodes["length"])):
            goal_world = episodes["goal"][k] @ origin_rot.T + origin_pos
            tips_world = episodes["tip"][k] @ origin_rot.T + origin_pos
            data.mocap_pos[0] = goal_world
            cam = camera_for(model, data, goal_world)
            n = int(episodes["length"][k])
            for t in range(n + 1):
                data.qpos[:] = episodes["qpos"][k, t]
                mujoco.mj_kinematics(model, data)
                renderer.update_scene(data, camera=cam, scene_option=option)
                scene = renderer.scene
                _add_geom(scene, mujoco.mjtGeom.mjGEOM_SPHERE, [SUCCESS_RADIUS] * 3, goal_world, [0.1, 0.8, 0.2, 0.35])
                for a, b in zip(tips_world[:t], tips_world[1:t + 1]):
                    g = _add_geom(scene, mujoco.mjtGeom.mjGEOM_CAPSULE, [0.01] * 3, a, [1.0, 0.85, 0.1, 1.0])
                    if g is not None:
                        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.008, a.astype(np.float64),
                                             b.astype(np.float64))
                text = (f"{title}ep {k} step {t}/{n}  d={episodes['distance'][k, t]:.3f} m  "
                        f"r={episodes['reward'][k, t]:+.1f}")
                out.append(_overlay(renderer.render().copy(), text))
                if max_frames is not None and len(out) >= max_frames:
                    return out
    finally:
        renderer.close()
    return out


def write_clip(frames_: list[np.ndarray], path: str, fps: int = FPS) -> str:
    """Write MP4 if ``path`` ends in .mp4 and an encoder is present, else a GIF next
    to it (same name, .gif): the file ``clip_path(path)`` names. Returns its path."""
    target = clip_path(path)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    if os.path.splitext(target)[1].lower() == ".mp4":
        import imageio.v2 as imageio

        # imageio-ffmpeg starts ffmpeg in its own process group through a Python
        # preexec_fn, which makes subprocess run the interpreter's fork hooks, and JAX's
        # warns of a deadlock. Without it ffmpeg starts by a plain fork-exec (no Python
        # in the child), sharing our process group: a Ctrl-C stops it too.
        previous = os.environ.get(_NO_PREEXEC)
        os.environ[_NO_PREEXEC] = "1"
        try:
            # macro_block_size=1: keep odd sizes as they are instead of resizing them
            imageio.mimwrite(path, frames_, fps=fps, macro_block_size=1, codec="libx264", pixelformat="yuv420p"
                             if all(s % 2 == 0 for s in frames_[0].shape[:2]) else "yuv444p")
        finally:
            if previous is None:
                os.environ.pop(_NO_PREEXEC, None)
            else:
                os.environ[_NO_PREEXEC] = previous
        return path
    from PIL import Image

    images = [Image.fromarray(f) for f in frames_]
    images[0].save(target, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return target


def default_path(run_dir: str, agent: str, seed_id: int, tag: str = "") -> str:
    """Where ``render`` writes without ``--out``: RUN_DIR/render_AGENT_seedID[TAG].mp4."""
    from apfjax import run_files

    return run_files.render_path(run_dir, agent, seed_id, tag)


def render_run(run_dir: str, agent: str | None = None, seed: int | None = None, episodes: int = 1,
               out: str | None = None, width: int = WIDTH, height: int = HEIGHT,
               max_frames: int | None = None, load=None, tag: str = "") -> tuple[str, dict]:
    """Greedy episodes of one run of ``run_dir`` (``agent``, seed id ``seed``; defaults
    as ``actors.load``) as a clip; returns (path, episodes). ``load(run_dir, agent,
    seed)``: where the actor comes from (default: the run's final actors,
    ``actors.load``); ``tag`` ends the default file name."""
    from apfjax.policies import actors as policy, rollout

    actor = (load or policy.load)(run_dir, agent, seed)
    cfg = rollout.run_config(run_dir)
    eps = rollout.greedy_episodes(cfg, actor, episodes)
    out = out or default_path(run_dir, actor.agent, actor.seed, tag)
    clip = frames(cfg, eps, width, height, max_frames, title=f"{actor.agent} seed {actor.seed}  ")
    return write_clip(clip, out), eps


def report_clips(run_dir: str, width: int = 320, height: int = 240, last_window: int | None = None) -> dict:
    """One greedy episode of the best and the worst seed of each agent (by the mean
    env return over the last ``report.last_window`` episodes) as clips beside the
    report's figures. Returns their record for ``analysis.clips`` (which writes
    clips.json and the report's Clips section): the window, the policies' training
    episodes and per clip agent, which, seed id, score, greedy return, length, file."""
    from apfjax import run_files, seeds
    from apfjax.policies import actors as policy, rollout

    cfg = rollout.run_config(run_dir)
    meta = policy.read_meta(run_dir)
    metrics = run_files.read_metrics(run_dir)
    returns = metrics["env_return"]  # (agents, seeds, episodes)
    ids = seeds.of_metrics(metrics, seeds.of_config(cfg), returns.shape[1])
    window = min(last_window or cfg.report.last_window, returns.shape[-1])
    score = returns[..., -window:].mean(-1)
    picks = []
    for a, agent in enumerate(meta["agents"]):
        best, worst = int(np.argmax(score[a])), int(np.argmin(score[a]))
        picks += [(agent, "best", ids[best], score[a, best]), (agent, "worst", ids[worst], score[a, worst])]
    # one actor per call: the same compiled rollout as ``render`` (and any seed count)
    episodes = [rollout.greedy_episodes(cfg, policy.load(run_dir, agent, seed), 1) for agent, _, seed, _ in picks]
    clips = []
    for (agent, which, seed, s), eps in zip(picks, episodes):
        clip = frames(cfg, eps, width, height, title=f"{agent} s{seed}  ")
        path = write_clip(clip, run_files.clip_path(run_dir, agent, which))
        clips.append({"agent": agent, "which": which, "seed": int(seed), "score": float(s),
                      "return": float(eps["env_return"][0]), "length": int(eps["length"][0]),
                      "file": os.path.basename(path)})
    return {"window": int(window), "episodes_done": int(meta["episodes_done"]), "clips": clips}
