"""The ``meshtwin`` command line. Subcommands are added stage by stage."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import meshtwin

__all__ = ["build_parser", "main"]

_DESCRIPTION = """\
meshtwin builds a radio digital twin of a mmWave base station's surroundings from one camera
image and the user's GPS position, and uses it to pick beams without sweeping them.
"""


def _cmd_selfcheck(args: argparse.Namespace) -> int:
    from meshtwin.selfcheck import run_selfcheck

    results = run_selfcheck(trace=not args.no_trace)
    width = max(len(r.name) for r in results)
    for r in results:
        print(f"{'ok  ' if r.ok else 'FAIL'} {r.name:<{width}}  {r.detail}")
    failed = [r for r in results if not r.ok]
    if failed:
        print(f"meshtwin selfcheck: {len(failed)} check(s) failed", file=sys.stderr)
        return 1
    print("meshtwin selfcheck: all checks passed")
    return 0


def _cmd_synth(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from meshtwin.synth.generate import generate_scenario
    from meshtwin.synth.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(args.scenario)
        changes = {}
        if args.samples is not None:
            changes["num_samples"] = args.samples
        if args.seed is not None:
            changes["seed"] = args.seed
        if args.width is not None:
            changes["image_width_px"] = args.width
        if args.height is not None:
            changes["image_height_px"] = args.height
        if changes:
            scenario = scenario.with_overrides(**changes)
    except (ScenarioError, FileNotFoundError) as err:
        print(f"meshtwin synth: {err}", file=sys.stderr)
        return 2
    if args.workers is not None and args.workers < 1:
        print("meshtwin synth: --workers must be >= 1", file=sys.stderr)
        return 2
    print(
        f"meshtwin synth: {scenario.name}: {scenario.num_samples} samples at "
        f"{scenario.image.width_px}x{scenario.image.height_px} -> {args.out}"
    )
    with tqdm(total=scenario.num_samples, unit="sample", desc=scenario.name) as bar:
        try:
            summary = generate_scenario(
                scenario, args.out, workers=args.workers, progress=bar.update
            )
        except KeyboardInterrupt:
            bar.close()
            print(
                "meshtwin synth: interrupted; finished samples are kept, rerun to resume",
                file=sys.stderr,
            )
            return 130
    t = summary["mean_timings_s_per_sample"]
    print(
        f"meshtwin synth: wrote {summary['written']} samples, skipped {summary['skipped']} "
        f"already finished; {summary['samples_per_minute']:.1f} samples/min; per sample "
        f"ray tracing {t['ray_tracing']:.2f} s, render {t['render']:.2f} s, I/O {t['io']:.2f} s"
    )
    print(
        f"meshtwin synth: line of sight blocked in {100 * summary['los_blocked_share']:.1f} % "
        f"of {summary['num_samples']} samples ({summary['num_passes']} passes)"
    )
    return 0


def _parse_latlon(text: str) -> tuple[float, float]:
    try:
        lat, lon = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected LAT,LON in degrees (e.g. 33.4203,-111.9291), got {text!r}"
        ) from None
    return lat, lon


def _cmd_build(args: argparse.Namespace) -> int:
    import time
    import warnings

    from meshtwin.reconstruct.build import build_twin
    from meshtwin.reconstruct.meshing import MeshConfig
    from meshtwin.twin import TwinWarning
    from meshtwin.workflows import BuildError, perceive

    t0 = time.perf_counter()
    try:
        inputs = perceive(args)
        config = MeshConfig(
            method=args.mesh_method, solid=args.solid, triangle_budget=args.triangle_budget
        )
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", TwinWarning)
            twin = build_twin(
                inputs.perception,
                inputs.site.camera,
                inputs.site.bs,
                inputs.site.bs_latlon_deg,
                inputs.ue_latlon_deg,
                inputs.site.ue_antenna_height_m,
                config,
                source=inputs.source,
            )
        t_build = time.perf_counter()
        twin.save(args.out)
    except (BuildError, ValueError, FileNotFoundError) as err:
        print(f"meshtwin build: {err}", file=sys.stderr)
        return 2
    t_end = time.perf_counter()
    for w in caught:
        print(f"meshtwin build: warning: {w.message}", file=sys.stderr)
    s = twin.summary()
    per_class = ", ".join(f"{n} {c}" for c, n in s["objects_per_class"].items()) or "none"
    timings = dict(inputs.timings_s, **s["timings_s"], export=t_end - t_build)
    print(
        f"meshtwin build: {s['objects']} objects ({per_class}); {s['reflectors']} point "
        f"reflectors; {s['meshes']} meshes, {s['triangles']} triangles; "
        f"{s['skipped_meshes']} too small to mesh; UE {'seen' if s['ue_seen'] else 'not seen'}"
    )
    print(
        "meshtwin build: time per stage: "
        + ", ".join(f"{k} {v:.2f} s" for k, v in timings.items())
        + f"; total {t_end - t0:.2f} s"
    )
    print(f"meshtwin build: wrote {args.out}/twin.json, twin.glb, meshes/, sionna/scene.xml")
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    from meshtwin.simulate_cli import cmd_simulate

    return cmd_simulate(args)


def _cmd_adapt(args: argparse.Namespace) -> int:
    from meshtwin.simulate_cli import cmd_adapt

    return cmd_adapt(args)


def _cmd_demo(args: argparse.Namespace) -> int:
    import dataclasses
    import time
    from pathlib import Path

    from tqdm import tqdm

    from meshtwin.experiments import demo_config, run_benchmark

    cfg = demo_config()
    if args.samples:
        cfg = dataclasses.replace(cfg, samples_per_scenario=args.samples)
    t0 = time.perf_counter()
    print(
        f"meshtwin demo: the benchmark at reduced size ({cfg.samples_per_scenario} samples per "
        f"scenario at {cfg.image_size[0]}x{cfg.image_size[1]}, {cfg.seeds} seeds) -> {args.out}"
    )
    results = run_benchmark(
        cfg,
        args.out,
        log=lambda m: print(f"meshtwin demo: {m}", flush=True),
        progress=lambda it, desc="": tqdm(it, desc=desc, leave=False),
    )
    out = Path(args.out)
    for name in ("table1_dba", "table2_l1_accuracy", "table3_l2_power_loss_db"):
        print()
        print((out / f"{name}.md").read_text())
    print(
        f"meshtwin demo: done in {time.perf_counter() - t0:.0f} s; report: {out / 'report.md'}, "
        f"results: {out / 'results.json'}"
    )
    del results
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``meshtwin`` command."""
    parser = argparse.ArgumentParser(
        prog="meshtwin",
        description=_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"meshtwin {meshtwin.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    p = sub.add_parser(
        "selfcheck",
        help="check the installation: libLLVM, packages, and one analytic Sionna RT trace",
        description=(
            "Check that Dr.Jit has a usable libLLVM (19 or newer), that every dependency imports, "
            "and that Sionna RT reproduces the analytic line-of-sight and wall-reflection paths "
            "of a one-wall scene at 60 GHz. Exits with 1 if any check fails."
        ),
    )
    p.add_argument(
        "--no-trace",
        action="store_true",
        help="skip the Sionna RT trace (only check libLLVM and the installed packages)",
    )
    p.set_defaults(func=_cmd_selfcheck)

    p = sub.add_parser(
        "synth",
        help="generate a synthetic scenario in the DeepSense 6G layout",
        description=(
            "Generate a synthetic scenario: for each sample, ray trace the UE -> BS channel with "
            "Sionna RT on the true world (line of sight, reflections, diffuse scattering, "
            "diffraction), form the 64 beam powers with noise, render the camera image and the "
            "ground-truth depth/instance/class images, and write everything in the DeepSense 6G "
            "layout. Rerunning resumes: finished samples are skipped, and an interrupt loses "
            "nothing already written."
        ),
    )
    p.add_argument("scenario", metavar="SCENARIO_FILE", help="scenario JSON file (see scenes/)")
    p.add_argument("--out", required=True, metavar="DIR", help="scenario folder to write")
    p.add_argument(
        "--samples", type=int, metavar="N", help="number of samples (default: the scenario's)"
    )
    p.add_argument("--width", type=int, metavar="W", help="image width in pixels")
    p.add_argument("--height", type=int, metavar="H", help="image height in pixels")
    p.add_argument("--seed", type=int, metavar="S", help="random seed (default: the scenario's)")
    p.add_argument(
        "--workers",
        type=int,
        metavar="K",
        help="worker processes (default: 2, or fewer CPU cores); 1 runs in-process",
    )
    p.set_defaults(func=_cmd_synth)

    p = sub.add_parser(
        "build",
        help="build the digital twin of one image (meshes, point reflectors, exports)",
        description=(
            "Build the digital twin of one camera image: perception (depth, instances, classes), "
            "back-projection, the paper's point reflectors, one mesh with a radio material per "
            "object, and the ground. Writes twin.json, twin.glb, meshes/*.ply and a Sionna RT "
            "scene (sionna/scene.xml) into --out. Either a dataset sample "
            "(DATASET_DIR --index I) or a single photo (--image, --ue-gps, --site)."
        ),
    )
    p.add_argument(
        "dataset",
        nargs="?",
        metavar="DATASET_DIR",
        help="DeepSense-layout scenario folder (real or synthetic)",
    )
    p.add_argument(
        "--index",
        type=int,
        metavar="I",
        help="sample index (the CSV's 'index' column) of DATASET_DIR",
    )
    p.add_argument("--image", metavar="IMG", help="a single photo instead of a dataset sample")
    p.add_argument(
        "--ue-gps", type=_parse_latlon, metavar="LAT,LON", help="UE GPS fix for --image, in degrees"
    )
    p.add_argument(
        "--site",
        metavar="SITE_FILE",
        help="site file (BS pose, camera, codebook); required with --image, "
        "default DATASET_DIR/site.json",
    )
    p.add_argument(
        "--perception",
        choices=["oracle", "noisy", "onnx"],
        default=None,
        help="perception backend: oracle (ground-truth sidecars of synthetic data), "
        "noisy (oracle degraded by --noise), onnx (your model files); default "
        "oracle for a dataset sample, onnx for --image",
    )
    p.add_argument(
        "--noise",
        default="mild",
        metavar="PRESET",
        help="noise preset for --perception noisy: clean, mild or harsh",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the noisy backend")
    p.add_argument("--depth-model", metavar="F", help="ONNX depth model (onnx backend)")
    p.add_argument(
        "--depth-kind",
        choices=["relative", "metric"],
        default="relative",
        help="relative inverse depth (Depth Anything V2; scaled with the ground "
        "plane) or metric depth in metres (PixelFormer-like)",
    )
    p.add_argument(
        "--detector", metavar="F", help="ONNX YOLOv8/YOLO11 detector or -seg export (onnx backend)"
    )
    p.add_argument(
        "--segmenter",
        metavar="ENCODER,DECODER",
        help="Segment Anything encoder and decoder ONNX files, comma-separated, "
        "prompted with the detections (onnx backend)",
    )
    p.add_argument(
        "--semantic",
        metavar="F",
        help="ONNX semantic segmentation model for classes COCO lacks (tree, pole, "
        "building); without it geometric rules are used",
    )
    p.add_argument(
        "--mesh-method",
        choices=["grid", "box"],
        default="grid",
        help="grid: depth-grid meshes (default); box: upright boxes",
    )
    p.add_argument(
        "--solid",
        action="store_true",
        help="extrude each surface into a closed solid by a class-prior thickness",
    )
    p.add_argument(
        "--triangle-budget",
        type=int,
        default=1500,
        metavar="N",
        help="maximum triangles per object mesh (default 1500)",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="folder to write the twin to")
    p.set_defaults(func=_cmd_build)

    p = sub.add_parser(
        "simulate",
        help="simulate a saved twin: angular profile, L2/L1 beam powers, paths",
        description=(
            "Simulate the channel of a saved twin at its UE position, with the paper's point "
            "reflectors (--mode point) or Sionna RT on the meshes (--mode mesh). Writes "
            "result.json, result.npz and profile.png into --out."
        ),
    )
    p.add_argument("twin", metavar="TWIN_DIR", help="folder written by meshtwin build")
    p.add_argument(
        "--mode",
        choices=["point", "mesh"],
        default="point",
        help="point: the paper's Alg. 1; mesh: Sionna RT on the twin's meshes",
    )
    p.add_argument(
        "--max-depth",
        type=int,
        default=2,
        metavar="D",
        help="interactions per path in mesh mode (default 2)",
    )
    p.add_argument(
        "--site",
        metavar="SITE_FILE",
        help="site file with the codebook (default: the one the twin recorded)",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the results")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser(
        "adapt",
        help="fit the linear adaptation M or the radio materials on calibration samples",
        description=(
            "Build twins of N calibration samples of a dataset, simulate them, and fit either "
            "the paper's linear map M (--method linear; SGD as the paper or closed-form ridge) "
            "between twin and measured profiles, or M fitted to the measured beam powers "
            "(--solver beams, ours), or per-class radio materials and gains through "
            "Sionna RT's gradients (--method materials, --mode mesh)."
        ),
    )
    p.add_argument("dataset", metavar="DATASET_DIR", help="DeepSense-layout scenario folder")
    p.add_argument(
        "--calibration",
        type=int,
        default=100,
        metavar="N",
        help="number of calibration samples, drawn with --seed (default 100)",
    )
    p.add_argument("--mode", choices=["point", "mesh"], default="point", help="simulator")
    p.add_argument(
        "--method",
        choices=["linear", "materials"],
        default="linear",
        help="linear map M, or material calibration (mesh mode only)",
    )
    p.add_argument(
        "--solver",
        choices=["sgd", "ridge", "beams"],
        default="sgd",
        help=(
            "for --method linear: fit M to the measured profiles (Eq. 1) by SGD (batch 256, lr "
            "1e-3, as the paper) or by ridge, or fit it to the measured beam powers in closed "
            "form with a ridge pull toward the identity chosen by 5-fold cross-validation "
            "('beams', ours; avoids the bias of the Eq. 1 target)"
        ),
    )
    p.add_argument("--epochs", type=int, default=3000, help="SGD epochs (default 3000)")
    p.add_argument(
        "--iterations",
        type=int,
        default=30,
        help="Adam steps of the material calibration (default 30)",
    )
    p.add_argument(
        "--samples-per-src",
        type=int,
        default=20000,
        help="rays per UE in the material calibration (default 20000)",
    )
    p.add_argument(
        "--max-depth",
        type=int,
        default=2,
        metavar="D",
        help="interactions per path in mesh mode (default 2)",
    )
    p.add_argument(
        "--perception",
        choices=["oracle", "noisy"],
        default="oracle",
        help="perception of the calibration twins (synthetic data)",
    )
    p.add_argument("--noise", default="mild", help="noise preset for --perception noisy")
    p.add_argument("--seed", type=int, default=0, help="seed of the sample draw and the fit")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the fit")
    p.set_defaults(func=_cmd_adapt)

    p = sub.add_parser(
        "demo",
        help="run the whole benchmark at reduced size and write a report (what make demo runs)",
        description=(
            "Generate the four synthetic scenarios at reduced size (cached between runs), build "
            "twins, run every method (GPS-LoS, end-to-end, DT point, DT-Adapt, DT-mesh, "
            "DT-mesh-Adapt, DT-mesh-Calibrated), print the paper's three tables and write "
            "report.md, results.json and figures into --out."
        ),
    )
    p.add_argument("--out", default="runs/demo", metavar="DIR", help="run folder (runs/demo)")
    p.add_argument("--samples", type=int, metavar="N", help="samples per scenario (default 80)")
    p.set_defaults(func=_cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
