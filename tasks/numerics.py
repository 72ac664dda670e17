"""The same rows on any x86-64 machine: every numerical library that picks its kernels by the CPU is
pinned to one x86-64 level before it loads.

torch's ATen kernels, MKL and oneDNN (torch's BLAS and convolutions), NumPy's SIMD loops, OpenBLAS
(NumPy's and SciPy's BLAS) and Mesa's llvmpipe (the renderer) each choose code by the CPU they find, and
the choices differ in the last bits of a sum; a RANSAC, a grasp ranking or a push direction then takes
another branch, and a campaign's rows differ between two machines (`scripts/bench_isa.py` measures
which stage moves; docs/benchmarks.md has its figures). `BINPICK_NUMERICS` chooses the level:

- `x86-64-v3` (AVX2 and FMA: Intel Core since Haswell, AMD since Excavator), the default where the CPU has
  it, so that an AVX2 machine and an AVX-512 one choose the same kernels;
- `x86-64-v2` (SSE4.2): the same rows on any x86-64 CPU of the last fifteen years, slower;
- `native`: each library's own choice.

A variable the user has set is never changed, and no level asks for more than the CPU has (a kernel
the CPU lacks would crash). The pins hold only in a process that had not loaded the libraries when
binpick was imported: binpick's command line, its pytest plugin and every campaign worker (they start
afresh with this process's environment); `state()` says whether they held, and every run's provenance
records it.
"""

from __future__ import annotations

import os
import sys

VARIABLE = "BINPICK_NUMERICS"
NATIVE = "native"
# Each level's variables: what makes every library dispatch to that level's code on a newer CPU.
LEVELS: dict[str, dict[str, str]] = {
    "x86-64-v3": {
        "ATEN_CPU_CAPABILITY": "avx2",
        "MKL_CBWR": "AVX2",
        "MKL_ENABLE_INSTRUCTIONS": "AVX2",
        "ONEDNN_MAX_CPU_ISA": "AVX2",
        "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
        "OPENBLAS_CORETYPE": "Haswell",
        "GALLIUM_OVERRIDE_CPU_CAPS": "avx",
        "LP_NATIVE_VECTOR_WIDTH": "256",
    },
    "x86-64-v2": {
        "ATEN_CPU_CAPABILITY": "default",
        "MKL_CBWR": "SSE4_2",
        "MKL_ENABLE_INSTRUCTIONS": "SSE4_2",
        "ONEDNN_MAX_CPU_ISA": "SSE41",
        "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",
        "OPENBLAS_CORETYPE": "Nehalem",
        "GALLIUM_OVERRIDE_CPU_CAPS": "sse4.1",
        "LP_NATIVE_VECTOR_WIDTH": "128",
        # glibc's libm picks FMA variants of exp, sin, pow, ... on v3 CPUs (every v3 and v4 CPU takes
        # the same ones); read by the dynamic loader, so it holds in the processes started after it
        "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX",
    },
}
AT_PROCESS_START = {"GLIBC_TUNABLES"}  # read before Python starts: hold in the workers binpick starts
ORDER = ("x86-64-v2", "x86-64-v3")  # lowest first
LIBRARIES = ("numpy", "torch", "scipy", "mujoco", "open3d")
_state: dict = {}


def machine_level() -> str:
    """The highest pinnable level this CPU has ('unknown' off x86 or below x86-64-v2)."""
    from binpick.tasks.provenance import cpu, isa_level

    level = isa_level(cpu()[1]).split("+")[0]
    if level == "x86-64-v4":
        return "x86-64-v3"
    return level if level in LEVELS else "unknown"


def chosen_level(wanted: str | None = None) -> str:
    """The level to pin: `wanted` (default: `BINPICK_NUMERICS`, else the highest this CPU has), never
    above this CPU's; `native` where there is nothing to pin.

    Raises:
        ValueError: `wanted` is not a level or `native`.
    """
    wanted = (wanted if wanted is not None else os.environ.get(VARIABLE, "")).strip() or "auto"
    if wanted == NATIVE:
        return NATIVE
    if wanted != "auto" and wanted not in LEVELS:
        raise ValueError(f"{VARIABLE}={wanted!r}: choose one of {', '.join((*LEVELS, NATIVE))}")
    machine = machine_level()
    if machine not in LEVELS:
        return NATIVE
    if wanted == "auto" or ORDER.index(wanted) > ORDER.index(machine):
        return machine
    return wanted


def pin(wanted: str | None = None) -> dict:
    """Set the chosen level's variables that the user has not set (once per process; binpick's
    `__init__` calls it before anything loads a numerical library). Returns `state()`."""
    if not _state:
        level = chosen_level(wanted)
        loaded = [name for name in LIBRARIES if name in sys.modules]
        pinned = {}
        for key, value in LEVELS.get(level, {}).items():
            if key not in os.environ:
                os.environ[key] = value
                pinned[key] = value
        _state.update(level=level, set_by_binpick=pinned, loaded_before=loaded)
    return state()


def state() -> dict:
    """The level, the variables binpick set and those already set (by the user, or inherited from the
    binpick process that started this one), and whether the pins hold in this process (not when a
    library had loaded before binpick, e.g. the user's `import numpy` first, or where a variable is
    read only at a process's start); campaign workers start afresh, so they hold there."""
    variables = sorted({key for level in LEVELS.values() for key in level})
    pinned = _state.get("set_by_binpick", {})
    already = {k: os.environ[k] for k in variables if k in os.environ and k not in pinned}
    return {
        "level": _state.get("level", NATIVE),
        "holds_in_this_process": not _state.get("loaded_before") and not (AT_PROCESS_START & set(pinned)),
        "loaded_before": list(_state.get("loaded_before", [])),
        "set_by_binpick": dict(_state.get("set_by_binpick", {})),
        "already_set": already,
    }
