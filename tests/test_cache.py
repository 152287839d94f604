"""The compiled-code cache (cueing._cache, used by the NOC's derivative libraries): a
cached library is loaded only if this user owns it and nobody else can write it or its
folder; a cache folder that cannot be written falls back to a private temporary one."""

from __future__ import annotations

import os
import stat
import warnings
from pathlib import Path

import pytest

from cueing import _cache

ROOT_USER = hasattr(os, "geteuid") and os.geteuid() == 0
posix_only = pytest.mark.skipif(not hasattr(os, "geteuid"), reason="POSIX owners only")


@posix_only
def test_only_a_file_of_this_user_alone_is_trusted(tmp_path: Path) -> None:
    folder = tmp_path / "cache"
    folder.mkdir(mode=0o700)
    lib = folder / "x.so"
    lib.write_bytes(b"\x7fELF")
    lib.chmod(0o755)
    assert _cache.trusted_file(lib)
    for mode in (0o775, 0o757, 0o777):  # writable by the group or others
        lib.chmod(mode)
        assert not _cache.trusted_file(lib), oct(mode)
    lib.chmod(0o755)
    folder.chmod(0o777)  # anyone could swap the file
    assert not _cache.trusted_file(lib)
    folder.chmod(0o700)
    link = folder / "link.so"
    link.symlink_to(lib)
    assert not _cache.trusted_file(link)
    assert not _cache.trusted_file(folder / "absent.so")
    if ROOT_USER:  # another user's file (chown needs root)
        os.chown(lib, 4242, -1)
        assert not _cache.trusted_file(lib)


def test_an_unwritable_cache_folder_falls_back_to_a_private_temporary_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    blocker = tmp_path / "home-is-a-file"
    blocker.write_text("")  # no folder can be made below a regular file (even for root)
    monkeypatch.delenv(_cache.CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker / ".cache"))
    monkeypatch.setattr(_cache, "_FALLBACKS", {})
    monkeypatch.setattr(_cache.tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    with pytest.warns(RuntimeWarning, match="not writable or not private"):
        folder = _cache.cache_dir("noc")
    assert folder.is_dir() and str(folder).startswith(str(tmp_path / "tmp"))
    if hasattr(os, "geteuid"):
        st = os.stat(folder)
        assert st.st_uid == os.geteuid() and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # warned once
        assert _cache.cache_dir("noc") == folder
    # the same through $CUEING_CACHE_DIR
    monkeypatch.setenv(_cache.CACHE_ENV, str(blocker / "cache"))
    monkeypatch.setattr(_cache, "_FALLBACKS", {})
    with pytest.warns(RuntimeWarning):
        assert _cache.cache_dir("noc").is_dir()


@posix_only
def test_a_shared_fallback_of_someone_else_is_not_used(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``<tmp>/cueing-<uid>`` made beforehand by someone else (here: writable by all)."""
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv(_cache.CACHE_ENV, str(blocker / "cache"))
    monkeypatch.setattr(_cache, "_FALLBACKS", {})
    monkeypatch.setattr(_cache.tempfile, "tempdir", str(tmp_path))
    squatted = tmp_path / f"cueing-{os.geteuid()}"
    squatted.mkdir()
    squatted.chmod(0o777)
    with pytest.warns(RuntimeWarning):
        folder = _cache.cache_dir("noc")
    assert squatted not in folder.parents and folder.name.startswith("cueing-noc-")


def test_the_noc_does_not_load_a_tampered_library(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A cached derivative library made writable by others (then overwritten) is not
    loaded: compiled anew, and the function works (loading the garbage would fail)."""
    ca = pytest.importorskip("casadi")
    from cueing import noc

    monkeypatch.setenv(_cache.CACHE_ENV, str(tmp_path / "noc"))
    x = ca.SX.sym("x", 2)
    fun = ca.Function("cache_probe", [x], [ca.sin(x) * 3.0])
    first = noc._compiled(fun)
    libs = list((tmp_path / "noc").glob("cache_probe_*.so"))
    if not libs:
        pytest.skip("no C compiler: the NOC uses CasADi's virtual machine")
    assert float(first([0.5, 0.0])[0]) == pytest.approx(3.0 * 0.479425538604203)
    libs[0].unlink()  # replaced (a new file: the loaded one stays mapped in this process)
    libs[0].write_bytes(b"not a library")
    libs[0].chmod(0o666)
    again = noc._compiled(fun)
    assert float(again([0.5, 0.0])[0]) == pytest.approx(3.0 * 0.479425538604203)
    assert _cache.trusted_file(libs[0]) and libs[0].read_bytes()[:4] == b"\x7fELF"
