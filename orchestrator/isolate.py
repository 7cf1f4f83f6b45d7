"""``cosim run --isolate``: each FMU instance in a process of its own, driven from the master over a pipe.

:class:`IsolatedInstance` stands for an :class:`~orchestrator.fmi.FmuInstance` in the master: it forks a child
(``os.fork``: the loaded modules and the unpacked FMU are inherited, no new interpreter) that loads the FMU's
binary, creates the real instance and serves requests until the master frees it. The master never loads the
FMU's library, so a segfault, abort, ``os._exit`` or kill in the FMU ends only that child: the master raises
:class:`ComponentCrashed` (``component 'X' crashed (SIGSEGV) during the step from t=0.5 s``), closes the results
file as ``failed`` with every row so far, and frees the other FMUs as after any failure.

**One round trip per FMU and step.** :class:`IsolatedUnit` is the master's per-FMU step object
(:class:`~orchestrator.plan.Unit`) for such an instance: ``push`` only computes the inputs (gather, linear
transformations) into the unit's buffers as usual; ``step`` sends inputs, time and step size in one message,
the child sets the inputs, calls ``fmi2DoStep`` and reads the outputs, and answers with them in one message;
``pull`` then only checks them (NaN/Inf). During initialization (``push``/``pull`` without a step) a pull is a
round trip of its own. Values travel as the raw bytes of the ctypes arrays (no conversion of each number), so
the trajectory is bit for bit that of a run without isolation.

**A hanging FMU.** The master waits for an answer in slices of 0.1 s of Python code, so ``--step-timeout``'s
watchdog reaches it however the child hangs (native code, a blocked system call); the child is then killed.

This is isolation, not a sandbox: the child runs the FMU with the user's rights, as without ``--isolate``.
POSIX only (``fork``); the cost per FMU and step is measured by ``benchmarks/isolate_cost.py``.
"""

from __future__ import annotations

import contextlib
import ctypes
import faulthandler
import os
import pickle
import signal
import sys
import time as _time
from multiprocessing.connection import Connection, Pipe

from . import results
from .errors import CosimError, SimulationError
from .fmi import STATUS, EndedByFmu, FmuInstance, FmuModel
from .plan import TAKE_MODE, Unit, bare_function

_POLL = 0.1  # s: the master's wait for an answer, in slices (a pending step-timeout exception gets through)
_FREE_WAIT = 5.0  # s a child gets to free its instance and exit before it is killed
_STATE = ("last_message", "failed", "fatal", "logged_error", "instantiated", "terminated")
_OPEN: list[Connection] = []  # the master's ends of every live child's pipe (closed in each new child)


def isolation_available() -> bool:
    """Can FMU instances be isolated here (``os.fork`` exists)?"""
    return hasattr(os, "fork")


class ComponentCrashed(SimulationError):
    """The process of an isolated FMU instance ended during a call (a signal, or an exit)."""

    def __init__(self, component: str, how: str, call: str, time: float | None, phase: str):
        super().__init__(component, call, time, status=how)
        when = f"during the step from t={time:.10g} s" if call == "fmi2DoStep" and time is not None else phase
        self.args = (f"component '{component}' {how} {when} (in its own process: the master and the other FMUs "
                     "were not affected)",)  # fmt: skip

    def __str__(self) -> str:
        return self.args[0]


# ---------------------------------------------------------------------------------------------- child side


def _encode(exc: BaseException) -> tuple:
    """An exception of the child as plain data (their constructors take other arguments than ``args``)."""
    if isinstance(exc, EndedByFmu):
        return ("EndedByFmu", exc.component, exc.time, exc.message)
    if isinstance(exc, SimulationError):
        fields = {k: getattr(exc, k) for k in ("status", "variable")}
        return ("SimulationError", exc.component, exc.call, exc.time, exc.fmu_message, fields)
    return ("CosimError", str(exc))


def _decode(data: tuple) -> BaseException:
    kind, *args = data
    if kind == "EndedByFmu":
        return EndedByFmu(*args)
    if kind == "SimulationError":
        *positional, fields = args
        return SimulationError(*positional, **fields)
    return CosimError(*args)


def _make_instance(model: FmuModel, name: str, solver) -> FmuInstance:
    if model.interface == "ModelExchange":
        from .modelexchange import ModelExchangeInstance

        return ModelExchangeInstance(model, name, solver)
    return getattr(model, "instance_class", FmuInstance)(model, name)


class _Server:
    """The child: owns the real instance, answers the master's requests until ``free``."""

    def __init__(self, conn: Connection, model: FmuModel, name: str, solver):
        self.conn, self.model, self.name, self.solver = conn, model, name, solver
        self.inst: FmuInstance | None = None
        self.io = None  # the step plan, after "configure"

    def serve(self) -> None:
        while True:
            try:
                op, *args = pickle.loads(self.conn.recv_bytes())
            except (EOFError, OSError):
                return  # the master is gone
            try:
                result = getattr(self, f"op_{op}")(*args)
                reply = ("ok", result, self._state())
            except (SimulationError, EndedByFmu, CosimError) as exc:
                reply = ("exc", _encode(exc), self._state())
            except Exception as exc:  # an unexpected failure of this child: one line for the master
                reply = ("exc", ("CosimError", f"{self.name}: {type(exc).__name__}: {exc}"), self._state())
            try:
                self.conn.send_bytes(pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL))
            except (OSError, pickle.PicklingError):
                return
            if op == "free":
                return

    def _state(self) -> tuple:
        return tuple(getattr(self.inst, k) for k in _STATE) if self.inst is not None else ("",) + (False,) * 5

    def op_load(self) -> None:
        self.inst = _make_instance(self.model, self.name, self.solver)

    def op_call(self, method: str, args: tuple):
        return getattr(self.inst, method)(*args)

    def op_set_solver(self, solver) -> None:
        self.inst.solver_options = solver

    def op_configure(self, rvr_in, rvr_out, channels, svr) -> None:
        self.io = _ChildIo(self.inst, rvr_in, rvr_out, channels, svr)

    def op_xfer(self, t: float, h: float | None, t_get: float, rin: bytes | None, ch_in: tuple):
        return self.io.xfer(t, h, t_get, rin, ch_in)

    def op_free(self) -> None:
        if self.inst is not None:
            self.inst.free()


class _ChildIo:
    """The child's half of a step: the value-reference arrays and bare FMI functions of one unit."""

    def __init__(self, inst: FmuInstance, rvr_in, rvr_out, channels, svr):
        self.inst, raw = inst, inst.raw
        self.comp = ctypes.c_void_p(inst.fmu.component)
        self.do_step, self.set_real, self.get_real = (
            bare_function(raw[f]) for f in ("fmi2DoStep", "fmi2SetReal", "fmi2GetReal")
        )
        self.rin = _Values(ctypes.c_double, rvr_in)
        self.rout = _Values(ctypes.c_double, rvr_out)
        self.channels = []
        for kind, vr_in, vr_out in channels:
            key = "Boolean" if kind == "Boolean" else "Integer"
            fns = (bare_function(raw[f"fmi2Set{key}"]), bare_function(raw[f"fmi2Get{key}"]))
            self.channels.append((key, fns, _Values(ctypes.c_int, vr_in), _Values(ctypes.c_int, vr_out)))
        self.strings = _Values(ctypes.c_char_p, svr) if svr else None
        self.get_string = bare_function(raw["fmi2GetString"]) if svr else None
        self.c_t, self.c_h = ctypes.c_double(), ctypes.c_double()

    def xfer(self, t: float, h: float | None, t_get: float, rin: bytes | None, ch_in: tuple):
        inst, comp = self.inst, self.comp
        if rin is not None:
            if self.rin.n:
                self.rin.load(rin)
                self._check("fmi2SetReal", self.set_real(comp, self.rin.vr, self.rin.c_n, self.rin.buf), t)
            for (key, (set_fn, _), vin, _), data in zip(self.channels, ch_in, strict=True):
                if vin.n:
                    vin.load(data)
                    self._check(f"fmi2Set{key}", set_fn(comp, vin.vr, vin.c_n, vin.buf), t)
        if h is not None:
            self.c_t.value, self.c_h.value = t, h
            st = self.do_step(comp, self.c_t, self.c_h, 1)
            if st > 1:
                if st == 2:
                    inst.step_discarded(t)
                inst.check("fmi2DoStep", st, t)
        if self.rout.n:
            self._check("fmi2GetReal", self.get_real(comp, self.rout.vr, self.rout.c_n, self.rout.buf), t_get)
        ints = []
        for key, (_, get_fn), _, vout in self.channels:
            if vout.n:
                self._check(f"fmi2Get{key}", get_fn(comp, vout.vr, vout.c_n, vout.buf), t_get)
            ints.append(bytes(vout.buf))
        texts = None
        if self.strings is not None:
            s = self.strings
            self._check("fmi2GetString", self.get_string(comp, s.vr, s.c_n, s.buf), t_get)
            texts = [(b or b"").decode("utf-8", "replace") for b in s.buf]
        return bytes(self.rout.buf), ints, texts

    def _check(self, call: str, status: int, t: float) -> None:
        if status > 1:
            self.inst.check(call, status, t)


class _Values:
    """A value-reference array and a value buffer of one type (at least one element, as plan.py's)."""

    def __init__(self, ctype, vrs):
        self.n = len(vrs)
        self.c_n = ctypes.c_size_t(self.n)
        self.vr = (ctypes.c_uint * max(1, self.n))(*vrs)
        self.buf = (ctype * max(1, self.n))()

    def load(self, data: bytes) -> None:
        ctypes.memmove(self.buf, data, min(len(data), ctypes.sizeof(self.buf)))


def _child_main(conn: Connection, model: FmuModel, name: str, solver) -> None:
    code = 0
    try:
        for other in _OPEN:  # the other children's pipes: not this child's business
            with contextlib.suppress(OSError):
                other.close()
        results.close_inherited_files()  # the master's open results: not this child's to hold
        faulthandler.disable()  # a crash here is the master's one-line report, not a dump of this process
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # the master decides when the run stops
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        _die_with_parent()
        _Server(conn, model, name, solver).serve()
    except BaseException:  # nothing of the master's may run here (its atexit handlers, its finally blocks)
        code = 1
    finally:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(OSError, ValueError):
                stream.flush()
        os._exit(code)


def _die_with_parent() -> None:
    """Linux: SIGKILL to this child when the master dies (it has nothing to save)."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


# ---------------------------------------------------------------------------------------------- master side


class IsolatedInstance:
    """The master's stand-in for the FMU instance ``name`` of ``model``, which lives in a child process.

    Has the :class:`~orchestrator.fmi.FmuInstance` methods the master calls (``instantiate``, ``reset``,
    ``setup_experiment``, ``enter_initialization``, ``exit_initialization``, ``set_values``, ``get_values``,
    ``terminate``, ``free``) and mirrors its state attributes after every answer. ``raw`` is None: the step
    loop reaches the child through :class:`IsolatedUnit` (``unit_class``).
    """

    raw = None

    def __init__(self, model: FmuModel, name: str, solver=None):
        if not isolation_available():
            raise CosimError("--isolate needs os.fork (Linux, macOS); run without it")
        self.model, self.name = model, name
        self.last_message, self.failed, self.fatal, self.logged_error = "", False, False, False
        self.instantiated = self.terminated = False
        self.phase = "while loading the FMU"
        self.unit_class = IsolatedUnit
        master, child = Pipe(duplex=True)
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(OSError, ValueError):
                stream.flush()  # or the child would write the master's buffered text again
        try:
            pid = os.fork()
        except OSError as exc:
            master.close()
            child.close()
            raise CosimError(f"{name}: cannot start the FMU's own process ({exc.strerror})") from None
        if pid == 0:
            master.close()
            _child_main(child, model, name, solver)
        child.close()
        self.pid: int | None = pid
        self.conn: Connection | None = master
        _OPEN.append(master)
        try:
            self.request("load")
        except BaseException:
            self.free()  # the child ends with the failed load
            raise

    # -- the pipe

    def request(self, op: str, *args, call: str = "", time: float | None = None):
        """Send one request and return the child's answer (re-raising its exception; a dead child raises
        :class:`ComponentCrashed` naming ``call`` and ``time``)."""
        if self.conn is None:
            raise SimulationError(self.name, call or op, time, status="no instance (its process has ended)")
        answered = False
        try:
            self.conn.send_bytes(pickle.dumps((op, *args), protocol=pickle.HIGHEST_PROTOCOL))
            while not self.conn.poll(_POLL):
                if self._exited(block=False) is not None:
                    raise EOFError
            data = self.conn.recv_bytes()
            answered = True
        except (EOFError, OSError):
            raise self._crashed(call or op, time) from None
        finally:
            if not answered and self.conn is not None:  # interrupted mid-request (a step timeout): the child
                self.failed = True  # may be hung and the pipe holds half a conversation; end it
                self.kill()
        kind, value, state = pickle.loads(data)
        for key, x in zip(_STATE, state, strict=True):
            setattr(self, key, x)
        if kind == "exc":
            raise _decode(value)
        return value

    def _exited(self, block: bool) -> int | None:
        """The child's wait status once it has ended (None: still running)."""
        if self.pid is None:
            return self._status
        try:
            pid, status = os.waitpid(self.pid, 0 if block else os.WNOHANG)
        except ChildProcessError:
            pid, status = self.pid, 0
        if pid == 0:
            return None
        self.pid, self._status = None, status
        return status

    _status = 0

    def _crashed(self, call: str, time: float | None) -> ComponentCrashed:
        status = self._exited(block=True)
        self._close()
        self.failed = True
        if status is not None and os.WIFSIGNALED(status):
            sig = os.WTERMSIG(status)
            how = f"crashed ({signal.Signals(sig).name if sig in signal.Signals._value2member_map_ else sig})"
        else:
            how = f"exited (code {os.WEXITSTATUS(status) if status is not None else '?'})"
        return ComponentCrashed(self.name, how, call, time, self.phase)

    def _close(self) -> None:
        if self.conn is not None:
            with contextlib.suppress(ValueError):
                _OPEN.remove(self.conn)
            self.conn.close()
            self.conn = None

    def kill(self) -> None:
        """End the child at once (a step that does not return); idempotent."""
        if self.pid is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, signal.SIGKILL)
            self._exited(block=True)
        self._close()

    # -- the FmuInstance interface

    def _call(self, method: str, *args, time: float | None = None):
        return self.request("call", method, args, call=method, time=time)

    def instantiate(self) -> None:
        self.phase = "while instantiating the FMU"
        self._call("instantiate")

    def reset(self) -> None:
        self._call("reset")

    def setup_experiment(self, start: float, stop: float | None) -> None:
        self.phase = "during initialization"
        self._call("setup_experiment", start, stop, time=start)

    def enter_initialization(self, time: float) -> None:
        self._call("enter_initialization", time, time=time)

    def exit_initialization(self, time: float) -> None:
        self._call("exit_initialization", time, time=time)

    def set_values(self, type_: str, vrs: list[int], values: list, time: float | None) -> None:
        self._call("set_values", type_, list(vrs), list(values), time, time=time)

    def get_values(self, type_: str, vrs: list[int], time: float | None) -> list:
        return self._call("get_values", type_, list(vrs), time, time=time)

    def terminate(self) -> None:
        if self.conn is not None and self.instantiated and not self.failed and not self.terminated:
            self.phase = "while terminating"
            self._call("terminate")

    def check(self, call: str, status: int, time: float | None) -> None:
        """As :meth:`FmuInstance.check` (the master's own checks of an isolated unit)."""
        if status > 1:
            self.failed = True
            label = STATUS[status] if 0 <= status < len(STATUS) else f"status {status}"
            raise SimulationError(self.name, call, time, self.last_message, status=label)

    @property
    def solver_options(self):
        return None

    @solver_options.setter
    def solver_options(self, solver) -> None:
        self.request("set_solver", solver)

    def free(self) -> None:
        """Free the instance in the child and let it exit (killed if it does not within 5 s); idempotent."""
        if self.conn is None:
            self.kill()
            return
        try:
            self.conn.send_bytes(pickle.dumps(("free",), protocol=pickle.HIGHEST_PROTOCOL))
            if self.conn.poll(_FREE_WAIT):
                self.conn.recv_bytes()
        except (EOFError, OSError):
            pass
        self._close()
        if self.pid is not None:
            for _ in range(int(_FREE_WAIT / 0.05)):
                if self._exited(block=False) is not None:
                    break
                _time.sleep(0.05)
            self.kill()
        self.instantiated = False


class IsolatedUnit(Unit):
    """:class:`~orchestrator.plan.Unit` of an :class:`IsolatedInstance`: the same buffers, filled by build_plan;
    the FMI calls of a step go to the child in one request (see the module docstring)."""

    __slots__ = ("_configured", "_pending", "_fresh")

    def __init__(self, name: str, inst: IsolatedInstance, check_finite: bool):
        self.name, self.inst, self.comp = name, inst, None
        self.do_step = self.set_real = self.get_real = None
        self.n_rin = self.n_rout = 0
        self.gather = None
        self.rsrc = None
        self.raff: list = []
        self.rnames: list[str] = []
        self.channels: list = []
        self.strings = None
        self.check_finite = check_finite
        self.init_links: list = []
        self.c_t = self.c_h = None
        self._configured = self._pending = self._fresh = False

    def _configure(self) -> None:
        channels = [(ch.type, list(ch.vr_in)[: ch.n_in], list(ch.vr_out)[: ch.n_out]) for ch in self.channels]
        svr = list(self.strings.vr)[: self.strings.n.value] if self.strings is not None else []
        self.inst.request(
            "configure", list(self.rvr_in)[: self.n_rin], list(self.rvr_out)[: self.n_rout], channels, svr
        )
        self._configured = True

    def push(self, t: float) -> None:
        if self.n_rin:
            self.gather(self.rsrc, out=self.rset_np, mode=TAKE_MODE)
            rset = self.rset
            for i, a, b in self.raff:
                rset[i] = a * rset[i] + b
        for ch in self.channels:
            buf = ch.buf_in
            for i, src, j in ch.copies:
                buf[i] = src[j]
        self._pending = True

    def _xfer(self, t: float, h: float | None, t_get: float) -> None:
        if not self._configured:
            self._configure()
        rin = ch_in = None
        if self._pending:
            rin = bytes(self.rset) if self.n_rin else b""
            ch_in = tuple(bytes(ch.buf_in) if ch.n_in else b"" for ch in self.channels)
        self.inst.phase = "during initialization" if h is None else f"in the step from t={t:.10g} s"
        call = "fmi2DoStep" if h is not None else "fmi2GetReal"
        reals, ints, texts = self.inst.request("xfer", t, h, t_get, rin, ch_in or (), call=call, time=t)
        self._pending = False
        if self.n_rout:
            ctypes.memmove(self.rget, reals, len(reals))
        for ch, data in zip(self.channels, ints, strict=True):
            if ch.n_out:
                ctypes.memmove(ch.buf_out, data, len(data))
        if texts is not None:
            self.strings.texts[:] = texts

    def step(self, t: float, h: float) -> None:
        self._fresh = False
        self._xfer(t, h, t + h)
        self._fresh = True

    def pull(self, t: float) -> None:
        if not self._fresh:
            self._xfer(t, None, t)
        self._fresh = False
        if self.n_rout and self.check_finite:
            s = sum(self.rget_mv)
            if s - s:
                self._raise_non_finite(t)
