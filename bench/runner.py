"""Parent side: run each configuration in a fresh child, aggregate medians, hand the rows to the renderer."""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time

from pathlib import Path

from .cases import child_main
from .common import MARK, PATH_FILES, PROBLEMS, ROOT, median, source_digest
from .render import write_results

RUN_SCRIPT = ROOT / "bench" / "run.py"
#: ``--only`` sections, in run order.
SECTIONS = ("build", "cache", "threads", "big", "command", "cell", "cell_screen", "path", "dwell", "core")
#: The raw file's lists of issue 20's sections and of the whole-process rows (issue 26; absent in
#: raw files of earlier runs).
ISSUE20_KEYS = ("cache_rows", "threads_rows", "big_rows", "command_rows", "cell_rows", "cell_screen_rows")
#: Section ``command``: ``nlpplan solve`` as a user runs it, (file, extra arguments).
COMMANDS = (("milling_path_1000.toml", ()), ("milling_path_1000.toml", ("--method", "ipopt")),
            ("milling_path_10000.toml", ("--method", "ipopt")))


def issue20_rows(raw: dict) -> dict:
    """Issue 20's row lists of a raw file; None for a section the file lacks (rendered "not measured")."""
    return {key: raw.get(key) for key in ISSUE20_KEYS}


def _kill_group(proc) -> None:
    """SIGKILL the child's process group (the child and e.g. its C compiler)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except OSError:
        proc.kill()


def wait_tier_up(env: dict, timeout_s: float = 300.0) -> float:
    """Seconds spent waiting for the -O1 compile a finished child left to a process of its own
    on its code cache (``nlpplan/planning/solvers/tier_up.py``): no timed run shares the cores
    with it, and every run after the first meets the cache a user's next command meets."""
    from nlpplan.planning.solvers import tier_up

    t0 = time.perf_counter()   # the child's folder; without one, the default it shares with this process
    tier_up.wait(timeout_s, folder=env.get("NLPPLAN_CACHE_DIR") or None)
    return time.perf_counter() - t0


def run_child(spec: dict, *, env_extra: dict | None = None, max_s: float, max_rss_gb: float) -> dict:
    """Run one configuration in a fresh process; its result plus peak RSS (MB) and wall time."""
    env = dict(os.environ)
    env.update(env_extra or {})
    out_f = tempfile.TemporaryFile(mode="w+")
    err_f = tempfile.TemporaryFile(mode="w+")
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    # its own process group, so that a kill also ends what the child started (a C compiler)
    proc = subprocess.Popen([sys.executable, str(RUN_SCRIPT), "--child", json.dumps(spec)],
                            stdout=out_f, stderr=err_f, env=env, cwd=str(ROOT), start_new_session=True)
    killed = None
    peak_polled = 0.0
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            break
        elapsed = time.perf_counter() - t0
        try:
            with open(f"/proc/{proc.pid}/status") as fh:
                for line in fh:
                    if line.startswith("VmRSS:"):
                        rss = int(line.split()[1]) / 1024.0
                        peak_polled = max(peak_polled, rss)
                        if rss > max_rss_gb * 1024 and killed is None:
                            killed = f"killed: RSS {rss / 1024:.1f} GB > {max_rss_gb} GB"
                            _kill_group(proc)
        except OSError:
            pass
        if elapsed > max_s and killed is None:
            killed = f"killed: {elapsed:.0f} s > {max_s:.0f} s"
            _kill_group(proc)
        time.sleep(0.05)
    proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t0
    out_f.seek(0)
    err_f.seek(0)
    stdout, stderr = out_f.read(), err_f.read()
    result = None
    for line in stdout.splitlines():
        if line.startswith(MARK):
            result = json.loads(line[len(MARK):])
    if result is None:
        tail = stderr.strip().splitlines()[-3:]
        result = {"error": killed or f"exit {proc.returncode}: " + " | ".join(tail)}
    result["peak_rss_mb"] = usage.ru_maxrss / 1024.0
    result["process_wall_s"] = wall
    result["process_cpu_s"] = usage.ru_utime + usage.ru_stime
    result["loadavg_start"] = load0
    result["tier_up_wait_s"] = wait_tier_up(env)
    return result



def machine_info() -> dict:
    model = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem_gb = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem_gb = int(line.split()[1]) / 1024 ** 2
    except OSError:
        pass
    try:
        nproc = subprocess.run(["nproc"], capture_output=True, text=True).stdout.strip()
    except OSError:
        nproc = str(os.cpu_count())
    versions = subprocess.run([sys.executable, "-c", "import casadi, numpy, scipy, nlpplan; "
                               "from nlpplan.planning.solvers import method_options; "
                               "print(casadi.__version__, numpy.__version__, scipy.__version__, "
                               "nlpplan.__version__, 'codegen' in method_options('ipopt'))"],
                              capture_output=True, text=True).stdout.split()
    cc = shutil.which("cc") or shutil.which("gcc")
    cc_version = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout.splitlines()[0] \
        if cc else "none"
    return {"cpu": model, "nproc": nproc, "mem_gb": mem_gb, "python": platform.python_version(),
            "casadi": versions[0] if versions else "?", "numpy": versions[1] if len(versions) > 1 else "?",
            "scipy": versions[2] if len(versions) > 2 else "?", "nlpplan": versions[3] if len(versions) > 3 else "?",
            "cc": cc_version, "kernel": platform.release(), "loadavg": os.getloadavg(),
            "ipopt_codegen": len(versions) > 4 and versions[4] == "True",
            "cpus_allowed": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()}




# ------------------------------------------------------------------------------------------------

def path_configs(Ms, repeats: int, skip_dp01_m5: bool, codegen: bool = False) -> list[dict]:
    configs = []
    for M in Ms:
        slow_m = M >= 10000
        configs.append({"kind": "path", "M": M, "method": "dp", "step": 1.0,
                        "label": "DP", "options": "γ step 1°", "repeats": 1 if slow_m else repeats})
        if M >= 10000:
            configs.append({"kind": "path", "M": M, "method": "dp", "step": 0.1, "label": "DP",
                            "options": "γ step 0.1°", "skip": True})
        elif M == 5 and skip_dp01_m5:
            configs.append({"kind": "path", "M": M, "method": "dp", "step": 0.1, "label": "DP",
                            "options": "γ step 0.1°", "skip": True})
        else:
            configs.append({"kind": "path", "M": M, "method": "dp", "step": 0.1, "label": "DP",
                            "options": "γ step 0.1°", "repeats": 1})
        configs.append({"kind": "path", "M": M, "method": "ipopt_warm", "step": 1.0, "label": "IPOPT",
                        "options": "warm start: DP 1° (initial_q)", "repeats": 1 if slow_m else repeats})
        if codegen and M >= 100:  # the library's optional generated-C NLP (ipopt option codegen=True), if present
            configs.append({"kind": "path", "M": M, "method": "ipopt_warm", "config": "ipopt_warm_codegen",
                            "codegen": True, "step": 1.0, "label": "IPOPT",
                            "options": "warm start: DP 1°, codegen=True", "repeats": 1 if slow_m else repeats})
        if 100 <= M < 10000:  # dropped at M = 10000 (issue 20's time budget): VM IPOPT from a knot DP, shown at 1000
            k = 10
            configs.append({"kind": "path", "M": M, "method": "ipopt_knot", "step": 1.0, "knot_every": k,
                            "label": "IPOPT", "options": f"knot_every={k} (DP 1° on knots)",
                            "repeats": 1 if slow_m else repeats})
        if M in PATH_FILES and M >= 1000:  # the shipped file's own [methods.ipopt] defaults
            settings = file_ipopt_settings(M)
            desc = ", ".join(f"{k}={v}" for k, v in settings.items() if k != "gamma_step_deg") or "library defaults"
            configs.append({"kind": "path", "M": M, "method": "ipopt_default", "label": "IPOPT",
                            "options": f"file defaults: {desc}", "codegen": bool(settings.get("codegen")),
                            "repeats": 1 if slow_m else repeats})
        configs.append({"kind": "path", "M": M, "method": "greedy", "step": 1.0, "label": "greedy",
                        "options": "γ step 1°", "repeats": 1 if slow_m else repeats})
    return configs


def file_ipopt_settings(M: int) -> dict:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python < 3.11
        import tomli as tomllib
    data = tomllib.loads((PROBLEMS / PATH_FILES[M]).read_text())
    return dict(data.get("methods", {}).get("ipopt", {}))


def aggregate_path(cfg: dict, runs: list[dict]) -> dict:
    row = {"section": "path", "M": cfg["M"], "method": cfg["label"], "options": cfg["options"],
           "config": cfg.get("config", cfg["method"]), "repeats": len(runs)}
    if cfg.get("threads") is not None:
        row["threads"] = int(cfg["threads"])
    unavailable = [r["unavailable"] for r in runs if "unavailable" in r]
    if unavailable:
        row["unavailable"] = unavailable[0]
        row["source_digests"] = sorted({r.get("source_digest") for r in runs if r.get("source_digest")})
        return row
    ok = [r for r in runs if "error" not in r]
    if not ok:
        row["error"] = runs[0].get("error") if runs else "not run"
        return row
    m = [r["main"] for r in ok]
    row.update({
        "import_s": median([r["import_s"] for r in ok]),
        "load_s": median([r["load_s"] for r in ok]),
        "compile_s": median([x["timings"].get("compile") for x in m]),
        "build_s": median([x["timings"].get("build") for x in m]),
        "solve_s": median([x["timings"].get("solve") for x in m]),
        "check_s": median([x["timings"].get("check") for x in m]),
        "method_wall_s": median([x["wall"] for x in m]),
        "e2e_s": median([r["e2e_s"] for r in ok]),
        "nit": int(median([x["nit"] for x in m])) if cfg["label"] == "IPOPT" else None,
        "objective_um": median([x["fun"] * 1e6 for x in m]),
        "peak_rss_mb": median([r["peak_rss_mb"] for r in ok]),
        "cpu_s": median([r["process_cpu_s"] for r in ok]),
        "load_start": median([r["loadavg_start"] for r in ok]),
        "success": all(x["success"] for x in m) and len(ok) == len(runs),
        "status": m[0]["status"],
        "nfev": int(median([x["nfev"] for x in m])),
        "warnings": " | ".join(sorted({w for x in m for w in x["warnings"]}))[:300],
        "e2e_spread_s": (max(r["e2e_s"] for r in ok) - min(r["e2e_s"] for r in ok)) if len(ok) > 1 else None,
        "e2e_runs_s": [r["e2e_s"] for r in ok],
        "process_wall_s": median([r.get("process_wall_s") for r in ok]),
        "ipopt_callbacks_s": median([r.get("ipopt_callbacks_s") for r in ok]),
        "ipopt_total_s": median([r.get("ipopt_total_s") for r in ok]),
    })
    if cfg["method"] == "dp":
        row["nodes"] = int(median([x.get("nodes", 0) for x in m]))
    if cfg["method"] == "ipopt_warm":
        row["dp_wall_s"] = median([r["dp"]["wall"] for r in ok])
        row["dp_objective_um"] = median([r["dp"]["fun"] * 1e6 for r in ok])
        row["rss_after_dp_mb"] = median([r["rss_after_dp_mb"] for r in ok])
    if cfg["method"] in ("ipopt_knot", "ipopt_default"):
        row["warm_start_s"] = median([x["timings"].get("warm_start") for x in m])
    row["source_digests"] = sorted({r.get("source_digest") for r in ok if r.get("source_digest")})
    stats = [r["ipopt_stats"] for r in ok if "ipopt_stats" in r]
    if stats:
        for key in ("t_wall_nlp_hess_l", "t_wall_nlp_jac_g", "t_wall_nlp_grad_f", "t_wall_nlp_f", "t_wall_nlp_g",
                    "t_wall_total"):
            row[key] = median([s.get(key) for s in stats])
    return row


def estimate_skipped(rows: list[dict], cfg: dict) -> str:
    """A skipped configuration's time and memory, extrapolated from the smaller M's."""
    same = [r for r in rows if r.get("options") == cfg["options"] and r.get("config") == cfg.get("config", cfg["method"])
            and r.get("M", 0) >= 100 and r.get("e2e_s")]
    if len(same) >= 2:
        same.sort(key=lambda r: r["M"])
        a, b = same[-2], same[-1]
        slope_t = math.log(b["e2e_s"] / a["e2e_s"]) / math.log(b["M"] / a["M"])
        t_est = b["e2e_s"] * cfg["M"] / b["M"]
        m_est = 150 + (b["peak_rss_mb"] - 150) * cfg["M"] / b["M"]
        return (f"skipped: the ladder (IK nodes × points) grows linearly in M, so from M = {b['M']} "
                f"({b['e2e_s']:.0f} s, {b['peak_rss_mb'] / 1024:.1f} GB) one run would take ≈ {t_est / 60:.0f} min and "
                f"≈ {m_est / 1024:.0f} GB (the measured M = {a['M']} → {b['M']} time slope is {slope_t:.2f}; "
                f"below 1 because the per-segment pair search shrinks as the bound tightens, which the ladder "
                f"cost does not)")
    if same:
        b = same[-1]
        t_est = b["e2e_s"] * cfg["M"] / b["M"]
        m_est = 150 + (b["peak_rss_mb"] - 150) * cfg["M"] / b["M"]
        return (f"skipped: linear extrapolation from M = {b['M']} gives ≈ {t_est / 60:.0f} min and "
                f"≈ {m_est / 1024:.1f} GB")
    return "skipped: DP at 0.1° on 10^4 points is 10× the 0.1° DP at M = 1000 in time and ladder memory"



# ------------------------------------------------------------------------------------------------
# Issue 20's configurations: cold vs warm code cache, 100,000 points, 2 threads vs 1.

def _repeat(cfg: dict, n: int, log, label: str, *, env_extra=None, **limits) -> list[dict]:
    """``n`` fresh children of one configuration (stops early on an error or a missing option)."""
    runs = []
    for i in range(n):
        r = run_child(cfg, env_extra=env_extra, **limits)
        runs.append(r)
        log(f"{label} run {i + 1}/{n}: " + (r.get("error") or r.get("unavailable") or
                                             f"e2e {r['e2e_s']:.3f} s, f {r['main']['fun'] * 1e6:.6f} µm, "
                                             f"{r['peak_rss_mb']:.0f} MB"))
        if "error" in r or "unavailable" in r:
            break
    return runs


def cache_section(args, limits, log, tmp_dirs: list) -> tuple[list[dict], str | None]:
    """IPOPT with the shipped file's defaults on a cold (fresh, empty) and a warm C code cache.

    Each repeat: a fresh empty ``NLPPLAN_CACHE_DIR`` → the cold process; then a second process on
    that folder (the cache the first one filled) → the warm one. Returns the rows and the last
    filled folder (reused warm by the threads and 100,000-point sections).
    """
    M = args.cache_m
    desc = ", ".join(f"{k}={v}" for k, v in file_ipopt_settings(M).items()) or "library defaults"
    cold, warm_o0, warm, filled = [], [], [], None
    # cold leaves the -O1 Hessian and Jacobian to a process of its own (run_child waits for it);
    # "warm -O0" = the same warm cache with NLPPLAN_TIER_UP=0 (issue 20's comparison: the
    # compile's penalty alone); "warm" = what the next command meets (tiered)
    states = (("cold", cold, {}), ("warm -O0", warm_o0, {"NLPPLAN_TIER_UP": "0"}), ("warm", warm, {}))
    for i in range(args.repeats):
        tmp = tempfile.mkdtemp(prefix="nlpplan_cache20_")
        tmp_dirs.append(tmp)
        for state, runs, env in states:
            r = run_child({"kind": "path", "M": M, "method": "ipopt_default"},
                          env_extra={"NLPPLAN_CACHE_DIR": tmp, **env}, **limits)
            runs.append(r)
            log(f"cache M={M} {state} {i + 1}/{args.repeats}: "
                + (r.get("error") or f"e2e {r['e2e_s']:.2f} s, process {r['process_wall_s']:.2f} s"))
        if "error" not in cold[-1]:
            filled = tmp
    rows = []
    for state, runs, _ in states:
        row = aggregate_path({"M": M, "label": "IPOPT", "options": f"file defaults ({desc}), {state} cache",
                              "method": "ipopt_default", "config": f"ipopt_default_{state.replace(' ', '_')}"}, runs)
        row["optimised_blocks"] = [bool(x.get("main", {}).get("optimised_blocks")) for x in runs if "error" not in x]
        row.update({"section": "cache", "cache": state, "file": PATH_FILES[M]})
        rows.append(row)
    return rows, filled


def fill_cache(M: int, cache: str, log, limits) -> None:
    """One untimed IPOPT solve of the shipped M-point file that fills ``cache``."""
    r = run_child({"kind": "path", "M": M, "method": "ipopt_default"}, env_extra={"NLPPLAN_CACHE_DIR": cache}, **limits)
    log(f"fill code cache for M={M}: " + (r.get("error") or f"{r['process_wall_s']:.1f} s"))


def threads_section(args, limits, log, cache: str) -> list[dict]:
    """1 vs 2 threads: IPOPT's callback time (file defaults) and the DP 1° ladder build, warm cache.

    The processes alternate (1, 2, 1, 2, ...): on a shared host a slow spell then falls on both
    thread counts alike instead of on whichever ran during it.
    """
    M = args.threads_m
    rows = []
    for measure, cfg in (("IPOPT callbacks", {"kind": "path", "M": M, "method": "ipopt_default"}),
                         ("DP 1° ladder build", {"kind": "path", "M": M, "method": "dp", "step": 1.0})):
        configs = {threads: dict(cfg, threads=threads) for threads in (1, 2)}
        runs = {1: [], 2: []}
        repeats = args.repeats
        for i in range(repeats):
            for threads, c in configs.items():
                if i >= repeats or (runs[threads] and ("error" in runs[threads][-1] or "e2e_s" not in runs[threads][-1])):
                    continue
                runs[threads] += _repeat(c, 1, log, f"threads M={M} {measure} threads={threads} ({i + 1}/{repeats})",
                                         env_extra={"NLPPLAN_CACHE_DIR": cache}, **limits)
                first = runs[threads][0]
                if (i == 0 and threads == 1 and first.get("process_wall_s", 0) > args.threads_slow_s
                        and "e2e_s" in first):
                    repeats = 1  # too slow for 3 processes per thread count within the run's budget
                    log(f"threads M={M} {measure}: {first['process_wall_s']:.0f} s per run > "
                        f"{args.threads_slow_s:.0f} s, so one process per thread count")
        for threads, c in configs.items():
            row = aggregate_path(dict(c, label="IPOPT" if measure.startswith("IPOPT") else "DP",
                                      options=f"threads={threads}", config=f"{cfg['method']}_threads"), runs[threads])
            row.update({"section": "threads", "measure": measure, "threads": threads})
            if "error" not in row and "unavailable" not in row:
                row["value_s"] = row["ipopt_callbacks_s"] if measure.startswith("IPOPT") else row["build_s"]
            rows.append(row)
    return rows


def reusable_rows(extra: dict, info: dict) -> dict:
    """§ 1 configurations an issue 20 section has already measured, keyed (M, config, γ step).

    The threads section's DP 1° with ``threads=2`` is § 1's DP 1° when 2 is the default (the process
    may use 2 CPUs); the cache section's warm run is § 1's *file defaults* row (both: a warm code
    cache, 3 processes instead of 1).
    """
    out = {}
    for r in extra.get("threads_rows") or []:
        if (r.get("measure") == "DP 1° ladder build" and r.get("threads") == 2 and info.get("cpus_allowed") == 2
                and "error" not in r and "unavailable" not in r):
            out[(r["M"], "dp", 1.0)] = dict(r, reused_from="the threads=2 runs of § 2 threads vs 1 "
                                                           "(2 = the default on this machine)")
    for r in extra.get("cache_rows") or []:
        if r.get("cache") == "warm" and "error" not in r:
            out[(r["M"], "ipopt_default", None)] = dict(r, reused_from="the warm runs of § cold vs warm code cache")
    return out


def big_knots(M: int) -> tuple[int, int]:
    """knot_every of the M-point run (the 10,000-point file's, scaled with M) and of its 10× coarser reference."""
    from .cases import file_knot_every

    k = max(1, round(file_knot_every(10000) * M / 10000))
    return k, 10 * k


def big_section(args, limits, log, cache: str) -> list[dict]:
    """The generated M-point path (default 100,000), IPOPT with the file defaults, vs its 10× coarser-knot twin."""
    M = args.big_m
    k, k_ref = big_knots(M)
    big_limits = {"max_s": args.max_big_s, "max_rss_gb": min(args.max_big_rss_gb, limits["max_rss_gb"])}
    rows = []
    for role, knots, n in (("run", k, args.big_repeats), ("reference", k_ref, 1)):
        why_not = None
        if role == "reference" and ("error" in rows[0] or "unavailable" in rows[0]):
            why_not = "not run: the main run failed"
        elif role == "reference" and rows[0].get("process_wall_s", 0) > big_limits["max_s"] / 2:
            why_not = (f"not run: the main run took {rows[0]['process_wall_s']:.0f} s "
                       f"(> {big_limits['max_s'] / 2:.0f} s, half the watchdog), to keep the run's time budget")
        if why_not:
            rows.append({"section": "big", "role": role, "M": M, "knot_every": knots, "method": "IPOPT",
                         "options": f"knot_every={knots}", "config": "ipopt_big_reference", "repeats": 0,
                         "note": why_not})
            log(f"big M={M} reference: {why_not}")
            break
        cfg = {"kind": "path", "M": M, "method": "ipopt_default", "big_knot_every": knots}
        runs = _repeat(cfg, n, log, f"big M={M} {role} knot_every={knots}",
                       env_extra={"NLPPLAN_CACHE_DIR": cache}, **big_limits)
        row = aggregate_path(dict(cfg, label="IPOPT", options=f"file defaults of {PATH_FILES[10000]}, "
                                  f"knot_every={knots}", config=f"ipopt_big_{role}"), runs)
        row.update({"section": "big", "role": role, "knot_every": knots,
                    "limits": f"killed above {big_limits['max_s']:.0f} s or {big_limits['max_rss_gb']:.0f} GB"})
        rows.append(row)
    return rows


# ------------------------------------------------------------------------------------------------

def _methods_time(summary: dict) -> float:
    """The methods' own time in one ``nlpplan solve`` (s): each method's total without the work
    it borrowed from another method of the same command (a ladder shared by the DP, the DP run
    IPOPT started from: only when IPOPT was given that solution — "dp solution given"; a DP on
    knots of IPOPT's own, as in the 1000-point file, is IPOPT's work)."""
    methods = summary.get("methods") or {}
    total = 0.0
    for name, entry in methods.items():
        t = entry.get("timings_s") or {}
        total += float(t.get("total", 0.0)) - float(t.get("shared_ladder", 0.0))
        if name == "ipopt" and str((entry.get("options") or {}).get("warm_start", "")).endswith("solution given"):
            total -= float(t.get("warm_start", 0.0))
    return total


def run_command(problem: str, extra: tuple, *, max_s: float) -> dict:
    """One ``nlpplan solve problems/<problem> ... --quiet`` as a subprocess: its wall time, peak
    memory (``os.wait4``), the methods' own time and the report stages from its summary.json."""
    exe = shutil.which("nlpplan")
    cmd = ([exe] if exe else [sys.executable, "-m", "nlpplan.cli"]) + ["solve", str(PROBLEMS / problem), *extra]
    out = tempfile.mkdtemp(prefix="nlpplan_command_")
    try:
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd + ["--out", str(Path(out) / "r"), "--quiet"], cwd=str(ROOT),
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
        deadline = t0 + max_s
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.perf_counter() > deadline:
                _kill_group(proc)
                return {"error": f"killed after {max_s:.0f} s"}
            time.sleep(0.02)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
        wait_tier_up(dict(os.environ))
        summary_path = Path(out) / "r" / "summary.json"
        if not summary_path.is_file():
            return {"error": f"exit {proc.returncode}: {err.strip().splitlines()[-1:] or ''}"}
        summary = json.loads(summary_path.read_text())
        stages = summary.get("report_timings_s") or {}
        methods = _methods_time(summary)
        return {"process_wall_s": wall, "methods_s": methods, "ratio": wall / methods if methods > 0 else None,
                # stages that ran beside the methods (on a forked child) are not part of the wait
                "report_s": sum(v for k, v in stages.items() if not k.startswith("planning_beside_")),
                "beside_s": sum(v for k, v in stages.items() if k.startswith("planning_beside_")),
                "stages": stages, "exit_code": proc.returncode,
                "peak_rss_mb": usage.ru_maxrss / 1024.0, "load_start": load, "source_digest": source_digest()}
    finally:
        shutil.rmtree(out, ignore_errors=True)


#: What every ``nlpplan solve`` process imports before and after its methods: the command, the
#: executed time law's library (TOPP-RA, as nlpplan imports it: without pyplot) and the plots'
#: (matplotlib's Agg figure).
FLOOR_IMPORTS = ("import nlpplan.cli, matplotlib.figure, matplotlib.backends.backend_agg; "
                 "from nlpplan.planning.time_law import import_toppra; import_toppra()")


def import_floor(repeats: int) -> float:
    """Median wall time of a fresh interpreter that only imports :data:`FLOOR_IMPORTS`: the part
    of every command's process time that no solver or report speed-up removes."""
    times = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", FLOOR_IMPORTS], cwd=str(ROOT), check=True)
        times.append(time.perf_counter() - t0)
    return median(times)


def command_section(args, limits, log) -> list[dict]:
    """``nlpplan solve`` as a whole process beside the solver-only rows (issue 26 item 16): the
    process's wall time against the methods' own time, warm code cache (one untimed run first)."""
    rows = []
    floor = import_floor(args.repeats)
    log(f"command: interpreter + imports alone {floor:.2f} s")
    for problem, extra in COMMANDS:
        label = "nlpplan solve problems/" + problem + ("".join(" " + a for a in extra))
        warm = run_command(problem, extra, max_s=limits["max_s"])
        log(f"command {label}: warm-up " + (warm.get("error") or f"{warm['process_wall_s']:.1f} s"))
        runs = []
        for i in range(args.repeats):
            r = run_command(problem, extra, max_s=limits["max_s"])
            runs.append(r)
            log(f"command {label} {i + 1}/{args.repeats}: " + (r.get("error") or
                f"process {r['process_wall_s']:.2f} s, methods {r['methods_s']:.2f} s, ratio {r['ratio']:.2f}"))
            if "error" in r:
                break
        ok = [r for r in runs if "error" not in r]
        M = int(problem.split("_")[-1].split(".")[0]) if problem.split("_")[-1].split(".")[0].isdigit() else 5
        row = {"section": "command", "M": M, "method": "nlpplan solve", "options": label,
               "config": "command_" + ("_".join(a.strip("-") for a in extra) or "file_methods"),
               "repeats": len(runs), "import_floor_s": floor}
        if ok:
            mid = sorted(ok, key=lambda r: r["process_wall_s"])[len(ok) // 2]
            row.update({"process_wall_s": median([r["process_wall_s"] for r in ok]),
                        "methods_s": median([r["methods_s"] for r in ok]),
                        "ratio": median([r["ratio"] for r in ok if r["ratio"] is not None]),
                        "report_s": median([r["report_s"] for r in ok]),
                        "beside_s": median([r.get("beside_s", 0.0) for r in ok]), "stages": mid["stages"],
                        "peak_rss_mb": median([r["peak_rss_mb"] for r in ok]),
                        "load_start": median([r["load_start"] for r in ok]),
                        "runs_s": [r["process_wall_s"] for r in ok], "exit_code": mid["exit_code"],
                        "source_digests": sorted({r["source_digest"] for r in ok})})
        else:
            row["error"] = runs[0]["error"] if runs else warm.get("error", "not run")
        rows.append(row)
    return rows


def cell_section(args, limits, log) -> list[dict]:
    """Issue 28: IPOPT (the file's defaults) on milling_path_1000 with a cell of a ~100k-triangle
    part and two clamps against the same file without it, alternating fresh processes on one warm
    code cache (one untimed run of each first: the cell's field and blocks compile once)."""
    cache = tempfile.mkdtemp(prefix="nlpplan_cell_cache_")
    env = {"NLPPLAN_CACHE_DIR": cache}
    try:
        for cell in (True, False):
            r = run_child({"kind": "cell", "cell": cell}, env_extra=env, **limits)
            log(f"cell={cell} warm-up: " + (r.get("error") or
                f"e2e {r['e2e_s']:.1f} s, compile {r['main']['timings'].get('compile', 0):.1f} s"))
        runs = {True: [], False: []}
        for i in range(args.repeats):
            for cell in (True, False):
                r = run_child({"kind": "cell", "cell": cell}, env_extra=env, **limits)
                runs[cell].append(r)
                log(f"cell={cell} {i + 1}/{args.repeats}: " + (r.get("error") or
                    f"e2e {r['e2e_s']:.2f} s, {r['main']['nit']} iterations, {r['main']['status']}"))
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    rows = []
    for cell in (True, False):
        ok = [r for r in runs[cell] if "error" not in r]
        row = {"section": "cell", "M": 1000, "method": "ipopt", "cell": cell, "repeats": len(runs[cell]),
               "options": "file defaults" + (" + cell (part mesh, 2 clamps)" if cell else "")}
        if ok:
            row.update({"e2e_s": median([r["e2e_s"] for r in ok]), "runs_s": [r["e2e_s"] for r in ok],
                        "nit": median([r["main"]["nit"] for r in ok]), "status": ok[0]["main"]["status"],
                        "success": all(r["main"]["success"] for r in ok),
                        "solve_s": median([r["main"]["timings"].get("solve", 0.0) for r in ok]),
                        "warm_start_s": median([r["main"]["timings"].get("warm_start", 0.0) for r in ok]),
                        "clearance_rows": ok[0].get("clearance_rows", 0),
                        "part_triangles": ok[0].get("part_triangles"),
                        "load_start": median([r.get("loadavg_start", float("nan")) for r in ok]),
                        "source_digests": sorted({r["source_digest"] for r in ok})})
        else:
            row["error"] = runs[cell][0]["error"] if runs[cell] else "not run"
        rows.append(row)
    return rows


def cell_screen_section(args, limits, log) -> list[dict]:
    """Issue 28's screen targets: the 1000-point 1° ladder and the re-check of a 10,000-point
    plan, each with and without the cell of section ``cell`` (fresh processes, medians)."""
    rows = []
    for case in ("ladder", "recheck"):
        runs = []
        for i in range(args.repeats):
            r = run_child({"kind": "cell_screen", "case": case}, **limits)
            runs.append(r)
            log(f"cell screen {case} {i + 1}/{args.repeats}: " + (r.get("error") or
                f"with {r['with_s']:.2f} s, without {r['without_s']:.2f} s, scene {r['scene_s']:.2f} s"))
        ok = [r for r in runs if "error" not in r]
        row = {"section": "cell_screen", "case": case, "M": 1000 if case == "ladder" else 10000,
               "repeats": len(runs)}
        if ok:
            row.update({k: median([r[k] for r in ok]) for k in ("with_s", "without_s", "scene_s")})
            row.update({"runs_with_s": [r["with_s"] for r in ok], "part_triangles": ok[0]["part_triangles"],
                        "load_start": median([r.get("loadavg_start", float("nan")) for r in ok]),
                        "source_digests": sorted({r["source_digest"] for r in ok})})
            row.update({k: ok[0][k] for k in ("nodes", "nodes_cell", "samples", "feasible") if k in ok[0]})
        else:
            row["error"] = runs[0]["error"] if runs else "not run"
        rows.append(row)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="nlpplan benchmarks (see bench/run.py)")
    ap.add_argument("--quick", action="store_true", help="M <= 100 only")
    ap.add_argument("--repeats", type=int, default=3, help="repeats per configuration (median); slow ones run once")
    ap.add_argument("--dwell-inner", type=int, default=11, help="timed dwell-point solves per process (>= 5)")
    ap.add_argument("--core-n", type=int, default=1_000_000, help="configurations for the core benchmark")
    ap.add_argument("--out", default=str(ROOT / "results"), help="folder for the result files")
    ap.add_argument("--max-child-s", type=float, default=900.0, help="kill a configuration after this long")
    ap.add_argument("--max-rss-gb", type=float, default=16.0, help="kill a configuration above this RSS")
    ap.add_argument("--only", default="",
                    help="comma list of sections: " + ",".join(SECTIONS) + " (default all)")
    ap.add_argument("--ms", default="", help="comma list of path sizes M instead of the default set")
    ap.add_argument("--skip-dp01", action="store_true", help="skip DP at 0.1° (the slowest rows)")
    ap.add_argument("--no-codegen", action="store_true",
                    help="skip the IPOPT codegen=True rows (run only where the library has that option)")
    ap.add_argument("--raw", default=str(Path(__file__).resolve().parent / "last_run.json"),
                    help="where the raw numbers of the run are saved (default bench/last_run.json)")
    ap.add_argument("--report-only", action="store_true", help="only re-render the reports from --raw")
    ap.add_argument("--compare", default="", help="raw JSON of an earlier run: add a before/after table")
    ap.add_argument("--spot-check", default="",
                    help="raw JSON of a partial re-run (e.g. after library edits): add a comparison table")
    ap.add_argument("--cache-m", type=int, default=10000, choices=sorted(m for m in PATH_FILES if m >= 1000),
                    help="section cache: the shipped M-point file solved on a cold and a warm code cache")
    ap.add_argument("--threads-m", type=int, default=10000, choices=sorted(m for m in PATH_FILES if m >= 1000),
                    help="section threads: path size for 1 vs 2 threads")
    ap.add_argument("--threads-slow-s", type=float, default=40.0,
                    help="section threads: one process per thread count when a run takes longer than this")
    ap.add_argument("--big-m", type=int, default=100_000, help="section big: points of the generated path")
    ap.add_argument("--big-repeats", type=int, default=1, help="section big: processes of the main run (median)")
    ap.add_argument("--max-big-s", type=float, default=240.0, help="section big: kill a run after this long")
    ap.add_argument("--max-big-rss-gb", type=float, default=9.0, help="section big: kill a run above this RSS")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child_main(args.child)
        return 0
    sections = set(filter(None, args.only.split(","))) or set(SECTIONS)
    if sections - set(SECTIONS):
        ap.error(f"--only: unknown section(s) {', '.join(sorted(sections - set(SECTIONS)))}; "
                 f"choose from {','.join(SECTIONS)}")
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    if args.report_only:  # re-render the reports from the raw numbers of the last run
        raw = json.loads(Path(args.raw).read_text())
        saved = argparse.Namespace(**raw["args"])
        saved.compare = args.compare
        saved.spot_check = args.spot_check
        write_results(out_dir, raw["info"], saved, raw["path_rows"], raw["dwell_rows"], raw["build_rows"],
                      raw["core_rows"], raw["total_s"], extra=issue20_rows(raw))
        return 0
    started = time.perf_counter()
    info = machine_info()
    info["source_digest_start"] = source_digest()
    log = lambda msg: print(f"[{time.perf_counter() - started:7.1f} s] {msg}", file=sys.stderr, flush=True)  # noqa: E731
    log(f"machine: {info['cpu']}, nproc {info['nproc']}, {info['mem_gb']:.1f} GB")
    limits = {"max_s": args.max_child_s, "max_rss_gb": args.max_rss_gb}
    has_codegen = info.get("ipopt_codegen", False)
    Ms = [5, 100] if args.quick else [5, 100, 1000, 10000]
    if args.ms:
        Ms = [int(m) for m in args.ms.split(",")]

    # warm-up: fills the on-disk C cache so that no timed configuration compiles.
    log("warm-up child (fills the C code cache)")
    run_child({"kind": "build", "problem": "milling_path.toml"}, **limits)
    run_child({"kind": "build", "problem": "bonnet_point.toml"}, **limits)

    path_rows, dwell_rows, build_rows, core_rows = [], [], [], []
    extra = {key: None for key in ISSUE20_KEYS}  # None: section not run ("not measured")
    section_s = {}
    if args.quick and not args.only:  # --quick: M <= 100 only, so none of issue 20's dense sections
        sections -= {"cache", "threads", "big"}
    t_section = time.perf_counter()
    if "build" in sections:
        for prob in ("milling_path.toml", "bonnet_point.toml"):
            tmp = tempfile.mkdtemp(prefix="nlpplan_cold_cache_")
            try:
                for state in ("cold", "warm"):
                    r = run_child({"kind": "build", "problem": prob}, env_extra={"NLPPLAN_CACHE_DIR": tmp}, **limits)
                    r.update({"section": "build", "problem": prob, "cache": state})
                    build_rows.append(r)
                    log(f"build {prob} {state}: compile {r.get('compile_s', float('nan')):.3f} s")
            finally:
                shutil.rmtree(tmp, ignore_errors=True)

        section_s["build"] = time.perf_counter() - t_section

    tmp_dirs: list[str] = []
    warm_cache, filled = None, set()
    try:
        if "cache" in sections:
            t_section = time.perf_counter()
            extra["cache_rows"], warm_cache = cache_section(args, limits, log, tmp_dirs)
            if warm_cache is not None:
                filled.add(args.cache_m)
            section_s["cache"] = time.perf_counter() - t_section
        for name, fn in (("threads", threads_section), ("big", big_section)):
            if name not in sections:
                continue
            t_section = time.perf_counter()
            if warm_cache is None:
                warm_cache = tempfile.mkdtemp(prefix="nlpplan_cache20_")
                tmp_dirs.append(warm_cache)
            fill_m = args.threads_m if name == "threads" else args.cache_m
            if fill_m not in filled:  # a folder the shipped file's solve has filled (untimed)
                fill_cache(fill_m, warm_cache, log, limits)
                filled.add(fill_m)
            extra[f"{name}_rows"] = fn(args, limits, log, warm_cache)
            section_s[name] = time.perf_counter() - t_section
    finally:
        for tmp in tmp_dirs:
            shutil.rmtree(tmp, ignore_errors=True)

    if "command" in sections:
        t_section = time.perf_counter()
        extra["command_rows"] = command_section(args, limits, log)
        section_s["command"] = time.perf_counter() - t_section

    if "cell" in sections:
        t_section = time.perf_counter()
        extra["cell_rows"] = cell_section(args, limits, log)
        section_s["cell"] = time.perf_counter() - t_section

    if "cell_screen" in sections:
        t_section = time.perf_counter()
        extra["cell_screen_rows"] = cell_screen_section(args, limits, log)
        section_s["cell_screen"] = time.perf_counter() - t_section

    reuse = reusable_rows(extra, info)
    t_section = time.perf_counter()
    if "path" in sections:
        codegen = has_codegen and not args.no_codegen
        codegen_cache = tempfile.mkdtemp(prefix="nlpplan_nlp_cache_") if codegen else None
        compiled_m = set()
        for cfg in path_configs(Ms, args.repeats, skip_dp01_m5=False, codegen=codegen):
            if args.skip_dp01 and cfg["method"] == "dp" and cfg["step"] == 0.1:
                continue
            key = (cfg["M"], cfg.get("config", cfg["method"]), cfg.get("step"))
            if key in reuse:  # the same configuration already measured (3 processes) by an issue 20 section
                path_rows.append(dict(reuse[key], section="path", method=cfg["label"], options=cfg["options"],
                                      config=cfg.get("config", cfg["method"])))
                log(f"M={cfg['M']} {cfg['label']} {cfg['options']}: {reuse[key]['reused_from']}")
                continue
            env_extra = None
            if cfg.get("codegen") and codegen_cache:
                env_extra = {"NLPPLAN_CACHE_DIR": codegen_cache}
                if cfg["M"] not in compiled_m:  # cold compile of this M's NLP, reported in the build table
                    compiled_m.add(cfg["M"])
                    r = run_child({"kind": "path", "M": cfg["M"], "method": "nlp_compile"}, env_extra=env_extra,
                                  **limits)
                    r.update({"section": "build", "problem": f"milling path M={cfg['M']}",
                              "cache": "cold NLP codegen (ipopt codegen=True)"})
                    build_rows.append(r)
                    log(f"M={cfg['M']} NLP codegen cold compile: "
                        + (r["error"] if "error" in r else
                           f"compile {r['main']['timings'].get('compile', float('nan')):.1f} s, "
                           f"build {r['main']['timings'].get('build', 0):.1f} s"))
            if cfg.get("skip"):
                row = {"section": "path", "M": cfg["M"], "method": cfg["label"], "options": cfg["options"],
                       "config": cfg.get("config", cfg["method"]), "repeats": 0,
                       "note": estimate_skipped(path_rows, cfg)}
                path_rows.append(row)
                log(f"M={cfg['M']} {cfg['label']} {cfg['options']}: {row['note']}")
                continue
            runs = []
            for i in range(cfg["repeats"]):
                r = run_child(cfg, env_extra=env_extra, **limits)
                runs.append(r)
                log(f"M={cfg['M']} {cfg['label']} {cfg['options']} run {i + 1}/{cfg['repeats']}: "
                    + (r["error"] if "error" in r else
                       f"e2e {r['e2e_s']:.3f} s, f {r['main']['fun'] * 1e6:.6f} µm, {r['peak_rss_mb']:.0f} MB"))
                if "error" in r:
                    break
            path_rows.append(aggregate_path(cfg, runs))
        if codegen_cache:
            shutil.rmtree(codegen_cache, ignore_errors=True)

    section_s["path"] = time.perf_counter() - t_section
    t_section = time.perf_counter()
    if "dwell" in sections:
        for method in ("ipopt", "pso", "grid"):
            runs = [run_child({"kind": "dwell", "method": method, "inner": max(5, args.dwell_inner),
                               "polish": method == "grid" and i == 0}, **limits) for i in range(args.repeats)]
            ok = [r for r in runs if "error" not in r]
            row = {"section": "dwell", "M": 1, "method": method, "repeats": len(runs),
                   "inner": max(5, args.dwell_inner)}
            if ok:
                walls = [w for r in ok for w in r["walls"]]
                row.update({"wall_median_s": statistics.median(walls), "wall_min_s": min(walls),
                            "first_solve_s": median([r["first_s"] for r in ok]),
                            "objective": ok[0]["fun"], "alpha_deg": ok[0]["alpha_deg"],
                            "nfev": ok[0]["nfev"], "point_evals": ok[0]["point_evals"],
                            "angle_evals": ok[0]["angle_evals"], "success": all(r["success"] for r in ok),
                            "peak_rss_mb": median([r["peak_rss_mb"] for r in ok]),
                            "load_start": median([r["loadavg_start"] for r in ok]),
                            "source_digests": sorted({r.get("source_digest") for r in ok if r.get("source_digest")}),
                            "build_s": median([r["timings"].get("build") for r in ok]),
                            "solve_s": median([r["timings"].get("solve") for r in ok]),
                            "compile_s": median([r["timings"].get("compile") for r in ok]),
                            "first_compile_s": median([r.get("first_timings", {}).get("compile") for r in ok])})
                for key in ("coarse_nodes", "ipopt_f_calls", "ipopt_grad_f_calls", "ipopt_jac_g_calls",
                            "ipopt_hess_calls", "starts"):
                    if key in ok[0]:
                        row[key] = ok[0][key]
                for key in ("coarse_grid_s", "nlpsol_build_s", "ipopt_t_wall"):
                    if key in ok[0]:
                        row[key] = median([r[key] for r in ok])
                polished = [r["polish"] for r in ok if "polish" in r]
                if polished:
                    row["polish"] = polished[0]
            else:
                row["error"] = runs[0]["error"]
            dwell_rows.append(row)
            log(f"dwell {method}: {row.get('wall_median_s', float('nan')) * 1e3:.2f} ms median")

    section_s["dwell"] = time.perf_counter() - t_section
    t_section = time.perf_counter()
    if "core" in sections:
        for jit in ("1", "0"):
            runs = [run_child({"kind": "core", "N": args.core_n}, env_extra={"NLPPLAN_JIT": jit}, **limits)
                    for _ in range(args.repeats)]
            ok = [r for r in runs if "error" not in r]
            row = {"mode": "compiled C (JIT)" if jit == "1" else "CasADi VM (NLPPLAN_JIT=0)", "jit": jit,
                   "N": args.core_n, "repeats": len(runs)}
            if ok:
                for key in ("us_per_config", "cpu_us_per_config", "raw_call_us", "to_dm_us", "from_dm_us",
                            "raw_thread2_wall_us", "wall_s", "warmup_s", "peak_rss_mb"):
                    vals = [r.get(key) for r in ok if r.get(key) is not None]
                    row[key] = median(vals) if vals else None
                row["n_instructions_sx"] = ok[0]["n_instructions_sx"]
                row["function_class"] = ok[0]["function_class"]
                row["finite_fraction"] = ok[0]["finite_fraction"]
                row["spread_us"] = max(r["us_per_config"] for r in ok) - min(r["us_per_config"] for r in ok)
                row["source_digests"] = sorted({r.get("source_digest") for r in ok if r.get("source_digest")})
            else:
                row["error"] = runs[0]["error"]
            core_rows.append(row)
            log(f"core {row['mode']}: {row.get('us_per_config', float('nan')):.3f} µs/config")

    section_s["core"] = time.perf_counter() - t_section
    total = time.perf_counter() - started
    info["section_s"] = {k: v for k, v in section_s.items() if k in sections}
    info["source_digest_end"] = source_digest()
    info["loadavg_end"] = os.getloadavg()
    all_runs = path_rows + dwell_rows + build_rows + [r for rows in extra.values() if rows for r in rows]
    info["child_loads"] = [r.get("load_start") for r in all_runs if r.get("load_start") is not None]
    raw = {"info": info, "args": vars(args), "path_rows": path_rows, "dwell_rows": dwell_rows,
           "build_rows": build_rows, "core_rows": core_rows, "total_s": total, **extra}
    Path(args.raw).write_text(json.dumps(raw, indent=1, default=str))
    write_results(out_dir, info, args, path_rows, dwell_rows, build_rows, core_rows, total, extra=extra)
    log(f"done in {total / 60:.1f} min; wrote {out_dir}/benchmarks*.md/.csv")
    return 0


# ================================================================================================
# Reports
