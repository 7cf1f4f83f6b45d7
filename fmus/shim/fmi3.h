/*
 * The FMI 3.0 edition of the self-loading shim: the C types of the FMI 3.0 API (only what a forwarder needs),
 * the functions the shim forwards to pythonfmu3's binary, and the ones it answers itself. Same shape as fmi2.h
 * (read its header comment): selfload.c includes it with SELFLOAD_FMI=3.
 *
 * Forwarded: every function of the FMI 3.0 API that takes an instance and returns fmi3Status (co-simulation,
 * and the model-exchange and scheduled-execution ones too, since pythonfmu3 0.3.4's binary exports them all
 * and a host may resolve every name up front). Answered here: fmi3GetVersion, the three instantiate functions
 * (which first start Python) and fmi3FreeInstance. The signatures follow the FMI 3.0 standard's
 * fmi3FunctionTypes.h (fmpy ships a copy in fmpy/c-code); the types below are the standard's
 * fmi3PlatformTypes.h ones (fmi3Boolean is C's bool, value references are uint32_t).
 */

#ifndef SELFLOAD_FMI3_H
#define SELFLOAD_FMI3_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef void *fmi3Instance;
typedef void *fmi3InstanceEnvironment;
typedef void *fmi3FMUState;
typedef uint32_t fmi3ValueReference;
typedef float fmi3Float32;
typedef double fmi3Float64;
typedef int8_t fmi3Int8;
typedef uint8_t fmi3UInt8;
typedef int16_t fmi3Int16;
typedef uint16_t fmi3UInt16;
typedef int32_t fmi3Int32;
typedef uint32_t fmi3UInt32;
typedef int64_t fmi3Int64;
typedef uint64_t fmi3UInt64;
typedef bool fmi3Boolean;
typedef char fmi3Char;
typedef const fmi3Char *fmi3String;
typedef uint8_t fmi3Byte;
typedef const fmi3Byte *fmi3Binary;
typedef bool fmi3Clock;

typedef enum { fmi3OK, fmi3Warning, fmi3Discard, fmi3Error, fmi3Fatal } fmi3Status;
typedef enum { fmi3Independent, fmi3Constant, fmi3Fixed, fmi3Tunable, fmi3Discrete, fmi3Dependent } fmi3DependencyKind;
typedef enum { fmi3IntervalNotYetKnown, fmi3IntervalUnchanged, fmi3IntervalChanged } fmi3IntervalQualifier;

typedef void (*fmi3LogMessageCallback)(fmi3InstanceEnvironment, fmi3Status, fmi3String category, fmi3String message);
typedef void (*fmi3ClockUpdateCallback)(fmi3InstanceEnvironment);
typedef void (*fmi3IntermediateUpdateCallback)(fmi3InstanceEnvironment, fmi3Float64 time, fmi3Boolean set_requested,
                                               fmi3Boolean get_allowed, fmi3Boolean step_finished,
                                               fmi3Boolean can_return_early, fmi3Boolean *early_return_requested,
                                               fmi3Float64 *early_return_time);
typedef void (*fmi3LockPreemptionCallback)(void);
typedef void (*fmi3UnlockPreemptionCallback)(void);

#define SELFLOAD_FMI_VERSION "3.0"
#define SELFLOAD_STATUS fmi3Status
#define SELFLOAD_ERROR fmi3Error

typedef const fmi3ValueReference *VRs3; /* "const fmi3ValueReference valueReferences[]" */

/* Get/set of one type T: (instance, vr[], nvr, values[], nValues). */
#define SELFLOAD_FMI3_GETSET(X, T)                                                                                   \
    X(fmi3Get##T, (fmi3Instance c, VRs3 vr, size_t n, fmi3##T v[], size_t nv), (c, vr, n, v, nv))                   \
    X(fmi3Set##T, (fmi3Instance c, VRs3 vr, size_t n, const fmi3##T v[], size_t nv), (c, vr, n, v, nv))

/* 67 of the 70 functions that take an instance and return fmi3Status; with the special ones below (fmi3Reset,
 * fmi3GetFloat64 and fmi3SetFloat64, which have the shim's fast path, the three instantiate functions,
 * fmi3FreeInstance) and fmi3GetVersion these are the 75 functions of the FMI 3.0 API. */
#define SELFLOAD_FORWARDED(X)                                                                                        \
    X(fmi3SetDebugLogging, (fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]), (c, on, n, cat))        \
    X(fmi3EnterInitializationMode, (fmi3Instance c, fmi3Boolean tol_set, fmi3Float64 tol, fmi3Float64 t0,             \
                                    fmi3Boolean stop_set, fmi3Float64 stop),                                         \
      (c, tol_set, tol, t0, stop_set, stop))                                                                         \
    X(fmi3ExitInitializationMode, (fmi3Instance c), (c))                                                             \
    X(fmi3EnterEventMode, (fmi3Instance c), (c))                                                                     \
    X(fmi3Terminate, (fmi3Instance c), (c))                                                                          \
    SELFLOAD_FMI3_GETSET(X, Float32)                                                                                 \
    SELFLOAD_FMI3_GETSET(X, Int8)                                                                                    \
    SELFLOAD_FMI3_GETSET(X, UInt8)                                                                                   \
    SELFLOAD_FMI3_GETSET(X, Int16)                                                                                   \
    SELFLOAD_FMI3_GETSET(X, UInt16)                                                                                  \
    SELFLOAD_FMI3_GETSET(X, Int32)                                                                                   \
    SELFLOAD_FMI3_GETSET(X, UInt32)                                                                                  \
    SELFLOAD_FMI3_GETSET(X, Int64)                                                                                   \
    SELFLOAD_FMI3_GETSET(X, UInt64)                                                                                  \
    SELFLOAD_FMI3_GETSET(X, Boolean)                                                                                 \
    SELFLOAD_FMI3_GETSET(X, String)                                                                                  \
    X(fmi3GetBinary, (fmi3Instance c, VRs3 vr, size_t n, size_t sizes[], fmi3Binary v[], size_t nv),                 \
      (c, vr, n, sizes, v, nv))                                                                                      \
    X(fmi3SetBinary, (fmi3Instance c, VRs3 vr, size_t n, const size_t sizes[], const fmi3Binary v[], size_t nv),     \
      (c, vr, n, sizes, v, nv))                                                                                      \
    X(fmi3GetClock, (fmi3Instance c, VRs3 vr, size_t n, fmi3Clock v[]), (c, vr, n, v))                               \
    X(fmi3SetClock, (fmi3Instance c, VRs3 vr, size_t n, const fmi3Clock v[]), (c, vr, n, v))                         \
    X(fmi3GetNumberOfVariableDependencies, (fmi3Instance c, fmi3ValueReference vr, size_t * n), (c, vr, n))          \
    X(fmi3GetVariableDependencies,                                                                                   \
      (fmi3Instance c, fmi3ValueReference dep, size_t idep[], fmi3ValueReference ind[], size_t iind[],               \
       fmi3DependencyKind kinds[], size_t n),                                                                        \
      (c, dep, idep, ind, iind, kinds, n))                                                                           \
    X(fmi3GetFMUState, (fmi3Instance c, fmi3FMUState * s), (c, s))                                                   \
    X(fmi3SetFMUState, (fmi3Instance c, fmi3FMUState s), (c, s))                                                     \
    X(fmi3FreeFMUState, (fmi3Instance c, fmi3FMUState * s), (c, s))                                                  \
    X(fmi3SerializedFMUStateSize, (fmi3Instance c, fmi3FMUState s, size_t * size), (c, s, size))                     \
    X(fmi3SerializeFMUState, (fmi3Instance c, fmi3FMUState s, fmi3Byte b[], size_t size), (c, s, b, size))           \
    X(fmi3DeserializeFMUState, (fmi3Instance c, const fmi3Byte b[], size_t size, fmi3FMUState * s), (c, b, size, s))  \
    X(fmi3GetDirectionalDerivative,                                                                                  \
      (fmi3Instance c, VRs3 unknown, size_t nu, VRs3 known, size_t nk, const fmi3Float64 seed[], size_t ns,          \
       fmi3Float64 sens[], size_t nsens),                                                                            \
      (c, unknown, nu, known, nk, seed, ns, sens, nsens))                                                            \
    X(fmi3GetAdjointDerivative,                                                                                      \
      (fmi3Instance c, VRs3 unknown, size_t nu, VRs3 known, size_t nk, const fmi3Float64 seed[], size_t ns,          \
       fmi3Float64 sens[], size_t nsens),                                                                            \
      (c, unknown, nu, known, nk, seed, ns, sens, nsens))                                                            \
    X(fmi3EnterConfigurationMode, (fmi3Instance c), (c))                                                             \
    X(fmi3ExitConfigurationMode, (fmi3Instance c), (c))                                                              \
    X(fmi3GetIntervalDecimal, (fmi3Instance c, VRs3 vr, size_t n, fmi3Float64 iv[], fmi3IntervalQualifier q[]),      \
      (c, vr, n, iv, q))                                                                                             \
    X(fmi3GetIntervalFraction,                                                                                       \
      (fmi3Instance c, VRs3 vr, size_t n, fmi3UInt64 cnt[], fmi3UInt64 res[], fmi3IntervalQualifier q[]),            \
      (c, vr, n, cnt, res, q))                                                                                       \
    X(fmi3GetShiftDecimal, (fmi3Instance c, VRs3 vr, size_t n, fmi3Float64 sh[]), (c, vr, n, sh))                    \
    X(fmi3GetShiftFraction, (fmi3Instance c, VRs3 vr, size_t n, fmi3UInt64 cnt[], fmi3UInt64 res[]),                 \
      (c, vr, n, cnt, res))                                                                                          \
    X(fmi3SetIntervalDecimal, (fmi3Instance c, VRs3 vr, size_t n, const fmi3Float64 iv[]), (c, vr, n, iv))           \
    X(fmi3SetIntervalFraction, (fmi3Instance c, VRs3 vr, size_t n, const fmi3UInt64 cnt[], const fmi3UInt64 res[]),  \
      (c, vr, n, cnt, res))                                                                                          \
    X(fmi3SetShiftDecimal, (fmi3Instance c, VRs3 vr, size_t n, const fmi3Float64 sh[]), (c, vr, n, sh))              \
    X(fmi3SetShiftFraction, (fmi3Instance c, VRs3 vr, size_t n, const fmi3UInt64 cnt[], const fmi3UInt64 res[]),     \
      (c, vr, n, cnt, res))                                                                                          \
    X(fmi3EvaluateDiscreteStates, (fmi3Instance c), (c))                                                             \
    X(fmi3UpdateDiscreteStates,                                                                                      \
      (fmi3Instance c, fmi3Boolean * update, fmi3Boolean * term, fmi3Boolean * nominals, fmi3Boolean * values,       \
       fmi3Boolean * next_defined, fmi3Float64 * next_time),                                                         \
      (c, update, term, nominals, values, next_defined, next_time))                                                  \
    X(fmi3EnterContinuousTimeMode, (fmi3Instance c), (c))                                                            \
    X(fmi3CompletedIntegratorStep, (fmi3Instance c, fmi3Boolean no_set, fmi3Boolean * event, fmi3Boolean * term),    \
      (c, no_set, event, term))                                                                                      \
    X(fmi3SetTime, (fmi3Instance c, fmi3Float64 t), (c, t))                                                          \
    X(fmi3SetContinuousStates, (fmi3Instance c, const fmi3Float64 x[], size_t n), (c, x, n))                         \
    X(fmi3GetContinuousStateDerivatives, (fmi3Instance c, fmi3Float64 dx[], size_t n), (c, dx, n))                   \
    X(fmi3GetEventIndicators, (fmi3Instance c, fmi3Float64 z[], size_t n), (c, z, n))                                \
    X(fmi3GetContinuousStates, (fmi3Instance c, fmi3Float64 x[], size_t n), (c, x, n))                               \
    X(fmi3GetNominalsOfContinuousStates, (fmi3Instance c, fmi3Float64 nom[], size_t n), (c, nom, n))                 \
    X(fmi3GetNumberOfEventIndicators, (fmi3Instance c, size_t * n), (c, n))                                          \
    X(fmi3GetNumberOfContinuousStates, (fmi3Instance c, size_t * n), (c, n))                                         \
    X(fmi3EnterStepMode, (fmi3Instance c), (c))                                                                      \
    X(fmi3GetOutputDerivatives,                                                                                      \
      (fmi3Instance c, VRs3 vr, size_t n, const fmi3Int32 orders[], fmi3Float64 v[], size_t nv),                     \
      (c, vr, n, orders, v, nv))                                                                                     \
    X(fmi3DoStep,                                                                                                    \
      (fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean no_set, fmi3Boolean * event, fmi3Boolean * term,    \
       fmi3Boolean * early, fmi3Float64 * last),                                                                     \
      (c, t, h, no_set, event, term, early, last))                                                                   \
    X(fmi3ActivateModelPartition, (fmi3Instance c, fmi3ValueReference clock, fmi3Float64 t), (c, clock, t))

#define SELFLOAD_FMI3_INSTANTIATE_COMMON                                                                             \
    fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible, fmi3Boolean logging_on

/* The entry points that are not plain forwards, resolved in the original binary like the forwarded ones. */
#define SELFLOAD_SPECIAL(X)                                                                                          \
    X(fmi3Instance, fmi3InstantiateCoSimulation,                                                                     \
      (SELFLOAD_FMI3_INSTANTIATE_COMMON, fmi3Boolean event_mode, fmi3Boolean early_return, VRs3 intermediate,        \
       size_t n_intermediate, fmi3InstanceEnvironment env, fmi3LogMessageCallback log,                               \
       fmi3IntermediateUpdateCallback update))                                                                       \
    X(fmi3Instance, fmi3InstantiateModelExchange,                                                                    \
      (SELFLOAD_FMI3_INSTANTIATE_COMMON, fmi3InstanceEnvironment env, fmi3LogMessageCallback log))                   \
    X(fmi3Instance, fmi3InstantiateScheduledExecution,                                                               \
      (SELFLOAD_FMI3_INSTANTIATE_COMMON, fmi3InstanceEnvironment env, fmi3LogMessageCallback log,                    \
       fmi3ClockUpdateCallback clock, fmi3LockPreemptionCallback lock_cb, fmi3UnlockPreemptionCallback unlock_cb))         \
    X(void, fmi3FreeInstance, (fmi3Instance c))                                                                      \
    X(fmi3Status, fmi3Reset, (fmi3Instance c))                                                                       \
    X(fmi3Status, fmi3GetFloat64, (fmi3Instance c, VRs3 vr, size_t n, fmi3Float64 v[], size_t nv))                   \
    X(fmi3Status, fmi3SetFloat64, (fmi3Instance c, VRs3 vr, size_t n, const fmi3Float64 v[], size_t nv))

#endif

/* ---------------------------------------------------------------------------------------------- entry points */
#ifdef SELFLOAD_ENTRY_POINTS

SELFLOAD_EXPORT const char *fmi3GetVersion(void) { return SELFLOAD_FMI_VERSION; }

/* Find and start Python and load the original binary; on failure, one message through the host's logger
 * (stderr when it gave none) and 0. FMI 3.0's logger takes the message as it is (no printf format). */
static int selfload_ready3(fmi3InstanceEnvironment env, fmi3LogMessageCallback log)
{
    const char *problem = selfload_prepare();
    if (!problem)
        return 1;
    if (log)
        log(env, fmi3Error, "logStatusError", problem);
    else
        selfload_log_stderr(problem);
    return 0;
}

SELFLOAD_EXPORT fmi3Instance fmi3InstantiateCoSimulation(SELFLOAD_FMI3_INSTANTIATE_COMMON, fmi3Boolean event_mode,
                                                         fmi3Boolean early_return, VRs3 intermediate,
                                                         size_t n_intermediate, fmi3InstanceEnvironment env,
                                                         fmi3LogMessageCallback log,
                                                         fmi3IntermediateUpdateCallback update)
{
    if (!selfload_ready3(env, log))
        return NULL;
    fast_expect(NULL);
    return fast_adopted(original.fmi3InstantiateCoSimulation(name, token, resources, visible, logging_on,
                                                             event_mode, early_return, intermediate,
                                                             n_intermediate, env, log, update));
}

SELFLOAD_EXPORT fmi3Instance fmi3InstantiateModelExchange(SELFLOAD_FMI3_INSTANTIATE_COMMON,
                                                          fmi3InstanceEnvironment env, fmi3LogMessageCallback log)
{
    if (!selfload_ready3(env, log))
        return NULL;
    fast_expect(NULL);
    return fast_adopted(original.fmi3InstantiateModelExchange(name, token, resources, visible, logging_on, env, log));
}

SELFLOAD_EXPORT fmi3Instance fmi3InstantiateScheduledExecution(SELFLOAD_FMI3_INSTANTIATE_COMMON,
                                                               fmi3InstanceEnvironment env,
                                                               fmi3LogMessageCallback log,
                                                               fmi3ClockUpdateCallback clock,
                                                               fmi3LockPreemptionCallback lock_cb,
                                                               fmi3UnlockPreemptionCallback unlock_cb)
{
    if (!selfload_ready3(env, log))
        return NULL;
    fast_expect(NULL);
    return fast_adopted(original.fmi3InstantiateScheduledExecution(name, token, resources, visible, logging_on, env,
                                                                   log, clock, lock_cb, unlock_cb));
}

SELFLOAD_EXPORT void fmi3FreeInstance(fmi3Instance c)
{
    fast_forget(c);
    if (original.fmi3FreeInstance)
        original.fmi3FreeInstance(c);
}

/* pythonfmu3's reset makes a new Python instance: the fast path follows it (or ends, if the reset fails). */
SELFLOAD_EXPORT fmi3Status fmi3Reset(fmi3Instance c)
{
    fmi3Status st;
    if (!original.fmi3Reset)
        return fmi3Error;
    fast_expect(c);
    st = original.fmi3Reset(c);
    if (st <= fmi3Warning)
        fast_adopt(c);
    return st;
}

/* The fast path (selfload.c) when every value reference names one scalar, else pythonfmu3's. */
SELFLOAD_EXPORT fmi3Status fmi3GetFloat64(fmi3Instance c, VRs3 vr, size_t n, fmi3Float64 v[], size_t nv)
{
    fmi3Status st;
    if (nv == n && fast_get(c, vr, n, v))
        return fmi3OK;
    st = original.fmi3GetFloat64 ? original.fmi3GetFloat64(c, vr, n, v, nv) : fmi3Error;
    if (st >= fmi3Error && fast_count)
        fast_forget(c);
    return st;
}

SELFLOAD_EXPORT fmi3Status fmi3SetFloat64(fmi3Instance c, VRs3 vr, size_t n, const fmi3Float64 v[], size_t nv)
{
    fmi3Status st;
    if (nv == n && fast_set(c, vr, n, v))
        return fmi3OK;
    st = original.fmi3SetFloat64 ? original.fmi3SetFloat64(c, vr, n, v, nv) : fmi3Error;
    if (st >= fmi3Error && fast_count)
        fast_forget(c);
    return st;
}

#endif
