# Cython declarations of signals.py, read by fmus/compile.py only (never shipped): a piece as a C struct of four
# doubles, piece_at() and piece_value() in C doubles (the channel parameters are read once into typed locals).
# Only types: the .py is the code, with the same operations in the same order.
cimport cython
from libc cimport math

ctypedef (double, double, double, double) piece_t

cdef double _T_EPS

cpdef tuple switch_times(c)
@cython.locals(base=double, amplitude=double, t_on=double, t_off=double)
cpdef piece_t piece_at(c, double t)
@cython.locals(level=double, amp=double, w=double, t_ref=double, sn=double, cs=double)
cpdef (double, double, double) piece_value(piece_t piece, double t)
cpdef (double, double, double) raw_reference(c, double t)
