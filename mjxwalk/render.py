"""Offscreen video of one evaluation trial: ``mujoco.Renderer`` frames written to an MP4.

The poses come from ``LowLevelEnv.step_traced`` (the MJX rollout); each frame puts one of them
into the host model with ``mj_forward`` and renders it with a camera that follows the pelvis. The
goal is drawn as a marker (a disc of the goal radius and a pole) added to the scene, with an
arrow on the floor from the robot towards it, and the elapsed time is burned into the top-left
corner of every frame (and kept in the MP4's title metadata).

The OpenGL backend is MuJoCo's ``MUJOCO_GL``: the user's value when set, otherwise ``egl`` when
JAX runs on a GPU and ``osmesa`` (software rendering) elsewhere. The MP4 is written by
imageio-ffmpeg, whose wheel brings its own ffmpeg, so no system ffmpeg is needed.
"""

from __future__ import annotations

import gc
import importlib
import importlib.util
import math
import os
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from mjxwalk.errors import UserError

#: Frame size (pixels); both are multiples of 16, which H.264 encoders want.
WIDTH, HEIGHT = 640, 480
#: The camera: distance (m) from the pelvis and elevation (degrees). Its azimuth is fixed per
#: video, looking from the start towards the goal turned by CAMERA_SIDE degrees, so the goal's
#: pole stands in the distance beside the robot rather than out of frame or hidden behind it.
CAMERA_DISTANCE, CAMERA_ELEVATION, CAMERA_SIDE = 4.5, -15.0, 25.0
GOAL_RGBA = (0.95, 0.25, 0.2, 0.8)
POLE_HEIGHT = 1.5  # m: the goal stays visible above the robot from far away
ARROW_LENGTH = 0.8  # m
#: What each backend needs when it fails, for the one-line error.
_GL_HINTS = {
    "osmesa": "install OSMesa (Debian/Ubuntu: apt-get install libosmesa6) or set MUJOCO_GL=egl",
    "egl": "it needs an EGL driver (a GPU's, or Mesa's libegl1); or set MUJOCO_GL=osmesa",
}


def gl_backend(jax_backend: str, environ: dict | None = None) -> str:
    """The ``MUJOCO_GL`` value to render with.

    Args:
        jax_backend: ``jax.default_backend()``: ``gpu`` picks EGL, anything else OSMesa.
        environ: The environment to read (``os.environ`` when None).

    Returns:
        The user's ``MUJOCO_GL`` (lower case) when set, else ``egl`` or ``osmesa``.
    """
    environ = os.environ if environ is None else environ
    chosen = environ.get("MUJOCO_GL", "").strip().lower()
    if chosen:
        return chosen
    return "egl" if jax_backend == "gpu" else "osmesa"


def frame_interval(substeps: int, dt: float, min_fps: float = 25.0) -> int:
    """Physics sub-steps between two video frames: the largest divisor of ``substeps`` whose
    frame rate is at least ``min_fps``, so frames fall evenly in every command period and play
    in real time. At 5 ms and 100 sub-steps: 5, i.e. 40 fps."""
    fitting = [k for k in range(1, substeps + 1) if substeps % k == 0 and 1.0 / (k * dt) >= min_fps]
    return max(fitting) if fitting else 1


def camera_azimuth(start_xy: Sequence[float], goal_xy: Sequence[float]) -> float:
    """The camera's azimuth (degrees): looking from ``start_xy`` towards the goal, turned by
    ``CAMERA_SIDE``. (MuJoCo's free camera looks along azimuth 0 = +x, 90 = +y.)"""
    dx, dy = goal_xy[0] - start_xy[0], goal_xy[1] - start_xy[1]
    return math.degrees(math.atan2(dy, dx)) + CAMERA_SIDE


def _activate_gl(name: str) -> None:
    """Makes ``mujoco.Renderer`` use the ``name`` backend.

    MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is first imported (here: by ``mjxwalk``
    itself, before any flag is parsed), and picks its GL context class then. Without the variable
    that class is GLFW's, which needs a display and imports no OpenGL yet, so setting the variable
    and re-running MuJoCo's small context-selection module is a clean switch: the backend's
    OpenGL bindings load for the first time there.
    """
    os.environ["MUJOCO_GL"] = name
    from mujoco.rendering.classic import gl_context  # only once MUJOCO_GL names the backend

    current = getattr(gl_context, "GLContext", None)
    module = getattr(current, "__module__", "")
    if not module.endswith(f".{name}"):
        importlib.reload(gl_context)


def check_video_packages() -> None:
    """Raises a one-line ``UserError`` naming the pip packages ``--video`` lacks, if any."""
    needed = (("imageio_ffmpeg", "imageio-ffmpeg"), ("PIL", "pillow"))
    missing = [package for module, package in needed if importlib.util.find_spec(module) is None]
    if missing:
        raise UserError(f"--video needs {' and '.join(missing)}: pip install {' '.join(missing)}")


def make_renderer(model, gl: str, width: int = WIDTH, height: int = HEIGHT):
    """A ``mujoco.Renderer`` on the ``gl`` backend.

    Raises:
        UserError: The GL context cannot be created (one line naming ``MUJOCO_GL``).
    """
    # A GL context whose __init__ failed raises AttributeError from its __del__ when it is freed
    # (mujoco's OSMesa and EGL GLContext), which Python prints as a traceback under our one-line
    # error; the hook drops exactly that report while the failed attempt is freed.
    previous = sys.unraisablehook
    sys.unraisablehook = _drop_failed_gl_context(previous)
    try:
        try:
            _activate_gl(gl)
            return mujoco.Renderer(model, height=height, width=width)
        except Exception as err:  # every GL failure has the same fix for the user
            hint = _GL_HINTS.get(gl, "set MUJOCO_GL to egl or osmesa")
            message = (
                f"--video: cannot create the OpenGL context with MUJOCO_GL={gl}"
                f" ({type(err).__name__}: {first_sentence(str(err))}); {hint}"
            )
        gc.collect()
    finally:
        sys.unraisablehook = previous
    raise UserError(message)


def first_sentence(text: str, limit: int = 160) -> str:
    """The first sentence of an error message, for a one-line error: PyOpenGL's go on with
    advice about ``bool(function)`` that does not apply here. Longer than ``limit``
    characters, it is cut at a word and ends in "..."; an empty message is "(no message)"."""
    line = next((part.strip() for part in text.splitlines() if part.strip()), "")
    sentence = line.split(". ", 1)[0].rstrip(".")
    if len(sentence) > limit:
        sentence = sentence[:limit].rsplit(" ", 1)[0] + "..."
    return sentence or "(no message)"


def _drop_failed_gl_context(previous):
    """An ``unraisablehook`` that drops a GL context's AttributeError in ``__del__`` and passes
    anything else on to ``previous``."""

    def hook(unraisable) -> None:
        where = repr(getattr(unraisable, "object", None))
        if isinstance(unraisable.exc_value, AttributeError) and "GLContext" in where:
            return
        previous(unraisable)

    return hook


def trial_frames(qpos0: np.ndarray, trace: np.ndarray, actions: int) -> np.ndarray:
    """The poses of a trial's first episode, one per video frame.

    Args:
        qpos0: (nq,) the start pose.
        trace: (max_steps, frames_per_step, nq) the poses during each step (``step_traced``).
        actions: The steps the first episode lasted; later rows belong to the next episode.

    Returns:
        (1 + actions * frames_per_step, nq) float64.
    """
    steps = np.asarray(trace)[:actions]
    return np.concatenate([np.asarray(qpos0)[None], steps.reshape(-1, steps.shape[-1])]).astype(
        np.float64
    )


def _add_goal_markers(scene, goal_xy: Sequence[float], radius: float, pelvis: np.ndarray) -> None:
    """Adds the goal disc, its pole and a floor arrow towards it to ``scene`` (after
    ``update_scene``, which rebuilds the scene from the model every frame)."""
    identity = np.eye(3).ravel()
    gx, gy = float(goal_xy[0]), float(goal_xy[1])
    rgba = np.asarray(GOAL_RGBA, np.float32)

    def add(kind, size, pos, mat=identity):
        if scene.ngeom >= scene.maxgeom:
            return None
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, kind, np.asarray(size, np.float64), np.asarray(pos), mat, rgba)
        scene.ngeom += 1
        return geom

    add(mujoco.mjtGeom.mjGEOM_CYLINDER, [radius, 0.004, 0.0], [gx, gy, 0.004])
    add(mujoco.mjtGeom.mjGEOM_CYLINDER, [0.03, POLE_HEIGHT / 2, 0.0], [gx, gy, POLE_HEIGHT / 2])
    start = np.array([pelvis[0], pelvis[1], 0.02])
    toward = np.array([gx, gy, 0.02]) - start
    length = np.linalg.norm(toward)
    if length > 1e-6:
        geom = add(mujoco.mjtGeom.mjGEOM_ARROW, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        if geom is not None:
            end = start + toward * min(ARROW_LENGTH, length) / length
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, 0.03, start, end)


def _caption(frame: np.ndarray, text: str) -> np.ndarray:
    """Burns ``text`` into the top-left corner of an RGB frame, on a dark band."""
    from PIL import Image, ImageDraw, ImageFont  # optional, for --video alone

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    font = ImageFont.load_default(size=20)
    left, top, right, bottom = draw.textbbox((10, 8), text, font=font)
    draw.rectangle((left - 6, top - 4, right + 6, bottom + 4), fill=(0, 0, 0))
    draw.text((10, 8), text, fill=(255, 255, 255), font=font)
    return np.asarray(image)


def write_video(
    path: str | Path,
    renderer,
    model,
    frames_qpos: np.ndarray,
    fps: float,
    goal_xy: Sequence[float],
    goal_radius: float,
    pelvis_body: int,
    title: str,
    shadows: bool = True,
) -> int:
    """Renders one pose per frame and writes them to an H.264 MP4.

    Args:
        path: The MP4 to write (its folder is created).
        renderer: From ``make_renderer`` on ``model``.
        model: The host ``mujoco.MjModel`` (the visual one; same qpos layout as the MJX model).
        frames_qpos: (frames, nq) poses, ``1 / fps`` s apart, the first at t = 0.
        fps: The frame rate.
        goal_xy: The trial's goal on the floor (m).
        goal_radius: The goal's radius (m), the size of the disc.
        pelvis_body: The body the camera follows.
        title: The caption's prefix and the MP4's title (the time is appended per frame).
        shadows: Draw shadows and floor reflections. In software rendering (OSMesa, or Mesa's
            EGL on a CPU) they cost three quarters of a 640x480 frame: 0.3 s instead of 0.07 s.

    Returns:
        The number of frames written.
    """
    import imageio_ffmpeg  # optional, for --video alone (check_video_packages)

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = mujoco.MjData(model)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.distance, camera.elevation = CAMERA_DISTANCE, CAMERA_ELEVATION
    data.qpos[:] = frames_qpos[0]
    mujoco.mj_kinematics(model, data)
    start = data.xpos[pelvis_body]
    camera.azimuth = camera_azimuth(start[:2], goal_xy)
    seconds = (len(frames_qpos) - 1) / fps
    writer = imageio_ffmpeg.write_frames(
        str(path),
        (renderer.width, renderer.height),
        fps=fps,
        codec="libx264",
        pix_fmt_out="yuv420p",
        quality=7,
        macro_block_size=16,
        ffmpeg_log_level="error",
        output_params=["-metadata", f"title={title}, {seconds:.2f} s"],
    )
    with warnings.catch_warnings():
        # JAX warns on any fork; this one is subprocess's fork-then-exec of ffmpeg, which runs no
        # Python in the child and so cannot deadlock.
        warnings.filterwarnings("ignore", r"os\.fork\(\) was called", RuntimeWarning)
        writer.send(None)  # starts ffmpeg
    try:
        for index, qpos in enumerate(frames_qpos):
            data.qpos[:] = qpos
            mujoco.mj_forward(model, data)
            pelvis = data.xpos[pelvis_body]
            camera.lookat[:] = pelvis
            renderer.update_scene(data, camera=camera)
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = shadows
            _add_goal_markers(renderer.scene, goal_xy, goal_radius, pelvis)
            distance = float(np.hypot(goal_xy[0] - pelvis[0], goal_xy[1] - pelvis[1]))
            text = f"{title}   t = {index / fps:5.2f} s   goal {distance:4.1f} m"
            writer.send(np.ascontiguousarray(_caption(renderer.render(), text)))
    finally:
        writer.close()
    return len(frames_qpos)


__all__ = [
    "camera_azimuth",
    "check_video_packages",
    "frame_interval",
    "gl_backend",
    "make_renderer",
    "trial_frames",
    "write_video",
]
