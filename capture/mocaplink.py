"""The MOCAP link: trigger the MOCAP system and log its sync events (thesis §6.4.1).

The thesis aligned the clocks by noting the system time of the first MOCAP frame
the main thread saw and looking its time up by frame number. kinlab logs every
event the link reports, each with the host time it arrived, so postproc can fit
the MOCAP clock to the host clock over the whole trial.

Interface (every link)::

    open()                              connect; raises MocapLinkError with what to do
    trigger() -> SyncEvent              tell the MOCAP system to start (kind 'trigger')
    poll(until_host_ns=None) -> [SyncEvent]   events since the last poll
    stop() -> [SyncEvent]               tell it to stop; events up to its stop ack
    close()

``until_host_ns`` is for virtual-clock links (the virtual lab): return the events
up to that host time. Real links ignore it and return what has arrived.

Specs for :func:`open_mocap_link`: ``none``, ``serial:PORT`` (the kinlab sync box,
docs/syncbox-protocol.md), and prefixes registered with :func:`register_mocap_link`
(``sim`` is registered by the virtual-lab adapter, ``capture.devices.sim``).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

from capture.errors import CaptureError
from capture.records import SyncEvent


class MocapLinkError(CaptureError):
    """The MOCAP link could not be opened or used."""


@runtime_checkable
class MocapLink(Protocol):
    virtual_clock: bool

    def open(self) -> dict[str, str]:
        """Connect; returns facts for the session metadata (port, box id, ...)."""
        ...

    def trigger(self) -> SyncEvent: ...

    def poll(self, until_host_ns: int | None = None) -> list[SyncEvent]: ...

    def stop(self) -> list[SyncEvent]: ...

    def close(self) -> None: ...


_REGISTRY: dict[str, Callable[..., Any]] = {}
_LAZY = {"serial": "capture.syncbox", "sim": "capture.devices.sim"}


def register_mocap_link(prefix: str, factory: Callable[..., Any]) -> None:
    """Make ``open_mocap_link(f"{prefix}:...")`` call ``factory(rest, **opts)``."""
    _REGISTRY[prefix] = factory


def open_mocap_link(spec: str | None, **opts: Any):
    """Build (not yet open) the link named by ``spec``; None for ``none``/empty."""
    if spec is None or spec.strip() in ("", "none"):
        return None
    prefix, _, rest = spec.partition(":")
    if prefix not in _REGISTRY and prefix in _LAZY:
        try:
            importlib.import_module(_LAZY[prefix])
        except ModuleNotFoundError as exc:
            if exc.name != _LAZY[prefix]:
                raise
    if prefix not in _REGISTRY:
        raise MocapLinkError(
            f"unknown MOCAP link '{spec}': use none, serial:PORT (e.g. serial:/dev/ttyUSB0)"
            + ("" if "sim" not in _REGISTRY else " or sim")
        )
    return _REGISTRY[prefix](rest, **opts)
