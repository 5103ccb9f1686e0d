"""MP4 videos of rollouts: frames, a top view beside them, and an encoder that does not fork.

MuJoCo renders offscreen (``MUJOCO_GL=egl`` by default, set in ``dads.envs``, which works
headless with Mesa's EGL on a CPU; ``MUJOCO_GL=osmesa`` is the fallback); ``dads.envs.render_frame``
makes the camera follow the agent and draws the goal. ``TopView`` draws the arena from above
(goal, path so far, current position, current skill) with numpy and Pillow; ``compose`` puts it
beside each frame.

Encoding pipes raw RGB frames into the ffmpeg binary of imageio-ffmpeg, started with
``subprocess.Popen`` without ``preexec_fn``, so Python starts it with vfork/posix_spawn + exec and
never runs ``os.fork``'s handlers. (imageio's writer passes ``preexec_fn=os.setpgrp``, which
makes Python fork the whole process: JAX warns "os.fork() was called ... will likely lead to a
deadlock" on every video.)
"""

from __future__ import annotations

import subprocess
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dads.safe_io import temporary_path

GOAL_RGB = (30, 170, 60)
PATH_RGB = (40, 90, 200)
AGENT_RGB = (200, 30, 30)


def _font(size: int):
    from PIL import ImageFont

    return ImageFont.load_default(size=size)


class TopView:
    """A square top view of the plane over ``extent`` = (x0, x1, y0, y1) metres (x right, y up),
    ``size`` pixels a side, with a faint grid every ``grid`` metres and, with ``border``, the
    extent's edge drawn as the arena's wall."""

    def __init__(self, size: int, extent: Sequence[float], border: bool = False, grid: float = 5.0):
        self.size = int(size)
        x0, x1, y0, y1 = map(float, extent)
        span = max(x1 - x0, y1 - y0)
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        pad = 0.04 * span  # the wall's own width inside the picture
        self.x0, self.y0, self.span = cx - span / 2 - pad, cy - span / 2 - pad, span + 2 * pad
        self.extent = (x0, x1, y0, y1)
        self.border, self.grid = border, grid
        self._background = self._draw_background()

    def px(self, xy) -> np.ndarray:
        """World (..., 2) -> pixel (..., 2) (column, row)."""
        xy = np.asarray(xy, np.float64)
        scale = (self.size - 1) / self.span
        col = (xy[..., 0] - self.x0) * scale
        row = (self.size - 1) - (xy[..., 1] - self.y0) * scale
        return np.stack([col, row], -1)

    def metres(self, m: float) -> float:
        return m * (self.size - 1) / self.span

    def _draw_background(self):
        from PIL import Image, ImageDraw

        img = Image.new("RGB", (self.size, self.size), (236, 236, 236))
        d = ImageDraw.Draw(img)
        if self.grid > 0:
            lo_x, lo_y = self.x0, self.y0
            for v in np.arange(np.ceil(lo_x / self.grid) * self.grid, lo_x + self.span, self.grid):
                c = self.px([v, 0])[0]
                d.line([(c, 0), (c, self.size)], fill=(200, 200, 200) if v else (170, 170, 170))
            for v in np.arange(np.ceil(lo_y / self.grid) * self.grid, lo_y + self.span, self.grid):
                r = self.px([0, v])[1]
                d.line([(0, r), (self.size, r)], fill=(200, 200, 200) if v else (170, 170, 170))
        if self.border:
            x0, x1, y0, y1 = self.extent
            (c0, r1), (c1, r0) = self.px([x0, y0]), self.px([x1, y1])
            d.rectangle([c0, r0, c1, r1], outline=(60, 60, 60), width=max(2, self.size // 100))
        return img

    def draw(self, trail, goal=None, reach: float | None = None, heading: float | None = None,
             label: str | None = None) -> np.ndarray:  # fmt: skip
        """The view with the ``trail`` (k, 2) of positions so far (its last one the agent's), the
        ``goal`` with a ``reach`` circle, a ``heading`` tick (radians) and a ``label`` line."""
        from PIL import ImageDraw

        img = self._background.copy()
        d = ImageDraw.Draw(img)
        if goal is not None:
            gc, gr = self.px(goal)
            if reach:
                rr = self.metres(reach)
                d.ellipse([gc - rr, gr - rr, gc + rr, gr + rr], fill=(205, 235, 210), outline=GOAL_RGB)
            k = max(4, self.size // 50)
            d.line([(gc - k, gr - k), (gc + k, gr + k)], fill=GOAL_RGB, width=3)
            d.line([(gc - k, gr + k), (gc + k, gr - k)], fill=GOAL_RGB, width=3)
        trail = np.asarray(trail, np.float64).reshape(-1, 2)
        pts = [tuple(p) for p in self.px(trail)]
        if len(pts) > 1:
            d.line(pts, fill=PATH_RGB, width=2)
        c, r = pts[-1]
        k = max(3, self.size // 60)
        d.ellipse([c - k, r - k, c + k, r + k], fill=AGENT_RGB)
        if heading is not None:
            d.line([(c, r), (c + 2.5 * k * np.cos(heading), r - 2.5 * k * np.sin(heading))], fill=(0, 0, 0),
                   width=2)  # fmt: skip
        if label:
            d.text((6, 4), label, fill=(20, 20, 20), font=_font(max(10, self.size // 22)))
        return np.asarray(img, np.uint8)


def skill_label(z) -> str:
    """'skill 3' for a one-hot skill, 'z = (0.31, -0.80)' for a continuous one."""
    z = np.asarray(z, np.float64).ravel()
    if z.size > 1 and np.isin(z, (0.0, 1.0)).all() and z.sum() == 1:
        return f"skill {int(np.argmax(z))}"
    return "z = (" + ", ".join(f"{v:.2f}" for v in z) + ")"


def labelled(frame: np.ndarray, text: str) -> np.ndarray:
    """``frame`` with one line of ``text`` at its top left, on a pale band."""
    from PIL import Image, ImageDraw

    img = Image.fromarray(np.asarray(frame, np.uint8))
    d = ImageDraw.Draw(img)
    font = _font(max(10, img.height // 22))
    left, top, right, bottom = d.textbbox((6, 4), text, font=font)
    d.rectangle([0, 0, right + 6, bottom + 4], fill=(245, 245, 245))
    d.text((6, 4), text, fill=(20, 20, 20), font=font)
    return np.asarray(img, np.uint8)


def compose(frames: Sequence[np.ndarray], positions: np.ndarray, goal, skills: np.ndarray | None = None,
            skill_steps: int | None = None, top_view: bool = True, reach: float | None = None,
            ) -> list[np.ndarray]:  # fmt: skip
    """The video's frames: frame t (the state the t-th action is taken from, ``positions[t]``)
    with, when ``top_view``, a top view beside it (goal, path ``positions[:t+1]``, current
    skill ``skills[t // skill_steps]``); without it, the skill is written on the frame itself
    (the point-mass draws its own top view)."""
    positions = np.asarray(positions, np.float64).reshape(len(positions), 2)
    goal = np.asarray(goal, np.float64)
    view = None
    if top_view and len(frames):
        pts = np.concatenate([positions[: len(frames)], goal[None], np.zeros((1, 2))])
        lo, hi = pts.min(0) - 2.5, pts.max(0) + 2.5
        view = TopView(np.asarray(frames[0]).shape[0], (lo[0], hi[0], lo[1], hi[1]))
    out = []
    for t, frame in enumerate(frames):
        label = None
        if skills is not None and skill_steps and len(skills):
            label = skill_label(skills[min(t // skill_steps, len(skills) - 1)])
        if view is None:
            out.append(labelled(frame, label) if label else np.asarray(frame, np.uint8))
        else:
            side = view.draw(positions[: t + 1], goal, reach, label=label)
            out.append(np.concatenate([np.asarray(frame, np.uint8), side], axis=1))
    return out


def write_mp4(frames: Sequence[np.ndarray], path: Path, fps: int = 20, crf: int = 28) -> Path:
    """Encode RGB frames (H, W, 3) uint8 as H.264 MP4 (yuv420p, odd sizes padded by a pixel),
    written to a new temporary file of a random name (``safe_io.temporary_path``) and renamed into
    place."""
    if not len(frames):
        raise ValueError("no frames to write")
    path = Path(path)
    h, w = np.asarray(frames[0]).shape[:2]
    H, W = h + h % 2, w + w % 2
    with temporary_path(path) as tmp:  # a new file of a random name: a planted link is never written through
        _encode(frames, tmp, path, H, W, fps, crf)
    return path


def _encode(frames: Sequence[np.ndarray], tmp: Path, path: Path, H: int, W: int, fps: int, crf: int) -> None:
    from imageio_ffmpeg import get_ffmpeg_exe

    cmd = [get_ffmpeg_exe(), "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
           "-s", f"{W}x{H}", "-r", str(fps), "-i", "-", "-an", "-c:v", "libx264", "-pix_fmt", "yuv420p",
           "-crf", str(crf), "-preset", "slow", "-movflags", "+faststart", "-f", "mp4", str(tmp)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        try:
            for f in frames:
                f = np.asarray(f, np.uint8)
                if f.shape[:2] != (H, W):
                    f = np.pad(f, ((0, H - f.shape[0]), (0, W - f.shape[1]), (0, 0)), mode="edge")
                proc.stdin.write(np.ascontiguousarray(f).tobytes())
            proc.stdin.close()
        except BrokenPipeError:  # ffmpeg stopped: its message below says why
            pass
        err = proc.stderr.read().decode(errors="replace")
        if proc.wait() != 0:
            raise OSError(f"ffmpeg could not write {path}: {err.strip()[-500:]}")
    finally:
        if proc.poll() is None:  # interrupted: stop the encoder (temporary_path removes its file)
            proc.kill()
            proc.wait()
