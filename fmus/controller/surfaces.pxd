# Cython declarations of surfaces.py, read by fmus/compile.py only (never shipped): channel_law() in C doubles.
# Only types: the .py is the code, with the same operations in the same order.
cimport cython
from libc cimport math

@cython.locals(p=double, q=double, ae=double, s=double, gain=double, sw=double)
cpdef (double, double) channel_law(double e, double e_dot, double epsilon, double sigma, sg)
