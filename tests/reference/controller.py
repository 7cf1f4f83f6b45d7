"""Eq. (8) in matrix form with numpy: F x2, B U and the laws (15)/(20), the reference for
``fmus.controller.law``, which applies them as unrolled scalar products without inverting anything.

Model (8): X'' = F X' + B U + d with B = (I P_X)^-1 and F = -(I P_X)^-1 (Omega I P_X + I P_X'), I the nominal
inertia tensor [[Ix, 0, -Ixz], [0, Iy, 0], [-Ixz, 0, Iz]] (eq. 1) and P_X of eq. (6).
"""

from __future__ import annotations

import numpy as np

from fmus.controller.params import ControllerParams

from .kinematics import kinematic_matrix, kinematic_matrix_rate


def inertia(p: ControllerParams) -> np.ndarray:
    """Nominal inertia tensor I of eq. (1), shape (3, 3) [kg m^2]."""
    return np.array([[p.Ix, 0.0, -p.Ixz], [0.0, p.Iy, 0.0], [-p.Ixz, 0.0, p.Iz]])


def model_matrices(p: ControllerParams, X, X_dot, omega) -> tuple[np.ndarray, np.ndarray]:
    """F [1/s] and B [1/(kg m^2)] of eq. (8), shapes (3, 3), at angles X [rad], rates X_dot, omega [rad/s]."""
    P = np.array(kinematic_matrix(X[0], X[1]))
    P_dot = np.array(kinematic_matrix_rate(X[0], X[1], X_dot[0], X_dot[1]))
    w1, w2, w3 = omega
    Omega = np.array([[0.0, -w3, w2], [w3, 0.0, -w1], [-w2, w1, 0.0]])
    IP = inertia(p) @ P
    return -np.linalg.solve(IP, Omega @ IP + inertia(p) @ P_dot), np.linalg.inv(IP)


def drift_acceleration(p: ControllerParams, X, X_dot, omega) -> np.ndarray:
    """F x2 of eq. (8) [rad/s^2], shape (3,)."""
    F, _ = model_matrices(p, X, X_dot, omega)
    return F @ np.asarray(X_dot, dtype=float)


def control_acceleration(p: ControllerParams, X, U) -> np.ndarray:
    """B U of eq. (8) [rad/s^2], shape (3,), for the moment U [N m]."""
    IP = inertia(p) @ np.array(kinematic_matrix(X[0], X[1]))
    return np.linalg.solve(IP, np.asarray(U, dtype=float))


def control_moment(p: ControllerParams, X, X_dot, omega, X_ddot_des, D_hat=None) -> np.ndarray:
    """U [N m] that makes model (8) produce X''_des: law (15) B^-1 (X''_des - F x2), or law (20)
    B^-1 (X''_des - D_hat) when ``D_hat`` (the observer's estimate of F x2 + d) is given."""
    F, B = model_matrices(p, X, X_dot, omega)
    known = F @ np.asarray(X_dot, dtype=float) if D_hat is None else np.asarray(D_hat, dtype=float)
    return np.linalg.solve(B, np.asarray(X_ddot_des, dtype=float) - known)
