"""Child side: one benchmark configuration per fresh process, one JSON line on stdout."""

from __future__ import annotations

import json
import math
import os
import resource
import shutil
import statistics
import sys
import tempfile
import time

from pathlib import Path

from .common import MARK, PATH_FILES, PROBLEMS, source_digest


# ================================================================================================
# Child side: one configuration, one JSON line on stdout.
# ================================================================================================

def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def big_path_text(M: int, knot_every: int) -> str:
    """``milling_path_10000.toml`` with ``points = M`` and ``[methods.ipopt] knot_every`` replaced.

    The same seed-001 path and problem as ``milling_path.toml``; the 10,000-point file is the
    template because its ``[methods.ipopt]`` (knot DP warm start, generated code) is what a dense
    path uses. Checked by parsing the result, so a reworded file fails loudly here.
    """
    import re

    try:
        import tomllib
    except ModuleNotFoundError:  # Python < 3.11
        import tomli as tomllib
    text = (PROBLEMS / PATH_FILES[10000]).read_text()
    text, n_points = re.subn(r"(?m)^points\s*=\s*\d+", f"points = {M}", text)
    text, n_knots = re.subn(r"(?m)^knot_every\s*=\s*\d+", f"knot_every = {knot_every}", text)
    data = tomllib.loads(text)
    if (n_points, n_knots) != (1, 1) or data["path"]["points"] != M \
            or data["methods"]["ipopt"]["knot_every"] != knot_every:
        raise ValueError(f"{PATH_FILES[10000]}: expected one `points =` and one `knot_every =` line to replace")
    return text


def file_knot_every(M: int = 10000) -> int:
    """``[methods.ipopt] knot_every`` of a shipped path file (1 when the file does not set it)."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python < 3.11
        import tomli as tomllib
    data = tomllib.loads((PROBLEMS / PATH_FILES[M]).read_text())
    return int(data.get("methods", {}).get("ipopt", {}).get("knot_every", 1))


def _load_path_problem(nlpplan, M: int, spec: dict | None = None):
    """The seed-001 path with M points: the shipped file, or a temp variant of a shipped file.

    ``spec["big_knot_every"]`` set: the variant of ``milling_path_10000.toml`` (see
    :func:`big_path_text`); otherwise the shipped file for M, else ``milling_path.toml`` with M points.
    """
    spec = spec or {}
    if M in PATH_FILES and "big_knot_every" not in spec:
        t = time.perf_counter()
        p = nlpplan.load_problem(str(PROBLEMS / PATH_FILES[M]))
        return p, time.perf_counter() - t
    if "big_knot_every" in spec:
        text = big_path_text(M, int(spec["big_knot_every"]))
    else:
        text = (PROBLEMS / "milling_path.toml").read_text()
        if "points = 5" not in text:
            raise ValueError("milling_path.toml: expected a `points = 5` line to replace")
        text = text.replace("points = 5", f"points = {M}")
    tmp = Path(tempfile.mkdtemp(prefix="nlpplan_bench_"))
    f = tmp / f"milling_path_{M}.toml"
    f.write_text(text)
    try:
        t = time.perf_counter()
        p = nlpplan.load_problem(str(f))
        return p, time.perf_counter() - t
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


class OptionUnavailable(Exception):
    """The library does not (yet) know a method option the configuration asks for."""


def _solve(nlpplan, p, method: str, spec: dict, **options):
    """``nlpplan.solve`` plus the configuration's ``threads`` (if any), timed.

    An unknown ``threads`` option (a library without it) raises :class:`OptionUnavailable`
    instead of failing the configuration.
    """
    from nlpplan.errors import ModelError

    if spec.get("threads") is not None:
        options["threads"] = int(spec["threads"])
    t = time.perf_counter()
    try:
        sol = nlpplan.solve(p, method, **options)
    except ModelError as exc:
        if "threads" in options and "unknown option 'threads'" in str(exc):
            raise OptionUnavailable(f"option not available: {exc}") from None
        raise
    return sol, time.perf_counter() - t


def _sol_record(sol, wall: float) -> dict:
    t = dict(sol.timings)
    return {"fun": float(sol.fun), "success": bool(sol.success), "status": sol.status, "nit": int(sol.nit),
            "nfev": int(sol.nfev), "wall": wall, "timings": {k: float(v) for k, v in t.items()},
            "warnings": [str(w)[:200] for w in sol.warnings],
            "optimised_blocks": bool(sol.extra.get("optimised_blocks", False))}


def _record_ipopt_runs(ipopt_mod) -> list:
    """Wrap the library's IPOPT call so each run's own stats (time per callback) are recorded."""
    captured = []
    original_run = ipopt_mod._run

    def recording_run(*args, **kwargs):
        t0 = time.perf_counter()
        x, stats = original_run(*args, **kwargs)
        stats = dict(stats)
        stats["t_wall_total"] = time.perf_counter() - t0
        captured.append(stats)
        return x, stats

    ipopt_mod._run = recording_run
    return captured


IPOPT_CALLBACKS = ("t_wall_nlp_f", "t_wall_nlp_g", "t_wall_nlp_grad_f", "t_wall_nlp_jac_g", "t_wall_nlp_hess_l")


def child_path(spec: dict) -> dict:
    try:
        return _child_path(spec)
    except OptionUnavailable as exc:
        return {"unavailable": str(exc)[:300]}


def _child_path(spec: dict) -> dict:
    import warnings

    warnings.simplefilter("ignore")
    t = time.perf_counter()
    import nlpplan
    import nlpplan.planning.solvers.ipopt as ipopt_mod

    import_s = time.perf_counter() - t
    captured = _record_ipopt_runs(ipopt_mod)
    M, method = spec["M"], spec["method"]
    p, load_s = _load_path_problem(nlpplan, M, spec)
    out = {"import_s": import_s, "load_s": load_s, "M": M, "points": p.n_points}
    if spec.get("threads") is not None:
        out["threads"] = int(spec["threads"])
    if method == "dp":
        sol, wall = _solve(nlpplan, p, "dp", spec, gamma_step_deg=spec["step"])
        out["main"] = _sol_record(sol, wall)
        out["main"]["nodes"] = int(sol.extra.get("nodes", 0))
        out["e2e_s"] = load_s + out["main"]["wall"]
    elif method == "greedy":
        sol, wall = _solve(nlpplan, p, "greedy", spec, gamma_step_deg=spec["step"])
        out["main"] = _sol_record(sol, wall)
        out["e2e_s"] = load_s + out["main"]["wall"]
    elif method == "ipopt_warm":
        dp, wall = _solve(nlpplan, p, "dp", spec, gamma_step_deg=spec["step"])
        out["dp"] = _sol_record(dp, wall)
        out["rss_after_dp_mb"] = _rss_mb()
        # explicit options: the shipped dense-path files set their own [methods.ipopt] defaults
        sol, wall = _solve(nlpplan, p, "ipopt", spec, initial_q=dp.q, knot_every=1, codegen=bool(spec.get("codegen")))
        out["main"] = _sol_record(sol, wall)
        out["e2e_s"] = load_s + out["dp"]["wall"] + out["main"]["wall"]
    elif method == "nlp_compile":  # fills the NLP code cache for this M (a 1-iteration solve)
        import numpy as np

        lim = p.robot.joint_limits
        Q0 = np.tile(np.clip(0.0, lim[:, 0], lim[:, 1]), (M, 1))
        sol, wall = _solve(nlpplan, p, "ipopt", spec, initial_q=Q0, codegen=True, max_iter=1)
        out["main"] = _sol_record(sol, wall)
        out["e2e_s"] = load_s + out["main"]["wall"]
    elif method == "ipopt_knot":
        sol, wall = _solve(nlpplan, p, "ipopt", spec, knot_every=spec["knot_every"], gamma_step_deg=spec["step"],
                           codegen=bool(spec.get("codegen")))
        out["main"] = _sol_record(sol, wall)
        out["e2e_s"] = load_s + out["main"]["wall"]
    elif method == "ipopt_default":  # exactly what `nlpplan.solve(problem, "ipopt")` does with the file
        out["settings"] = {k: str(v) for k, v in p.settings.get("ipopt", {}).items()}
        sol, wall = _solve(nlpplan, p, "ipopt", spec)
        out["main"] = _sol_record(sol, wall)
        out["main"]["warm_start_s"] = float(sol.timings.get("warm_start", 0.0))
        out["e2e_s"] = load_s + out["main"]["wall"]
    else:
        raise ValueError(method)
    if captured:
        st = captured[-1]
        out["ipopt_stats"] = {k: float(v) for k, v in st.items()
                              if k.startswith("t_wall_nlp") or k.startswith("n_call_nlp")
                              or k in ("t_wall_total", "iter_count")}
        # every IPOPT run of the solve (the library may restart IPOPT): callback wall time in total
        out["ipopt_runs"] = len(captured)
        out["ipopt_callbacks_s"] = sum(float(s.get(k, 0.0)) for s in captured for k in IPOPT_CALLBACKS)
        out["ipopt_total_s"] = sum(float(s.get("t_wall_total", 0.0)) for s in captured)
    return out


def child_dwell(spec: dict) -> dict:
    import warnings

    warnings.simplefilter("ignore")
    import numpy as np

    import nlpplan
    import nlpplan.planning.solvers.ipopt as ipopt_mod
    from nlpplan.planning.ladder import angle_grid, build_ladder
    from nlpplan.planning.solvers.pso import evaluate_angles

    captured = _record_ipopt_runs(ipopt_mod)
    t = time.perf_counter()
    p = nlpplan.load_problem(str(PROBLEMS / "bonnet_point.toml"))
    load_s = time.perf_counter() - t
    method = spec["method"]
    kw = {"gamma_step_deg": 0.1} if method == "grid" else {}
    t = time.perf_counter()
    first = nlpplan.solve(p, method, **kw)  # includes building the problem's CasADi functions
    first_s = time.perf_counter() - t
    walls, sol = [], first
    for _ in range(spec["inner"]):
        captured.clear()
        t = time.perf_counter()
        sol = nlpplan.solve(p, method, **kw)
        walls.append(time.perf_counter() - t)
    out = {"load_s": load_s, "first_s": first_s, "walls": walls, "wall_median": statistics.median(walls),
           "wall_min": min(walls), "fun": float(sol.fun), "success": bool(sol.success), "status": sol.status,
           "nfev": int(sol.nfev), "nit": int(sol.nit), "alpha_deg": float(np.degrees(sol.gamma[0])),
           "timings": {k: float(v) for k, v in sol.timings.items()},
           "first_timings": {k: float(v) for k, v in first.timings.items()}}
    if method == "pso":  # the library changed what PSO's nfev counts; take both from where they are
        if "ik_nodes_evaluated" in sol.extra:
            out["point_evals"], out["angle_evals"] = int(sol.extra["ik_nodes_evaluated"]), int(sol.nfev)
        else:
            out["point_evals"] = int(sol.nfev)
            out["angle_evals"] = int(sol.extra.get("particle_evaluations", sol.nit * 20))
    elif method == "grid":
        out["point_evals"] = int(sol.nfev)
        out["angle_evals"] = len(angle_grid(math.radians(0.1)))
    else:  # ipopt: the coarse 10° grid's IK nodes + IPOPT's own callbacks
        coarse = build_ladder(p, angle_grid(math.radians(10.0))).n_evaluations
        f_calls = sum(int(s.get("n_call_nlp_f", 0)) for s in captured)
        out["coarse_nodes"] = int(coarse)
        out["ipopt_f_calls"] = f_calls
        out["ipopt_grad_f_calls"] = sum(int(s.get("n_call_nlp_grad_f", 0)) for s in captured)
        out["ipopt_jac_g_calls"] = sum(int(s.get("n_call_nlp_jac_g", 0)) for s in captured)
        out["ipopt_hess_calls"] = sum(int(s.get("n_call_nlp_hess_l", 0)) for s in captured)
        out["ipopt_t_wall"] = sum(float(s.get("t_wall_total", 0.0)) for s in captured)
        out["starts"] = len(captured)
        out["point_evals"] = int(coarse + f_calls)
        out["angle_evals"] = len(angle_grid(math.radians(10.0)))
        # Where the wall time goes in one dwell solve (bench-side re-timing of the same steps).
        t = time.perf_counter()
        build_ladder(p, angle_grid(math.radians(10.0)))
        out["coarse_grid_s"] = time.perf_counter() - t
        t = time.perf_counter()
        ipopt_mod.build_nlp(p, 1, max_iter=300, tol=1e-9, objective_scale=1e6, log_file=None, mu_init=1e-6,
                            hessian="exact", linear_solver="mumps")
        out["nlpsol_build_s"] = time.perf_counter() - t
    if spec.get("polish"):
        from scipy.optimize import minimize_scalar

        a0 = float(sol.gamma[0])
        h = math.radians(0.1)

        def f(a):
            c, _, _ = evaluate_angles(p, np.array([a]), np.zeros(1))
            return float(c[0])

        t = time.perf_counter()
        res = minimize_scalar(f, bounds=(a0 - h, a0 + h), method="bounded",
                              options={"xatol": 1e-12, "maxiter": 500})
        out["polish"] = {"alpha_deg": math.degrees(float(res.x)), "fun": float(res.fun), "nfev": int(res.nfev),
                         "grid_fun_at_alpha": f(a0), "s": time.perf_counter() - t}
    return out


def child_build(spec: dict) -> dict:
    """Cold/warm cache: the problem's CasADi functions and their compiled C twins."""
    import warnings

    warnings.simplefilter("ignore")
    t = time.perf_counter()
    import nlpplan
    import nlpplan.model.codegen as cg

    import_s = time.perf_counter() - t
    t = time.perf_counter()
    p = nlpplan.load_problem(str(PROBLEMS / spec["problem"]))
    load_s = time.perf_counter() - t
    t = time.perf_counter()
    comp = p.compiled()
    symbolic_s = time.perf_counter() - t
    out = {"import_s": import_s, "load_s": load_s, "symbolic_s": symbolic_s, "cache_dir": str(cg.cache_dir()),
           "functions": {}}
    for name in ("point_screen", "point_nlp", "point_report"):
        t = time.perf_counter()
        comp._fast(name)
        out["functions"][name] = time.perf_counter() - t
    out["compile_s"] = sum(out["functions"].values())
    out["so_files"] = len(list(cg.cache_dir().glob("*.so")))
    # One full small solve on top (what a user sees first).
    t = time.perf_counter()
    nlpplan.solve(p, "dp" if p.n_points > 1 else "grid", gamma_step_deg=1.0)
    out["first_solve_s"] = time.perf_counter() - t
    return out


def child_core(spec: dict) -> dict:
    """FK + Jacobian + compliance + indices (point_report) on N random configurations."""
    import warnings

    warnings.simplefilter("ignore")
    import casadi as ca
    import numpy as np

    import nlpplan

    N = spec["N"]
    p = nlpplan.load_problem(str(PROBLEMS / "milling_path.toml"))
    comp = p.compiled()
    rng = np.random.default_rng(12345)
    lim = p.robot.joint_limits
    Q = lim[:, 0] + (lim[:, 1] - lim[:, 0]) * rng.random((N, 6))
    P = np.repeat(comp.parameters[:1], N, 0)
    t = time.perf_counter()
    comp.evaluate("point_report", Q[:8192], P[:8192])  # loads the function and builds the chunk map
    warmup_s = time.perf_counter() - t
    t, c = time.perf_counter(), time.process_time()
    (r,) = comp.evaluate("point_report", Q, P)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    out = {"N": N, "jit": os.environ.get("NLPPLAN_JIT", "1"), "warmup_s": warmup_s, "wall_s": wall, "cpu_s": cpu,
           "us_per_config": wall / N * 1e6, "cpu_us_per_config": cpu / N * 1e6,
           "finite_fraction": float(np.mean(np.all(np.isfinite(r), axis=1))),
           "n_instructions_sx": int(comp.point_report.n_instructions()),
           "function_class": comp._fast("point_report").class_name()}
    # Breakdown of one 8192-column chunk: the mapped call alone vs the numpy <-> DM conversions.
    fn = comp._fast("point_report")
    B = 8192
    mapped = fn.map(B, "serial")
    qb, pb = np.ascontiguousarray(Q[:B].T), np.ascontiguousarray(P[:B].T)
    Qd, Pd = ca.DM(qb), ca.DM(pb)
    mapped(Qd, Pd)
    reps = 20 if out["jit"] != "0" else 5
    t = time.perf_counter()
    for _ in range(reps):
        R = mapped(Qd, Pd)
    out["raw_call_us"] = (time.perf_counter() - t) / reps / B * 1e6
    t = time.perf_counter()
    for _ in range(reps):
        ca.DM(qb)
        ca.DM(pb)
    out["to_dm_us"] = (time.perf_counter() - t) / reps / B * 1e6
    t = time.perf_counter()
    for _ in range(reps):
        np.array(R).T
    out["from_dm_us"] = (time.perf_counter() - t) / reps / B * 1e6
    if out["jit"] != "0":  # the same chunk split across both cores by CasADi's thread map
        mt = fn.map(B, "thread", 2)
        mt(Qd, Pd)
        t = time.perf_counter()
        for _ in range(reps):
            mt(Qd, Pd)
        out["raw_thread2_wall_us"] = (time.perf_counter() - t) / reps / B * 1e6
    out["rss_mb"] = _rss_mb()
    return out


#: Section ``cell`` (issue 28): the part of milling_path_1000 as a ~100k-triangle mesh and two
#: clamps beside the path (boxes, mm, base = workpiece frame), appended to the shipped file.
CELL_PART_EDGE_MM = 6.6
CELL_TABLE = """
[cell]
clearance_mm = 5

[[cell.objects]]
name = "part"
mesh = "part.stl"
unit = "mm"
frame = "workpiece"

[[cell.objects]]
name = "clamp_left"
box_mm = [80, 80, 60]
center_mm = [-10, 2200, 1100]
frame = "base"

[[cell.objects]]
name = "clamp_right"
box_mm = [80, 80, 60]
center_mm = [410, 2200, 1100]
frame = "base"
"""


def cell_part(folder: Path) -> int:
    """Write the bench's part: a 300 x 600 x 100 mm block under the path (top 2 mm above it = ap),
    its faces split to edges <= CELL_PART_EDGE_MM (~100k triangles, closed); returns the count."""
    import trimesh

    box = trimesh.creation.box(extents=[300.0, 600.0, 100.0])
    v, f = trimesh.remesh.subdivide_to_size(box.vertices, box.faces, max_edge=CELL_PART_EDGE_MM)
    mesh = trimesh.Trimesh(v + [200.0, 2200.0, 1052.0], f)
    mesh.export(folder / "part.stl")
    return len(mesh.faces)


def child_cell(spec: dict) -> dict:
    """IPOPT with the file's defaults on milling_path_1000 with (``spec["cell"]``) or without the
    cell above: load + solve, the solve's phases, the clearance rows' count."""
    import warnings

    warnings.simplefilter("ignore")
    t = time.perf_counter()
    import nlpplan

    import_s = time.perf_counter() - t
    tmp = Path(tempfile.mkdtemp(prefix="nlpplan_bench_cell_"))
    try:
        text = (PROBLEMS / PATH_FILES[1000]).read_text()
        out = {"import_s": import_s, "M": 1000, "cell": bool(spec["cell"])}
        if spec["cell"]:
            out["part_triangles"] = cell_part(tmp)
            text += CELL_TABLE
        f = tmp / "milling_path_1000_cell.toml"
        f.write_text(text)
        t = time.perf_counter()
        p = nlpplan.load_problem(str(f))
        out["load_s"] = time.perf_counter() - t
        sol, wall = _solve(nlpplan, p, "ipopt", spec)
        out["main"] = _sol_record(sol, wall)
        rows = p.compiled().clearance_rows()
        out["clearance_rows"] = 0 if rows is None else rows.count
        out["e2e_s"] = out["load_s"] + wall
        return out
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def child_cell_screen(spec: dict) -> dict:
    """Issue 28's screens with the cell above (``spec["case"]``): ``"ladder"``: the 1° ladder of
    the 1000-point path with and without the cell screen (same process, the screen's coal scene
    built first and timed apart); ``"recheck"``: the re-check (verify.check: points, motion
    samples, and with the cell every point and sample's clearance) of a 10,000-point plan (the
    angle-0 plan of a one-angle ladder) with and without the cell."""
    import warnings

    import numpy as np

    warnings.simplefilter("ignore")
    import nlpplan
    from nlpplan.cell.screen import clearance_screen
    from nlpplan.planning.ladder import angle_grid, build_ladder
    from nlpplan.planning.motion import check_motion
    from nlpplan.planning.verify import check

    M = 1000 if spec["case"] == "ladder" else 10000
    tmp = Path(tempfile.mkdtemp(prefix="nlpplan_bench_screen_"))
    try:
        out = {"M": M, "case": spec["case"], "part_triangles": cell_part(tmp)}
        text = (PROBLEMS / PATH_FILES[M]).read_text()
        (tmp / "plain.toml").write_text(text)
        (tmp / "cell.toml").write_text(text + CELL_TABLE)
        plain = nlpplan.load_problem(str(tmp / "plain.toml"))
        p = nlpplan.load_problem(str(tmp / "cell.toml"))
        t = time.perf_counter()
        clearance_screen(p)
        out["scene_s"] = time.perf_counter() - t
        if spec["case"] == "ladder":
            grid = angle_grid(np.radians(1.0))
            build_ladder(p, grid[:3])   # compiles the screens (untimed)
            t = time.perf_counter()
            ladder = build_ladder(plain, grid)
            out["without_s"] = time.perf_counter() - t
            t = time.perf_counter()
            cell = build_ladder(p, grid)
            out["with_s"] = time.perf_counter() - t
            out["nodes"] = int(sum(layer.size for layer in ladder.layers))
            out["nodes_cell"] = int(sum(layer.size for layer in cell.layers))
        else:
            grid = angle_grid(np.radians(1.0))
            zero = grid[np.argmin(np.abs(grid))][None]
            sol = nlpplan.solve(plain, "conventional", ladder=build_ladder(plain, zero))
            Q = sol.q
            check(plain, Q[:1])   # compiles the point functions (untimed; one point: no segments)
            check(p, Q[:1])
            from nlpplan.planning import motion, verify

            motion._LAST[:] = [None, b"", None]   # the solve's own check is remembered: replay afresh
            t = time.perf_counter()
            _, ok_plain, _, _ = check(plain, Q)
            out["without_s"] = time.perf_counter() - t
            verify._LAST_CELL[:] = [None, b"", None]
            t = time.perf_counter()
            violations, ok_cell, _, _ = check(p, Q)
            out["with_s"] = time.perf_counter() - t
            out["samples"] = int(np.sum(check_motion(p, Q).samples))
            out["feasible"] = [bool(ok_plain), bool(ok_cell)]
            out["clearance_m"] = violations.get("clearance_m")
        return out
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


CHILDREN = {"path": child_path, "dwell": child_dwell, "build": child_build, "core": child_core,
            "cell": child_cell, "cell_screen": child_cell_screen}


def child_main(spec_json: str) -> None:
    spec = json.loads(spec_json)
    digest = source_digest()
    out = CHILDREN[spec["kind"]](spec)
    out["source_digest"] = digest
    out["child_rss_mb"] = _rss_mb()
    sys.stdout.write(MARK + json.dumps(out) + "\n")
    sys.stdout.flush()


# ================================================================================================
