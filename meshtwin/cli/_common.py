"""What several ``meshtwin`` commands share: the help formatter, parent parsers for the options
more than one command declares, and argument converters.

Each ``*_options`` function returns a fresh parent parser (``add_help=False``) to pass to
``add_parser(..., parents=[...])``; a fresh one per call, because argparse shares the parent's
actions with the child and ``set_defaults`` would otherwise leak between commands.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import textwrap
import time
from collections.abc import Iterator, Sequence

__all__ = [
    "HelpFormatter",
    "OneLineErrorParser",
    "cluster_config",
    "cluster_options",
    "meshing_config",
    "meshing_options",
    "non_negative_int",
    "onnx_model_options",
    "out_option",
    "parse_latlon",
    "perception_options",
    "progress_bar",
    "resume_option",
    "samples_option",
    "seed_option",
    "simulator_options",
    "site_option",
]


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions and epilogs as written; each sub-command's help on the command's own line.

    argparse measures sub-command names without their extra indent, so a long name (such as
    ``selfcheck``) pushed its help onto the next line; this formatter counts the indent.
    """

    def add_argument(self, action: argparse.Action) -> None:
        super().add_argument(action)
        if action.help is not argparse.SUPPRESS:
            for sub in self._iter_indented_subactions(action):
                width = len(self._format_action_invocation(sub)) + self._current_indent
                self._action_max_length = max(self._action_max_length, width)


class OneLineErrorParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line: ``PROG: reason (see PROG --help)``."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: {message} (see '{self.prog} --help')\n")


def _parent(
    title: str | None = None, description: str | None = None
) -> tuple[argparse.ArgumentParser, argparse._ActionsContainer]:
    parser = argparse.ArgumentParser(add_help=False)
    if description:  # the help formatter prints descriptions as they are: wrap them here
        description = textwrap.fill(description, width=76)
    return parser, (parser.add_argument_group(title, description) if title else parser)


def parse_latlon(text: str) -> tuple[float, float]:
    """``"LAT,LON"`` in degrees -> (latitude, longitude); an argparse ``type``."""
    try:
        lat, lon = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected LAT,LON in degrees (e.g. 33.4203,-111.9291), got {text!r}"
        ) from None
    return lat, lon


def _int_at_least(text: str, minimum: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected an integer >= {minimum}, got {text!r}"
        ) from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {text!r}")
    return value


def non_negative_int(text: str) -> int:
    """An integer >= 0 (a seed); an argparse ``type``."""
    return _int_at_least(text, 0)


def positive_int(text: str) -> int:
    """An integer >= 1 (a count); an argparse ``type``."""
    return _int_at_least(text, 1)


def non_negative_float(text: str) -> float:
    """A finite number >= 0 (a margin, a distance); an argparse ``type``."""
    import math

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def out_option(help: str, *, default: str | None = None) -> argparse.ArgumentParser:
    """``--out DIR``: required unless a default is given."""
    parser, _ = _parent()
    parser.add_argument(
        "--out", required=default is None, default=default, metavar="DIR", help=help
    )
    return parser


def site_option(help: str, *, group: str | None = None) -> argparse.ArgumentParser:
    """``--site SITE_FILE``: a site file (BS pose, camera, codebooks).

    ``group`` names the help section to list it in (merged with the command's section of the
    same title); default the plain options.
    """
    parser, container = _parent(group)
    container.add_argument("--site", metavar="SITE_FILE", help=help)
    return parser


def seed_option(
    help: str, *, default: int | None = 0, group: str | None = None
) -> argparse.ArgumentParser:
    """``--seed S``, an integer; ``group`` as for :func:`site_option`."""
    parser, container = _parent(group)
    container.add_argument("--seed", type=non_negative_int, default=default, metavar="S", help=help)
    return parser


def samples_option(help: str) -> argparse.ArgumentParser:
    """``--samples N``, an integer without default (None: the command's own)."""
    parser, _ = _parent()
    parser.add_argument("--samples", type=positive_int, metavar="N", help=help)
    return parser


def perception_options(
    choices: Sequence[str], default: str | None, help: str
) -> argparse.ArgumentParser:
    """``--perception`` (the backend, among ``choices``) and ``--noise PRESET``."""
    parser, group = _parent("perception")
    group.add_argument("--perception", choices=list(choices), default=default, help=help)
    group.add_argument(
        "--noise",
        default=None,
        metavar="PRESET",
        help="noise preset of --perception noisy: clean (exact oracle), mild or harsh "
        "(depth, mask and class errors of increasing size; default mild); an error with "
        "another backend",
    )
    return parser


#: The noise preset of ``--perception noisy`` when ``--noise`` is not given.
DEFAULT_NOISE = "mild"

#: The ONNX model options (dest names) of :func:`onnx_model_options`.
_ONNX_DESTS = ("depth_model", "detector", "segmenter", "semantic")


def check_perception_args(
    args: argparse.Namespace, backend: str, *, seed_is_noise_only: bool = True
) -> str:
    """Refuse the perception options that do not apply to ``backend`` (one clear error, no
    silently ignored option) and return the noise preset to use.

    ``--noise`` (and, with ``seed_is_noise_only``, ``--seed``) apply to ``noisy`` only; the
    ONNX model files to ``onnx`` only.

    Raises
    ------
    meshtwin.workflows.BuildError
        Naming the option and the backend it needs.
    """
    from meshtwin.workflows import BuildError

    if backend != "noisy":
        if getattr(args, "noise", None) is not None:
            raise BuildError(f"--noise applies to --perception noisy, not to {backend}")
        if seed_is_noise_only and getattr(args, "seed", None) is not None:
            raise BuildError(
                f"--seed seeds the noisy backend; --perception {backend} has no noise to seed"
            )
    if backend != "onnx":
        for dest in _ONNX_DESTS:
            if getattr(args, dest, None):
                flag = "--" + dest.replace("_", "-")
                raise BuildError(f"{flag} is a model of --perception onnx, not of {backend}")
    return getattr(args, "noise", None) or DEFAULT_NOISE


def meshing_options(*, ue: bool = True, description: str | None = None) -> argparse.ArgumentParser:
    """How objects become meshes: ``--mesh-method``, ``--solid``, ``--triangle-budget``,
    ``--completion`` and, with ``ue``, ``--no-ue-body`` and ``--ue-at-gps``.

    The defaults build the benchmark's ``dt_mesh`` twin (amodal completion, the UE's car, the
    UE's direction from the image); :func:`meshing_config` turns the options into a
    :class:`meshtwin.reconstruct.meshing.MeshingConfig`. ``description`` heads the group in
    ``--help``.
    """
    parser, group = _parent("meshing", description)
    group.add_argument(
        "--mesh-method",
        choices=["grid", "box"],
        default="grid",
        help="grid: depth-grid meshes of the visible surfaces (default); box: upright boxes",
    )
    group.add_argument(
        "--solid",
        action="store_true",
        help="extrude each surface into a closed solid by a class-prior thickness",
    )
    group.add_argument(
        "--triangle-budget",
        type=positive_int,
        default=1500,
        metavar="N",
        help="maximum triangles per object mesh (default 1500)",
    )
    group.add_argument(
        "--completion",
        choices=["amodal", "visible"],
        default="amodal",
        help="amodal (default): vehicles as class-size boxes at full height, building facades "
        "extended over hidden columns up to the roofline, trees as trunk and crown (the visible "
        "meshes are kept beside them, meshes/NAME.visible.ply); visible: the visible surfaces "
        "only",
    )
    if ue:
        group.add_argument(
            "--no-ue-body",
            dest="ue_body",
            action="store_false",
            help="leave the UE's own car out of the radio scene (by default a car-sized box "
            "stands below the UE antenna)",
        )
        group.add_argument(
            "--ue-at-gps",
            dest="ue_from_image",
            action="store_false",
            help="put the UE antenna at its GPS fix (by default it goes on the camera ray "
            "through the middle of the UE's car in the image, at the GPS range)",
        )
    return parser


def meshing_config(args: argparse.Namespace):
    """The :class:`meshtwin.reconstruct.meshing.MeshingConfig` of :func:`meshing_options`."""
    from meshtwin.reconstruct.meshing import MeshingConfig

    return MeshingConfig(
        method=args.mesh_method,
        solid=args.solid,
        triangle_budget=args.triangle_budget,
        completion=args.completion,
        ue_body=getattr(args, "ue_body", False),
        ue_from_image=getattr(args, "ue_from_image", False),
    )


def simulator_options() -> argparse.ArgumentParser:
    """``--mode {point,mesh}`` and ``--max-depth D``: which simulator, and its depth."""
    parser, group = _parent("simulator")
    group.add_argument(
        "--mode",
        choices=["point", "mesh"],
        default="point",
        help="point: the paper's point reflectors (Alg. 1, default); mesh: Sionna RT on the "
        "twin's meshes",
    )
    group.add_argument(
        "--max-depth",
        type=int,
        default=2,
        metavar="D",
        help="interactions (reflections, scattering, diffraction) per path in mesh mode "
        "(default 2)",
    )
    return parser


def onnx_model_options() -> argparse.ArgumentParser:
    """The model files of the ``onnx`` perception backend."""
    parser, group = _parent("ONNX models (for --perception onnx)")
    group.add_argument(
        "--depth-model", metavar="F", help="ONNX depth model (required by the onnx backend)"
    )
    group.add_argument(
        "--depth-kind",
        choices=["relative", "metric"],
        default="relative",
        help="what the depth model predicts: relative inverse depth (Depth Anything V2; "
        "scaled with the ground plane; default) or metric depth in metres (PixelFormer-like)",
    )
    group.add_argument(
        "--detector",
        metavar="F",
        help="ONNX YOLOv8/YOLO11 detector or -seg export (COCO classes); without it, "
        "only --semantic finds objects",
    )
    group.add_argument(
        "--segmenter",
        metavar="ENCODER,DECODER",
        help="Segment Anything encoder and decoder ONNX files, comma-separated, "
        "prompted with the detections (needs --detector)",
    )
    group.add_argument(
        "--semantic",
        metavar="F",
        help="ONNX semantic segmentation model for classes COCO lacks (tree, pole, "
        "building); without it geometric rules are used",
    )
    return parser


def resume_option() -> argparse.ArgumentParser:
    """``--fresh``: recompute every benchmark stage instead of loading the kept ones."""
    parser, _ = _parent()
    parser.add_argument(
        "--fresh",
        action="store_true",
        help="recompute the twin stage and every method instead of loading what an earlier, "
        "interrupted run in the same --out kept in --out/stages (kept stages are only ever "
        "loaded when their settings, data and code are the same as this run's, so the results "
        "are the same either way)",
    )
    return parser


def split_option() -> argparse.ArgumentParser:
    """``--eval``: run the benchmark on the held-out evaluation data instead of the development
    data (:data:`meshtwin.benchmark.protocol.DATA_SPLITS`)."""
    from meshtwin.benchmark.protocol import EVAL_SEED_OFFSET

    parser, _ = _parent()
    parser.add_argument(
        "--eval",
        dest="split",
        action="store_const",
        const="eval",
        default="dev",
        help="run on the held-out evaluation data: every scenario generated with its seed plus "
        f"{EVAL_SEED_OFFSET} (kept in --out/data-eval), data that no tuning run uses, where "
        "reported numbers come from; without it, the development data (the scenario files' own "
        "seeds, --out/data), on which thresholds and settings are tuned (compare/README.md)",
    )
    return parser


def cluster_options() -> argparse.ArgumentParser:
    """``--workers K``, ``--scheduler ADDRESS`` and ``--gather``: where the per-sample work runs
    (:mod:`meshtwin.parallel`)."""
    from meshtwin.parallel import default_workers

    parser, group = _parent("parallel execution (Dask)")
    group.add_argument(
        "--workers",
        type=positive_int,
        metavar="K",
        help="worker processes of the Dask LocalCluster this command starts and stops "
        f"(default: one per CPU core, {default_workers()} here); 1 runs everything in this "
        "process, without a cluster",
    )
    group.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="use a running Dask cluster instead (started with `dask scheduler` and `dask "
        "worker ADDRESS` on one or more machines), e.g. tcp://10.0.0.5:8786; --workers is then "
        "ignored",
    )
    group.add_argument(
        "--gather",
        action="store_true",
        help="the workers send their output files back and this process writes them (for "
        "workers that cannot reach --out's filesystem); by default each worker writes into "
        "--out itself, which must then be on a filesystem all workers share",
    )
    return parser


def cluster_config(args: argparse.Namespace):
    """The :class:`~meshtwin.parallel.ClusterConfig` of :func:`cluster_options`' arguments."""
    from meshtwin.parallel import ClusterConfig

    return ClusterConfig(workers=args.workers, scheduler=args.scheduler, gather=args.gather)


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM (a job scheduler's stop, ``kill``) raises KeyboardInterrupt in
    the main thread like Ctrl-C, so both end the same clean way; the previous handler comes
    back after. Outside the main thread (a test's worker thread) nothing changes."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


#: Exit status of a run stopped by SIGINT or SIGTERM (128 + SIGINT, the shells' convention).
EXIT_INTERRUPTED = 130


def report_interrupt(prog: str, kept: str = "what was finished is kept") -> int:
    """Print the one line that ends an interrupted run of ``prog`` (``"meshtwin demo"``) on
    stderr and return :data:`EXIT_INTERRUPTED`; ``kept`` says what the rerun resumes from."""
    print(f"{prog}: interrupted; {kept}, and the same command resumes", file=sys.stderr)
    return EXIT_INTERRUPTED


def caused_by_interrupt(err: BaseException) -> bool:
    """Whether ``err`` is, or was raised because of, a KeyboardInterrupt: Dr.Jit re-raises an
    interrupt that lands inside a traced loop as ``RuntimeError("dr.while_loop(): encountered
    an exception")`` with the KeyboardInterrupt as its cause."""
    seen = set()
    while err is not None and id(err) not in seen:
        if isinstance(err, KeyboardInterrupt):
            return True
        seen.add(id(err))
        err = err.__cause__ or err.__context__
    return False


class _RateBar:
    """A tqdm bar whose postfix is the rate in samples per minute, measured from the first
    update on (so neither samples skipped on resume nor the cluster's start-up count)."""

    def __init__(self, bar) -> None:
        self.bar = bar
        self._first: tuple[float, int] | None = None

    def write(self, line: str) -> None:
        """Print a line above the bar (not through it)."""
        self.bar.write(line)

    def close(self) -> None:
        """Close the bar (leaving its last state on the terminal); closing twice is harmless."""
        self.bar.close()

    def update(self, n: int = 1) -> None:
        self.bar.update(n)
        now = time.perf_counter()
        if self._first is None:
            self._first = (now, self.bar.n)
            return
        t0, n0 = self._first
        if now > t0 and self.bar.n > n0:
            rate = 60.0 * (self.bar.n - n0) / (now - t0)
            self.bar.set_postfix_str(f"{rate:.1f} samples/min", refresh=False)


@contextlib.contextmanager
def progress_bar(total: int, desc: str) -> Iterator[_RateBar]:
    """A progress bar of ``total`` samples; call ``.update(n)`` as samples finish."""
    from tqdm import tqdm

    with tqdm(total=total, unit="sample", desc=desc) as bar:
        yield _RateBar(bar)
