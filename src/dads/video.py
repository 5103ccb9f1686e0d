"""MP4 videos of rollouts. MuJoCo renders offscreen (``MUJOCO_GL=egl`` by default, set in
``dads.envs``, which works headless with Mesa's EGL on a CPU; ``MUJOCO_GL=osmesa`` is the
fallback); the point-mass draws its own frames. Encoding uses imageio with the ffmpeg binary
shipped by imageio-ffmpeg."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_mp4(frames: list[np.ndarray], path: Path, fps: int = 20) -> Path:
    """Encode RGB frames (H, W, 3) uint8 as H.264 MP4."""
    import imageio.v2 as imageio

    if not frames:
        raise ValueError("no frames to write")
    path = Path(path)
    with imageio.get_writer(path, fps=fps, codec="libx264", macro_block_size=1,
                            ffmpeg_log_level="error") as w:  # fmt: skip
        for f in frames:
            w.append_data(np.asarray(f, np.uint8))
    return path
