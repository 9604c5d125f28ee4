"""Capture devices behind one interface (see ``capture.devices.base``).

Specs accepted by :func:`open_device`:

- ``openni`` — the first OpenNI2 device; ``openni:URI`` (e.g. ``openni:freenect://0``);
  ``openni:PATH.oni`` — playback of a recording through the runtime's OniFile driver.
- ``pattern`` or ``pattern:key=value,...`` — procedural source (keys: fps, seed,
  pool, stop_after, stall_after).
- ``replay:SESSION`` — re-streams a recorded session (dir or .mcap) at its timing.
- ``sim...`` — the virtual-lab Kinect, registered by ``capture.devices.sim``.

Other rooms' adapters add prefixes with :func:`register_device`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from capture.errors import CaptureError

# prefix -> factory(rest_of_spec: str, **opts) -> Device
_REGISTRY: dict[str, Callable[..., Any]] = {}
# prefixes whose module registers itself when first needed
_LAZY = {
    "openni": "capture.devices.openni_device",
    "pattern": "capture.devices.pattern",
    "replay": "capture.devices.replay",
    "sim": "capture.devices.sim",
}


def register_device(prefix: str, factory: Callable[..., Any]) -> None:
    """Make ``open_device(f"{prefix}...")`` call ``factory(rest, **opts)``."""
    _REGISTRY[prefix] = factory


def _split(spec: str) -> tuple[str, str]:
    prefix, _, rest = spec.partition(":")
    return prefix.strip(), rest


def known_prefixes() -> list[str]:
    return sorted(set(_REGISTRY) | set(_LAZY))


def open_device(spec: str, **opts: Any):
    """Build (not yet open) the device named by ``spec``; raises CaptureError if unknown."""
    prefix, rest = _split(spec)
    if prefix not in _REGISTRY and prefix in _LAZY:
        try:
            importlib.import_module(_LAZY[prefix])
        except ModuleNotFoundError as exc:
            if exc.name == _LAZY[prefix]:
                raise CaptureError(
                    f"device '{spec}': the '{prefix}' adapter is not installed in this build"
                    f" (module {_LAZY[prefix]} missing)"
                ) from None
            raise
    if prefix not in _REGISTRY:
        raise CaptureError(f"unknown device '{spec}': use one of {', '.join(p + '[:...]' for p in known_prefixes())}")
    return _REGISTRY[prefix](rest, **opts)
