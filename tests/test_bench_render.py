"""bench/: the report logic on synthetic raw records (no solving, no child processes).

Issue 20's targets table (met / missed / not measured, with the exact limits), the source-digest
check over every row, the "not measured" sections of a raw file without them, and the re-render
of the committed raw file of the last full run.
"""

from __future__ import annotations

import argparse
import json
import sys

from pathlib import Path

import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # `bench` is a package of the checkout, not of the installed library

from bench import render, runner  # noqa: E402
from bench.cases import big_path_text, file_knot_every  # noqa: E402

DIGEST = "abcdef0123456789"


def info(**kw):
    d = {"cpu": "test CPU", "nproc": "2", "mem_gb": 8.0, "kernel": "6", "python": "3.11", "casadi": "3.8",
         "numpy": "2", "scipy": "1", "cc": "cc 12", "loadavg": [0.5, 0.5, 0.5], "cpus_allowed": 2,
         "source_digest_start": DIGEST, "source_digest_end": DIGEST}
    d.update(kw)
    return d


def args(**kw):
    d = {"quick": False, "repeats": 3, "core_n": 1000, "dwell_inner": 11, "compare": "", "spot_check": ""}
    d.update(kw)
    return argparse.Namespace(**d)


def path_row(M=10000, e2e=18.0, objective=render.DP_10000_REFERENCE_UM, digest=DIGEST, **kw):
    r = {"section": "path", "M": M, "method": "DP", "options": "γ step 1°", "config": "dp", "repeats": 3,
         "load_s": 0.1, "build_s": e2e / 2, "solve_s": e2e / 2 - 0.1, "e2e_s": e2e, "nit": None,
         "objective_um": objective, "peak_rss_mb": 900.0, "success": True, "nfev": 1000, "nodes": 1000,
         "source_digests": [digest]}
    r.update(kw)
    return r


def dwell_row(first=0.09, digest=DIGEST):
    return {"section": "dwell", "M": 1, "method": "ipopt", "repeats": 3, "inner": 11, "wall_median_s": 0.02,
            "wall_min_s": 0.018, "first_solve_s": first, "objective": 1e-7, "alpha_deg": 10.0, "nfev": 100,
            "point_evals": 100, "angle_evals": 36, "success": True, "peak_rss_mb": 150.0,
            "source_digests": [digest]}


def solve_row(e2e, objective=100.0, digest=DIGEST, **kw):
    r = {"M": 10000, "method": "IPOPT", "options": "file defaults", "config": "ipopt_default", "repeats": 3,
         "e2e_s": e2e, "compile_s": None, "build_s": 0.5, "solve_s": 1.0, "warm_start_s": 1.0, "nit": 5,
         "objective_um": objective, "peak_rss_mb": 500.0, "success": True, "e2e_runs_s": [e2e] * 3,
         "process_wall_s": e2e + 1, "source_digests": [digest]}
    r.update(kw)
    return r


def extra_rows(cold=5.0, warm=4.0, big_s=50.0, big_gb=5.0, big_rel=1e-7, t1=3.2, t2=2.0, digest=DIGEST):
    cache = [dict(solve_row(cold, digest=digest), section="cache", cache="cold", file="milling_path_10000.toml"),
             dict(solve_row(warm, digest=digest), section="cache", cache="warm", file="milling_path_10000.toml")]
    threads = []
    for measure in ("IPOPT callbacks", "DP 1° ladder build"):
        for n, value in ((1, t1), (2, t2)):
            threads.append(dict(solve_row(10.0, digest=digest), section="threads", measure=measure, threads=n,
                                value_s=value))
    big = [dict(solve_row(big_s, objective=1000.0 * (1 + big_rel), digest=digest), M=100_000, section="big",
                role="run", knot_every=1000, peak_rss_mb=big_gb * 1024, repeats=1),
           dict(solve_row(80.0, objective=1000.0, digest=digest), M=100_000, section="big", role="reference",
                knot_every=10000, repeats=1)]
    return {"cache_rows": cache, "threads_rows": threads, "big_rows": big}


def verdicts(targets):
    return [t["met"] for t in targets]


def test_targets_met_at_the_limits():
    # every value exactly at its limit (binary-exact: 6/4 = 1.5, 3.2/2 = 1.6, 6 GB = 6144 MB) counts as met
    t = render.issue20_targets([path_row(e2e=20.0)], [dwell_row(first=0.1)],
                               extra_rows(cold=6.0, warm=4.0, big_s=60.0, big_gb=6.0, big_rel=1e-6 * 0.999,
                                          t1=3.2, t2=2.0))
    assert len(t) == 10
    assert verdicts(t) == [True] * 10, [(x["target"], x["measured"]) for x in t if not x["met"]]
    assert "1.50×" in t[0]["measured"] and "1.60×" in t[7]["measured"]


@pytest.mark.parametrize("case, index", [
    ({"cold": 6.01, "warm": 4.0}, 0),        # cold/warm just above 1.5
    ({"cold": 4.5, "warm": 4.02}, 1),        # warm above 4 s (ratio 1.12 still fine)
    ({"big_s": 60.5}, 2),
    ({"big_gb": 6.01}, 3),
    ({"big_rel": 2e-6}, 4),
    ({"t1": 3.1, "t2": 2.0}, 7),             # 1.55× < 1.6× (both threads measures share t1/t2)
])
def test_each_target_missed_alone(case, index):
    t = render.issue20_targets([path_row()], [dwell_row()], extra_rows(**case))
    missed = [i for i, x in enumerate(t) if x["met"] is False]
    expected = [index, 8] if index == 7 else [index]
    assert missed == expected, [(x["target"], x["measured"]) for x in t]


def test_dp_and_dwell_targets_missed():
    # 1e-11 relative objective change (the target is 1e-12), 20.5 s, 101 ms
    t = render.issue20_targets([path_row(e2e=20.5, objective=render.DP_10000_REFERENCE_UM * (1 + 1e-11))],
                               [dwell_row(first=0.101)], extra_rows())
    by = {x["target"]: x["met"] for x in t}
    assert by["full 1° DP on 10,000 points ≤ 20 s (70.8 s before)"] is False
    assert by["… same objective as before to 1e-12 relative"] is False
    assert by["dwell point: first solve in a fresh process ≤ 100 ms (223 ms before)"] is False
    assert sum(v is False for v in by.values()) == 3


def test_missing_sections_and_missing_option_say_so(tmp_path):
    # a raw file of an earlier run: no issue 20 sections at all
    t = render.issue20_targets([], [], runner.issue20_rows({"path_rows": []}))
    assert all(x["met"] is None and x["measured"] == render.NOT_MEASURED for x in t)
    for text in (render.cache_section_text(None), render.threads_section_text({}, info()),
                 render.big_section_text({"big_rows": None})):
        assert any("Not measured" in line for line in text)
    # the threads option not in the library yet: the rows say so, the targets are not judged
    extra = extra_rows()
    extra["threads_rows"] = [{"section": "threads", "measure": m, "threads": n, "M": 10000, "repeats": 1,
                              "unavailable": "option not available: method 'dp': unknown option 'threads'"}
                             for m in ("IPOPT callbacks", "DP 1° ladder build") for n in (1, 2)]
    t = render.issue20_targets([path_row()], [dwell_row()], extra)
    threads = [x for x in t if x["target"].startswith("2 threads")]
    assert [x["measured"] for x in threads] == ["option not available"] * 2
    assert [x["met"] for x in threads] == [None, None]
    assert sum("option not available" in line for line in render.threads_section_text(extra, info())) == 4
    # a failed 100,000-point run counts as missed, its reference as not measured
    extra["big_rows"] = [{"section": "big", "role": "run", "M": 100_000, "knot_every": 1000, "repeats": 1,
                          "error": "killed: 241 s > 240 s"},
                         {"section": "big", "role": "reference", "M": 100_000, "knot_every": 10000,
                          "repeats": 0, "note": "not run: the main run failed"}]
    big = [x for x in render.issue20_targets([], [], extra) if "100,000" in x["target"]]
    assert [x["met"] for x in big] == [False, False, None]
    assert "killed: 241 s" in big[0]["measured"]


def labelled(digests):
    return [(f"row {i}", {"source_digests": [d]} if d else {}) for i, d in enumerate(digests)]


def test_one_digest_is_stated_and_a_mismatch_is_flagged():
    lines, ok = render.digest_summary(info(), labelled([DIGEST] * 4))
    assert ok and "all 4 measured rows share one source digest" in lines[0] and DIGEST in lines[0]
    lines, ok = render.digest_summary(info(source_digest_end="ffff"), labelled([DIGEST] * 2 + ["ffff"]))
    text = "\n".join(lines)
    assert not ok and "WARNING" in text and f"`{DIGEST}`: 2 rows" in text and "`ffff` (sources at the end" in text
    # a row without a recorded digest (older raw files) is not silently accepted
    lines, ok = render.digest_summary(info(), labelled([DIGEST, None]))
    assert not ok and "no digest recorded: 1 row" in "\n".join(lines)
    # all rows on one digest that is not the final sources: flagged too
    lines, ok = render.digest_summary(info(source_digest_end="ffff"), labelled([DIGEST] * 3))
    assert not ok and "ffff" in lines[0]
    # skipped rows (no measurement) are not counted
    lines, ok = render.digest_summary(info(), labelled([DIGEST]) + [("skipped", {"note": "skipped", "repeats": 0})])
    assert ok and "all 1 measured rows" in lines[0]


def write(tmp_path, path_rows, dwell_rows, extra, **info_kw):
    render.write_results(tmp_path, info(**info_kw), args(), path_rows, dwell_rows, [], [], 600.0, extra=extra)
    return (tmp_path / "benchmarks.md").read_text()


def test_report_puts_targets_first_and_digests_of_every_section(tmp_path):
    extra = extra_rows()
    md = write(tmp_path, [path_row(compile_s=0.0)], [dwell_row()], extra)
    assert md.index("## Targets of issue 20") < md.index("## 1. Milling paths")
    assert "10 of 10 met, 0 missed." in md
    assert "all 10 measured rows share one source digest" in md  # 1 path + 1 dwell + 2 cache + 4 threads + 2 big
    assert "(target ≤ 20 s: met)" in md and "(target ≤ 100: met)" in md
    # compile has its own column: 0 where reported
    row = next(line for line in md.splitlines() if line.startswith("| 10000 | DP"))
    assert row.split("|")[5].strip() == "0"
    # one digest differs, in a section other than § 1: the whole report is flagged
    extra["big_rows"][1]["source_digests"] = ["0000000000000000"]
    md = write(tmp_path, [path_row()], [dwell_row()], extra)
    assert "WARNING — THE ROWS DO NOT SHARE ONE LIBRARY VERSION" in md and "0000000000000000" in md
    row = next(line for line in md.splitlines() if line.startswith("| 10000 | DP"))
    assert row.split("|")[5].strip() == "–"  # the library reported no compile time


def test_committed_raw_file_still_renders(tmp_path):
    raw = ROOT / "bench" / "last_run.json"
    assert runner.main(["--report-only", "--raw", str(raw), "--out", str(tmp_path)]) == 0
    md = (tmp_path / "benchmarks.md").read_text()
    for heading in ("## Targets of issue 20", "## 1. Milling paths", "## Cold vs warm code cache",
                    "## 2 threads vs 1", "points (generated; issue 20)", "## 2. Dwell point", "## 3. Core"):
        assert heading in md
    data = json.loads(raw.read_text())
    if not any(k in data for k in runner.ISSUE20_KEYS):
        assert md.count("Not measured (section") == 3


def test_reused_rows_only_where_they_are_the_same_configuration():
    extra = extra_rows()
    reuse = runner.reusable_rows(extra, info(cpus_allowed=2))
    assert set(reuse) == {(10000, "dp", 1.0), (10000, "ipopt_default", None)}
    assert reuse[(10000, "dp", 1.0)]["threads"] == 2
    # the warm run stands for § 1's file-defaults row, never the cold one (whatever the order)
    extra["cache_rows"].reverse()
    assert runner.reusable_rows(extra, info())[(10000, "ipopt_default", None)]["cache"] == "warm"
    # 2 threads is not the default where the process may use another number of CPUs
    assert set(runner.reusable_rows(extra, info(cpus_allowed=4))) == {(10000, "ipopt_default", None)}
    for r in extra["threads_rows"]:
        r["unavailable"] = "option not available"
    assert (10000, "dp", 1.0) not in runner.reusable_rows(extra, info())


def test_generated_big_path_keeps_the_dense_file_settings():
    k, k_ref = runner.big_knots(100_000)
    assert k == 10 * file_knot_every(10000) and k_ref == 10 * k
    data = tomllib.loads(big_path_text(100_000, k))
    dense = tomllib.loads((ROOT / "problems" / "milling_path_10000.toml").read_text())
    assert data["path"]["points"] == 100_000 and data["methods"]["ipopt"]["knot_every"] == k
    assert {x: v for x, v in data["methods"]["ipopt"].items() if x != "knot_every"} == \
        {x: v for x, v in dense["methods"]["ipopt"].items() if x != "knot_every"}
    assert {x: v for x, v in data["path"].items() if x != "points"} == \
        {x: v for x, v in dense["path"].items() if x != "points"}
