"""``python -m leopol_addon polarimetry``: DOP, AoP and fusion images from four polarizer images
(the paper's Sec. VI, Figs. 8 and 10), with an optional sensor noise model.

Input: either four image files (``--frames I0 I45 I90 I135``; ``.npy``, ``.exr`` — its ``Y``,
``V`` or ``R`` channel, or its only one — or any format matplotlib reads, colour averaged to
grey), or the ``Polarizer.I*`` layers of a leopol EXR (``--from-exr``). ``--photons N`` simulates
a detector on the way (the brightest S0 becomes N electrons; shot and read noise, full well), to
show the low-signal DOP bias and its correction (:mod:`leopol_addon.imaging.measured`).

Output (``--out DIR``): ``<stem>.exr`` with leopol's layers computed from the frames (raw
estimates), ``<stem>_{intensity,dop,aop,fusion}.png`` from the bias-corrected Stokes vector
(linear part scaled by P_c/P̂; masked pixels unpolarized), and ``<stem>.json`` with the counts
and mean DOP (raw and corrected) over valid pixels.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..errors import LeopolError
from ..optics.stokes import stokes_from_polarizers
from ..validate import bounded_text, integer_in, non_negative, positive
from .image import StokesImage
from .measured import SensorModel, analyse_frames, simulate_frames

_EXR_GREY_CHANNELS = ("Y", "V", "R")
#: Largest ``--photons`` (electrons in the brightest pixel): beyond it the Poisson sampler
#: loses integer precision (numpy refuses λ near 1e19) long before any detector saturates.
MAX_PHOTONS_E = 1e12
#: Largest ``--gain`` (e-/ADU) and ``--read-noise`` (e) accepted.
MAX_GAIN_E_PER_ADU = 1e9
MAX_READ_NOISE_E = 1e9
#: Largest ``--snr-min`` (a threshold above it masks every pixel of any real image).
MAX_SNR_MIN = 1e9


def load_frame(path: Path) -> np.ndarray:
    """A 2-D float image from ``.npy``, ``.exr`` or a matplotlib-readable file."""
    if not path.is_file():
        raise LeopolError(f"no such image file: {str(path)!r}")
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            img = np.load(path, allow_pickle=False)
        elif suffix == ".exr":
            from ..io.exr import read_stokes_exr

            channels, _ = read_stokes_exr(path)
            names = [c for c in _EXR_GREY_CHANNELS if c in channels] or list(channels)
            if len(channels) != 1 and not any(c in channels for c in _EXR_GREY_CHANNELS):
                raise LeopolError(f"{str(path)!r} has channels {sorted(channels)}: expected one "
                                  f"of {_EXR_GREY_CHANNELS} or a single channel")
            img = channels[names[0]]
        else:
            import matplotlib.image as mpimg

            img = mpimg.imread(path)
    except LeopolError:
        raise
    except Exception as err:  # noqa: BLE001 - any reader failure (PIL raises SyntaxError too)
        raise LeopolError(f"cannot read the image {bounded_text(str(path))}: "
                          f"{bounded_text(str(err))}") from None
    img = np.asarray(img, dtype=float)
    if img.ndim == 3:  # RGB(A): grey = mean of the colour channels
        img = img[..., :3].mean(axis=-1)
    if img.ndim != 2:
        raise LeopolError(f"{str(path)!r} is not a 2-D image (shape {img.shape})")
    return img


def _frames_from_exr(path: Path) -> list[np.ndarray]:
    from ..io.exr import read_stokes_exr

    channels, _ = read_stokes_exr(path)
    names = ["Polarizer.I0", "Polarizer.I45", "Polarizer.I90", "Polarizer.I135"]
    missing = [n for n in names if n not in channels]
    if missing:
        raise LeopolError(f"{str(path)!r} has no polarizer layers {missing}")
    return [np.asarray(channels[n], dtype=float) for n in names]


def _finite_or_none(value: float) -> float | None:
    """A JSON-able number: ``float(value)``, or None where it is NaN or infinite."""
    x = float(value)
    return x if np.isfinite(x) else None


def check_args(args: argparse.Namespace) -> SensorModel | None:
    """Validate the flags of ``polarimetry`` before anything is read or written; returns the
    sensor model (None without any sensor flag). Any of ``--photons``, ``--gain``,
    ``--read-noise``, ``--full-well`` defines a sensor (gain 1 e-/ADU unless given), so none of
    them is ignored."""
    if (args.frames is None) == (args.from_exr is None):
        raise LeopolError("give either --frames I0 I45 I90 I135 or --from-exr FILE")
    if args.photons is not None:
        positive("--photons", args.photons, "electrons", maximum=MAX_PHOTONS_E)
    gain = 1.0 if args.gain is None else positive("--gain", args.gain, "e-/ADU",
                                                  maximum=MAX_GAIN_E_PER_ADU)
    read_noise = 0.0 if args.read_noise is None else non_negative(
        "--read-noise", args.read_noise, "electrons rms", maximum=MAX_READ_NOISE_E)
    full_well = None if args.full_well is None else positive("--full-well", args.full_well,
                                                             "ADU")
    non_negative("--snr-min", args.snr_min, maximum=MAX_SNR_MIN)
    integer_in("--seed", args.seed, 0, 2**64 - 1)
    if all(v is None for v in (args.photons, args.gain, args.read_noise, args.full_well)):
        return None
    return SensorModel(gain=gain, read_noise_e=read_noise, full_well_adu=full_well)


def cmd_polarimetry(args: argparse.Namespace) -> int:
    from ..io.transaction import check_name, check_output_dir

    sensor = check_args(args)
    check_output_dir(args.out, "--out")  # before any work (io.transaction)
    check_name(args.stem, "--stem")
    frames = (_frames_from_exr(args.from_exr) if args.from_exr is not None
              else [load_frame(Path(p)) for p in args.frames])
    for name, frame in zip(("I0", "I45", "I90", "I135"), frames, strict=True):
        if not np.all(np.isfinite(frame)):
            raise LeopolError(f"the polarizer image {name} contains NaN or infinite values")
    if args.photons is not None:
        s_true = stokes_from_polarizers(*frames)
        peak = float(s_true[..., 0].max())
        if peak <= 0:
            raise LeopolError("the frames are all dark: nothing to simulate")
        adu_per_unit = args.photons / peak / sensor.gain
        sim = simulate_frames(s_true, sensor, scale_adu=adu_per_unit,
                              rng=np.random.default_rng(args.seed))
        frames = [sim[a] for a in (0.0, 45.0, 90.0, 135.0)]
    res = analyse_frames(*frames, sensor=sensor, snr_min=args.snr_min)

    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(res.dop_raw > 0, res.dop / res.dop_raw, 0.0)
    corrected = res.stokes.copy()
    corrected[..., 1] *= ratio
    corrected[..., 2] *= ratio
    meta = {"source": str(args.from_exr or args.frames), "sensor": None if sensor is None else
            {"gain_e_per_adu": sensor.gain, "read_noise_e": sensor.read_noise_e,
             "full_well_adu": sensor.full_well_adu}, "snr_min": args.snr_min,
            "simulated_photons": args.photons}
    from ..io.exr_numpy import write_stokes_exr_any
    from ..io.previews import write_previews
    from ..io.reports import write_json
    from ..io.transaction import OutputTransaction

    raw_image = StokesImage.from_stokes(res.stokes, meta)
    valid = res.valid
    summary = {
        **meta,
        "pixels": int(valid.size), "valid": int(valid.sum()),
        "saturated": int(res.saturated.sum()),
        "mean_dop_raw": _finite_or_none(res.dop_raw[valid].mean()) if valid.any() else None,
        "mean_dop_corrected": _finite_or_none(res.dop[valid].mean()) if valid.any() else None,
        # noise-free frames have an infinite SNR: JSON has no Infinity, so null
        "median_snr": _finite_or_none(np.median(res.snr[valid])) if valid.any() else None,
    }
    # all files together or none (a full disk or an interrupt leaves nothing)
    with OutputTransaction(args.out, param="--out", kind="polarimetry") as tx:
        _, writer = write_stokes_exr_any(raw_image, tx.path(f"{args.stem}.exr", "--stem"))
        write_previews(StokesImage.from_stokes(corrected, meta), tx.staging, args.stem)
        write_json(tx.path(f"{args.stem}.json", "--stem"), {**summary, "exr_writer": writer})
    written = tx.files
    for path in written:
        print(f"wrote {path}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``polarimetry`` to the ``python -m leopol_addon`` dispatcher."""
    p = subparsers.add_parser(
        "polarimetry", help="DOP/AoP/fusion images from four polarizer images",
        description="Stokes, DOP (raw and bias-corrected), AoP and the HSV fusion image from "
                    "four polarizer images I0, I45, I90, I135 (paper Sec. VI).")
    src = p.add_argument_group("input (one of)")
    src.add_argument("--frames", nargs=4, metavar=("I0", "I45", "I90", "I135"),
                     help="four image files (.npy, .exr, .png, ...)")
    src.add_argument("--from-exr", type=Path, metavar="FILE",
                     help="the Polarizer.I* layers of a leopol EXR")
    s = p.add_argument_group("sensor (optional; without it the frames are taken as noise-free)")
    s.add_argument("--photons", type=float, metavar="N",
                   help="simulate a detector: the brightest S0 becomes N electrons")
    s.add_argument("--gain", type=float, metavar="E_PER_ADU",
                   help="electrons per ADU (default 1 when a sensor is defined)")
    s.add_argument("--read-noise", type=float, default=None, metavar="E",
                   help="rms read noise in electrons (default 0); defines a sensor")
    s.add_argument("--full-well", type=float, metavar="ADU",
                   help="saturation level in ADU; defines a sensor")
    s.add_argument("--snr-min", type=float, default=3.0,
                   help="mask pixels whose S0 SNR is below this (default 3)")
    s.add_argument("--seed", type=int, default=0, help="noise seed for --photons (default 0)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--stem", default="polarimetry", help="output file stem")
    p.set_defaults(func=cmd_polarimetry)
