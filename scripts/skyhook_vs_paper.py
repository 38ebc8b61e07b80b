"""Experiment: a user-written controller (the skyhook damper of scripts/skyhook.py) beside the
paper's Methods A-D on both paper roads, in the reproduction's table format.

  1. A scan of the skyhook gain c_sky on both roads, at the reproduction's calibrated amplitudes:
     body-acceleration RMS and J (eq. 8) against c_sky (gain_scan.csv, gain_scan.md, gain_scan.png).
  2. The whole reproduction (`qcsim.reproduce`) with the skyhook at its default gain as one more
     column in Tables 1-2, one more line in Figures 2, 3, 5, 6, and verdicts against A, B and C
     (reproduction/). It runs first: its calibrated road amplitudes are the scan's.

Only the public API (`import qcsim`). Run:  python scripts/skyhook_vs_paper.py --out runs/skyhook
(--quick: short runs and a three-point scan, for CI).
"""

from __future__ import annotations

import argparse
import csv
import pathlib

import qcsim

# The user's controller, beside this script, as a SPEC: the settings files the reproduction writes
# name it, so `qcsim run --config` reruns those runs from anywhere.
SKYHOOK = f"{pathlib.Path(__file__).resolve().with_name('skyhook.py')}:Skyhook"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="output folder (new, or one this script wrote)")
    parser.add_argument("--quick", action="store_true", help="short runs and a small scan (CI)")
    args = parser.parse_args(argv)
    out = pathlib.Path(args.out)
    duration, transient = (2.0, 0.5) if args.quick else (25.0, 5.0)
    gains = [0.0, 300.0, 1000.0] if args.quick else [0.0, 100.0, 200.0, 300.0, 500.0, 700.0, 1000.0, 1500.0, 2000.0]

    # The reproduction first, with the skyhook at its default gain: it calibrates the road amplitudes.
    summary = qcsim.reproduce(out / "reproduction", controllers=[SKYHOOK],
                              duration_s=duration, transient_s=transient, tune_evals=1 if args.quick else 16)
    amplitudes = {road: c["amplitude_m"] for road, c in summary["calibration"].items()}
    roads = {"sine": {"kind": "sine", "frequency_hz": 4.0, "amplitude_m": amplitudes["sine"]},
             "random": {"kind": "random", "bandwidth_hz": 5.0, "seed": 0, "rms_m": amplitudes["random"]}}
    run_table = {"duration_s": duration, "transient_s": transient}

    rows = []
    for road_name, road in roads.items():
        settings = [{"run": run_table, "road": road, "controller": {"options": {"c_sky_Ns_per_m": c}}} for c in gains]
        results = qcsim.run_batch(settings, controller=SKYHOOK, record=False)
        paper = {m: r.metrics for m, r in zip("ABC", qcsim.run_batch(
            [{"run": {**run_table, "method": m}, "road": road} for m in "ABC"], record=False), strict=True)}
        for c, r in zip(gains, results, strict=True):
            m = r.metrics
            rows.append({"road": road_name, "c_sky_Ns_per_m": c, "diverged": m["diverged"],
                         "acc_z1_rms_m_per_s2": m["rms"]["acc_z1"], "J": m["J"], "u_rms_N": m["rms"]["u"],
                         **{f"{k}_acc_z1_rms_m_per_s2": v["rms"]["acc_z1"] for k, v in paper.items()}})
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "gain_scan.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    def fmt(v):
        return "diverged" if v is None else f"{v:.3g}"
    lines = ["| road | c_sky [N s/m] | z̈1 RMS [m/s²] | J | u RMS [N] | A | B | C (z̈1 RMS) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['road']} | {r['c_sky_Ns_per_m']:g} | {fmt(r['acc_z1_rms_m_per_s2'])} | {fmt(r['J'])} | "
                     f"{fmt(r['u_rms_N'])} | {fmt(r['A_acc_z1_rms_m_per_s2'])} | {fmt(r['B_acc_z1_rms_m_per_s2'])} | "
                     f"{fmt(r['C_acc_z1_rms_m_per_s2'])} |")
    (out / "gain_scan.md").write_text("\n".join(lines) + "\n")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for ax, road_name in zip(axes, roads, strict=True):
        mine = [r for r in rows if r["road"] == road_name]
        ax.plot([r["c_sky_Ns_per_m"] for r in mine], [r["acc_z1_rms_m_per_s2"] or float("nan") for r in mine], "o-",
                label="skyhook (gaps: diverged)")
        for m, style in zip("ABC", ("r--", "b--", "k:"), strict=True):
            ax.axhline(mine[0][f"{m}_acc_z1_rms_m_per_s2"], color=style[0], ls=style[1:], label=f"Method {m}")
        ax.set(title=f"{road_name} road", xlabel="c_sky [N s/m]", ylabel="z̈1 RMS [m/s²]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "gain_scan.png", dpi=110)

    best = {road: min((r for r in rows if r["road"] == road and not r["diverged"]),
                      key=lambda r: r["acc_z1_rms_m_per_s2"])
            for road in roads}
    for road, r in best.items():
        print(f"{road}: best skyhook c_sky = {r['c_sky_Ns_per_m']:g} N s/m, z̈1 RMS {r['acc_z1_rms_m_per_s2']:.3g} m/s² "
              f"(A {r['A_acc_z1_rms_m_per_s2']:.3g}, B {r['B_acc_z1_rms_m_per_s2']:.3g}, "
              f"C {r['C_acc_z1_rms_m_per_s2']:.3g})")
    print(f"{sum(r['diverged'] for r in rows)} of {len(rows)} skyhook runs diverged (gain_scan.md)")
    print(f"wrote {out}: reproduction/ (Tables 1-2 with a Skyhook column), gain_scan.csv/.md/.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
