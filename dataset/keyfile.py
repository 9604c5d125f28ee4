"""The pseudonym key: which published pseudonym stands for which subject id (the lab keeps it; never exported).

A YAML file::

    kinlab_pseudonyms: 1
    subjects:          # subject id as recorded -> pseudonym in the release (stable across releases)
      S1: P031
      S2: P418
    names:             # optional: other names no release may contain (real names, operators, hosts)
      - Jane Doe
      - labpc-07

``load_key`` refuses a missing file (naming it and how to make one), two subjects mapped to one
pseudonym, a pseudonym that is also a subject id, a pseudonym that cannot be a folder name.
``extend_key`` adds subjects the key does not know yet (random unused pseudonyms, rng injected) and
never changes an existing mapping.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dataset.errors import KeyFileError

PSEUDONYM_RE = re.compile(r"^[A-Za-z0-9_-]{1,16}$")


@dataclass(frozen=True)
class PseudonymKey:
    """subjects: (subject id, pseudonym) pairs, sorted; names: other names never to publish."""

    path: str
    subjects: tuple[tuple[str, str], ...]
    names: tuple[str, ...] = ()

    def pseudonym(self, subject: str) -> str:
        for s, p in self.subjects:
            if s == subject:
                return p
        raise KeyFileError(
            f"{self.path}: subject {subject!r} has no pseudonym; add it under `subjects:` or run the export "
            "with --add-to-key (adds every new subject with a random unused pseudonym)"
        )

    def secret_names(self) -> tuple[str, ...]:
        """Everything that must not appear in a release: subject ids and the listed names."""
        return tuple(sorted({s for s, _ in self.subjects} | set(self.names)))

    def to_dict(self) -> dict:
        return {"kinlab_pseudonyms": 1, "subjects": dict(self.subjects), "names": list(self.names)}

    @classmethod
    def from_dict(cls, d: dict, path: str) -> PseudonymKey:
        if not isinstance(d, dict) or not isinstance(d.get("subjects", {}), dict):
            raise KeyFileError(f"{path}: not a pseudonym key (a mapping with `subjects: {{S1: P031, …}}`)")
        subs = {str(k): str(v) for k, v in (d.get("subjects") or {}).items()}
        names = d.get("names") or []
        if not isinstance(names, list):
            raise KeyFileError(f"{path}: `names:` must be a list of strings")
        seen: dict[str, str] = {}
        for s, p in sorted(subs.items()):
            if not PSEUDONYM_RE.match(p):
                raise KeyFileError(
                    f"{path}: pseudonym {p!r} of subject {s!r} is not 1-16 letters, digits, '_' or '-' "
                    "(it becomes a folder name in the release)"
                )
            if p in seen:
                raise KeyFileError(
                    f"{path}: subjects {seen[p]!r} and {s!r} both map to pseudonym {p!r}; every subject needs "
                    "its own pseudonym — give one of them another"
                )
            if p in subs and subs[p] != p:
                raise KeyFileError(f"{path}: pseudonym {p!r} (of {s!r}) is also a subject id; choose another")
            if p == s:
                raise KeyFileError(f"{path}: subject {s!r} maps to itself; a pseudonym must differ from the id")
            seen[p] = s
        return cls(path, tuple(sorted(subs.items())), tuple(str(n) for n in names if str(n).strip()))


def load_key(path: Path) -> PseudonymKey:
    """Read and check a key file (see module docstring)."""
    import yaml

    p = Path(path)
    if not p.is_file():
        raise KeyFileError(
            f"pseudonym key {p} not found; write one (`subjects: {{S1: P031, S2: P418}}`) or run the export "
            "with --add-to-key to create it. Keep it with the lab: it is never exported"
        )
    try:
        d = yaml.safe_load(p.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise KeyFileError(f"{p}: not valid YAML ({str(exc).splitlines()[0]})") from None
    return PseudonymKey.from_dict(d, str(p))


def extend_key(path: Path, subjects: list[str], rng: np.random.Generator) -> PseudonymKey:
    """The key at ``path`` (created if absent) with every subject of ``subjects`` in it; written back."""
    import yaml

    p = Path(path)
    key = load_key(p) if p.is_file() else PseudonymKey(str(p), ())
    have = dict(key.subjects)
    new = sorted(set(subjects) - set(have))
    if not new:
        return key
    used = set(have.values()) | set(have) | set(subjects)
    for s in new:
        while True:
            cand = f"P{int(rng.integers(100, 1000))}"
            if cand not in used:
                break
        have[s] = cand
        used.add(cand)
    out = PseudonymKey(str(p), tuple(sorted(have.items())), key.names)
    tmp = p.with_name(p.name + ".part")
    tmp.write_text("# kinlab pseudonym key: stays with the lab, never published\n" + yaml.safe_dump(out.to_dict()))
    tmp.replace(p)
    return out
