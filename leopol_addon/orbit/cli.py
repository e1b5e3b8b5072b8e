"""The ``pass`` command: per-epoch geometry of a satellite pass.

::

    python -m leopol_addon pass --tle sample_scenes/tles/leo_2024-10.tle --name "ISS (ZARYA)" \\
        --site Greenwich --start 2024-10-07T13:06:00Z --end 2024-10-07T13:19:00Z --step-s 30 \\
        --attitude nadir --json

With ``--json`` the output is **one JSON array** with one object per epoch, the fields of
:meth:`~leopol_addon.orbit.passes.PassGeometry.records` (``time``, ``az_deg``, ``el_deg``,
``range_km``, ``range_rate_km_s``, ``sun_az_deg``, ``sun_el_deg``, ``phase_angle_deg``,
``sunlit_fraction``, ``twilight``, ``visible``, ``k_s``, ``k_v`` as 3-lists in the body frame,
``wing_angle_deg``). Without it, a table. ``--passes`` lists rise/culmination/set instead.
Bad input raises LeopolError (exit status 2, one line on stderr).
"""

from __future__ import annotations

import argparse
import json
import sys

from ..errors import LeopolError
from ..validate import bounded_text, finite, in_range, positive
from .attitude import AttitudeSpec
from .passes import Observatory, find_passes, get_observatory, pass_geometry, time_grid
from .tle import DEFAULT_MAX_EPOCH_AGE_DAYS, load_tle_file, select_tle


def _quaternion(text: str) -> tuple[float, float, float, float]:
    try:
        parts = tuple(float(p) for p in text.replace(" ", "").split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected W,X,Y,Z numbers (got {bounded_text(text)})") from None
    if len(parts) != 4:
        raise argparse.ArgumentTypeError(
            f"expected 4 numbers W,X,Y,Z (got {bounded_text(text)})")
    return parts  # type: ignore[return-value]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``pass`` command."""
    p = subparsers.add_parser(
        "pass", help="satellite pass geometry (az/el/range, Sun, phase, shadow, k_s/k_v)",
        description="Per-epoch geometry of a satellite seen from an observatory, from a TLE. "
                    "Times are ISO 8601 UTC. Angles in degrees.")
    p.add_argument("--tle", required=True, metavar="FILE", help="TLE file (2- or 3-line sets)")
    p.add_argument("--name", metavar="SAT",
                   help="satellite name or catalog number (needed if the file has several)")
    p.add_argument("--site", metavar="NAME",
                   help="observatory preset (leopol_addon/orbit/data/observatories.json)")
    p.add_argument("--lat", type=float, metavar="DEG", help="site geodetic latitude (WGS84, deg N)")
    p.add_argument("--lon", type=float, metavar="DEG", help="site longitude (deg E)")
    p.add_argument("--height-m", type=float, metavar="M",
                   help="site height above the ellipsoid (m)")
    p.add_argument("--start", required=True, metavar="ISO", help="first epoch, UTC")
    p.add_argument("--end", required=True, metavar="ISO", help="last epoch, UTC (inclusive)")
    p.add_argument("--step-s", type=float, required=True, metavar="S", help="time step, seconds")
    p.add_argument("--dut1", type=float, default=0.0, metavar="S",
                   help="UT1-UTC in seconds (IERS Bulletin A; default 0)")
    p.add_argument("--attitude", default="nadir", choices=("nadir", "sun_pointing", "inertial"),
                   help="body frame for k_s/k_v (default nadir = LVLH: +X velocity, +Z nadir)")
    p.add_argument("--quaternion", type=_quaternion, metavar="W,X,Y,Z",
                   help="body->TEME quaternion for --attitude inertial")
    p.add_argument("--max-epoch-age-days", type=float, default=DEFAULT_MAX_EPOCH_AGE_DAYS,
                   metavar="D",
                   help="refuse times farther than this from the TLE epoch (default 30)")
    p.add_argument("--min-el", type=float, default=0.0, metavar="DEG",
                   help="'visible' needs elevation above this (default 0)")
    p.add_argument("--max-sun-el", type=float, default=-6.0, metavar="DEG",
                   help="'visible' needs the Sun below this at the site (default -6)")
    p.add_argument("--visible-only", action="store_true", help="print only visible epochs")
    p.add_argument("--passes", action="store_true",
                   help="list passes (rise/culmination/set) in the interval instead")
    p.add_argument("--json", action="store_true", help="JSON array of records instead of a table")
    p.set_defaults(func=run)


def _site(args: argparse.Namespace) -> Observatory:
    coords = (args.lat, args.lon, args.height_m)
    if args.site is not None:
        if any(c is not None for c in coords):
            raise LeopolError("site: give either --site NAME or --lat/--lon/--height-m, not both")
        return get_observatory(args.site)
    if args.lat is None or args.lon is None:
        raise LeopolError("site: give --site NAME or both --lat and --lon (and --height-m)")
    return Observatory("custom", args.lat, args.lon, args.height_m or 0.0)


#: Time step limits of ``--step-s`` (seconds): the grid has millisecond resolution, and a step
#: beyond ~31.7 years is larger than any TLE's validity.
MIN_STEP_S, MAX_STEP_S = 1e-3, 1e9
#: Largest ``--max-epoch-age-days`` (days): SGP4 element sets are fitted over days, not
#: centuries.
MAX_EPOCH_AGE_LIMIT_DAYS = 36525.0


def check_args(args: argparse.Namespace) -> None:
    """Validate the numeric flags of ``pass`` (LeopolError naming the flag; nothing clamped)."""
    in_range("--step-s", args.step_s, MIN_STEP_S, MAX_STEP_S, "s")
    in_range("--min-el", args.min_el, -90.0, 90.0, "deg")
    in_range("--max-sun-el", args.max_sun_el, -90.0, 90.0, "deg")
    positive("--max-epoch-age-days", args.max_epoch_age_days, "days",
             maximum=MAX_EPOCH_AGE_LIMIT_DAYS)
    finite("--dut1", args.dut1, "s")
    if args.lat is not None:
        in_range("--lat", args.lat, -90.0, 90.0, "deg")
    if args.lon is not None:
        in_range("--lon", args.lon, -180.0, 360.0, "deg")
    if args.height_m is not None:
        finite("--height-m", args.height_m, "m")
    if args.quaternion is not None:
        for c in args.quaternion:
            finite("--quaternion", c)


def run(args: argparse.Namespace) -> int:
    """Execute ``pass``; returns the exit status."""
    check_args(args)
    tle = select_tle(load_tle_file(args.tle), args.name)
    site = _site(args)
    if args.attitude == "inertial" and args.quaternion is None:
        raise LeopolError("quaternion: --attitude inertial needs --quaternion W,X,Y,Z")
    if args.attitude != "inertial" and args.quaternion is not None:
        raise LeopolError("quaternion: --quaternion is only used with --attitude inertial")
    spec = AttitudeSpec(args.attitude, quaternion_wxyz=args.quaternion)
    if args.passes:
        events = find_passes(tle, site, args.start, args.end, dut1_s=args.dut1,
                             min_el_deg=args.min_el, step_s=min(args.step_s, 60.0),
                             max_epoch_age_days=args.max_epoch_age_days)
        rows = [e.as_dict() for e in events]
        if args.json:
            json.dump(rows, sys.stdout, indent=1)
            sys.stdout.write("\n")
        else:
            print(f"# {tle.label} from {site.name} ({site.lat_deg:.5f}, {site.lon_deg:.5f}, "
                  f"{site.height_m:.0f} m)")
            print(f"{'rise':24s} {'culmination':24s} {'set':24s} {'max_el':>7s}")
            for r in rows:
                print(f"{r['rise'] or '(before start)':24s} {r['culmination']:24s} "
                      f"{r['set'] or '(after end)':24s} {r['max_el_deg']:7.2f}")
        return 0
    times = time_grid(args.start, args.end, args.step_s, max_epochs=200_000)
    geo = pass_geometry(tle, site, times, dut1_s=args.dut1, attitude=spec,
                        max_epoch_age_days=args.max_epoch_age_days, min_el_deg=args.min_el,
                        max_sun_el_deg=args.max_sun_el)
    records = geo.records(visible_only=args.visible_only)
    if args.json:
        json.dump(records, sys.stdout, indent=1)
        sys.stdout.write("\n")
        return 0
    print(f"# {tle.label} from {site.name} ({site.lat_deg:.5f}, {site.lon_deg:.5f}, "
          f"{site.height_m:.0f} m), attitude {spec.mode}, dUT1 {args.dut1:g} s")
    print(f"{'time (UTC)':24s} {'az':>7s} {'el':>6s} {'range_km':>9s} {'rdot':>7s} "
          f"{'sun_el':>6s} {'phase':>6s} {'lit':>5s} {'sky':12s} vis")
    for r in records:
        print(f"{r['time']:24s} {r['az_deg']:7.2f} {r['el_deg']:6.2f} {r['range_km']:9.2f} "
              f"{r['range_rate_km_s']:7.3f} {r['sun_el_deg']:6.2f} {r['phase_angle_deg']:6.2f} "
              f"{r['sunlit_fraction']:5.3f} {r['twilight']:12s} {'yes' if r['visible'] else 'no'}")
    return 0
