"""``report.md`` and its plots, rebuilt from the saved files only: the sections in order."""

from __future__ import annotations

import contextlib
import shlex
from pathlib import Path
from typing import Mapping

from .cl_points import _cl_points_markdown
from .cycle_time import _cycle_time_section, _slowest_segments
from .ellipsoid import _caption_ellipsoid, plot_compliance_ellipsoids
from .figures import PLOT_MAX_POINTS, _has_times, _new_figure, _save, _unwrap_deg
from .folder import _write_text
from .layout import (PLOTS, PLOT_ANGLES, PLOT_ELLIPSOID, PLOT_FEED, PLOT_JOINTS, PLOT_OBJECTIVE,
                     PLOT_SWEEP, REPORT, SUMMARY)
from .plots import (_caption_angles, _caption_feed, _caption_joints, _caption_objective,
                    _caption_sweep, plot_angle_sequence, plot_feed, plot_joint_angles,
                    plot_objective_per_point, plot_sweep)
from .results_table import results_lines
from .summary import _load
from .text import _bound, _count, _custom_text, _partial_text


def _render(directory: Path, display: str) -> None:
    """Draw the plots (two at a time, :func:`nlpplan.beside.map_pair`) and write report.md."""
    from ...beside import map_pair

    summary, frames, sweep = _load(directory)
    for name in PLOTS + (REPORT,) + _extra_plot_files():
        with contextlib.suppress(FileNotFoundError):
            (directory / name).unlink()
    jobs = _plot_jobs(directory, summary, frames, sweep)
    load_plot_libraries()  # once, before the fork: the child inherits it
    drawn = map_pair(lambda job: job(), [job for _, job in jobs])
    plots = [entry for (_, _), entries in zip(jobs, drawn) for entry in entries]
    summary["slowest_segments"] = {m: _slowest_segments(f) for m, f in frames.items()}  # not saved
    summary["chosen_angles"] = {m: _unwrap_deg(f["angle_deg"].to_numpy(dtype=float))  # not saved
                                for m, f in frames.items() if "angle_deg" in f.columns}
    _write_text(directory / REPORT, _report_markdown(summary, plots, display))


def _plot_jobs(directory: Path, summary: dict, frames: Mapping, sweep) -> list:
    """``(name, job)`` per plot of this folder, in report order; ``job()`` draws the file and
    returns its report entries ``[(file, title, caption)]`` (none when it drew nothing)."""
    from .. import compensation_files
    from . import optimisation_map

    kind = summary["problem"]["kind"]
    jobs = []

    def add(name, draw, title, caption):
        def job():
            return [] if draw() is False else [(name, title, caption())]
        jobs.append((name, job))

    if kind in ("path", "raster") and frames:
        add(PLOT_OBJECTIVE, lambda: plot_objective_per_point(directory / PLOT_OBJECTIVE, frames, summary),
            "Objective per point", lambda: _caption_objective(summary))
        add(PLOT_ANGLES, lambda: plot_angle_sequence(directory / PLOT_ANGLES, frames, summary),
            "Redundant angle per point", lambda: _caption_angles(summary))
        add(PLOT_JOINTS, lambda: plot_joint_angles(directory / PLOT_JOINTS, frames, summary),
            "Joint angles along the path", lambda: _caption_joints(summary))
    if kind == "dwell" and sweep is not None:
        add(PLOT_SWEEP, lambda: plot_sweep(directory / PLOT_SWEEP, sweep, frames, summary),
            "Sweep of the redundant angle", lambda: _caption_sweep(summary, sweep))
    if kind in ("path", "raster") and _has_times(frames):
        add(PLOT_FEED, lambda: plot_feed(directory / PLOT_FEED, frames, summary),
            "Programmed, planned and executed TCP feed", lambda: _caption_feed(summary))
    if summary.get("ellipsoid"):
        add(PLOT_ELLIPSOID, lambda: plot_compliance_ellipsoids(directory / PLOT_ELLIPSOID,
                                                               summary["ellipsoid"], summary),
            "Translational compliance ellipsoid", lambda: _caption_ellipsoid(summary))
    # the optional parts (optimisation map, compensation band), from saved files
    jobs.append((optimisation_map.PLOT,
                 lambda: optimisation_map.render(directory, summary, frames, _new_figure, _save)))
    jobs.append((compensation_files.PLOT_BAND,
                 lambda: compensation_files.render(directory, summary, _new_figure, _save)))
    return jobs


def _extra_plot_files() -> tuple:
    from .. import compensation_files
    from . import optimisation_map

    return (compensation_files.PLOT_BAND, optimisation_map.PLOT)


def load_plot_libraries() -> None:
    """Import what the plots draw with (matplotlib's Agg figure; no pyplot): ``nlpplan solve``
    calls it while it waits for the parts planned beside the methods, so that the import costs
    no time of its own later."""
    from matplotlib.backends import backend_agg  # noqa: F401
    from matplotlib import figure  # noqa: F401


def section_writers() -> list:
    """The sections after ``## Cycle time``, in order: each a function ``summary -> lines`` of
    report.md that returns [] when its part is absent. A new section (e.g. the deflection
    comparison of :mod:`nlpplan.files.deflection_section`) is one more entry here."""
    from .. import compensation_files, deflection_section
    from . import cell, conventional

    return [conventional.markdown_lines, deflection_section.markdown_lines, cell.markdown_lines,
            compensation_files.markdown_lines]


def _extra_sections(summary: dict) -> list:
    """report.md sections of the optional parts (conventional comparison, compensation)."""
    return [line for write in section_writers() for line in write(summary)]


def _report_markdown(summary: dict, plots: list, display: str) -> str:
    prob = summary["problem"]
    obj = prob["objective"]
    cons = prob["constraints"]
    methods = summary["methods"]
    best = summary["best_method"]
    unit = obj["unit"].replace("um", "µm").replace("_per_", "/")
    n = prob["n_points"]
    kind_text = {"path": f"milling path of {_count(n, 'CL point')} (redundancy γ)",
                 "dwell": "single polishing dwell point (redundancy α)",
                 "raster": f"polishing raster of {_count(n, 'dwell point')} (redundancy α)"}
    if prob.get("independent_points"):
        kind_text["path"] = f"{_count(n, 'independent milling position')} (redundancy γ each)"
    summed = "summed over the points" if n > 1 else "at the point"
    lines = [f"# {prob['name']}: posture planning results", ""]
    if summary.get("partial"):
        lines += [_partial_text(summary["partial"]), ""]
    if prob.get("description"):
        lines += [prob["description"], ""]
    lines += [
        f"- **Task**: {kind_text.get(prob['kind'], prob['kind'])}",
        f"- **Robot / tool**: {prob['robot']} / {prob['tool']}",
        f"- **Objective**: `{obj['index']}`, {obj['label']}, {summed} "
        f"(compliance at the {obj['compliance_at']})",
        f"- **Constraints**: L_a ≤ {_bound(cons['La_max'], '∞')}, L_b ≥ {_bound(cons['Lb_min'], '0')}, "
        f"smoothness δ = {_bound(cons['smoothness'], 'none (no bound)')}, "
        f"configuration {cons.get('configuration', 'hold')}"
        + "".join(f", {_custom_text(c)}" for c in cons.get("custom", [])),
        f"- **Problem file**: {('`' + prob['source'] + '`') if prob.get('source') else '(none)'}; "
        f"seed {prob['seed']}",
        f"- **Written**: {summary.get('date')} with nlpplan {summary['versions'].get('nlpplan')}",
        "",
    ]
    lines += _cl_points_markdown(summary)
    lines += results_lines(summary)
    lines += _cycle_time_section(summary)
    lines += _extra_sections(summary)
    lines += ["## Messages", ""]
    for method, entry in methods.items():
        lines.append(f"- **{method}** ({entry['status']}): {entry['message']}")
    lines += ["", "## Warnings", ""]
    any_warning = False
    for method, entry in methods.items():
        for text in entry["warnings"]:
            lines.append(f"- **{method}**: {text}")
            any_warning = True
        if entry.get("options_dropped"):
            lines.append(f"- **{method}**: options not saved (not JSON-serialisable): "
                         + ", ".join(entry["options_dropped"]))
            any_warning = True
    if not any_warning:
        lines.append("None.")
    lines += ["", "## Plots", ""]
    if not plots:
        lines += ["No plot: no method produced postures.", ""]
    elif prob["n_points"] > PLOT_MAX_POINTS:
        lines += [f"Lines of more than {PLOT_MAX_POINTS} points are drawn thinned to what the figure "
                  "can show: per bucket of consecutive points the lowest and the highest value (the "
                  "envelope, every peak kept); the CSVs hold every point.", ""]
    for name, title, caption in plots:
        lines += [f"### {title}", "", f"![{title}]({name})", "", caption, ""]
    lines += ["## Files", "",
              f"- `{SUMMARY}`: problem, every method's status, objective (SI and report units), "
              "iterations, timings, options, warnings and constraint violations; versions and date."]
    for method, name in summary["files"].get("csv", {}).items():
        lines.append(f"- `{name}`: {method}'s postures and indices per point (units in the column names).")
    if summary["files"].get("sweep"):
        lines.append(f"- `{summary['files']['sweep']}`: the sweep data.")
    if summary["files"].get("cl_points"):
        lines.append(f"- `{summary['files']['cl_points']}`: what the task read per point (pass, "
                     "base and workpiece frames, axis, feed, segment time).")
    if summary["files"].get("ipopt_log"):
        lines.append(f"- `{summary['files']['ipopt_log']}`: IPOPT's own output (iterations, "
                     "infeasibilities, timing) of its last solve.")
    for name, title, _ in plots:
        lines.append(f"- `{name}`: {title.lower()}.")
    source = shlex.quote(prob["source"]) if prob.get("source") else "<problem.toml>"
    lines += ["", "## Regenerate", "",
              "Solve again (replaces the files nlpplan wrote here, keeps any others) and rebuild "
              "this report from the saved files:", "",
              "```sh", f"nlpplan solve {source}", f"nlpplan report {shlex.quote(display)}",
              "```", ""]
    if summary.get("command"):
        lines += [f"This run: `{summary['command']}`.", ""]
    if prob.get("problem_text") is not None:
        lines += [f"The problem file's text is stored verbatim in `{SUMMARY}` (`problem.problem_text`).", ""]
    return "\n".join(lines)
