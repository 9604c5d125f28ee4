"""C3D reader and writer (through ezc3d), guarded by a pre-flight check of the file's layout.

C3D (c3d.org, "The C3D File Format User Guide") is a 512-byte header block, a
parameter section (groups and parameters, e.g. ``POINT:LABELS``) and a data
section of frames, each ``POINT:USED`` x 4 words (X, Y, Z, residual/camera word)
followed by the analog samples of that frame; words are int16 scaled by
``POINT:SCALE`` (scale > 0) or float32 (scale < 0), in Intel, DEC or MIPS
(big-endian) byte order. A residual word < 0 marks an invalid (missing) sample.

Why a pre-flight: ezc3d (the maintained C3D library we read with) trusts the
parameter section. On malformed files that can mean a crash or data read at
the wrong offsets; kinlab checks the header and parameters first and stops
with an error naming the file and parameter. It also checks ezc3d's frame
layout against the header's (analog words per frame): on
``motion_analysis_evart_gaps.c3d`` ezc3d 1.7 derives 16 analog samples per
frame from ANALOG:RATE/POINT:RATE (1000/60) while the header says 17, so it
reads the points of frames 1..242 at the wrong offsets. When the two disagree
kinlab reads the point block itself by the header's layout
(:func:`read_points_raw`, also the independent path the tests compare ezc3d
with) and records that in ``MarkerData.notes``.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from capture.errors import MocapFileError, UnitsError
from capture.mocapfile.markers import MarkerData, check_coordinates, check_rate, infer_up_axis, unit_factor

_INTEL, _DEC, _MIPS = 84, 85, 86
_NAME_CHARS = frozenset(b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_ ")


def _dec_to_ieee(raw: bytes | np.ndarray) -> np.ndarray:
    """DEC F-float (4 bytes each) to float32: swap 16-bit halves, read IEEE, divide by 4."""
    a = np.frombuffer(bytes(raw), dtype=np.uint8).reshape(-1, 4)[:, [2, 3, 0, 1]]
    return np.ascontiguousarray(a).view("<f4").ravel() / np.float32(4.0)


@dataclass(frozen=True)
class C3DLayout:
    """What the pre-flight learned about a C3D file (header + POINT parameters)."""

    processor: int
    n_points: int
    analog_words_per_frame: int
    first_frame: int
    last_frame: int
    n_frames: int
    scale: float
    data_start_block: int
    rate_hz: float
    labels: tuple[str, ...]
    units: str
    frames_in_file: int
    #: what the file contradicts itself in (kept in ``MarkerData.notes`` and warned about)
    notes: tuple[str, ...] = ()
    #: the data lie where the header does not point (ezc3d follows the header): read raw
    raw_only: bool = False


class _Params:
    """Minimal reader of the C3D parameter section — only to validate it before ezc3d sees it."""

    def __init__(self, b: bytes, path: Path, proc: int):
        self.b, self.path, self.proc = b, path, proc
        self.groups: dict[int, str] = {}
        self.params: dict[tuple[str, str], tuple[int, tuple[int, ...], bytes]] = {}

    def _i16(self, off: int) -> int:
        return struct.unpack(">h" if self.proc == _MIPS else "<h", self.b[off : off + 2])[0]

    def parse(self, start: int, n_blocks: int) -> None:
        # n_blocks is often wrong in the wild; bound by the file instead
        end = len(self.b)
        off = start + 4
        raw_params = []
        for _ in range(100000):
            if off + 2 > end:
                break
            nchar = abs(struct.unpack("b", self.b[off : off + 1])[0])
            gid = struct.unpack("b", self.b[off + 1 : off + 2])[0]
            if nchar == 0:
                break
            if off + 2 + nchar + 2 > end:
                raise self._err(f"parameter entry at byte {off} runs past the parameter section")
            rawname = self.b[off + 2 : off + 2 + nchar]
            if not all(ch in _NAME_CHARS for ch in rawname):
                raise self._err(
                    f"entry at byte {off} has an invalid name {rawname[:20]!r} "
                    "(group and parameter names are letters, digits and '_')"
                )
            name = rawname.decode("ascii").strip().upper()
            p = off + 2 + nchar
            nxt = self._i16(p)
            body = p + 2
            if gid < 0:
                if body >= end:
                    raise self._err(f"group '{name}' runs past the parameter section")
                dlen = self.b[body]
                if nxt > 0 and body + 1 + dlen > p + nxt:
                    raise self._err(f"group '{name}': its description ({dlen} bytes) overruns the next entry")
                self.groups[-gid] = name
            else:
                if body + 2 > end:
                    raise self._err(f"parameter '{name}' runs past the parameter section")
                typ = struct.unpack("b", self.b[body : body + 1])[0]
                ndim = self.b[body + 1]
                if typ not in (-1, 1, 2, 4):
                    raise self._err(f"parameter '{name}' has invalid data type {typ}")
                dims = tuple(self.b[body + 2 : body + 2 + ndim])
                size = abs(typ) * int(np.prod(dims)) if ndim else abs(typ)
                dstart = body + 2 + ndim
                if dstart + size > end:
                    raise self._err(f"parameter '{name}' (dims {dims}) runs past the parameter section")
                if dstart + size >= end:
                    raise self._err(f"parameter '{name}' runs past the parameter section")
                dlen = self.b[dstart + size]
                if nxt > 0 and dstart + size + 1 + dlen > p + nxt:
                    raise self._err(f"parameter '{name}': its data and description overrun the next entry")
                raw_params.append((gid, name, typ, dims, self.b[dstart : dstart + size]))
            if nxt == 0:
                break
            if nxt < 0 or p + nxt <= off:
                raise self._err(f"parameter section chain broken at byte {off} (offset {nxt})")
            off = p + nxt
        for gid, name, typ, dims, data in raw_params:
            g = self.groups.get(gid)
            if g is not None:
                self.params[(g, name)] = (typ, dims, data)

    def _err(self, what: str) -> MocapFileError:
        return MocapFileError(
            f"{self.path}: malformed C3D parameter section: {what}; "
            "the file cannot be read safely — re-export it from the MOCAP software"
        )

    def has(self, g: str, n: str) -> bool:
        return (g, n) in self.params

    def numbers(self, g: str, n: str) -> np.ndarray:
        typ, dims, data = self.params[(g, n)]
        if typ == 4:
            if self.proc == _DEC:
                return _dec_to_ieee(data).astype(np.float64)
            return np.frombuffer(data, dtype=">f4" if self.proc == _MIPS else "<f4").astype(np.float64)
        if typ == 2:
            return np.frombuffer(data, dtype=">i2" if self.proc == _MIPS else "<i2").astype(np.float64)
        if typ == 1:
            return np.frombuffer(data, dtype=np.uint8).astype(np.float64)
        raise self._err(f"parameter {g}:{n} is text, a number was expected")

    def number(self, g: str, n: str) -> float:
        v = self.numbers(g, n)
        if v.size == 0 or not np.isfinite(v[0]):
            raise self._err(f"parameter {g}:{n} holds no number")
        return float(v[0])

    def strings(self, g: str, n: str) -> list[str]:
        typ, dims, data = self.params[(g, n)]
        if typ != -1:
            raise self._err(f"parameter {g}:{n} should be text (type -1), has type {typ}")
        if len(dims) == 0:
            return [data.decode("latin-1").strip()]
        if len(dims) == 1:
            return [data.decode("latin-1").strip()]
        w = dims[0]
        if w == 0:
            return []
        return [data[i * w : (i + 1) * w].decode("latin-1").strip() for i in range(int(np.prod(dims[1:])))]


def preflight(path: str | Path) -> C3DLayout:
    """Check a C3D file's header and POINT parameters; raise :class:`MocapFileError` naming what is wrong."""
    path = Path(path)
    try:
        b = path.read_bytes()
    except OSError as exc:
        raise MocapFileError(f"{path}: cannot read ({exc.strerror})") from None
    if len(b) < 1024 or b[1] != 0x50:
        raise MocapFileError(
            f"{path}: not a C3D file (byte 2 of the header must be 0x50 and the file "
            f"at least 2 blocks long; it has {len(b)} bytes)"
        )
    pblock = b[0]
    pstart = (pblock - 1) * 512
    if pblock < 2 or pstart + 4 > len(b):
        raise MocapFileError(f"{path}: header points the parameter section to block {pblock}, outside the file")
    proc = b[pstart + 3]
    if proc not in (_INTEL, _DEC, _MIPS):
        raise MocapFileError(
            f"{path}: unknown processor type {proc} in the parameter section (84 Intel, 85 DEC, 86 MIPS)"
        )
    endian = ">" if proc == _MIPS else "<"
    w = struct.unpack(endian + "10H", b[2:22])
    n_points, analog_pf, first, last, _gap = w[0], w[1], w[2], w[3], w[4]
    if proc == _DEC:
        _scale_h = float(_dec_to_ieee(b[12:16])[0])  # the header's copies; the parameter section governs
        _rate_h = float(_dec_to_ieee(b[20:24])[0])
    else:
        _scale_h = struct.unpack(endian + "f", b[12:16])[0]
        _rate_h = struct.unpack(endian + "f", b[20:24])[0]
    dstart_h = struct.unpack(endian + "H", b[16:18])[0]
    prm = _Params(b, path, proc)
    prm.parse(pstart, b[pstart + 2])

    def need(g: str, n: str) -> None:
        if not prm.has(g, n):
            raise MocapFileError(f"{path}: parameter {g}:{n} is missing; re-export the file from the MOCAP software")

    for n in ("USED", "DATA_START", "SCALE", "RATE", "LABELS"):
        need("POINT", n)
    used = int(prm.number("POINT", "USED"))
    dstart = int(prm.number("POINT", "DATA_START"))
    scale = float(prm.number("POINT", "SCALE"))
    rate = float(prm.number("POINT", "RATE"))

    def locates(block: int) -> bool:  # a data block after the parameter section's first block, inside the file
        return pblock < block and (block - 1) * 512 < len(b)

    notes: list[str] = []
    raw_only = False
    if dstart != dstart_h or not locates(dstart):
        if not locates(dstart) and not locates(dstart_h):
            raise MocapFileError(
                f"{path}: POINT:DATA_START is {dstart} and the header's data pointer (word 9) is "
                f"block {dstart_h}; neither points into the file's {len(b) // 512} blocks after the "
                "parameter section, so the data section cannot be located — the file is malformed, "
                "re-export it from the MOCAP software"
            )
        if locates(dstart_h):  # ezc3d and most readers follow the header
            notes.append(
                f"the file contradicts itself: POINT:DATA_START is {dstart} but the header's data pointer "
                f"is block {dstart_h}; the data were read from block {dstart_h}, where the header points"
            )
            dstart = dstart_h
        else:
            notes.append(
                f"the file contradicts itself: the header's data pointer is block {dstart_h} (outside the "
                f"file) but POINT:DATA_START is {dstart}; the data were read from block {dstart}"
            )
            raw_only = True
    if used != n_points:
        raise MocapFileError(f"{path}: POINT:USED ({used}) disagrees with the header point count ({n_points})")
    bad_rate = check_rate(rate, path, "POINT:RATE")
    if bad_rate:
        raise MocapFileError(bad_rate)
    if scale == 0 or not np.isfinite(scale):
        raise MocapFileError(f"{path}: POINT:SCALE is {scale}; it must be non-zero")
    labels = prm.strings("POINT", "LABELS")
    for extra in ("LABELS2", "LABELS3", "LABELS4"):
        if prm.has("POINT", extra):
            labels += prm.strings("POINT", extra)
    if len(labels) < used:
        raise MocapFileError(f"{path}: POINT:LABELS names {len(labels)} markers, POINT:USED says {used}")
    labels = labels[:used]
    units_l = prm.strings("POINT", "UNITS") if prm.has("POINT", "UNITS") else ["mm"]
    units = units_l[0] if units_l else ""
    if prm.has("POINT", "UNITS") and unit_factor(units) is None:
        raise UnitsError(f"{path}: unknown length unit '{units}' in POINT:UNITS; kinlab knows mm, cm, m, in")
    n_header = last - first + 1
    n_param = None
    if prm.has("POINT", "LONG_FRAMES"):
        n_param = int(prm.number("POINT", "LONG_FRAMES"))
    elif prm.has("POINT", "FRAMES"):
        v = prm.number("POINT", "FRAMES")
        n_param = int(v) if v >= 0 else int(v) + 65536
    word = 2 if scale > 0 else 4
    frame_bytes = (used * 4 + analog_pf) * word
    avail = len(b) - (dstart - 1) * 512
    in_file = avail // frame_bytes if frame_bytes else 0
    n_frames = n_header if last < 65535 else (n_param if n_param is not None else n_header)
    if n_header <= 0 and last < 65535:
        raise MocapFileError(f"{path}: header frame range {first}..{last} is empty")
    if analog_pf and not raw_only:
        # ezc3d reads the analog block by ANALOG:USED/SCALE/OFFSET/GEN_SCALE/RATE and crashes (SIGSEGV) when
        # the header promises analog words but they are missing (fuzzing found it: a zeroed entry ends the
        # parameter chain early); kinlab only needs the points, read by the header's layout
        miss = [n for n in ("USED", "RATE", "SCALE", "OFFSET", "GEN_SCALE") if not prm.has("ANALOG", n)]
        if not miss:
            n_an = prm.numbers("ANALOG", "USED")
            used_a = int(n_an[0]) if n_an.size and np.isfinite(n_an[0]) else -1
            short = [n for n in ("SCALE", "OFFSET") if prm.numbers("ANALOG", n).size < used_a]
            if used_a < 0 or short:
                miss = short or ["USED"]
        if miss:
            notes.append(
                f"the header declares {analog_pf} analog words per frame but ANALOG:{', ANALOG:'.join(miss)} "
                "is missing or too short; the points were read by kinlab's raw reader by the header's layout"
            )
            raw_only = True
    if in_file >= n_frames and n_param is not None and last < 65535 and n_param != n_header:
        notes.append(
            f"the file contradicts itself: the header's frame range {first}..{last} holds {n_header} "
            f"frames but POINT:FRAMES says {n_param}; read the header's {n_header} frames "
            f"(the data section holds {in_file} complete frames)"
        )
    elif in_file < n_frames:
        raise MocapFileError(
            f"{path}: truncated or inconsistent C3D: header says {n_header} frames ({first}..{last}), "
            f"POINT:FRAMES says {n_param}, the data section holds {in_file} complete frames "
            f"({len(b)} bytes); the file is incomplete — export it again"
        )
    return C3DLayout(
        processor=proc,
        n_points=used,
        analog_words_per_frame=analog_pf,
        first_frame=first,
        last_frame=last,
        n_frames=n_frames,
        scale=scale,
        data_start_block=dstart,
        rate_hz=rate,
        labels=tuple(s.strip() for s in labels),
        units=units,
        frames_in_file=in_file,
        notes=tuple(notes),
        raw_only=raw_only,
    )


def read_points_raw(path: str | Path, lay: C3DLayout) -> np.ndarray:
    """Read the point block by the header's frame layout.

    Returns (T, K, 3) float64 in the file's units, NaN where the residual word is negative.
    """
    b = Path(path).read_bytes()
    T, K = lay.n_frames, lay.n_points
    is_float = lay.scale < 0
    word = 4 if is_float else 2
    fw = K * 4 + lay.analog_words_per_frame
    off = (lay.data_start_block - 1) * 512
    buf = b[off : off + T * fw * word]
    if is_float:
        if lay.processor == _DEC:
            vals = _dec_to_ieee(buf).reshape(T, fw)
        else:
            vals = np.frombuffer(buf, dtype=">f4" if lay.processor == _MIPS else "<f4").reshape(T, fw)
        pts = vals[:, : K * 4].reshape(T, K, 4).astype(np.float64)
        xyz = pts[..., :3]
        bad = pts[..., 3] < 0
    else:
        vals = np.frombuffer(buf, dtype=">i2" if lay.processor == _MIPS else "<i2").reshape(T, fw)
        pts = vals[:, : K * 4].reshape(T, K, 4)
        xyz = pts[..., :3].astype(np.float64) * lay.scale
        bad = pts[..., 3] < 0
    xyz = np.array(xyz, dtype=np.float64)
    xyz[bad] = np.nan
    return xyz


def read_c3d(path: str | Path) -> MarkerData:
    """Read a C3D file into a :class:`MarkerData` (mm, NaN where the residual is negative)."""
    path = Path(path)
    lay = preflight(path)
    import ezc3d

    notes: list[str] = list(lay.notes)
    c = None
    if not lay.raw_only:
        try:
            c = ezc3d.c3d(str(path))
        except Exception as exc:  # ezc3d raises ValueError/RuntimeError/IOError on bad files
            # the pre-flight found the point block (header, POINT parameters, length): read it ourselves
            notes.append(
                f"the C3D library (ezc3d) refused the file ({str(exc).strip() or type(exc).__name__}); "
                "points read by kinlab's raw reader by the header's layout"
            )
    if c is None:
        xyz = read_points_raw(path, lay)
        return _marker_data(path, lay, xyz, None, notes)
    pts = c["data"]["points"]
    ez_frames = int(pts.shape[2])
    a_hdr = c["header"]["analogs"]
    p_rate = float(c["header"]["points"]["frame_rate"]) or lay.rate_hz
    ez_spf = int(round(a_hdr["frame_rate"] / p_rate)) if a_hdr["size"] else 0
    hdr_spf = lay.analog_words_per_frame // a_hdr["size"] if a_hdr["size"] else 0
    if (
        ez_frames != lay.n_frames
        or (a_hdr["size"] and ez_spf != hdr_spf)
        or (not a_hdr["size"] and lay.analog_words_per_frame)
    ):
        xyz = read_points_raw(path, lay)
        notes.append(
            f"ezc3d's frame layout ({ez_frames} frames, {ez_spf} analog samples/frame) disagrees with the "
            f"header ({lay.n_frames} frames, {hdr_spf} samples/frame); points read by kinlab's raw reader"
        )
    else:
        xyz = np.transpose(pts[:3], (2, 1, 0)).astype(np.float64)
        res = c["data"]["meta_points"]["residuals"][0].T
        xyz[res < 0] = np.nan
    return _marker_data(path, lay, xyz, c, notes)


def _marker_data(path: Path, lay: C3DLayout, xyz: np.ndarray, c: object, notes: list[str]) -> MarkerData:
    """Units to mm, damaged coordinates refused (NaN stays missing), vertical axis; the MarkerData."""
    xyz[np.isnan(xyz).any(axis=2)] = np.nan
    with np.errstate(over="ignore", invalid="ignore"):
        xyz *= unit_factor(lay.units) or 1.0
    bad = check_coordinates(
        xyz,
        path,
        lay.units or "mm",
        "POINT:UNITS (with POINT:SCALE)",
        lambda t, k, a: f"frame {lay.first_frame + t}: marker '{lay.labels[k]}' {'XYZ'[a]}",
    )
    if bad:
        raise (UnitsError if bad[1] else MocapFileError)(bad[0])
    up, up_src = _up_axis(c, xyz)
    return MarkerData(
        positions=xyz,
        labels=lay.labels,
        rate_hz=lay.rate_hz,
        first_frame=lay.first_frame,
        source=str(path),
        source_format="c3d",
        source_units=lay.units,
        up_axis=up,
        up_axis_source=up_src,
        notes=tuple(notes),
    )


def _up_axis(c: object, xyz: np.ndarray) -> tuple[str, str]:
    """Vertical axis: inferred from the body (see :func:`infer_up_axis`), checked against ``POINT:Y_SCREEN``.

    Returns (axis, source) where source is 'file+data' when the file's declaration agrees,
    'data (file says ..)' when it does not (Qualisys writes Y_SCREEN '-Z' for a +Z-up world).
    """
    try:
        # c: an ezc3d object (no type information) or anything else (the except below)
        ys = c["parameters"]["POINT"]["Y_SCREEN"]["value"][0].strip().upper()  # type: ignore[index]
    except (KeyError, IndexError, AttributeError, TypeError):  # TypeError: no ezc3d object (raw read)
        ys = ""
    data_up = infer_up_axis(xyz)
    if len(ys) == 2 and ys[0] in "+-" and ys[1] in "XYZ":
        return data_up, "file+data" if ys == data_up else f"data (file's Y_SCREEN says {ys})"
    return data_up, "data"


def write_c3d(data: MarkerData, path: str | Path, residuals: np.ndarray | None = None) -> None:
    """Write ``data`` as a float C3D in mm; missing samples get residual -1.

    residuals : optional (T, K) float; non-negative values for present samples.
    """
    import ezc3d

    T, K = data.n_frames, data.n_markers
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [float(data.rate_hz)]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(data.labels)
    c.add_parameter("POINT", "UNITS", ["mm"])
    c.add_parameter("POINT", "Y_SCREEN", [data.up_axis])
    c["header"]["points"]["first_frame"] = max(int(data.first_frame) - 1, 0)  # ezc3d counts from 0, the file from 1
    p = np.ones((4, K, T))
    xyz = np.nan_to_num(np.transpose(data.positions, (2, 1, 0)), nan=0.0)
    p[:3] = xyz
    present = np.isfinite(data.positions).all(axis=2).T
    res = np.zeros((1, K, T)) if residuals is None else np.asarray(residuals, dtype=np.float64).T[None].copy()
    res[0][~present] = -1.0
    c["data"]["points"] = p
    c["data"]["meta_points"]["residuals"] = res
    c.write(str(path))
