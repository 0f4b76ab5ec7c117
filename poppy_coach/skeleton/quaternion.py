"""Quaternions, (w, x, y, z) order, vectorised over leading axes: the project's one module
for their products and their signs (into a reference's hemisphere, or continuous in time).

Conversions go through scipy's Rotation (scalar-first), imported by the conversions only
(they serve position-only sources; scipy.spatial is slow to import). The
Hamilton product is written here (the GMM's batches need it faster than scipy's), and so is
sign handling, which scipy leaves to the caller.
"""

from __future__ import annotations

import numpy as np

# L(a) = [[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]] for a = (w, x, y, z):
# L(a)[i, k] = L_SIGN[i, k] * a[L_INDEX[i, k]].
L_INDEX = np.array([[0, 1, 2, 3], [1, 0, 3, 2], [2, 3, 0, 1], [3, 2, 1, 0]])
L_SIGN = np.array([[1, -1, -1, -1], [1, 1, -1, 1], [1, 1, 1, -1], [1, -1, 1, 1]], dtype=float)
_CONJUGATE = np.array([1.0, -1.0, -1.0, -1.0])


def left_matrix(a: np.ndarray) -> np.ndarray:
    """(..., 4, 4) matrix L(a) with a * b = L(a) @ b.

    One gather and one product by +-1 (exact, signed zeros included: the same values as
    stacking w, -x, ... component by component, which cost five np.stack calls)."""
    return np.multiply(a[..., L_INDEX], L_SIGN, order="C")  # C order, as np.stack gave


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) quaternions (w, x, y, z), broadcasting.

    Written as L(a) @ b through einsum: several times faster than component arithmetic on
    strided views for the (K, N, J, 4) batches of the GMM.
    """
    return np.einsum("...ij,...j->...i", left_matrix(a), b)


def qconj(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion)."""
    return q * _CONJUGATE


def to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions -> (..., 3, 3) rotation matrices."""
    from scipy.spatial.transform import Rotation

    flat = q.reshape(-1, 4)
    return Rotation.from_quat(flat, scalar_first=True).as_matrix().reshape(q.shape[:-1] + (3, 3))


def from_matrix(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions with w >= 0."""
    from scipy.spatial.transform import Rotation

    flat = m.reshape(-1, 3, 3)
    q = Rotation.from_matrix(flat).as_quat(scalar_first=True, canonical=True)
    return q.reshape(m.shape[:-2] + (4,))


def sign_align(q: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Flip each quaternion (..., 4) into the hemisphere of ``reference`` (broadcastable)."""
    q = np.asarray(q, dtype=float)
    dot = np.add.reduce(q * reference, axis=-1, keepdims=True)  # np.sum's, less overhead
    return np.where(dot < 0, -q, q)


def make_sign_continuous(q: np.ndarray, axis: int = 0) -> np.ndarray:
    """Flip signs along ``axis`` (time) so that consecutive quaternions have a positive dot.

    q and -q are the same rotation; averaging, filtering or a Log taken relative to a
    neighbour needs one hemisphere. All-zero quaternions (no orientation) are left as they
    are, and the quaternion after one keeps its own sign (nothing to be continuous with).
    Vectorised: a quaternion's sign is the parity of the sign changes since the last zero.
    """
    q = np.moveaxis(np.array(q, dtype=float), axis, 0)
    if len(q) < 2:
        return np.moveaxis(q, 0, axis)
    dot = np.sum(q[1:] * q[:-1], axis=-1)  # (T - 1, ...)
    changes = np.concatenate([np.zeros((1,) + dot.shape[1:], dtype=int),
                              np.cumsum(dot < 0, axis=0)])
    # The last step from a zero quaternion (dot exactly 0) at or before each time.
    steps = np.arange(1, len(q)).reshape((-1,) + (1,) * (dot.ndim - 1))
    restart = np.concatenate([np.zeros((1,) + dot.shape[1:], dtype=int),
                              np.maximum.accumulate(np.where(dot == 0, steps, 0), axis=0)])
    since = changes - np.take_along_axis(changes, restart, axis=0)
    q[since % 2 == 1] *= -1
    return np.moveaxis(q, 0, axis)
