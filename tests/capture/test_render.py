"""capture.render: frames of a real run (both backends), its outcome, GIF/PNG writers, CLI."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

import capture.render as render_mod
from capture.config import CaptureConfig
from capture.render import (
    RenderError,
    RenderResult,
    available_gl_platform,
    check_output_path,
    render_frames,
    save_animation,
    save_filmstrip,
)
from capture.runspec import RunSpec
from capture.scenario import Scenario
from capture.sim import simulate
from studies.cli import main
from tests.helpers import simulate_argv

Image = pytest.importorskip("PIL.Image")
pytest.importorskip("matplotlib")

#: A short run: close at 2 s, 3 s window (small_config) -> ends near 5 s; noise on (seed 3).
CLOSE_S, SEED = 2.0, 3
W, H = 96, 72


def _render(config: CaptureConfig, **kw: object) -> RenderResult:
    kw = {"size_px": (W, H), "labels": False, **kw}
    return render_frames(RunSpec(Scenario(), CLOSE_S, SEED, 0, config), **kw)  # type: ignore[arg-type]


def _check_frames(res: RenderResult, n: int) -> None:
    assert len(res.frames) == len(res.times_s) == n
    for f in res.frames:
        assert f.shape == (H, W, 3) and f.dtype == np.uint8
        assert f.astype(float).var() > 0.0, "blank frame"
    # The net moves: every frame differs from the next (labels are off, so only the scene).
    for a, b in zip(res.frames, res.frames[1:], strict=False):
        assert np.count_nonzero(np.any(a != b, axis=2)) > 10
    assert res.times_s == sorted(res.times_s) and res.times_s[0] == 0.0
    assert res.times_s[-1] == pytest.approx(res.outcome.end_time_s)


@pytest.fixture(scope="module")
def mpl_result(small_config: CaptureConfig) -> RenderResult:
    return _render(small_config, n_frames=4, backend="matplotlib")


@pytest.mark.slow  # renders a physics run
def test_matplotlib_frames(mpl_result: RenderResult) -> None:
    assert mpl_result.backend == "matplotlib" and mpl_result.gl_platform is None
    _check_frames(mpl_result, 4)


@pytest.mark.slow  # renders a physics run
def test_rendered_run_is_the_simulated_run(
    mpl_result: RenderResult, small_config: CaptureConfig
) -> None:
    ref = simulate(None, CLOSE_S, SEED, config=small_config)
    assert ref.close_time_s == pytest.approx(CLOSE_S) and ref.noise["close_delay_s"] != 0.0
    assert mpl_result.outcome.physics_fields() == ref.physics_fields()
    other_seed = simulate(None, CLOSE_S, SEED + 1, config=small_config)
    assert mpl_result.outcome.physics_fields() != other_seed.physics_fields()


@pytest.mark.slow  # renders a physics run
def test_explicit_times(small_config: CaptureConfig) -> None:
    res = _render(small_config, times_s=[0.0, 1.0, 1e3], backend="matplotlib")
    assert res.times_s[:2] == pytest.approx([0.0, 1.0])
    assert res.times_s[2] == pytest.approx(res.outcome.end_time_s)  # after the end: last state
    with pytest.raises(ValueError, match="not both"):
        _render(small_config, times_s=[0.0], n_frames=2)


@pytest.mark.slow  # renders a physics run
def test_mujoco_backend(small_config: CaptureConfig, mpl_result: RenderResult) -> None:
    gl, reason = available_gl_platform()
    if gl is None:
        pytest.skip(f"no offscreen GL here: {reason}")
    res = _render(small_config, n_frames=3, backend="mujoco")
    assert res.backend == "mujoco" and res.gl_platform == gl
    _check_frames(res, 3)
    assert res.outcome.physics_fields() == mpl_result.outcome.physics_fields()


@pytest.mark.slow  # renders a physics run
def test_auto_falls_back_to_matplotlib_without_gl(
    small_config: CaptureConfig, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.setenv("MUJOCO_GL", "disable")
    assert available_gl_platform()[0] is None
    with caplog.at_level(logging.WARNING, logger="capture.render"):
        res = _render(small_config, n_frames=2, backend="auto")
    assert res.backend == "matplotlib"
    _check_frames(res, 2)
    assert any("using matplotlib" in r.getMessage() for r in caplog.records)
    with pytest.raises(RenderError, match="switched off"):
        _render(small_config, n_frames=2, backend="mujoco")


@pytest.mark.slow  # renders a physics run
def test_auto_falls_back_when_gl_rendering_fails(
    small_config: CaptureConfig, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("simulated GL failure")

    monkeypatch.setattr(render_mod, "available_gl_platform", lambda: ("egl", ""))
    monkeypatch.setattr(render_mod, "_render_mujoco", broken)
    with caplog.at_level(logging.WARNING, logger="capture.render"):
        res = _render(small_config, times_s=[0.0, 2.0], backend="auto")
    assert res.backend == "matplotlib" and len(res.frames) == 2
    assert any("simulated GL failure" in r.getMessage() for r in caplog.records)


@pytest.mark.slow  # renders a physics run
def test_gif_and_filmstrip_files(mpl_result: RenderResult, tmp_path: Path) -> None:
    gif = save_animation(mpl_result.frames, tmp_path / "run.gif", fps=5)
    with Image.open(gif) as im:
        assert im.n_frames == 4 and im.size == (W, H)
        assert im.info["duration"] == 200
        im.seek(3)
        last = np.asarray(im.convert("RGB"))
    # GIF palettes are lossy, so compare loosely with the last frame written.
    assert np.abs(last.astype(int) - mpl_result.frames[-1].astype(int)).mean() < 12.0

    png = save_filmstrip(mpl_result.frames, mpl_result.times_s, tmp_path / "strip.png", gap_px=4)
    with Image.open(png) as im:
        assert im.format == "PNG"
        assert im.size[0] == 4 * W + 5 * 4 and im.size[1] > H + 2 * 4
        strip = np.asarray(im.convert("RGB"))
    # Each frame is pasted below its label band, in order.
    label_h = im.size[1] - H - 8
    for k, frame in enumerate(mpl_result.frames):
        x0 = 4 + k * (W + 4)
        np.testing.assert_array_equal(strip[4 + label_h : 4 + label_h + H, x0 : x0 + W], frame)
    # The label band has dark (text) pixels on white.
    assert strip[4 : 4 + label_h, 4 : 4 + W].min() < 128


@pytest.mark.slow  # renders a physics run
def test_writer_errors(mpl_result: RenderResult, tmp_path: Path) -> None:
    with pytest.raises(RenderError, match="unsupported render file type"):
        check_output_path(tmp_path / "run.bmp")
    with pytest.raises(RenderError, match="does not exist"):
        check_output_path(tmp_path / "missing" / "run.gif")
    with pytest.raises(RenderError, match=r"\.gif or \.mp4"):
        save_animation(mpl_result.frames, tmp_path / "run.png")
    with pytest.raises(ValueError, match="no frames"):
        save_animation([], tmp_path / "run.gif")
    try:
        import imageio  # noqa: F401
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        with pytest.raises(RenderError, match="imageio-ffmpeg"):
            save_animation(mpl_result.frames, tmp_path / "run.mp4")
    else:
        save_animation(mpl_result.frames, tmp_path / "run.mp4")
        assert (tmp_path / "run.mp4").stat().st_size > 0


def _cli_args(model_toml: Path, out: Path) -> list[str]:
    render = ["--render", str(out), "--render-frames", "3", "--render-size", "64", "48"]
    return simulate_argv(
        model_toml, CLOSE_S, "--seed", str(SEED), *render, "--render-backend", "matplotlib"
    )


@pytest.mark.slow  # renders a physics run
@pytest.mark.parametrize("suffix", [".gif", ".png"])
def test_cli_render_writes_file(
    suffix: str, model_toml: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / f"run{suffix}"
    assert main(_cli_args(model_toml, out)) == 0
    text = capsys.readouterr().out
    assert "CQI" in text and f"render           : {out}" in text and "matplotlib" in text
    with Image.open(out) as im:
        if suffix == ".gif":
            assert im.n_frames == 3 and im.size == (64, 48)
        else:
            assert im.format == "PNG" and im.size[0] == 3 * 64 + 4 * 4


@pytest.mark.parametrize(
    ("name", "message"),
    [("run.bmp", "unsupported render file type '.bmp'"), ("no/dir/run.gif", "does not exist")],
)
def test_cli_bad_render_path_exits_2_before_simulating(
    name: str,
    message: str,
    model_toml: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def must_not_run(*args: object, **kwargs: object) -> None:
        raise AssertionError("simulated despite a bad --render path")

    monkeypatch.setattr(render_mod, "render_frames", must_not_run)
    monkeypatch.setattr("capture.sim.simulate_recorded", must_not_run)
    assert main(_cli_args(model_toml, tmp_path / name)) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert captured.out == "" and "\n" not in err
    assert err.startswith("tethernet: error: --render:") and message in err


def test_a_run_that_is_not_a_runspec_is_refused() -> None:
    with pytest.raises(TypeError, match="run must be a RunSpec, got Scenario"):
        render_frames(Scenario())  # type: ignore[arg-type]
