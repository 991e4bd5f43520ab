"""Choosing a Mitsuba variant that works on this machine, without ever aborting the process.

Order: ``cuda_ad_rgb`` (a CUDA device is there) -> ``llvm_ad_rgb`` (only with LLVM >= 17,
checked with ``drjit.detail.llvm_version()``: drjit 1.5 aborts the whole process with
Debian 12's LLVM 15 on AVX-512 machines, and refuses LLVM 14) -> ``scalar_rgb`` (mesh mode
only: Python sensor plugins are unusably slow there). ``DRJIT_LIBLLVM_PATH`` picks the LLVM
library drjit loads; ``scripts/ensure_llvm.sh`` installs Debian's libllvm19.
"""

from __future__ import annotations

import logging
import warnings

from scenes.errors import InputError

log = logging.getLogger("omnistereo.render")

MIN_LLVM = 17
JIT_VARIANTS = ("cuda_ad_rgb", "llvm_ad_rgb")
ALL_VARIANTS = (*JIT_VARIANTS, "scalar_rgb")


def llvm_status() -> tuple[bool, str]:
    """Whether the LLVM backend is safe to use, and why (version found or what is missing)."""
    import drjit as dr

    try:
        if not dr.has_backend(dr.JitBackend.LLVM):
            return False, "drjit found no LLVM library"
        version = tuple(dr.detail.llvm_version())
    except Exception as err:  # a broken install must not stop the scalar fallback
        return False, f"LLVM check failed ({err})"
    text = ".".join(str(v) for v in version)
    if version[0] < MIN_LLVM:
        return False, f"LLVM {text} is too old for drjit (needs >= {MIN_LLVM}; install libllvm19)"
    return True, f"LLVM {text}"


def cuda_status() -> tuple[bool, str]:
    import drjit as dr

    try:
        ok = bool(dr.has_backend(dr.JitBackend.CUDA))
    except Exception as err:
        return False, f"CUDA check failed ({err})"
    return ok, "CUDA device" if ok else "no CUDA device"


def available_variants() -> list[str]:
    import mitsuba as mi

    built = set(mi.variants())
    out = []
    if "cuda_ad_rgb" in built and cuda_status()[0]:
        out.append("cuda_ad_rgb")
    if "llvm_ad_rgb" in built and llvm_status()[0]:
        out.append("llvm_ad_rgb")
    if "scalar_rgb" in built:
        out.append("scalar_rgb")
    return out


def choose_variant(requested: str | None = None, mode: str = "analytic") -> str:
    """Pick and set the Mitsuba variant; log it; warn on a fallback.

    Parameters
    ----------
    requested : a variant name (``--variant``), or None for the best available
    mode : ``"analytic"`` needs a JIT variant; ``"mesh"`` runs anywhere

    Raises
    ------
    InputError
        when the requested variant cannot run here, or analytic mode has no JIT variant.
    """
    from scenes.interrupts import deferred

    with deferred():  # a Ctrl-C inside Mitsuba's import or set-up aborted the process
        return _choose_variant(requested, mode)


def _choose_variant(requested: str | None, mode: str) -> str:
    import mitsuba as mi

    avail = available_variants()
    if requested is not None:
        if requested not in ALL_VARIANTS:
            raise InputError(f"unknown variant {requested!r} (one of {', '.join(ALL_VARIANTS)})")
        if requested not in avail:
            why = {"llvm_ad_rgb": llvm_status()[1], "cuda_ad_rgb": cuda_status()[1]}.get(
                requested, "not built into this Mitsuba"
            )
            raise InputError(f"variant {requested} cannot run here: {why}")
        if requested == "scalar_rgb" and mode == "analytic":
            raise InputError("analytic mode needs a JIT variant (llvm_ad_rgb or cuda_ad_rgb)")
        variant = requested
    else:
        jit = [v for v in avail if v in JIT_VARIANTS]
        if jit:
            variant = jit[0]
        elif mode == "analytic":
            raise InputError(
                f"analytic mode needs a JIT variant and none can run here ({llvm_status()[1]}); "
                "use --mode mesh or install libllvm19"
            )
        else:
            variant = "scalar_rgb"
            msg = f"falling back to scalar_rgb: {llvm_status()[1]}"
            warnings.warn(msg, RuntimeWarning, stacklevel=2)
            log.warning(msg)
    mi.set_variant(variant)
    log.info("mitsuba variant %s", variant)
    return variant
