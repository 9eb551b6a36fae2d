"""A short-horizon predictor of the deck's motion, fitted online from the motion seen so far.

The controller's loop lags the deck: the valves and cylinders follow a command some 15-20 ms late, and an MRU
delivers its reading a latency (and up to an output period) after the instant it measured. A motion-compensation
controller leads that lag with a prediction of the deck's pose and rates a horizon h ahead, fitted from nothing but
the measurements it has already taken (never the wave generator's future).

Per signal x (surge, heave, deck angle and their three rates, each on its own) a direct h-step linear predictor on
the signal's increments, fitted by exponentially weighted least squares with a small ridge:

    x[n + m] - x[n] ~= sum_i a_i (x[n - i d] - x[n - (i + 1) d]),   i = 0 .. order - 1,

m the horizon and d the tap spacing in control periods (the taps are a decimated window: a sea's components lie far
below the control rate). Predicting the increment, not the value, makes the predictor pass a still or statically
offset deck through as it is; a sum of k sines is predicted exactly by 2k taps (its increments span a 2k-dimensional
space), a sea's narrow band nearly so. The fit is updated every d periods (the six signals in turn) on the pair (target x[n] - x[n - m], the
taps m periods before), the normal equations solved by Cholesky; until `min_fit_s` of fitted data the predictor
passes the measurement through unpredicted (so it never predicts from a model it has not fitted: no NaN at the
start). A non-finite sample starts that signal's fit over.

Pure and deterministic (plain floats, one fixed order of operations): every process layout calls the same `step`
on the same numbers, so `hil sim`'s compiled loop, its Python loop and the lockstep services agree bit for bit.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

MODES = ("off", "ar")
N_SIGNALS = 6  # surge, heave, deck angle, surge rate, heave rate, deck angle rate (ControllerInputs' deck fields)


@dataclass(frozen=True)
class SignalDesign:
    """One signal's predictor, in control periods where it is timing."""

    horizon_periods: int  # m: the predicted increment's reach, the horizon rounded up to whole control periods
    horizon_fraction: float  # horizon / (m dt), in (0, 1]: the share of that increment the prediction adds
    tap_spacing_periods: int  # d: the decimated window's spacing (also how often the fit is updated)
    order: int  # taps
    forgetting: float  # per fit update: the weight old pairs keep (exp(-d dt / memory))
    ridge: float  # relative to the mean diagonal of the normal matrix: conditions near-collinear taps
    min_updates: int  # fit updates before the prediction is used
    phase: int = 0  # the fit updates when (samples + phase) % spacing == 0: the six signals take turns, not one burst

    @property
    def window(self) -> int:
        """Samples the signal must have seen before its first fit update."""
        return self.horizon_periods + self.order * self.tap_spacing_periods + 1


@dataclass(frozen=True)
class PredictorDesign:
    """The six signals' predictors (N_SIGNALS' order; None: that signal passes through unpredicted)."""

    signals: tuple[SignalDesign | None, ...]


def signal_design(horizon_s: float, tap_spacing_periods: int, order: int, memory_s: float, min_fit_s: float,
                  control_dt_s: float, ridge: float = 1e-6) -> SignalDesign:
    """One signal's predictor; ValueError on figures it cannot use.

    A horizon between whole control periods predicts the increment to the next whole one and adds its share
    (linear in between: the loop's lag is often a fraction of a period)."""
    if not (horizon_s > 0.0 and math.isfinite(horizon_s)):
        raise ValueError(f"the horizon must be > 0 s, got {horizon_s!r}")
    if tap_spacing_periods < 1 or order < 1:
        raise ValueError("tap spacing and order must be at least 1")
    if not (memory_s > 0.0 and math.isfinite(memory_s)) or not (min_fit_s >= 0.0 and math.isfinite(min_fit_s)):
        raise ValueError("memory must be > 0 s and min_fit >= 0 s")
    periods = horizon_s / control_dt_s
    m = max(1, int(math.ceil(periods - 1e-9)))
    whole = abs(periods - m) <= 1e-9
    update_dt = tap_spacing_periods * control_dt_s
    return SignalDesign(m, 1.0 if whole else periods / m, tap_spacing_periods, order, math.exp(-update_dt / memory_s),
                        ridge, int(math.ceil(min_fit_s / update_dt)))


def design(horizons_s: tuple[float, float, float], tap_spacing_periods: int, order: int, memory_s: float,
           min_fit_s: float, control_dt_s: float, ridge: float = 1e-6) -> PredictorDesign:
    """The deck's predictor: per axis (surge, heave, deck angle) a horizon for its position and its rate (0: that
    axis unpredicted)."""
    signals = []
    for i in range(N_SIGNALS):
        h = horizons_s[i % 3]
        sd = signal_design(h, tap_spacing_periods, order, memory_s, min_fit_s, control_dt_s, ridge) if h != 0.0 else None
        signals.append(None if sd is None else dataclasses.replace(sd, phase=i % tap_spacing_periods))
    return PredictorDesign(tuple(signals))


class SignalFit(NamedTuple):
    """One signal's predictor: its recent samples (oldest first, at most `window`), the normal equations (lower
    triangle, row by row) and right-hand side, the coefficients, and counts."""

    history: tuple[float, ...]
    normal: tuple[float, ...]
    rhs: tuple[float, ...]
    coefficients: tuple[float, ...]
    samples: int  # since the fit (re)started
    updates: int


UNPREDICTED = SignalFit((), (), (), (), 0, 0)


def signal_start(d: SignalDesign | None) -> SignalFit:
    if d is None:
        return UNPREDICTED
    p = d.order
    return SignalFit((), (0.0,) * (p * (p + 1) // 2), (0.0,) * p, (0.0,) * p, 0, 0)


class PredictorState(NamedTuple):
    signals: tuple[SignalFit, ...]  # N_SIGNALS, in ControllerInputs' deck order (see N_SIGNALS)


def initial_state(d: PredictorDesign) -> PredictorState:
    return PredictorState(tuple(signal_start(sd) for sd in d.signals))


def _taps(history: tuple[float, ...], end: int, spacing: int, order: int) -> list[float]:
    """Increments x[end - i d] - x[end - (i + 1) d], i = 0 .. order - 1 (indices into history)."""
    return [history[end - i * spacing] - history[end - (i + 1) * spacing] for i in range(order)]


def _solve(normal: tuple[float, ...], rhs: tuple[float, ...], p: int, ridge: float) -> tuple[float, ...]:
    """(N + ridge * mean diag(N) I)^-1 rhs by Cholesky; zeros when N carries nothing (a deck that never moved)."""
    diag = [normal[i * (i + 1) // 2 + i] for i in range(p)]
    trace = sum(diag)
    if not trace > 0.0:
        return (0.0,) * p
    lift = ridge * trace / p
    low = [[0.0] * p for _ in range(p)]
    for i in range(p):
        for j in range(i + 1):
            s = normal[i * (i + 1) // 2 + j] + (lift if i == j else 0.0)
            for k in range(j):
                s -= low[i][k] * low[j][k]
            if i == j:
                if not s > 0.0:
                    return (0.0,) * p
                low[i][i] = math.sqrt(s)
            else:
                low[i][j] = s / low[j][j]
    y = [0.0] * p
    for i in range(p):
        s = rhs[i]
        for k in range(i):
            s -= low[i][k] * y[k]
        y[i] = s / low[i][i]
    a = [0.0] * p
    for i in range(p - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, p):
            s -= low[k][i] * a[k]
        a[i] = s / low[i][i]
    return tuple(a)


def signal_step(d: SignalDesign | None, fit: SignalFit, x: float) -> tuple[SignalFit, float]:
    """Take sample x (this period's measurement); return the fit and x's prediction a horizon ahead."""
    if d is None:
        return fit, x
    if not math.isfinite(x):
        return signal_start(d), x
    m, sp, p, window = d.horizon_periods, d.tap_spacing_periods, d.order, d.window
    history = fit.history + (x,) if len(fit.history) < window else fit.history[1:] + (x,)
    samples = fit.samples + 1
    normal, rhs, coefficients, updates = fit.normal, fit.rhs, fit.coefficients, fit.updates
    last = len(history) - 1
    if len(history) == window and (samples + d.phase) % sp == 0:
        phi = _taps(history, last - m, sp, p)
        target = history[last] - history[last - m]
        lam = d.forgetting
        normal = tuple(lam * normal[i * (i + 1) // 2 + j] + phi[i] * phi[j] for i in range(p) for j in range(i + 1))
        rhs = tuple(lam * rhs[i] + phi[i] * target for i in range(p))
        coefficients = _solve(normal, rhs, p, d.ridge)
        updates += 1
    fit = SignalFit(history, normal, rhs, coefficients, samples, updates)
    if updates < d.min_updates or updates == 0:
        return fit, x  # not fitted yet: the measurement as it is
    taps = _taps(history, last, sp, p)
    change = 0.0
    for i in range(p):
        change += coefficients[i] * taps[i]
    return fit, x + d.horizon_fraction * change


def step(d: PredictorDesign, state: PredictorState, deck: tuple[float, ...]) -> tuple[PredictorState, tuple[float, ...]]:
    """One control period: the six deck signals (N_SIGNALS' order) measured now, and their predictions."""
    fits, predicted = [], []
    for sd, fit, x in zip(d.signals, state.signals, deck):
        fit, y = signal_step(sd, fit, x)
        fits.append(fit)
        predicted.append(y)
    return PredictorState(tuple(fits)), tuple(predicted)


def deck_of(inputs) -> tuple[float, float, float, float, float, float]:
    """The six deck signals of a ControllerInputs, in N_SIGNALS' order."""
    return (inputs.surge_m, inputs.heave_m, inputs.deck_angle_rad, inputs.surge_rate_mps, inputs.heave_rate_mps,
            inputs.deck_rate_radps)


def predict_inputs(d: PredictorDesign, state: PredictorState, inputs):
    """The controller's inputs with the deck's pose and rates replaced by their predictions (accelerations as given:
    the law uses heave's only, as the observer's gravity); the predictor's next state."""
    state, (x, z, phi, xd, zd, phid) = step(d, state, deck_of(inputs))
    return state, inputs._replace(surge_m=x, heave_m=z, deck_angle_rad=phi, surge_rate_mps=xd, heave_rate_mps=zd,
                                  deck_rate_radps=phid)
