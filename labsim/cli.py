"""``kinlab sim syncbox``: the virtual MOCAP sync box on a pseudo-terminal (labsim's own command)."""

from __future__ import annotations

import sys
import time

import typer


def register(app: typer.Typer) -> None:
    # `kinlab sim` is created by capture.cli_sim (it runs the recorder); add to it when present.
    sim = next((g.typer_instance for g in app.registered_groups if g.name == "sim"), None)
    if sim is None:
        sim = typer.Typer(help="Virtual lab.", no_args_is_help=True)
        app.add_typer(sim, name="sim")

    @sim.command("syncbox")
    def syncbox_cmd(
        seed: int = typer.Option(0, help="Seed of the MOCAP clock (start latency, drift, box clock)."),
        rate: float = typer.Option(200.0, help="MOCAP frame rate, Hz."),
        seconds: float | None = typer.Option(None, help="Serve this long, then exit (default: until Ctrl-C)."),
    ) -> None:
        """Serve a virtual sync box on a pseudo-terminal: record with --mocap serial:<the printed port>."""
        import numpy as np

        from labsim.errors import LabsimError
        from labsim.mocapclock import MocapClock
        from labsim.syncbox import PtySyncBox

        if seconds is not None and seconds <= 0:
            raise LabsimError(f"--seconds {seconds}: must be > 0")
        clock = MocapClock.random(np.random.default_rng(seed), rate_hz=rate)
        with PtySyncBox(clock) as box:
            print(
                f"virtual sync box on {box.port} (MOCAP {rate:g} Hz, start latency "
                f"{clock.start_latency_ns / 1e6:.1f} ms, drift {clock.drift_ppm:+.1f} ppm)",
                flush=True,
            )
            print(f"record with: kinlab record OUT --device pattern --mocap serial:{box.port}", file=sys.stderr)
            t_end = None if seconds is None else time.monotonic() + seconds
            try:
                while t_end is None or time.monotonic() < t_end:
                    time.sleep(0.2)
            except KeyboardInterrupt:
                pass
            print(f"virtual sync box: {box.frames_sent} frames sent", file=sys.stderr)
