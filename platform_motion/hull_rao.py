"""Closed-form RAOs of a box-shaped hull at zero speed: the method behind the shipped vessel table.

Heave and pitch follow the closed-form expressions of J. J. Jensen, A. E. Mansour and A. S. Olsen,
"Estimation of ship motions using closed-form expressions", Ocean Engineering 31 (2004) 61-85,
for a homogeneously loaded box of length L, breadth B and draught T, at zero forward speed
(Froude number 0: a crane vessel on DP, encounter frequency = wave frequency). The paper gives
amplitudes; the phases here come from writing the same terms as complex numbers (time factor
``exp(+i w t)``; a positive phase leads the wave elevation at midship):

    k = w^2 / g,  q = -k cos(beta)  (the wave number along the ship),  u = q L / 2
    A = 2 sin(k B / 2) exp(-k T)                 (2-D radiated-wave amplitude ratio of a section)
    D = A^2 / (k B)                              (damping over restoring, b w / c)
    dyn = kappa (1 - k T + i D) / (1 - 2 k T + i D),  kappa = exp(-k T)
    heave = sinc(u) dyn                          (Jensen et al.'s F eta, with its phase)
    pitch = -i q 3 (sin u - u cos u) / u^3 dyn   (rad per m; their G eta; -> the wave slope k for long waves)

The box is homogeneously loaded (radius of gyration L / sqrt(12)) and its added mass equals its
mass, as the paper assumes; that puts the heave and pitch resonance at ``2 k T = 1``.
In oblique seas the integrals over the length take the wave number along the ship (q), the depth
decay kappa the full k (the pressure under the keel decays with k whatever the heading).

Surge and sway are not in the paper. They are the Froude-Krylov force on the box's ends (sides)
with G. I. Taylor's long-wave diffraction correction (the force on mass plus added mass is that
mass times the fluid's acceleration), no restoring and no damping:

    surge = -i cos(beta) (1 - exp(-k T)) / (k T) sinc(q L / 2) sinc(q_y B / 2),  q_y = -k sin(beta)
    sway  = -i sin(beta) (same factor)

which tends to the water particles' horizontal orbit for long waves (a cos beta, 90 deg behind
the elevation in the direction the waves travel).

Roll is a single-DOF oscillator driven by the effective wave slope across the ship,
``-i k sin(beta) exp(-k T / 2) sinc(q L / 2)``, through ``w_n^2 / (w_n^2 - w^2 + 2 i zeta w_n w)``
with an assumed natural period and damping ratio (a ship's roll hangs on its GM and bilge keels,
which no closed form knows). Yaw is left out.

Heading ``beta`` (deg): the direction the waves travel, measured from the bow towards port:
180 head seas, 135-150 bow seas (from the starboard bow), 90 beam seas, 0 following seas.
Head seas give exactly zero sway and roll; bow seas move pitch and surge a little less (the
wave is longer along the ship) and add sway and roll, out of the crane's plane.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from platform_motion.profiles import ProfileError
from platform_motion.vessel import VESSEL_DOFS, VesselRaos

G_MPS2 = 9.80665


@dataclass(frozen=True)
class BoxHull:
    """A ship as a box of the same length, draught and displacement (full scale)."""

    length_m: float  # between perpendiculars
    breadth_m: float  # the ship's moulded breadth
    draught_m: float
    block_coefficient: float  # the box's breadth is block_coefficient * breadth_m (same displacement)
    roll_period_s: float  # natural roll period (assumed: it depends on GM)
    roll_damping_ratio: float  # linearised, bilge keels included (assumed)

    def __post_init__(self) -> None:
        for name in ("length_m", "breadth_m", "draught_m", "roll_period_s", "roll_damping_ratio"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ProfileError(f"BoxHull: {name} must be finite and > 0, got {value!r}")
        if not 0.3 <= self.block_coefficient <= 1.0:
            raise ProfileError(f"BoxHull: block_coefficient must be in [0.3, 1], got {self.block_coefficient!r}")

    @property
    def box_breadth_m(self) -> float:
        return self.block_coefficient * self.breadth_m

    @property
    def heave_period_s(self) -> float:
        """Natural heave (and pitch) period of the box: where 2 k T = 1."""
        return 2.0 * math.pi * math.sqrt(2.0 * self.draught_m / G_MPS2)


def _sinc(u: np.ndarray) -> np.ndarray:
    return np.sinc(u / math.pi)  # numpy's sinc is sin(pi x) / (pi x)


def _pitch_shape(u: np.ndarray) -> np.ndarray:
    """3 (sin u - u cos u) / u^3 (-> 1 as u -> 0; the series below |u| < 1e-3 avoids cancellation)."""
    u = np.asarray(u, dtype=float)
    small = np.abs(u) < 1e-3
    safe = np.where(small, 1.0, u)
    exact = 3.0 * (np.sin(safe) - safe * np.cos(safe)) / safe**3
    return np.where(small, 1.0 - u * u / 10.0, exact)


def _direction(heading_deg: float) -> tuple[float, float]:
    """(cos, sin) of the heading, exact at multiples of 90 deg (head seas give exactly zero sway and roll)."""
    quarter = heading_deg / 90.0
    if quarter == round(quarter):
        return ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))[int(round(quarter)) % 4]
    radians = math.radians(heading_deg)
    return math.cos(radians), math.sin(radians)


def box_hull_raos(hull: BoxHull, frequency_hz: np.ndarray, heading_deg: float) -> dict[str, np.ndarray]:
    """Complex RAOs per ``VESSEL_DOFS`` (m/m for surge, sway, heave; rad/m for roll, pitch) at each frequency."""
    f = np.asarray(frequency_hz, dtype=float)
    if not (np.all(np.isfinite(f)) and np.all(f > 0.0)):
        raise ProfileError("box_hull_raos: frequencies must be finite and > 0")
    if not math.isfinite(heading_deg):
        raise ProfileError(f"box_hull_raos: heading_deg must be finite, got {heading_deg!r}")
    w = 2.0 * math.pi * f
    k = w * w / G_MPS2
    cos_b, sin_b = _direction(heading_deg)
    length, breadth, draught = hull.length_m, hull.box_breadth_m, hull.draught_m
    q = -k * cos_b  # wave number along the ship (positive in head seas)
    q_y = -k * sin_b
    section = 2.0 * np.sin(0.5 * k * breadth) * np.exp(-k * draught)
    damping = section * section / (k * breadth)
    dyn = np.exp(-k * draught) * (1.0 - k * draught + 1j * damping) / (1.0 - 2.0 * k * draught + 1j * damping)
    u = 0.5 * q * length
    heave = _sinc(u) * dyn
    pitch = -1j * q * _pitch_shape(u) * dyn
    horizontal = -1j * (-np.expm1(-k * draught)) / (k * draught) * _sinc(u) * _sinc(0.5 * q_y * breadth)
    surge = horizontal * cos_b
    sway = horizontal * sin_b
    wn = 2.0 * math.pi / hull.roll_period_s
    oscillator = wn * wn / (wn * wn - w * w + 2j * hull.roll_damping_ratio * wn * w)
    roll = -1j * k * sin_b * np.exp(-0.5 * k * draught) * _sinc(u) * oscillator
    return {"surge": surge, "sway": sway, "heave": heave, "roll": roll, "pitch": pitch}


# The shipped table's vessel: a generic platform supply vessel of ~80 m overall (76 m between
# perpendiculars, breadth 18 m, draught 6 m, block coefficient 0.7: main dimensions typical of the
# type, not of one ship). Its roll period of 10 s (GM ~1.8 m, roll radius of gyration 0.38 B) and
# 10 % roll damping are assumptions.
OSV_80M = BoxHull(length_m=76.0, breadth_m=18.0, draught_m=6.0, block_coefficient=0.7,
                  roll_period_s=10.0, roll_damping_ratio=0.10)
OSV_80M_HEADINGS_DEG: tuple[float, ...] = (180.0, 165.0, 150.0, 135.0)
OSV_80M_FREQUENCIES_HZ: tuple[float, ...] = tuple(round(0.02 + 0.005 * i, 3) for i in range(117))  # 0.02-0.6 Hz


def box_hull_table(hull: BoxHull, frequency_hz: tuple[float, ...], headings_deg: tuple[float, ...],
                   source: str = "<box hull>") -> VesselRaos:
    """The RAO table of ``hull`` (amplitude and phase per heading, DOF and frequency)."""
    rows = [box_hull_raos(hull, np.asarray(frequency_hz), h) for h in headings_deg]
    values = np.array([[row[dof] for dof in VESSEL_DOFS] for row in rows])
    return VesselRaos(tuple(headings_deg), tuple(frequency_hz), np.abs(values), np.angle(values), source)


OSV_80M_COMMENTS: tuple[str, ...] = (
    "Generic RAOs of a ~80 m platform supply vessel (osv-80m), full scale, zero speed.",
    "",
    "Source: DERIVED, not measured and not a published table of a real ship. Computed by",
    "platform_motion/hull_rao.py (tools/make_rao_table.py writes this file; tests/test_vessel.py",
    "checks that it still matches) from closed-form estimates for a box-shaped hull:",
    "  heave, pitch: J. J. Jensen, A. E. Mansour, A. S. Olsen, 'Estimation of ship motions using",
    "    closed-form expressions', Ocean Engineering 31 (2004) 61-85 (homogeneously loaded box, Fn = 0),",
    "    phases from the same terms written as complex numbers (the paper gives amplitudes);",
    "  surge, sway: Froude-Krylov force on the box's ends and sides with the long-wave diffraction",
    "    correction (no restoring, no damping);",
    "  roll: one-DOF oscillator driven by the effective wave slope; natural period and damping ASSUMED.",
    "Hull: length between perpendiculars 76 m (about 80 m overall), breadth 18 m, draught 6 m,",
    "  block coefficient 0.70 (box breadth 0.70 x 18 = 12.6 m: same length, draught, displacement);",
    "  box heave/pitch natural period 2 pi sqrt(2 T / g) = 6.95 s; roll period 10 s, damping ratio 0.10.",
    "An estimate of the kind the paper intends for concept studies, not a seakeeping analysis of a hull:",
    "no hull form, no forward speed, no coupling, no yaw, no second-order (drift) motion.",
    "",
    "Conventions: heading_deg = the direction the waves travel, from the bow towards port:",
    "  180 head seas, 150 and 135 bow seas (from the starboard bow). Motion reference point: midship,",
    "  waterline, on the centreline. Axes as platform_motion/pose.py: x forward (surge), y to port (sway),",
    "  z up (heave); positive roll lifts the port side, positive pitch lowers the bow.",
    "  Amplitudes per metre of wave amplitude (m/m; deg/m for roll and pitch); phase_deg = lead over the",
    "  wave elevation at the reference point: a wave a sin(w t + phi) gives a |H| sin(w t + phi + phase).",
    "  Frequencies are full scale; Froude scaling 1:N multiplies them by sqrt(N) and deg/m by N.",
)


def osv_80m_table() -> VesselRaos:
    """The shipped ``platform_motion/data/osv-80m.csv``, computed afresh."""
    return box_hull_table(OSV_80M, OSV_80M_FREQUENCIES_HZ, OSV_80M_HEADINGS_DEG, "osv-80m (box-hull closed form)")
