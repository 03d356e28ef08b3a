"""The ``nlpplan`` command line (click). User errors become one line and exit code 2."""

from __future__ import annotations

import sys

import click
import numpy as np

from . import progress
from .errors import ConfigError, NlpplanError

EXIT_OK, EXIT_FAILED, EXIT_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class UserInputError(click.ClickException):
    exit_code = EXIT_INPUT

    def show(self, file=None):
        click.echo(f"error: {self.message}", err=True)


def _fail_input(exc: Exception) -> None:
    raise UserInputError(str(exc)) from None


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="nlpplan")
def main() -> None:
    """Stiffness-aware posture planning for robots that machine and polish."""
    _time_law_warnings_on_one_line()


def _time_law_warnings_on_one_line() -> None:
    """The time law's fallback notice as ``warning: <message>`` (no file path, no source line)."""
    import warnings

    from .planning.time_law import TimeLawWarning

    shown = warnings.showwarning
    if getattr(shown, "_nlpplan", False):
        return

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, TimeLawWarning):
            click.echo(f"warning: {message}", err=True)
        else:
            shown(message, category, filename, lineno, file, line)

    show._nlpplan = True
    warnings.showwarning = show


class _RobotsGroup(click.Group):
    """``nlpplan robots`` lists, ``robots NAME`` shows, ``robots import FILE.urdf`` imports."""

    def parse_args(self, ctx, args):
        if args and args[0] not in self.commands and not args[0].startswith("-"):
            args = ["show", *args]
        return super().parse_args(ctx, args)


@main.group(cls=_RobotsGroup, invoke_without_command=True)
@click.pass_context
def robots(ctx) -> None:
    """List the built-in robots; `robots NAME` shows one (or a robot .toml file); `robots import`."""
    from .model.robot import BUILTIN_ROBOTS, load_robot

    if ctx.invoked_subcommand is None:
        for builtin in BUILTIN_ROBOTS:
            robot = load_robot(builtin)
            reach = np.sum(np.abs(robot.mdh[:, [0, 2]]))
            click.echo(f"{builtin:20s} 6 axes, MDH, links sum {reach:.3f} m")


@robots.command("show")
@click.argument("name")
def robots_show(name: str) -> None:
    """Show a built-in robot (NAME) or a robot .toml file."""
    from .model.robot import load_robot

    try:
        robot = load_robot(name)
    except (ConfigError, NlpplanError) as exc:
        _fail_input(exc)
    click.echo(f"robot {robot.name}")
    click.echo("  joint  a_mm     alpha_deg  d_mm     offset_deg  q_min_deg  q_max_deg  k_Nm_per_rad  "
               "speed_deg_per_s")
    for i in range(6):
        a, alpha, d, off = robot.mdh[i]
        lo, hi = np.degrees(robot.joint_limits[i])
        click.echo(f"  {i + 1:<5d}  {a * 1e3:<7.1f}  {np.degrees(alpha):<9.1f}  {d * 1e3:<7.1f}  "
                   f"{np.degrees(off):<10.1f}  {lo:<9.1f}  {hi:<9.1f}  {_stiffness(robot, i):<12s}  "
                   f"{np.degrees(robot.max_joint_speed[i]):.1f}")
    home = robot.fk(np.zeros(6))[:3, 3] * 1e3
    if robot.joint_stiffness is None:
        click.echo("  joint stiffness: missing (add [joints] stiffness_Nm_per_rad before planning)")
    click.echo(f"  flange at q = 0: ({home[0]:.1f}, {home[1]:.1f}, {home[2]:.1f}) mm")
    if robot.controller is not None:
        c = robot.controller
        click.echo(f"  controller: {c.vendor}, axis = sign*q + offset with sign "
                   f"{c.axis_sign.astype(int).tolist()}, offset_deg "
                   f"{np.round(np.degrees(c.axis_offset), 6).tolist()}")
    if robot.notes:
        click.echo("  notes: " + " ".join(robot.notes.split()))


def _stiffness(robot, i: int) -> str:
    return "missing" if robot.joint_stiffness is None else f"{robot.joint_stiffness[i]:.4g}"


def _six_numbers(option: str, text: str | None, unit: str, *, positive: bool) -> list | None:
    """``a1,...,a6`` of a command-line option as six finite floats (> 0 when ``positive``)."""
    if text is None:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise UserInputError(f"{option}: expected 6 numbers separated by commas, got {text!r}") from None
    if len(values) != 6 or not all(np.isfinite(v) and (v > 0 or not positive) for v in values):
        kind = "finite values > 0" if positive else "finite values"
        raise UserInputError(f"{option}: expected 6 {kind} ({unit}), got {text!r}")
    return values


@robots.command("import")
@click.argument("urdf_file", type=click.Path(dir_okay=False))
@click.option("--base", default=None, help="Base link (default: the URDF's root link).")
@click.option("--tip", default=None, help="Tip (flange) link (default: tool0, else the single leaf).")
@click.option("--name", default=None, help="Robot name (default: the URDF's robot name).")
@click.option("--out", "out_file", default=None, type=click.Path(dir_okay=False),
              help="Robot file to write (default: <name>.toml).")
@click.option("--stiffness-Nm-per-rad", "stiffness", default=None,
              help="Joint stiffness k1,...,k6 in N·m/rad (not in a URDF; else marked missing).")
@click.option("--max-acceleration-deg-per-s2", "acceleration", default=None,
              help="Joint accelerations a1,...,a6 in deg/s² (not in a URDF; else marked missing: the "
                   "data sheet or the support package's joint_limits.yaml has them).")
@click.option("--axis-offset-deg", "axis_offset", default=None,
              help="Controller axis values o1,...,o6 (deg) at the URDF's zero: [controller] "
                   "axis_offset_deg (default 0: the URDF's zero taken as the controller's).")
@click.option("--accept-controller-offsets", is_flag=True, default=False,
              help="Apply the offsets and signs the import proposes when the URDF's zero pose is not "
                   "the controller's (KUKA, ABB).")
@click.option("--j23-coupled/--no-j23-coupled", "j23_coupled", default=None,
              help="The controller measures axis 3 from the horizontal (default: as documented for "
                   "the vendor and model, e.g. ABB IRB 2400: coupled).")
@click.option("--package-path", "package_paths", multiple=True, type=click.Path(file_okay=False),
              help="A folder holding ROS packages a .xacro's $(find pkg) / package:// name (repeatable; "
                   "the xacro's own package and its neighbours are always searched).")
@click.option("--snap-tol", "snap_tol", default=1e-9, type=float, show_default=True,
              help="Snap values within this of 0 / of multiples of 90° (m, rad); e.g. 1e-5 for "
                   "files with rounded angles such as rpy=\"1.5708 0 0\".")
def robots_import(urdf_file, base, tip, name, out_file, stiffness, acceleration, axis_offset,
                  accept_controller_offsets, j23_coupled, package_paths, snap_tol) -> None:
    """Import URDF_FILE (a URDF, or a .xacro expanded without ROS) as a checked nlpplan robot file."""
    import warnings
    from pathlib import Path

    from .csvfiles import atomic_write_text
    from .model.ik import ClosedFormIKWarning
    from .model.urdf import ControllerZeroWarning, import_urdf, robot_toml

    k = _six_numbers("--stiffness-Nm-per-rad", stiffness, "N·m/rad", positive=True)
    a = _six_numbers("--max-acceleration-deg-per-s2", acceleration, "deg/s²", positive=True)
    offsets = _six_numbers("--axis-offset-deg", axis_offset, "deg", positive=False)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            imported = import_urdf(urdf_file, base, tip, name=name, stiffness=k, acceleration=a,
                                   snap_tol=snap_tol, axis_offset_deg=offsets,
                                   accept_controller_offsets=accept_controller_offsets,
                                   j23_coupled=j23_coupled, package_paths=package_paths)
    except (ConfigError, NlpplanError) as exc:
        _fail_input(exc)
    robot = imported.robot
    for w in caught:
        if issubclass(w.category, ControllerZeroWarning):
            click.echo("", err=True)
            click.echo(f"WARNING: {w.message}", err=True)
            click.echo("", err=True)
        else:
            click.echo(f"warning: {w.message}", err=True)
    if robot.controller.j23_coupled:
        click.echo(f"note: [controller] j23_coupled = true ({imported.j23_reason}); --no-j23-coupled "
                   "writes false", err=True)
    out = Path(out_file) if out_file else Path(f"{robot.name}.toml")
    atomic_write_text(out, robot_toml(robot, Path(urdf_file).name, imported))
    numeric = any(issubclass(w.category, ClosedFormIKWarning) for w in caught)
    missing = [what for what, value in (("joint stiffness", k), ("joint accelerations", a)) if value is None]
    click.echo(f"wrote {out}: robot {robot.name}, " + ("numeric IK" if numeric else "closed-form IK")
               + (f"; {' and '.join(missing)} missing (see the file)" if missing else "")
               + ("; controller zero NOT the URDF's (see the warning)" if imported.zero_warning else ""))


def _load(path: str):
    from .files.problem_file import load_problem

    try:
        return load_problem(path)
    except (ConfigError, NlpplanError) as exc:
        _fail_input(exc)


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def describe_task(problem) -> str:
    """``milling path of 5 CL points``, ``9 independent milling positions``, ``one dwell point``."""
    n = problem.n_points
    if problem.kind == "path":
        if "case_set" in problem.task.data:
            return _plural(n, "independent milling position")
        return f"milling path of {_plural(n, 'CL point')}"
    if problem.kind == "dwell":
        return "one dwell point"
    return f"polishing raster of {_plural(n, 'dwell point')}"


class _FormatType(click.ParamType):
    """An export format: the built-in ones and those of installed plug-ins (looked up when used,
    so that starting the command does not scan the installed packages)."""

    name = "format"

    def convert(self, value, param, ctx):
        from .errors import ModelError
        from .export import dialect_class, format_vendor, formats

        known = formats()
        if value == "list":
            for spec in known.values():
                try:
                    cls = None if spec.target is None else dialect_class(spec)
                    vendor = format_vendor(spec, cls)
                    about = spec.description if spec.origin == "nlpplan" else (
                        ((cls.__doc__ or "").strip().splitlines() or [spec.target])[0])
                    needs = f"[controller] vendor = {vendor}" if vendor else "any robot"
                except ModelError as exc:
                    about, needs = f"does not load: {exc}", "?"
                click.echo(f"{spec.name:12s} {about} ({needs}; {spec.origin})")
            ctx.exit(0)
        if value not in known:
            self.fail(f"{value!r} is not an installed export format; choose from {', '.join(known)}",
                      param, ctx)
        return value


_FORMAT = _FormatType()


@main.command()
@click.argument("problem_file", type=click.Path(dir_okay=False))
@click.option("--method", "method", default=None,
              type=click.Choice(["ipopt", "dp", "greedy", "pso", "grid", "conventional", "all"]),
              help="One method, or 'all' that apply (default: the file's [problem].methods, else all).")
@click.option("--out", "out_dir", default=None, type=click.Path(file_okay=False),
              help="Results folder (default: results/<problem name>/). nlpplan replaces only the "
                   "files its summary.json lists and keeps yours; a non-empty folder it did not "
                   "write is refused before solving.")
@click.option("--quiet", is_flag=True, help="Print only the end-of-run table.")
@click.option("--export", "export_format", multiple=True, type=_FORMAT,
              help="Also export the best method's plan (into <out>/<format>/, see `nlpplan export`); "
                   "give it once per format.")
@click.option("--compensate", is_flag=True,
              help="Also write deflection-compensated postures, CL files and the error band "
                   "(as [compensation] enabled = true in the problem file).")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Solve IPOPT's windows ([methods.ipopt] window_points, 2000 if 0 or auto) on an embedded "
                   "Dask LocalCluster of this many worker processes (docs/windows.md).")
@click.option("--scheduler", default=None,
              help="Solve IPOPT's windows on a running Dask scheduler (tcp://HOST:PORT).")
def solve(problem_file: str, method: str | None, out_dir: str | None, quiet: bool,
          export_format: tuple = (), compensate: bool = False, workers: int | None = None,
          scheduler: str | None = None) -> None:
    """Solve PROBLEM_FILE with each method and write a comparison report.

    Exit codes: 0 all methods succeeded, 1 a method failed or the problem is infeasible,
    2 invalid input, 130 interrupted (Ctrl-C; the methods that finished are kept, marked partial).
    """
    import tempfile
    from pathlib import Path

    from .files.report import check_results_target, foreign_entries
    from .planning.outcome import start_independent

    problem = _load(problem_file)
    compensate = _compensation_requested(problem, problem_file, compensate)
    export_format = tuple(dict.fromkeys(export_format or ()))   # each format once, in order
    for fmt in export_format:
        _check_exportable(problem, fmt)
    if method in (None, "all"):
        methods = applicable = _applicable(problem)
        if method is None and "_methods" in problem.settings:
            methods = [m for m in problem.settings["_methods"] if m in applicable] or applicable
    else:
        methods = [method]
    if method not in (None, "all", "conventional") and method not in _applicable(problem):
        raise UserInputError(f"method {method!r} does not apply to a {problem.kind} problem; use one of "
                             f"{', '.join(_applicable(problem))}")
    out = Path(out_dir) if out_dir else Path("results") / problem.name
    try:  # refuse a folder nlpplan must not write into before any solve starts
        check_results_target(out, methods)
    except ConfigError as exc:
        _fail_input(exc)
    kept = foreign_entries(out)
    say = (lambda msg: None) if quiet else (lambda msg: click.echo(msg, err=True))
    say(f"{problem.name}: {describe_task(problem)}, robot {problem.robot.name}, "
        f"methods {', '.join(methods)}")
    with tempfile.TemporaryDirectory(prefix="nlpplan-") as scratch:
        log = Path(scratch) / "ipopt.log"
        # the report's parts that wait for no method run beside the methods, on a second core
        # and each method's time law starts as soon as that method is done
        beside = start_independent(problem, methods, cluster=workers is not None or bool(scheduler))
        laws: dict = {}
        try:
            with _windows_on_cluster(problem, workers, scheduler, say):
                runs, interrupted = _run_methods(problem, methods, say, quiet, log, laws)
        except BaseException:
            for job in [beside, *laws.values()]:
                if job is not None:
                    job.cancel()
            raise
        _finish_solve(problem, problem_file, methods, runs, interrupted, out, kept, log, quiet,
                      export_format, compensate=compensate, say=say, beside=beside, laws=laws)


def _windows_on_cluster(problem, workers, scheduler, say):
    """IPOPT's windows on Dask when --workers/--scheduler ask for it (windows of
    CLUSTER_WINDOW_POINTS when the file sets none); otherwise nothing changes."""
    import contextlib

    from .planning.solvers.windows import CLUSTER_WINDOW_POINTS, running_windows

    if workers is None and not scheduler:
        return contextlib.nullcontext()
    from .files.windows_dask import dask_runner

    ipopt = problem.settings.setdefault("ipopt", {})
    if ipopt.get("window_points", "auto") in (0, "auto"):
        ipopt["window_points"] = CLUSTER_WINDOW_POINTS
    if problem.n_points <= ipopt["window_points"]:
        say(f"    ipopt: the path fits one window of {ipopt['window_points']} points: one NLP, no cluster")
    else:
        where = scheduler or f"a local Dask cluster of {workers} workers"
        say(f"    ipopt: windows of {ipopt['window_points']} points on {where}")
    return running_windows(dask_runner(scheduler=scheduler, workers=workers))


def _say_reference_failure(outcome, runs: dict, say) -> None:
    """Say why the conventional reference could not be planned (unless a method said so)."""
    ref = outcome.reference
    if isinstance(ref, dict) and ref.get("message") not in {r["message"] for r in runs.values()
                                                             if isinstance(r, dict)}:
        say(f"    conventional reference: {ref['message']}")


def _compensation_requested(problem, problem_file: str, flag: bool) -> bool:
    """--compensate or [compensation] enabled; a problem without forces is bad input (exit 2)."""
    from .files.compensation_files import enabled
    from .planning.compensation import check_forces

    wanted = flag or enabled(problem)
    if wanted:
        try:
            check_forces(problem)
        except NlpplanError as exc:
            _fail_input(ConfigError(str(exc), source=problem_file, key="compensation"))
    return wanted


def _report_compensation(directory) -> bool:
    """Print the compensation outcome from the written summary; True when a method was refused."""
    import json

    summary = json.loads((directory / "summary.json").read_text(encoding="utf-8"))
    entry = summary.get("compensation") or {}
    band = entry.get("band")
    if band:
        r = band["removed_percent"]
        click.echo(f"compensation ({band['method']}): removes {r['median']:.1f} % of the deflection "
                   f"(95 % band {r['low']:.1f}-{r['high']:.1f} %, K_theta rel. std "
                   f"{band['stiffness_rel_std']:g})")
    refused = [(m, e["message"]) for m, e in entry.get("methods", {}).items() if e["status"] != "ok"]
    for method, message in refused:
        click.echo(f"compensation refused for {method}: {message}", err=True)
    return bool(refused)


def _applicable(problem) -> list:
    from .planning.solvers import applicable_methods

    return applicable_methods(problem)


def _run_methods(problem, methods, say, quiet: bool, log, laws: dict | None = None):
    """Run each method in order; returns ``(runs, interrupted)``: Ctrl-C stops, keeps the rest.
    ``laws`` (a dict) receives, per solved method, its time law started beside the next methods
    (:func:`nlpplan.planning.outcome.start_time_law`)."""
    import warnings

    from .errors import InfeasibleError
    from .files.report import timing_text
    from .planning.outcome import start_time_law
    from .planning.solvers import solve as run_method

    runs = {}
    order = _run_order(problem, methods)
    bar = _ProgressLine(enabled=not quiet)
    said = set()
    current = None
    try:
        for i, name in enumerate(order, 1):
            current = name
            say(f"[{i}/{len(order)}] {name} ...")
            extra = {}
            if name == "ipopt":
                extra["log_file"] = str(log)
                if _reuse_dp(problem, runs):
                    extra["warm_solution"] = runs["dp"]
                    say("    warm start: the dp solution above")
            if name == "greedy" and _same_grid(problem, runs):
                extra["ladder"] = runs["dp"].extra["ladder"]
            try:
                with warnings.catch_warnings(record=True) as caught, progress.reporting(bar):
                    warnings.simplefilter("always")
                    sol = run_method(problem, name, **extra)
                bar.clear()
                for w in caught:
                    say(f"    warning: {w.message}")
                runs[name] = sol
                say(f"    {sol.status} in {timing_text(sol.timings, ' s')}")
                if laws is not None and (job := start_time_law(problem, sol)) is not None:
                    laws[name] = job
            except NlpplanError as exc:
                bar.clear()
                status = "infeasible" if isinstance(exc, InfeasibleError) else "solver_failed"
                runs[name] = {"status": status, "message": str(exc)}
                word = "infeasible" if status == "infeasible" else "failed"
                say(f"    {word}: {exc}" if str(exc) not in said else f"    {word}: the same reason as above")
                said.add(str(exc))
        current = None
    except KeyboardInterrupt:
        bar.clear()
        return runs, {"interrupted_during": current,
                      "not_run": [m for m in methods if m not in runs]}
    return runs, None


def _finish_solve(problem, problem_file, methods, runs, interrupted, out, kept, log,
                  quiet: bool, export_format: tuple = (), *, compensate: bool = False,
                  say=None, beside=None, laws: dict | None = None) -> None:
    from pathlib import Path

    from .files.report import OBJECTIVE_UNITS, objective_stats, recorded_exports, timing_text, write_results
    from .planning.outcome import plan_outcome

    runs = {name: runs[name] for name in methods if name in runs}
    solved = [r for r in runs.values() if not isinstance(r, dict)]
    if beside is not None and (interrupted is not None or not solved):
        beside.cancel()  # nothing will compare against the reference
        beside = None
    if interrupted is not None and laws:
        for job in laws.values():
            job.cancel()
        laws = None
    if interrupted is not None and not solved:
        click.echo("interrupted before any method finished: nothing was written (the previous "
                   "results folder, if any, is untouched)", err=True)
        sys.exit(EXIT_INTERRUPTED)
    if not solved:
        if quiet:  # otherwise each reason was printed once, above
            for message in dict.fromkeys(r["message"] for r in runs.values()):
                click.echo(f"error: {message}", err=True)
        click.echo("error: no method produced a solution" + ("" if quiet else " (see above)")
                   + "; nothing was written", err=True)
        sys.exit(EXIT_FAILED)
    text = Path(problem_file).read_text(encoding="utf-8")
    exports = recorded_exports(out)  # robot programs exported into the folder: rewritten below
    try:
        if beside is not None or laws:  # the plots' libraries load while the children finish
            from .files.report.markdown import load_plot_libraries

            load_plot_libraries()
        # everything the report needs, planned once (the conventional reference, time laws, map,
        # compensation), then written
        outcome = plan_outcome(problem, runs, compensate=compensate and interrupted is None,
                               conventional=interrupted is None, independent=beside,
                               time_laws_started=laws)
        _say_reference_failure(outcome, runs, say or (lambda msg: None))
        command = f"nlpplan solve {problem_file}" + (" --compensate" if compensate else "")
        written = write_results(out, problem, runs, command=command, problem_text=text,
                                ipopt_log=log if log.is_file() else None, partial=interrupted,
                                outcome=outcome)
    except ConfigError as exc:
        _fail_input(exc)
    except KeyboardInterrupt:
        click.echo("interrupted while writing the results: nothing was written (the previous "
                   "results folder, if any, is untouched)", err=True)
        sys.exit(EXIT_INTERRUPTED)
    unit, _, factor, _ = OBJECTIVE_UNITS[problem.objective.index]
    unit = unit.replace("um", "µm").replace("_per_", "/")
    many = problem.n_points > 1
    head = f"{'method':8s}  {'objective (' + unit + ')':>18s}"
    if many:
        head += f"  {'mean/point':>11s}  {'max/point':>11s}"
    click.echo(head + f"  {'max deflection (µm)':>19s}  status  time (s)")
    any_failed = False
    for name, run in runs.items():
        if isinstance(run, dict):
            any_failed = True
            click.echo(f"{name:8s}  {'-':>18s}" + (f"  {'-':>11s}  {'-':>11s}" if many else "")
                       + f"  {'-':>19s}  {run['status']}")
            continue
        any_failed |= not run.success
        if run.table is None:
            click.echo(f"{name:8s}  {'-':>18s}" + (f"  {'-':>11s}  {'-':>11s}" if many else "")
                       + f"  {'-':>19s}  {run.status}  {timing_text(run.timings)}")
            continue
        stats = objective_stats(run.table, factor)
        row = f"{name:8s}  {stats['sum']:18.6f}"
        if many:
            row += f"  {stats['mean_per_point']:11.4f}  {stats['max_per_point']:11.4f}"
        deflection = stats["max_deflection_um"]
        row += f"  {deflection:19.3f}" if deflection is not None else f"  {'-':>19s}"
        click.echo(row + f"  {run.status}  {timing_text(run.timings)}")
    if many:
        click.echo(f"objective: summed over the {problem.n_points} points; mean/point and "
                   "max/point in the same unit")
    click.echo(f"results: {out}/")
    if compensate and interrupted is None:
        any_failed |= _report_compensation(written)
    if kept:
        click.echo(f"kept {len(kept)} entr{'y' if len(kept) == 1 else 'ies'} of {out}/ that nlpplan "
                   f"did not write: {', '.join(kept)}")
    if interrupted is not None:
        during = interrupted["interrupted_during"]
        not_run = ", ".join(interrupted["not_run"]) or "none"
        click.echo(f"interrupted (Ctrl-C){' during ' + during if during else ''}: the results above "
                   f"are a partial run, marked so in summary.json and report.md; not run: {not_run}",
                   err=True)
        sys.exit(EXIT_INTERRUPTED)
    if any(not isinstance(r, dict) and r.success for r in runs.values()):
        for name, spec in exports.items():  # the folder keeps its programs, now of the new plan
            if spec.get("format") not in (export_format or ()) or name != spec.get("format"):
                _export(out, spec["format"], spec.get("method"), str(Path(out) / name),
                        int(spec.get("max_motions", DEFAULT_EXPORT_MOTIONS)), bool(spec.get("compensated")))
        for fmt in export_format or ():
            _export(out, fmt, None, None, DEFAULT_EXPORT_MOTIONS)
    primary = methods[0]
    primary_run = runs.get(primary)
    if isinstance(primary_run, dict) or (primary_run is not None and not primary_run.success):
        valid = [(r.fun, n) for n, r in runs.items() if not isinstance(r, dict) and r.success]
        if valid:
            fun, name = min(valid)
            click.echo(f"note: {primary} did not succeed; the best checked answer is {name}'s "
                       f"({fun * factor:.6f} {unit}, {out}/{name}.csv)")
    sys.exit(EXIT_FAILED if any_failed else EXIT_OK)


class _ProgressLine:
    """A one-line progress indicator on stderr (only on a terminal)."""

    def __init__(self, enabled: bool):
        self.enabled = enabled and sys.stderr.isatty()
        self.shown = False

    def __call__(self, stage: str, done: int, total: int) -> None:
        if not self.enabled or total <= 0:
            return
        if total == 1:  # one step without a measure of progress (e.g. compiling): say what runs
            sys.stderr.write(f"\r    {stage} ..." if done == 0 else "\r" + " " * 79 + "\r")
            sys.stderr.flush()
            self.shown = done == 0
            return
        width = 30
        filled = int(width * done / total)
        sys.stderr.write(f"\r    {stage}: [{'#' * filled}{'.' * (width - filled)}] {100 * done / total:5.1f}%")
        sys.stderr.flush()
        self.shown = True

    def clear(self) -> None:
        if self.shown:
            sys.stderr.write("\r" + " " * 79 + "\r")
            sys.stderr.flush()
            self.shown = False


def _ipopt_warm_step(problem) -> tuple:
    opts = problem.settings.get("ipopt", {})
    return (opts.get("warm_start", "dp"), float(opts.get("gamma_step_deg", 1.0)), int(opts.get("knot_every", 1)))


def _reuse_dp(problem, runs) -> bool:
    """IPOPT can start from the DP run of this same command (same grid, every point)."""
    dp = runs.get("dp")
    if dp is None or isinstance(dp, dict) or problem.n_points == 1:
        return False
    warm, step, knots = _ipopt_warm_step(problem)
    dp_opts = dp.options
    return (warm == "dp" and knots == 1 and dp_opts.get("knot_every", 1) == 1
            and float(dp_opts.get("gamma_step_deg", 1.0)) == step
            and float(dp_opts.get("angle_min_deg", -180.0)) == -180.0
            and float(dp_opts.get("angle_max_deg", 180.0)) == 180.0)  # IPOPT's own DP: full range


def _same_grid(problem, runs) -> bool:
    """Greedy can walk the ladder the DP of this command already built (same grid)."""
    dp = runs.get("dp")
    if dp is None or isinstance(dp, dict) or "ladder" not in dp.extra:
        return False
    opts = problem.settings.get("greedy", {})
    return (dp.options.get("knot_every", 1) == 1
            and float(opts.get("gamma_step_deg", 1.0)) == float(dp.options.get("gamma_step_deg", 1.0))
            and float(opts.get("angle_min_deg", -180.0)) == float(dp.options.get("angle_min_deg", -180.0))
            and float(opts.get("angle_max_deg", 180.0)) == float(dp.options.get("angle_max_deg", 180.0)))


def _run_order(problem, methods: list) -> list:
    """Run the DP before IPOPT when IPOPT would otherwise repeat the same DP as its warm start."""
    if "ipopt" in methods and "dp" in methods and problem.n_points > 1:
        warm, step, knots = _ipopt_warm_step(problem)
        dp_step = float(problem.settings.get("dp", {}).get("gamma_step_deg", 1.0))
        if warm == "dp" and knots == 1 and dp_step == step and problem.settings.get("dp", {}).get("knot_every", 1) == 1:
            rest = [m for m in methods if m not in ("dp", "ipopt")]
            before = [m for m in methods[:methods.index("ipopt")] if m != "dp"]
            return before + ["dp", "ipopt"] + [m for m in rest if m not in before]
    return list(methods)


@main.command()
@click.argument("problem_files", nargs=-1, required=True, type=click.Path(dir_okay=False))
def check(problem_files) -> None:
    """Validate problem files (and robot files) without solving (every error of every file).

    Valid files are also screened, cheaply: every point must be reachable within the joint
    limits at some redundant angle (closed-form IK on a 2° grid), and values whose size
    suggests a wrong unit (metres in a _mm key, radians in a _deg key) are warned about.
    Exit codes: 0 all valid and reachable, 1 a valid file has an unreachable point, 2 invalid.
    """
    from .config import read_toml
    from .files.problem_file import load_problem
    from .files.screening import REACH_STEP_DEG, mesh_screen, suspicious_magnitudes, unreachable_points
    from .planning.solvers.common import describe_point

    bad = unreachable = False
    for path in problem_files:
        if path.lower().endswith(CL_FILE_SUFFIXES):
            bad = _check_cl_file(path) or bad
            continue
        if _is_robot_file(path):
            bad = _check_robot_file(path) or bad
            continue
        try:
            problem = load_problem(path)
            record = problem.settings.get("_import") or {}
            for text in record.get("overridden", []) + record.get("notes", []):
                click.echo(f"note: {path}: {record['file']}: {text}")  # what the CL import ignored or overrode
        except (ConfigError, NlpplanError) as exc:
            bad = True
            for line in str(exc).splitlines():
                click.echo(f"error: {line}", err=True)
            continue
        data, source = read_toml(path)
        for text in suspicious_magnitudes(data, source):
            click.echo(f"warning: {text}", err=True)
        cell_lines, cell_warnings = mesh_screen(problem)   # the [cell]'s meshes (nlpplan.cell)
        cell = problem.settings.get("_cell")
        for text in cell_lines + (list(cell.notes) if cell is not None else []):
            click.echo(f"note: {source}: cell: {text}")
        for text in cell_warnings:
            click.echo(f"warning: {source}: {text}", err=True)
        if problem.robot.max_joint_acceleration is None:
            from .model.robot import missing_acceleration_message

            click.echo(f"warning: {source}: robot: {missing_acceleration_message(problem.robot.name)}"
                       " (or [robot] max_acceleration_deg_per_s2 in this file)", err=True)
        far = unreachable_points(problem)
        if far:
            unreachable = True
            more = len(far) - 1
            click.echo(f"error: {source}: {describe_point(problem, far[0])} is out of reach: no IK "
                       f"solution within the joint limits at any redundant angle on a "
                       f"{REACH_STEP_DEG:g}° grid" + (f" (and {more} more point{'s' if more > 1 else ''})"
                                                     if more else ""), err=True)
            continue
        click.echo(f"ok: {path}: {describe_task(problem)}, robot {problem.robot.name}, every point "
                   "reachable")
    sys.exit(EXIT_INPUT if bad else EXIT_FAILED if unreachable else EXIT_OK)


#: The kinds of file the examples folder ships (problems, CL programs, meshes, robot files).
EXAMPLE_SUFFIXES = (".toml", ".csv", ".apt", ".stl", ".urdf", ".md")


def example_files() -> list:
    """The example problems shipped with nlpplan and every file they read (CL programs, meshes,
    the robot files under ``robots/``): ``(relative path, resource)`` pairs, sorted by path."""
    from importlib.resources import files

    found = []

    def walk(folder, prefix):
        for f in folder.iterdir():
            if f.is_dir() and not f.name.startswith(("_", ".")):
                walk(f, f"{prefix}{f.name}/")
            elif f.is_file() and f.name.endswith(EXAMPLE_SUFFIXES):
                found.append((prefix + f.name, f))

    walk(files("nlpplan") / "examples", "")
    return sorted(found, key=lambda item: item[0])


@main.command()
@click.argument("directory", required=False, default="nlpplan-examples",
                type=click.Path(file_okay=False))
def examples(directory: str) -> None:
    """Copy the example problems (and the data they need) into DIRECTORY (default: nlpplan-examples).

    Files already there with the same content are left alone; a different file of the same name
    is never overwritten (exit 2, nothing copied).
    """
    from pathlib import Path

    target = Path(directory)
    if target.exists() and not target.is_dir():
        raise UserInputError(f"{directory}: exists and is not a directory")
    sources = example_files()
    clash = [name for name, f in sources if (target / name).exists()
             and (target / name).read_bytes() != f.read_bytes()]
    if clash:
        raise UserInputError(f"{directory}: would overwrite your {', '.join(clash)} (different from "
                             "the shipped example); choose another directory or move them away")
    target.mkdir(parents=True, exist_ok=True)
    copied = 0
    for name, f in sources:
        if not (target / name).exists():
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            (target / name).write_bytes(f.read_bytes())
            copied += 1
    top = [name for name, _ in sources if "/" not in name]
    click.echo(f"{copied} of {len(sources)} example files copied to {target}/ "
               f"({len(sources) - copied} already there): {', '.join(top)}, and the robot files under robots/")
    click.echo(f"next: nlpplan solve {target / 'milling_path.toml'}")


#: Files `nlpplan check` reads as CL programs on their own (APT/CLSF, G-code, or our CL CSV).
GCODE_SUFFIXES = (".nc", ".ngc", ".tap", ".gcode")
CL_FILE_SUFFIXES = (".apt", ".cls", ".cl", ".clt", ".aptsource", ".csv") + GCODE_SUFFIXES


def _check_cl_file(path: str) -> bool:
    """Check a CL file on its own: its notes, then ok or every error (True when invalid)."""
    from .tasks.apt import read_apt
    from .tasks.cl_files import read_cl_csv
    from .tasks.gcode import read_gcode

    lower = path.lower()
    try:
        cl = (read_cl_csv(path) if lower.endswith(".csv")
              else read_gcode(path) if lower.endswith(GCODE_SUFFIXES) else read_apt(path))
    except (ConfigError, NlpplanError) as exc:
        for line in str(exc).splitlines():
            click.echo(f"error: {line.strip()}", err=True)
        return True
    for text in cl.notes:
        click.echo(f"note: {path}: {text}")
    extra = [f"{len(x)} {name}" for x, name in ((cl.rapids, "rapid moves"),
                                                (cl.tool_changes, "tool changes"),
                                                (cl.work_planes, "work planes")) if len(x)]
    holes = int(np.count_nonzero(cl.drilling)) if cl.drilling is not None else 0
    if holes:
        extra.append(f"{holes} drilling points")
    click.echo(f"ok: {path}: {cl.n_points} CL points in {cl.n_passes} pass"
               f"{'es' if cl.n_passes > 1 else ''}" + (f", {', '.join(extra)}" if extra else ""))
    return False


def _is_robot_file(path: str) -> bool:
    from .config import read_toml

    try:
        data, _ = read_toml(path)
    except ConfigError:
        return False
    return "kinematics" in data and "problem" not in data


def _check_robot_file(path: str) -> bool:
    """Check a robot file as a problem would use it; True when it has errors."""
    from .model.robot import load_robot, missing_acceleration_message, missing_stiffness_message

    try:
        robot = load_robot(path)
    except (ConfigError, NlpplanError) as exc:
        for line in str(exc).splitlines():
            click.echo(f"error: {line}", err=True)
        return True
    if robot.max_joint_acceleration is None:
        click.echo(f"warning: {path}: joints.max_acceleration_deg_per_s2: "
                   f"{missing_acceleration_message(robot.name)}", err=True)
    if robot.joint_stiffness is None:
        click.echo(f"error: {path}: joints.stiffness_Nm_per_rad: {missing_stiffness_message(robot.name)}",
                   err=True)
        return True
    click.echo(f"ok: {path}: robot {robot.name}")
    return False


@main.command()
@click.argument("results_dir", type=click.Path(file_okay=False))
def report(results_dir: str) -> None:
    """Rebuild report.md and the plots of RESULTS_DIR from its saved results."""
    from .files.report import rebuild_report

    try:
        rebuild_report(results_dir)
    except (ConfigError, NlpplanError) as exc:
        _fail_input(exc)
    click.echo(f"rebuilt {results_dir}/report.md")


DEFAULT_EXPORT_MOTIONS = 5000


def _check_exportable(problem, fmt: str) -> None:
    """Refuse an export before solving when the robot cannot take it (exit 2)."""
    from .export import export_format, format_vendor, vendor_name

    vendor = format_vendor(export_format(fmt))
    controller = problem.robot.controller
    if vendor is None:
        return
    if controller is None:
        raise UserInputError(f"format {fmt}: robot {problem.robot.name} has no [controller] table "
                             f"(vendor = \"{vendor}\", axis_sign, axis_offset_deg, robroot_mm_rpy_deg)")
    if controller.vendor != vendor:
        raise UserInputError(f"format {fmt} is for a {vendor_name(vendor)} controller ([controller] vendor = \"{vendor}\"), "
                             f"but robot {problem.robot.name}'s [controller] vendor is {controller.vendor!r}")


def _export(results_dir, fmt: str, method: str | None, out_dir: str | None, max_motions: int,
            compensated: bool = False) -> None:
    import warnings
    from pathlib import Path

    from .export import export_files, export_plan, linear_move_conflicts, read_plan, write_files

    results_dir = _plan_folder(results_dir)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            problem, solution = read_plan(results_dir, method)
            _check_exportable(problem, fmt)
            q = postures = None
            if compensated:
                q = _compensated_q(results_dir, solution.method, problem.n_points)
                postures = _compensated_postures(results_dir, solution.method)
            files = export_files(problem, solution, fmt, max_motions=max_motions, q=q,
                                 postures=postures)
            conflicts = linear_move_conflicts(export_plan(problem, solution, require_controller=False, q=q))
        for message in dict.fromkeys(str(w.message) for w in caught):
            click.echo(f"warning: {message}", err=True)   # one line each, no file path
        folder = f"{fmt}_compensated" if compensated else fmt
        out = Path(out_dir) if out_dir else Path(results_dir) / folder
        written = write_files(out, files)
        if out.resolve().parent == Path(results_dir).resolve():
            from .files.report import add_written

            add_written(results_dir, out.name,  # rewritten from the new plan by the next solve
                        export={"format": fmt, "method": method, "compensated": bool(compensated),
                                "max_motions": int(max_motions)})
    except (ConfigError, NlpplanError) as exc:
        _fail_input(exc)
    what = f"{solution.method}, compensated postures" if compensated else solution.method
    if fmt != "trajectory" and problem.n_points > 1 and not np.any(np.isfinite(
            np.asarray(problem.task.segment_times, dtype=float))):
        click.echo("note: independent positions (no path between them): a joint move to each", err=True)
    click.echo(f"exported {what} ({problem.n_points} points) as {fmt}: "
               + ", ".join(str(p) for p in written))
    if fmt == "rapid":
        click.echo("note: the tooldata's load (mass, centre of gravity, inertia) is a placeholder: "
                   "set it on the controller before running", err=True)
    if fmt in ("krl", "rapid"):
        for line in conflicts[:5]:
            click.echo(f"warning: {line}", err=True)
        if len(conflicts) > 5:
            click.echo(f"warning: ... {len(conflicts) - 5} more such segments", err=True)


@main.command("export")
@click.argument("results_dir", type=click.Path(file_okay=False))
@click.option("--format", "fmt", required=True, type=_FORMAT,
              help="krl: KUKA .src; rapid: ABB .mod; fanuc: FANUC .ls; yaskawa: Yaskawa .JBI; ur: "
                   "URScript; trajectory: CSV + JSON; or an installed plug-in's format. "
                   "`--format list` lists the installed formats.")
@click.option("--method", default=None, help="Method to export (default: the report's best).")
@click.option("--out", "out_dir", default=None, type=click.Path(file_okay=False),
              help="Output folder (default: RESULTS_DIR/<format>/, with --compensated "
                   "RESULTS_DIR/<format>_compensated/).")
@click.option("--max-motions", default=DEFAULT_EXPORT_MOTIONS, show_default=True,
              type=click.IntRange(min=1), help="Split longer programs into sub-programs.")
@click.option("--compensated", is_flag=True,
              help="Export the deflection-compensated postures (<method>_compensated.csv, written by "
                   "`nlpplan solve --compensate`) instead of the planned ones.")
def export_command(results_dir: str, fmt: str, method: str | None, out_dir: str | None,
                   max_motions: int, compensated: bool) -> None:
    """Write the plan saved in RESULTS_DIR as a robot program or a joint trajectory.

    Nothing is solved again: the plan is read from summary.json and the method's CSV (a
    placement search's folder: its best_plan/). Exit 2 (nothing written) when the robot has no
    [controller], its vendor does not match the format, or the method did not succeed.
    """
    _export(results_dir, fmt, method, out_dir, max_motions, compensated)


def _plan_folder(results_dir):
    """``results_dir``, or its ``best_plan/`` when it is a placement search's folder (said)."""
    import json
    from pathlib import Path

    directory = Path(results_dir)
    best = directory / "best_plan"
    if (best / "summary.json").is_file():
        try:
            kind = json.loads((directory / "summary.json").read_text(encoding="utf-8")).get("format")
        except (OSError, ValueError, AttributeError):
            kind = None
        if kind != "nlpplan-results":
            click.echo(f"note: {directory} is a placement search; exporting its best plan, {best}/",
                       err=True)
            return best
    return directory


def _compensated_postures(results_dir, method: str) -> str:
    """The header sentence of a compensated program: which postures, method and band."""
    import json
    from pathlib import Path

    try:
        summary = json.loads((Path(results_dir) / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        summary = {}
    entry = (summary.get("compensation") or {}) if isinstance(summary, dict) else {}
    comp = (entry.get("methods") or {}).get(method) or {}
    text = (f"compensated for the predicted deflection ({method}_compensated.csv of method {method}"
            + (f", shift up to {comp['shift_max_um']:.1f} um" if "shift_max_um" in comp else "") + ")")
    band = entry.get("band") or {}
    removed = band.get("removed_percent") or {}
    if band.get("method") == method and {"low", "high"} <= set(removed):
        text += (f"; joint-stiffness band ({band.get('samples')} samples, rel. std "
                 f"{band.get('stiffness_rel_std')}): {removed['low']:.0f}-{removed['high']:.0f} % of the "
                 "deflection removed (95 %)")
    return text


def _compensated_q(results_dir, method: str, n_points: int):
    """The commanded joint angles (rad, (M, 6)) of ``<method>_compensated.csv`` in ``results_dir``."""
    import csv
    from pathlib import Path

    path = Path(results_dir) / f"{method}_compensated.csv"
    if not path.is_file():
        raise ConfigError(f"{path.name} not found: solve with `nlpplan solve PROBLEM --compensate` "
                          "first (or export without --compensated)", source=str(results_dir))
    with open(path, newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    columns = [f"q{j + 1}_deg" for j in range(6)]
    if len(rows) != n_points or not rows or any(c not in rows[0] for c in columns):
        raise ConfigError(f"expected {n_points} rows with columns {', '.join(columns)}",
                          source=str(path))
    try:
        q = np.radians([[float(row[c]) for c in columns] for row in rows])
    except ValueError as exc:
        raise ConfigError(f"not a number: {exc}", source=str(path)) from None
    if not np.all(np.isfinite(q)):
        raise ConfigError("compensated joint angles are not finite", source=str(path))
    return q


@main.command()
@click.argument("problem_file", type=click.Path(dir_okay=False))
@click.option("--scheduler", default=None, help="Address of a running Dask scheduler (tcp://HOST:PORT); "
                                                  "default: an embedded LocalCluster, one worker per core.")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Workers of the embedded LocalCluster (default: the cores this process may use).")
@click.option("--out", "out_dir", default=None, type=click.Path(file_okay=False),
              help="Results folder (default: results/<problem name>_placement/).")
def place(problem_file: str, scheduler: str | None, workers: int | None, out_dir: str | None) -> None:
    """Search the workpiece placement of PROBLEM_FILE's [placement] table on Dask.

    Sweeps the candidates with the table's method, re-solves the best `refine` with IPOPT, then
    solves one joint NLP over placement and joint angles. Exit codes: 0 a placement was found,
    1 none is feasible or the scheduler is unreachable, 2 invalid input.
    """
    from pathlib import Path

    from .errors import SolverError
    from .files.placement import objective_column, run_placement

    problem = _load(problem_file)
    if problem.settings.get("_placement") is None:
        _fail_input(ConfigError("no [placement] table: add ranges such as x_mm = [-200, 200] and steps",
                                source=Path(problem_file).name))
    out = Path(out_dir) if out_dir else Path("results") / f"{problem.name}_placement"
    tty = sys.stderr.isatty()

    def show(done: int, total: int) -> None:
        if tty:
            click.echo(f"\rplacement sweep: {done}/{total} candidates", err=True, nl=done == total)

    try:
        summary = run_placement(problem_file, out, scheduler=scheduler, workers=workers,
                                command=["nlpplan", *sys.argv[1:]], on_progress=show)
    except SolverError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(EXIT_FAILED)
    except ConfigError as exc:
        _fail_input(exc)
    except KeyboardInterrupt:
        click.echo("interrupted: the sweep was cancelled; nothing was written", err=True)
        sys.exit(130)
    cluster = summary["cluster"]
    click.echo(f"{summary['candidates']} candidates on {cluster['scheduler']} ({cluster['workers']} workers) "
               f"in {summary['timings']['sweep']:.1f} s; {summary['feasible']} feasible")
    if summary["best"] is None:
        click.echo("no feasible placement", err=True)
        sys.exit(EXIT_FAILED)
    best = summary["best"]
    o = best["offset"]
    _, factor, unit, _ = objective_column(problem)
    click.echo(f"best ({best['from']}): offset x {o['x_mm']:.1f} mm, y {o['y_mm']:.1f} mm, z {o['z_mm']:.1f} mm, "
               f"yaw {o['yaw_deg']:.2f} deg; objective {best['objective'] * factor:.3f} {unit}")
    for edge in best["on_edge"]:
        click.echo(f"warning: {edge['message']}", err=True)
    click.echo(f"wrote {out}/ (candidates.csv, placement_map.png, best.toml, best_plan/, summary.json)")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
