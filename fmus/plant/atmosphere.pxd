# Cython declarations of atmosphere.py, read by fmus/compile.py only (never shipped).
cimport cython
from libc cimport math

cdef double _RHO11, _K11

cpdef double _layer_pressure(double p_base, double t_base, double lapse, double dh)
cpdef double geopotential_altitude(double h)
@cython.locals(h0=double, t0=double, lapse=double, T=double, p=double)
cpdef tuple isa(double h)
cpdef double density(double h)
