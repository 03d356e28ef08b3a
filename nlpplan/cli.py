"""The ``nlpplan`` command line (click). User errors become one line and exit code 2."""

from __future__ import annotations

import sys

import click
import numpy as np

from .errors import ConfigError, NlpplanError

EXIT_OK, EXIT_FAILED, EXIT_INPUT = 0, 1, 2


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


@main.command()
@click.argument("name", required=False)
def robots(name: str | None) -> None:
    """List the built-in robots, or show one (NAME, or a path to a robot .toml file)."""
    from .robot import BUILTIN_ROBOTS, load_robot

    if name is None:
        for builtin in BUILTIN_ROBOTS:
            robot = load_robot(builtin)
            reach = np.sum(np.abs(robot.mdh[:, [0, 2]]))
            click.echo(f"{builtin:20s} 6 axes, MDH, links sum {reach:.3f} m")
        return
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
                   f"{np.degrees(off):<10.1f}  {lo:<9.1f}  {hi:<9.1f}  {robot.joint_stiffness[i]:<12.4g}  "
                   f"{np.degrees(robot.max_joint_speed[i]):.1f}")
    home = robot.fk(np.zeros(6))[:3, 3] * 1e3
    click.echo(f"  flange at q = 0: ({home[0]:.1f}, {home[1]:.1f}, {home[2]:.1f}) mm")
    if robot.notes:
        click.echo("  notes: " + " ".join(robot.notes.split()))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
