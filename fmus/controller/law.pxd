# Cython declarations of law.py, read by fmus/compile.py only (never shipped): the per-step law in C doubles, its
# 3-vectors as C structs.
# Only types: the .py is the code, with the same operations in the same order.
cimport cython
from libc cimport math

from . cimport kinematics, surfaces


cdef double _PI, _TWO_PI

@cython.locals(ia=double, ib=double, ic=double, idd=double, w1=double, w2=double, w3=double, ct=double)
cpdef (double, double, double) control_acceleration((double, double, double) U, double phi, double theta, c)
@cython.locals(phi=double, theta=double, phid=double, thetad=double, psid=double, Ix=double, Iy=double, Iz=double, Ixz=double, p=double, q=double, r=double)
cpdef (double, double, double) drift_moment((double, double, double) X, (double, double, double) X_dot, (double, double, double) omega, c)
cpdef double wrap_angle(double x)
@cython.locals(k=double, inv_k=double, sigma=double, s1=double, s2=double, s3=double, a1=double, a2=double, a3=double, Ix=double, Iy=double, Iz=double, Ixz=double, e=(double, double, double), U=(double, double, double), M=(double, double, double), a=(double, double, double))
cpdef compute_control((double, double, double) X, (double, double, double) X_dot, (double, double, double) omega, (double, double, double) r, (double, double, double) r_dot, (double, double, double) r_ddot, (double, double, double) D_hat, (double, double, double) U_ach, c)
