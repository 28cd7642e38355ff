"""Benchmark: ``meshtwin calibrate`` on the first samples of a shipped scenario.

Generates the scenario's first ``--samples`` samples (small images: the calibration reads the
perception's masks and depth, not the pixels' colours) with ``meshtwin synth`` in a subprocess,
then calibrates on them with the oracle and the noisy perception and prints, for each, the
seconds taken and every estimate beside the generator's true value (its ground-truth sidecar,
which only this benchmark reads). Use a seen scenario: ``synth31`` is never tuned on.

    .venv/bin/python benchmarks/calibrate.py scenes/synth32.json --samples 100
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

#: (estimate field, truth field, unit scale, unit) of the printed rows.
ROWS = (
    ("heading_offset_deg", "heading_offset_deg", 1.0, "deg"),
    ("gps_lag_s", "gps_lag_s", 1000.0, "ms"),
    ("camera_yaw_deg", "camera_yaw_deg", 1.0, "deg"),
    ("camera_pitch_deg", "camera_pitch_deg", 1.0, "deg"),
)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario", help="scenario file (a seen one: scenes/synth32.json)")
    p.add_argument("--samples", type=int, default=100, help="calibration samples (100)")
    p.add_argument("--out", default="runs/bench-calibrate", help="data folder (reused)")
    p.add_argument("--size", default="160x90", help="image size WxH (160x90)")
    a = p.parse_args(argv)
    if Path(a.scenario).stem == "synth31":
        p.error("synth31 is the unseen scenario: calibrate on a seen one")
    w, h = (int(v) for v in a.size.split("x"))
    data = Path(a.out) / Path(a.scenario).stem
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "meshtwin", "synth", a.scenario, "--out", str(data)]
    cmd += ["--samples", str(a.samples), "--width", str(w), "--height", str(h)]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    seconds = time.perf_counter() - t0
    print(f"data: {a.samples} samples of {a.scenario} at {w}x{h} ({seconds:.0f} s)")

    from meshtwin.data import read_scenario
    from meshtwin.sitecal import calibrate_site
    from meshtwin.synth.deployment import read_truth

    ds = read_scenario(data)
    truth = read_truth(data)
    print(
        f"machine: {os.cpu_count()} CPU cores ({platform.machine()}), Python "
        f"{platform.python_version()}"
    )
    print("| perception | seconds | estimate | value | truth | error |")
    print("|---|---|---|---|---|---|")
    for perception in ("oracle", "noisy"):
        t = time.perf_counter()
        cal = calibrate_site(ds, range(len(ds.index)), perception=perception)
        seconds = time.perf_counter() - t
        est = cal.to_dict()
        for field, true_field, scale, unit in ROWS:
            value, real = est[field] * scale, getattr(truth, true_field) * scale
            print(
                f"| {perception} | {seconds:.1f} | {field.removesuffix('_deg').removesuffix('_s')}"
                f" [{unit}] | {value:+.2f} | {real:+.2f} | {value - real:+.2f} |"
            )
        # RMS over the fitted beams (those with a steering offset), the truth's mean removed (a
        # common offset is the heading's, a common gain every sample's); a gain shrunk to the
        # model's is 0
        done = np.asarray(est["beam_steering_offsets_deg"]) != 0.0
        for name, key, real, unit in (
            ("beam steering", "beam_steering_offsets_deg", truth.beam_steering_offset_deg, "deg"),
            ("beam gain", "beam_gain_offsets_db", truth.beam_gain_db, "dB"),
        ):
            value = np.asarray(est[key])
            if not done.any() or real.size == 0:
                print(f"| {perception} | {seconds:.1f} | {name} [{unit}] | no beam fitted | | |")
                continue
            want = real[done] - real[done].mean()
            print(
                f"| {perception} | {seconds:.1f} | {name} RMS [{unit}], {done.sum()} beams | "
                f"{_rms(value[done]):.2f} | {_rms(want):.2f} | {_rms(value[done] - want):.2f} |"
            )
    return 0


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


if __name__ == "__main__":
    raise SystemExit(main())
