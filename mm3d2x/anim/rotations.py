"""Rotation and rigid-transform maths (spec section 3), vectorised over leading axes.

Column vectors; Euler (rx, ry, rz) radians mean ``R = Rz·Ry·Rx``; quaternions are
Hamilton (x, y, z, w).
"""

from __future__ import annotations

import numpy as np

#: Gimbal-lock threshold of the program's matrix → Euler conversion.
_GIMBAL_EPSILON = 1e-5


def _as_f64(a: np.ndarray) -> np.ndarray:
    return np.asarray(a, dtype=np.float64)


def euler_to_matrix(angles: np.ndarray) -> np.ndarray:
    """(..., 3) Euler radians → (..., 3, 3) rotation ``Rz·Ry·Rx``."""
    a = _as_f64(angles)
    cx, cy, cz = np.cos(a[..., 0]), np.cos(a[..., 1]), np.cos(a[..., 2])
    sx, sy, sz = np.sin(a[..., 0]), np.sin(a[..., 1]), np.sin(a[..., 2])
    m = np.empty(a.shape[:-1] + (3, 3), dtype=np.float64)
    m[..., 0, 0] = cz * cy
    m[..., 0, 1] = cz * sy * sx - sz * cx
    m[..., 0, 2] = cz * sy * cx + sz * sx
    m[..., 1, 0] = sz * cy
    m[..., 1, 1] = sz * sy * sx + cz * cx
    m[..., 1, 2] = sz * sy * cx - cz * sx
    m[..., 2, 0] = -sy
    m[..., 2, 1] = cy * sx
    m[..., 2, 2] = cy * cx
    return m


def euler_to_quat(angles: np.ndarray) -> np.ndarray:
    """(..., 3) Euler radians → (..., 4) unit quaternion (x, y, z, w) = qz⊗qy⊗qx."""
    h = _as_f64(angles) * 0.5
    cx, cy, cz = np.cos(h[..., 0]), np.cos(h[..., 1]), np.cos(h[..., 2])
    sx, sy, sz = np.sin(h[..., 0]), np.sin(h[..., 1]), np.sin(h[..., 2])
    q = np.empty(h.shape[:-1] + (4,), dtype=np.float64)
    q[..., 0] = cz * cy * sx - sz * sy * cx
    q[..., 1] = cz * sy * cx + sz * cy * sx
    q[..., 2] = sz * cy * cx - cz * sy * sx
    q[..., 3] = cz * cy * cx + sz * sy * sx
    return q


def quat_normalize(quats: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions scaled to unit length (zero stays zero)."""
    q = _as_f64(quats)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    return q / np.where(n > 0.0, n, 1.0)


def quat_to_matrix(quats: np.ndarray) -> np.ndarray:
    """(..., 4) quaternion (x, y, z, w), normalised first → (..., 3, 3)."""
    q = quat_normalize(quats)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty(q.shape[:-1] + (3, 3), dtype=np.float64)
    m[..., 0, 0] = 1.0 - 2.0 * (y * y + z * z)
    m[..., 0, 1] = 2.0 * (x * y - z * w)
    m[..., 0, 2] = 2.0 * (x * z + y * w)
    m[..., 1, 0] = 2.0 * (x * y + z * w)
    m[..., 1, 1] = 1.0 - 2.0 * (x * x + z * z)
    m[..., 1, 2] = 2.0 * (y * z - x * w)
    m[..., 2, 0] = 2.0 * (x * z - y * w)
    m[..., 2, 1] = 2.0 * (y * z + x * w)
    m[..., 2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return m


def matrix_to_quat(matrices: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation → (..., 4) unit quaternion (x, y, z, w), w >= 0."""
    m = _as_f64(matrices)
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # Each candidate is 4× one component; pick the largest for conditioning.
    cand = np.stack(
        [
            np.stack([1 + m00 - m11 - m22, m[..., 0, 1] + m[..., 1, 0],
                      m[..., 0, 2] + m[..., 2, 0], m[..., 2, 1] - m[..., 1, 2]], -1),
            np.stack([m[..., 0, 1] + m[..., 1, 0], 1 - m00 + m11 - m22,
                      m[..., 1, 2] + m[..., 2, 1], m[..., 0, 2] - m[..., 2, 0]], -1),
            np.stack([m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1],
                      1 - m00 - m11 + m22, m[..., 1, 0] - m[..., 0, 1]], -1),
            np.stack([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0],
                      m[..., 1, 0] - m[..., 0, 1], 1 + m00 + m11 + m22], -1),
        ],
        axis=-2,
    )
    diag = np.stack([1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22,
                     1 + m00 + m11 + m22], -1)
    best = np.argmax(diag, axis=-1)
    q = np.take_along_axis(cand, best[..., None, None], axis=-2)[..., 0, :]
    q = quat_normalize(q)
    return np.where(q[..., 3:4] < 0.0, -q, q)


def matrix_to_euler(matrices: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation → (..., 3) Euler radians, the reference program's formula."""
    m = _as_f64(matrices)
    sp = -m[..., 2, 0]
    locked = np.abs(sp) + _GIMBAL_EPSILON > 1.0
    cp = np.sqrt(np.clip(1.0 - sp * sp, 0.0, None))
    safe_cp = np.where(locked, 1.0, cp)
    rx = np.where(locked, np.arctan2(-m[..., 1, 2], m[..., 1, 1]),
                  np.arctan2(m[..., 2, 1] / safe_cp, m[..., 2, 2] / safe_cp))
    ry = np.where(locked, np.arctan2(sp, 0.0), np.arctan2(sp, cp))
    rz = np.where(locked, 0.0, np.arctan2(m[..., 1, 0] / safe_cp, m[..., 0, 0] / safe_cp))
    return np.stack([rx, ry, rz], axis=-1)


def matrix_to_euler_exact(matrices: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation → (..., 3) Euler radians with ``R = Rz·Ry·Rx`` reproduced to
    rounding. Unlike :func:`matrix_to_euler` (the program's formula, which snaps any
    pitch within ~4.5e-3 rad of ±90° onto ±90°), only a pitch of exactly ±90° (to
    1e-12) takes the gimbal branch — for importers that must not lose rotations."""
    m = _as_f64(matrices)
    cp = np.hypot(m[..., 0, 0], m[..., 1, 0])
    locked = cp < 1e-12
    ry = np.arctan2(-m[..., 2, 0], cp)
    rx = np.where(locked, np.arctan2(-m[..., 1, 2], m[..., 1, 1]),
                  np.arctan2(m[..., 2, 1], m[..., 2, 2]))
    rz = np.where(locked, 0.0, np.arctan2(m[..., 1, 0], m[..., 0, 0]))
    return np.stack([rx, ry, rz], axis=-1)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a⊗b of (..., 4) quaternions (x, y, z, w)."""
    a, b = np.broadcast_arrays(_as_f64(a), _as_f64(b))
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def quat_nlerp(a: np.ndarray, b: np.ndarray, s: np.ndarray) -> np.ndarray:
    """The program's rotation blend: shortest path (dot < −1e-5 flips b), linear mix,
    renormalise. ``s`` broadcasts against the leading axes."""
    a, b = _as_f64(a), _as_f64(b)
    dot = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(dot < -1e-5, -b, b)
    s = _as_f64(s)[..., None]
    return quat_normalize((1.0 - s) * a + s * b)


def quat_slerp(a: np.ndarray, b: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Spherical interpolation as glTF/USD players do it (shortest path)."""
    return _slerp_mix(*_slerp_arcs(a, b), _as_f64(s)[..., None])


def quat_slerp_repeated(a: np.ndarray, b: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """(k·m, ...) :func:`quat_slerp` of each of the k pairs ``a``, ``b`` (k, ..., 4) at
    its m ``fractions`` (k, m), pair-major; each pair's arc is found once."""
    m = fractions.shape[1]
    a, b, theta, near, safe = (np.repeat(x, m, axis=0) for x in _slerp_arcs(a, b))
    s = np.broadcast_to(_as_f64(fractions).reshape((-1,) + (1,) * (a.ndim - 1)),
                        a.shape[:-1] + (1,))
    return _slerp_mix(a, b, theta, near, safe, s)


def _slerp_arcs(a: np.ndarray, b: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Unit ``a``, ``b`` on a's side, the arc between them, whether it is too short to
    divide by its sine, and that sine (1 where it is)."""
    a, b = quat_normalize(a), quat_normalize(b)
    dot = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(dot < 0.0, -b, b)
    dot = np.clip(np.abs(dot), 0.0, 1.0)
    theta = np.arccos(dot)
    sin_t = np.sin(theta)
    near = sin_t < 1e-9
    safe = np.where(near, 1.0, sin_t)
    return a, b, theta, near, safe


def _slerp_mix(a: np.ndarray, b: np.ndarray, theta: np.ndarray, near: np.ndarray,
               safe: np.ndarray, s: np.ndarray) -> np.ndarray:
    wa = np.where(near, 1.0 - s, np.sin((1.0 - s) * theta) / safe)
    wb = np.where(near, s, np.sin(s * theta) / safe)
    return quat_normalize(wa * a + wb * b)


def rigid_matrix(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation and (..., 3) translation → (..., 4, 4) ``[R | t]``."""
    r = _as_f64(rotation)
    t = _as_f64(translation)
    shape = np.broadcast_shapes(r.shape[:-2], t.shape[:-1])
    m = np.zeros(shape + (4, 4), dtype=np.float64)
    m[..., :3, :3] = r
    m[..., :3, 3] = t
    m[..., 3, 3] = 1.0
    return m


def compose_matrix(translation: np.ndarray, rotation: np.ndarray,
                   scale: np.ndarray | None = None) -> np.ndarray:
    """(..., 3) translation, (..., 4) quaternion and optional (..., 3) scale →
    (..., 4, 4) ``T · R · S``."""
    m = rigid_matrix(quat_to_matrix(rotation), translation)
    if scale is not None:
        m[..., :3, :3] = m[..., :3, :3] * _as_f64(scale)[..., None, :]
    return m


def affine_inverse(matrices: np.ndarray) -> np.ndarray:
    """Inverse of (..., 4, 4) affine matrices (rigid ones exactly as :func:`rigid_inverse`)."""
    m = _as_f64(matrices)
    if m.size == 0:
        return m.copy()
    basis = m[..., :3, :3]
    gram = np.swapaxes(basis, -1, -2) @ basis
    if np.allclose(gram, np.eye(3), rtol=0.0, atol=1e-12):
        return rigid_inverse(m)
    return np.linalg.inv(m)


def euler_matrix4(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """(..., 3) Euler radians and (..., 3) translation → (..., 4, 4) ``[R | t]``."""
    return rigid_matrix(euler_to_matrix(rotation), translation)


def decompose_matrix(matrices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(..., 4, 4) → translation (..., 3), quaternion (..., 4), scale (..., 3)."""
    m = _as_f64(matrices)
    translation = m[..., :3, 3].copy()
    basis = m[..., :3, :3]
    scale = np.linalg.norm(basis, axis=-2)
    rot = basis / np.where(scale > 0.0, scale, 1.0)[..., None, :]
    # A reflection cannot be a rotation: carry it in the sign of the x scale.
    flip = np.linalg.det(rot) < 0.0
    scale[..., 0] = np.where(flip, -scale[..., 0], scale[..., 0])
    rot[..., :, 0] = np.where(flip[..., None], -rot[..., :, 0], rot[..., :, 0])
    return translation, matrix_to_quat(rot), scale


def rigid_inverse(matrices: np.ndarray) -> np.ndarray:
    """Inverse of (..., 4, 4) rigid ``[R | t]`` matrices: ``[Rᵀ | −Rᵀt]``."""
    m = _as_f64(matrices)
    rt = np.swapaxes(m[..., :3, :3], -1, -2)
    return rigid_matrix(rt, -np.einsum("...ab,...b->...a", rt, m[..., :3, 3]))


def sign_continuous(quats: np.ndarray) -> np.ndarray:
    """Flip (n, ..., 4) quaternions along axis 0 so consecutive ones have dot >= 0."""
    q = _as_f64(quats).copy()
    if q.shape[0] < 2:
        return q
    flips = np.sum(q[1:] * q[:-1], axis=-1) < 0.0
    parity = np.cumsum(flips, axis=0) % 2
    q[1:] *= np.where(parity == 1, -1.0, 1.0)[..., None]
    return q
