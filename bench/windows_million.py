"""A million CL points (issue 30): `nlpplan solve --method ipopt --quiet` as fresh child processes on
generated paths of 100,000, 200,000 and 1,000,000 points, IPOPT in windows.

    python bench/windows_million.py                      # 100k, 200k, 1M; JSON to bench/windows_million.json
    python bench/windows_million.py --points 20000 40000 --out /tmp/x.json
    python bench/windows_million.py --render bench/windows_million.json   # the benchmarks.md section
                                    # (with bench/windows_dask_killed*.json: the killed-worker runs)

Each path is ``problems/milling_path_10000.toml`` with ``points`` raised, ``knot_every`` scaled
with M (the same 100 knots, as the 100,000-point bench of issue 20) and ``[methods.ipopt]
window_points`` (default 2000), written into a temporary folder. Peak memory is the child's
``ru_maxrss`` (``os.wait4``): the whole command, report included. Targets: 1M peak ≤ 8 GB and
≤ 12 × the 100,000-point time of the same run; 200k / 100k peak < 1.3.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BASE = ROOT / "problems" / "milling_path_10000.toml"


def problem_text(M: int, window: int) -> str:
    text = BASE.read_text(encoding="utf-8")
    text, n1 = re.subn(r"(?m)^points = 10000\b.*$", f"points = {M}", text)
    text, n2 = re.subn(r"(?m)^knot_every = 100$", f"knot_every = {max(1, M // 100)}\nwindow_points = {window}", text)
    text, n3 = re.subn(r'(?m)^name = "milling_path_10000"', f'name = "milling_path_{M}"', text)
    if (n1, n2, n3) != (1, 1, 1):
        raise SystemExit(f"{BASE}: the keys this bench rewrites are not where it expects them")
    return text


def _tree(pid: int) -> list[int]:
    """``pid`` and its descendants (the command forks its report's planning beside the solve)."""
    out = [pid]
    try:
        for task in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{task}/children") as fh:
                for child in fh.read().split():
                    out += _tree(int(child))
    except OSError:
        pass
    return out


def tree_memory_mb(pid: int) -> tuple[float, float, int]:
    """(summed RSS, summed PSS, processes) of ``pid``'s process tree now, MB. PSS shares a
    copy-on-write page between the processes that map it: the tree's real footprint."""
    rss = pss = 0
    n = 0
    for p in _tree(pid):
        try:
            with open(f"/proc/{p}/smaps_rollup") as fh:
                for line in fh:
                    if line.startswith("Rss:"):
                        rss += int(line.split()[1])
                    elif line.startswith("Pss:"):
                        pss += int(line.split()[1])
            n += 1
        except OSError:
            pass
    return rss / 1024.0, pss / 1024.0, n


#: The solve alone (load + IPOPT in windows, no report): what issue 30's "< 1.3x" is about.
SOLVE_CHILD = r"""
import json, sys, time
import nlpplan
from nlpplan.planning.solvers import solve
t = time.perf_counter()
problem = nlpplan.load_problem(sys.argv[1])
sol = solve(problem, "ipopt")
print(json.dumps({"status": sol.status, "success": bool(sol.success), "fun_um": sol.fun * 1e6,
                  "message": sol.message, "timings_s": sol.timings, "e2e_s": time.perf_counter() - t}))
"""


def run(M: int, window: int, max_s: float, solve_only: bool = False) -> dict:
    tmp = Path(tempfile.mkdtemp(prefix=f"nlpplan_million_{M}_"))
    try:
        path = tmp / f"milling_path_{M}.toml"
        path.write_text(problem_text(M, window), encoding="utf-8")
        exe = shutil.which("nlpplan")
        cmd = ([sys.executable, "-c", SOLVE_CHILD, str(path)] if solve_only else
               ([exe] if exe else [sys.executable, "-m", "nlpplan.cli"]) + [
                   "solve", str(path), "--method", "ipopt", "--quiet", "--out", str(tmp / "r")])
        load = os.getloadavg()
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, cwd=str(tmp), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                start_new_session=True)
        tree = {"pss_mb": 0.0, "rss_mb": 0.0, "processes": 1}
        next_sample = 0.0
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.perf_counter() >= next_sample:   # the tree's footprint, every 0.5 s
                rss, pss, n = tree_memory_mb(proc.pid)
                tree = {"pss_mb": max(tree["pss_mb"], pss), "rss_mb": max(tree["rss_mb"], rss),
                        "processes": max(tree["processes"], n)}
                next_sample = time.perf_counter() + 0.5
            if time.perf_counter() - t0 > max_s:
                os.killpg(proc.pid, 9)
                os.wait4(proc.pid, 0)
                return {"M": M, "error": f"killed after {max_s:.0f} s"}
            time.sleep(0.05)
        wall = time.perf_counter() - t0
        code = os.waitstatus_to_exitcode(status)
        out = {"M": M, "kind": "solve" if solve_only else "command", "window_points": window,
               "command": "load_problem + solve(P, 'ipopt')" if solve_only else " ".join(["nlpplan"] + cmd[1:]),
               "exit_code": code,
               "wall_s": wall, "peak_rss_mb": usage.ru_maxrss / 1024.0, "tree_peak": tree, "load_start": load,
               "load_end": os.getloadavg()}
        if solve_only:
            text = proc.stdout.read().decode(errors="replace").strip().splitlines()
            if code != 0 or not text:
                out["error"] = proc.stderr.read().decode(errors="replace")[-2000:]
            else:
                out.update(json.loads(text[-1]))
            return out
        summary = tmp / "r" / "summary.json"
        if not summary.is_file():
            out["error"] = proc.stderr.read().decode(errors="replace")[-2000:]
            return out
        s = json.loads(summary.read_text())
        ip = s["methods"]["ipopt"]
        out.update({"status": ip.get("status"), "success": ip.get("success"), "fun_um": (ip.get("objective") or {}).get("value"),
                    "message": ip.get("message"), "timings_s": ip.get("timings_s"),
                    "report_timings_s": s.get("report_timings_s"),
                    "csv_bytes": sum(f.stat().st_size for f in (tmp / "r").glob("*.csv")),
                    "csv_rows": sum(1 for _ in open(tmp / "r" / "ipopt.csv")) - 1})
        return out
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def source_commit() -> dict:
    """``{"source_commit", "note"}``: the checkout's commit, and whether nlpplan/ differed from it."""
    def git(*a):
        return subprocess.run(["git", "-C", str(ROOT), *a], capture_output=True, text=True).stdout.strip()
    head = git("rev-parse", "--short", "HEAD")
    if not head:
        return {}
    dirty = bool(git("status", "--porcelain", "--", "nlpplan"))
    return {"source_commit": head + ("+changes" if dirty else ""),
            "note": "nlpplan/ had uncommitted changes at the start" if dirty
            else "nlpplan/ as committed at the start of the run"}


def render(data: dict) -> str:
    rows = {r["M"]: r for r in data["runs"] if r.get("kind", "command") == "command"}
    solves = {r["M"]: r for r in data["runs"] if r.get("kind") == "solve"}
    lines = ["## A million CL points (issue 30)", "",
             f"`python bench/windows_million.py` ({data['date']}, {data['host']}): `nlpplan solve P --method ipopt "
             f"--quiet` as a fresh child process on generated copies of `problems/milling_path_10000.toml` "
             f"(`points` raised, `knot_every` = M/100, `[methods.ipopt] window_points = "
             f"{data['window_points']}`), the whole command (solve, re-check, report, CSVs, plots); peak = "
             f"the child's `ru_maxrss`. One run per size (a million points take too long to repeat); the "
             f"machine is shared (2 cores, other jobs running: the load is in the table), so times are "
             f"indicative, memory much less so.", "",
             "| points | windows | process (s) | IPOPT solve (s) | re-check (s) | report (s) | peak mem (GB) | "
             "tree peak PSS (GB) | objective (µm) | status | load start→end |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for M in sorted(rows):
        r = rows[M]
        if "error" in r:
            lines.append(f"| {M:,} | | | | | | | | {r['error'][:80]} | |")
            continue
        t = r.get("timings_s") or {}
        rep = sum((r.get("report_timings_s") or {}).values())
        n_win = re.search(r"in (\d+) windows", r.get("message") or "")
        tree = r.get("tree_peak") or {}
        pss = f"{tree['pss_mb'] / 1024:.2f} ({tree['processes']} proc.)" if tree.get("pss_mb") else "–"
        lines.append(f"| {M:,} | {n_win.group(1) if n_win else '1'} | {r['wall_s']:.0f} | {t.get('solve', 0):.0f} | "
                     f"{t.get('check', 0):.0f} | {rep:.0f} | {r['peak_rss_mb'] / 1024:.2f} | {pss} | {r['fun_um']:.6f} | "
                     f"{r['status']} | {r['load_start'][0]:.1f}→{r['load_end'][0]:.1f} |")
    lines.append("")
    if 100000 in rows and "error" not in rows[100000]:
        a = rows[100000]
        if 200000 in rows and "error" not in rows[200000]:
            q = rows[200000]["peak_rss_mb"] / a["peak_rss_mb"]
            lines.append(f"* 200,000 / 100,000 points, the whole command's peak memory: {q:.2f}× (the report's "
                         f"planning keeps ~4 kB a point: the time laws, the conventional reference, the "
                         f"deflection comparison; the issue's < 1.3× is the windowed solve's, below).")
        if 1000000 in rows and "error" not in rows[1000000]:
            b = rows[1000000]
            tq = b["wall_s"] / a["wall_s"]
            gb = b["peak_rss_mb"] / 1024
            lines.append(f"* 1,000,000 points: peak **{gb:.2f} GB** (target ≤ 8 GB: {'met' if gb <= 8 else 'not met'}); "
                         f"time **{tq:.1f}×** the 100,000-point run (target ≤ 12×: {'met' if tq <= 12 else 'not met'}); "
                         f"its CSVs complete ({b['csv_rows']:,} rows in ipopt.csv, {b['csv_bytes'] / 2**20:.0f} MB of CSV)"
                         + ("." if b.get("date") == a.get("date") else
                            f" — the 1,000,000-point row is from an earlier run ({b.get('date')}) on earlier code, "
                            f"so this ratio mixes two runs."))
    notes = [f"{r['M']:,} points: {r['tree_peak']['note']}" for r in rows.values() if (r.get("tree_peak") or {}).get("note")]
    if data.get("source_commit"):
        notes.append(f"The children ran commit {data['source_commit']} ({data.get('note', '')}).")
    notes += list(data.get("notes", []))
    lines += [f"* {n}" for n in notes]
    for killed in sorted(Path(__file__).parent.glob("windows_dask_killed*.json")):
        k = json.loads(killed.read_text())
        kill = (k.get("killed") or [{}])[0]
        lines += ["", f"External Dask cluster with a worker killed (`python bench/windows_dask_killed.py --points "
                  f"{k['points']}`, {k['date']}): a `dask scheduler` and two `dask worker` processes (one thread, no "
                  f"nanny) started by the bench; {k['points']:,} points in {k['windows']} windows; the worker holding "
                  f"a window was killed (SIGKILL, exit {k.get('victim_exit')}) after {kill.get('done')}/{kill.get('total')} "
                  f"windows; the run completed ({'success' if k['success'] else 'failed'}) in {k['dask_s']:.0f} s "
                  f"(serial {k['serial_s']:.0f} s), plan bit for bit the serial windowed plan: "
                  f"**{'yes' if k['bit_for_bit'] else 'no'}** (max |Δq| {k['max_abs_dq_rad']:.1e} rad)."]
    if solves:
        lines += ["", "The windowed solve alone (a child process: `load_problem` + `solve(P, \"ipopt\")`, no report):", "",
                  "| points | process (s) | warm start (s) | IPOPT solve (s) | re-check (s) | peak mem (GB) | status |",
                  "|---|---|---|---|---|---|---|"]
        for M in sorted(solves):
            r = solves[M]
            if "error" in r:
                lines.append(f"| {M:,} | | | | | | {r['error'][-80:]} |")
                continue
            t = r.get("timings_s") or {}
            lines.append(f"| {M:,} | {r['wall_s']:.0f} | {t.get('warm_start', 0):.1f} | {t.get('solve', 0):.0f} | "
                         f"{t.get('check', 0):.1f} | {r['peak_rss_mb'] / 1024:.2f} | {r['status']} |")
        if 100000 in solves and 200000 in solves and not ({"error"} & (set(solves[100000]) | set(solves[200000]))):
            q = solves[200000]["peak_rss_mb"] / solves[100000]["peak_rss_mb"]
            lines += ["", f"* The solve alone, 200,000 / 100,000 points peak memory: **{q:.2f}×** (target < 1.3: "
                      f"{'met' if q < 1.3 else 'not met'})."]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, nargs="+", default=[100000, 200000, 1000000])
    ap.add_argument("--window", type=int, default=2000)
    ap.add_argument("--max-s", type=float, default=3600.0)
    ap.add_argument("--out", default=str(ROOT / "bench" / "windows_million.json"))
    ap.add_argument("--render", metavar="JSON")
    ap.add_argument("--solve-only", type=int, nargs="*", default=[100000, 200000],
                    help="points of the paths also run as the solve alone (no report)")
    ap.add_argument("--merge", action="store_true",
                    help="keep the runs already in --out that this run does not repeat (each keeps its own date)")
    args = ap.parse_args()
    if args.render:
        print(render(json.loads(Path(args.render).read_text())))
        return
    data = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "host": platform.processor() or platform.machine(),
            "window_points": args.window, "runs": [], **source_commit()}
    todo = [(m, True) for m in args.solve_only] + [(m, False) for m in args.points]
    kept = []
    if args.merge and Path(args.out).exists():
        old = json.loads(Path(args.out).read_text())
        repeated = {(m, "solve" if only else "command") for m, only in todo}
        kept = [dict(r, date=r.get("date", old["date"])) for r in old["runs"] if (r["M"], r.get("kind")) not in repeated]
        data["notes"] = [f"{r['M']:,} points ({r.get('kind')}): the row of an earlier run ({r['date']}), not repeated here."
                         for r in kept]
        data["runs"] = kept
    for M, solve_only in todo:
        r = run(M, args.window, args.max_s, solve_only)
        data["runs"].append(r)
        print(json.dumps({k: r.get(k) for k in ("M", "kind", "wall_s", "peak_rss_mb", "status", "error")}), flush=True)
        Path(args.out).write_text(json.dumps(data, indent=1))
    print(render(data))


if __name__ == "__main__":
    main()
