"""``meshtwin build-site``: the static twin of a site, fused from many frames of its camera."""

from __future__ import annotations

import argparse

from meshtwin.cli._common import (
    HelpFormatter,
    check_perception_args,
    meshing_config,
    meshing_options,
    out_option,
    perception_options,
    seed_option,
    site_option,
)
from meshtwin.cli._outdir import check_out, force_option

__all__ = ["add_parser", "run"]

_DESCRIPTION = """\
Build the site twin: the static part of the BS's surroundings (ground,
buildings, trees, poles, signs, parked vehicles), fused from many frames of
the fixed camera and meshed once. Vehicles and persons are masked out of each
frame; per pixel, a far quantile of the remaining ranges and the most frequent
static class fill what one frame hides. 'meshtwin build --site-twin SITE_DIR'
then adds each frame's vehicles, persons and UE. No look-ahead: for a test
sample, build from frames recorded before it (--before INDEX).
"""

_EPILOG = """\
examples:
  meshtwin build-site data/synth31 --frames 30 --out runs/site
  meshtwin build-site data/synth31 --before 40 --frames 20 --latest --out runs/site
  meshtwin build data/synth31 --index 40 --site-twin runs/site --out runs/twin
"""


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Declare ``build-site`` and its options."""
    p = subparsers.add_parser(
        "build-site",
        help="build the static site twin from many frames of the BS camera",
        description=_DESCRIPTION,
        epilog=_EPILOG,
        formatter_class=HelpFormatter,
        parents=[
            site_option("site file (BS pose, camera); default DATASET_DIR/site.json"),
            out_option(
                "folder to write the site twin to: created, or an earlier site twin whose "
                "files are replaced (other files kept); another non-empty folder needs --force"
            ),
            force_option(),
            perception_options(
                ["oracle", "noisy"],
                "oracle",
                "perception backend of the frames: oracle (ground-truth sidecars of "
                "synthetic data, default) or noisy (oracle degraded by --noise)",
            ),
            seed_option(
                "seed of the noisy backend (default 0; each frame's draw is mixed from it and "
                "the frame's sample index); an error with the oracle",
                default=None,
                group="perception",
            ),
            meshing_options(ue=False),
        ],
    )
    p.add_argument("dataset", metavar="DATASET_DIR", help="DeepSense-layout scenario folder")
    frames = p.add_argument_group("frames")
    frames.add_argument(
        "--frames",
        type=int,
        metavar="N",
        help="use at most N frames (default: every frame that qualifies)",
    )
    frames.add_argument(
        "--before",
        type=int,
        metavar="INDEX",
        help="use only frames whose sample index is below INDEX (no look-ahead for sample "
        "INDEX); default: no limit",
    )
    frames.add_argument(
        "--latest",
        action="store_true",
        help="take the N most recent qualifying frames instead of the first N",
    )
    frames.add_argument(
        "--quantile",
        type=float,
        default=0.8,
        metavar="Q",
        help="per-pixel range quantile of the static observations, in [0, 1] (default 0.8: "
        "far, robust to occluders perception missed)",
    )
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Select the frames, fuse and mesh them, save the site twin and print its summary."""
    import time

    from meshtwin.data import load_site, read_dataset
    from meshtwin.sitetwin import rows_before, site_twin_for_dataset
    from meshtwin.workflows import BuildError

    t0 = time.perf_counter()
    noise = check_perception_args(args, args.perception)
    check_out(args.out, "build-site", force=args.force)
    ds = read_dataset(args.dataset, site=load_site(args.site) if args.site else None)
    if ds.site is None:
        raise BuildError(f"{args.dataset}: no site.json; give the site file with --site")
    rows = rows_before(ds.index, args.before, args.frames, args.latest)
    st = site_twin_for_dataset(
        ds,
        rows,
        args.perception,
        noise,
        args.seed or 0,
        quantile=args.quantile,
        meshing=meshing_config(args),
    )
    st.save(args.out)
    s = st.summary()
    per_class = ", ".join(f"{n} {c}" for c, n in s["objects_per_class"].items()) or "none"
    first, last = s["frame_indices"][0], s["frame_indices"][-1]
    print(
        f"meshtwin build-site: {s['frames']} frames (samples {first}..{last}); "
        f"{s['objects']} static objects ({per_class}); {s['triangles']} triangles; "
        f"{100 * s['unknown_pixel_share']:.1f} % of pixels never seen static"
    )
    print(
        "meshtwin build-site: time per stage: "
        + ", ".join(f"{k} {v:.2f} s" for k, v in s["timings_s"].items())
        + f"; total {time.perf_counter() - t0:.2f} s"
    )
    print(f"meshtwin build-site: wrote {args.out}/site_twin.json, static.npz, twin.json, sionna/")
    return 0
