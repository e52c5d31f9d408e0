"""The compile cache trusts an entry only once verified: damaged libraries are removed and rebuilt
once, a cache that cannot be written falls back to the virtual machine with one warning, and the
build folder of a killed compiler is removed by the next process (issue 25)."""

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings

import casadi as ca
import numpy as np
import pytest

from smsrs_plan.model import compiled

# the cache of the child processes below: its first argument; f and g share a name and differ
CHILD = """
import sys, os
os.environ["SMSRS_PLAN_CACHE"] = sys.argv[1]
import casadi as ca
from smsrs_plan.model import compiled
x = ca.SX.sym("x", 3)
f = ca.Function("cache_probe", [x], [ca.densify(ca.vertcat(ca.sin(x[0]) * x[1], x[1] + x[2]))])
g = ca.Function("cache_probe", [x], [ca.densify(ca.vertcat(ca.cos(x[0]) * x[1], x[1] - x[2]))])
what = sys.argv[2]
if what == "build":
    assert compiled.compile_function(f, index=True) is not None
    assert compiled.compile_function(g, index=True) is not None
else:  # "use": the cached f (a truncated library must not kill this process)
    import warnings
    warnings.simplefilter("error")
    c = compiled.compile_function(f)
    assert c is not None
    print(compiled.compilations(), float(c([0.3, 0.5, 0.7])[0]))
"""


def _functions():
    x = ca.SX.sym("x", 3)
    f = ca.Function("cache_probe", [x], [ca.densify(ca.vertcat(ca.sin(x[0]) * x[1], x[1] + x[2]))])
    g = ca.Function("cache_probe", [x], [ca.densify(ca.vertcat(ca.cos(x[0]) * x[1], x[1] - x[2]))])
    return f, g


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A cache holding f's and g's libraries (and index entries), built by another process: this
    one has mapped none of them (so no library is replaced under a mapping of it)."""
    cache = tmp_path_factory.mktemp("built") / "cache"
    subprocess.run([sys.executable, "-c", CHILD, str(cache), "build"], check=True)
    return cache


@pytest.fixture
def cache(built, tmp_path, monkeypatch):
    """A copy of the built cache as this test's cache; no fallback said yet."""
    target = tmp_path / "cache"
    shutil.copytree(built, target)
    monkeypatch.setenv(compiled.CACHE_ENV, str(target))
    monkeypatch.setitem(compiled._state, "warned", False)
    return target


def _library(cache, fun):
    return compiled._source_and_library(fun)[1]


def _replace(path, data):  # as a new file (a library is never rewritten in place)
    tmp = path.with_name(path.name + ".new")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _check_matches(library):
    import hashlib

    size, digest = (library.parent / (library.name + ".sha256")).read_text().split()
    data = library.read_bytes()
    return int(size) == len(data) and hashlib.sha256(data).hexdigest() == digest


def _damage(library, fault, other):
    data = library.read_bytes()
    check = library.with_name(library.name + compiled.CHECK_SUFFIX)
    if fault == "empty":
        _replace(library, b"")
    elif fault == "garbage":
        _replace(library, np.random.default_rng(0).bytes(len(data)))
    elif fault == "other architecture":  # ELF e_machine 183: AArch64
        _replace(library, data[:18] + (183).to_bytes(2, "little") + data[20:])
    elif fault == "another function's, with its check file":
        _replace(library, other.read_bytes())
        shutil.copyfile(other.with_name(other.name + compiled.CHECK_SUFFIX), check)
    elif fault == "no check file":
        check.unlink()
    elif fault == "check file of garbage":
        check.write_bytes(b"\xff\xfe garbage")


FAULTS = (
    "empty",
    "garbage",
    "other architecture",
    "another function's, with its check file",
    "no check file",
    "check file of garbage",
)


@pytest.mark.parametrize("fault", FAULTS)
def test_a_damaged_library_is_removed_and_rebuilt_once(cache, fault):
    f, g = _functions()
    library = _library(cache, f)
    _damage(library, fault, _library(cache, g))
    before = compiled.compilations()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no fallback: the rebuilt library is used
        fast = compiled.compile_function(f)
    assert fast is not None and fast.class_name() == "External"
    assert compiled.compilations() == before + 1
    assert _check_matches(library)
    for q in np.random.default_rng(1).uniform(-1, 1, (5, 3)):
        np.testing.assert_array_equal(np.array(fast(q)), np.array(f(q)))
    assert compiled.compile_function(f) is not None and compiled.compilations() == before + 1


def test_a_truncated_library_is_rebuilt_and_never_mapped(cache):
    """dlopen of a truncated library killed the process with SIGBUS, on every later run: the
    size and checksum are checked before it is loaded (in a child: a regression kills it, not
    the test session)."""
    f, _ = _functions()
    library = _library(cache, f)
    _replace(library, library.read_bytes()[: library.stat().st_size // 2])
    child = subprocess.run(
        [sys.executable, "-c", CHILD, str(cache), "use"], capture_output=True, text=True
    )
    assert child.returncode == 0, child.stderr
    compilations, value = child.stdout.split()
    assert compilations == "1" and float(value) == float(f([0.3, 0.5, 0.7])[0])
    assert _check_matches(library)


@pytest.mark.parametrize("fault", ("garbage", "truncated"))
def test_when_cached_does_not_use_a_damaged_library_and_removes_it(cache, fault):
    f, _ = _functions()
    library = _library(cache, f)
    data = library.read_bytes()
    garbage = np.random.default_rng(2).bytes(len(data))
    _replace(library, data[: len(data) // 2] if fault == "truncated" else garbage)
    when = compiled.WhenCached(f)
    entry = cache / when.index
    assert entry.exists()
    before = compiled.compilations()
    assert when.compiled() is None and when.function() is f
    assert compiled.compilations() == before  # never compiles
    assert not library.exists() and not entry.exists()
    assert not library.with_name(library.name + compiled.CHECK_SUFFIX).exists()
    assert compiled.compile_function(f, index=True) is not None  # rebuilt, found again
    assert compiled.WhenCached(f).compiled() is not None


def _one_fallback(caught):
    said = [str(w.message) for w in caught if "virtual machine" in str(w.message)]
    assert len(said) == 1, said
    return said[0]


def test_a_cache_path_that_is_a_file_falls_back_to_the_vm_with_one_warning(tmp_path, monkeypatch):
    path = tmp_path / "cache"
    path.write_text("not a folder")
    monkeypatch.setenv(compiled.CACHE_ENV, str(path))
    monkeypatch.setitem(compiled._state, "warned", False)
    f, g = _functions()
    with pytest.warns(UserWarning) as caught:
        assert compiled.compile_function(f, index=True) is None
        assert compiled.compile_function(g) is None
    assert "cannot be written" in _one_fallback(caught)
    assert compiled.WhenCached(f).compiled() is None
    assert path.read_text() == "not a folder"


def test_home_that_is_a_file_falls_back_to_the_vm(tmp_path, monkeypatch):
    home = tmp_path / "home"
    home.write_text("not a folder")
    monkeypatch.delenv(compiled.CACHE_ENV, raising=False)
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setitem(compiled._state, "warned", False)
    assert compiled.cache_dir() == home / ".cache" / "smsrs-plan"
    f, _ = _functions()
    with pytest.warns(UserWarning) as caught:
        assert compiled.compile_function(f) is None
    assert "cannot be written" in _one_fallback(caught)
    assert compiled.WhenCached(f).compiled() is None


def test_a_read_only_cache_keeps_its_good_entries_and_falls_back_for_the_rest(cache, monkeypatch):
    """A read-only file system (EROFS from every attempt to create in the cache; as root a
    chmod would not stop the writes, so the error is injected where the cache is written)."""
    f, g = _functions()
    damaged = _library(cache, g)
    _replace(damaged, b"")

    def read_only(*args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(compiled.tempfile, "mkdtemp", read_only)
    monkeypatch.setattr(compiled, "write_atomic", read_only)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert compiled.compile_function(f, index=True) is not None  # verified: used
    with pytest.warns(UserWarning) as caught:
        assert compiled.compile_function(g) is None
    assert "Read-only file system" in _one_fallback(caught)


def test_a_full_file_system_falls_back_to_the_vm(tmp_path):
    """The writes fail for real: a file-size limit of 1 kB (RLIMIT_FSIZE, SIGXFSZ ignored)
    makes writing the C source fail with EFBIG, as a full disk fails with ENOSPC."""
    code = (
        "import resource, signal, warnings, sys\n"
        "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
        "resource.setrlimit(resource.RLIMIT_FSIZE, (1000, 1000))\n"
        + CHILD.split("what = sys.argv[2]")[0]
        + "with warnings.catch_warnings(record=True) as caught:\n"
        "    warnings.simplefilter('always')\n"
        "    assert compiled.compile_function(f, index=True) is None\n"
        "    assert compiled.compile_function(g) is None\n"
        "print(len(caught), caught[0].message)\n"
    )
    cache = tmp_path / "cache"
    child = subprocess.run([sys.executable, "-c", code, str(cache)], capture_output=True, text=True)
    assert child.returncode == 0, child.stderr
    assert child.stdout.startswith("1 ") and "virtual machine" in child.stdout
    assert "File too large" in child.stdout
    assert not [p for p in cache.iterdir() if p.name.startswith(compiled.BUILD_PREFIX)]


def test_the_build_folder_of_a_compiler_killed_is_removed_by_the_next_process(
    tmp_path, monkeypatch
):
    """SIGKILL to a process and its compiler while gcc runs left its temporary folder for ever:
    the build folder (gcc's $TMPDIR too) is in the cache, and the next process that uses the
    cache removes it (its pid is gone)."""
    cache = tmp_path / "cache"
    marker = tmp_path / "compiler-started"
    wrapper = tmp_path / "slow-cc"
    wrapper.write_text(f'#!/bin/sh\ntouch "{marker}"\nsleep 60\nexec gcc "$@"\n')
    wrapper.chmod(0o755)
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(cache), "build"],
        env=dict(os.environ, CC=str(wrapper)),
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not marker.exists() and child.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert marker.exists(), "the compiler never started"
    finally:
        os.killpg(child.pid, signal.SIGKILL)
        child.wait()
    left = [p for p in cache.iterdir() if p.name.startswith(compiled.BUILD_PREFIX)]
    assert len(left) == 1 and (left[0] / "cache_probe.c").exists()

    monkeypatch.setenv(compiled.CACHE_ENV, str(cache))
    monkeypatch.setattr(compiled, "_swept", set())
    f, _ = _functions()
    assert compiled.compile_function(f) is not None
    assert not left[0].exists()
    assert sorted(p.name for p in cache.iterdir()) == sorted(
        [_library(cache, f).name, _library(cache, f).name + compiled.CHECK_SUFFIX]
    )


def test_ik_on_a_cache_of_truncated_libraries_plans_and_rebuilds_them(
    tmp_path, monkeypatch, run_cli
):
    """The command line end to end: `ik --compiled yes` fills a cache, every library in it is
    cut to half (SIGBUS on every later run before), and the next run answers the same (exit 0)
    with the libraries rebuilt."""
    env_cache = tmp_path / "cache"
    monkeypatch.setenv(compiled.CACHE_ENV, str(env_cache))  # the child processes' cache
    first = run_cli("ik", "case1", "--compiled", "yes", "--json", "-q")
    assert first.returncode == 0, first.stderr
    libraries = sorted(env_cache.glob("*.so"))
    assert len(libraries) >= 2
    for library in libraries:
        _replace(library, library.read_bytes()[: library.stat().st_size // 2])
    again = run_cli("ik", "case1", "--compiled", "yes", "--json", "-q")
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)["q_deg"] == json.loads(first.stdout)["q_deg"]
    assert all(_check_matches(library) for library in libraries)
