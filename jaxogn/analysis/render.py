"""Replay a flight through MuJoCo's renderer into PNG frames, a GIF or an MP4.

    render_trajectory(positions, yaws, target, "flight.gif", dt=0.192)

The scene is the vehicle model of ``mjx_backend.crazyflie_mjcf`` plus a floor, the
flight-area box, the target barrel with its risk sphere, lights and two cameras
(``overview``: fixed, the whole arena; ``chase``: behind the vehicle and looking past it
at the target, so both stay in view). The path flown so far is drawn as a trail of
small spheres.

Rendering is offscreen on the CPU ``mujoco`` renderer. ``MUJOCO_GL`` picks the GL
backend (``egl``, ``osmesa``, or ``glfw`` with a display); unset, EGL is tried, then
OSMesa. Where none works, ``GLUnavailableError`` says what to install and which
variable to set. Headless Debian/Ubuntu needs ``libegl1 libgl1-mesa-dri`` (EGL on
Mesa's software rasteriser) or ``libosmesa6``; MP4 output needs an ``ffmpeg``: the
one ``pip install 'jaxogn[render]'`` brings (``imageio-ffmpeg``), or one on PATH.

The command line (``jaxogn render``, ``main``) replays one episode of an evaluation
file (see ``main``).
"""

from __future__ import annotations

import importlib
import os
import shutil
import subprocess
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path

import mujoco
import numpy as np
from PIL import Image

from jaxogn.sim.mjx_backend import crazyflie_mjcf
from jaxogn.sim.vehicle import VehicleParams
from jaxogn.task.params import TaskParams

GL_BACKENDS = ("egl", "osmesa", "glfw")
CAMERAS = ("overview", "chase")
FORMATS = ("PNG directory (no suffix)", ".gif", ".mp4")
#: Agent-step duration assumed when an evaluation file has no ``times``: the mean
#: reaction time of 6 control periods of 32 ms, s.
DEFAULT_STEP_DT = 6 * 0.032

_TRAIL_RADIUS = 0.008
_TRAIL_RGBA = np.array([0.1, 0.4, 0.9, 0.8], np.float32)
_MIN_SIZE = 16
_BODY_RGBA = np.array([0.1, 0.85, 0.25, 1.0])
#: Chase view: elevation (deg, looking down), and the camera's distance behind the
#: vehicle, m: ``_CHASE_NEAR`` plus ``_CHASE_SPAN`` of the vehicle-target distance.
_CHASE_ELEVATION = -22.0
_CHASE_NEAR, _CHASE_SPAN = 0.35, 0.3


class GLUnavailableError(RuntimeError):
    """No OpenGL backend for offscreen rendering could be started."""


# ---------------------------------------------------------------- trajectory maths


def yaw_to_quat(yaw) -> np.ndarray:
    """Level-attitude quaternions (w, x, y, z) of headings ``yaw`` (T,) rad, (T, 4)."""
    yaw = np.asarray(yaw, np.float64)
    zero = np.zeros_like(yaw)
    return np.stack([np.cos(yaw / 2), zero, zero, np.sin(yaw / 2)], axis=-1)


def attitude_quats(attitude, steps: int) -> np.ndarray:
    """Unit quaternions (steps, 4) from quaternions (steps, 4) or yaws (steps,) rad."""
    attitude = np.asarray(attitude, np.float64)
    if attitude.shape == (steps,):
        return yaw_to_quat(attitude)
    if attitude.shape == (steps, 4):
        norm = np.linalg.norm(attitude, axis=-1, keepdims=True)
        if not np.all(norm > 0):
            raise ValueError("attitude quaternions must be non-zero")
        return attitude / norm
    raise ValueError(
        f"attitude must be yaws ({steps},) or quaternions ({steps}, 4), got {attitude.shape}"
    )


def resample(positions, quats, dt, fps) -> tuple[np.ndarray, np.ndarray]:
    """Real-time frames of a trajectory sampled every ``dt`` s, played at ``fps``.

    Args:
        positions: (T, 3) m.  quats: (T, 4) unit quaternions.
        dt: sample spacing, s (scalar), or the sample times (T,) s, increasing.
        fps: frames per second.

    Returns:
        (positions (F, 3), quats (F, 4)) at times ``0, 1/fps, ...`` up to the last
        sample; positions interpolated linearly, attitudes by normalised linear
        interpolation along the shorter arc.
    """
    positions, quats = np.asarray(positions, np.float64), np.asarray(quats, np.float64)
    steps = positions.shape[0]
    times = np.asarray(dt, np.float64)
    times = np.arange(steps) * times if times.ndim == 0 else times - times[0]
    if times.shape != (steps,) or np.any(np.diff(times) <= 0):
        raise ValueError("sample times must be positive spacing or (T,) increasing times")
    frames = np.arange(0.0, times[-1] + 0.5 / fps, 1.0 / fps)
    hi = np.clip(np.searchsorted(times, frames, side="right"), 1, max(steps - 1, 1))
    lo = hi - 1 if steps > 1 else np.zeros_like(hi)
    span = np.where(hi > lo, times[hi] - times[lo], 1.0)
    w = np.clip((frames - times[lo]) / span, 0.0, 1.0)[:, None]
    pos = (1 - w) * positions[lo] + w * positions[hi]
    q0, q1 = quats[lo], quats[hi]
    q1 = np.where(np.sum(q0 * q1, axis=-1, keepdims=True) < 0, -q1, q1)
    quat = (1 - w) * q0 + w * q1
    return pos, quat / np.linalg.norm(quat, axis=-1, keepdims=True)


# ---------------------------------------------------------------- scene


def _look_at(eye, target) -> np.ndarray:
    """Quaternion of a camera at ``eye`` looking at ``target`` with world z up."""
    forward = np.asarray(target, float) - np.asarray(eye, float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.stack([right, up, -forward], axis=1).ravel())
    return quat


def _box_edges(low, high) -> list[tuple[np.ndarray, np.ndarray]]:
    """The 12 edges of the axis-aligned box ``[low, high]``."""
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)])
    edges = []
    for i, a in enumerate(corners):
        for b in corners[i + 1 :]:
            if np.sum(a != b) == 1:
                pick = lambda c: np.where(c == 1, high, low)
                edges.append((pick(a), pick(b)))
    return edges


def scene_model(
    task: TaskParams | None = None,
    vehicle: VehicleParams | None = None,
    width: int = 640,
    height: int = 480,
    obstacles=None,
) -> mujoco.MjModel:
    """The vehicle model with a floor, the flight-area box, a mocap target (barrel and
    translucent risk sphere of radius ``task.d_risk``), lights and the ``CAMERAS``;
    the offscreen buffer holds at least ``width`` x ``height`` pixels. ``None``
    params are the defaults. ``obstacles`` (count, 3): cylinders (x, y, radius) m of
    the obstacles variant, drawn from the floor to the ceiling (visual only: the
    env's collision test is analytic, ``jaxogn.task.variants``)."""
    task = TaskParams() if task is None else task
    spec = mujoco.MjSpec.from_string(crazyflie_mjcf(vehicle))
    world = spec.worldbody
    low, high = np.asarray(task.area_low, float), np.asarray(task.area_high, float)
    centre = (low + high) / 2
    spec.add_texture(
        name="grid",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.55, 0.57, 0.6],
        rgb2=[0.45, 0.47, 0.5],
        width=256,
        height=256,
    )
    floor = spec.add_material(name="floor", texrepeat=[8, 8])
    floor.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    half = (high - low)[:2] / 2 + 0.5
    world.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        pos=[centre[0], centre[1], 0.0],
        size=[half[0], half[1], 0.05],
        material="floor",
        rgba=[1, 1, 1, 1],
    )
    for i, (a, b) in enumerate(_box_edges(low, high)):
        world.add_geom(
            name=f"area{i}",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=np.concatenate([a, b]),
            size=[0.004, 0, 0],
            rgba=[0.9, 0.9, 0.3, 0.8],
        )
    for i, (x, y, r) in enumerate([] if obstacles is None else np.asarray(obstacles, float)):
        if abs(x) > 100:  # parked (not placed)
            continue
        world.add_geom(
            name=f"obstacle{i}",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            pos=[x, y, high[2] / 2],
            size=[r, high[2] / 2, 0],
            rgba=[0.35, 0.35, 0.38, 1.0],
        )
    target = world.add_body(name="target", mocap=True, pos=list(centre))
    target.add_geom(
        name="barrel",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[float(task.target_radius), float(task.target_height) / 2, 0],
        rgba=[1.0, 0.45, 0.0, 1.0],
    )
    target.add_geom(
        name="risk",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[float(task.d_risk), 0, 0],
        rgba=[1.0, 0.2, 0.1, 0.15],
    )
    spec.visual.headlight.ambient = [0.45, 0.45, 0.45]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    world.add_light(
        name="sun",
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        dir=[0.3, 0.4, -1.0],
        diffuse=[0.6, 0.6, 0.6],
        castshadow=False,
    )
    spec.add_texture(
        name="sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.55, 0.7, 0.85],
        rgb2=[0.1, 0.12, 0.16],
        width=256,
        height=256,
    )
    eye = centre + np.array([1.9, -3.0, 1.4]) * np.r_[(high - low)[:2] / 2.3, 1.0]
    world.add_camera(name="overview", pos=eye, quat=_look_at(eye, centre - [0, 0, 0.2]))
    spec.geom("frame").rgba = _BODY_RGBA  # a bright body against floor and sky
    model = spec.compile()
    model.vis.global_.offwidth = max(width, model.vis.global_.offwidth)
    model.vis.global_.offheight = max(height, model.vis.global_.offheight)
    return model


# ---------------------------------------------------------------- GL and frames


def _without_context_teardown(hook):
    """``hook`` (a ``sys.unraisablehook``) that drops the error of a half-built mujoco
    ``GLContext.__del__`` (it frees a context that was never created), so a missing GL
    library reads as the one-line hint alone."""

    def quiet(unraisable):
        if not getattr(unraisable.object, "__qualname__", "").endswith("GLContext.__del__"):
            hook(unraisable)

    return quiet


def gl_context(width: int, height: int):
    """A current offscreen GL context of the backend ``MUJOCO_GL`` names (unset: EGL,
    then OSMesa). Raises ``GLUnavailableError`` naming the variable to set."""
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if chosen and chosen not in GL_BACKENDS:
        raise GLUnavailableError(
            f"MUJOCO_GL={chosen!r} cannot render offscreen; set MUJOCO_GL to one of "
            f"{', '.join(GL_BACKENDS)}"
        )
    errors = []
    previous = sys.unraisablehook
    sys.unraisablehook = _without_context_teardown(previous)
    try:
        for backend in (chosen,) if chosen else GL_BACKENDS[:2]:
            try:
                context = importlib.import_module(f"mujoco.{backend}").GLContext(width, height)
                context.make_current()
                return context
            except Exception as err:  # noqa: BLE001 - each backend fails in its own way
                errors.append(f"{backend}: {type(err).__name__}: {err}")
    finally:
        sys.unraisablehook = previous
    raise GLUnavailableError(
        "no OpenGL backend for offscreen rendering (" + "; ".join(errors) + "). Install EGL "
        "(apt: libegl1 libgl1-mesa-dri) and set MUJOCO_GL=egl, or OSMesa (apt: libosmesa6) "
        "and set MUJOCO_GL=osmesa"
    )


def _chase(cam: mujoco.MjvCamera, vehicle: np.ndarray, target: np.ndarray) -> None:
    """Point the free camera ``cam`` from behind ``vehicle`` (3,) m, along the line to
    ``target`` (3,) m, at their midpoint: the vehicle near, the target beyond it."""
    offset = target - vehicle
    gap = float(np.linalg.norm(offset))
    cam.lookat[:] = vehicle + offset / 2
    cam.azimuth = np.degrees(np.arctan2(offset[1], offset[0])) if gap > 1e-6 else 0.0
    cam.elevation = _CHASE_ELEVATION
    cam.distance = gap / 2 + _CHASE_NEAR + _CHASE_SPAN * gap


def _add_trail(scene: mujoco.MjvScene, points: np.ndarray) -> None:
    """Append spheres at ``points`` (N, 3) to ``scene`` while it has room."""
    for point in points[-(scene.maxgeom - scene.ngeom) :]:
        mujoco.mjv_initGeom(
            scene.geoms[scene.ngeom],
            mujoco.mjtGeom.mjGEOM_SPHERE,
            np.full(3, _TRAIL_RADIUS),
            point,
            np.eye(3).ravel(),
            _TRAIL_RGBA,
        )
        scene.ngeom += 1


def render_frames(
    model: mujoco.MjModel,
    positions: np.ndarray,
    quats: np.ndarray,
    target,
    width: int,
    height: int,
    camera: str = "overview",
    trail: bool = True,
) -> Iterator[np.ndarray]:
    """RGB frames (height, width, 3) uint8 of the vehicle at each pose (F, 3) m and
    (F, 4) quaternion, with the target at ``target`` (3,) m, seen from ``camera``.
    Needs a current GL context (``gl_context``) while the frames are drawn."""
    data = mujoco.MjData(model)
    data.mocap_pos[0] = np.asarray(target, np.float64)
    target = np.asarray(target, np.float64)
    cam = mujoco.MjvCamera()
    if camera == "chase":
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    else:
        cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        cam.fixedcamid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    option = mujoco.MjvOption()
    scene = mujoco.MjvScene(model, maxgeom=model.ngeom + 2000)
    rect = mujoco.MjrRect(0, 0, width, height)
    rgb = np.empty((height, width, 3), np.uint8)
    render_context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
    try:
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, render_context)
        for i in range(positions.shape[0]):
            data.qpos[:3], data.qpos[3:7] = positions[i], quats[i]
            if camera == "chase":
                _chase(cam, positions[i], target)
            mujoco.mj_forward(model, data)
            mujoco.mjv_updateScene(
                model, data, option, None, cam, mujoco.mjtCatBit.mjCAT_ALL, scene
            )
            if trail:
                _add_trail(scene, positions[:i])
            mujoco.mjr_render(rect, scene, render_context)
            mujoco.mjr_readPixels(rgb, None, rect, render_context)
            yield np.flipud(rgb).copy()
    finally:
        render_context.free()


def ffmpeg() -> str | None:
    """The ffmpeg executable: imageio-ffmpeg's (the ``render`` extra), else one on
    PATH, else None."""
    try:
        import imageio_ffmpeg
    except ImportError:
        return shutil.which("ffmpeg")
    return imageio_ffmpeg.get_ffmpeg_exe()


def output_kind(out_path) -> str:
    """'png' (a directory, no suffix), 'gif' or 'mp4'; ValueError otherwise or when
    MP4 is asked for without an ffmpeg."""
    suffix = Path(out_path).suffix.lower()
    if suffix == ".png":
        raise ValueError(
            f"{out_path}: PNG frames go into a directory, one file per frame; give --out "
            f"{Path(out_path).with_suffix('')} (no suffix)"
        )
    kind = {"": "png", ".gif": "gif", ".mp4": "mp4"}.get(suffix)
    if kind is None:
        raise ValueError(f"unknown output {str(out_path)!r}; use one of {', '.join(FORMATS)}")
    if kind == "mp4" and ffmpeg() is None:
        raise ValueError(
            "MP4 output needs ffmpeg: pip install 'jaxogn[render]' (or put one on PATH); "
            "or write a .gif or a PNG directory"
        )
    return kind


def write_frames(frames: Iterable[np.ndarray], out_path, fps: float) -> Path:
    """Write RGB frames (H, W, 3) uint8 as ``frame_00000.png``... in the directory
    ``out_path``, or as a looping GIF, or an H.264 MP4 (via ffmpeg). Returns the path."""
    out_path = Path(out_path)
    kind = output_kind(out_path)
    if kind == "png":
        out_path.mkdir(parents=True, exist_ok=True)
        for i, frame in enumerate(frames):
            Image.fromarray(frame).save(out_path / f"frame_{i:05d}.png")
        return out_path
    out_path.parent.mkdir(parents=True, exist_ok=True)
    if kind == "gif":
        images = [Image.fromarray(frame) for frame in frames]
        if not images:
            raise ValueError("no frames to write")
        duration = max(int(round(1000.0 / fps)), 10)
        images[0].save(out_path, save_all=True, append_images=images[1:], duration=duration, loop=0)
        return out_path
    return _write_mp4(frames, out_path, fps)


def _write_mp4(frames: Iterable[np.ndarray], out_path: Path, fps: float) -> Path:
    process = None
    for frame in frames:
        if process is None:
            h, w = frame.shape[:2]
            cmd = [ffmpeg(), "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24"]
            cmd += ["-s", f"{w}x{h}", "-r", f"{fps}", "-i", "-", "-pix_fmt", "yuv420p"]
            cmd += ["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", str(out_path)]
            process = subprocess.Popen(cmd, stdin=subprocess.PIPE)
        process.stdin.write(frame.tobytes())
    if process is None:
        raise ValueError("no frames to write")
    process.stdin.close()
    if process.wait() != 0:
        raise RuntimeError(f"ffmpeg failed writing {out_path}")
    return out_path


def _check_size(name: str, value) -> int:
    if not (isinstance(value, int | np.integer) and value >= _MIN_SIZE):
        raise ValueError(f"{name} must be an int >= {_MIN_SIZE}, got {value!r}")
    return int(value)


def render_trajectory(
    positions,
    attitude,
    target,
    out_path,
    fps: float = 25.0,
    width: int = 480,
    height: int = 360,
    dt=None,
    camera: str = "chase",
    task: TaskParams | None = None,
    vehicle: VehicleParams | None = None,
    obstacles=None,
) -> Path:
    """Render a flight to ``out_path`` (PNG directory, ``.gif`` or ``.mp4``).

    Args:
        positions: vehicle positions (T, 3), m.
        attitude: quaternions (T, 4) (w, x, y, z) or yaws (T,) rad (level attitude).
        target: target position (3,), m.
        out_path: a directory (no suffix) for PNG frames, or a ``.gif`` / ``.mp4`` file.
        fps: playback frames per second.
        width, height: frame size, pixels.
        dt: sample spacing, s, or the sample times (T,) s: the flight is resampled to
            play in real time at ``fps``. ``None``: one frame per sample.
        camera: one of ``CAMERAS``.
        task, vehicle: arena geometry and vehicle model (``None``: the defaults).
        obstacles: cylinders (count, 3) (x, y, radius) m, or ``None``.

    Returns:
        ``out_path``.
    """
    positions = np.asarray(positions, np.float64)
    if positions.ndim != 2 or positions.shape[1] != 3 or positions.shape[0] < 1:
        raise ValueError(f"positions must be (T, 3) with T >= 1, got {positions.shape}")
    quats = attitude_quats(attitude, positions.shape[0])
    target = np.asarray(target, np.float64)
    if target.shape != (3,):
        raise ValueError(f"target must be (3,), got {target.shape}")
    if not (np.all(np.isfinite(positions)) and np.all(np.isfinite(quats))):
        raise ValueError("positions and attitude must be finite")
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps!r}")
    width, height = _check_size("width", width), _check_size("height", height)
    if camera not in CAMERAS:
        raise ValueError(f"unknown camera {camera!r}; choose one of {', '.join(CAMERAS)}")
    output_kind(out_path)
    if dt is not None:
        positions, quats = resample(positions, quats, dt, fps)
    model = scene_model(task, vehicle, width, height, obstacles)
    context = gl_context(width, height)
    try:
        frames = render_frames(model, positions, quats, target, width, height, camera)
        return write_frames(frames, out_path, fps)
    finally:
        context.free()


# ---------------------------------------------------------------- command line


def episode_from_eval(data, seed: int, target: int, trial: int) -> dict[str, np.ndarray]:
    """One episode of an evaluation file's arrays (as ``jaxogn.experiment.runner.eval_arrays``
    writes them: the pose after each agent step).

    Args:
        data: mapping with ``positions`` (S, 24, trials, T, 3) m, ``yaw`` (S, 24,
            trials, T) rad, ``valid`` (S, 24, trials, T) bool, ``targets`` (24, 3) m and
            optionally ``start`` (3,) m (prepended with yaw 0, the task's start
            heading), ``times`` (S, 24, trials, T) s and ``obstacles`` (S, 24,
            trials, count, 3) m.
        seed, target, trial: indices.

    Returns:
        dict with ``positions`` (n, 3), ``yaw`` (n,), ``target`` (3,), ``times``
        (n,) or None, over the valid samples (float64), and ``obstacles`` (count, 3)
        or None.
    """
    for key in ("positions", "yaw", "valid", "targets"):
        if key not in data:
            raise ValueError(f"evaluation file has no {key!r} array")
    valid = np.asarray(data["valid"], bool)
    if valid.ndim != 4:
        raise ValueError(f"valid must be (seeds, targets, trials, T), got {valid.shape}")
    for name, index, size in zip(
        ("seed", "target", "trial"), (seed, target, trial), valid.shape[:3], strict=True
    ):
        if not 0 <= index < size:
            raise ValueError(f"--{name} {index} out of range [0, {size})")
    mask = valid[seed, target, trial]
    if not mask.any():
        raise ValueError(f"episode (seed {seed}, target {target}, trial {trial}) is empty")
    pick = lambda key: np.asarray(data[key][seed, target, trial], np.float64)[mask]
    positions, yaw = pick("positions"), pick("yaw")
    times = pick("times") if "times" in data else None
    if "start" in data:
        positions = np.concatenate([np.asarray(data["start"], np.float64)[None], positions])
        yaw = np.concatenate([[0.0], yaw])
        times = None if times is None else np.concatenate([[0.0], times])
    return {
        "positions": positions,
        "yaw": yaw,
        "target": np.asarray(data["targets"][target], np.float64),
        "times": times,
        "obstacles": (
            np.asarray(data["obstacles"][seed, target, trial], np.float64)
            if "obstacles" in data
            else None
        ),
    }
