"""The general search (Sec. VI) on the paper room, in one run.

* E, ~100 measurement x ~1000 placement samples (the paper's setting): the exact pruned
  search with the compiled kernel, the same search in numpy (the fallback), and numpy
  evaluating every pair on every point;
* the trace covariance criterion at ``design --method search --criterion trace``'s own
  sampling (180 x 1136): compiled kernel with the trace bounds against the numpy search;
* N cameras (``design --method search --cameras 3``, what the command runs, at its own
  sampling): the N = 3 search on the paper room and the pillared corridor, its time against
  the N = 2 search in the same process, the exact triple pass's pruning ratio and the
  heuristic's gap to it; ``--cameras-numpy`` adds the same without compiled kernels;
* ``--grid-1cm``: the placement strip every 1 cm (51,051 samples, 1.28e9 pairs), pruned
  (exhaustive in the sense that every pair is either evaluated or cut by a proven bound),
  compiled against numpy.

Every variant must pick the same pair. Times are the best of a few runs; compare ratios.

    python benchmarks/bench_search.py [--grid-1cm]
"""

from __future__ import annotations

import argparse
import os
import time

from optimize.general import candidates, sample_room, search_pairs
from scenes.room import EXAMPLES, load_room


def run(room, m_step, p_step, prune, repeat=3, criterion="E", jit=True):
    os.environ["OMNISTEREO_NO_JIT"] = "" if jit else "1"
    best = None
    try:
        for _ in range(repeat):
            t0 = time.perf_counter()
            M, C = sample_room(room, m_step, p_step)
            cand = candidates(room, M, C)
            res = search_pairs(cand, M, criterion, prune=prune)
            t = time.perf_counter() - t0
            if best is None or t < best[0]:
                best = (t, res, len(M), len(C))
    finally:
        os.environ.pop("OMNISTEREO_NO_JIT", None)
    return best


def show(label, t, res, nm, nc):
    P = res.candidates.position
    a, b = sorted((P[res.i], P[res.j]), key=lambda p: p[0])
    st = res.stats
    print(
        f"{label:<34} {t:8.3f} s  {st['criterion']} {res.value:.6g}  "
        f"cams ({a[0]:+.3f},{a[1]:+.3f},{a[2]:+.3f}) ({b[0]:+.3f},{b[1]:+.3f},{b[2]:+.3f})  "
        f"{nm} x {nc} samples, {st['pairs']} pairs, {st['point_evaluations']} point evals"
    )


def same(a, b) -> bool:
    return {a[1].i, a[1].j} == {b[1].i, b[1].j}


def main():
    from optimize import kernels

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid-1cm", action="store_true")
    ap.add_argument("--cameras-only", action="store_true", help="only the N-camera part")
    ap.add_argument("--cameras-numpy", action="store_true", help="N cameras without kernels too")
    args = ap.parse_args()
    bench_cameras(args.cameras_numpy)
    if args.cameras_only:
        return
    jit = kernels.get("pair_e") is not None
    room = load_room(EXAMPLES / "paper-room.toml")
    m_step, p_step = 1.5, 0.075  # 96 measurement x 1072 placement samples
    run(room, m_step, p_step, True, repeat=1)  # compile or load the kernels
    tp = run(room, m_step, p_step, True, repeat=5)
    show("E, pruned, compiled" if jit else "E, pruned (no kernel here)", *tp)
    tn = run(room, m_step, p_step, True, jit=False)
    show("E, pruned, numpy", *tn)
    tf = run(room, m_step, p_step, False, repeat=1)
    show("E, every pair, every point (numpy)", *tf)
    assert tp[1].value == tf[1].value == tn[1].value and same(tp, tf) and same(tn, tf)
    print(
        f"E search: compiled {tn[0] / tp[0]:.1f}x faster than numpy pruned, "
        f"{tf[0] / tp[0]:.1f}x than every pair (numpy pruned: {tf[0] / tn[0]:.1f}x)"
    )
    run(room, None, None, True, repeat=1, criterion="trace")
    tc = run(room, None, None, True, criterion="trace")
    show("trace, pruned, compiled" if jit else "trace, pruned (no kernel)", *tc)
    tcn = run(room, None, None, True, repeat=1, criterion="trace", jit=False)
    show("trace, pruned, numpy", *tcn)
    assert same(tc, tcn), "the compiled trace search picked another pair"
    print(f"trace search: compiled {tcn[0] / tc[0]:.1f}x faster than numpy, same pair")
    if args.grid_1cm:
        tg = run(room, m_step, 0.01, True, repeat=1)
        show("E, 1 cm grid, pruned, compiled" if jit else "E, 1 cm grid, pruned", *tg)
        if jit:
            tgn = run(room, m_step, 0.01, True, repeat=1, jit=False)
            show("E, 1 cm grid, pruned, numpy", *tgn)
            assert same(tg, tgn) and tg[1].value == tgn[1].value
            print(f"1 cm grid: compiled {tgn[0] / tg[0]:.1f}x faster than numpy, same pair")


def bench_cameras(numpy_too: bool) -> None:
    """``design ROOM --method search --cameras N`` for N = 2, 3, 4 (the command's own call)."""
    from optimize.design import design

    for name in ("paper-room.toml", "pillared-corridor.toml"):
        room = load_room(EXAMPLES / name)
        design(room, "search", cameras=3)  # load (or compile) the kernels once
        variants = [("compiled", "")] + ([("numpy", "1")] if numpy_too else [])
        for label, nojit in variants:
            os.environ["OMNISTEREO_NO_JIT"] = nojit
            try:
                times = {}
                for n in (2, 3, 4):
                    t0 = time.perf_counter()
                    rig = design(room, "search", cameras=n)
                    times[n] = time.perf_counter() - t0
                    st = rig.search
                    extra = ""
                    if "pruning_ratio" in st:
                        extra = (
                            f", {st['triples']} triples, {st['triples_evaluated']} evaluated "
                            f"(pruning ratio {st['pruning_ratio']:.7f}), heuristic gap "
                            f"{100 * st['heuristic_gap']:.3f} %"
                        )
                    print(
                        f"{name:<24} N={n} {label:<8} {times[n]:7.2f} s  E_w "
                        f"{100 * rig.criterion['value']:.3f} cm/px  {st.get('method', 'pair')}"
                        f"{extra}"
                    )
                print(
                    f"{name:<24} {label}: N=3 takes {times[3] / times[2]:.1f}x the pair search, "
                    f"N=4 {times[4] / times[2]:.1f}x"
                )
            finally:
                os.environ.pop("OMNISTEREO_NO_JIT", None)


if __name__ == "__main__":
    main()
