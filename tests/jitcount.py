"""Counting what Dr.Jit launches: the kernel-reuse contracts (opaque sensor parameters)."""


def jit_kernels(fn) -> set[str]:
    """Hashes of the JIT kernels Dr.Jit launched while ``fn`` ran."""
    import gc

    import drjit as dr

    gc.collect()  # pending work of earlier tests' objects must not land in this history
    dr.eval()
    dr.sync_thread()
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    dr.kernel_history_clear()
    gc.disable()  # a collection inside fn could free (and so evaluate) foreign variables
    try:
        fn()
        dr.eval()
        dr.sync_thread()
        hist = dr.kernel_history()
    finally:
        gc.enable()
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    return {h["hash"] for h in hist if h["type"] == dr.KernelType.JIT}
