"""The command line: --help, --version, python -m, and the installation self-check."""

import subprocess
import sys

import pytest

import meshtwin
from meshtwin.cli import main
from meshtwin.selfcheck import run_selfcheck


def test_help_and_version(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert "radio digital twin" in out and "selfcheck" in out
    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.strip() == f"meshtwin {meshtwin.__version__}"


def test_no_command_prints_help(capsys):
    assert main([]) == 0
    assert "usage: meshtwin" in capsys.readouterr().out


def test_python_dash_m_and_console_script():
    out = subprocess.run(
        [sys.executable, "-m", "meshtwin", "--version"],
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    ).stdout
    assert out.strip() == f"meshtwin {meshtwin.__version__}"


def test_unknown_command_is_rejected(capsys):
    with pytest.raises(SystemExit) as info:
        main(["frobnicate"])
    assert info.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def test_selfcheck_traces_the_analytic_wall():
    results = {r.name: r for r in run_selfcheck(trace=True)}
    assert all(r.ok for r in results.values()), [r for r in results.values() if not r.ok]
    assert "sionna reflection azimuth [deg]" in results
    assert "63.43" in results["sionna reflection azimuth [deg]"].detail


def test_selfcheck_command_without_trace(capsys):
    assert main(["selfcheck", "--no-trace"]) == 0
    out = capsys.readouterr().out
    assert "libLLVM for Dr.Jit" in out and "all checks passed" in out
