"""EXR layers and PNG previews: channel names, header, row order, atomic writes."""

import json

import numpy as np
import pytest
from conftest import require

from leopol_addon import __version__
from leopol_addon.errors import LeopolError
from leopol_addon.imaging import meshes
from leopol_addon.imaging.camera import Camera, rotation_from_view
from leopol_addon.imaging.image import StokesImage
from leopol_addon.imaging.lights import DirectionalLight
from leopol_addon.imaging.render import RenderOptions, render_stokes
from leopol_addon.io import exr as exr_mod
from leopol_addon.io.exr import CHANNELS, image_from_exr, read_stokes_exr, write_stokes_exr
from leopol_addon.io.previews import write_previews

EXPECTED = {
    "Stokes.S0", "Stokes.S1", "Stokes.S2", "Stokes.S3", "DOP.V", "AoP.V", "DoCP.V", "Mask.V",
    "MaterialIndex.V", "FaceIndex.V", "Polarizer.I0", "Polarizer.I45", "Polarizer.I90",
    "Polarizer.I135",
}


@pytest.fixture(scope="module")
def rendered() -> StokesImage:
    scene = meshes.satellite(subdivisions=1)
    kv = np.array([0.9, -0.6, 0.5]) / np.linalg.norm([0.9, -0.6, 0.5])
    cam = Camera(15 * kv, rotation_from_view(kv), 96, 64, projection="orthographic",
                 ortho_scale=11.0)
    return render_stokes(scene, cam, DirectionalLight([-0.7, 0.5, 0.5]),
                         RenderOptions(samples=2, adaptive=True),
                         metadata={"wavelength_nm": 550.0, "time_utc": "2024-03-20T12:00:00Z"})


def test_exr_round_trip_channels_and_header(tmp_path, rendered):
    require("OpenEXR")
    path = write_stokes_exr(rendered, tmp_path / "out" / "sat.exr")
    assert path.is_file()
    ch, header = read_stokes_exr(path)
    assert set(ch) == EXPECTED and set(CHANNELS) == EXPECTED
    for name, arr in ch.items():
        assert arr.dtype == np.float32 and arr.shape == (64, 96), name
    for i in range(4):
        assert np.array_equal(ch[f"Stokes.S{i}"], rendered.S[..., i])
    assert np.allclose(ch["DOP.V"], rendered.dop(), atol=1e-7)
    assert np.array_equal(np.isnan(ch["AoP.V"]), np.isnan(rendered.aop_deg()))
    assert np.array_equal(ch["FaceIndex.V"], rendered.face_index.astype(np.float32))
    assert np.array_equal(ch["Mask.V"], rendered.mask)
    i0, i90 = ch["Polarizer.I0"], ch["Polarizer.I90"]
    assert np.allclose(i0 - i90, rendered.S[..., 1], atol=1e-9)
    for key in ("leopol.version", "leopol.fidelity", "leopol.wavelength_nm", "leopol.camera",
                "leopol.light", "leopol.model", "leopol.render", "leopol.metadata"):
        assert isinstance(header[key], str), key
    assert header["leopol.version"] == __version__
    assert header["leopol.fidelity"] == "per_face"
    assert header["leopol.wavelength_nm"] == "550.0"
    assert json.loads(header["leopol.camera"])["projection"] == "orthographic"
    assert header["metadata"]["time_utc"] == "2024-03-20T12:00:00Z"
    assert header["metadata"]["render"]["adaptive"] is True
    back = image_from_exr(path)
    assert np.array_equal(back.S, rendered.S) and np.array_equal(back.face_index,
                                                                 rendered.face_index)
    assert not [p for p in path.parent.iterdir() if p.name != "sat.exr"]  # no temp files


def test_exr_row_zero_is_the_top_scanline(tmp_path):
    """A marker in the top row of the array lands in scanline y = 0 (the top of the EXR
    display window), read back scanline by scanline through the legacy InputFile API."""
    OpenEXR = require("OpenEXR")
    Imath = require("Imath")
    S = np.zeros((5, 7, 4), np.float32)
    S[0, 2] = [3.0, 1.0, 0.0, 0.0]
    path = write_stokes_exr(StokesImage.from_stokes(S), tmp_path / "marker.exr")
    f = OpenEXR.InputFile(str(path))
    hdr = f.header()
    dw = hdr["dataWindow"]
    assert (dw.min.x, dw.min.y, dw.max.x, dw.max.y) == (0, 0, 6, 4)
    float_type = Imath.PixelType(Imath.PixelType.FLOAT)
    rows = [np.frombuffer(f.channel("Stokes.S0", float_type, y, y), np.float32)
            for y in range(5)]
    f.close()
    assert rows[0].tolist() == [0, 0, 3.0, 0, 0, 0, 0]
    assert all(not r.any() for r in rows[1:])
    assert str(hdr["lineOrder"]) in ("INCREASING_Y", "0")


def test_unwritable_path_raises_and_leaves_no_file(tmp_path, rendered):
    require("OpenEXR")
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    with pytest.raises(LeopolError, match="cannot write the EXR"):
        write_stokes_exr(rendered, blocker / "sub" / "x.exr")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


def test_failed_write_leaves_no_partial_file(tmp_path, rendered, monkeypatch):
    OpenEXR = require("OpenEXR")

    class Failing:
        def __init__(self, header, channels):
            pass

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def write(self, name):
            with open(name, "wb") as fh:
                fh.write(b"\x76\x2f\x31\x01 half an EXR")
            raise RuntimeError("disk full")

    class FakeModule:
        ZIP_COMPRESSION = OpenEXR.ZIP_COMPRESSION
        scanlineimage = OpenEXR.scanlineimage
        File = Failing

    monkeypatch.setattr(exr_mod, "_openexr", lambda: FakeModule)
    target = tmp_path / "x.exr"
    with pytest.raises(LeopolError, match="disk full"):
        write_stokes_exr(rendered, target)
    assert list(tmp_path.iterdir()) == []


def test_previews_written_atomically(tmp_path, rendered):
    require("matplotlib")
    paths = write_previews(rendered, tmp_path, "sat")
    assert set(paths) == {"intensity", "dop", "aop", "fusion"}
    for p in paths.values():
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 2000
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in paths.values())
    blocker = tmp_path / "f"
    blocker.write_text("x")
    with pytest.raises(LeopolError, match="cannot write the preview"):
        write_previews(rendered, blocker / "d", "sat", which=("dop",))
    with pytest.raises(LeopolError, match="unknown previews"):
        write_previews(rendered, tmp_path, which=("depth",))


def test_read_missing_file(tmp_path):
    with pytest.raises(LeopolError, match="no such EXR"):
        read_stokes_exr(tmp_path / "nope.exr")


@pytest.mark.parametrize("compression", ["none", "piz", "rle", "zips"])
def test_other_lossless_compressions_round_trip(tmp_path, rendered, compression):
    require("OpenEXR")
    path = write_stokes_exr(rendered, tmp_path / f"{compression}.exr", compression=compression)
    back = image_from_exr(path)
    assert np.array_equal(back.S, rendered.S) and np.array_equal(back.mask, rendered.mask)
    with pytest.raises(LeopolError, match="compression"):
        write_stokes_exr(rendered, tmp_path / "x.exr", compression="dwaa")


def test_precomputed_channels_are_written_and_left_as_they_were(tmp_path):
    """A render computes the channel arrays once for its main EXR and the Blender companion:
    ``channels=`` writes the same file as computing them inside, and the caller's dict still
    holds its arrays afterwards (OpenEXR's binding converts a dict it is given in place)."""
    from leopol_addon.io.exr import read_stokes_exr, stokes_channels, write_stokes_exr
    from leopol_addon.io.exr_numpy import write_stokes_exr_any

    rng = np.random.default_rng(11)
    S = rng.normal(size=(12, 9, 4)).astype(np.float32)
    S[..., 0] = np.abs(S[..., 0]) + 1.0
    image = StokesImage.from_stokes(S, {})
    channels = stokes_channels(image)
    write_stokes_exr(image, tmp_path / "a.exr", channels=channels)
    assert all(isinstance(v, np.ndarray) for v in channels.values())
    write_stokes_exr_any(image, tmp_path / "b.exr", channel_names={"Stokes.S0": "X.S0.V"},
                         channels=channels)
    write_stokes_exr(image, tmp_path / "c.exr")
    a, _ = read_stokes_exr(tmp_path / "a.exr")
    b, _ = read_stokes_exr(tmp_path / "b.exr")
    c, _ = read_stokes_exr(tmp_path / "c.exr")
    for name in c:
        np.testing.assert_array_equal(a[name], c[name])
    np.testing.assert_array_equal(b["X.S0.V"], c["Stokes.S0"])
