"""Profile files: the I/O shell of ``platform_motion.profile_spec``.

The strict TOML loading of a spec (``load_profile_spec`` / ``load_profile_file``, names resolved
against the shipped ``hil/profiles``) and the MCAP loader of recorded motion (``load_mcap_record``),
so that ``platform_motion`` itself reads neither config nor MCAP.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from hil.config import ConfigError, load_toml_file, load_typed
from platform_motion.profile_spec import (
    KIND_KEYS,
    ProfileSpec,
    kind_keys,
)
from platform_motion.recorded import MotionRecord, RecordedMotionError

PROFILE_DIR = Path(__file__).resolve().parents[1] / "profiles"
_ELEMENT = re.compile(r"^([A-Za-z_][A-Za-z0-9_.]*)\[(\d+)\]$")


def load_profile_spec(data: Mapping[str, Any], source: str, prefix: str = "") -> ProfileSpec:
    """A ``ProfileSpec`` from a TOML table; a ``ConfigError`` names the source, the key and what was expected."""
    kind = data.get("kind")
    if isinstance(kind, str) and kind in KIND_KEYS:
        for name in data:
            if name not in KIND_KEYS[kind] and name in ProfileSpec.__dataclass_fields__:
                where = f"{prefix}.{name}" if prefix else name
                raise ConfigError(source, where, f"does not apply to kind {kind!r}; it takes: {kind_keys(kind)}")
    return load_typed(ProfileSpec, data, source=source, prefix=prefix)


def resolve_profile_path(name_or_path: str) -> Path:
    """A profile file, or the name of a shipped one (``hil/profiles/<name>.toml``)."""
    candidate = Path(name_or_path)
    if candidate.exists():
        return candidate
    shipped = PROFILE_DIR / f"{name_or_path}.toml"
    if candidate.suffix != ".toml" and shipped.exists():
        return shipped
    names = ", ".join(sorted(p.stem for p in PROFILE_DIR.glob("*.toml")))
    raise ConfigError(name_or_path, None, f"no such profile file, nor a shipped profile; shipped: {names}")


def load_profile_file(name_or_path: str) -> tuple[ProfileSpec, Path]:
    """The spec in a profile TOML file (its top-level keys), and the directory its relative paths start from."""
    path = resolve_profile_path(name_or_path)
    return load_profile_spec(load_toml_file(path), source=str(path)), path.parent


def load_mcap_record(path: Path, topic: str, field: str, attitude: bool) -> MotionRecord:
    """Recorded heave (``field`` of ``topic``; ``name[i]`` picks an element) and roll/pitch from an MCAP file."""
    from hil.recording.reader import open_recording

    source = f"{path} [{topic}]"
    try:
        stream = open_recording(path).stream(topic)
        t = np.asarray(stream["header.t"], dtype=float)
        match = _ELEMENT.match(field)
        z = np.asarray(stream[match.group(1)], dtype=float)[:, int(match.group(2))] if match else np.asarray(
            stream[field], dtype=float
        )
        rpy = np.asarray(stream["orientation_rpy"], dtype=float) if attitude else None
    except FileNotFoundError:
        raise RecordedMotionError(f"{path}: no such MCAP file") from None
    except (KeyError, IndexError, ValueError) as exc:
        raise RecordedMotionError(f"{source}: {exc.args[0] if exc.args else exc}") from None
    if z.ndim != 1:
        raise RecordedMotionError(f"{source}: field {field!r} is not a scalar per message; pick one, e.g. {field}[2]")
    if rpy is not None and (rpy.ndim != 2 or rpy.shape[1] < 2):
        raise RecordedMotionError(f"{source}: orientation_rpy does not hold roll and pitch")
    return MotionRecord(
        tuple(t.tolist()), tuple(z.tolist()),
        tuple(rpy[:, 0].tolist()) if rpy is not None else None,
        tuple(rpy[:, 1].tolist()) if rpy is not None else None,
        source,
    )


