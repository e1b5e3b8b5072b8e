"""``polarimetry``: four polarizer images → Stokes/DOP/AoP/fusion, through the CLI."""

import json

import numpy as np
import pytest

from leopol_addon.cli import main
from leopol_addon.imaging.image import StokesImage
from leopol_addon.io.exr import read_stokes_exr, write_stokes_exr
from leopol_addon.optics.stokes import polarizer_images


def _field(h=24, w=32):
    """A Stokes field with a bright polarized half (P = 0.6, AoP 30°) and an unpolarized half."""
    s = np.zeros((h, w, 4))
    s[..., 0] = 1.0
    s[:, : w // 2, 1] = 0.6 * np.cos(np.radians(60))
    s[:, : w // 2, 2] = 0.6 * np.sin(np.radians(60))
    return s


def test_frames_from_npy_give_exact_dop_and_aop(tmp_path):
    s = _field()
    imgs = polarizer_images(s)
    paths = []
    for angle in (0.0, 45.0, 90.0, 135.0):
        p = tmp_path / f"I{int(angle)}.npy"
        np.save(p, imgs[angle])
        paths.append(str(p))
    assert main(["polarimetry", "--frames", *paths, "--out", str(tmp_path / "o")]) == 0
    channels, _ = read_stokes_exr(tmp_path / "o" / "polarimetry.exr")
    np.testing.assert_allclose(channels["DOP.V"][:, :16], 0.6, atol=1e-6)
    np.testing.assert_allclose(channels["AoP.V"][:, :16], 30.0, atol=1e-4)
    np.testing.assert_allclose(channels["DOP.V"][:, 16:], 0.0, atol=1e-7)
    for name in ("intensity", "dop", "aop", "fusion"):
        assert (tmp_path / "o" / f"polarimetry_{name}.png").stat().st_size > 1000
    summary = json.loads((tmp_path / "o" / "polarimetry.json").read_text())
    assert summary["valid"] == s.shape[0] * s.shape[1]


def test_from_leopol_exr_with_simulated_photons_shows_and_corrects_bias(tmp_path):
    src = tmp_path / "render.exr"
    write_stokes_exr(StokesImage.from_stokes(_field(64, 64)), src)
    out = tmp_path / "noisy"
    assert main(["polarimetry", "--from-exr", str(src), "--photons", "200", "--read-noise", "2",
                 "--snr-min", "0", "--out", str(out)]) == 0
    channels, _ = read_stokes_exr(out / "polarimetry.exr")
    unpol = channels["DOP.V"][:, 32:]
    sigma_p = np.sqrt(2 * (100 + 4)) / 200  # S0 = 200 e⁻: var S1 = I0 + I90 + 2 read²
    assert unpol.mean() == pytest.approx(sigma_p * np.sqrt(np.pi / 2), rel=0.08)  # Rayleigh bias
    summary = json.loads((out / "polarimetry.json").read_text())
    assert summary["mean_dop_corrected"] < summary["mean_dop_raw"]


@pytest.mark.parametrize(
    ("extra", "message"),
    [(["--frames", "a.npy", "b.npy", "c.npy", "d.npy"], "no such image file"),
     ([], "either --frames"),
     (["--from-exr", "nope.exr"], "no such EXR file")],
)
def test_bad_input_exit_2(tmp_path, capsys, extra, message):
    assert main(["polarimetry", *extra, "--out", str(tmp_path / "o")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_shape_mismatch(tmp_path, capsys):
    paths = []
    for i, shape in enumerate([(4, 4), (4, 4), (4, 4), (4, 5)]):
        p = tmp_path / f"f{i}.npy"
        np.save(p, np.ones(shape))
        paths.append(str(p))
    assert main(["polarimetry", "--frames", *paths, "--out", str(tmp_path / "o")]) == 2
    assert "differ in shape" in capsys.readouterr().err


def _npy_frames(tmp_path, s=None):
    s = _field() if s is None else s
    imgs = polarizer_images(s)
    paths = []
    for angle in (0.0, 45.0, 90.0, 135.0):
        p = tmp_path / f"I{int(angle)}.npy"
        np.save(p, imgs[angle])
        paths.append(str(p))
    return paths


@pytest.mark.parametrize(("extra", "message"), [
    (["--photons", "inf"], "--photons must be in (0, 1e+12] electrons (got inf)"),
    (["--photons", "1e30"], "--photons must be in (0, 1e+12] electrons (got 1e+30)"),
    (["--photons", "nan"], "--photons must be in"),
    (["--photons", "100", "--gain", "inf"], "--gain must be in (0, 1e+09] e-/ADU (got inf)"),
    (["--photons", "100", "--seed", "-1"], "--seed must be an integer in [0, "),
    (["--snr-min", "inf"], "--snr-min must be in [0, 1e+09] (got inf)"),
    (["--snr-min", "-1"], "--snr-min must be in [0, 1e+09]"),
    # without --photons/--gain these were silently ignored
    (["--read-noise", "-1"], "--read-noise must be in [0, 1e+09] electrons rms (got -1.0)"),
    (["--read-noise", "nan"], "--read-noise must be in"),
    (["--full-well", "-5"], "--full-well must be in (0, inf) ADU (got -5.0)"),
    (["--full-well", "inf"], "--full-well must be in (0, inf) ADU (got inf)"),
])
def test_bad_flags_one_line_exit_2_nothing_written(tmp_path, capsys, extra, message):
    paths = _npy_frames(tmp_path)
    out = tmp_path / "o"
    assert main(["polarimetry", "--frames", *paths, *extra, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("leopol: error: ") and err.count("\n") == 1 and message in err
    assert not out.exists()


def test_non_image_file_named_png_is_one_line(tmp_path, capsys):
    fake = tmp_path / "frame.png"
    fake.write_text("not an image")
    out = tmp_path / "o"
    assert main(["polarimetry", "--frames", *[str(fake)] * 4, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot read the image" in err and "frame.png" in err
    assert not out.exists()


def test_non_finite_frame_is_refused_before_simulating(tmp_path, capsys):
    s = _field()
    s[0, 0, 0] = np.nan
    paths = _npy_frames(tmp_path, s)
    out = tmp_path / "o"
    assert main(["polarimetry", "--frames", *paths, "--photons", "100", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "NaN or infinite" in err
    assert not out.exists()


def _strict_json(path):
    def refuse(name):
        raise AssertionError(f"{name} is not JSON")
    return json.loads(path.read_text(), parse_constant=refuse)


def test_summary_is_strict_json_for_noise_free_frames(tmp_path):
    """Noise-free frames have an infinite SNR; the summary says null (it wrote Infinity)."""
    out = tmp_path / "o"
    assert main(["polarimetry", "--frames", *_npy_frames(tmp_path), "--out", str(out)]) == 0
    summary = _strict_json(out / "polarimetry.json")
    assert summary["sensor"] is None and summary["median_snr"] is None
    assert summary["mean_dop_raw"] == pytest.approx(0.3, abs=1e-9)  # half at 0.6, half at 0


def test_read_noise_alone_defines_a_sensor(tmp_path):
    """--read-noise without --photons/--gain is used (a sensor of gain 1), not ignored: S0 is
    1 e-, its variance with 10 e- read noise ~100 e-², so SNR ~0.1 < --snr-min 3 masks every
    pixel (without the sensor every pixel is valid, as the test above shows)."""
    out = tmp_path / "o"
    assert main(["polarimetry", "--frames", *_npy_frames(tmp_path), "--read-noise", "10",
                 "--out", str(out)]) == 0
    summary = _strict_json(out / "polarimetry.json")
    assert summary["sensor"] == {"gain_e_per_adu": 1.0, "read_noise_e": 10.0,
                                 "full_well_adu": None}
    assert summary["valid"] == 0
