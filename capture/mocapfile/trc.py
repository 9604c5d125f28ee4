"""TRC (Motion Analysis track row column, text) reader and writer.

Layout of a TRC file::

    PathFileType  4  (X/Y/Z)  name
    DataRate CameraRate NumFrames NumMarkers Units OrigDataRate OrigDataStartFrame OrigNumFrames
    <values of line 2>
    Frame#  Time  M1 <tab><tab> M2 ...
            X1 Y1 Z1 X2 Y2 Z2 ...
    <blank line, optional>
    rows: frame number, time, then X Y Z per marker

A missing sample is written as empty fields or as an all-zero triplet (both
conventions exist in the wild; DM_ngait_og1_new.trc has ``-0 0 0``); both read
as NaN, and so does a literal ``nan``. Frame numbers are kept as written (``first_frame``
is the first row's Frame#). Header fields separated by empty tab columns (some OpenSim
examples) pair up in order. Impossible values are refused (docs/postproc.md, "Reading"): a
DataRate outside 1 Hz..100 kHz, a coordinate that is inf or beyond ±100 m, a Units field the
numbers contradict.
"""

from __future__ import annotations

from itertools import chain
from pathlib import Path

import numpy as np

from capture.errors import MocapFileError, UnitsError
from capture.mocapfile.markers import MarkerData, check_coordinates, check_rate, infer_up_axis, unit_factor

_REQUIRED_KEYS = ("DataRate", "NumFrames", "NumMarkers", "Units")


def _fail(path: Path, what: str, fix: str = "re-export the file from the MOCAP software") -> MocapFileError:
    return MocapFileError(f"{path}: {what}; {fix}")


def read_trc(path: str | Path) -> MarkerData:
    """Read a TRC file into a :class:`MarkerData` (positions in mm, NaN missing)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise MocapFileError(f"{path}: cannot read ({exc.strerror})") from None
    lines = text.splitlines()
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise _fail(path, "not a TRC file (line 1 must start with 'PathFileType', and 5 header lines must follow)")
    keys = lines[1].split("\t")
    vals = lines[2].split("\t")
    hdr = {k.strip(): v.strip() for k, v in zip(keys, vals) if k.strip()}
    k_full = [k.strip() for k in keys if k.strip()]
    v_full = [v.strip() for v in vals if v.strip()]
    if len(k_full) == len(v_full):
        # every key has a value: pair them in order, so that fields separated by empty tab columns
        # in one of the two lines (as in some OpenSim examples) still pair up; with an empty value
        # the counts differ and the columns pair by position
        hdr = dict(zip(k_full, v_full))
    for k in _REQUIRED_KEYS:
        if k not in hdr:
            raise _fail(path, f"header line 2 lacks '{k}'")
    try:
        rate = float(hdr["DataRate"])
        n_frames = int(float(hdr["NumFrames"]))
        n_markers = int(float(hdr["NumMarkers"]))
    except (ValueError, OverflowError):
        raise _fail(
            path,
            "header line 3 has non-numeric or infinite DataRate/NumFrames/NumMarkers "
            f"{[hdr['DataRate'], hdr['NumFrames'], hdr['NumMarkers']]}",
        ) from None
    if n_frames < 0 or n_markers <= 0:
        raise _fail(path, f"header says DataRate={rate}, NumFrames={n_frames}, NumMarkers={n_markers}")
    bad_rate = check_rate(rate, path, "header line 3 DataRate")
    if bad_rate:
        raise MocapFileError(bad_rate)
    units = hdr["Units"]
    factor = unit_factor(units)
    if factor is None:
        raise UnitsError(
            f"{path}: unknown length unit '{units}' in the TRC header (Units); "
            f"kinlab knows {sorted(set(['mm', 'cm', 'm', 'in']))}"
        )
    names = [s.strip() for s in lines[3].split("\t")[2:] if s.strip()]
    if len(names) != n_markers:
        raise _fail(path, f"header says NumMarkers={n_markers} but line 4 names {len(names)} markers")
    if len(set(names)) != len(names):
        dup = sorted({s for s in names if names.count(s) > 1})
        raise _fail(path, f"marker names repeat: {dup}", "rename the markers in the MOCAP software")
    width = 2 + 3 * n_markers
    rows: list[list[str]] = []
    line_no: list[int] = []
    for i in range(5, len(lines)):
        ln = lines[i]
        if not ln.strip():
            continue
        parts = ln.split("\t")
        if len(parts) < width:
            parts = parts + [""] * (width - len(parts))
        elif len(parts) > width:
            if any(p.strip() for p in parts[width:]):
                raise _fail(
                    path, f"line {i + 1} has {len(parts)} fields, expected {width} (2 + 3 x {n_markers} markers)"
                )
            parts = parts[:width]
        rows.append(parts)
        line_no.append(i + 1)
    if len(rows) < n_frames:
        raise _fail(
            path,
            f"truncated: header says {n_frames} frames but the file holds {len(rows)}",
            "the file is incomplete; export it again",
        )
    notes = []
    if len(rows) > n_frames:
        notes.append(f"file holds {len(rows)} rows, header says {n_frames}; read all rows")
    try:
        # fast path: one float() per field over the whole block (empty fields = gaps); a field that
        # float() refuses (whitespace-only, non-numeric) sends the block to the per-row loop below,
        # which reads whitespace-only fields as gaps and names the line of a non-numeric value
        flat = [p if p else "nan" for p in chain.from_iterable(rows)]
        arr = np.array(list(map(float, flat)), dtype=np.float64).reshape(len(rows), width)
    except ValueError:
        arr = _parse_rows(path, rows, line_no, names, width)
    if np.isnan(arr[:, 0]).any():
        r = int(np.flatnonzero(np.isnan(arr[:, 0]))[0])
        raise _fail(path, f"line {line_no[r]}: empty Frame# field")
    fbad = ~((np.abs(arr[:, 0]) < 2**31) & (arr[:, 0] == np.round(arr[:, 0])))
    if fbad.any():
        r = int(np.flatnonzero(fbad)[0])
        raise _fail(path, f"line {line_no[r]}: Frame# {arr[r, 0]:g} is not a frame number (an integer)")
    frames = arr[:, 0].astype(np.int64)
    if np.any(np.diff(frames) != 1):
        r = int(np.flatnonzero(np.diff(frames) != 1)[0]) + 1
        raise _fail(
            path, f"line {line_no[r]}: Frame# {frames[r]} does not follow {frames[r - 1]} (frames must be consecutive)"
        )
    pos = arr[:, 2:].reshape(len(rows), n_markers, 3)
    zero = np.all(pos == 0.0, axis=2)
    pos[zero] = np.nan
    pos[np.isnan(pos).any(axis=2)] = np.nan
    with np.errstate(over="ignore", invalid="ignore"):
        pos *= factor
    complaint = check_coordinates(
        pos, path, units, "header line 3 Units", lambda t, k, a: f"line {line_no[t]}: marker '{names[k]}' {'XYZ'[a]}"
    )
    if complaint:
        raise (UnitsError if complaint[1] else MocapFileError)(complaint[0])
    t0 = arr[0, 1]
    expected_t0 = (frames[0] - 1) / rate
    if np.isfinite(t0) and abs(t0 - expected_t0) > 0.5 / rate:
        notes.append(
            f"Time column starts at {t0:g} s, frame {frames[0]} implies {expected_t0:g} s; "
            f"kinlab times frames by Frame#/DataRate"
        )
    return MarkerData(
        positions=pos,
        labels=tuple(names),
        rate_hz=rate,
        first_frame=int(frames[0]),
        source=str(path),
        source_format="trc",
        source_units=units,
        up_axis=infer_up_axis(pos),
        up_axis_source="data",
        notes=tuple(notes),
    )


def _parse_rows(path: Path, rows: list[list[str]], line_no: list[int], names: list[str], width: int) -> np.ndarray:
    """Row by row: whitespace-only fields are gaps; a non-numeric value is refused naming its line and column."""
    arr = np.empty((len(rows), width), dtype=np.float64)
    for r, parts in enumerate(rows):
        try:
            arr[r] = [float(p) if p.strip() else np.nan for p in parts]
        except ValueError:
            bad = next(j for j, p in enumerate(parts) if p.strip() and not _isfloat(p))
            where = (
                "Frame#"
                if bad == 0
                else "Time"
                if bad == 1
                else f"marker '{names[(bad - 2) // 3]}' {'XYZ'[(bad - 2) % 3]}"
            )
            raise _fail(path, f"line {line_no[r]}: non-numeric value {parts[bad]!r} in {where}") from None
    return arr


def _isfloat(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def write_trc(data: MarkerData, path: str | Path) -> None:
    """Write ``data`` as a TRC file in mm; missing samples as empty fields."""
    path = Path(path)
    T, K = data.n_frames, data.n_markers
    out = [
        f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{data.rate_hz:g}\t{data.rate_hz:g}\t{T}\t{K}\tmm\t{data.rate_hz:g}\t{data.first_frame}\t{T}",
        "Frame#\tTime\t" + "\t".join(f"{n}\t\t" for n in data.labels),
        "\t\t" + "\t".join(f"X{k + 1}\tY{k + 1}\tZ{k + 1}" for k in range(K)),
        "",
    ]
    frames = data.first_frame + np.arange(T)
    p = data.positions
    for t in range(T):
        fields = [str(int(frames[t])), f"{(frames[t] - 1) / data.rate_hz:.6f}"]
        for k in range(K):
            if np.isnan(p[t, k, 0]):
                fields += ["", "", ""]
            else:
                fields += [f"{p[t, k, 0]:.5f}", f"{p[t, k, 1]:.5f}", f"{p[t, k, 2]:.5f}"]
        out.append("\t".join(fields))
    path.write_text("\n".join(out) + "\n", encoding="utf-8")
