"""`qcsim identify`: rig parameters fitted to a measured run (qcsim.studies.identify)."""

from __future__ import annotations

from qcsim.studies.commands.flags import whole, require_count, rig_overrides

NAME = "identify"
HELP = "fit rig parameters to a measured run (system identification)"


def add_arguments(parser) -> None:
    """`qcsim identify`'s flags."""
    parser.add_argument("--data", required=True, metavar="FILE.csv",
                        help="a measured run with the columns of trajectory.csv: time_s, road_w_m, u_command_N, "
                             "z1_m, z2_m, and optionally w_prime_m, acc_z1_m_per_s2")
    parser.add_argument("--fit", required=True, metavar="NAMES", help="rig parameters to fit, comma-separated, "
                                                                      "e.g. c_Ns_per_m,delay_s,pole_friction_z1_N")
    parser.add_argument("--config", metavar="FILE.toml", help="the rig to start from ([rig] table; default the MJCF's)")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="a starting rig value")
    parser.add_argument("--max-iter", type=whole, default=50, metavar="N", help="least-squares iterations (default 50)")
    parser.add_argument("--out", default="runs/identify", metavar="DIR",
                        help="output directory (default runs/identify)")


def run(args) -> int:
    """The data, the names to fit and the output folder checked, then the fit, its files and its estimates."""
    from qcsim.outputs.folders import check_output_dir, output_dir
    from qcsim.sim.config import build_config, load_toml
    from qcsim.studies import identify as ident

    require_count("--max-iter", args.max_iter)
    names = ident.check_fit([n.strip() for n in args.fit.split(",") if n.strip()])
    file_data = load_toml(args.config) if args.config else {}
    base = build_config({"rig": file_data.get("rig", {})}, {"rig": rig_overrides(args.param)}).rig
    data = ident.read_data(args.data)
    out = check_output_dir(args.out, command="identify", names=ident.OUTPUT_NAMES)
    from tqdm import tqdm

    from qcsim.outputs import terminal

    with tqdm(desc="identify", unit="batch", disable=not terminal.show_progress(), leave=False) as bar:
        result = ident.identify(data, names, base=base, max_iter=args.max_iter, progress=bar.update)
    with output_dir(out, extra={"command_line": args.argv}) as tmp:
        ident.write_outputs(tmp, data, result, command_line=args.argv)
    for name in result.names:
        if result.estimates[name] is None:
            terminal.report(f"{name}: not identifiable from these data (nothing measured depends on it)")
        elif result.intervals[name] is None:
            terminal.report(f"{name} = {result.estimates[name]:.6g}  (no interval: the fit does not explain the data)")
        else:
            low, high = result.intervals[name]
            terminal.report(f"{name} = {result.estimates[name]:.6g}  (95 % interval {low:.6g} to {high:.6g})")
    terminal.report("residual RMS: " + ", ".join(f"{k} {v:.3g} ({100 * result.relative_residual[k]:.2g} % of its RMS)"
                                                for k, v in result.residual_rms.items()))
    terminal.report(f"fit quality: {result.fit_quality} (good: every residual within "
                    f"{100 * ident.GOOD_FIT_RESIDUAL:g} % of its signal's RMS)")
    for warning in [*result.warnings, *([result.verdict] if result.verdict else [])]:
        terminal.warn(warning)
    terminal.report(f"wrote {out.path}: identify.json, fit.csv, identify.png")
    return 0 if result.fit_quality == "good" else 1
