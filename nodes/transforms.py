"""Stacks of 2x3 transforms (T, 2, 3): per frame t, first-frame image px -> frame t's (x right,
y down). Inverse, composition, points under every transform, rotation angles. Single 2x3 matrices:
nodes/rigid.py."""

from __future__ import annotations

import numpy as np


def invert_transforms(A: np.ndarray) -> np.ndarray:
    """Inverse of every 2x3 transform in a (T, 2, 3) stack."""
    L = np.linalg.inv(A[:, :, :2])
    out = np.empty_like(A)
    out[:, :, :2] = L
    out[:, :, 2] = -np.einsum("tij,tj->ti", L, A[:, :, 2])
    return out


def compose_transforms(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """x -> A(B(x)) for every t of two (T, 2, 3) stacks."""
    out = np.empty_like(B)
    out[:, :, :2] = A[:, :, :2] @ B[:, :, :2]
    out[:, :, 2] = np.einsum("tij,tj->ti", A[:, :, :2], B[:, :, 2]) + A[:, :, 2]
    return out


def apply_transforms(A: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (N, 2) under every transform of a (T, 2, 3) stack: (T, N, 2)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return np.einsum("tij,nj->tni", A[:, :, :2], points) + A[:, None, :, 2]


def transform_angles(A: np.ndarray) -> np.ndarray:
    """Rotation (rad) of every transform in a (T, 2, 3) stack, unwrapped over t."""
    return np.unwrap(np.arctan2(A[:, 1, 0], A[:, 0, 0]))


def identity_transforms(T: int) -> np.ndarray:
    """A (T, 2, 3) stack of identities."""
    A = np.zeros((T, 2, 3))
    A[:, 0, 0] = A[:, 1, 1] = 1.0
    return A
