"""``kinlab demo OUT``: the whole pipeline on the built-in virtual lab.

It grows as the rooms land; stages that do not exist yet are reported as such.
"""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    @app.command("demo")
    def demo(out: Path = typer.Argument(Path("demo_out"), help="Output folder for the demo sessions.")) -> None:
        """Run the pipeline on the virtual lab: calibration run, one trial, every stage that exists."""
        from kinlab import pipeline_demo

        pipeline_demo.run(out, app)
