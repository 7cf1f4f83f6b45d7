# Cython declarations of model.py, read by fmus/compile.py only (never shipped): the plant's per-step path (advance,
# the RK4 stages, outputs) with C doubles; the RK4 stages and the state derivative pass as C structs.
# Only types: the .py is the code, with the same operations in the same order.
cimport cython
from libc cimport math

from . cimport actuators, allocation, atmosphere, dynamics, kinematics
from .dynamics cimport vec12

cpdef constants_at(model, double t)
cpdef _known_rates(rates, state, k)
@cython.locals(hh=double, k2=vec12, k3=vec12, k4=vec12)
cpdef tuple rk4_step(double t, x, double h, d0, d_mid, d1, k, k1=*)
cpdef vec12 _axpy(vec12 x, double c, vec12 k)
cpdef tuple _rk4_sum(vec12 x, double h6, vec12 a, vec12 b, vec12 c, vec12 d)
@cython.locals(a0=double, a1=double, a2=double, a3=double, a4=double, a5=double, b0=double, b1=double, b2=double, b3=double, b4=double, b5=double)
cpdef step(model, state, double t, double h, command, factor=*, k1=*)
@cython.locals(n=int, j=int, h=double, factor=double)
cpdef advance(model, state, double t, double dt, command, rates=*)
@cython.locals(
    u=double, v=double, w=double, p=double, q=double, r=double, phi=double, theta=double, psi=double, h=double, phi_dot=double, theta_dot=double, psi_dot=double, S=double, b=double, c_A=double, Cl_beta=double, Cl_p=double, Cl_r=double, Cm_0=double, Cm_alpha=double, Cm_q=double, Cn_beta=double, Cn_p=double, Cn_r=double, Cm_ie=double, Cm_oe=double, Cl_ie=double, Cl_oe=double, Cn_ie=double, Cn_oe=double, Cl_dr=double, Cn_dr=double, ks=double, ie_l=double, ie_r=double, oe_l=double, oe_r=double, dr_l=double, dr_r=double, U1=double, U2=double, U3=double, kc=double, j11=double, j12=double, j13=double, j21=double, j22=double, j23=double, j31=double, j32=double, j33=double,
)
cpdef tuple outputs(model, state, double t, rates=*)
