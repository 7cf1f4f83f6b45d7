/*
 * The FMI 2.0 edition of the self-loading shim: the C types of the FMI 2.0 API (only what a forwarder needs),
 * the functions the shim forwards to pythonfmu's binary, and the ones it answers itself.
 *
 * An edition of the shim is this one header: selfload.c includes it (SELFLOAD_FMI=2) and expects
 *   SELFLOAD_FMI_VERSION            the version string the API's GetVersion answers
 *   SELFLOAD_FORWARDED(X)           X(name, (parameters), (arguments)) for every forwarded function that
 *                                   returns the edition's status type
 *   SELFLOAD_STATUS, SELFLOAD_ERROR the status type and its error value (what a forwarded call returns when
 *                                   the original binary is not loaded)
 * and defines the entry points that are not plain forwards (instantiate, free instance, version) below the
 * line "entry points", using selfload_prepare() and selfload_log_stderr() of selfload.c.
 * The FMI 3.0 edition is a second header of the same shape (fmi3* names, fmi3InstantiateCoSimulation, ...).
 */

#ifndef SELFLOAD_FMI2_H
#define SELFLOAD_FMI2_H

#include <stddef.h>

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;

typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

#define SELFLOAD_FMI_VERSION "2.0"
#define SELFLOAD_TYPES_PLATFORM "default"
#define SELFLOAD_STATUS fmi2Status
#define SELFLOAD_ERROR fmi2Error

typedef const fmi2ValueReference *VRs; /* the value-reference arrays, "const fmi2ValueReference vr[]" */

/* 27 of the 30 functions that take an instance and return fmi2Status; with the special ones below (fmi2Reset,
 * fmi2GetReal and fmi2SetReal, which have the shim's fast path, fmi2Instantiate, fmi2FreeInstance), fmi2GetVersion
 * and fmi2GetTypesPlatform these are the 34 functions of an FMI 2.0 co-simulation binary. */
#define SELFLOAD_FORWARDED(X)                                                                                        \
    X(fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]), (c, on, n, cat))       \
    X(fmi2SetupExperiment, (fmi2Component c, fmi2Boolean tol_set, fmi2Real tol, fmi2Real t0, fmi2Boolean stop_set,     \
                            fmi2Real stop),                                                                        \
      (c, tol_set, tol, t0, stop_set, stop))                                                                         \
    X(fmi2EnterInitializationMode, (fmi2Component c), (c))                                                           \
    X(fmi2ExitInitializationMode, (fmi2Component c), (c))                                                            \
    X(fmi2Terminate, (fmi2Component c), (c))                                                                         \
    X(fmi2GetInteger, (fmi2Component c, VRs vr, size_t n, fmi2Integer v[]), (c, vr, n, v))                           \
    X(fmi2GetBoolean, (fmi2Component c, VRs vr, size_t n, fmi2Boolean v[]), (c, vr, n, v))                           \
    X(fmi2GetString, (fmi2Component c, VRs vr, size_t n, fmi2String v[]), (c, vr, n, v))                             \
    X(fmi2SetInteger, (fmi2Component c, VRs vr, size_t n, const fmi2Integer v[]), (c, vr, n, v))                     \
    X(fmi2SetBoolean, (fmi2Component c, VRs vr, size_t n, const fmi2Boolean v[]), (c, vr, n, v))                     \
    X(fmi2SetString, (fmi2Component c, VRs vr, size_t n, const fmi2String v[]), (c, vr, n, v))                       \
    X(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate * s), (c, s))                                                  \
    X(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), (c, s))                                                    \
    X(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate * s), (c, s))                                                 \
    X(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t * size), (c, s, size))                    \
    X(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size), (c, s, b, size))          \
    X(fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate * s), (c, b, size, s)) \
    X(fmi2GetDirectionalDerivative,                                                                                  \
      (fmi2Component c, VRs unknown, size_t nu, VRs known, size_t nk, const fmi2Real dk[], fmi2Real du[]),           \
      (c, unknown, nu, known, nk, dk, du))                                                                           \
    X(fmi2SetRealInputDerivatives, (fmi2Component c, VRs vr, size_t n, const fmi2Integer order[], const fmi2Real v[]), \
      (c, vr, n, order, v))                                                                                          \
    X(fmi2GetRealOutputDerivatives, (fmi2Component c, VRs vr, size_t n, const fmi2Integer order[], fmi2Real v[]),    \
      (c, vr, n, order, v))                                                                                          \
    X(fmi2DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_rollback), (c, t, h, no_rollback))        \
    X(fmi2CancelStep, (fmi2Component c), (c))                                                                        \
    X(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status * v), (c, k, v))                           \
    X(fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Real * v), (c, k, v))                         \
    X(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer * v), (c, k, v))                   \
    X(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Boolean * v), (c, k, v))                   \
    X(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String * v), (c, k, v))

/* The entry points that are not plain forwards, resolved in the original binary like the forwarded ones. */
#define SELFLOAD_SPECIAL(X)                                                                                          \
    X(fmi2Component, fmi2Instantiate,                                                                                \
      (fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources, const fmi2CallbackFunctions *cb,       \
       fmi2Boolean visible, fmi2Boolean logging_on))                                                                 \
    X(void, fmi2FreeInstance, (fmi2Component c))                                                                     \
    X(fmi2Status, fmi2Reset, (fmi2Component c))                                                                      \
    X(fmi2Status, fmi2GetReal, (fmi2Component c, VRs vr, size_t n, fmi2Real v[]))                                    \
    X(fmi2Status, fmi2SetReal, (fmi2Component c, VRs vr, size_t n, const fmi2Real v[]))

#endif

/* ---------------------------------------------------------------------------------------------- entry points */
#ifdef SELFLOAD_ENTRY_POINTS

SELFLOAD_EXPORT const char *fmi2GetVersion(void) { return SELFLOAD_FMI_VERSION; }

SELFLOAD_EXPORT const char *fmi2GetTypesPlatform(void) { return SELFLOAD_TYPES_PLATFORM; }

/* Finds and starts Python, loads the original binary, then instantiates through it. On failure: NULL after one
 * message through the host's logger (stderr when it gave none); the message is an argument, never a format. */
SELFLOAD_EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                                              const fmi2CallbackFunctions *cb, fmi2Boolean visible,
                                              fmi2Boolean logging_on)
{
    const char *problem = selfload_prepare();
    if (problem) {
        if (cb && cb->logger)
            cb->logger(cb->componentEnvironment, name ? name : "", fmi2Error, "logStatusError", "%s", problem);
        else
            selfload_log_stderr(problem);
        return NULL;
    }
    fast_expect(NULL);
    return fast_adopted(original.fmi2Instantiate(name, type, guid, resources, cb, visible, logging_on));
}

SELFLOAD_EXPORT void fmi2FreeInstance(fmi2Component c)
{
    fast_forget(c);
    if (original.fmi2FreeInstance)
        original.fmi2FreeInstance(c);
}

/* pythonfmu's reset makes a new Python instance: the fast path follows it (or ends, if the reset fails). */
SELFLOAD_EXPORT fmi2Status fmi2Reset(fmi2Component c)
{
    fmi2Status st;
    if (!original.fmi2Reset)
        return fmi2Error;
    fast_expect(c);
    st = original.fmi2Reset(c);
    if (st <= fmi2Warning)
        fast_adopt(c);
    return st;
}

/* The fast path (selfload.c), else pythonfmu's. */
SELFLOAD_EXPORT fmi2Status fmi2GetReal(fmi2Component c, VRs vr, size_t n, fmi2Real v[])
{
    fmi2Status st;
    if (fast_get(c, vr, n, v))
        return fmi2OK;
    st = original.fmi2GetReal ? original.fmi2GetReal(c, vr, n, v) : fmi2Error;
    if (st >= fmi2Error && fast_count)
        fast_forget(c);
    return st;
}

SELFLOAD_EXPORT fmi2Status fmi2SetReal(fmi2Component c, VRs vr, size_t n, const fmi2Real v[])
{
    fmi2Status st;
    if (fast_set(c, vr, n, v))
        return fmi2OK;
    st = original.fmi2SetReal ? original.fmi2SetReal(c, vr, n, v) : fmi2Error;
    if (st >= fmi2Error && fast_count)
        fast_forget(c);
    return st;
}

#endif
