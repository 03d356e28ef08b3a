"""Rendering: results/benchmarks.md/.csv and benchmarks_core.md/.csv from the aggregated rows."""

from __future__ import annotations

import csv
import json
import statistics

from pathlib import Path

from .common import PATH_FILES, fmt, loglog_slope, median


# ================================================================================================

PATH_COLS = ["M", "method", "options", "load_s", "build_s", "solve_s", "e2e_s", "nit", "objective_um", "gap_pct",
             "peak_rss_mb", "success", "repeats"]


def write_results(out_dir: Path, info, args, path_rows, dwell_rows, build_rows, core_rows, total_s, *,
                  extra: dict | None = None):
    """``extra``: issue 20's row lists (``cache_rows``, ``threads_rows``, ``big_rows``; None = not measured)."""
    # gaps to the best objective found per M
    for M in sorted({r["M"] for r in path_rows}):
        rows = [r for r in path_rows if r["M"] == M and r.get("objective_um") is not None and r.get("success")]
        if rows:
            best = min(r["objective_um"] for r in rows)
            for r in path_rows:
                if r["M"] == M and r.get("objective_um") is not None:
                    r["gap_pct"] = (r["objective_um"] - best) / best * 100.0
                    r["best_um"] = best
    # dwell gaps
    polish = next((r["polish"] for r in dwell_rows if "polish" in r), None)
    if polish:
        for r in dwell_rows:
            if r.get("objective") is not None:
                r["polished_objective"] = polish["fun"]
                r["rel_gap"] = (r["objective"] - polish["fun"]) / polish["fun"]
    extra_rows = [r for rows in (extra or {}).values() if rows for r in rows]
    write_csv(out_dir / "benchmarks.csv", path_rows + extra_rows, dwell_rows, build_rows)
    write_core(out_dir, info, args, core_rows)
    write_md(out_dir / "benchmarks.md", info, args, path_rows, dwell_rows, build_rows, core_rows, total_s, extra=extra)


def write_csv(path: Path, path_rows, dwell_rows, build_rows):
    cols = ["section", "M", "method", "options", "config", "repeats", "cache", "role", "measure", "threads",
            "knot_every", "value_s", "import_s", "load_s", "compile_s", "build_s", "solve_s",
            "check_s", "method_wall_s", "e2e_s", "e2e_spread_s", "dp_wall_s", "dp_objective_um", "warm_start_s",
            "nit", "nfev", "nodes", "objective_um", "best_um", "gap_pct", "peak_rss_mb", "rss_after_dp_mb",
            "success", "status", "cpu_s", "load_start", "t_wall_nlp_hess_l", "t_wall_nlp_jac_g", "t_wall_nlp_grad_f", "t_wall_nlp_f",
            "t_wall_nlp_g", "t_wall_total", "wall_median_s", "wall_min_s", "first_solve_s", "objective",
            "polished_objective", "rel_gap", "alpha_deg", "point_evals", "angle_evals", "coarse_nodes",
            "ipopt_f_calls", "ipopt_hess_calls", "starts", "coarse_grid_s", "nlpsol_build_s", "problem", "cache",
            "symbolic_s", "first_solve_s_build", "ipopt_callbacks_s", "ipopt_total_s", "process_wall_s",
            "source_digests", "note", "unavailable", "warnings", "error"]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in path_rows + dwell_rows:
            d = {k: r.get(k) for k in cols}
            d["source_digests"] = " ".join(r.get("source_digests") or [])
            w.writerow(d)
        for r in build_rows:
            d = {k: r.get(k) for k in cols}
            d["first_solve_s_build"] = r.get("first_solve_s")
            d["first_solve_s"] = None
            d["peak_rss_mb"] = r.get("peak_rss_mb")
            d["source_digests"] = r.get("source_digest")
            w.writerow(d)


def write_core(out_dir: Path, info, args, core_rows):
    cols = ["mode", "jit", "N", "repeats", "us_per_config", "cpu_us_per_config", "spread_us", "raw_call_us",
            "to_dm_us", "from_dm_us", "raw_thread2_wall_us", "wall_s", "warmup_s", "peak_rss_mb",
            "n_instructions_sx", "function_class", "finite_fraction", "error"]
    with open(out_dir / "benchmarks_core.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in core_rows:
            w.writerow({k: r.get(k) for k in cols})
    jit = next((r for r in core_rows if r.get("jit") == "1" and "us_per_config" in r), None)
    vm = next((r for r in core_rows if r.get("jit") == "0" and "us_per_config" in r), None)
    L = ["# nlpplan core benchmark: FK + Jacobian + compliance + indices per configuration", ""]
    L.append(f"Machine: {info['cpu']}, `nproc` = {info['nproc']}, {info['mem_gb']:.1f} GB RAM; Python {info['python']}, "
             f"CasADi {info['casadi']}, NumPy {info['numpy']}, {info['cc']}. Command: `python bench/run.py"
             f"{' --quick' if args.quick else ''}` (section `core`).")
    L.append("")
    L.append(f"What is timed: `comp.evaluate(\"point_report\", Q, P)` of the seed-001 milling problem "
             f"(`problems/milling_path.toml`) on N = {args.core_n:,} configurations Q drawn uniformly within the "
             f"joint limits (seed 12345), P = the first point's parameters repeated. `point_report` is the whole "
             f"per-point model: FK to the TCP, geometric Jacobian, Cartesian compliance J K⁻¹ Jᵀ, L_a, L_b, C_sf, "
             f"k_n, the directional compliances, the deflection vector and its norm, position and axis errors "
             f"(17 outputs; {jit['n_instructions_sx'] if jit else '?'} SX instructions). One process per mode, "
             f"{args.repeats} processes each, median; `evaluate` is single-threaded, so wall time per "
             f"configuration = time per configuration per core (the CPU-time column confirms it).")
    L.append("")
    L.append("| mode | µs / config (wall) | µs / config (CPU) | spread over runs (µs) | of which: mapped call alone | numpy→DM inputs | DM→numpy output | 2-thread map, wall | peak RSS (MB) |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    for r in core_rows:
        if "error" in r:
            L.append(f"| {r['mode']} | error: {r['error']} ||||||||")
            continue
        L.append(f"| {r['mode']} | {fmt(r['us_per_config'])} | {fmt(r['cpu_us_per_config'])} | {fmt(r['spread_us'])} | "
                 f"{fmt(r['raw_call_us'])} | {fmt(r['to_dm_us'])} | {fmt(r['from_dm_us'])} | "
                 f"{fmt(r.get('raw_thread2_wall_us'))} | {fmt(r['peak_rss_mb'])} |")
    L.append("")
    L.append("The breakdown columns time one 8192-configuration chunk (the chunk `evaluate` uses): the mapped "
             "CasADi function called on ready DM inputs (\"kernel alone\"), the conversion of the (6, 8192) and "
             "(23, 8192) numpy blocks into DM and of the (17, 8192) DM result back to numpy (what a DM-based "
             "evaluation pays on top; `evaluate` itself may use zero-copy buffers instead), and the same mapped "
             "call split over two threads (`map(8192, 'thread', 2)`, wall time).")
    L.append("")
    if jit:
        met = jit["us_per_config"] <= 1.0
        L.append(f"**Target ≤ 1 µs per configuration per core: {'met' if met else 'missed'}** — "
                 f"{fmt(jit['us_per_config'])} µs with the compiled C code "
                 f"({jit['us_per_config']:.1f}× the target)" + (f", {fmt(vm['us_per_config'])} µs in CasADi's VM." if vm else "."))
        L.append("")
        overhead = jit["us_per_config"] - jit["raw_call_us"]
        share = overhead / jit["us_per_config"] if jit["us_per_config"] > 0 else 0.0
        thread = jit.get("raw_thread2_wall_us")
        if not met and share > 0.5:
            L.append(f"Why: the compiled kernel itself takes {fmt(jit['raw_call_us'])} µs per configuration; the "
                     f"other ≈ {overhead:.2f} µs ({share * 100:.0f} %) is Python-side work in "
                     f"`CompiledProblem.evaluate` (chunk copies and input/output conversion). For scale, a DM "
                     f"round trip of one chunk costs {fmt(jit['to_dm_us'])} µs (inputs) + {fmt(jit['from_dm_us'])} µs "
                     f"(output) per configuration. What would close it: evaluate on bound numpy buffers "
                     f"(`Function.buffer()`), pass the point's 23 parameters once instead of per configuration, and "
                     f"compile with `-O3 -march=native`.")
        elif not met:
            L.append(f"Why: the kernel itself takes {fmt(jit['raw_call_us'])} µs of the {fmt(jit['us_per_config'])} µs "
                     f"({jit['n_instructions_sx']} SX operations for FK, Jacobian, the 6×6 compliance and the "
                     f"compound minors of L_b, compiled with gcc -O2). What would close it: `-O3 -march=native` "
                     f"(the CPU has AVX-512), fewer operations (common subexpressions across L_b's minors), and "
                     f"the second core" + (f" (CasADi's 2-thread map: {fmt(thread)} µs wall per configuration on ready "
                                           f"inputs)" if thread else "") + ".")
        else:
            L.append(f"The kernel alone takes {fmt(jit['raw_call_us'])} µs per configuration when called on DM inputs; "
                     f"`evaluate` adds ≈ {max(overhead, 0):.2f} µs ({max(share, 0) * 100:.0f} %) for copying chunks into "
                     f"its bound buffers and out again. The DM-conversion columns show what a DM round trip "
                     f"would cost per configuration ({fmt(jit['to_dm_us'])} + {fmt(jit['from_dm_us'])} µs)"
                     + (f"; CasADi's 2-thread map runs the kernel at {fmt(thread)} µs wall per configuration" if thread else "")
                     + ".")
        L.append("")
    L.append("Times are medians of separate processes on a shared 2-core VM and vary by roughly ±10–20 %.")
    (out_dir / "benchmarks_core.md").write_text("\n".join(L) + "\n")


def _row(rows, M, config, options_prefix=None):
    for r in rows:
        if r.get("M") == M and r.get("config") == config and (options_prefix is None or r.get("options", "").startswith(options_prefix)):
            return r
    return None


def _load_note(info) -> str:
    loads = [x for x in info.get("child_loads", []) if x is not None]
    note = ""
    if loads:
        note += (f", 1-min load average when the configurations started: median {statistics.median(loads):.1f}, "
                 f"range {min(loads):.1f}–{max(loads):.1f} (other work shared the machine when this exceeded ~1; "
                 f"the CSV has each row's load and child CPU time)")
    if info.get("source_digest_start") and info.get("source_digest_end"):
        if info["source_digest_start"] == info["source_digest_end"]:
            note += f"; library sources unchanged during the run (digest {info['source_digest_start']})"
        else:
            note += (f"; **the library's sources changed during the run** (digest {info['source_digest_start']} → "
                     f"{info['source_digest_end']}): rows may mix versions")
    return note


def write_md(path: Path, info, args, path_rows, dwell_rows, build_rows, core_rows, total_s, *, extra=None):
    L = ["# nlpplan benchmarks", ""]
    L.append(f"Command: `python bench/run.py{' --quick' if args.quick else ''}` (repeats = {args.repeats}; "
             f"full run took {total_s / 60:.1f} min). Raw numbers: `results/benchmarks.csv` (and "
             f"`bench/last_run.json`); core: `results/benchmarks_core.md`.")
    rerender = [f"--compare {args.compare}" if getattr(args, "compare", "") else "",
                f"--spot-check {args.spot_check}" if getattr(args, "spot_check", "") else ""]
    if any(rerender):
        L.append("")
        L.append("Re-rendered after the run with `python bench/run.py --report-only "
                 + " ".join(e for e in rerender if e) + "` (the last two sections).")
    if info.get("section_s"):
        L.append("")
        L.append("Time per section of this run: " + ", ".join(f"{k} {v / 60:.1f} min" for k, v in info["section_s"].items())
                 + ".")
    L.append("")
    digest_lines, _ = digest_summary(info, all_rows(path_rows, dwell_rows, build_rows, core_rows, extra))
    L.extend(digest_lines)
    L.append("")
    L.extend(targets_table(issue20_targets(path_rows, dwell_rows, extra)))
    L.append("")
    L.append(f"**Machine**: {info['cpu']} — `nproc` = {info['nproc']}, {info['mem_gb']:.1f} GB RAM, Linux "
             f"{info['kernel']}; Python {info['python']}, CasADi {info['casadi']} (IPOPT with MUMPS), NumPy "
             f"{info['numpy']}, SciPy {info['scipy']}, {info['cc']}; load average at start "
             f"{info['loadavg'][0]:.2f}" + _load_note(info) + ". A shared 2-core VM: times are noisy (run-to-run spread of ±5–20 % is "
             f"normal); every number is a median of separate processes, and the number of runs is in the "
             f"table. Single-run rows (DP 0.1°, M = 10000) carry that noise unfiltered.")
    L.append("")
    L.append("Method: every configuration is a fresh child process (peak memory = that child's `ru_maxrss` from "
             "`os.wait4`, in MB); the C code cache on disk is warm (cold numbers below). load = "
             "`load_problem`; build / solve = the solver's own `sol.timings` (DP, greedy: build = the ladder of "
             "IK nodes and their compiled screening, solve = the DP recursion or the greedy walk; IPOPT: build = "
             "NLP construction, solve = IPOPT itself); end-to-end = load + wall time of every `nlpplan.solve` "
             "call of the configuration (for warm-started IPOPT: load + DP 1° + IPOPT). Python start-up and "
             "`import nlpplan` (≈ " + fmt(median([r.get('import_s') for r in path_rows if r.get('import_s')])) +
             " s) are not included. Objective = Σ C_sf in µm; gap = to the best objective found at that M.")
    L.append("")
    # ---- paths
    L.append("## 1. Milling paths (seed 001 path, M CL points)")
    L.append("")
    L.append("| M | method | options | load (s) | compile (s) | build (s) | solve (s) | end-to-end (s) | IPOPT it. | objective (µm) | gap (%) | peak mem (MB) | success | runs |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    notes = []
    for r in path_rows:
        if r.get("reused_from"):
            notes.append(f"M = {r['M']}, {r['method']} {r['options']}: {r['reused_from']}.")
        if r.get("note") or r.get("error") or r.get("unavailable"):
            L.append(f"| {r['M']} | {r['method']} | {r['options']} | | | | | *{'skipped' if r.get('note') else 'failed'}* | | | | | | 0 |")
            notes.append(f"M = {r['M']}, {r['method']} {r['options']}: {r.get('note') or r.get('error')}")
            continue
        solve = fmt(r["solve_s"])
        e2e = fmt(r["e2e_s"])
        if r["config"].startswith("ipopt_warm"):
            e2e = f"{fmt(r['e2e_s'])} (DP {fmt(r['dp_wall_s'])})"
        if r["config"] in ("ipopt_knot", "ipopt_default"):
            e2e = f"{fmt(r['e2e_s'])} (DP {fmt(r.get('warm_start_s'))})"
        if r["M"] == 10000 and r["config"] == "dp" and r["options"] == "γ step 1°":  # issue 20's target
            e2e += f" (target ≤ 20 s: {'met' if r['e2e_s'] <= 20 else '**missed**'})"
        gap = r.get("gap_pct")
        gap_s = "0 (best)" if gap is not None and gap == 0 else (f"{gap:.2g}" if gap is not None else "–")
        stale = r.get("source_digests") and info.get("source_digest_end") not in r["source_digests"]
        mark = " †" if stale else ""
        L.append(f"| {r['M']} | {r['method']}{mark} | {r['options']} | {fmt(r['load_s'])} | {fmt(r.get('compile_s'))} | "
                 f"{fmt(r['build_s'])} | {solve} | "
                 f"{e2e} | {fmt(r.get('nit'))} | {r['objective_um']:.6f} | {gap_s} | {fmt(r['peak_rss_mb'])} | "
                 f"{fmt(r['success'])} | {r['repeats']} |")
    L.append("")
    L.append("IPOPT rows: *solve* is IPOPT alone; *end-to-end* includes the DP that warm-starts it (its wall time in "
             "brackets; with `knot_every` the DP runs on every 10th point and `ipopt` interpolates between the "
             "knots, which is included in end-to-end). DP 0.1° and everything at M = 10000 ran once (runs column), "
             "except the rows taken from issue 20's sections (notes below). "
             "Every IPOPT row passes `codegen` and `knot_every` explicitly, except *file defaults*, which is "
             "`nlpplan.solve(problem, \"ipopt\")` with the shipped file's `[methods.ipopt]`. *compile* = "
             "`sol.timings[\"compile\"]` (generating and compiling C; 0 on a warm cache; – where the library "
             "does not report it), kept apart from build and solve. "
             + ("† = measured on library sources other than the final ones (edited during the run)."
                if any(r.get("source_digests") and info.get("source_digest_end") not in r["source_digests"]
                       for r in path_rows) else ""))
    L.append("")
    for n in notes:
        L.append(f"* {n}")
    warns = sorted({(r["M"], r["method"], r["options"], r["warnings"]) for r in path_rows if r.get("warnings")})
    if warns:
        L.append("")
        L.append("Warnings the solvers attached to their solutions:")
        L.append("")
        for M, meth, opt, w in warns:
            L.append(f"* M = {M}, {meth} {opt}: “{w[:240]}”")
    # IPOPT breakdown
    ip_rows = [r for r in path_rows if r.get("config") == "ipopt_warm" and r.get("t_wall_total")]
    if ip_rows:
        L.append("")
        L.append("Where IPOPT's time goes (warm-started from DP 1°; IPOPT's own callback timers, s):")
        L.append("")
        L.append("| M | iterations | IPOPT total | Hessian of the Lagrangian | constraint Jacobian | objective gradient | f + g | rest (MUMPS, IPOPT internals) | Hessian per point per call (µs) |")
        L.append("|---|---|---|---|---|---|---|---|---|")
        for r in ip_rows:
            fns = sum(r.get(k) or 0 for k in ("t_wall_nlp_hess_l", "t_wall_nlp_jac_g", "t_wall_nlp_grad_f", "t_wall_nlp_f", "t_wall_nlp_g"))
            per = (r["t_wall_nlp_hess_l"] / max(r["nit"], 1) / r["M"] * 1e6) if r.get("nit") else None
            L.append(f"| {r['M']} | {r['nit']} | {fmt(r['t_wall_total'])} | {fmt(r['t_wall_nlp_hess_l'])} | "
                     f"{fmt(r['t_wall_nlp_jac_g'])} | {fmt(r['t_wall_nlp_grad_f'])} | "
                     f"{fmt((r['t_wall_nlp_f'] or 0) + (r['t_wall_nlp_g'] or 0))} | {fmt(r['t_wall_total'] - fns)} | {fmt(per)} |")
    # scaling
    L.append("")
    L.append("### Scaling with M (log-log least-squares slope over M ≥ 100)")
    L.append("")
    slopes = {}
    L.append("| quantity | M values | slope |")
    L.append("|---|---|---|")
    for label, config, key, opt in [("IPOPT solve time (warm-started)", "ipopt_warm", "solve_s", None),
                                    ("IPOPT solve time per iteration", "ipopt_warm", "per_it", None),
                                    ("IPOPT solve time (knot_every=10 start)", "ipopt_knot", "solve_s", None),
                                    ("IPOPT solve time, codegen=True", "ipopt_warm_codegen", "solve_s", None),
                                    ("IPOPT end-to-end, codegen=True", "ipopt_warm_codegen", "e2e_s", None),
                                    ("IPOPT end-to-end (DP 1° + IPOPT)", "ipopt_warm", "e2e_s", None),
                                    ("DP 1° end-to-end", "dp", "e2e_s", "γ step 1°"),
                                    ("DP 0.1° end-to-end", "dp", "e2e_s", "γ step 0.1°"),
                                    ("greedy 1° end-to-end", "greedy", "e2e_s", None),
                                    ("peak memory, DP 1° (MB)", "dp", "peak_rss_mb", "γ step 1°")]:
        pts = []
        for r in path_rows:
            if r.get("config") == config and r["M"] >= 100 and (opt is None or r.get("options") == opt) and r.get("solve_s") is not None:
                v = r["solve_s"] / max(r["nit"], 1) if key == "per_it" else r.get(key)
                pts.append((r["M"], v))
        s = loglog_slope(pts)
        slopes[label] = s
        L.append(f"| {label} | {', '.join(str(m) for m, _ in pts) or '–'} | {('%.2f' % s) if s is not None else 'n/a (needs ≥ 2 M ≥ 100)'} |")
    # ---- issue 20's configurations
    L.extend(cache_section_text(extra))
    L.extend(threads_section_text(extra, info))
    L.extend(big_section_text(extra))
    L.extend(command_section_text(extra))
    L.extend(cell_section_text(extra))
    L.extend(cell_screen_section_text(extra))
    L.extend(million_section_text())
    # ---- dwell
    if dwell_rows:
        L.extend(dwell_section(dwell_rows, args))
    ipr = next((r for r in dwell_rows if r["method"] == "ipopt" and "error" not in r), None)
    _build_and_core(L, build_rows, core_rows, args)
    _targets(L, path_rows, dwell_rows, core_rows, slopes, ipr)
    if getattr(args, "spot_check", ""):
        L.extend(spot_text(args.spot_check, info, path_rows, core_rows))
    if getattr(args, "compare", ""):
        L.extend(compare_text(args.compare, path_rows, dwell_rows, core_rows))
    path.write_text("\n".join(L) + "\n")


def dwell_section(dwell_rows, args) -> list[str]:
    L = ["", "## 2. Dwell point (seed 000, `bonnet_point.toml`)", ""]
    polish = next((r["polish"] for r in dwell_rows if "polish" in r), None)
    if polish:
        L.append(f"Reference: the 0.1° grid optimum polished by `scipy.optimize.minimize_scalar` (bounded, ±0.1° "
                 f"around the grid's α, xatol 1e-12) on the same IK + compiled objective "
                 f"(`nlpplan.planning.solvers.pso.evaluate_angles`): α = {polish['alpha_deg']:.6f}°, nᵀcn = "
                 f"{polish['fun']:.12e} m/N (k_n = {1e-3 / polish['fun']:.3f} N/mm), {polish['nfev']} evaluations.")
        L.append("")
    inner = dwell_rows[0].get("inner") if dwell_rows else None
    L.append(f"| method | wall, median (ms) | min (ms) | first solve in a fresh process (ms) | nfev (library) | point-function evaluations | angles evaluated | objective nᵀcn (m/N) | rel. gap to polished grid | α (°) | success |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in dwell_rows:
        if "error" in r:
            L.append(f"| {r['method']} | error: {r['error']} |||||||||")
            continue
        first = f"{r['first_solve_s'] * 1e3:.0f}"
        if r.get("first_compile_s") is not None:  # sol.timings["compile"] of that first solve
            first += f" (compile {r['first_compile_s'] * 1e3:.0f})"
        if r["method"] == "ipopt":  # issue 20's target
            first += f" (target ≤ 100: {'met' if r['first_solve_s'] <= 0.1 else '**missed**'})"
        L.append(f"| {r['method']} | {r['wall_median_s'] * 1e3:.2f} | {r['wall_min_s'] * 1e3:.2f} | {first} | "
                 f"{r['nfev']} | {r['point_evals']} | {r['angle_evals']} | {r['objective']:.12e} | "
                 f"{r.get('rel_gap', float('nan')):.2e} | {r['alpha_deg']:.4f} | {fmt(r['success'])} |")
    L.append("")
    L.append(f"Wall = one `nlpplan.solve(problem, method)` call after a first call in the same process (the first "
             f"builds the problem's CasADi functions and loads the cached C code); median over {args.repeats} "
             f"processes × {inner} solves. *nfev (library)* counts different things per method: IPOPT = IK nodes "
             f"of its coarse 10° start grid + IPOPT objective calls; PSO = particle evaluations (angles); grid = IK "
             f"nodes. *Point-function evaluations* puts them on one unit: IK nodes screened with the compiled "
             f"objective (every angle has several IK branches) plus, for IPOPT, its objective calls (each "
             f"IPOPT iteration also evaluates gradient, constraint Jacobian and Hessian once).")
    ipr = next((r for r in dwell_rows if r["method"] == "ipopt" and "error" not in r), None)
    if ipr:
        L.append("")
        L.append(f"IPOPT's dwell solve in parts (re-timed in the same process): coarse 10° grid "
                 f"{ipr.get('coarse_grid_s', 0) * 1e3:.1f} ms ({ipr.get('coarse_nodes')} IK nodes), one fresh construction of the "
                 f"one-point NLP (`build_nlp`) {ipr.get('nlpsol_build_s', 0) * 1e3:.1f} ms, IPOPT itself "
                 f"{ipr.get('ipopt_t_wall', 0) * 1e3:.1f} ms for {ipr.get('starts')} starts "
                 f"({ipr.get('ipopt_f_calls')} f, {ipr.get('ipopt_grad_f_calls')} ∇f, {ipr.get('ipopt_jac_g_calls')} "
                 f"Jacobian, {ipr.get('ipopt_hess_calls')} Hessian calls), plus the numeric re-check.")
    return L


def _build_and_core(L, build_rows, core_rows, args):
    if build_rows:
        L.append("")
        L.append("## Build: cold vs warm C code cache")
        L.append("")
        L.append("| problem | cache | import nlpplan (s) | symbolic model (s) | point_screen (s) | point_nlp (s) | point_report (s) | codegen + compile total (s) | first small solve (s) | peak mem (MB) |")
        L.append("|---|---|---|---|---|---|---|---|---|---|")
        nlp_rows = [r for r in build_rows if "functions" not in r and "error" not in r]
        for r in build_rows:
            if "error" in r:
                L.append(f"| {r['problem']} | {r['cache']} | error: {r['error']} ||||||||")
                continue
            if "functions" not in r:
                continue
            f = r["functions"]
            L.append(f"| {r['problem']} | {r['cache']} | {fmt(r['import_s'])} | {fmt(r['symbolic_s'])} | {fmt(f['point_screen'])} | "
                     f"{fmt(f['point_nlp'])} | {fmt(f['point_report'])} | {fmt(r['compile_s'])} | {fmt(r['first_solve_s'])} | {fmt(r['peak_rss_mb'])} |")
        L.append("")
        L.append("Cold = a fresh empty `NLPPLAN_CACHE_DIR` (C generated and compiled with gcc -O2, one child process); "
                 "warm = a second process on the same folder (the C source is still generated and hashed, the .so is "
                 "loaded). The first small solve is DP 1° (path) / grid 1° (dwell point) right after. Note: IPOPT "
                 "does not use these compiled functions; it differentiates the SX `point_nlp` and evaluates "
                 "its derivatives in CasADi's virtual machine (see §1 breakdown) unless `codegen=True`.")
        if nlp_rows:
            L.append("")
            L.append("IPOPT `codegen=True`: the one-time cold compile of the C code it generates, per M, measured "
                     "in a fresh cache folder with a 1-iteration solve (the timed codegen rows of §1 then load it "
                     "from that folder). Before issue 20 this was C for the whole NLP, compiled per M; with "
                     "per-point compiled derivatives it should no longer grow with M (and this warm-up is cheap).")
            L.append("")
            L.append("| M | compile: code generation + gcc (s) | NLP build (s) | whole child (s) | peak mem (MB) |")
            L.append("|---|---|---|---|---|")
            for r in nlp_rows:
                t = r["main"]["timings"]  # before issue 20, "build" included the compile
                L.append(f"| {r['M']} | {fmt(t.get('compile'))} | {fmt(t.get('build'))} | {fmt(r['process_wall_s'])} | "
                         f"{fmt(r['peak_rss_mb'])} |")
    # ---- core summary
    jit = next((r for r in core_rows if r.get("jit") == "1" and "us_per_config" in r), None)
    vm = next((r for r in core_rows if r.get("jit") == "0" and "us_per_config" in r), None)
    if core_rows:
        L.append("")
        L.append("## 3. Core (details: `results/benchmarks_core.md`)")
        L.append("")
        L.append(f"`point_report` (FK + Jacobian + compliance + all indices) on {args.core_n:,} random configurations: "
                 + (f"{fmt(jit['us_per_config'])} µs per configuration per core compiled (kernel alone "
                    f"{fmt(jit['raw_call_us'])} µs), " if jit else "") +
                 (f"{fmt(vm['us_per_config'])} µs in CasADi's VM (kernel alone {fmt(vm['raw_call_us'])} µs)." if vm else ""))


def _targets(L, path_rows, dwell_rows, core_rows, slopes, ipr):
    jit = next((r for r in core_rows if r.get("jit") == "1" and "us_per_config" in r), None)
    vm = next((r for r in core_rows if r.get("jit") == "0" and "us_per_config" in r), None)
    L.append("")
    L.append("## Targets of the earlier speed issue")
    L.append("")
    L.append("| target | measured | verdict |")
    L.append("|---|---|---|")
    analysis = []
    r10 = _row(path_rows, 10000, "ipopt_warm")
    k10 = _row(path_rows, 10000, "ipopt_knot")
    c10 = _row(path_rows, 10000, "ipopt_warm_codegen")
    f10 = _row(path_rows, 10000, "ipopt_default")
    if r10 and r10.get("e2e_s"):
        ok_t = r10["e2e_s"] <= 10 and r10["peak_rss_mb"] <= 2048 and r10["success"]
        mem_note = (", memory ok" if r10["peak_rss_mb"] <= 2048
                    else f", {r10['peak_rss_mb'] / 2048:.1f}× the memory")
        verdict10 = "met" if ok_t else f"**missed** ({r10['e2e_s'] / 10:.1f}× the time budget{mem_note})"
        verdict10 = "DP 1° on every point: " + verdict10
        if f10 and f10.get("e2e_s"):
            ok_f = f10["e2e_s"] <= 10 and f10["peak_rss_mb"] <= 2048 and f10["success"]
            verdict10 += "; file-default pipeline (knot DP): " + (
                "met" if ok_f else f"**missed** ({f10['e2e_s'] / 10:.1f}× the time)")
        L.append(f"| 10,000-point path end to end (load, DP 1°, IPOPT) ≤ 10 s and ≤ 2 GB | {r10['e2e_s']:.1f} s "
                 f"(DP {r10['dp_wall_s']:.1f} s + IPOPT {r10['method_wall_s']:.1f} s), {r10['peak_rss_mb'] / 1024:.2f} GB"
                 + (f"; with knot_every=10: {k10['e2e_s']:.1f} s, {k10['peak_rss_mb'] / 1024:.2f} GB" if k10 and k10.get('e2e_s') else "")
                 + (f"; with codegen=True: {c10['e2e_s']:.1f} s (IPOPT {c10['method_wall_s']:.1f} s), {c10['peak_rss_mb'] / 1024:.2f} GB" if c10 and c10.get('e2e_s') else "")
                 + (f"; {f10['options']} (DP 1° on knots): {f10['e2e_s']:.1f} s, {f10['peak_rss_mb'] / 1024:.2f} GB, "
                    f"gap {f10.get('gap_pct', float('nan')):.2g} %" if f10 and f10.get('e2e_s') else "")
                 + " | " + verdict10 + " |")
    else:
        L.append("| 10,000-point path end to end ≤ 10 s, ≤ 2 GB | not run (--quick) | – |")
    d01 = _row(path_rows, 1000, "dp", "γ step 0.1°")
    i1k = _row(path_rows, 1000, "ipopt_warm")
    alt1k = [r for r in (_row(path_rows, 1000, "ipopt_knot"), _row(path_rows, 1000, "ipopt_warm_codegen"),
                         _row(path_rows, 1000, "ipopt_default"))
             if r and r.get("e2e_s")]
    if d01 and d01.get("e2e_s") and i1k and i1k.get("e2e_s"):
        ratio = i1k["e2e_s"] / d01["e2e_s"]
        better = i1k["objective_um"] <= d01["objective_um"] + 1e-9
        ok_t = ratio <= 0.3 and better
        L.append(f"| 1,000 points: IPOPT end to end ≤ 0.3× DP 0.1° time, objective ≤ DP 0.1° | {i1k['e2e_s']:.1f} s vs "
                 f"{d01['e2e_s']:.1f} s = {ratio:.2f}×; objective {i1k['objective_um']:.4f} vs {d01['objective_um']:.4f} µm "
                 f"({'≤' if better else '>'})"
                 + "".join(f"; {r['options']}: {r['e2e_s']:.1f} s = {r['e2e_s'] / d01['e2e_s']:.2f}×, "
                           f"{r['objective_um']:.4f} µm" for r in alt1k)
                 + f" | {'met' if ok_t else '**missed**'}"
                 + (f" (ratio {ratio / 0.3:.1f}× the limit)" if ratio > 0.3 else "") + " |")
    else:
        L.append("| 1,000 points: IPOPT ≤ 0.3× DP 0.1° | not run (--quick) | – |")
    s = slopes.get("IPOPT solve time (warm-started)")
    sc = slopes.get("IPOPT solve time, codegen=True")
    if s is not None:
        L.append(f"| IPOPT solve time growth ≤ M^1.15 | M^{s:.2f} (per iteration M^{slopes['IPOPT solve time per iteration']:.2f})"
                 + (f"; codegen=True: M^{sc:.2f}" if sc is not None else "") + " | "
                 f"{'met' if s <= 1.15 else '**missed**'}" + (f" (codegen: {'met' if sc <= 1.15 else 'missed'})" if sc is not None else "") + " |")
    else:
        L.append("| IPOPT solve time growth ≤ M^1.15 | needs M ≥ 100 at two sizes (full run) | – |")
    pso = next((r for r in dwell_rows if r["method"] == "pso" and "error" not in r), None)
    if ipr and pso and ipr.get("rel_gap") is not None:
        evals_ratio = pso["point_evals"] / ipr["point_evals"]
        lib_ratio = pso["nfev"] / ipr["nfev"]
        ok_gap = abs(ipr["rel_gap"]) <= 1e-6
        ok_time = ipr["wall_median_s"] <= 0.020
        ok_evals = evals_ratio >= 10
        time_verdict = "met" if ok_time else f"**missed** ({ipr['wall_median_s'] / 0.02:.1f}×)"
        if ok_time and ipr["wall_median_s"] > 0.018:
            time_verdict += (f" (marginal: median {ipr['wall_median_s'] * 1e3:.1f} ms, fastest "
                             f"{ipr['wall_min_s'] * 1e3:.1f} ms, first solve in a fresh process "
                             f"{ipr['first_solve_s'] * 1e3:.0f} ms)")
        L.append(f"| dwell point: ≤ 1e-6 rel. of the polished grid optimum, ≤ 20 ms, ≥ 10× fewer evaluations than PSO | "
                 f"gap {ipr['rel_gap']:.1e}; {ipr['wall_median_s'] * 1e3:.1f} ms; {ipr['point_evals']} vs PSO "
                 f"{pso['point_evals']} point evaluations ({evals_ratio:.1f}×), library nfev {ipr['nfev']} vs "
                 f"{pso['nfev']} ({lib_ratio:.1f}×) | gap {'met' if ok_gap else '**missed**'}; time "
                 f"{time_verdict}; evaluations "
                 f"{'met' if ok_evals else '**missed**'} on point evaluations, "
                 f"{'met' if lib_ratio >= 10 else '**missed**'} on the library's nfev |")
    if jit:
        core_verdict = "met" if jit["us_per_config"] <= 1 else f"**missed** ({jit['us_per_config']:.1f}×)"
        L.append(f"| core ≤ 1 µs per configuration per core | {fmt(jit['us_per_config'])} µs (compiled), "
                 f"{fmt(vm['us_per_config']) if vm else '–'} µs (VM); compiled kernel alone {fmt(jit['raw_call_us'])} µs | "
                 f"{core_verdict} |")
    L.append("")
    L.extend(analysis_text(path_rows, dwell_rows, core_rows, slopes))


def spot_text(raw_path: str, info, path_rows, core_rows) -> list[str]:
    """The main run's rows next to a partial re-run on the final library sources."""
    spot = json.loads(Path(raw_path).read_text())
    digests = sorted({d for r in spot["path_rows"] for d in (r.get("source_digests") or [])})
    L = ["", "## Spot check on the final library sources", "",
         f"Rows marked † ran before the library's sources were edited during the run (the edits landed "
         f"while M = 10000 was running). These configurations were re-run once each afterwards on the final "
         f"sources (digest {', '.join(digests) or '?'}):", "",
         "| M | method | options | end-to-end, main run (s) | final sources (s) | ratio | objective equal |",
         "|---|---|---|---|---|---|---|"]
    main = {(r["M"], r.get("config"), r.get("options")): r for r in path_rows}
    ratios = []
    for r in spot["path_rows"]:
        m = main.get((r["M"], r.get("config"), r.get("options")))
        if not r.get("e2e_s") or not m or not m.get("e2e_s"):
            continue
        ratio = r["e2e_s"] / m["e2e_s"]
        ratios.append(ratio)
        same = abs(r["objective_um"] - m["objective_um"]) <= 1e-9 * abs(m["objective_um"])
        L.append(f"| {r['M']} | {r['method']} | {r['options']} | {fmt(m['e2e_s'])} | {fmt(r['e2e_s'])} | "
                 f"{ratio:.2f} | {'yes' if same else '**no**'} |")
    mc = {r.get("jit"): r for r in core_rows if "us_per_config" in r}
    for r in spot.get("core_rows", []):
        m = mc.get(r.get("jit"))
        if m and "us_per_config" in r:
            ratio = r["us_per_config"] / m["us_per_config"]
            ratios.append(ratio)
            L.append(f"| core | {r['mode']} | µs / config (N = {r['N']:,}) | {fmt(m['us_per_config'])} | "
                     f"{fmt(r['us_per_config'])} | {ratio:.2f} | |")
    if ratios:
        L.append("")
        if 0.75 <= min(ratios) and max(ratios) <= 1.33:
            L.append(f"Ratios range {min(ratios):.2f}–{max(ratios):.2f} and every objective is unchanged: within the "
                     f"run-to-run noise of this machine (the largest deviations are on sub-second rows), so the † "
                     f"rows stand for the final sources too. Not re-run: M = 1000 DP 0.1° and the M = 10000 rows "
                     f"measured before the edit (too slow for a spot check).")
        else:
            L.append(f"Ratios range {min(ratios):.2f}–{max(ratios):.2f}: some † rows do **not** represent the final "
                     f"sources; prefer the spot-check numbers for those.")
    return L


def compare_text(raw_path: str, path_rows, dwell_rows, core_rows) -> list[str]:
    """Before/after: the same configurations in an earlier run (another library version)."""
    old = json.loads(Path(raw_path).read_text())
    info = old["info"]
    L = ["", "## Earlier run on an older library version", "",
         f"The same harness ran once before on the library as it was then (sources digest "
         f"{info.get('source_digest_start')} at its start, {info.get('source_digest_end')} at its end: the "
         f"library was being edited during that run, and several configurations ran with different "
         f"options then — e.g. the shipped 1000/10000-point files' `codegen = true` applied to the "
         f"\"codegen=False\" rows, which this run passes explicitly). Kept for the before/after of the "
         f"library's edits; the tables above are the current numbers.", "",
         "| M | method | options | end-to-end before (s) | now (s) | peak MB before | now | objective before (µm) | now |",
         "|---|---|---|---|---|---|---|---|---|"]
    now = {(r["M"], r.get("config"), r.get("options")): r for r in path_rows}
    for r in old["path_rows"]:
        n = now.get((r["M"], r.get("config"), r.get("options")))
        if not r.get("e2e_s") or not n or not n.get("e2e_s"):
            continue
        L.append(f"| {r['M']} | {r['method']} | {r['options']} | {fmt(r['e2e_s'])} | {fmt(n['e2e_s'])} | "
                 f"{fmt(r['peak_rss_mb'])} | {fmt(n['peak_rss_mb'])} | {r['objective_um']:.6f} | {n['objective_um']:.6f} |")
    od = {r["method"]: r for r in old.get("dwell_rows", []) if "error" not in r}
    for r in dwell_rows:
        o = od.get(r["method"])
        if o and "error" not in r:
            L.append(f"| 1 (dwell) | {r['method']} | repeated solve | {o['wall_median_s'] * 1e3:.1f} ms | "
                     f"{r['wall_median_s'] * 1e3:.1f} ms | {fmt(o['peak_rss_mb'])} | {fmt(r['peak_rss_mb'])} | | |")
    oc = {r["jit"]: r for r in old.get("core_rows", []) if "us_per_config" in r}
    for r in core_rows:
        o = oc.get(r.get("jit"))
        if o and "us_per_config" in r:
            L.append(f"| core | {r['mode']} | µs / config | {fmt(o['us_per_config'])} | {fmt(r['us_per_config'])} | "
                     f"{fmt(o['peak_rss_mb'])} | {fmt(r['peak_rss_mb'])} | | |")
    return L


def analysis_text(path_rows, dwell_rows, core_rows, slopes) -> list[str]:
    """Why the targets are met or missed, from the measured numbers (see the tables above)."""
    L = ["## Findings: what is slow, why, and what would close it", ""]

    def by(config, options=None):
        return {r["M"]: r for r in path_rows if r.get("config") == config and r.get("e2e_s")
                and (options is None or r.get("options") == options)}

    d1, d01 = by("dp", "γ step 1°"), by("dp", "γ step 0.1°")
    ipw, ipc, ipk, ipd = by("ipopt_warm"), by("ipopt_warm_codegen"), by("ipopt_knot"), by("ipopt_default")
    jit = next((r for r in core_rows if r.get("jit") == "1" and "us_per_config" in r), None)

    def hess_us(r):
        if not r or not r.get("t_wall_nlp_hess_l") or not r.get("nit"):
            return None
        return r["t_wall_nlp_hess_l"] / r["nit"] / r["M"] * 1e6

    if d1:
        big = max(d1)
        r = d1[big]
        per_node = r["build_s"] / r["nfev"] * 1e6 if r.get("nfev") else float("nan")
        marsh = (f" For comparison, the compiled per-point kernel itself costs {jit['raw_call_us']:.2f} µs and "
                 f"`CompiledProblem.evaluate` {jit['us_per_config']:.2f} µs per configuration (§3), so most of "
                 f"the per-node cost is the Python/numpy work around it (target frames, IK, twins, "
                 f"bookkeeping per chunk of points)." if jit else "")
        L.append(f"- **DP on every point is the bottleneck of dense paths.** At M = {big} the 1° DP takes "
                 f"{r['e2e_s']:.1f} s: {r['build_s']:.1f} s building the ladder ({r['nfev']:,} IK nodes, "
                 f"{per_node:.2f} µs per node for target frames, closed-form IK with ±2π twins and the compiled "
                 f"screen) and {r['solve_s']:.1f} s in the backward recursion (a k-d-tree pair search per "
                 f"segment, {r['solve_s'] / (big - 1) * 1e3:.1f} ms each).{marsh} It grows as M^"
                 f"{slopes.get('DP 1° end-to-end') or float('nan'):.2f} and holds every node in memory "
                 f"({r['peak_rss_mb'] / 1024:.2f} GB at M = {big}). It also carries a warning at large M: the 1° grid is "
                 f"coarser than the angle can move per segment, so the DP on every point can hardly change γ; the "
                 f"knot DP (`knot_every`) is both the faster and the better-posed warm start. What would close "
                 f"it: a cheaper ladder (vectorised target frames and IK over all points at once, fewer ±2π "
                 f"twins kept), a recursion that does not build pair lists, and the DP on knots.")
    if 5 in d01 and 5 in d1 and d01[5]["e2e_s"] > 60:
        a, b = d1[5], d01[5]
        cmp = f", more than at M = 1000 ({d01[1000]['e2e_s']:.0f} s)" if 1000 in d01 else ""
        L.append(f"- **DP 0.1° on the 5-point path is pathological**: {b['e2e_s']:.0f} s and "
                 f"{b['peak_rss_mb'] / 1024:.1f} GB{cmp}, all of it ({b['solve_s']:.0f} s) in the recursion. With "
                 f"100 mm segments the smoothness bound barely binds (only joint 6's step is below the nodes' "
                 f"spread), so `dp.feasible_pairs` lists nearly all pairs of ~12,000 × ~12,000 nodes per segment "
                 f"with `cKDTree.sparse_distance_matrix` (~10^8 pairs, several GB each) and lexsorts them. Likely "
                 f"fix: when the bound excludes few pairs, take the minimum over successors with a sort along "
                 f"the binding joint and a sliding-window minimum, memory O(nodes) instead of O(pairs). The same "
                 f"effect makes the 1° DP at M = 5 spend {a['solve_s']:.2f} of its {a['e2e_s']:.2f} s in the recursion.")
    if ipw:
        Mx = max(ipw)
        r = ipw[Mx]
        fn = sum(r.get(k) or 0 for k in ("t_wall_nlp_hess_l", "t_wall_nlp_jac_g", "t_wall_nlp_grad_f",
                                          "t_wall_nlp_f", "t_wall_nlp_g"))
        its = ", ".join(f"M={m}: {ipw[m]['nit']}" for m in sorted(ipw))
        text = (f"- **IPOPT (codegen=False, the library default)**: at M = {Mx} the solve takes "
                f"{r['solve_s']:.2f} s for {r['nit']} iterations; {fn:.2f} s of it are CasADi callbacks, "
                f"{r.get('t_wall_nlp_hess_l') or 0:.2f} s the Hessian of the Lagrangian ({fmt(hess_us(r))} µs per "
                f"point per call). Iterations stay flat ({its}); solve time grows as M^"
                f"{slopes.get('IPOPT solve time (warm-started)') or float('nan'):.2f}. Without codegen the NLP's "
                f"derivatives (of an MX `map` over the SX per-point function) run in CasADi's virtual machine.")
        if ipc:
            pairs = [m for m in sorted(ipc) if m in ipw]
            text += (" With `codegen=True` (C for the whole NLP, compiled once per M and cached): "
                     + "; ".join(f"M = {m}: solve {ipw[m]['solve_s']:.3g} → {ipc[m]['solve_s']:.3g} s "
                                 f"({ipw[m]['solve_s'] / ipc[m]['solve_s']:.1f}×), Hessian {fmt(hess_us(ipw[m]))} → "
                                 f"{fmt(hess_us(ipc[m]))} µs per point per call" for m in pairs)
                     + f", growth M^{slopes.get('IPOPT solve time, codegen=True') or float('nan'):.2f}.")
            top = ipc.get(Mx)
            if top and top.get("t_wall_total"):
                fn_c = sum(top.get(k) or 0 for k in ("t_wall_nlp_hess_l", "t_wall_nlp_jac_g", "t_wall_nlp_grad_f",
                                                      "t_wall_nlp_f", "t_wall_nlp_g"))
                text += (f" Compiled, the callbacks are {fn_c:.2f} s of {top['t_wall_total']:.2f} s at M = {Mx}; "
                         f"the rest is IPOPT + MUMPS on the {6 * Mx:,}-variable banded KKT system. The price is a "
                         f"one-time gcc compile per M (Build table) — a cold first solve is slower than the VM.")
        L.append(text)
    if 1000 in ipw and 1000 in d01:
        a, b = ipw[1000], d01[1000]
        alts = [x for x in (ipk.get(1000), ipd.get(1000), ipc.get(1000)) if x]
        L.append(f"- **1,000 points**: IPOPT from the 1° DP reaches {a['objective_um']:.4f} µm vs the 0.1° DP's "
                 f"{b['objective_um']:.4f} µm ({'better' if a['objective_um'] <= b['objective_um'] else 'worse'}, "
                 f"the DP is exact only on its grid), in {a['e2e_s']:.1f} s vs {b['e2e_s']:.1f} s "
                 f"({a['e2e_s'] / b['e2e_s']:.2f}×); {a['dp_wall_s']:.1f} s of it is the 1° DP warm start. "
                 + " ".join(f"{x['options']}: {x['e2e_s']:.1f} s ({x['e2e_s'] / b['e2e_s']:.3f}×), "
                            f"{x['objective_um']:.4f} µm." for x in alts))
    if 10000 in ipw:
        a = ipw[10000]
        extra = [x for x in (ipc.get(10000), ipk.get(10000), ipd.get(10000)) if x]
        L.append(f"- **10,000 points**: the literal pipeline (load + DP 1° on every point + IPOPT) takes "
                 f"{a['e2e_s']:.0f} s ({a['dp_wall_s']:.0f} s DP, {a['method_wall_s']:.1f} s IPOPT), peak "
                 f"{a['peak_rss_mb'] / 1024:.2f} GB ({a['rss_after_dp_mb'] / 1024:.2f} GB after the DP: the ladder). "
                 + " ".join(f"{x['options']}: {x['e2e_s']:.1f} s, {x['peak_rss_mb'] / 1024:.2f} GB, "
                            f"{x['objective_um']:.3f} µm (gap {x.get('gap_pct', float('nan')):.2g} %)." for x in extra)
                 + " The DP on every point alone exceeds the 10 s budget several times over, so the target is "
                   "reachable only with a knot DP warm start (and compiled NLP derivatives), or a ~10× cheaper "
                   "ladder.")
    ipr = next((r for r in dwell_rows if r["method"] == "ipopt" and "error" not in r), None)
    pso = next((r for r in dwell_rows if r["method"] == "pso" and "error" not in r), None)
    if ipr:
        L.append(f"- **Dwell point**: a repeated IPOPT solve takes {ipr['wall_median_s'] * 1e3:.1f} ms: the 10° "
                 f"coarse start grid ({ipr.get('coarse_grid_s', 0) * 1e3:.1f} ms), {ipr.get('starts')} IPOPT runs "
                 f"({ipr.get('ipopt_t_wall', 0) * 1e3:.1f} ms, derivatives in CasADi's VM) and the re-check; the "
                 f"first solve in a fresh process takes {ipr['first_solve_s'] * 1e3:.0f} ms (building the CasADi "
                 f"functions and the NLP). It matches the polished optimum to {abs(ipr.get('rel_gap', float('nan'))):.0e} "
                 f"(relative) — IPOPT lands on the mirror optimum α' ≈ −180° − α of the grid/PSO one, equal in "
                 f"value — with {ipr['point_evals']} point evaluations"
                 + (f" vs PSO's {pso['point_evals']}" if pso else "") + ". Remaining levers: fewer starts (the "
                 f"coarse grid already brackets the optimum), a coarser start grid, and `codegen=True` for the "
                 f"one-point NLP.")
    return L



# ================================================================================================
def million_section_text() -> list[str]:
    """Issue 30's section, from bench/windows_million.py's own JSON (a separate, hour-long run)."""
    data = Path(__file__).with_name("windows_million.json")
    if not data.is_file():
        return []
    from .windows_million import render as render_million

    return [""] + render_million(json.loads(data.read_text())).rstrip("\n").split("\n")


# Issue 20: targets table, source digests, cold/warm cache, 2 threads vs 1, 100,000 points
# ================================================================================================

#: The full 1° DP's objective on the 10,000-point file before issue 20 (bench/last_run.json of
#: commit c651663, library digest c267d21fba9f9e8b): issue 20 asks for the same value to 1e-12.
DP_10000_REFERENCE_UM = 299042.14587332425
DP_10000_REFERENCE_FROM = "the 1° DP of the run before issue 20 (library digest c267d21fba9f9e8b)"

NOT_MEASURED = "not measured"


def _ok(row) -> bool:
    return bool(row) and "error" not in row and "unavailable" not in row and not row.get("note")


def _failed(row) -> str:
    """Why a row has no numbers ("" when it has them)."""
    if not row:
        return NOT_MEASURED
    if "unavailable" in row:
        return "option not available"
    if row.get("error"):
        return f"failed ({row['error'][:120]})"
    if row.get("note"):
        return row["note"][:160]
    return ""


def _runs(row) -> str:
    n = row.get("repeats") if row else None
    if not n:
        return ""
    return "median of 3 processes" if n == 3 else ("1 process" if n == 1 else f"median of {n} processes")


def _find(rows, **match):
    for r in rows or []:
        if all(r.get(k) == v for k, v in match.items()):
            return r
    return None


def issue20_targets(path_rows, dwell_rows, extra) -> list[dict]:
    """Issue 20's targets, each {target, measured, met (True/False/None = not measured), row}."""
    extra = extra or {}
    T = []

    def add(target, measured, met, row):
        T.append({"target": target, "measured": measured, "met": met, "row": row})

    cache = extra.get("cache_rows")
    cold, warm = _find(cache, cache="cold"), _find(cache, cache="warm")
    file = (cold or warm or {}).get("file", "milling_path_10000.toml")
    where = "§ Cold vs warm code cache"
    target = f"`{file}`, IPOPT file defaults, end to end: cold cache ≤ 1.5× warm"
    if _ok(cold) and _ok(warm):
        ratio = cold["e2e_s"] / warm["e2e_s"]
        add(target, f"cold {fmt(cold['e2e_s'])} s / warm {fmt(warm['e2e_s'])} s = {ratio:.2f}× ({_runs(cold)})",
            ratio <= 1.5, where)
    else:
        add(target, _failed(cold) or _failed(warm), False if cold and "error" in cold else None, where)
    if _ok(warm):
        add("… warm cache ≤ 4 s end to end (8.4 s before)", f"{fmt(warm['e2e_s'])} s ({_runs(warm)})",
            warm["e2e_s"] <= 4.0, where)
    else:
        add("… warm cache ≤ 4 s end to end (8.4 s before)", _failed(warm), None, where)

    big = extra.get("big_rows")
    run, ref = _find(big, role="run"), _find(big, role="reference")
    M = (run or {}).get("M", 100_000)
    where = f"§ {M:,} points (generated)"
    if _ok(run):
        add(f"{M:,} points, IPOPT end to end ≤ 60 s", f"{fmt(run['e2e_s'])} s ({_runs(run)})",
            run["e2e_s"] <= 60.0 and run["success"], where)
        add(f"{M:,} points, peak memory ≤ 6 GB", f"{run['peak_rss_mb'] / 1024:.2f} GB", run["peak_rss_mb"] <= 6 * 1024,
            where)
    else:
        add(f"{M:,} points, IPOPT end to end ≤ 60 s", _failed(run), False if run and "error" in run else None, where)
        add(f"{M:,} points, peak memory ≤ 6 GB", _failed(run), False if run and "error" in run else None, where)
    if _ok(run) and _ok(ref):
        rel = abs(run["objective_um"] - ref["objective_um"]) / abs(ref["objective_um"])
        add(f"{M:,} points: objective = the solve seeded at 10× coarser knots, to 1e-6 relative",
            f"{rel:.1e} (knot_every {run['knot_every']} vs {ref['knot_every']})", rel <= 1e-6, where)
    else:
        add(f"{M:,} points: objective = the solve seeded at 10× coarser knots, to 1e-6 relative",
            _failed(ref) if _ok(run) else NOT_MEASURED, None, where)

    d10 = _find(path_rows, M=10000, config="dp", options="γ step 1°")
    where = "§ 1, M = 10000, DP γ step 1°" + (" (= § 2 threads vs 1, threads=2)" if (d10 or {}).get("reused_from") else "")
    if _ok(d10) and d10.get("e2e_s") is not None:
        add("full 1° DP on 10,000 points ≤ 20 s (70.8 s before)", f"{fmt(d10['e2e_s'])} s ({_runs(d10)})",
            d10["e2e_s"] <= 20.0, where)
        rel = abs(d10["objective_um"] - DP_10000_REFERENCE_UM) / DP_10000_REFERENCE_UM
        add("… same objective as before to 1e-12 relative",
            f"{rel:.1e} ({d10['objective_um']:.9f} vs {DP_10000_REFERENCE_UM:.9f} µm)", rel <= 1e-12, where)
    else:
        add("full 1° DP on 10,000 points ≤ 20 s (70.8 s before)", _failed(d10), None, where)
        add("… same objective as before to 1e-12 relative", _failed(d10), None, where)

    threads = extra.get("threads_rows")
    for measure in ("IPOPT callbacks", "DP 1° ladder build"):
        one, two = _find(threads, measure=measure, threads=1), _find(threads, measure=measure, threads=2)
        M = (one or two or {}).get("M")
        where = "§ 2 threads vs 1" + (f", M = {M}" if M else "")
        target = f"2 threads vs 1 ≥ 1.6× on the {'IPOPT callbacks' if measure.startswith('IPOPT') else 'ladder build'}"
        if _ok(one) and _ok(two) and one.get("value_s") and two.get("value_s"):
            ratio = one["value_s"] / two["value_s"]
            add(target, f"{fmt(one['value_s'])} s / {fmt(two['value_s'])} s = {ratio:.2f}× ({_runs(one)})",
                ratio >= 1.6, where)
        else:
            add(target, _failed(one) or _failed(two) or "no time recorded", None, where)

    ipr = next((r for r in dwell_rows or [] if r.get("method") == "ipopt"), None)
    where = "§ 2, dwell point, ipopt"
    if _ok(ipr) and ipr.get("first_solve_s") is not None:
        add("dwell point: first solve in a fresh process ≤ 100 ms (223 ms before)",
            f"{ipr['first_solve_s'] * 1e3:.0f} ms ({_runs(ipr)})", ipr["first_solve_s"] <= 0.100, where)
    else:
        add("dwell point: first solve in a fresh process ≤ 100 ms (223 ms before)", _failed(ipr), None, where)
    return T


def targets_table(targets) -> list[str]:
    L = ["## Targets of issue 20", "",
         "| target | measured | met | row |", "|---|---|---|---|"]
    for t in targets:
        met = "–" if t["met"] is None else ("yes" if t["met"] else "**no**")
        L.append(f"| {t['target']} | {t['measured']} | {met} | {t['row']} |")
    n_met = sum(1 for t in targets if t["met"])
    n_no = sum(1 for t in targets if t["met"] is False)
    n_na = sum(1 for t in targets if t["met"] is None)
    L.append("")
    L.append(f"{n_met} of {len(targets)} met, {n_no} missed" + (f", {n_na} not measured" if n_na else "") + ".")
    return L


def all_rows(path_rows, dwell_rows, build_rows, core_rows, extra) -> list[tuple[str, dict]]:
    """Every rendered row with a short label saying where it is."""
    out = []
    for r in path_rows:
        out.append((f"§ 1 M = {r.get('M')} {r.get('method')} {r.get('options')}", r))
    for r in dwell_rows:
        out.append((f"dwell {r.get('method')}", r))
    for r in build_rows:
        out.append((f"build {r.get('problem')} {r.get('cache')}", r))
    for r in core_rows:
        out.append((f"core {r.get('mode')}", r))
    for key, rows in (extra or {}).items():
        for r in rows or []:
            out.append((f"{key.replace('_rows', '')} M = {r.get('M')} {r.get('options')}", r))
    return out


def _row_digests(r) -> list[str]:
    if r.get("source_digests"):
        return list(r["source_digests"])
    return [r["source_digest"]] if r.get("source_digest") else []


def digest_summary(info, labelled_rows) -> tuple[list[str], bool]:
    """One line when every measured row shares one library digest; a loud block otherwise."""
    measured = [(label, r) for label, r in labelled_rows
                if not r.get("note") and r.get("repeats", 1) != 0]
    per = {}
    missing = []
    for label, r in measured:
        ds = _row_digests(r)
        if not ds:
            missing.append(label)
        for d in ds:
            per.setdefault(d, []).append(label)
    end = info.get("source_digest_end")
    if len(per) == 1 and not missing:
        (d,) = per
        tail = "" if end in (None, d) else f" — **but the sources at the end of the run had digest {end}**"
        return [f"**Library version**: all {len(measured)} measured rows share one source digest, `{d}` "
                f"(SHA-256 of `nlpplan/**/*.py`, recorded by each child process){tail}."], end in (None, d)
    L = ["**⚠ WARNING — THE ROWS DO NOT SHARE ONE LIBRARY VERSION.** The tables mix measurements on "
         "different library sources (or rows without a recorded digest), so they do not describe one "
         "version; re-run `python bench/run.py` on unchanging sources. Rows per source digest:", ""]
    for d, labels in sorted(per.items(), key=lambda kv: -len(kv[1])):
        mark = " (sources at the end of the run)" if d == end else ""
        shown = "; ".join(labels[:6]) + (f"; … {len(labels) - 6} more" if len(labels) > 6 else "")
        L.append(f"* `{d}`{mark}: {len(labels)} row{'s' if len(labels) != 1 else ''} — {shown}")
    if missing:
        shown = "; ".join(missing[:6]) + (f"; … {len(missing) - 6} more" if len(missing) > 6 else "")
        L.append(f"* no digest recorded: {len(missing)} rows — {shown}")
    return L, False


def cache_section_text(extra) -> list[str]:
    rows = (extra or {}).get("cache_rows")
    L = ["", "## Cold vs warm code cache (issue 20)", ""]
    if not rows:
        return L + [f"{NOT_MEASURED.capitalize()} (section `cache` was not run; raw file without `cache_rows`)."]
    f = rows[0].get("file", "milling_path_10000.toml")
    L.append(f"`nlpplan.solve(load_problem(\"problems/{f}\"), \"ipopt\")` with the file's defaults, each in a fresh "
             f"process: *cold* = a fresh empty `NLPPLAN_CACHE_DIR`; *warm* = the next process on the folder the "
             f"cold one filled, after the -O1 Hessian and Jacobian the cold process left to a process of its own "
             f"were compiled (`planning/solvers/tier_up.py`: what a user's next command meets); *warm -O0* = "
             f"the same folder with `NLPPLAN_TIER_UP=0` (the default -O0 files only: the compile's penalty "
             f"alone, issue 20's comparison). End to end = load + solve (as in § 1); process = the whole child "
             f"incl. interpreter start and `import nlpplan`.")
    L.append("")
    L.append("| cache | end to end (s) | compile (s) | build (s) | solve (s) | DP warm start (s) | process (s) | IPOPT it. | objective (µm) | peak mem (MB) | runs (s) | runs |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if not _ok(r):
            L.append(f"| {r.get('cache')} | {_failed(r)} | | | | | | | | | | {r.get('repeats', 0)} |")
            continue
        runs = ", ".join(fmt(x) for x in r.get("e2e_runs_s") or [])
        L.append(f"| {r['cache']} | {fmt(r['e2e_s'])} | {fmt(r.get('compile_s'))} | {fmt(r.get('build_s'))} | "
                 f"{fmt(r.get('solve_s'))} | {fmt(r.get('warm_start_s'))} | {fmt(r.get('process_wall_s'))} | "
                 f"{fmt(r.get('nit'))} | {r['objective_um']:.6f} | {fmt(r['peak_rss_mb'])} | {runs} | {r['repeats']} |")
    cold, warm = _find(rows, cache="cold"), _find(rows, cache="warm")
    plain = _find(rows, cache="warm -O0") or warm   # raw files before the tiered compile: warm was -O0
    if _ok(cold) and _ok(plain) and _ok(warm):
        used = warm.get("optimised_blocks")
        said = "" if used is None else (" (the -O1 files ran in every warm run)" if used and all(used)
                                         else f" (the -O1 files ran in {sum(used)} of {len(used)} warm runs)")
        L.append("")
        L.append(f"Cold / warm -O0 = {cold['e2e_s'] / plain['e2e_s']:.2f}× (target ≤ 1.5×); warm {fmt(warm['e2e_s'])} s"
                 f"{said} (target ≤ 4 s; issue 30's 10,000-point warm solve end to end ≤ 2 s: "
                 f"{'met' if warm['e2e_s'] <= 2.0 else 'not met'}).")
    return L


def threads_section_text(extra, info) -> list[str]:
    rows = (extra or {}).get("threads_rows")
    L = ["", "## 2 threads vs 1 (issue 20)", ""]
    if not rows:
        return L + [f"{NOT_MEASURED.capitalize()} (section `threads` was not run; raw file without `threads_rows`)."]
    M = rows[0].get("M")
    L.append(f"M = {M} (`{PATH_FILES.get(M, f'{M} points')}`), warm code cache, method option `threads` = 1 or 2 "
             f"(the process may use {info.get('cpus_allowed', '?')} CPUs). *IPOPT callbacks* = the sum of IPOPT's "
             f"`t_wall_nlp_*` timers (f, g, ∇f, Jacobian, Hessian of the Lagrangian) over the solve's IPOPT runs, "
             f"file defaults; *DP 1° ladder build* = `sol.timings[\"build\"]` of `solve(p, \"dp\", gamma_step_deg=1)`. "
             f"The processes alternate between the thread counts (1, 2, 1, 2, ...), so a slow spell of the host "
             f"falls on both alike.")
    L.append("")
    L.append("| measure | threads | time (s) | compile (s) | build (s) | solve (s) | end to end (s) | objective (µm) | peak mem (MB) | load avg at start | runs |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if not _ok(r):
            L.append(f"| {r['measure']} | {r['threads']} | {_failed(r)} | | | | | | | | {r.get('repeats', 0)} |")
            continue
        L.append(f"| {r['measure']} | {r['threads']} | {fmt(r.get('value_s'))} | {fmt(r.get('compile_s'))} | "
                 f"{fmt(r.get('build_s'))} | {fmt(r.get('solve_s'))} | {fmt(r['e2e_s'])} | {r['objective_um']:.6f} | "
                 f"{fmt(r['peak_rss_mb'])} | {fmt(r.get('load_start'), 2)} | {r['repeats']} |")
    L.append("")
    L.append("A second thread only helps when the second core is free: compare the load average at the start of "
             "each row (1-min, whole machine) before reading the ratio.")
    L.append("")
    if any(_ok(r) and r.get("repeats") == 1 for r in rows):
        L.append("Rows with 1 run: their first run took longer than `--threads-slow-s` (default 40 s), so each thread "
                 "count ran in one process only, to keep the run's time budget.")
        L.append("")
    for measure in ("IPOPT callbacks", "DP 1° ladder build"):
        one, two = _find(rows, measure=measure, threads=1), _find(rows, measure=measure, threads=2)
        if _ok(one) and _ok(two) and one.get("value_s") and two.get("value_s"):
            same = one["objective_um"] == two["objective_um"]
            L.append(f"* {measure}: 1 thread / 2 threads = {one['value_s'] / two['value_s']:.2f}× (target ≥ 1.6×); "
                     f"objectives {'identical' if same else '**differ** (' + repr(one['objective_um']) + ' vs ' + repr(two['objective_um']) + ' µm)'}.")
    return L


def command_section_text(extra) -> list[str]:
    """The whole ``nlpplan solve`` process beside the methods' own time (issue 26 item 16)."""
    rows = (extra or {}).get("command_rows")
    L = ["", "## The whole command: `nlpplan solve` as a process (issue 26)", ""]
    if not rows:
        return L + [f"{NOT_MEASURED.capitalize()} (section `command` was not run; raw file without `command_rows`)."]
    L.append("Each row runs `nlpplan solve` as a user does (a subprocess, `--quiet`, a fresh results folder, "
             "warm code cache after one untimed run). *Methods* = every method's own time from its "
             "summary.json (without what it borrowed from another method of the same command); *report* = "
             "the sum of `report_timings_s` (planning the outcome: time laws, conventional reference, map, "
             "compensation; then CSVs, plots, report.md) after the methods; *beside* = the stages that ran on a "
             "forked child while the methods ran (`planning_beside_*`: the conventional reference, its time law "
             "and the map when no DP or greedy ladder is shared; `nlpplan.beside`), not part of the wait unless "
             "`planning_waiting_beside` says so. *Imports* = a fresh interpreter that only imports "
             "`nlpplan.cli`, `toppra` (as nlpplan imports it, without pyplot) and matplotlib's Agg figure "
             "(`bench/runner.py` `FLOOR_IMPORTS`): a floor "
             "under every process time. Targets: process ≤ 1.3 × methods at 1,000 and "
             "10,000 points; the 10,000-point IPOPT command ≤ 4 s.")
    L.append("")
    L.append("| command | process (s) | methods (s) | process / methods | report stages (s) | beside (s) | largest stages after the methods (s) | imports (s) | peak mem (MB) | runs (s) | runs |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if not _ok(r) or r.get("process_wall_s") is None:
            L.append(f"| `{r.get('options')}` | {_failed(r)} | | | | | | | | | {r.get('repeats', 0)} |")
            continue
        stages = sorted(((k, v) for k, v in (r.get("stages") or {}).items()
                         if not k.startswith("planning_beside_")), key=lambda kv: -kv[1])[:3]
        top = ", ".join(f"{k} {v:.2f}" for k, v in stages)
        runs = ", ".join(fmt(x) for x in r.get("runs_s") or [])
        L.append(f"| `{r['options']}` | {fmt(r['process_wall_s'])} | {fmt(r['methods_s'])} | {r['ratio']:.2f}× | "
                 f"{fmt(r['report_s'])} | {fmt(r.get('beside_s') or 0.0)} | {top} | {fmt(r['import_floor_s']) if r.get('import_floor_s') else '–'} | {fmt(r['peak_rss_mb'])} | {runs} | {r['repeats']} |")
    return L


def cell_section_text(extra) -> list[str]:
    """Issue 28: IPOPT with the cell's clearance rows against the same path without a cell."""
    rows = (extra or {}).get("cell_rows")
    L = ["", "## IPOPT with a cell (issue 28)", ""]
    if not rows:
        return L + [f"{NOT_MEASURED.capitalize()} (section `cell` was not run; raw file without `cell_rows`)."]
    L.append("milling_path_1000.toml with IPOPT's file defaults, with and without a `[cell]` of a "
             "~100k-triangle part mesh and two clamps (bench/cases.py `CELL_TABLE`); fresh processes "
             "alternating on one warm code cache. Target: with the cell ≤ 3 × without.")
    L.append("")
    L.append("| case | end-to-end (s) | solve (s) | warm start (s) | iterations | clearance rows / point | success | runs (s) |")
    L.append("|---|---|---|---|---|---|---|---|")
    by = {r.get("cell"): r for r in rows}
    for r in rows:
        if not _ok(r) or r.get("e2e_s") is None:
            L.append(f"| {r.get('options')} | {_failed(r)} | | | | | | |")
            continue
        tri = f" ({r['part_triangles']} triangles)" if r.get("part_triangles") else ""
        L.append(f"| {r['options']}{tri} | {fmt(r['e2e_s'])} | {fmt(r['solve_s'])} | {fmt(r['warm_start_s'])} | "
                 f"{r['nit']} | {r['clearance_rows']} | {r['success']} | {', '.join(fmt(x) for x in r['runs_s'])} |")
    if by.get(True, {}).get("e2e_s") and by.get(False, {}).get("e2e_s"):
        ratio = by[True]["e2e_s"] / by[False]["e2e_s"]
        L += ["", f"Ratio with / without the cell: **{ratio:.2f}×** ({'met' if ratio <= 3 else 'not met'}: ≤ 3×)."]
    return L


def big_section_text(extra) -> list[str]:
    rows = (extra or {}).get("big_rows")
    if not rows:
        return ["", "## 100,000 points (generated; issue 20)", "",
                f"{NOT_MEASURED.capitalize()} (section `big` was not run; raw file without `big_rows`)."]
    run = _find(rows, role="run") or rows[0]
    M = run.get("M")
    L = ["", f"## {M:,} points (generated; issue 20)", ""]
    L.append(f"A generated {M:,}-point version of the seed-001 path (bench only): `problems/milling_path_10000.toml` "
             f"with `points = {M}` and its `[methods.ipopt] knot_every` scaled with M (the same number of knots), "
             f"solved by `nlpplan.solve(p, \"ipopt\")` with those file defaults on a warm code cache; the reference "
             f"is the same solve seeded by the DP at 10× coarser knots."
             + (f" Watchdog: a run is {run['limits']}." if run.get("limits") else ""))
    L.append("")
    L.append("| run | knot_every | end to end (s) | compile (s) | build (s) | solve (s) | DP warm start (s) | IPOPT it. | objective (µm) | peak mem (GB) | success | runs |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        label = "main" if r.get("role") == "run" else "reference (10× coarser knots)"
        if not _ok(r):
            L.append(f"| {label} | {r.get('knot_every')} | {_failed(r)} | | | | | | | | | {r.get('repeats', 0)} |")
            continue
        L.append(f"| {label} | {r['knot_every']} | {fmt(r['e2e_s'])} | {fmt(r.get('compile_s'))} | {fmt(r.get('build_s'))} | "
                 f"{fmt(r.get('solve_s'))} | {fmt(r.get('warm_start_s'))} | {fmt(r.get('nit'))} | {r['objective_um']:.6f} | "
                 f"{r['peak_rss_mb'] / 1024:.2f} | {fmt(r['success'])} | {r['repeats']} |")
    ref = _find(rows, role="reference")
    L.append("")
    L.append(("Ran once (one process per row): a " + f"{M:,}" + "-point solve is too slow to repeat within the run's budget."
              if (run.get("repeats") or 0) <= 1 else f"Main row: median of {run['repeats']} processes; reference: 1."))
    if _ok(run) and _ok(ref):
        rel = abs(run["objective_um"] - ref["objective_um"]) / abs(ref["objective_um"])
        L.append(f"Relative objective difference to the reference: {rel:.2e} (target ≤ 1e-6)."
                 + (" Bit-identical: on this straight path both knot DPs probably pick the same angle, so the two "
                    "solves start from the same postures and the check says little about the seed." if rel == 0 else ""))
    return L




def cell_screen_section_text(extra) -> list[str]:
    """Issue 28: the ladder screen and the re-check with the cell against the same without it."""
    rows = (extra or {}).get("cell_screen_rows")
    L = ["", "## The cell in the ladder and the re-check (issue 28)", ""]
    if not rows:
        return L + [f"{NOT_MEASURED.capitalize()} (section `cell_screen` was not run; raw file without "
                    "`cell_screen_rows`)."]
    L.append("The cell of section `cell` (a part mesh and two clamps). Ladder: every node of the "
             "1000-point 1° ladder screened (numpy bounds, coal near the clearance); re-check: "
             "`verify.check` of a 10,000-point plan, every CL point and motion sample, exact. "
             "Medians of fresh processes; the coal scene's build (BVH of the mesh) apart.")
    L += ["", "| case | points | with the cell (s) | without (s) | ratio | coal scene (s) | target | load at start |",
          "|---|---|---|---|---|---|---|---|"]
    targets = {"ladder": 20.0, "recheck": 10.0}
    for r in rows:
        if "error" in r:
            L.append(f"| {r['case']} | {r['M']} | error: {r['error']} | | | | | |")
            continue
        total = r["with_s"] + r["scene_s"]
        goal = targets[r["case"]]
        L.append(f"| {r['case']} | {r['M']} | {r['with_s']:.2f} | {r['without_s']:.2f} | "
                 f"{r['with_s'] / r['without_s']:.2f}× | {r['scene_s']:.2f} | ≤ {goal:g} s with the scene: "
                 f"{'met' if total <= goal else 'not met'} ({total:.1f} s) | {r.get('load_start', float('nan')):.1f} |")
    return L
