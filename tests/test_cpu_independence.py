"""A seeded lockstep run flies bit for bit the same on any x86-64 CPU.

NumPy picks SIMD kernels for some ufuncs at run time (on AVX-512 CPUs its transcendental
functions take SVML paths), and OpenBLAS picks its kernels per CPU: either, anywhere in
the flight path, makes a flight depend on the machine (flights are chaotic, so a last-bit
difference grows into another flight). This machine emulates other CPUs: it flies the
same short runs with NumPy's dispatched features above its baseline switched off
(``NPY_DISABLE_CPU_FEATURES``, the features queried from NumPy here, so the test means
the same on any x86-64 machine) and with another OpenBLAS kernel (``OPENBLAS_CORETYPE``),
and the true state of every UAV at every tick must be the same bits as with the defaults;
so must the compiled flight stack (``ZSWARM_WORLD_KERNELS=numba``, where Numba is
installed), compiled for this CPU and for the generic x86-64 (``NUMBA_CPU_NAME=generic``).
Where a C compiler is at hand, a counter preloaded in front of NumPy's BLAS and LAPACK
also shows that short flights call neither (a call that happens not to change the
rounding here would be missed by the emulation alone).
"""

from __future__ import annotations

import ctypes
import importlib.util
import json
import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT_DIR, require

pytestmark = pytest.mark.integration

FLY = ROOT_DIR / "tests" / "tools" / "fly_bits.py"
SCENARIOS = ("desert-gnss", "desert-uvdar")
#: set by the test for one environment each, removed from the default one
KNOBS = ("NPY_DISABLE_CPU_FEATURES", "OPENBLAS_CORETYPE", "ZSWARM_WORLD_KERNELS", "NUMBA_CPU_NAME")


def _umath():
    try:
        from numpy._core import _multiarray_umath as m
    except ImportError:  # NumPy 1.x
        from numpy.core import _multiarray_umath as m  # type: ignore[no-redef]
    return m


def dispatched_features() -> list[str]:
    """The features NumPy dispatches on that this CPU has, in NumPy's order (lowest first)."""
    m = _umath()
    return [f for f in m.__cpu_dispatch__ if m.__cpu_features__.get(f)]


def openblas_core() -> str | None:
    """The OpenBLAS kernel this process runs (OPENBLAS_CORETYPE or the CPU's), if NumPy's BLAS is OpenBLAS."""
    try:
        path = next(line.split()[-1] for line in open("/proc/self/maps") if "openblas" in line.lower())
        lib = ctypes.CDLL(path)
    except (OSError, StopIteration):
        return None
    for name in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename", "openblas_get_corename"):
        f = getattr(lib, name, None)
        if f is not None:
            f.restype = ctypes.c_char_p
            return f().decode()
    return None


def environments() -> dict[str, dict[str, str] | None]:
    """name -> the knobs of each emulated CPU (None: not possible on this machine)."""
    found = dispatched_features()
    envs: dict[str, dict[str, str] | None] = {
        # every dispatched feature off: NumPy's baseline loops, as on the oldest CPU it supports
        "numpy-baseline": {"NPY_DISABLE_CPU_FEATURES": " ".join(found)} if found else None,
        "numpy-avx2": None,
    }
    # on an AVX-512 machine: what an AVX2-only CPU would run
    for avx2 in ("X86_V3", "AVX2"):
        if avx2 in found and found[-1] != avx2:
            envs["numpy-avx2"] = {"NPY_DISABLE_CPU_FEATURES": " ".join(found[found.index(avx2) + 1 :])}
            break
    core = openblas_core()
    # Prescott (reported as "Katmai"): SSE3 kernels, no FMA; runs on any x86-64
    other = "Nehalem" if core in ("Prescott", "Katmai") else "Prescott"
    envs[f"openblas-{other.lower()}"] = {"OPENBLAS_CORETYPE": other} if core is not None else None
    # the compiled flight stack (world/kernels.py, the optional extra): compiled for this CPU,
    # and for the generic x86-64 (no AVX, no FMA: what the oldest CPU would run)
    numba = importlib.util.find_spec("numba") is not None
    envs["numba-host"] = {"ZSWARM_WORLD_KERNELS": "numba"} if numba else None
    envs["numba-generic"] = {"ZSWARM_WORLD_KERNELS": "numba", "NUMBA_CPU_NAME": "generic"} if numba else None
    return envs


def _fly(scenario: str, out: Path, knobs: dict[str, str]) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in KNOBS}
    env.update(knobs)
    cmd = [sys.executable, str(FLY), str(ROOT_DIR / "scenarios" / f"{scenario}.toml"), str(out)]
    cmd += ["--agents", "9", "--duration", "10", "--hover", "3"]  # the bits part from the first tick when they part
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)


@cache
def _flights(base: str) -> dict[tuple[str, str], Path]:
    """Every scenario under every environment, two at a time; (scenario, env) -> its folder."""
    jobs = {(s, "default"): {} for s in SCENARIOS}
    jobs |= {(s, e): knobs for s in SCENARIOS for e, knobs in environments().items() if knobs is not None}
    out = {key: Path(base) / f"{key[0]}-{key[1]}" for key in jobs}
    with ThreadPoolExecutor(max_workers=min(2, os.cpu_count() or 1)) as pool:
        done = dict(zip(jobs, pool.map(lambda k: _fly(k[0], out[k], jobs[k]), jobs)))
    for key, proc in done.items():
        assert proc.returncode == 0, f"{key}: {proc.stderr[-3000:]}"
    return out


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    return _flights(str(tmp_path_factory.mktemp("cpu")))


def first_difference(a: Path, b: Path) -> str | None:
    """None when the two flights are the same bits, else where and how much they part."""
    ta, tb = np.load(a / "truth.npz"), np.load(b / "truth.npz")
    if ta["t"].shape != tb["t"].shape:
        return f"{len(ta['t'])} ticks against {len(tb['t'])}"
    for field in ("position", "velocity", "heading", "omega"):
        same = [np.array_equal(x, y) for x, y in zip(ta[field], tb[field])]
        if not all(same):
            k = same.index(False)
            d = np.abs(ta["position"] - tb["position"]).max(axis=(1, 2))
            return (
                f"{field} differs from tick {k} (t = {ta['t'][k]:.1f} s) on: |Δposition| "
                f"{d[k]:.1e} m then, {d.max():.1e} m at most (t = {ta['t'][int(d.argmax())]:.1f} s)"
            )
    for name in ("metrics.csv", "trajectory.csv", "summary.json"):
        if (a / name).read_bytes() != (b / name).read_bytes():
            return f"the state is the same bits, but {name} differs"
    return None


@pytest.mark.parametrize("env", ["numpy-baseline", "numpy-avx2", "openblas", "numba-host", "numba-generic"])
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_a_seeded_flight_is_the_same_bits_on_another_cpu(flights, scenario, env):
    names = [e for e in environments() if e.startswith(env)]
    knobs = environments()[names[0]]
    if knobs is None and env.startswith("numba"):
        require(f"{env} (the optional extra zswarm[kernels])", modules=("numba",))
    if knobs is None:
        pytest.skip(f"{env}: nothing to emulate on this CPU (dispatched features: {dispatched_features()})")
    ref, other = flights[(scenario, "default")], flights[(scenario, names[0])]
    summary = json.loads((ref / "summary.json").read_text())
    assert summary["complete"] and summary["flight_time_s"] == 10.0, summary
    diff = first_difference(ref, other)
    assert diff is None, f"{scenario} under {knobs}: {diff}"


# --- no BLAS call at all: a counter in front of every BLAS/LAPACK entry NumPy imports -----------

#: one trampoline per symbol: count, then jump to the library's own (no stack frame of its own)
_TRAMPOLINE = """
static void *real_{s} __attribute__((used));
static unsigned long count_{s} __attribute__((used));
__attribute__((naked)) void {s}(void) {{
    __asm__("lock incq count_{s}(%rip)\\n\\tjmp *real_{s}(%rip)\\n");
}}
"""


def _blas_symbols() -> tuple[str, list[str]] | None:
    """(the BLAS library NumPy loaded, the symbols NumPy's extensions import from it), or None."""
    if shutil.which("nm") is None:
        return None
    lib = next((line.split()[-1] for line in open("/proc/self/maps") if "blas" in line.lower()), None)
    if lib is None:
        return None

    def nm(path, *flags) -> set[str]:
        out = subprocess.run(["nm", "-D", *flags, path], capture_output=True, text=True, check=True).stdout
        return {line.split()[-1].split("@")[0] for line in out.splitlines() if line.strip()}

    defined = nm(lib, "--defined-only")
    exts = [p for p in Path(np.__file__).parent.rglob("*.so") if p.parent.name in ("_core", "linalg")]
    wanted = sorted(set().union(*(nm(str(p), "--undefined-only") for p in exts)) & defined)
    return (lib, wanted) if wanted else None


def _counter(tmp: Path, symbols: list[str]) -> Path | None:
    """Build the counter: a shared object to preload, one trampoline per symbol."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return None
    body = "".join(_TRAMPOLINE.format(s=s) for s in symbols)
    names = ", ".join(f'"{s}"' for s in symbols)
    reals = ", ".join(f"&real_{s}" for s in symbols)
    counts = ", ".join(f"&count_{s}" for s in symbols)
    src = f"""#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
{body}
static const char *names[] = {{{names}}};
static void **reals[] = {{{reals}}};
static unsigned long *counts[] = {{{counts}}};
int zs_n(void) {{ return {len(symbols)}; }}
const char *zs_name(int i) {{ return names[i]; }}
unsigned long zs_count(int i) {{ return *counts[i]; }}
void zs_reset(void) {{ for (int i = 0; i < {len(symbols)}; i++) *counts[i] = 0; }}
__attribute__((constructor)) static void zs_init(void) {{
    const char *lib = getenv("ZS_BLAS_LIB");
    void *h = lib ? dlopen(lib, RTLD_NOW | RTLD_LOCAL) : NULL;
    if (!h) {{ fprintf(stderr, "blas counter: cannot open %s\\n", lib ? lib : "(ZS_BLAS_LIB unset)"); abort(); }}
    for (int i = 0; i < {len(symbols)}; i++)
        if (!(*reals[i] = dlsym(h, names[i]))) {{ fprintf(stderr, "blas counter: no %s\\n", names[i]); abort(); }}
}}
"""
    (tmp / "blas_counter.c").write_text(src)
    so = tmp / "blas_counter.so"
    r = subprocess.run(
        [cc, "-shared", "-fPIC", "-O1", "-o", str(so), str(tmp / "blas_counter.c"), "-ldl"], capture_output=True, text=True
    )
    return so if r.returncode == 0 else None


_COUNTED_FLIGHTS = """
import ctypes, json, sys
import numpy as np
c = ctypes.CDLL(sys.argv[1])
c.zs_name.restype, c.zs_count.restype = ctypes.c_char_p, ctypes.c_ulong
def counts():
    return {c.zs_name(i).decode(): c.zs_count(i) for i in range(c.zs_n()) if c.zs_count(i)}
a = np.arange(16.0).reshape(4, 4)
a @ a, np.linalg.inv(a + 10 * np.eye(4)), np.linalg.norm(a[0])  # the counter works: BLAS, LAPACK
out = {"check": counts()}
from zswarm.launch.inprocess import run_inprocess
from zswarm.config import Scenario
for path in sys.argv[2:]:
    c.zs_reset()
    run_inprocess(Scenario.load(path, agents=9, duration_s=6.0, hover_s=2.0, record=False))
    out[path] = counts()
print(json.dumps(out))
"""


def test_short_flights_make_no_blas_or_lapack_call(tmp_path):
    found = _blas_symbols()
    if found is None:
        pytest.skip("no BLAS library found in this process, or no nm")
    lib, symbols = found
    so = _counter(tmp_path, symbols)
    if so is None:
        pytest.skip("no C compiler to build the BLAS call counter")
    paths = [str(ROOT_DIR / "scenarios" / f"{s}.toml") for s in SCENARIOS]
    env = {**os.environ, "LD_PRELOAD": str(so), "ZS_BLAS_LIB": lib}
    r = subprocess.run(
        [sys.executable, "-c", _COUNTED_FLIGHTS, str(so), *paths], env=env, capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out.pop("check"), "the counter saw no call of a matrix product and an inverse: it is not in front of NumPy's BLAS"
    assert out == {p: {} for p in paths}, f"BLAS/LAPACK calls during the flights: {out}"
