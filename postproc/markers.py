"""The in-memory MOCAP recording post-processing works on: capture's :class:`MarkerData`.

Defined in ``capture.mocapfile.markers`` (the readers live there so that calibration reads the
same files the same way); re-exported here as post-processing's vocabulary.
"""

from capture.mocapfile.markers import UNIT_TO_MM, MarkerData, infer_up_axis, unit_factor

__all__ = ["UNIT_TO_MM", "MarkerData", "infer_up_axis", "unit_factor"]
