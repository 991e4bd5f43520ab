"""Fig. 12 analogue: Algorithm 2 (analytic) against Algorithm 1 (bisection) for D_y in (0, 0.6].

Prints a table of D_x*, D_x', E_w*, E_w' and the difference ratio of eq. (71), and writes
``fig12.png`` and ``fig12.json`` to ``--out``. E_w is the worst Theorem-2 error over a dense
sampling of the near edge W1W2 (normalized units, dA = 1 px^2, 2 tau_max = 60 deg, 600 px).

    python benchmarks/fig12.py --out out/fig12
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from optimize.regular import analytic_dx, bisection_dx, edge_worst_error


def fig12(fov_deg: float = 60.0, image_size: int = 600, n: int = 60):
    tau = math.radians(fov_deg) / 2
    f = (image_size / 2) / math.tan(tau)
    rows = []
    for dy in np.linspace(0.6 / n, 0.6, n):
        dx_star = bisection_dx(dy, tau, f)
        dx_prime = analytic_dx(dy, tau)
        e_star = float(edge_worst_error(dx_star, dy, tau, f)[0])
        e_prime = float(edge_worst_error(dx_prime, dy, tau, f)[0])
        rows.append(
            {
                "D_y": float(dy),
                "D_x_star": dx_star,
                "D_x_prime": dx_prime,
                "E_w_star": e_star,
                "E_w_prime": e_prime,
                "ratio": (e_prime - e_star) / e_star,
            }
        )
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/fig12"))
    ap.add_argument("--fov", type=float, default=60.0)
    args = ap.parse_args()
    rows = fig12(args.fov)
    print(f"{'D_y':>6} {'D_x*':>8} {'D_x_':>8} {'E_w*':>10} {'E_w_':>10} {'ratio %':>8}")
    for r in rows[4::5]:
        print(
            f"{r['D_y']:6.3f} {r['D_x_star']:8.4f} {r['D_x_prime']:8.4f} "
            f"{r['E_w_star']:10.6f} {r['E_w_prime']:10.6f} {100 * r['ratio']:8.3f}"
        )
    worst = max(rows, key=lambda r: r["ratio"])
    print(
        f"max difference ratio {100 * worst['ratio']:.3f} % at D_y = {worst['D_y']:.3f} "
        "(the paper's Fig. 12 claims < 0.4 %)"
    )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "fig12.json").write_text(json.dumps(rows, indent=1))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dy = [r["D_y"] for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(dy, [r["E_w_star"] for r in rows], label="Alg. 1 (bisection) $E_w^*$")
    ax[0].plot(dy, [r["E_w_prime"] for r in rows], "--", label="Alg. 2 (analytic) $E_w'$")
    ax[0].set_yscale("log")
    ax[0].set_xlabel("$D_y$ (normalized)")
    ax[0].set_ylabel("$E_w$ (normalized, per px)")
    ax[0].legend()
    ax[1].plot(dy, [100 * r["ratio"] for r in rows])
    ax[1].axhline(0.4, color="grey", ls=":", label="paper's claim 0.4 %")
    ax[1].set_xlabel("$D_y$ (normalized)")
    ax[1].set_ylabel("difference ratio (71) [%]")
    ax[1].legend()
    fig.suptitle(f"Fig. 12 analogue, 2$\\tau_{{max}}$ = {args.fov:g}°")
    fig.tight_layout()
    fig.savefig(args.out / "fig12.png", dpi=100)
    print(f"wrote {args.out / 'fig12.png'} and fig12.json")


if __name__ == "__main__":
    main()
