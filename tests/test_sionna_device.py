"""Which device Sionna RT runs on: the CUDA variant where Dr.Jit finds a GPU, else the CPU's
(``MESHTWIN_RT_DEVICE`` forces one). No test needs a GPU."""

import os
import subprocess
import sys

import pytest

from meshtwin._sionna import DEVICE_ENV_VAR, RT_VARIANTS, choose_variant


@pytest.mark.parametrize(
    ("requested", "cuda", "want"),
    [
        (None, False, "cpu"),
        ("", True, "cuda"),
        ("auto", True, "cuda"),
        ("AUTO", False, "cpu"),
        ("cpu", True, "cpu"),
        ("cuda", True, "cuda"),
    ],
)
def test_the_variant_follows_the_request_and_the_device(requested, cuda, want):
    assert choose_variant(requested, cuda) == RT_VARIANTS[want]


def test_bad_requests_are_named():
    with pytest.raises(ValueError, match="MESHTWIN_RT_DEVICE='gpu': expected auto, cpu or cuda"):
        choose_variant("gpu", True)
    with pytest.raises(ValueError, match="finds no CUDA device"):
        choose_variant("cuda", False)


def _import_in_child(device: str) -> subprocess.CompletedProcess:
    code = (
        "from meshtwin._sionna import import_sionna_rt, rt_variant\n"
        "import_sionna_rt(); print(rt_variant())"
    )
    env = dict(os.environ, **{DEVICE_ENV_VAR: device})
    return subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300
    )


def test_this_machine_runs_on_the_requested_cpu():
    done = _import_in_child("cpu")
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == RT_VARIANTS["cpu"]


def test_cuda_on_a_machine_without_one_is_a_clear_error():
    done = _import_in_child("cuda")
    if done.returncode == 0:  # a GPU machine: it runs on the GPU
        assert done.stdout.strip() == RT_VARIANTS["cuda"]
        return
    assert "finds no CUDA device" in done.stderr
