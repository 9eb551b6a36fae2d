"""`hil profile preview`: a profile file -> its series (CSV), statistics, envelope margins and a plot.

Statistics are of the steady part (without the fade-in and fade-out): Hs = 4 std(z),
Tp from the peak of the Welch spectrum (``platform_motion.sea_state.peak_period_s``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import platform_motion as pm
from hil.config import ConfigError
from hil.scenario.profile_files import (
    load_mcap_record,
    load_profile_file,
    resolve_profile_path,
)
from platform_motion.profile_spec import (
    MotionSeries,
    ProfileSpec,
    build_profile,
    check_motion,
    envelope_margins,
    sample_motion,
)
from platform_motion.sea_state import SeriesStatistics, series_statistics

PLATFORMS = {
    "EM1500": (pm.EM1500_GEOMETRY, pm.EM1500_ENVELOPE),
    "EM8000": (pm.EM8000_GEOMETRY, pm.EM8000_ENVELOPE),
}
DEFAULT_PREVIEW_S = 120.0  # preview length of a profile that runs until cancelled


@dataclass(frozen=True)
class Preview:
    spec: ProfileSpec
    profile: pm.HeaveProfile
    series: MotionSeries
    statistics: SeriesStatistics | None  # None when the steady part is too short
    margins: dict[str, float]
    violation: pm.EnvelopeViolation | None
    rms: dict[str, float]  # per DOF over the steady part (m or rad); empty when it is too short


def preview(spec: ProfileSpec, base_dir: Path, *, platform: str, duration_s: float | None, rate_hz: float) -> Preview:
    """Build, sample and check a profile (the pure work behind the command)."""
    geometry, envelope = PLATFORMS[platform]
    profile = build_profile(spec, base_dir=base_dir, mcap_loader=load_mcap_record)
    end_s = duration_s if duration_s is not None else (
        profile.duration_s if math.isfinite(profile.duration_s) else DEFAULT_PREVIEW_S
    )
    t = np.arange(int(math.floor(end_s * rate_hz + 1e-9)) + 1) / rate_hz
    series = sample_motion(profile, geometry, t)
    steady_from = spec.start_s + spec.ramp_s
    steady_to = min(end_s, profile.duration_s - spec.ramp_s)
    steady = (t >= steady_from) & (t <= steady_to)
    statistics, rms = None, {}
    if np.count_nonzero(steady) >= 64:
        statistics = series_statistics(
            series.pose[steady, 2], series.velocity[steady, 2], series.acceleration[steady, 2], rate_hz
        )
        rms = dict(zip(pm.DOF_NAMES, np.sqrt(np.mean(series.pose[steady] ** 2, axis=0)).tolist()))
    return Preview(spec, profile, series, statistics, envelope_margins(envelope, geometry, series),
                   check_motion(envelope, geometry, profile, rate_hz, end_s), rms)


def write_csv(path: Path, series: MotionSeries) -> None:
    columns = ["t_s", "z_m", "zd_mps", "zdd_mps2"]
    columns += [f"pose_{dof}" for dof in pm.DOF_NAMES] + [f"vel_{dof}" for dof in pm.DOF_NAMES]
    columns += [f"acc_{dof}" for dof in pm.DOF_NAMES] + [f"leg{i}_m" for i in range(pm.LEG_COUNT)]
    data = np.column_stack([
        series.t_s, series.pose[:, 2], series.velocity[:, 2], series.acceleration[:, 2],
        series.pose, series.velocity, series.acceleration, series.leg_lengths_m,
    ])
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, data, delimiter=",", header=",".join(columns), comments="", fmt="%.9g")


def write_png(path: Path, result: Preview, platform: str, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    geometry, envelope = PLATFORMS[platform]
    s = result.series
    others = [j for j, dof in enumerate(pm.DOF_NAMES) if dof != "heave" and np.any(s.pose[:, j] != 0.0)]
    fig, axes = plt.subplots(5 if others else 4, 1, figsize=(10, 11 if others else 9), sharex=True)
    for ax, values, limit, label in (
        (axes[0], s.pose[:, 2], envelope.heave.position, "heave z (m)"),
        (axes[1], s.velocity[:, 2], envelope.heave.velocity, "rate (m/s)"),
        (axes[2], s.acceleration[:, 2], envelope.heave.acceleration, "accel (m/s²)"),
    ):
        ax.plot(s.t_s, values, lw=0.8)
        for sign in (-1.0, 1.0):
            ax.axhline(sign * limit, color="r", lw=0.8, ls="--")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[3].plot(s.t_s, s.leg_lengths_m, lw=0.6)
    for bound in (geometry.leg_min_m, geometry.leg_max_m):
        axes[3].axhline(bound, color="r", lw=0.8, ls="--")
    axes[3].set_ylabel("legs (m)")
    axes[3].grid(True, alpha=0.3)
    if others:  # the rest of the pose: translations in mm (left axis), angles in deg (right axis)
        angles = axes[4].twinx()
        for j in others:
            dof = pm.DOF_NAMES[j]
            rotational = dof in ("roll", "pitch", "yaw")
            ax, values = (angles, np.degrees(s.pose[:, j])) if rotational else (axes[4], 1000.0 * s.pose[:, j])
            ax.plot(s.t_s, values, lw=0.8, ls="--" if rotational else "-", color=f"C{j}", label=dof)
        axes[4].set_ylabel("surge, sway (mm)")
        angles.set_ylabel("roll, pitch, yaw (deg, dashed)")
        handles, labels = (a + b for a, b in zip(axes[4].get_legend_handles_labels(), angles.get_legend_handles_labels()))
        axes[4].legend(handles, labels, loc="upper right", fontsize=8, ncol=len(others))
        axes[4].grid(True, alpha=0.3)
    axes[-1].set_xlabel("profile time (s)")
    stats = result.statistics
    subtitle = f"Hs {stats.hs_m:.3f} m, Tp {stats.tp_s:.2f} s" if stats else ""
    fig.suptitle(f"{title} on {platform}  {subtitle}")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def format_report(result: Preview, platform: str) -> str:
    label = getattr(result.profile, "label", "")
    lines = [f"profile {result.spec.kind}: {type(result.profile).__name__}{f' ({label})' if label else ''}, "
             f"{len(result.series.t_s)} samples to t = {result.series.t_s[-1]:.6g} s"]
    stats = result.statistics
    if stats is not None:
        lines += [
            f"Hs (4 std z)        {stats.hs_m:.4f} m",
            f"Tp (Welch peak)     {stats.tp_s:.4f} s",
            f"z min / max         {stats.z_min_m:+.4f} / {stats.z_max_m:+.4f} m",
            f"peak |rate|         {stats.rate_peak_mps:.4f} m/s",
            f"peak |accel|        {stats.accel_peak_mps2:.4f} m/s^2",
        ]
    if result.rms and any(abs(v) > 0.0 for dof, v in result.rms.items() if dof != "heave"):
        parts = [f"{dof} {math.degrees(v):.3f} deg" if dof in ("roll", "pitch", "yaw") else f"{dof} {v * 1000.0:.1f} mm"
                 for dof, v in result.rms.items()]
        lines.append(f"RMS (steady part)   {', '.join(parts)}")
    lines.append(f"envelope margins on {platform} (limit - peak; negative = beyond):")
    for key, value in result.margins.items():
        dof = key.split(".")[0]
        unit = "m" if key == "stroke" else ("rad" if dof in ("roll", "pitch", "yaw") else "m")
        unit += {"position": "", "velocity": "/s", "acceleration": "/s^2"}.get(key.split(".")[-1], "")
        lines.append(f"  {key:<22} {value:+.4g} {unit}")
    lines.append("envelope: OK" if result.violation is None else f"envelope: REFUSED: {result.violation.describe()}")
    return "\n".join(lines)


def cmd_preview(args) -> int:
    path = resolve_profile_path(args.profile)
    spec, base_dir = load_profile_file(str(path))
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0.0):
        raise ConfigError("--duration", None, f"must be a finite number of seconds > 0, got {args.duration!r}")
    result = preview(spec, base_dir, platform=args.platform, duration_s=args.duration, rate_hz=args.rate_hz)
    print(format_report(result, args.platform))
    if args.out:
        write_csv(Path(args.out), result.series)
        print(f"series written to {args.out}")
    if args.png:
        write_png(Path(args.png), result, args.platform, path.name.removesuffix(".toml"))
        print(f"plot written to {args.png}")
    if result.violation is not None:
        raise pm.EnvelopeError(result.violation)
    return 0
