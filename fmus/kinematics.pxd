# Cython declarations of kinematics.py, read by fmus/compile.py only (never shipped): C-level functions that
# take and return plain doubles, so the compiled callers (the plant's dynamics and outputs, the controller's
# law) pay no Python call and no tuple for eq. (6). Called from Python they take and return the same values.

cpdef (double, double, double) body_rates(double sphi, double cphi, double sth, double cth, double x1, double x2,
                                          double x3)
cpdef (double, double, double) rate_product(double sphi, double cphi, double sth, double cth, double phi_dot,
                                            double theta_dot, double psi_dot)
cpdef (double, double, double) euler_rates(double sphi, double cphi, double sth, double cth, double w1, double w2,
                                           double w3)
cpdef (double, double, double) euler_rates_tan(double sphi, double cphi, double tth, double cth, double w1,
                                               double w2, double w3)
