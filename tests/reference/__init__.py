"""Reference implementations the tests check the shipped fast paths against (never bundled into an FMU).

Each module writes a formula of the paper the readable way (matrices, composed functions, a generic RK4) where
the FMU cores inline or unroll it for speed: ``fal`` and ``observer`` (eqs. 16-17), ``oddpow`` and
``surfaces`` (eqs. 11-14), ``kinematics`` (eq. 6), ``controller`` (eq. 8, laws 15 and 20), ``plant``
(eqs. 1-6, the disturbance of eq. 16 and the allocator). Imported as ``reference.<module>`` (pytest puts
``tests/`` on ``sys.path``).
"""
