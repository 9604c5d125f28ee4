"""The ``kinlab`` command tree: every room's commands on one typer app, and ``kinlab demo``.

Each room package may provide ``<room>/cli.py`` (and capture ``cli_sim.py``, the virtual-lab
commands, which live in capture because they run the recorder) with ``register(app: typer.Typer)``
that adds its commands. :mod:`kinlab.__main__` runs the app and turns errors into exit codes;
``kinlab demo`` gets the app it is registered on, so it runs every stage through it.
"""

from __future__ import annotations

import importlib

import typer

# Modules that add commands, in the order they appear in --help.
CLI_MODULES = (
    "capture.cli",
    "capture.cli_sim",
    "calibration.cli",
    "postproc.cli",
    "tracker.cli",
    "labsim.cli",
    "dataset.cli",
    "station.cli",
)


def build_app() -> typer.Typer:
    app = typer.Typer(
        name="kinlab",
        help="kinlab: record Kinect trials, calibrate against MOCAP, build ground truth, track.",
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
    )

    @app.callback()
    def _root() -> None:
        """kinlab: record Kinect trials, calibrate against MOCAP, build ground truth, track."""

    for modname in CLI_MODULES:
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as exc:
            if exc.name == modname:
                continue  # that room has no commands yet
            raise
        mod.register(app)
    from kinlab import demo

    demo.register(app)
    return app
