"""``meshtwin calibrate``: estimate a site's deployment errors from calibration samples and write
a calibrated site file."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from meshtwin.cli._common import (
    HelpFormatter,
    check_perception_args,
    perception_options,
    positive_int,
    seed_option,
    site_option,
)

__all__ = ["CALIBRATION_SUFFIX", "add_parser", "run"]

#: The estimates are written beside the calibrated site file, under its name with this suffix
#: instead of ``.json`` (``site.json`` -> ``site.calibration.json``); it also marks the site
#: file as this command's output, which a rerun may replace.
CALIBRATION_SUFFIX = ".calibration.json"

#: A site file whose BS lies farther than this from the dataset's BS GPS fix is another BS's
#: [m]: a consumer receiver's fix errs by a few metres, and two base stations of one street
#: stand at least tens of metres apart.
SITE_BS_MATCH_M = 10.0

_DESCRIPTION = """\
Estimate, from the first N samples of a dataset (their GPS fixes and the earlier fixes of
their passes, their measured L2 beam powers and their images), what the nominal site file
does not know: the installed BS heading's offset from the nominal one, the camera's yaw and
pitch against the array, how long a GPS fix lags its beam measurement, and each L2 beam's
steering offset and gain against the codebook model (from the line-of-sight samples, shrunk
towards the model as far as their noise requires). Writes a calibrated site file (give it to
build, build-site, simulate or adapt with --site) and the estimates with their standard errors
beside it (SITE.calibration.json). Uses the calibration samples only. Lens distortion is not
estimated (a site file's camera.lens_distortion, if given, is used as it is).
"""

_EPILOG = """\
examples:
  meshtwin calibrate data/synth31 --calibration 100 --out runs/synth31_site.json
  meshtwin build data/synth31 --index 150 --site runs/synth31_site.json --out runs/twin
"""


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Declare ``calibrate`` and its options."""
    p = subparsers.add_parser(
        "calibrate",
        help="estimate the BS heading, camera yaw/pitch and GPS lag from calibration samples",
        description=_DESCRIPTION,
        epilog=_EPILOG,
        formatter_class=HelpFormatter,
        parents=[
            site_option(
                "the nominal site file to calibrate (default: the dataset's site.json); it "
                "must be the dataset's BS (within 10 m of its BS GPS fix)"
            ),
            perception_options(
                ["oracle", "noisy"],
                "oracle",
                "perception of the calibration images, from the ground-truth sidecars of "
                "synthetic data: oracle (exact, default) or noisy (degraded by --noise)",
            ),
            seed_option("seed of the noisy perception (default 0)", default=None),
        ],
    )
    p.add_argument("dataset", metavar="DATASET_DIR", help="DeepSense-layout scenario folder")
    p.add_argument(
        "--calibration",
        type=positive_int,
        default=100,
        metavar="N",
        help="calibrate on the dataset's first N samples, in time order (default 100; at least 20)",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="SITE_FILE",
        help="the calibrated site file to write (.json); an existing file is replaced only "
        "if this command wrote it (its SITE.calibration.json beside it), else with --force",
    )
    p.add_argument(
        "--force", action="store_true", help="replace an existing --out file of another origin"
    )
    p.set_defaults(func=run)
    return p


def calibration_path(site_path: Path) -> Path:
    """The estimates' file beside a calibrated site file."""
    return site_path.with_name(site_path.name.removesuffix(".json") + CALIBRATION_SUFFIX)


def _check_out(out: Path, force: bool) -> None:
    if out.suffix != ".json":
        raise ValueError(f"--out {out}: expected a site file name ending in .json")
    if out.is_dir():
        raise ValueError(f"--out {out}: is a folder; expected a site file name")
    if not out.parent.is_dir():
        raise ValueError(f"--out {out}: its folder {out.parent} does not exist")
    if out.exists() and not calibration_path(out).exists() and not force:
        raise ValueError(
            f"--out {out}: an existing file that meshtwin calibrate did not write (no "
            f"{calibration_path(out).name} beside it); use --force to replace it"
        )


def _site_for(args: argparse.Namespace, ds):
    """The nominal site: --site or the dataset's, checked against the dataset's BS fix."""
    import numpy as np

    from meshtwin.data import load_site
    from meshtwin.gps import latlon_to_enu

    site = load_site(args.site) if args.site else ds.site
    if site is None:
        raise ValueError(f"{args.dataset}: the dataset has no site.json; give --site")
    fix = np.nanmedian(np.asarray(ds.bs_latlon_deg, dtype=np.float64), axis=0)
    if np.all(np.isfinite(fix)):
        east, north, _ = latlon_to_enu(*fix, *site.bs_latlon_deg)
        if np.hypot(east, north) > SITE_BS_MATCH_M:
            raise ValueError(
                f"{args.site or 'site.json'}: its BS is {np.hypot(east, north):.0f} m from the "
                f"dataset's BS GPS fix (expected within {SITE_BS_MATCH_M:g} m): a site file of "
                "another BS"
            )
    return site


def run(args: argparse.Namespace) -> int:
    """Calibrate on the first N samples, write the calibrated site and the estimates."""
    import dataclasses

    from meshtwin._io import atomic_write
    from meshtwin.data import read_scenario, save_site
    from meshtwin.sitecal import calibrate_site, calibrated_site

    noise = check_perception_args(args, args.perception)
    out = Path(args.out)
    _check_out(out, args.force)
    t0 = time.perf_counter()
    ds = read_scenario(args.dataset)
    site = _site_for(args, ds)
    ds = dataclasses.replace(ds, site=site)
    n = min(args.calibration, len(ds.index))
    rows = list(range(n))
    names = sorted(set(ds.scenario[r] for r in rows))
    if len(names) > 1:
        raise ValueError(
            f"{args.dataset}: the calibration samples come from {len(names)} sites "
            f"({', '.join(names[:3])}); calibrate one site at a time"
        )
    seed = 0 if args.seed is None else args.seed
    cal = calibrate_site(ds, rows, perception=args.perception, noise=noise, seed=seed)
    new = calibrated_site(site, cal)
    record = {
        "format": "meshtwin-site-calibration/1",
        "dataset": str(Path(args.dataset).resolve()),
        "rows": [0, n - 1],
        "perception": args.perception,
        "nominal": {
            "bs_heading_deg": site.bs_heading_deg,
            "camera_yaw_deg": site.camera_yaw_deg,
            "camera_tilt_deg": site.camera_tilt_deg,
            "ue_gps_lag_s": site.ue_gps_lag_s,
        },
        "estimates": cal.to_dict(),
        "seconds": time.perf_counter() - t0,
    }
    # the estimates first: a site file without them would look like another origin's
    with atomic_write(calibration_path(out)) as fh:
        json.dump(record, fh, indent=1)
    save_site(new, out)
    print(
        f"meshtwin calibrate: heading offset {cal.heading_offset_deg:+.2f} +- "
        f"{cal.heading_offset_sigma_deg:.2f} deg, GPS lag {1000 * cal.gps_lag_s:+.0f} +- "
        f"{1000 * cal.gps_lag_sigma_s:.0f} ms, camera yaw {cal.camera_yaw_deg:+.2f} +- "
        f"{cal.camera_yaw_sigma_deg:.2f} deg, pitch {cal.camera_pitch_deg:+.2f} +- "
        f"{cal.camera_pitch_sigma_deg:.2f} deg, {cal.used['codebook_beams']} beams' steering "
        f"and gain (main-lobe residual {cal.codebook_model_residual_db:.2f} -> "
        f"{cal.codebook_residual_db:.2f} dB), from {n} samples "
        f"({cal.used['heading_and_lag']} in line of sight); wrote {out} "
        f"({record['seconds']:.1f} s)"
    )
    return 0
