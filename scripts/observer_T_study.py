"""Experiment: the road observer's gain T = (0, 0, T3, T4) (eq. 20-22) over a grid of T3 and T4,
with Method A in the loop on the paper's sine and random roads.

For each (T3, T4): the road-estimation error RMS(w − ŵ) [m] and the body acceleration RMS [m/s²]
over the metrics window (observer_T.csv, observer_T.md, observer_T.png). On the reduced model the
estimation error decays as exp(−T3·A35·t) whatever T4 is (section 4), so T3 should set the error
and T4 matter little; the grid shows how far that holds on the 3-DOF rig with the loop closed.
The paper tuned T = (0, 0, 0.007, 0.012) on its rig.

Only the public API. Run:  python scripts/observer_T_study.py --out runs/observer_T   (--quick: CI)
"""

from __future__ import annotations

import argparse
import csv
import pathlib

import numpy as np

import qcsim

PAPER_T3, PAPER_T4 = 0.007, 0.012
ROADS = {"sine": {"kind": "sine", "amplitude_m": 0.002, "frequency_hz": 4.0},
         "random": {"kind": "random", "rms_m": 0.001, "bandwidth_hz": 5.0, "seed": 0}}


def estimation_error_rms(result) -> float:
    """RMS of w − ŵ over the run's metrics window, metres."""
    c = result.trajectory
    t0, t1 = result.config.window_s
    keep = (c["time_s"] >= t0) & (c["time_s"] <= t1)
    return float(np.sqrt(np.mean(np.square(c["road_w_m"][keep] - c["w_hat_m"][keep]))))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--quick", action="store_true", help="a 3 x 2 grid of short runs (CI)")
    args = parser.parse_args(argv)
    out = pathlib.Path(args.out)
    if args.quick:
        t3s, t4s, run = [0.003, PAPER_T3, 0.02], [0.0, PAPER_T4], {"duration_s": 3.0, "transient_s": 1.0}
    else:
        t3s = [0.002, 0.003, 0.005, PAPER_T3, 0.01, 0.015, 0.02, 0.03, 0.05]
        t4s = [-0.05, -0.02, 0.0, PAPER_T4, 0.03, 0.05]
        run = {"duration_s": 20.0, "transient_s": 5.0}
    rows = []
    for road_name, road in ROADS.items():
        grid = [(t3, t4) for t3 in t3s for t4 in t4s]
        settings = [{"run": {**run, "method": "A"}, "road": road, "controller": {"T": [0.0, 0.0, t3, t4]}}
                    for t3, t4 in grid]
        for (t3, t4), r in zip(grid, qcsim.run_batch(settings), strict=True):
            rows.append({"road": road_name, "T3": t3, "T4": t4, "diverged": r.diverged,
                         "estimation_error_rms_m": None if r.diverged else estimation_error_rms(r),
                         "acc_z1_rms_m_per_s2": None if r.diverged else r.metrics["rms"]["acc_z1"]})
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "observer_T.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    def fmt(v):
        return "diverged" if v is None else f"{v:.3g}"
    lines = ["| road | T3 | T4 | RMS(w − ŵ) [m] | z̈1 RMS [m/s²] |", "|---|---|---|---|---|"]
    lines += [f"| {r['road']} | {r['T3']:g} | {r['T4']:g} | {fmt(r['estimation_error_rms_m'])} | "
              f"{fmt(r['acc_z1_rms_m_per_s2'])} |" for r in rows]
    (out / "observer_T.md").write_text("\n".join(lines) + "\n")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(9, 6.5))
    for col, road_name in enumerate(ROADS):
        for row, (key, title) in enumerate((("estimation_error_rms_m", "RMS(w − ŵ) [m]"),
                                            ("acc_z1_rms_m_per_s2", "z̈1 RMS [m/s²]"))):
            grid = np.array([[next(r[key] for r in rows if r["road"] == road_name and r["T3"] == t3 and r["T4"] == t4)
                              or np.nan for t3 in t3s] for t4 in t4s], dtype=float)
            ax = axes[row, col]
            image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
            ax.set_xticks(range(len(t3s)), [f"{v:g}" for v in t3s], fontsize=7)
            ax.set_yticks(range(len(t4s)), [f"{v:g}" for v in t4s], fontsize=7)
            ax.set(title=f"{title}, {road_name} road", xlabel="T3", ylabel="T4")
            fig.colorbar(image, ax=ax)
    fig.tight_layout()
    fig.savefig(out / "observer_T.png", dpi=110)

    for road_name in ROADS:
        mine = [r for r in rows if r["road"] == road_name and not r["diverged"]]
        best = min(mine, key=lambda r: r["estimation_error_rms_m"])
        paper = next(r for r in mine if r["T3"] == PAPER_T3 and r["T4"] == PAPER_T4)
        spread_t4 = max(np.ptp([r["estimation_error_rms_m"] for r in mine if r["T3"] == t3]) /
                        np.mean([r["estimation_error_rms_m"] for r in mine if r["T3"] == t3]) for t3 in t3s
                        if any(r["T3"] == t3 for r in mine))
        print(f"{road_name}: smallest RMS(w − ŵ) {best['estimation_error_rms_m']:.3g} m at T3 = {best['T3']:g}, "
              f"T4 = {best['T4']:g}; the paper's T gives {paper['estimation_error_rms_m']:.3g} m "
              f"(z̈1 RMS {paper['acc_z1_rms_m_per_s2']:.3g} m/s²); at fixed T3, T4 moves the error by at most "
              f"{100 * spread_t4:.0f} %")
    print(f"wrote {out}: observer_T.csv/.md/.png ({len(rows)} runs, {sum(r['diverged'] for r in rows)} diverged)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
