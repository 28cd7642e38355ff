"""``meshtwin build``: the digital twin of one camera image."""

from __future__ import annotations

import argparse
import sys

from meshtwin.cli._common import (
    HelpFormatter,
    check_perception_args,
    meshing_config,
    meshing_options,
    onnx_model_options,
    out_option,
    parse_latlon,
    perception_options,
    seed_option,
    site_option,
)
from meshtwin.cli._outdir import check_out, force_option

__all__ = ["add_parser", "run"]

_DESCRIPTION = """\
Build the digital twin of one camera image: perception (depth, instances,
classes), back-projection, the paper's point reflectors, one mesh with a radio
material per object, and the ground. Writes twin.json, twin.glb, meshes/*.ply
and a Sionna RT scene (sionna/scene.xml) into --out. Either a dataset sample
(DATASET_DIR --index I) or a single photo (--image, --ue-gps, --site).
"""

_EPILOG = """\
examples:
  meshtwin build data/synth31 --index 12 --out runs/twin
  meshtwin build data/synth31 --index 12 --perception noisy --noise harsh --out runs/twin
  meshtwin build data/synth31 --index 40 --site-twin runs/site --out runs/twin
  meshtwin build --image photo.jpg --ue-gps 33.4203,-111.9291 --site site.json \\
      --depth-model depth.onnx --detector yolo11n.onnx --out runs/photo
"""


_INPUT = "input: a dataset sample or a single photo"


def _input_options() -> argparse.ArgumentParser:
    """What to build the twin of: a dataset sample or a photo."""
    parser = argparse.ArgumentParser(add_help=False)
    group = parser.add_argument_group(_INPUT)
    group.add_argument(
        "dataset",
        nargs="?",
        metavar="DATASET_DIR",
        help="DeepSense-layout scenario folder (real or synthetic)",
    )
    group.add_argument(
        "--index",
        type=int,
        metavar="I",
        help="sample index (the CSV's 'index' column) of DATASET_DIR",
    )
    group.add_argument("--image", metavar="IMG", help="a single photo instead of a dataset sample")
    group.add_argument(
        "--ue-gps", type=parse_latlon, metavar="LAT,LON", help="UE GPS fix for --image, in degrees"
    )
    return parser


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Declare ``build`` and its options."""
    p = subparsers.add_parser(
        "build",
        help="build the twin of one image: meshes, point reflectors, exports",
        description=_DESCRIPTION,
        epilog=_EPILOG,
        formatter_class=HelpFormatter,
        parents=[
            _input_options(),
            site_option(
                "site file (BS pose, camera, codebook); required with --image, "
                "default DATASET_DIR/site.json",
                group=_INPUT,
            ),
            out_option(
                "folder to write the twin to: created, or an earlier twin whose files are "
                "replaced (other files there are kept); another non-empty folder needs --force"
            ),
            force_option(),
            perception_options(
                ["oracle", "noisy", "onnx"],
                None,
                "perception backend: oracle (ground-truth sidecars of synthetic data), "
                "noisy (oracle degraded by --noise), onnx (your model files); default "
                "oracle for a dataset sample, onnx for --image",
            ),
            seed_option(
                "seed of the noisy backend (default 0); each frame's draw is mixed from it and "
                "the frame's sample index, as in the benchmark; an error with another backend",
                default=None,
                group="perception",
            ),
            onnx_model_options(),
            meshing_options(),
        ],
    )
    p.add_argument(
        "--recall-frames",
        type=int,
        metavar="N",
        default=None,
        help="a dataset sample: give the sample back the buildings, poles, trees and signs its "
        "perception missed, where one of the N latest earlier samples saw them and the depth "
        "agrees (the camera is fixed; only earlier samples are read; default 2, the "
        "benchmark's dt_mesh; 0 turns it off; not with --image or --site-twin)",
    )
    p.add_argument(
        "--gps-track",
        type=int,
        metavar="N",
        default=None,
        help="a dataset sample: place the UE at a straight-line, constant-speed fit through the "
        "N latest GPS fixes of its pass (seq_index), the sample's own included; a fix errs by "
        "about a metre, the fit by about half of that; a fix more than 5 sigma from a robust "
        "line through the others is rejected, with a warning (only earlier samples are read; "
        "default 15, the benchmark's dt_mesh; 1 takes the sample's own fix; not with --image)",
    )
    site_twin = p.add_argument_group("site twin")
    site_twin.add_argument(
        "--site-twin",
        metavar="SITE_DIR",
        help="static site twin from 'meshtwin build-site': reconstruct only the image's "
        "vehicles, persons and UE and add them to it (its frames must precede --index)",
    )
    p.set_defaults(func=run)
    return p


def _models(args: argparse.Namespace):
    """The ONNX model files named on the command line; None without --depth-model."""
    from meshtwin.workflows import OnnxModelFiles

    if not args.depth_model:
        return None
    return OnnxModelFiles(
        depth_model=args.depth_model,
        depth_kind=args.depth_kind,
        detector=args.detector or None,
        segmenter=tuple(args.segmenter.split(",")) if args.segmenter else None,
        semantic=args.semantic or None,
    )


def _recall_frames(args: argparse.Namespace) -> int:
    """--recall-frames checked against the other inputs (default 2 for a dataset sample)."""
    from meshtwin.benchmark.protocol import BenchmarkConfig
    from meshtwin.workflows import BuildError

    n = args.recall_frames
    if n is not None and n < 0:
        raise BuildError(f"--recall-frames must be >= 0, got {n}")
    for flag, given in (("--image", args.image), ("--site-twin", args.site_twin)):
        if given:
            if n:
                raise BuildError(
                    f"--recall-frames recalls from earlier dataset samples; {flag} has none "
                    "to recall from (a site twin's static part already fuses earlier frames)"
                )
            return 0
    return BenchmarkConfig(scenarios=()).mesh_recall_frames if n is None else n


def _gps_track(args: argparse.Namespace) -> int:
    """--gps-track checked against the other inputs (default 20 for a dataset sample)."""
    from meshtwin.benchmark.protocol import BenchmarkConfig
    from meshtwin.workflows import BuildError

    n = args.gps_track
    if n is not None and n < 1:
        raise BuildError(f"--gps-track must be >= 1 (1: the sample's own fix), got {n}")
    if args.image:
        if n is not None and n > 1:
            raise BuildError("--gps-track fits a dataset pass's fixes; --image has one fix")
        return 1
    return BenchmarkConfig(scenarios=()).mesh_gps_track_fixes if n is None else n


def _check_inputs(args: argparse.Namespace) -> str:
    """Refuse the options that do not apply to the chosen input and backend; the noise preset."""
    from meshtwin.workflows import BuildError

    if args.dataset and args.ue_gps is not None:
        raise BuildError(
            "--ue-gps is the fix of an --image; a dataset sample's UE fix is its own "
            "(DATASET_DIR's GPS files): drop --ue-gps, or build the photo with --image"
        )
    if args.image and args.index is not None:
        raise BuildError("--index picks a sample of DATASET_DIR; --image is one photo")
    backend = args.perception or ("onnx" if args.image else "oracle")
    return check_perception_args(args, backend)


def run(args: argparse.Namespace) -> int:
    """Perceive, build and save the twin; print its summary and the time per stage."""
    import time

    from meshtwin.workflows import build_and_save, perceive

    t0 = time.perf_counter()
    noise = _check_inputs(args)
    recall = _recall_frames(args)
    track = _gps_track(args)
    check_out(args.out, "build", force=args.force)
    inputs = perceive(
        recall_frames=recall,
        gps_track_fixes=track,
        dataset=args.dataset,
        index=args.index,
        image=args.image,
        ue_gps=args.ue_gps,
        site=args.site,
        perception=args.perception,
        noise=noise,
        seed=args.seed or 0,
        models=_models(args),
    )
    config = meshing_config(args)
    if args.site_twin:
        from meshtwin.sitetwin import build_and_save_with_site

        built = build_and_save_with_site(inputs, args.site_twin, args.out, config)
    else:
        built = build_and_save(inputs, args.out, config)
    t_end = time.perf_counter()
    for message in built.warnings:
        print(f"meshtwin build: warning: {message}", file=sys.stderr)
    s = built.summary
    per_class = ", ".join(f"{n} {c}" for c, n in s["objects_per_class"].items()) or "none"
    print(
        f"meshtwin build: {s['objects']} objects ({per_class}); {s['reflectors']} point "
        f"reflectors; {s['meshes']} meshes, {s['triangles']} triangles; "
        f"{s['skipped_meshes']} too small to mesh; UE {'seen' if s['ue_seen'] else 'not seen'}"
    )
    print(
        "meshtwin build: time per stage: "
        + ", ".join(f"{k} {v:.2f} s" for k, v in built.timings_s.items())
        + f"; total {t_end - t0:.2f} s"
    )
    print(f"meshtwin build: wrote {args.out}/twin.json, twin.glb, meshes/, sionna/scene.xml")
    return 0
