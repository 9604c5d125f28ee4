"""Post-processing reads and writes MOCAP files through capture's readers (``capture.mocapfile``)."""

from capture.mocapfile import FORMATS, read_mocap, write_mocap

__all__ = ["FORMATS", "read_mocap", "write_mocap"]
