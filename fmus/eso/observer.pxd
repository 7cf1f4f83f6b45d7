# Cython declarations of observer.py, read by fmus/compile.py only (never shipped): the unrolled RK4 of the observer
# in C doubles.
# Only types: the .py is the code, with the same operations in the same order.
cimport cython
from libc cimport math


cpdef substeps(double h, double max_substep)
@cython.locals(b1=double, b2=double, b3=double, al2=double, al3=double, d2=double, d3=double, lin2=double, lin3=double, half=double, w=double, z1=double, z2=double, z3=double)
cpdef (double, double, double) rk4_channel((double, double, double) z, double y, double a, int n, double dt, g)
@cython.locals(n=int, dt=double)
cpdef list step_observer(z, y, a, double h, g)
