"""leopol's numpy EXR writer (``io/exr_numpy.py``) read back by the OpenEXR library."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import require

from leopol_addon.errors import LeopolError
from leopol_addon.imaging.image import StokesImage
from leopol_addon.io import exr_numpy
from leopol_addon.io.exr import CHANNELS, read_stokes_exr, write_stokes_exr

OpenEXR = require("OpenEXR")


def read_back(path):
    with OpenEXR.File(str(path), separate_channels=True) as f:
        header = dict(f.header())
        channels = {k: np.array(v.pixels) for k, v in f.channels().items()}
    return channels, header


@pytest.mark.parametrize("compression", ["zip", "none"])
@pytest.mark.parametrize("shape", [(1, 1), (16, 5), (37, 23), (100, 64)])
def test_round_trip_through_openexr(tmp_path, compression, shape):
    rng = np.random.default_rng(sum(shape))
    h, w = shape
    channels = {
        "Stokes.S0": rng.random(shape).astype(np.float32),
        "Polarizer.I45": rng.normal(size=shape).astype(np.float32),
        "AoP.V": np.where(rng.random(shape) < 0.3, np.nan, 45.0).astype(np.float32),
        "Mask.V": (np.arange(h * w).reshape(shape) % 3 == 0).astype(np.float32),
    }
    attrs = {"leopol.version": "0.1.0", "leopol.metadata": '{"µ": [1, 2]}',
             "an.attribute.name.longer.than.31.bytes": "needs the long-names flag"}
    path = exr_numpy.write_exr(tmp_path / "t.exr", channels, attrs, compression)
    got, header = read_back(path)
    assert set(got) == set(channels)
    for name, data in channels.items():
        assert got[name].dtype == np.float32 and got[name].shape == shape
        np.testing.assert_array_equal(got[name], data, err_msg=name)  # NaN == NaN here
    for key, value in attrs.items():
        assert header[key] == value
    expected = OpenEXR.ZIP_COMPRESSION if compression == "zip" else OpenEXR.NO_COMPRESSION
    assert header["compression"] == expected
    lo, hi = header["dataWindow"]
    assert list(lo) == [0, 0] and list(hi) == [w - 1, h - 1]


def test_zip_compresses_and_falls_back_to_raw_blocks():
    flat = {"V": np.zeros((64, 64), np.float32)}
    raw = len(exr_numpy.encode_exr(flat, compression="none"))
    assert len(exr_numpy.encode_exr(flat, compression="zip")) < raw / 20
    noise = np.random.default_rng(0).integers(0, 2**32, (16, 64), dtype=np.uint32)
    block = noise.view(np.float32).tobytes()
    blocks = np.frombuffer(block, np.uint8).reshape(1, -1)
    assert exr_numpy._zip_blocks(blocks) == [block]  # incompressible: stored raw, as OpenEXR


def test_zip_chunks_decode_with_openexr_for_any_height(tmp_path):
    """Whole 16-line chunks and a shorter last one (height 37) read back bit for bit."""
    import OpenEXR

    rng = np.random.default_rng(5)
    a = np.zeros((37, 23), np.float32)
    a[5:30, 3:20] = rng.normal(size=(25, 17))
    path = exr_numpy.write_exr(tmp_path / "h.exr", {"A.V": a, "B.V": 2 * a})
    with OpenEXR.File(str(path)) as f:
        ch = f.channels()
        np.testing.assert_array_equal(ch["A.V"].pixels, a)
        np.testing.assert_array_equal(ch["B.V"].pixels, 2 * a)


def test_stokes_exr_equals_the_openexr_writers(tmp_path, monkeypatch):
    rng = np.random.default_rng(3)
    S = rng.normal(size=(20, 30, 4)).astype(np.float32)
    S[..., 0] = np.abs(S[..., 0]) + 2.0
    S[:4] = 0.0  # background rows
    image = StokesImage(S, (S[..., 0] > 0).astype(np.float32),
                        np.where(S[..., 0] > 0, 1, -1).astype(np.int32),
                        np.where(S[..., 0] > 0, 7, -1).astype(np.int32),
                        {"wavelength_nm": 550.0, "render": {"fidelity": "per_face"}})
    write_stokes_exr(image, tmp_path / "ref.exr")
    monkeypatch.setattr(exr_numpy, "_openexr_writes", False)  # as in Debian's Blender 3.4
    _, writer = exr_numpy.write_stokes_exr_any(image, tmp_path / "np.exr")
    assert writer == "leopol numpy writer"
    ref, ref_header = read_stokes_exr(tmp_path / "ref.exr")
    got, got_header = read_stokes_exr(tmp_path / "np.exr")
    assert set(got) == set(ref) == set(CHANNELS)
    for name in CHANNELS:
        np.testing.assert_array_equal(got[name], ref[name], err_msg=name)
    assert {k: v for k, v in got_header.items() if k.startswith("leopol.")} == \
        {k: v for k, v in ref_header.items() if k.startswith("leopol.")}
    renamed = {c: c + ".X" for c in CHANNELS}
    exr_numpy.write_stokes_exr_any(image, tmp_path / "renamed.exr", channel_names=renamed)
    again, _ = read_back(tmp_path / "renamed.exr")
    assert set(again) == set(renamed.values())
    np.testing.assert_array_equal(again["Stokes.S0.X"], ref["Stokes.S0"])


def test_openexr_writes_here_and_bad_input(tmp_path):
    assert exr_numpy.openexr_writes() is True  # this Python's OpenEXR is not shadowed
    with pytest.raises(LeopolError, match="one shape"):
        exr_numpy.encode_exr({"A": np.zeros((2, 2)), "B": np.zeros((2, 3))})
    with pytest.raises(LeopolError, match="at least one channel"):
        exr_numpy.encode_exr({})
    with pytest.raises(LeopolError, match="compression"):
        exr_numpy.encode_exr({"A": np.zeros((2, 2))}, compression="piz")
    (tmp_path / "file").write_text("x")
    with pytest.raises(LeopolError, match="cannot write"):
        exr_numpy.write_exr(tmp_path / "file" / "a.exr", {"A": np.zeros((2, 2))})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]
