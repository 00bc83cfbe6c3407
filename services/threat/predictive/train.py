"""`steerstack train threat RECORDINGS... --out models/threat-motion.npz`: fit the motion model (motion.py).

1. Every `fleet/*/perception/obstacles` stream of the recordings is folded
   through the tracker (tracker.py, default TrackerParams) in stamp order.
2. A sample is a confirmed track just updated, whose perceived id is measured
   again around every horizon h_k later (a gap of at most MAX_GAP_S); its
   target is the measured position at t + h_k (linear between measurements)
   minus the track's filtered position, its features those of motion.py.
3. Tracks are split by a hash of their stream (key and first stamp) and
   id, never of a file name: one in VALIDATION_EVERY is held out. Per kind
   and horizon a ridge regression (RIDGE on the standardized features, the
   bias unpenalized) of the residual over constant velocity, in the track's
   frame, is fitted on the rest.
4. On the held-out tracks: the model with its fallback against constant
   velocity from the same tracks, ADE (mean over the horizons) and FDE (the
   last horizon) in metres; a kind whose model does not beat constant
   velocity on ADE is disabled (the service then predicts it at constant
   velocity). The errors there, per unit of the track's speed, are the
   model's uncertainty (`sigma_rate`: README.md, "Uncertainty").

Reproducible: sums are `math.fsum` (correctly rounded, any order), the normal
equations are solved by Gaussian elimination in Python floats, the features
use +, -, *, /, sqrt only, the file is written with fixed zip entry times, so
the same recordings give the same bytes on any machine (`--check SHA256`).
"""

from __future__ import annotations

import argparse
import bisect
import hashlib
import math
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np

from common.schemas import PerceivedObstacles
from recording.readback import read_messages
from services.threat.predictive import motion
from services.threat.predictive.motion import FEATURES, KINDS, MotionModel, features
from services.threat.predictive.tracker import Track, TrackerParams, Tracks, step

HORIZON_STEP_S = 0.25
HORIZONS = 6  # 0.25 .. 1.5 s
MIN_SPEED_MPS = 0.2
MIN_CUE_MPS2 = 0.3
Z_MAX = 6.0
RIDGE = 1.0
MAX_GAP_S = 0.15
VALIDATION_EVERY = 4  # one track in four is held out


class Sample(NamedTuple):
    group: tuple[str, int, int]  # (stream key, its first stamp, track id): the data's, not the file's name
    track: Track
    target: np.ndarray  # (H, 2) measured displacement from the track's filtered position [m]


def _interp(times: list[int], xy: list[tuple[float, float]], t_ns: int) -> tuple[float, float] | None:
    """Measured position at t_ns, linear between the bracketing measurements, None across a gap."""
    i = bisect.bisect_left(times, t_ns)
    if i < len(times) and times[i] == t_ns:
        return xy[i]
    if i == 0 or i == len(times) or (times[i] - times[i - 1]) * 1e-9 > MAX_GAP_S:
        return None
    w = (t_ns - times[i - 1]) / (times[i] - times[i - 1])
    (x0, y0), (x1, y1) = xy[i - 1], xy[i]
    return x0 + w * (x1 - x0), y0 + w * (y1 - y0)


def streams(paths: list[Path]) -> list[tuple[str, list[PerceivedObstacles]]]:
    """(key, messages in stamp order) per perception stream, in file order then by key."""
    out = []
    for path in paths:
        by_key: dict[str, list[PerceivedObstacles]] = {}
        for rec in read_messages(path):
            if rec.key.endswith("/perception/obstacles") and isinstance(rec.message, PerceivedObstacles):
                by_key.setdefault(rec.key, []).append(rec.message)
        for key in sorted(by_key):
            msgs = sorted(by_key[key], key=lambda m: (m.header.stamp_ns, m.header.seq))
            out.append((key, msgs))
    return out


def collect(paths: list[Path], horizons_s: np.ndarray, params: TrackerParams = TrackerParams()) -> list[Sample]:
    samples = []
    offsets = [int(round(h * 1e9)) for h in horizons_s]
    for key, msgs in streams(paths):
        measured: dict[str, tuple[list[int], list[tuple[float, float]]]] = {}
        for m in msgs:
            for ob in m.obstacles:
                times, xy = measured.setdefault(ob.id, ([], []))
                times.append(m.header.stamp_ns)
                xy.append((ob.x, ob.y))
        tracks = Tracks()
        for m in msgs:
            t = m.header.stamp_ns
            tracks = step(tracks, list(m.obstacles), t, params)
            for tr in tracks.tracks:
                if tr.stamp_ns != t or not tr.confirmed(params) or tr.obstacle_id not in measured:
                    continue
                times, xy = measured[tr.obstacle_id]
                future = [_interp(times, xy, t + off) for off in offsets]
                if any(p is None for p in future):
                    continue
                target = np.array([(p[0] - tr.x.p, p[1] - tr.y.p) for p in future])
                samples.append(Sample((key, msgs[0].header.stamp_ns, tr.id), tr, target))
    return samples


def split(samples: list[Sample]) -> tuple[list[Sample], list[Sample]]:
    def held_out(group: tuple[str, int, int]) -> bool:  # a hash, not the order: ids repeat by kind per episode
        return hashlib.sha256(repr(group).encode()).digest()[0] % VALIDATION_EVERY == 0

    held = {g for g in {s.group for s in samples} if held_out(g)}
    return [s for s in samples if s.group not in held], [s for s in samples if s.group in held]


def _solve(a: list[list[float]], b: list[float]) -> list[float]:
    """Gaussian elimination with partial pivoting (a is small and positive definite)."""
    n = len(b)
    m = [row[:] + [b[i]] for i, row in enumerate(a)]
    for c in range(n):
        p = max(range(c, n), key=lambda r: (abs(m[r][c]), -r))
        m[c], m[p] = m[p], m[c]
        for r in range(c + 1, n):
            f = m[r][c] / m[c][c]
            for k in range(c, n + 1):
                m[r][k] -= f * m[c][k]
    x = [0.0] * n
    for r in range(n - 1, -1, -1):
        x[r] = (m[r][n] - math.fsum(m[r][k] * x[k] for k in range(r + 1, n))) / m[r][r]
    return x


def _frame(track: Track) -> tuple[float, float]:
    s = math.sqrt(track.x.v ** 2 + track.y.v ** 2)
    return track.x.v / s, track.y.v / s


def fit(train: list[Sample], horizons_s: np.ndarray) -> dict[str, np.ndarray]:
    """The model's arrays (enabled everywhere; `validate` decides)."""
    n_f, n_h = len(FEATURES), len(horizons_s)
    weights = np.zeros((len(KINDS), n_h, 2, n_f + 1))
    mean = np.zeros((len(KINDS), n_h, n_f))
    scale = np.ones((len(KINDS), n_h, n_f))
    for k, kind in enumerate(KINDS):
        rows = []
        for s in train:
            if s.track.kind != kind:
                continue
            f = features(s.track, horizons_s, MIN_SPEED_MPS, MIN_CUE_MPS2)
            if f is not None:
                rows.append((s, f))
        if len(rows) < 2 * (n_f + 1):
            continue  # too little data: weights stay 0 (constant velocity)
        for j in range(n_h):
            cols = [[f[j, i] for _, f in rows] for i in range(n_f)]
            mu = [math.fsum(c) / len(c) for c in cols]
            var = [math.fsum((v - mu[i]) ** 2 for v in c) / len(c) for i, c in enumerate(cols)]
            sd = [math.sqrt(v) if v > 1e-12 else 1.0 for v in var]
            mean[k, j], scale[k, j] = mu, sd
            xs, ys = [], []
            for (s, f), zrow in zip(rows, zip(*[[(v - mu[i]) / sd[i] for v in c] for i, c in enumerate(cols)])):
                if max(abs(z) for z in zrow) > Z_MAX:
                    continue  # the service falls back to constant velocity there: not the model's business
                ux, uy = _frame(s.track)
                cvx, cvy = s.track.x.v * horizons_s[j], s.track.y.v * horizons_s[j]
                ex, ey = s.target[j, 0] - cvx, s.target[j, 1] - cvy
                xs.append(list(zrow) + [1.0])
                ys.append((ex * ux + ey * uy, -ex * uy + ey * ux))
            dim = n_f + 1
            ata = [[math.fsum(x[a] * x[b] for x in xs) + (RIDGE if a == b and a < n_f else 0.0)
                    for b in range(dim)] for a in range(dim)]
            for out in range(2):
                atb = [math.fsum(x[a] * y[out] for x, y in zip(xs, ys)) for a in range(dim)]
                weights[k, j, out] = _solve(ata, atb)
    return {
        "format_version": np.array(motion.FORMAT_VERSION),
        "kinds": np.array(KINDS),
        "features": np.array(FEATURES),
        "horizons_s": np.asarray(horizons_s, dtype=np.float64),
        "weights": weights,
        "mean": mean,
        "scale": scale,
        "enabled": np.ones(len(KINDS), dtype=bool),
        "sigma_rate": np.zeros((len(KINDS), n_h)),
        "sigma_rate_cv": np.zeros((len(KINDS), n_h)),
        "min_speed_mps": np.array(MIN_SPEED_MPS),
        "min_cue_mps2": np.array(MIN_CUE_MPS2),
        "z_max": np.array(Z_MAX),
    }


class Scores(NamedTuple):
    n: int  # samples
    learned: int  # of them predicted by the model (the rest fell back to constant velocity)
    ade_model: float  # m
    ade_cv: float
    fde_model: float
    fde_cv: float
    ade_model_learned: float  # ADE on the samples the model predicted (nan: none)
    ade_cv_learned: float


def errors(model: MotionModel, samples: list[Sample]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(model error, CV error) per sample and horizon [m], and whether the model was used."""
    em, ec, used = np.zeros((len(samples), len(model.horizons_s))), np.zeros((len(samples), len(model.horizons_s))), []
    for i, s in enumerate(samples):
        p = model.predict(s.track)
        dx, dy = p.dx[1:] - s.target[:, 0], p.dy[1:] - s.target[:, 1]
        em[i] = np.sqrt(dx * dx + dy * dy)
        cx, cy = s.track.x.v * model.horizons_s - s.target[:, 0], s.track.y.v * model.horizons_s - s.target[:, 1]
        ec[i] = np.sqrt(cx * cx + cy * cy)
        used.append(p.learned)
    return em, ec, np.array(used, dtype=bool)


def score(model: MotionModel, samples: list[Sample]) -> dict[str, Scores]:
    """ADE / FDE of the model (with its fallback) and of constant velocity, per kind and over all."""
    em, ec, used = errors(model, samples)
    out = {}
    for kind in (*KINDS, "all"):
        idx = [i for i, s in enumerate(samples) if kind == "all" or s.track.kind == kind]
        if not idx:
            continue
        n = len(idx)
        learned = [i for i in idx if used[i]]
        per = em.shape[1]
        out[kind] = Scores(n, len(learned),
                           math.fsum(float(v) for i in idx for v in em[i]) / (n * per),
                           math.fsum(float(v) for i in idx for v in ec[i]) / (n * per),
                           math.fsum(float(em[i, -1]) for i in idx) / n,
                           math.fsum(float(ec[i, -1]) for i in idx) / n,
                           math.fsum(float(v) for i in learned for v in em[i]) / (len(learned) * per)
                           if learned else math.nan,
                           math.fsum(float(v) for i in learned for v in ec[i]) / (len(learned) * per)
                           if learned else math.nan)
    return out


def _rate(errors: list[float], speeds: list[float]) -> float:
    """The error per unit speed [s]: sqrt(sum e^2 / sum s^2), the least-squares fit of e^2 = (rate s)^2
    (0 without samples)."""
    den = math.fsum(s * s for s in speeds)
    return math.sqrt(math.fsum(e * e for e in errors) / den) if errors and den > 0.0 else 0.0


def validate(arrays: dict[str, np.ndarray], held: list[Sample]) -> tuple[dict[str, np.ndarray], dict[str, Scores]]:
    """Enable a kind only where it beats constant velocity on the held-out tracks; their errors per unit speed
    (moving tracks only: a standing one's future move is not in its state) as sigma_rate."""
    trial = MotionModel(arrays)
    em, ec, used = errors(trial, held)
    speed = [math.sqrt(s.track.x.v * s.track.x.v + s.track.y.v * s.track.y.v) for s in held]
    enabled, rate, rate_cv = arrays["enabled"].copy(), arrays["sigma_rate"].copy(), arrays["sigma_rate_cv"].copy()
    for k, kind in enumerate(KINDS):
        idx = [i for i, s in enumerate(held) if s.track.kind == kind]
        if not idx:
            enabled[k] = False
            continue
        ade_m = math.fsum(float(v) for i in idx for v in em[i])
        ade_c = math.fsum(float(v) for i in idx for v in ec[i])
        enabled[k] = ade_m < ade_c
        moving = [i for i in idx if speed[i] >= MIN_SPEED_MPS]
        learned = [i for i in moving if used[i]]
        fallback = [i for i in moving if not used[i]] or moving
        for j in range(em.shape[1]):
            rate[k, j] = (_rate([float(em[i, j]) for i in learned], [speed[i] for i in learned]) if learned
                          else _rate([float(ec[i, j]) for i in moving], [speed[i] for i in moving]))
            rate_cv[k, j] = _rate([float(ec[i, j]) for i in fallback], [speed[i] for i in fallback])
    out = dict(arrays, enabled=enabled, sigma_rate=rate, sigma_rate_cv=rate_cv)
    model = MotionModel(out)
    scores = score(model, held)
    for key, name in (("ade_model", "val_ade_model"), ("ade_cv", "val_ade_cv"), ("fde_model", "val_fde_model"),
                      ("fde_cv", "val_fde_cv")):
        out[name] = np.array([getattr(scores[kind], key) if kind in scores else np.nan for kind in KINDS])
    return out, scores


def train(paths: list[Path], horizons: int = HORIZONS, step_s: float = HORIZON_STEP_S) -> tuple[MotionModel, dict]:
    horizons_s = np.arange(1, horizons + 1) * step_s
    samples = collect(paths, horizons_s)
    fit_set, held = split(samples)
    arrays, scores = validate(fit(fit_set, horizons_s), held)
    return MotionModel(arrays), scores


def print_scores(scores: dict[str, Scores], title: str) -> None:
    print(title)
    print(f"{'kind':<11}{'samples':>8}{'learned':>8}{'ADE model':>11}{'ADE CV':>8}{'FDE model':>11}{'FDE CV':>8}"
          f"{'ADE model|learned':>19}{'ADE CV|learned':>16}")
    for kind, s in scores.items():
        print(f"{kind:<11}{s.n:>8}{s.learned:>8}{s.ade_model:>11.3f}{s.ade_cv:>8.3f}{s.fde_model:>11.3f}{s.fde_cv:>8.3f}"
              f"{s.ade_model_learned:>19.3f}{s.ade_cv_learned:>16.3f}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="steerstack train", description="train a learned model from recordings")
    sub = p.add_subparsers(dest="what", required=True)
    t = sub.add_parser("threat", help="the predictive threat service's motion model (services/threat/predictive)")
    t.add_argument("recordings", nargs="+", type=Path, help="MCAP recordings with perception/obstacles")
    t.add_argument("--out", type=Path, required=True, help="the model file to write (.npz)")
    t.add_argument("--check", default="", metavar="SHA256", help="exit 1 unless the written file hashes this")
    t.add_argument("--eval", nargs="*", type=Path, default=[], metavar="MCAP",
                   help="also score the model on these recordings (other seeds: held-out episodes)")
    args = p.parse_args(argv)
    missing = [str(r) for r in args.recordings if not r.is_file()]
    if missing:
        print(f"steerstack train threat: no such recording: {', '.join(missing)}", file=sys.stderr)
        return 2
    model, scores = train(list(args.recordings))
    print_scores(scores, "held-out tracks of the training recordings (ADE / FDE over 0.25 .. 1.5 s, m):")
    if args.eval:
        print_scores(score(model, collect(list(args.eval), model.horizons_s)), "evaluation recordings:")
    data = model.to_bytes()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_bytes(data)
    digest = hashlib.sha256(data).hexdigest()
    print(f"wrote {args.out} ({len(data)} bytes) sha256 {digest}; enabled: "
          + ", ".join(f"{k}={bool(e)}" for k, e in zip(KINDS, model.enabled)))
    if args.check and args.check != digest:
        print(f"steerstack train threat: sha256 {digest} is not the expected {args.check}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
