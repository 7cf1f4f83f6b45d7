# Cython declarations of suite.py, read by fmus/compile.py only (never shipped): measure() per signal in C doubles,
# sample() without a Python-level NamedTuple constructor.
# Only types: the .py is the code, with the same operations in the same order.
cimport cython
from libc cimport math

cdef Py_ssize_t N

cdef _state(j, lag, line)
@cython.locals(i=Py_ssize_t, n=Py_ssize_t, f=double, y=double, q=double)
cpdef tuple measure(state, c, noise)
cpdef sample(state, u, c)
