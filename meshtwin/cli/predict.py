"""``meshtwin predict``: stream a dataset's frames (or a live drop folder) through the predictor."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from meshtwin.cli._common import (
    HelpFormatter,
    check_perception_args,
    meshing_config,
    meshing_options,
    non_negative_int,
    onnx_model_options,
    perception_options,
    positive_int,
    seed_option,
    site_option,
)

__all__ = ["add_parser", "run"]

_DESCRIPTION = """\
Predict each frame's best beams from a site twin, frame after frame, as a beam
manager would: the site twin's static scene is traced from a persistent scene
that each frame only edits, the UE's GPS track is fitted through the fixes seen
so far (never a later frame), and one JSON line per frame goes to --out, in time
order: the top-k L2 and L1 beams (0-based), their predicted powers, the margin
between the best two beams [dB], the UE position and the seconds each stage took.
An interrupted run (Ctrl-C, SIGTERM) leaves only whole lines; the same command
resumes after the last one and writes what an uninterrupted run writes.
"""

_EPILOG = """\
examples:
  meshtwin build-site data/synth31 --before 40 --out runs/site
  meshtwin predict data/synth31 --site-twin runs/site --out runs/pred.jsonl
  meshtwin predict data/synth31 --site-twin runs/site --mode point --out runs/point.jsonl
  meshtwin predict drop/ --site-twin runs/site --follow --idle-timeout 30 --out live.jsonl
"""

#: Settings recorded beside the output; a resumed run must have the same ones.
_META_SUFFIX = ".meta.json"


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Declare ``predict`` and its options."""
    p = subparsers.add_parser(
        "predict",
        help="stream frames through the beam predictor: one JSON line per frame",
        description=_DESCRIPTION,
        epilog=_EPILOG,
        formatter_class=HelpFormatter,
        parents=[
            site_option("site file (BS pose, camera, codebooks); default DATASET_DIR/site.json"),
            perception_options(
                ["oracle", "noisy", "onnx"],
                "oracle",
                "perception backend: oracle (ground-truth sidecars of synthetic data, "
                "default), noisy (oracle degraded by --noise), onnx (your model files)",
            ),
            seed_option(
                "seed of the noisy backend (default 0); each frame's draw is mixed from it "
                "and the frame's sample index, as in the benchmark and 'meshtwin build'",
                default=None,
                group="perception",
            ),
            onnx_model_options(),
            meshing_options(
                description="mesh mode: how the frame's vehicles, persons and UE are meshed "
                "(the point mode meshes nothing: its reflectors need no mesh)"
            ),
        ],
    )
    p.add_argument("dataset", metavar="DATASET_DIR", help="DeepSense-layout scenario folder")
    p.add_argument(
        "--site-twin",
        required=True,
        metavar="SITE_DIR",
        help="static site twin from 'meshtwin build-site' (its frames must precede the first "
        "frame predicted)",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="OUT.jsonl",
        help="JSON-lines file, one line per frame; an earlier run's file is resumed",
    )
    p.add_argument("--force", action="store_true", help="start --out over instead of resuming it")
    p.add_argument(
        "--mode",
        choices=["mesh", "point"],
        default="mesh",
        help="mesh: Sionna RT on the meshes (default); point: the paper's point reflectors",
    )
    p.add_argument(
        "--max-depth",
        type=positive_int,
        default=None,
        metavar="D",
        help="mesh mode: interactions per path (default 2, the benchmark's)",
    )
    p.add_argument(
        "--rays",
        type=positive_int,
        default=None,
        metavar="N",
        help="mesh mode: rays shot from the UE per frame (default 200000, the benchmark's)",
    )
    p.add_argument(
        "--top-k", type=positive_int, default=3, metavar="K", help="L2 beams per line (default 3)"
    )
    p.add_argument(
        "--gps-track",
        type=positive_int,
        default=None,
        metavar="N",
        help="fit the UE's position through the N latest fixes of its pass seen so far "
        "(default 15, the benchmark's dt_mesh; 1: each frame's own fix)",
    )
    p.add_argument(
        "--start-index",
        type=non_negative_int,
        default=None,
        metavar="I",
        help="first sample index to predict (default: the first after the site twin's frames)",
    )
    p.add_argument(
        "--limit", type=positive_int, default=None, metavar="N", help="predict at most N frames"
    )
    live = p.add_argument_group("live drop folder")
    live.add_argument(
        "--follow",
        action="store_true",
        help="keep watching DATASET_DIR for new frames (a camera appends each sample's CSV "
        "row after its files) until Ctrl-C, SIGTERM or --idle-timeout",
    )
    live.add_argument(
        "--poll",
        type=float,
        default=0.1,
        metavar="S",
        help="--follow: seconds between checks of the CSV (default 0.1)",
    )
    live.add_argument(
        "--idle-timeout",
        type=float,
        default=None,
        metavar="S",
        help="--follow: stop after S seconds without a new frame (default: never)",
    )
    p.set_defaults(func=run)
    return p


def _settings(args: argparse.Namespace, noise: str) -> dict:
    """What the output depends on (recorded beside it; a resumed run must match)."""
    return {
        "format": "meshtwin-predict/1",
        "dataset": str(Path(args.dataset).resolve()),
        "site_twin": str(Path(args.site_twin).resolve()),
        "site": str(Path(args.site).resolve()) if args.site else None,
        "mode": args.mode,
        "perception": args.perception,
        "noise": noise if args.perception == "noisy" else None,
        "seed": args.seed or 0,
        "max_depth": args.max_depth,
        "rays": args.rays,
        "top_k": args.top_k,
        "gps_track": args.gps_track,
        "meshing": repr(meshing_config(args)),
        "start_index": args.start_index,
    }


def _resume_point(out: Path, settings: dict, force: bool) -> tuple[int | None, int]:
    """The last sample index of an earlier run's whole lines (None: start afresh) and their
    number; a torn last line (a killed run) is cut off."""
    from meshtwin._io import atomic_write
    from meshtwin.predict import PredictError

    meta = out.with_name(out.name + _META_SUFFIX)
    if force or not out.exists():
        for path in (out, meta):
            path.unlink(missing_ok=True)
        with atomic_write(meta) as f:
            f.write(json.dumps(settings, indent=1))
        return None, 0
    old = json.loads(meta.read_text()) if meta.exists() else None
    if old != settings:
        raise PredictError(
            f"--out {str(out)!r} was written by another run (other settings, or no "
            f"{meta.name}); give --force to start it over"
        )
    lines = out.read_text().splitlines(keepends=True)
    whole = []
    for line in lines:
        try:
            whole.append(json.loads(line)["sample_index"])
        except (ValueError, KeyError, TypeError):
            break
    kept = "".join(lines[: len(whole)])
    if len(whole) < len(lines) or (kept and not kept.endswith("\n")):
        with atomic_write(out) as f:
            f.write(kept if kept.endswith("\n") or not kept else kept + "\n")
    return (whole[-1] if whole else None), len(whole)


def _predictor(args: argparse.Namespace, noise: str):
    from meshtwin.benchmark.protocol import BenchmarkConfig
    from meshtwin.benchmark.twins import mesh_sim_config
    from meshtwin.cli.build import _models
    from meshtwin.data.site import load_site
    from meshtwin.predict import BeamPredictor
    from meshtwin.recipe import TwinRecipe
    from meshtwin.sitetwin import SiteTwin
    from meshtwin.workflows import _onnx_perception

    tracer = {"mesh_max_depth": args.max_depth, "mesh_samples_per_src": args.rays}
    bench = BenchmarkConfig(scenarios=(), **{k: v for k, v in tracer.items() if v is not None})
    site_twin = SiteTwin.load(args.site_twin)
    site = load_site(args.site) if args.site else None
    recipe = TwinRecipe(
        perception=args.perception,
        noise=noise,
        seed=args.seed or 0,
        meshing=meshing_config(args),
        gps_track_fixes=args.gps_track or bench.mesh_gps_track_fixes,
    )
    model = None
    if args.perception == "onnx":
        model = _onnx_perception(_models(args), site or site_twin.site)
    cfg = mesh_sim_config(bench)
    return BeamPredictor(
        site_twin, recipe, mode=args.mode, sim_cfg=cfg, top_k=args.top_k, model=model, site=site
    )


def _start_index(args: argparse.Namespace, predictor) -> int:
    """The first sample index to predict: --start-index, or the first after the site twin's."""
    if args.start_index is not None:
        return args.start_index
    return max(predictor.site_twin.frame_indices or [], default=-1) + 1


def _frames(args: argparse.Namespace, begin: int):
    """The frames from sample index ``begin`` on, and the dataset as it is now (None: a drop
    folder without a readable frame yet)."""
    from meshtwin.data import read_dataset
    from meshtwin.predict import dataset_frames, follow_frames

    if args.follow:
        try:  # a drop folder may hold no frame yet
            ds = read_dataset(args.dataset, site=args.site)
        except (ValueError, FileNotFoundError):
            ds = None
        frames = follow_frames(
            args.dataset,
            site=args.site,
            after_index=begin - 1,
            poll_s=args.poll,
            idle_timeout_s=args.idle_timeout,
        )
    else:
        ds = read_dataset(args.dataset, site=args.site)
        frames = dataset_frames(ds, begin)
    return frames, ds


def run(args: argparse.Namespace) -> int:
    """Predict frame after frame; append one line per frame to --out."""
    from meshtwin.predict import PredictError, dataset_frames

    noise = check_perception_args(args, args.perception)
    if not args.follow and (args.idle_timeout is not None):
        raise PredictError("--idle-timeout applies to --follow")
    if args.poll <= 0:
        raise PredictError(f"--poll must be > 0 seconds, got {args.poll}")
    if args.mode == "point":
        for flag, value in (("--rays", args.rays), ("--max-depth", args.max_depth)):
            if value is not None:
                raise PredictError(f"{flag} sets the mesh mode's tracer, not the point mode's")
    out = Path(args.out)
    if out.is_dir():
        raise PredictError(f"--out {str(out)!r} is a directory, expected a .jsonl file")
    predictor = _predictor(args, noise)  # the inputs are checked before --out is touched
    out.parent.mkdir(parents=True, exist_ok=True)
    after, done = _resume_point(out, _settings(args, noise), args.force)
    begin = _start_index(args, predictor)
    if after is not None:
        begin = max(begin, after + 1)
        print(f"meshtwin predict: resuming {out} after sample {after} ({done} lines kept)")
    frames, ds = _frames(args, begin)
    # the UE's track has seen every earlier frame's fix, as a predictor running since then has
    for frame in dataset_frames(ds, limit=None) if ds is not None else ():
        if frame.sample_index >= begin:
            break
        predictor.observe(frame)
    fd = os.open(out, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        for frame in frames:
            if args.limit is not None and done >= args.limit:
                break
            line = json.dumps(predictor.predict(frame).to_dict()) + "\n"
            os.write(fd, line.encode())  # one write per line: an interrupt never tears one
            done += 1
    finally:
        os.close(fd)
    print(f"meshtwin predict: {done} frames -> {out} ({args.mode} mode)")
    if done == 0:
        print("meshtwin predict: warning: no frame to predict", file=sys.stderr)
    return 0
