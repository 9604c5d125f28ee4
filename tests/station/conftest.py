"""Fixtures of the station tests."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session", autouse=True)
def _sim_kernels_compiled() -> None:
    """Compile the virtual Kinect's numba kernels (or load them from numba's cache) once, before a test reads
    the sim device under a deadline. In a fresh clone (empty cache) the first frame waits for the compile, about
    40 s on a loaded 2-core machine; `kinlab check` (the station's pre-trial checks) gives a sensor 10 s for its
    frames and fails 'opens but does not stream: no frame in 10 s' (seen at load 40). The sensor check's
    deadline is right for a real Kinect; the compile is the virtual lab's, so it is done before the tests."""
    from capture.devices.sim import make_trial_world

    world = make_trial_world(subject="S1", motion="M01", seconds=0.1, background=0.0)
    next(iter(world.kinect_frames()))  # the subject in the room
    world.rig.frame(1, None, "background")  # the empty room, as the sim device renders its background clip
