# Cython declarations of dynamics.py, read by fmus/compile.py only (never shipped): derivatives() with its state,
# deflections, constants and intermediate values as C doubles, called by the compiled model without a Python tuple.
# Only types: the .py is the code, with the same operations in the same order.
cimport cython
from libc cimport math

from . cimport atmosphere, kinematics

ctypedef (double, double, double, double, double, double) vec6
ctypedef (double, double, double, double, double, double, double, double, double, double, double, double) vec12

@cython.locals(
    u=double, v=double, w=double, p=double, q=double, r=double, phi=double, theta=double, psi=double, h=double, m=double, g=double, thrust=double, dx=double, dy=double, dz=double, S=double, b=double, c_A=double, C_L0=double, C_Lalpha=double, C_Lq=double, C_D0=double, K_D=double, CY_beta=double, CY_p=double, CY_r=double, Cl_beta=double, Cl_p=double, Cl_r=double, Cm_0=double, Cm_alpha=double, Cm_q=double, Cn_beta=double, Cn_p=double, Cn_r=double, CL_ie=double, CL_oe=double, Cm_ie=double, Cm_oe=double, Cl_ie=double, Cl_oe=double, Cn_ie=double, Cn_oe=double, Cl_dr=double, Cn_dr=double, CD_dr=double, ks=double, ie_l=double, ie_r=double, oe_l=double, oe_r=double, dr_l=double, dr_r=double, Fx=double, Fy=double, Fz=double, L=double, M=double, N=double, i11=double, i12=double, i13=double, i21=double, i22=double, i23=double, i31=double, i32=double, i33=double, phi_dot=double, theta_dot=double, psi_dot=double,
    c0=vec6, c1=vec6, c2=vec6, c3=vec6, c4=vec6, c5=vec6,
)
cpdef vec12 derivatives(double t, vec12 x, vec6 d, k)
