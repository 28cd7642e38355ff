"""libLLVM discovery, tested on fake library folders."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from meshtwin import _llvm

REPO = Path(__file__).resolve().parents[1]


def _touch(folder: Path, *names: str) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for n in names:
        (folder / n).write_bytes(b"\x7fELF fake")


@pytest.mark.parametrize(
    ("name", "version"),
    [
        ("/usr/lib/x86_64-linux-gnu/libLLVM-19.so", 19),
        ("/usr/lib/x86_64-linux-gnu/libLLVM-19.so.1", 19),
        ("/usr/lib/x86_64-linux-gnu/libLLVM-14.0.6.so.1", 14),
        ("/usr/lib/x86_64-linux-gnu/libLLVM.so.22.1", 22),
        ("/usr/lib/llvm-18/lib/libLLVM.so", 18),
        ("/opt/homebrew/opt/llvm@20/lib/libLLVM.dylib", 20),
        ("/usr/lib/libLLVM.so", None),
        ("/usr/lib/libLLVMSupport.a", None),
        ("/usr/lib/libllvm-19.so", None),
    ],
)
def test_parse_llvm_version(name, version):
    assert _llvm.parse_llvm_version(name) == version


def test_newest_usable_library_is_chosen(tmp_path):
    _touch(tmp_path / "lib", "libLLVM-15.so.1", "libLLVM-19.so.1", "libLLVM.so.22.1")
    _touch(tmp_path / "llvm-18" / "lib", "libLLVM.so")
    env: dict[str, str] = {}
    st = _llvm.configure(env, [tmp_path / "lib", str(tmp_path / "llvm-*" / "lib")])
    assert [lib.version for lib in st.found] == [22, 19, 18, 15]
    assert st.source == "found"
    assert st.version == 22
    assert env[_llvm.ENV_VAR] == str(tmp_path / "lib" / "libLLVM.so.22.1")
    assert _llvm.require_usable_llvm(st) == env[_llvm.ENV_VAR]


def test_untested_17_and_18_are_not_chosen(tmp_path):
    _touch(tmp_path, "libLLVM-17.so", "libLLVM-18.so.1")
    env: dict[str, str] = {}
    st = _llvm.configure(env, [tmp_path])
    assert _llvm.ENV_VAR not in env
    assert st.source == "none"


def test_only_old_llvm_gives_clear_error(tmp_path):
    _touch(tmp_path, "libLLVM-15.so.1", "libLLVM-16.so")
    env: dict[str, str] = {}
    st = _llvm.configure(env, [tmp_path])
    assert _llvm.ENV_VAR not in env
    with pytest.raises(_llvm.LLVMNotFoundError) as info:
        _llvm.require_usable_llvm(st)
    msg = str(info.value)
    assert "LLVM 15" in msg and "LLVM 16" in msg
    assert "libllvm19" in msg and "fmaximum" in msg and _llvm.ENV_VAR in msg


def test_user_setting_is_kept(tmp_path):
    _touch(tmp_path, "libLLVM-22.so")
    mine = tmp_path / "custom" / "libLLVM-19.so.1"
    _touch(mine.parent, mine.name)
    env = {_llvm.ENV_VAR: str(mine)}
    st = _llvm.configure(env, [tmp_path])
    assert env[_llvm.ENV_VAR] == str(mine)
    assert st.source == "user"
    assert _llvm.require_usable_llvm(st) == str(mine)


@pytest.mark.parametrize("name", ["libLLVM-15.so", "missing/libLLVM-19.so"])
def test_bad_user_setting_is_reported(tmp_path, name):
    if not name.startswith("missing"):
        _touch(tmp_path, name)
    env = {_llvm.ENV_VAR: str(tmp_path / name)}
    st = _llvm.configure(env, [tmp_path])
    with pytest.raises(_llvm.LLVMNotFoundError, match="libllvm19"):
        _llvm.require_usable_llvm(st)


def test_dangling_symlink_is_ignored(tmp_path):
    (tmp_path / "libLLVM-20.so").symlink_to(tmp_path / "nowhere.so")
    _touch(tmp_path, "libLLVM-19.so")
    st = _llvm.configure({}, [tmp_path])
    assert [lib.version for lib in st.found] == [19]


def _clean_env(tmp_path: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != _llvm.ENV_VAR}
    env[_llvm.SEARCH_ENV_VAR] = str(tmp_path)
    return env


def test_first_sionna_use_raises_before_drjit_is_loaded(tmp_path):
    _touch(tmp_path, "libLLVM-15.so.1")
    code = (
        "import sys\n"
        "import meshtwin\n"
        "from meshtwin._sionna import import_sionna_rt\n"
        "from meshtwin._llvm import LLVMNotFoundError\n"
        "try:\n"
        "    import_sionna_rt()\n"
        "except LLVMNotFoundError as e:\n"
        "    print('ERR', e)\n"
        "print('drjit loaded:', 'drjit' in sys.modules)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        env=_clean_env(tmp_path),
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    ).stdout
    assert "ERR" in out and "LLVM 15" in out and "apt-get install libllvm19" in out
    assert "drjit loaded: False" in out


def test_import_sets_env_before_anything_else(tmp_path):
    _touch(tmp_path, "libLLVM-19.so.1")
    code = "import os, meshtwin; print(os.environ['DRJIT_LIBLLVM_PATH'])"
    out = subprocess.run(
        [sys.executable, "-c", code],
        env=_clean_env(tmp_path),
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    ).stdout
    assert out.strip() == str(tmp_path / "libLLVM-19.so.1")


def test_script_mode_used_by_setup(tmp_path):
    _touch(tmp_path / "old", "libLLVM-15.so")
    _touch(tmp_path / "new", "libLLVM-19.so")
    script = REPO / "meshtwin" / "_llvm.py"
    env = {k: v for k, v in os.environ.items() if k != _llvm.ENV_VAR}
    bad = subprocess.run(
        [sys.executable, str(script), str(tmp_path / "old")],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 1 and "libllvm19" in bad.stderr
    good = subprocess.run(
        [sys.executable, str(script), str(tmp_path / "new")],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert good.returncode == 0 and good.stdout.strip() == str(tmp_path / "new" / "libLLVM-19.so")
