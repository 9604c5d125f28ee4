"""Importers of other people's recordings into ordinary kinlab sessions (docs/importers.md).

* :mod:`capture.importers.utd_mhad` — UTD-MHAD (Kinect v1 depth + Kinect SDK skeleton, ``.mat``);
* :mod:`capture.importers.pngfolder` — a folder of 16-bit depth PNGs (+ colour, timestamps,
  intrinsics, reference joints), the layout most public RGB-D datasets use.

Each importer turns its input into an :class:`capture.importers.session.ImportedSession`
(plain arrays, camera optical frame) which :func:`capture.importers.session.write_session`
writes as ``capture.mcap`` (+ ``groundtruth.mcap`` for a reference skeleton) through
:class:`capture.sessionwriter.SessionWriter`.
"""
