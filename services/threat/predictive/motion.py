"""The learned motion model: a ridge residual over constant velocity, per kind and horizon.

For a track (tracker.py) at its last update, with filtered velocity v (speed
s = |v|, heading u = v / s, left normal n), the prediction `tau` seconds ahead
is the constant-velocity displacement s tau u plus a residual (along u,
across n) that the model predicts at its horizons h_1 .. h_H from the
features (README.md, "Features"):

    residual_k = W[kind, k] @ ((f_k - mean[kind, k]) / scale[kind, k]),

then the along-track displacement s h_k + residual_along is kept >= 0 (a
stopping actor is never predicted to walk backwards). Between horizons the
displacement is linear in tau (0 at tau = 0); beyond the last it goes on along
the last segment.

Fallback to constant velocity, where the model is not to be trusted: a kind
it was not trained for or that did not beat constant velocity on the
training's held-out tracks (`enabled`), a speed below `min_speed_mps` (no
heading to speak of), a history shorter than the longest lag, no acceleration
cue (all four accelerations below `min_cue_mps2`: a steady walker's future
departures from constant velocity are not in its past), a feature more than
`z_max` training standard deviations out.

Uncertainty: the 1-sigma position error at h_k is `sigma_rate[kind, k] * s`
(model) or `sigma_rate_cv[kind, k] * s` (fallback), the held-out tracks' error
per unit speed (s), interpolated in tau like the displacement. It grows with
the speed: a fast walker's prediction goes wrong faster than a slow one's, and
a standing obstacle's disk does not grow at all (whether and where it will
start is not in its state; the e-brake answers a start, as the baseline's
does: README.md, "Uncertainty").

Everything here is +, -, *, / and sqrt on float64 (no atan2, no exp, no BLAS
reduction whose order depends on the machine), so the training on the shipped
recording gives the shipped file's bytes anywhere.
"""

from __future__ import annotations

import hashlib
import io
import math
import zipfile
from pathlib import Path
from typing import NamedTuple

import numpy as np

from services.threat.predictive.tracker import Track

KINDS = ("pedestrian", "vehicle")
FEATURES = (
    "speed",            # s [m/s]
    "accel_along_0.5",  # (v - v(-0.5 s)) . u / 0.5 [m/s^2]
    "accel_across_0.5", # (v - v(-0.5 s)) . n / 0.5 [m/s^2]
    "accel_along_1.0",  # the same over 1.0 s
    "accel_across_1.0",
    "speed_ratio_1.0",  # s / (|v(-1.0 s)| + 0.1): speeding up > 1, slowing < 1
    "stop_residual",    # along-track displacement at h of braking at -accel_along_0.5 to a stop, minus s h [m]
)
LAGS_S = (0.5, 1.0)
FORMAT_VERSION = 2  # 2: sigma_rate, sigma_rate_cv (error per unit speed) instead of sigma, sigma_cv
SHIPPED = Path(__file__).resolve().parents[3] / "models" / "threat-motion.npz"


class Prediction(NamedTuple):
    dx: np.ndarray  # (H + 1,) displacement at times (0, h_1 .. h_H) from the track's last update [m]
    dy: np.ndarray
    sigma: np.ndarray  # (H + 1,) its 1-sigma position error [m] (0 at 0; 0 throughout standing still)
    learned: bool  # the model was used (False: constant velocity)


def _velocity_at(track: Track, t_ns: int) -> tuple[float, float] | None:
    """The filtered velocity at t_ns, linear between the history's entries; None before the oldest."""
    hist = track.history
    if not hist or t_ns < hist[0][0]:
        return None
    for (t0, vx0, vy0), (t1, vx1, vy1) in zip(hist, hist[1:]):
        if t0 <= t_ns <= t1:
            w = (t_ns - t0) / (t1 - t0) if t1 > t0 else 1.0
            return vx0 + w * (vx1 - vx0), vy0 + w * (vy1 - vy0)
    return hist[-1][1], hist[-1][2]


def features(track: Track, horizons_s: np.ndarray, min_speed_mps: float, min_cue_mps2: float) -> np.ndarray | None:
    """(H, len(FEATURES)) features at each horizon, or None when the track is too slow or too young, or moves
    too steadily: no acceleration above `min_cue_mps2` along or across (then nothing in its past says how
    its future differs from constant velocity, and constant velocity is the better guess)."""
    vx, vy = track.x.v, track.y.v
    s = math.sqrt(vx * vx + vy * vy)
    if s < min_speed_mps:
        return None
    ux, uy = vx / s, vy / s
    acc = []
    for lag in LAGS_S:
        past = _velocity_at(track, track.stamp_ns - int(round(lag * 1e9)))
        if past is None:
            return None
        dvx, dvy = vx - past[0], vy - past[1]
        acc.append(((dvx * ux + dvy * uy) / lag, (-dvx * uy + dvy * ux) / lag, past))
    (a05, c05, _), (a10, c10, past10) = acc
    if max(abs(a05), abs(c05), abs(a10), abs(c10)) < min_cue_mps2:
        return None
    speed_ratio = s / (math.sqrt(past10[0] * past10[0] + past10[1] * past10[1]) + 0.1)
    h = np.asarray(horizons_s, dtype=np.float64)
    if a05 < 0.0:
        t_stop = s / -a05
        braked = np.where(h < t_stop, s * h + 0.5 * a05 * h * h, s * s / (-2.0 * a05))
        stop = braked - s * h
    else:
        stop = np.zeros_like(h)
    out = np.empty((h.shape[0], len(FEATURES)))
    out[:, :6] = (s, a05, c05, a10, c10, speed_ratio)
    out[:, 6] = stop
    return out


def kind_index(kind: str) -> int:
    return KINDS.index(kind) if kind in KINDS else -1


def _write_npz(arrays: dict[str, np.ndarray]) -> bytes:
    """np.savez's format with fixed entry times, so equal arrays give equal bytes (np.savez stamps the clock)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as zf:
        for name in sorted(arrays):
            body = io.BytesIO()
            np.lib.format.write_array(body, np.asarray(arrays[name]), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            zf.writestr(info, body.getvalue())
    return buf.getvalue()


class MotionModel:
    """The arrays of a model file (README.md, "The model file") and the prediction from them."""

    def __init__(self, arrays: dict[str, np.ndarray], sha256: str = "") -> None:
        self.arrays = arrays
        self.sha256 = sha256
        self.horizons_s = np.asarray(arrays["horizons_s"], dtype=np.float64)
        self.weights = np.asarray(arrays["weights"], dtype=np.float64)  # (kinds, H, 2, F + 1): bias last
        self.mean = np.asarray(arrays["mean"], dtype=np.float64)  # (kinds, H, F)
        self.scale = np.asarray(arrays["scale"], dtype=np.float64)
        self.enabled = np.asarray(arrays["enabled"], dtype=bool)  # (kinds,)
        self.sigma_rate = np.asarray(arrays["sigma_rate"], dtype=np.float64)  # (kinds, H): error per speed [s]
        self.sigma_rate_cv = np.asarray(arrays["sigma_rate_cv"], dtype=np.float64)
        self.min_speed_mps = float(arrays["min_speed_mps"])
        self.min_cue_mps2 = float(arrays["min_cue_mps2"])
        self.z_max = float(arrays["z_max"])
        shape = (len(KINDS), len(self.horizons_s))
        if (int(arrays["format_version"]) != FORMAT_VERSION or self.weights.shape != (*shape, 2, len(FEATURES) + 1)
                or self.mean.shape != (*shape, len(FEATURES)) or self.sigma_rate.shape != shape
                or self.sigma_rate_cv.shape != shape
                or not np.all(np.diff(self.horizons_s) > 0) or self.horizons_s[0] <= 0):
            raise ValueError("not a threat motion model of this format (format_version, shapes, horizons)")

    @classmethod
    def load(cls, path: str | Path) -> "MotionModel":
        data = Path(path).read_bytes()
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
        return cls(arrays, hashlib.sha256(data).hexdigest())

    def to_bytes(self) -> bytes:
        return _write_npz(self.arrays)

    def predict(self, track: Track) -> Prediction:
        """Displacements at (0, h_1 .. h_H) from the track's state at its last update."""
        vx, vy = track.x.v, track.y.v
        s = math.sqrt(vx * vx + vy * vy)
        h = np.concatenate([[0.0], self.horizons_s])
        k = kind_index(track.kind)
        cv = Prediction(vx * h, vy * h, self.sigma_cv(k, s), False)
        if k < 0 or not self.enabled[k]:
            return cv
        f = features(track, self.horizons_s, self.min_speed_mps, self.min_cue_mps2)
        if f is None:
            return cv
        z = (f - self.mean[k]) / self.scale[k]
        if not np.all(np.abs(z) <= self.z_max):
            return cv
        along, across = residual(self.weights[k], z)
        ux, uy = vx / s, vy / s
        lon = np.maximum(s * self.horizons_s + along, 0.0)
        dx = np.concatenate([[0.0], lon * ux - across * uy])
        dy = np.concatenate([[0.0], lon * uy + across * ux])
        return Prediction(dx, dy, np.concatenate([[0.0], self.sigma_rate[k] * s]), True)

    def sigma_cv(self, k: int, speed_mps: float) -> np.ndarray:
        """(H + 1,) the 1-sigma error of constant velocity at (0, h_1 .. h_H) for kind index k (another kind:
        the first's) at speed_mps [m]."""
        return np.concatenate([[0.0], self.sigma_rate_cv[max(k, 0)] * speed_mps])


def residual(w: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(along, across) at each horizon: w (H, 2, F + 1) on standardized features z (H, F), summed feature by
    feature in a fixed order (elementwise only: a SIMD reduction's order may differ between machines)."""
    along, across = w[:, 0, -1].copy(), w[:, 1, -1].copy()
    for j in range(z.shape[1]):
        along = along + w[:, 0, j] * z[:, j]
        across = across + w[:, 1, j] * z[:, j]
    return along, across


def at_times(pred: Prediction, horizons_s: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, ...]:
    """(dx, dy, vx, vy, sigma) at times tau (s after the update, >= 0): linear between the horizons, the last
    segment continued beyond; the velocity is the segment's."""
    h = np.concatenate([[0.0], horizons_s])
    tau = np.maximum(np.asarray(tau, dtype=np.float64), 0.0)
    seg = np.clip(np.searchsorted(h, tau, side="right") - 1, 0, len(h) - 2)
    t0, t1 = h[seg], h[seg + 1]
    w = (tau - t0) / (t1 - t0)
    out = []
    for a in (pred.dx, pred.dy, pred.sigma):
        out.append(a[seg] + w * (a[seg + 1] - a[seg]))
    vx = (pred.dx[seg + 1] - pred.dx[seg]) / (t1 - t0)
    vy = (pred.dy[seg + 1] - pred.dy[seg]) / (t1 - t0)
    return out[0], out[1], vx, vy, out[2]


def cv_prediction(track: Track, horizons_s: np.ndarray) -> Prediction:
    """Constant velocity with no learned uncertainty (no model file)."""
    h = np.concatenate([[0.0], horizons_s])
    return Prediction(track.x.v * h, track.y.v * h, np.zeros_like(h), False)
