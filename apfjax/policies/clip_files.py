"""Which file a clip goes to: an MP4 where a video encoder is installed (imageio and
imageio-ffmpeg, the ``render`` extra), else a GIF of the same name. No mujoco here, so
the command line can check the file before the renderer loads."""

from __future__ import annotations

import os


def video_encoder_available() -> bool:
    try:
        import imageio_ffmpeg

        imageio_ffmpeg.get_ffmpeg_exe()
        import imageio.v2  # noqa: F401
    except Exception:
        return False
    return True


def clip_path(path: str) -> str:
    """The file a clip asked for at ``path`` is written to: ``path`` itself when it ends
    in .mp4 and an encoder is installed, else the same name ending in .gif."""
    root, ext = os.path.splitext(path)
    return path if ext.lower() == ".mp4" and video_encoder_available() else root + ".gif"
