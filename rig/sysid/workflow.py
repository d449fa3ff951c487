"""The identification workflow behind `rig identify` and `rig estimate-length`.

    result = identify(["recordings/<train>"], method="dmdc", q=50, p=None, ts_s=0.03,
                      out=Path("models/dmdc_q50_ts30.npz"))
    result.model.fit["test"]["nmae"]      # held-out open-loop NMAE per output

The held-out window is the last `test_s` seconds; its error is the thesis's metric: an
open-loop prediction from the initial condition, driven by the recorded input only.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import psutil

from rig import __version__
from rig.analysis.extract import recorded_profile
from rig.control.px4 import ALPHA_REF_RP, FcParams
from rig.errors import RigError
from rig.physics import VEHICLES
from rig.record import load_recording
from rig.sysid.data import IdData, load_id_data
from rig.sysid.dmdc import fit_dmdc
from rig.sysid.havokc import fit_havokc
from rig.sysid.length import AttitudeLoop, convergence, estimate_length, length_from_frequency_hooked
from rig.sysid.metrics import evaluate, open_loop
from rig.sysid.model import LinearModel
from rig.sysid.pareto import (
    ParetoPoint,
    knee,
    pareto_front,
    pareto_search,
    plot_pareto,
    plot_prediction,
)


@dataclass
class IdentifyResult:
    model: LinearModel
    out: Path
    plot: Path | None
    fit_time_s: float
    swing_freq_hz: float | None  # dominant oscillatory eigenvalue of the model
    swing_growth_per_s: float | None = None  # its real part, 1/s: > 0 means the mode grows
    notes: list[str] = field(default_factory=list)  # a ULog's windows and modes


def fit(method: str, train: IdData, q: int, p: int | None) -> LinearModel:
    kw: dict[str, Any] = dict(ts_s=train.ts_s, output_names=train.output_names,
                              input_names=train.input_names, sources=train.sources)
    if method == "dmdc":
        return fit_dmdc(train.y, train.u, q, p, **kw)
    if method == "havokc":
        return fit_havokc(train.y, train.u, q, p, **kw)
    raise RigError(f"--method: expected dmdc or havokc, got {method!r}")


def swing_mode(model: LinearModel, band_hz: tuple[float, float] = (0.3, 3.0)
               ) -> tuple[float, float] | None:
    """(frequency Hz, growth rate 1/s) of the least-damped oscillatory eigenvalue in `band_hz`
    (the swing mode): the continuous-time pole log(lambda) / Ts. A positive growth rate means
    the identified plant is unstable there, and open-loop predictions of it diverge."""
    lam = model.eigvals()
    s = np.log(lam.astype(complex)) / model.ts_s  # continuous-time poles
    f = np.abs(s.imag) / (2 * np.pi)
    ok = (f >= band_hz[0]) & (f <= band_hz[1]) & (np.abs(lam) > 0.5)
    if not np.any(ok):
        return None
    i = np.argmax(np.where(ok, np.abs(lam), -1.0))
    return float(f[i]), float(s[i].real)


def swing_frequency_hz(model: LinearModel, band_hz: tuple[float, float] = (0.3, 3.0)) -> float | None:
    """Frequency of the swing mode (see `swing_mode`)."""
    mode = swing_mode(model, band_hz)
    return None if mode is None else mode[0]


def identify(paths: list[Path], *, method: str, q: int, p: int | None, ts_s: float, out: Path,
             test_s: float = 50.0, axes: str = "n", plot: bool = True,
             ulog: dict[str, str | None] | None = None) -> IdentifyResult:
    """Fit and score a model. `paths` are rig recordings or PX4 ULogs (`ulog`: the options of
    rig/sysid/ulog.py, `payload` and `input_topic`)."""
    if q < 1:
        raise RigError(f"--q: expected a whole number >= 1, got {q}")
    data = load_id_data(list(paths), ts_s=ts_s, axes=axes, ulog=ulog)
    train, test = data.split(test_s)
    check_fit_memory(train, q)
    t0 = time.perf_counter()
    try:
        model = fit(method, train, q, p)
    except ValueError as exc:
        raise RigError(f"identify: {exc}") from None
    fit_time = time.perf_counter() - t0
    model.rig_version = __version__
    model.fit["train_s"] = float(len(train.t) * ts_s)
    model.fit["test_s"] = float(len(test.t) * ts_s)
    model.fit["test"] = evaluate(model, test.y, test.u)
    model.fit["fit_time_s"] = fit_time
    mode = swing_mode(model)
    f_sw, growth = (None, None) if mode is None else mode
    model.fit["swing_freq_hz"] = f_sw
    model.fit["swing_growth_per_s"] = growth
    if data.notes:
        model.fit["ulog_windows"] = list(data.notes)
    out.parent.mkdir(parents=True, exist_ok=True)
    model.save(out)
    plot_path = None
    if plot:
        pred = open_loop(model, test.y, test.u)
        plot_path = out.with_suffix(".png")
        plot_prediction(test.t[pred.index], pred.y_true, pred.y_pred, list(model.output_names), plot_path)
    return IdentifyResult(model, out, plot_path, fit_time, f_sw, growth, list(data.notes))


MAX_DEPTH = 1000
"""Largest q or p a command line may ask for (the profile allows q <= 200)."""

MAX_FIT_FRACTION = 0.5
"""A fit may plan to use at most this fraction of the memory available now."""


def check_fit_memory(train: IdData, q: int) -> None:
    """Refuse a fit whose delay embedding would not fit in memory, before allocating it: the
    Hankel matrix (rows x q (ny + nu)), the SVD's copies of it and its factors."""
    rows = max(0, len(train.t) - q)
    width = q * (train.y.shape[1] + train.u.shape[1])
    need = 8 * (4 * rows * width + 2 * width * width)
    avail = psutil.virtual_memory().available
    if need > MAX_FIT_FRACTION * avail:
        raise RigError(f"identify: q={q} on {len(train.t)} samples would need ~{need / 2**30:.1f} GiB "
                       f"(available {avail / 2**30:.1f} GiB): use a larger --ts or a smaller --q")


def parse_range(text: str, name: str) -> list[int]:
    """`10:80:10` (start:stop:step, stop included), `10,20,50` or `50`; each 1..MAX_DEPTH."""
    bad = f"{name}: expected start:stop:step or a comma list of whole numbers 1..{MAX_DEPTH}, got {text!r}"
    try:
        if ":" in text:
            parts = [int(x) for x in text.split(":")]
            start, stop = parts[0], parts[1]
            step = parts[2] if len(parts) > 2 else 1
            if step <= 0 or len(parts) > 3 or not 1 <= start <= stop <= MAX_DEPTH:
                raise ValueError
            out = list(range(start, stop + 1, step))
        else:
            out = [int(x) for x in text.split(",") if x]
    except ValueError:
        raise RigError(bad) from None
    if not out or not all(1 <= v <= MAX_DEPTH for v in out):
        raise RigError(bad)
    return out


@dataclass
class ParetoResult:
    points: list[ParetoPoint]
    front: list[ParetoPoint]
    knee: ParetoPoint
    csv: Path
    png: Path


def pareto(paths: list[Path], *, method: str, qs: list[int], ps: list[int] | None, ts_s: float,
           out_dir: Path, test_s: float = 50.0, progress: Any = None) -> ParetoResult:
    data = load_id_data(list(paths), ts_s=ts_s)
    train, test = data.split(test_s)
    check_fit_memory(train, max(qs))
    ps_arg: Any = ps if ps else (lambda q: sorted({max(2, q // 2), q, min(2 * q, 4 * q)}))
    points = pareto_search(train.y, train.u, test.y, test.u, qs, ps_arg, method, ts_s=ts_s,
                           progress=progress)
    if not points:
        raise RigError("pareto: no (q, p) point could be fitted")
    front = pareto_front(points)
    k = knee(front)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv = out_dir / f"pareto_{method}.csv"
    names = list(data.output_names)
    with open(csv, "w") as f:
        f.write("q,p,n_states,n_params," + ",".join(f"nmae_{n}" for n in names)
                + ",nmae_mean,fit_time_s,on_front\n")
        for pt in points:
            nm = ",".join(f"{v:.6g}" for v in np.atleast_1d(pt.nmae))
            f.write(f"{pt.q},{pt.p},{pt.n_states},{pt.n_params},{nm},{pt.nmae_mean:.6g},"
                    f"{pt.fit_time_s:.4f},{int(pt in front)}\n")
    png = out_dir / f"pareto_{method}.png"
    plot_pareto(points, front, k, png)
    return ParetoResult(points, front, k, csv, png)


@dataclass
class LengthReport:
    estimate: Any
    convergence: list[Any]
    true_length_m: float | None
    mode_note: str
    true_hook_m: float = 0.0  # the recording's payload.hook_below_m
    hooked_length_m: float | None = None  # corrected for the hook offset given (None: not asked)


def fc_attitude_loop(vehicle_name: str) -> AttitudeLoop:
    """The fc's pitch cascade (PX4 default gains, the rig's alpha_ref) for `hooked_swing_mode`."""
    p = FcParams()
    return AttitudeLoop(inertia_kgm2=VEHICLES[vehicle_name].inertia_kgm2[1], attitude_p=p.pitch_p,
                        rate_p=p.rate_p[1], rate_i=p.rate_i[1], rate_d=p.rate_d[1],
                        alpha_ref=ALPHA_REF_RP)


MIN_SWING_EXTREMA = 6
"""Alternating swing extrema (three cycles) of at least MIN_SWING_PP_DEG peak to peak: fewer,
and the recording has no free swing to read a frequency from (a controller that damps the
payload, as the MPC does within a cycle or two, leaves only its own closed-loop wiggle)."""
MIN_SWING_PP_DEG = 1.0
"""deg, peak to peak: the cable-angle sensor's noise and the loop's ripple stay below it."""


def _check_swings(path: Path, t: np.ndarray, theta: np.ndarray) -> None:
    """One line, not a traceback, when the recording has no swing to read a length from."""
    from rig.analysis.metrics import find_extrema  # noqa: PLC0415 - only this check needs it

    n = len(find_extrema(t, np.degrees(theta), MIN_SWING_PP_DEG).t) if theta.size >= 3 else 0
    if n < MIN_SWING_EXTREMA:
        raise RigError(f"{path}: the recording has no swing to read a length from ({n} swing "
                       f"extrema of {MIN_SWING_PP_DEG:g} deg peak to peak, need "
                       f"{MIN_SWING_EXTREMA}: the payload is damped); a free-swinging run "
                       "would: `rig up profiles/length_probe.yaml`")


def estimate_length_from_recording(path: Path, hook_below_m: float | None = None) -> LengthReport:
    """The FFT cable-length estimate from a recording's cable-angle sensor (fc/odometry);
    with `hook_below_m`, also the length corrected for a hook that far below the CoM."""

    rec = load_recording(path, topics=["fc/odometry"])
    prof = recorded_profile(rec)
    odom = rec.get("fc/odometry")
    if len(odom) < 100:
        raise RigError(f"{path}: too little fc/odometry for a frequency estimate")
    t = np.array([m.stamp_ns for m in odom]) / 1e9
    fs = 1.0 / float(np.median(np.diff(t)))
    keep = t >= t[0] + 1.0
    theta = np.array([m.swing_n for m in odom])[keep]
    _check_swings(path, t[keep], theta)
    M = VEHICLES[prof.vehicle.name].mass_kg
    pl = prof.payload
    m = {"none": 0.0, "single": pl.mass_kg, "double": pl.mass_kg + pl.mass2_kg}[pl.kind]
    windows = [w for w in (10, 20, 30, 45, 60, 90, 120) if w <= len(theta) / fs]
    try:
        est = estimate_length(theta, fs, M, m)
        conv = convergence(theta, fs, M, m, windows)
    except ValueError as exc:  # a window without a peak in the band: say so in one line
        raise RigError(f"{path}: no length from this swing ({exc}); a free-swinging run would "
                       "give one: `rig up profiles/length_probe.yaml`") from None
    true_l = pl.length_m if pl.kind == "single" else (None if pl.kind == "none" else pl.length_m + pl.length2_m)
    note = ""
    if pl.kind == "double":
        note = ("double pendulum: the estimate is the length of a single pendulum with the "
                "dominant mode's frequency")
    hooked = None
    if hook_below_m is not None:
        hooked = length_from_frequency_hooked(est.freq_hz, M, m, hook_below_m,
                                              fc_attitude_loop(prof.vehicle.name))
    return LengthReport(est, conv, true_l, note, float(getattr(pl, "hook_below_m", 0.0)), hooked)
