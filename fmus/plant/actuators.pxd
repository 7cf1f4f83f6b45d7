# Cython declarations of actuators.py, read by fmus/compile.py only (never shipped): the first-order actuators'
# update with C doubles.
# Only types: the .py is the code, with the same operations in the same order.
cimport cython
from libc cimport math

cpdef double lag_factor(double h, double tau)
@cython.locals(di=double, ci=double, lim=double, rate=double, step=double, dmax=double, new=double)
cpdef tuple step_actuators(d, d_cmd, double h, act, double factor)
