"""Rendering: trajectory maths, frame files and the command line without GL; real
frames through MuJoCo's offscreen renderer (EGL or OSMesa; CI installs
``libegl1 libgl1-mesa-dri``)."""

import types

import numpy as np
import pytest
from PIL import Image

from jaxogn.analysis import render
from jaxogn.cli import render as render_cli


def _flight(n=4):
    """A short flight: forward along x at 1 m height while turning 90 deg."""
    t = np.linspace(0.0, 1.0, n)
    positions = np.stack([-0.5 + t, 0.2 * t, np.ones(n)], axis=1)
    return positions, np.pi / 2 * t


def test_attitude_from_yaw_or_quaternions():
    q = render.attitude_quats(np.array([0.0, np.pi / 2]), 2)
    np.testing.assert_allclose(q, [[1, 0, 0, 0], [np.sqrt(0.5), 0, 0, np.sqrt(0.5)]], atol=1e-12)
    np.testing.assert_allclose(render.attitude_quats([[2.0, 0, 0, 0]], 1), [[1, 0, 0, 0]])
    with pytest.raises(ValueError, match="yaws"):
        render.attitude_quats(np.zeros((3, 3)), 3)


def test_resample_plays_in_real_time():
    positions = np.array([[0.0, 0, 1], [1.0, 0, 1], [1.0, 2.0, 1]])
    quats = render.yaw_to_quat([0.0, 1.0, 1.0])
    # Samples 0.2 s apart at 10 fps: frames at 0, 0.1, 0.2, 0.3, 0.4 s.
    pos, quat = render.resample(positions, quats, 0.2, fps=10)
    np.testing.assert_allclose(pos[:, 0], [0, 0.5, 1, 1, 1], atol=1e-12)
    np.testing.assert_allclose(pos[:, 1], [0, 0, 0, 1, 2], atol=1e-12)
    yaw = 2 * np.arctan2(quat[:, 3], quat[:, 0])
    np.testing.assert_allclose(yaw, [0, 0.5, 1, 1, 1], atol=1e-12)
    # Uneven sample times (random reaction time) and q ~ -q neighbours.
    flipped = np.array([[1.0, 0, 0, 0], [-1.0, 0, 0, 0]])
    pos, quat = render.resample(positions[:2], flipped, np.array([0.0, 0.3]), fps=10)
    assert pos.shape == (4, 3)
    np.testing.assert_allclose(np.abs(quat[:, 0]), 1.0)
    with pytest.raises(ValueError, match="increasing"):
        render.resample(positions, quats, np.array([0.0, 0.2, 0.1]), fps=10)


def test_episode_from_eval_selects_the_valid_samples():
    shape, n = (2, 24, 3, 6), 5  # (seeds, targets, trials, T), valid samples
    rng = np.random.default_rng(0)
    data = {
        "positions": rng.normal(size=shape + (3,)),
        "yaw": rng.normal(size=shape),
        "valid": np.zeros(shape, bool),
        "targets": rng.normal(size=(24, 3)),
    }
    data["valid"][1, 7, 2, :n] = True
    ep = render.episode_from_eval(data, seed=1, target=7, trial=2)
    np.testing.assert_array_equal(ep["positions"], data["positions"][1, 7, 2, :n])
    np.testing.assert_array_equal(ep["yaw"], data["yaw"][1, 7, 2, :n])
    np.testing.assert_array_equal(ep["target"], data["targets"][7])
    assert ep["times"] is None
    start = np.array([0.0, 0.0, 1.0])
    ep = render.episode_from_eval(dict(data, start=start), seed=1, target=7, trial=2)
    np.testing.assert_array_equal(ep["positions"][0], start)
    np.testing.assert_array_equal(ep["positions"][1:], data["positions"][1, 7, 2, :n])
    np.testing.assert_array_equal(ep["yaw"], np.r_[0.0, data["yaw"][1, 7, 2, :n]])
    with pytest.raises(ValueError, match="--target 24 out of range"):
        render.episode_from_eval(data, seed=0, target=24, trial=0)
    with pytest.raises(ValueError, match="empty"):
        render.episode_from_eval(data, seed=0, target=0, trial=0)
    with pytest.raises(ValueError, match="'valid'"):
        render.episode_from_eval({k: v for k, v in data.items() if k != "valid"}, 0, 0, 0)


def test_write_frames_gif_and_png(tmp_path):
    frames = [np.full((12, 16, 3), c, np.uint8) for c in (0, 128, 255)]
    gif = render.write_frames(iter(frames), tmp_path / "a.gif", fps=5)
    with Image.open(gif) as image:
        assert image.n_frames == 3 and image.size == (16, 12)
        assert image.info["duration"] == 200
        image.seek(2)
        assert np.asarray(image.convert("RGB")).min() == 255
    out = render.write_frames(iter(frames), tmp_path / "frames", fps=5)
    names = sorted(p.name for p in out.iterdir())
    assert names == ["frame_00000.png", "frame_00001.png", "frame_00002.png"]
    np.testing.assert_array_equal(np.asarray(Image.open(out / names[1])), frames[1])
    with pytest.raises(ValueError, match="unknown output"):
        render.output_kind(tmp_path / "a.avi")


def test_mp4_without_ffmpeg_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setattr(render.shutil, "which", lambda name: None)
    with pytest.raises(ValueError, match="needs ffmpeg"):
        render.output_kind(tmp_path / "a.mp4")


def test_no_gl_backend_is_a_clear_error(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "wayland")
    with pytest.raises(render.GLUnavailableError, match="MUJOCO_GL"):
        render.gl_context(32, 32)

    def missing(name):
        raise ImportError(f"no library for {name}")

    monkeypatch.delenv("MUJOCO_GL")
    monkeypatch.setattr(render, "importlib", types.SimpleNamespace(import_module=missing))
    with pytest.raises(render.GLUnavailableError) as err:
        render.gl_context(32, 32)
    message = str(err.value)
    assert "mujoco.egl" in message and "mujoco.osmesa" in message
    assert "MUJOCO_GL=egl" in message and "MUJOCO_GL=osmesa" in message


def test_cli_bad_input_exits_2(tmp_path, capsys):
    assert render_cli.main([str(tmp_path / "missing.npz")]) == 2
    assert "no such evaluation file" in capsys.readouterr().err
    np.savez(tmp_path / "e.npz", positions=np.zeros((1, 24, 1, 2, 3)))
    assert render_cli.main([str(tmp_path / "e.npz")]) == 2
    assert "no 'yaw' array" in capsys.readouterr().err


def _frames(path):
    with Image.open(path) as image:
        out = []
        for i in range(image.n_frames):
            image.seek(i)
            out.append(np.asarray(image.convert("RGB"), np.int32))
        return out


def test_render_shows_vehicle_attitude_and_target(tmp_path, monkeypatch):
    """Real frames: the chase view changes with the vehicle's yaw alone, and the
    overview changes with the target position alone."""
    monkeypatch.delenv("MUJOCO_GL", raising=False)  # auto: EGL, then OSMesa
    pos = np.array([[0.0, 0.0, 1.0]] * 2)
    chase = render.render_trajectory(
        pos,
        [0.0, np.pi / 2],
        [0.9, 0, 0.5],
        tmp_path / "c.gif",
        width=64,
        height=48,
        camera="chase",
    )
    first, turned = _frames(chase)
    assert first.shape == (48, 64, 3) and first.std() > 5
    assert np.abs(first - turned).max() > 50
    views = []
    for i, target in enumerate(([0.95, -0.95, 0.5], [-0.95, 0.95, 1.55])):
        out = render.render_trajectory(
            pos[:1], [0.0], target, tmp_path / f"t{i}", width=96, height=72
        )
        views.append(np.asarray(Image.open(out / "frame_00000.png"), np.int32))
    assert np.sum(np.abs(views[0] - views[1]).max(-1) > 30) > 10


def test_cli_renders_an_evaluation_episode(tmp_path, monkeypatch):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    positions, yaw = _flight(4)
    shape = (1, 24, 2, 6)
    data = {
        "positions": np.zeros(shape + (3,)),
        "yaw": np.zeros(shape),
        "valid": np.zeros(shape, bool),
        "targets": np.tile([0.95, 0.0, 1.0], (24, 1)),
        "start": positions[0],
    }
    data["positions"][0, 3, 1, :3], data["yaw"][0, 3, 1, :3] = positions[1:], yaw[1:]
    data["valid"][0, 3, 1, :3] = True
    np.savez(tmp_path / "eval.npz", **data)
    out = tmp_path / "flight.gif"
    args = [str(tmp_path / "eval.npz"), "--target", "3", "--trial", "1", "--out", str(out)]
    assert (
        render_cli.main(args + ["--width", "48", "--height", "32", "--fps", "10", "--dt", "0.1"])
        == 0
    )
    # The start and 3 samples 0.1 s apart at 10 fps: one frame per sample.
    frames = _frames(out)
    assert len(frames) == 4 and frames[0].shape == (32, 48, 3)


def test_default_view_shows_the_body_and_the_target(tmp_path, monkeypatch):
    """The default (chase) camera at the default size: the vehicle's green frame and the
    orange target barrel both cover pixels, the vehicle a sizeable patch."""
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    try:
        render.gl_context(16, 16).free()
    except render.GLUnavailableError as err:
        pytest.skip(str(err))
    for position, target in (
        ([-0.8, -0.6, 1.0], [0.9, 0.7, 0.5]),
        ([0.5, 0.0, 1.6], [-0.9, 0.0, 1.0]),
    ):
        out = render.render_trajectory(np.array([position]), [0.0], target, tmp_path / "v")
        frame = np.asarray(Image.open(out / "frame_00000.png").convert("RGB"), np.int32)
        r, g, b = frame[..., 0], frame[..., 1], frame[..., 2]
        body = (g > 150) & (r < 90) & (b < 120)
        barrel = (r > 200) & (g > 70) & (g < 160) & (b < 60)
        assert body.sum() > 50 and barrel.sum() > 5, (body.sum(), barrel.sum())
