"""Counting what Dr.Jit launches: the kernel-reuse contracts (opaque sensor parameters).

Dr.Jit's flags are per thread, ``KernelHistory`` included, and a kernel launched on a thread
whose flag is off is not recorded. ``mi.load_dict`` instantiates plugins on Dr.Jit's thread
pool, so a shape's or emitter's set-up kernels (e.g. a rectangle emitter's area) went into the
history only when the calling thread happened to run that task itself: under load a first pose
could show 1 kernel where the next showed 3 (measured: 2 to 80 of 80 recorded for 40 emitting
rectangles loaded in parallel). While ``fn`` runs the pool has no workers, so every task and
every launch is the calling thread's and all of them are recorded (same kernels, same hashes:
the thread count changes how a launch is split, not what is compiled).
"""


def jit_launches(fn) -> list[str]:
    """Hashes of the JIT kernels Dr.Jit launched while ``fn`` ran, one per launch, in order."""
    import gc

    import drjit as dr

    gc.collect()  # pending work of earlier tests' objects must not land in this history
    dr.eval()
    dr.sync_thread()
    threads = dr.thread_count()
    dr.set_thread_count(0)  # the loader's tasks run here, where the history flag is on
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
        dr.set_thread_count(threads)
    return [h["hash"] for h in hist if h["type"] == dr.KernelType.JIT]


def jit_kernels(fn) -> set[str]:
    """Hashes of the JIT kernels Dr.Jit launched while ``fn`` ran."""
    return set(jit_launches(fn))
