# Cython declarations of allocation.py, read by fmus/compile.py only (never shipped): the allocator's per-step path
# with C doubles.
# Only types: the .py is the code, with the same operations in the same order.
cimport cython
from libc cimport math

from . cimport atmosphere

ctypedef (double, double, double) vec3

@cython.locals(dr=double)
cpdef tuple surfaces_from_virtual(v)
@cython.locals(
    S=double, b=double, c_A=double, Cl_beta=double, Cl_p=double, Cl_r=double, Cm_0=double, Cm_alpha=double, Cm_q=double, Cn_beta=double, Cn_p=double, Cn_r=double, ks=double, u=double, v=double, w=double, j11=double, j12=double, j13=double, j21=double, j22=double, j23=double, j31=double, j32=double, j33=double, t1=double, t2=double, t3=double,
)
cpdef tuple allocate_moments(vec3 moment_cmd, x, d_now, tab, double h)
@cython.locals(r0=vec3, r1=vec3, r2=vec3, r3=vec3, r4=vec3, t0=double, t1=double, t2=double, t3=double, t4=double, lo0=double, lo1=double, lo2=double, lo3=double, lo4=double, hi0=double, hi1=double, hi2=double, hi3=double, hi4=double)
cpdef list _redistribute(double e1, double e2, double e3, lo, hi, tab)
