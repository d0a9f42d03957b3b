"""Per-key playback (:attr:`~mm3d2x.scene.Playback.PER_KEY`, MM3D2020 spec §8).

Tracks are laid out densely: one column per track over the clip's frames, with a
mode per (frame, track) — 0 where the frame holds no key of that track. This one
form serves vertex frames, joint and point channels and texture transforms.

Rules, per track and time t (in frames):

- P = the last key at or before t, N = the next one; the segment P→N takes N's mode:
  LINEAR blends (component-wise, or by slerp for rotations), STEP holds P;
- after the last key: held, or with wrap blended to the first key (by the first key's
  mode) over ``t_first + length − t_last``;
- before the first key: without wrap, ramped from the rest value at t = 0 when the
  first key is linear (else the rest value); with wrap the first key holds;
- a track without keys is its rest value.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..scene import Interpolation, KeyTrack
from .rotations import euler_to_quat, quat_slerp

_LINEAR = int(Interpolation.LINEAR)


@dataclass
class DenseTracks:
    """``times`` (F,) ascending frame times; ``values`` (F, N, C); ``modes`` (F, N)
    int8 (0 = no key); ``rest`` (N, C) value of a track without keys or before them."""

    times: np.ndarray
    values: np.ndarray
    modes: np.ndarray
    rest: np.ndarray


def frame_times_of(frame_times: np.ndarray | None, frame_count: int) -> np.ndarray:
    """(F,) frame times: as stored, or 0, 1, … F−1."""
    if frame_times is None:
        return np.arange(max(int(frame_count), 0), dtype=np.float64)
    return np.asarray(frame_times, dtype=np.float64).reshape(-1)


def clip_length(length: float | None, frame_count: int) -> float:
    """Clip length in frames: as stored, or the frame count."""
    return float(frame_count) if length is None else float(length)


def playback_frames(times_s: np.ndarray, fps: float, length: float, wrap: bool
                    ) -> np.ndarray:
    """Seconds → evaluated time in frames: modulo the length with wrap, else ≥ 0."""
    f = np.asarray(times_s, dtype=np.float64).reshape(-1) * float(fps)
    r = np.round(f)
    f = np.where(np.abs(f - r) <= 1e-9, r, f)  # f/fps → exactly f (as the 1.x path)
    if wrap and np.isfinite(length) and length > 0.0:
        return np.mod(f, length)
    return np.maximum(f, 0.0)


def dense_from_tracks(tracks: list[KeyTrack], frame_count: int, rest: np.ndarray,
                      width: int = 3) -> DenseTracks:
    """Sparse key tracks (frame indices) → the dense layout over ``frame_count`` frames
    (times filled in by the caller); keys past the frames are ignored."""
    n = len(tracks)
    values = np.zeros((frame_count, n, width), dtype=np.float64)
    modes = np.zeros((frame_count, n), dtype=np.int8)
    for c, track in enumerate(tracks):
        frames = np.asarray(track.frames, dtype=np.int64)
        ok = (frames >= 0) & (frames < frame_count)
        f = frames[ok]
        values[f, c] = np.asarray(track.values, dtype=np.float64).reshape(-1, width)[ok]
        modes[f, c] = track.modes()[ok]
    return DenseTracks(np.zeros(frame_count), values, modes,
                       np.asarray(rest, dtype=np.float64).reshape(n, width))


def evaluate_dense(tracks: DenseTracks, t: np.ndarray, length: float, wrap: bool,
                   *, rotation: bool = False) -> np.ndarray:
    """Value of every track at times ``t`` (frames, already wrapped): (n, N, C), or
    (n, N, 4) quaternions (x, y, z, w) for Euler rotation tracks (slerped)."""
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    times, modes = tracks.times, tracks.modes
    frame_count, n_tracks = modes.shape
    values = euler_to_quat(tracks.values) if rotation else tracks.values
    rest = euler_to_quat(tracks.rest) if rotation else tracks.rest
    width = values.shape[-1]
    out = np.broadcast_to(rest[None], (t.size, n_tracks, width)).copy()
    if frame_count == 0 or n_tracks == 0 or t.size == 0:
        return out
    keyed = modes != 0
    idx = np.arange(frame_count)[:, None]
    prev_key = np.maximum.accumulate(np.where(keyed, idx, -1), axis=0)  # (F, N)
    nxt = np.where(keyed, idx, frame_count)[::-1]
    next_key = np.minimum.accumulate(nxt, axis=0)[::-1]  # first key at or after f
    has_any = keyed.any(axis=0)
    first = np.where(has_any, next_key[0], 0)
    cols = np.arange(n_tracks)[None, :]

    frame = np.searchsorted(times, t, side="right") - 1  # current frame, −1 before all
    fi = np.clip(frame, 0, frame_count - 1)[:, None]
    p = np.where(frame[:, None] >= 0, prev_key[fi, cols], -1)  # (n, N)
    after = np.clip(fi + 1, 0, frame_count - 1)
    n_ = np.where(frame[:, None] + 1 < frame_count, next_key[after, cols], frame_count)
    n_ = np.where(frame[:, None] < 0, first[None, :], n_)
    tt = t[:, None]

    a = np.zeros((t.size, n_tracks, width))
    b = np.zeros_like(a)
    u = np.zeros((t.size, n_tracks))
    # Between two keys.
    inner = (p >= 0) & (n_ < frame_count)
    pi, ni = np.clip(p, 0, None), np.clip(n_, 0, frame_count - 1)
    tp, tn = times[pi], times[ni]
    a = np.where(inner[..., None], values[pi, cols], a)
    b = np.where(inner[..., None], values[ni, cols], b)
    lin_n = modes[ni, cols] == _LINEAR
    span = tn - tp
    u = np.where(inner & lin_n & (span > 0), (tt - tp) / np.where(span > 0, span, 1.0), u)
    # After the last key.
    tail = (p >= 0) & (n_ >= frame_count)
    a = np.where(tail[..., None], values[pi, cols], a)
    if wrap:
        f0 = np.broadcast_to(first[None, :], p.shape)
        b = np.where(tail[..., None], values[f0, cols], b)
        span = times[f0] + length - tp
        lin0 = modes[f0, cols] == _LINEAR
        u = np.where(tail & lin0 & (span > 0), (tt - tp) / np.where(span > 0, span, 1.0), u)
    else:
        b = np.where(tail[..., None], values[pi, cols], b)
    # Before the first key.
    head = (p < 0) & has_any[None, :]
    f0 = np.broadcast_to(first[None, :], p.shape)
    v0 = values[f0, cols]
    if wrap:
        a = np.where(head[..., None], v0, a)
        b = np.where(head[..., None], v0, b)
    else:
        r = np.broadcast_to(rest[None], a.shape)
        a = np.where(head[..., None], r, a)
        b = np.where(head[..., None], v0, b)
        t0 = times[f0]
        lin0 = modes[f0, cols] == _LINEAR
        ramp = head & lin0
        u = np.where(ramp, np.where(t0 > 0, np.clip(tt / np.where(t0 > 0, t0, 1.0), 0, 1),
                                    1.0), u)
    u = np.clip(u, 0.0, 1.0)
    keyed_any = inner | tail | head
    if rotation:
        blended = quat_slerp(a, b, u)
        blended = np.where((u == 0.0)[..., None], a, blended)
    else:
        blended = a + u[..., None] * (b - a)
    return np.where(keyed_any[..., None], blended, out)
