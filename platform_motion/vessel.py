"""A vessel's RAO table (five DOF, head to bow seas) and the ship motion it makes of a sea state.

``VesselRaos`` is an RAO table: for each heading and frequency, the amplitude and phase of surge,
sway, heave (m per m of wave amplitude), roll and pitch (rad per m) at the motion reference
point (midship, waterline). Phases lead the wave elevation at that point: a wave component
``a sin(w t + phi)`` moves DOF j by ``a |H_j| sin(w t + phi + phase_j)``. Between frequency rows the
amplitude and the unwrapped phase are interpolated linearly; a heading must be one of the table's
(interpolating across headings would average phases of different waves). Headings: the direction
the waves travel from the bow towards port, 180 = head seas (``platform_motion.hull_rao``).

Froude scaling 1:N (``froude_scaled``): frequencies * sqrt(N); m/m ratios unchanged; rad/m
ratios * N (an angle is the same at every scale, the wave amplitude under it is N times smaller:
1 deg/m at full scale is 1 deg per (m / N), so 10 deg/m on a 1:10 model).

``vessel_motion`` turns discretised waves (``sea_state.wave_components``, full scale) into a
``VesselMotion``, a ``PoseProfile`` at platform scale faded in and out like ``MultiSineHeave``.
Yaw stays zero (not in the table).

CSV format (``parse_rao_csv``, ``format_rao_csv``): ``#`` comment lines (the table's source goes
there), a header ``heading_deg, frequency_hz, surge_m_per_m, surge_phase_deg, sway_m_per_m,
sway_phase_deg, heave_m_per_m, heave_phase_deg, roll_deg_per_m, roll_phase_deg, pitch_deg_per_m,
pitch_phase_deg``, rows grouped by heading, every heading on the same increasing frequencies.
"""

from __future__ import annotations

import csv
import io
import math
import os
from dataclasses import KW_ONLY, dataclass, field
from pathlib import Path

import numpy as np

from platform_motion.pose import Pose, PoseAcceleration, PoseVelocity
from platform_motion.profiles import HeaveSample, PoseSample, ProfileError, fade_window, fade_window_array
from platform_motion.sea_state import WaveComponents, check_scale

VESSEL_DOFS: tuple[str, ...] = ("surge", "sway", "heave", "roll", "pitch")  # pose.DOF_NAMES without yaw
ROTATIONAL = frozenset(("roll", "pitch"))
DATA_DIR = Path(__file__).resolve().parent / "data"
CSV_COLUMNS: tuple[str, ...] = ("heading_deg", "frequency_hz") + tuple(
    name
    for dof in VESSEL_DOFS
    for name in (f"{dof}_{'deg' if dof in ROTATIONAL else 'm'}_per_m", f"{dof}_phase_deg")
)


class RaoTableError(ProfileError):
    """An RAO table that cannot be used: names the source and the line, column or value at fault."""


@dataclass(frozen=True, eq=False)
class VesselRaos:
    """An RAO table (see the module docstring); arrays are (heading, DOF in ``VESSEL_DOFS``, frequency)."""

    headings_deg: tuple[float, ...]
    frequency_hz: tuple[float, ...]
    amplitude: np.ndarray  # m/m (surge, sway, heave) or rad/m (roll, pitch)
    phase_rad: np.ndarray  # lead over the wave elevation at the reference point
    source: str = "<table>"
    comments: tuple[str, ...] = field(default=(), repr=False)  # the file's comment lines (provenance)

    def __post_init__(self) -> None:
        f = np.asarray(self.frequency_hz, dtype=float)
        shape = (len(self.headings_deg), len(VESSEL_DOFS), len(f))
        if len(f) < 2 or len(self.headings_deg) < 1:
            raise RaoTableError(f"{self.source}: a table needs >= 1 heading and >= 2 frequencies")
        if np.shape(self.amplitude) != shape or np.shape(self.phase_rad) != shape:
            raise RaoTableError(f"{self.source}: amplitude and phase must have shape {shape}")
        if not (np.all(np.isfinite(self.amplitude)) and np.all(np.isfinite(self.phase_rad)) and np.all(np.isfinite(f))):
            raise RaoTableError(f"{self.source}: every entry must be a finite number")
        if f[0] <= 0.0 or np.any(np.diff(f) <= 0.0):
            raise RaoTableError(f"{self.source}: frequency_hz must be > 0 and strictly increasing")
        if np.any(np.asarray(self.amplitude) < 0.0):
            raise RaoTableError(f"{self.source}: amplitudes must be >= 0")
        if len(set(self.headings_deg)) != len(self.headings_deg):
            raise RaoTableError(f"{self.source}: a heading appears twice")

    @property
    def band_hz(self) -> tuple[float, float]:
        return self.frequency_hz[0], self.frequency_hz[-1]

    def heading_index(self, heading_deg: float) -> int:
        for index, heading in enumerate(self.headings_deg):
            if abs(heading - heading_deg) < 1e-9:
                return index
        have = ", ".join(f"{h:g}" for h in self.headings_deg)
        raise RaoTableError(f"{self.source}: no heading {heading_deg:g} deg in the table; it has {have} deg")

    def response(self, heading_deg: float, frequency_hz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Amplitude and phase (DOF, frequency) at ``frequency_hz``, which must lie inside the table."""
        f = np.asarray(frequency_hz, dtype=float)
        low, high = self.band_hz
        if len(f) and (f.min() < low - 1e-12 or f.max() > high + 1e-12):
            raise RaoTableError(
                f"{self.source}: the table covers {low:g}-{high:g} Hz; the sea reaches "
                f"{f.min():.4g}-{f.max():.4g} Hz (narrow band_ratio, or use a table that covers it)"
            )
        i = self.heading_index(heading_deg)
        unwrapped = np.unwrap(self.phase_rad[i], axis=1)
        amplitude = np.array([np.interp(f, self.frequency_hz, row) for row in self.amplitude[i]])
        phase = np.array([np.interp(f, self.frequency_hz, row) for row in unwrapped])
        return amplitude, phase

    def froude_scaled(self, scale: float) -> VesselRaos:
        """The table at model scale 1:scale: frequencies * sqrt(N), rad/m * N, m/m and phases unchanged."""
        check_scale(scale)
        factor = np.array([scale if dof in ROTATIONAL else 1.0 for dof in VESSEL_DOFS])[None, :, None]
        return VesselRaos(self.headings_deg, tuple(f * math.sqrt(scale) for f in self.frequency_hz),
                          self.amplitude * factor, self.phase_rad.copy(), f"{self.source} at 1:{scale:g}",
                          self.comments)


def parse_rao_csv(text: str, source: str = "<csv>") -> VesselRaos:
    """A ``VesselRaos`` from CSV text (format in the module docstring)."""
    lines = text.splitlines()
    comments = tuple(line[1:].strip() for line in lines if line.lstrip().startswith("#"))
    numbered = [(n, row) for n, row in enumerate(csv.reader(io.StringIO(text)), start=1)
                if row and not row[0].lstrip().startswith("#")]
    if not numbered:
        raise RaoTableError(f"{source}: empty table; expected a header {', '.join(CSV_COLUMNS)}")
    header_line, header = numbered[0]
    header = [name.strip() for name in header]
    if tuple(header) != CSV_COLUMNS:
        missing = [c for c in CSV_COLUMNS if c not in header]
        extra = [c for c in header if c not in CSV_COLUMNS]
        detail = (f"missing {', '.join(missing)}" if missing
                  else f"unknown {', '.join(extra)}" if extra else "out of order")
        raise RaoTableError(f"{source}: line {header_line}: header {detail}; expected {', '.join(CSV_COLUMNS)}")
    by_heading: dict[float, list[tuple[int, list[float]]]] = {}
    for line_no, row in numbered[1:]:
        if len(row) != len(CSV_COLUMNS):
            raise RaoTableError(f"{source}: line {line_no}: {len(row)} values, expected {len(CSV_COLUMNS)}")
        values = []
        for name, cell in zip(CSV_COLUMNS, row):
            where = f"{source}: line {line_no}: column {name!r}"
            try:
                number = float(cell)
            except ValueError:
                raise RaoTableError(f"{where} is {cell.strip()!r}, not a number") from None
            if not math.isfinite(number):
                raise RaoTableError(f"{where} is {cell.strip()!r}, not a finite number")
            if name.endswith("_per_m") and number < 0.0:
                raise RaoTableError(f"{where} is {number!r}; an amplitude is >= 0")
            values.append(number)
        by_heading.setdefault(values[0], []).append((line_no, values))
    if not by_heading:
        raise RaoTableError(f"{source}: no rows after the header")
    headings = tuple(by_heading)
    first = by_heading[headings[0]]
    frequencies = [v[1] for _, v in first]
    for k in range(1, len(frequencies)):
        if not frequencies[k] > frequencies[k - 1]:
            raise RaoTableError(f"{source}: line {first[k][0]}: frequency_hz must increase within a heading")
    for heading in headings[1:]:
        rows = by_heading[heading]
        if [v[1] for _, v in rows] != frequencies:
            raise RaoTableError(f"{source}: line {rows[0][0]}: heading {heading:g} deg is not on the frequencies "
                                f"of heading {headings[0]:g} deg; every heading needs the same rows")
    data = np.array([[v[2:] for _, v in by_heading[h]] for h in headings])  # (heading, frequency, 10)
    amplitude = np.transpose(data[:, :, 0::2], (0, 2, 1)).copy()
    phase = np.radians(np.transpose(data[:, :, 1::2], (0, 2, 1)))
    rotational = [j for j, dof in enumerate(VESSEL_DOFS) if dof in ROTATIONAL]
    amplitude[:, rotational, :] = np.radians(amplitude[:, rotational, :])
    return VesselRaos(headings, tuple(frequencies), amplitude, phase, source, comments)


def format_rao_csv(raos: VesselRaos, comments: tuple[str, ...] = ()) -> str:
    """CSV text of a table (``parse_rao_csv`` reads it back to within the 7 significant digits written)."""
    out = io.StringIO()
    for line in comments:
        out.write(f"# {line}".rstrip() + "\n")
    out.write(",".join(CSV_COLUMNS) + "\n")
    for i, heading in enumerate(raos.headings_deg):
        for n, frequency in enumerate(raos.frequency_hz):
            cells = [f"{heading:g}", f"{frequency:g}"]
            for j, dof in enumerate(VESSEL_DOFS):
                amplitude = raos.amplitude[i, j, n]
                amplitude = math.degrees(amplitude) if dof in ROTATIONAL else amplitude
                phase = math.degrees(raos.phase_rad[i, j, n]) if amplitude > 0.0 else 0.0
                cells += [f"{amplitude:.7g}", f"{phase:.7g}"]
            out.write(",".join(cells) + "\n")
    return out.getvalue()


def load_rao_csv(path: str | os.PathLike[str]) -> VesselRaos:
    """``parse_rao_csv`` of a file; an unreadable file is a ``RaoTableError`` naming it."""
    source = os.fspath(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise RaoTableError(f"{source}: cannot read the RAO table: {exc}") from None
    return parse_rao_csv(text, source)


def shipped_tables() -> tuple[str, ...]:
    return tuple(sorted(p.stem for p in DATA_DIR.glob("*.csv")))


def resolve_rao_table(name_or_path: str, base_dir: str | os.PathLike[str] = ".") -> Path:
    """A table file: a path relative to ``base_dir`` (ending in .csv), or the name of a shipped one."""
    if name_or_path.endswith(".csv"):
        return Path(base_dir) / name_or_path
    shipped = DATA_DIR / f"{name_or_path}.csv"
    if shipped.exists():
        return shipped
    raise RaoTableError(f"{name_or_path!r}: no shipped RAO table of that name (shipped: {', '.join(shipped_tables())}; "
                        "a file of your own ends in .csv)")


@dataclass(frozen=True)
class VesselMotion:
    """Ship motion as sums of sines, one set per DOF on the same wave components, faded in and out.

    ``amplitudes`` (5, n): m or rad per component (platform scale); ``phases_rad`` (5, n) the
    response phases (wave phase plus RAO phase); ``frequencies_hz`` (n,) platform scale. Yaw is zero.
    """

    frequencies_hz: tuple[float, ...]
    amplitudes: tuple[tuple[float, ...], ...]
    phases_rad: tuple[tuple[float, ...], ...]
    _: KW_ONLY
    ramp_s: float
    start_s: float = 0.0
    duration_s: float = math.inf
    label: str = ""  # e.g. "osv-80m, heading 180 deg" (what the preview prints)

    def __post_init__(self) -> None:
        w = 2.0 * math.pi * np.asarray(self.frequencies_hz, dtype=float)
        a = np.asarray(self.amplitudes, dtype=float)
        p = np.asarray(self.phases_rad, dtype=float)
        n = len(w)
        if n < 1 or a.shape != (len(VESSEL_DOFS), n) or p.shape != (len(VESSEL_DOFS), n):
            raise ProfileError(f"VesselMotion: need amplitudes and phases of shape (5, {n}) for {n} frequencies")
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(a)) and np.all(np.isfinite(p))):
            raise ProfileError("VesselMotion: every frequency, amplitude and phase must be finite")
        if np.any(w <= 0.0) or np.any(a < 0.0):
            raise ProfileError("VesselMotion: frequencies must be > 0 and amplitudes >= 0")
        if not (math.isfinite(self.ramp_s) and self.ramp_s > 0.0):
            raise ProfileError(f"VesselMotion: ramp_s must be finite and > 0, got {self.ramp_s!r}")
        if not (math.isfinite(self.start_s) and self.start_s >= 0.0):
            raise ProfileError(f"VesselMotion: start_s must be finite and >= 0, got {self.start_s!r}")
        if not self.duration_s >= self.start_s + 2.0 * self.ramp_s:
            raise ProfileError(f"VesselMotion: duration_s ({self.duration_s!r} s) must leave room for the fade-in and "
                               f"fade-out: at least start_s + 2 * ramp_s = {self.start_s + 2.0 * self.ramp_s} s")
        # sum_j A sin(wt + p) = (A cos p) . sin(wt) + (A sin p) . cos(wt): value, rate and acceleration of
        # all five DOF are one (15, 2n) matrix times [sin(wt), cos(wt)] per sample
        c, s = a * np.cos(p), a * np.sin(p)
        object.__setattr__(self, "_w", w)
        object.__setattr__(self, "_c", c)
        object.__setattr__(self, "_s", s)
        object.__setattr__(self, "_m", np.block([[c, s], [-s * w, c * w], [-c * w * w, -s * w * w]]))

    def _carrier(self, t_s: float) -> np.ndarray:
        """(3, 5): value, rate, acceleration of each DOF, unwindowed."""
        angle = self._w * (t_s - self.start_s)
        return (self._m @ np.concatenate((np.sin(angle), np.cos(angle)))).reshape(3, len(VESSEL_DOFS))

    def _windowed(self, t_s: float) -> np.ndarray | None:
        if t_s <= self.start_s or t_s >= self.duration_s:
            return None
        x = self._carrier(t_s)
        win, wd, wdd = fade_window(t_s, ramp_s=self.ramp_s, start_s=self.start_s, end_s=self.duration_s)
        x[2] = wdd * x[0] + 2.0 * wd * x[1] + win * x[2]
        x[1] = wd * x[0] + win * x[1]
        x[0] *= win
        return x

    def sample(self, t_s: float) -> HeaveSample:
        x = self._windowed(t_s)
        if x is None:
            return HeaveSample(0.0, 0.0, 0.0)
        return HeaveSample(float(x[0, 2]), float(x[1, 2]), float(x[2, 2]))

    def pose_sample(self, t_s: float) -> PoseSample:
        x = self._windowed(t_s)
        if x is None:
            return PoseSample(Pose(), PoseVelocity(), PoseAcceleration())
        (px, py, pz, pr, pp), (vx, vy, vz, vr, vp), (ax, ay, az, ar, ap) = x.tolist()
        return PoseSample(Pose(px, py, pz, pr, pp, 0.0), PoseVelocity(vx, vy, vz, vr, vp, 0.0),
                          PoseAcceleration(ax, ay, az, ar, ap, 0.0))

    def sample_array(self, t_s: np.ndarray, chunk: int = 2048) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pose, rate, acceleration (n, 5) in ``VESSEL_DOFS`` order at every time (same values as ``pose_sample``)."""
        t = np.asarray(t_s, dtype=float)
        out = [np.zeros((len(t), len(VESSEL_DOFS))) for _ in range(3)]
        w, c, s = self._w, self._c, self._s
        for lo in range(0, len(t), chunk):
            angle = np.outer(t[lo: lo + chunk] - self.start_s, w)
            sin, cos = np.sin(angle), np.cos(angle)
            out[0][lo: lo + chunk] = sin @ c.T + cos @ s.T
            out[1][lo: lo + chunk] = cos @ (c * w).T - sin @ (s * w).T
            out[2][lo: lo + chunk] = -(sin @ (c * w * w).T + cos @ (s * w * w).T)
        win, wd, wdd = (v[:, None] for v in fade_window_array(t, ramp_s=self.ramp_s, start_s=self.start_s,
                                                              end_s=self.duration_s))
        x, xd, xdd = out
        result = (win * x, wd * x + win * xd, wdd * x + 2.0 * wd * xd + win * xdd)
        outside = (t <= self.start_s) | (t >= self.duration_s)
        for array in result:
            array[outside] = 0.0
        return result


def at_point(amplitude: np.ndarray, phase_rad: np.ndarray, point_m: tuple[float, float, float]
             ) -> tuple[np.ndarray, np.ndarray]:
    """RAOs (DOF, frequency) of the reference point moved to ``point_m`` (x, y, z in ship axes, m).

    Linear rigid-body transfer (small angles, yaw zero): surge + z pitch, sway - z roll,
    heave + y roll - x pitch; roll and pitch are the same everywhere on the ship.
    """
    x, y, z = (float(v) for v in point_m)
    if not all(math.isfinite(v) for v in (x, y, z)):
        raise ProfileError(f"vessel point_m must be three finite numbers, got {point_m!r}")
    if x == y == z == 0.0:
        return amplitude, phase_rad
    h = amplitude * np.exp(1j * phase_rad)
    surge, sway, heave, roll, pitch = h
    moved = np.array([surge + z * pitch, sway - z * roll, heave + y * roll - x * pitch, roll, pitch])
    return np.abs(moved), np.angle(moved)


def vessel_motion(
    waves: WaveComponents,
    raos: VesselRaos,
    heading_deg: float,
    *,
    scale: float,
    ramp_s: float,
    start_s: float = 0.0,
    duration_s: float = math.inf,
    point_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
    label: str = "",
) -> VesselMotion:
    """The ship motion of full-scale ``waves`` through the full-scale table ``raos``, Froude-scaled 1:``scale``.

    ``point_m``: the deck point whose motion the platform makes (the crane's base), full scale, from
    the table's reference point in ship axes (``at_point``).
    Lengths / N, angles unchanged, frequencies * sqrt(N); the same as ``raos.froude_scaled(N)`` applied to
    the scaled waves (tests/test_vessel.py). ``ramp_s``, ``start_s``, ``duration_s`` are platform times.
    """
    check_scale(scale)
    ratio, lead = at_point(*raos.response(heading_deg, waves.frequencies_hz), point_m)
    length = np.array([1.0 if dof in ROTATIONAL else 1.0 / scale for dof in VESSEL_DOFS])[:, None]
    amplitudes = waves.amplitudes_m[None, :] * ratio * length
    phases = waves.phases_rad[None, :] + lead
    return VesselMotion(
        tuple(float(f) for f in waves.frequencies_hz * math.sqrt(scale)),
        tuple(tuple(float(v) for v in row) for row in amplitudes),
        tuple(tuple(float(v) for v in row) for row in phases),
        ramp_s=ramp_s, start_s=start_s, duration_s=duration_s, label=label,
    )
