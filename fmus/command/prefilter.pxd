# Cython declarations of prefilter.py, read by fmus/compile.py only (never shipped): the exact prefilter step in C
# doubles, its state and the shape's pieces as C structs.
# Only types: the .py is the code, with the same operations in the same order.
cimport cython
from libc cimport math

from .signals cimport piece_t, piece_at, piece_value, switch_times

ctypedef (double, double) state_t

@cython.locals(mu=double, kk=double, x2=double, em=double, ec=double, es=double, kappa=double, e_fast=double, e_slow=double, nu=double, zw=double)
cpdef (double, double, double, double) transition_matrix(double wn, double zeta, double tau)
@cython.locals(level=double, amp=double, w=double, t_ref=double, re=double, im=double, gain=double, phase=double)
cpdef state_t forced_state(piece_t piece, double wn, double zeta, double t)
@cython.locals(a11=double, a12=double, a21=double, a22=double, p0=double, p1=double, q0=double, q1=double, d0=double, d1=double)
cpdef state_t propagate(state_t x, piece_t piece, double wn, double zeta, double t, double tau)
@cython.locals(t_end=double, ts=double)
cpdef state_t advance_filter(state_t x, c, double t, double h)
cpdef state_t initial_filter_state(c, double t0)
cpdef (double, double, double) filtered_reference(state_t x, c, double t)
