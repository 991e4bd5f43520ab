"""The general search (Sec. VI) on the paper room: pruned against exhaustive, in one run.

* ~100 measurement x ~1000 placement samples (the paper's setting; paper: 11.4 s for its
  search, 22.3 s with its speed-ups off... see README): the exact pruned search against the
  same search evaluating every pair on every point;
* ``--grid-1cm``: the placement strip every 1 cm (51,051 samples, 1.28e9 pairs), pruned
  (exhaustive in the sense that every pair is either evaluated or cut by a proven bound).

    python benchmarks/bench_search.py [--grid-1cm]
"""

from __future__ import annotations

import argparse
import time

from optimize.general import candidates, sample_room, search_pairs
from scenes.room import EXAMPLES, load_room


def run(room, m_step, p_step, prune, repeat=3):
    best = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        M, C = sample_room(room, m_step, p_step)
        cand = candidates(room, M, C)
        res = search_pairs(cand, M, prune=prune)
        t = time.perf_counter() - t0
        if best is None or t < best[0]:
            best = (t, res, len(M), len(C))
    return best


def show(label, t, res, nm, nc):
    P = res.candidates.position
    a, b = sorted((P[res.i], P[res.j]), key=lambda p: p[0])
    st = res.stats
    print(
        f"{label:<28} {t:8.3f} s  E_w {res.value:.5f} m/px  "
        f"cams ({a[0]:+.3f},{a[1]:+.3f},{a[2]:+.3f}) ({b[0]:+.3f},{b[1]:+.3f},{b[2]:+.3f})  "
        f"{nm} x {nc} samples, {st['pairs']} pairs, {st['point_evaluations']} point evals"
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid-1cm", action="store_true")
    args = ap.parse_args()
    room = load_room(EXAMPLES / "paper-room.toml")
    m_step, p_step = 1.5, 0.075  # 96 measurement x 1072 placement samples
    tp = run(room, m_step, p_step, True)
    show("pruned (exact)", *tp)
    tf = run(room, m_step, p_step, False, repeat=1)
    show("every pair, every point", *tf)
    assert tp[1].value == tf[1].value
    print(f"speed-up of the pruning: {tf[0] / tp[0]:.1f}x")
    if args.grid_1cm:
        tg = run(room, m_step, 0.01, True, repeat=1)
        show("1 cm placement grid, pruned", *tg)


if __name__ == "__main__":
    main()
