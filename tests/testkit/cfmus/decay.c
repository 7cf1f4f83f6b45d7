/* Test FMU "Decay": dx/dt = -a x + u, one C source for both FMI 2.0 interfaces.
 *
 * Model Exchange: the state x, its derivative, a time event at t_kick (x jumps to x_kick; none when t_kick < 0).
 * Co-Simulation: fmi2DoStep integrates exactly over the step (u held); when t_end > 0 and a step would pass
 * t_end, the FMU ends the simulation there: fmi2Discard, fmi2Terminated true, fmi2LastSuccessfulTime = t_end
 * (mode 0), or a plain fmi2Discard without termination (mode 1).
 * Strings: the parameter `label` is copied to the output `tag` ("<label>:<steps>").
 * Value references: Real 0 x, 1 a, 2 x0, 3 u, 4 der(x), 5 t_kick, 6 x_kick, 7 t_end, 8 time_out;
 * Integer 0 mode, 1 steps; String 0 label, 1 tag.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

typedef struct {
    fmi2Real r[9];
    fmi2Integer i[2];
    char label[128];
    char tag[160];
    fmi2Real time;
    fmi2Boolean kicked, terminated;
    fmi2Real last_ok;
    fmi2CallbackFunctions cb;
    char name[64];
} Model;

enum { X, A, X0, U, DX, T_KICK, X_KICK, T_END, TIME_OUT };

static void update(Model *m) {
    m->r[DX] = -m->r[A] * m->r[X] + m->r[U];
    m->r[TIME_OUT] = m->time;
    snprintf(m->tag, sizeof m->tag, "%s:%d", m->label, (int)m->i[1]);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) { return fmi2OK; }

static void defaults(Model *m) {
    m->r[X] = 1.0; m->r[A] = 1.0; m->r[X0] = 1.0; m->r[U] = 0.0; m->r[T_KICK] = -1.0; m->r[X_KICK] = 0.0;
    m->r[T_END] = 0.0; m->time = 0.0; m->i[0] = 0; m->i[1] = 0;
    strcpy(m->label, "decay"); m->kicked = fmi2False; m->terminated = fmi2False; m->last_ok = 0.0;
    update(m);
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String loc,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    Model *m = (Model *)calloc(1, sizeof(Model));
    if (!m) return NULL;
    m->cb = *cb;
    strncpy(m->name, name ? name : "decay", sizeof m->name - 1);
    defaults(m);
    return m;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start, fmi2Boolean stopDef,
                               fmi2Real stop) { ((Model *)c)->time = start; return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Model *m = (Model *)c;
    m->r[X] = m->r[X0];
    m->last_ok = m->time;
    update(m);
    return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) {
    Model *m = (Model *)c;
    fmi2CallbackFunctions cb = m->cb;
    defaults(m);
    m->cb = cb;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Model *m = (Model *)c;
    update(m);
    for (size_t k = 0; k < n; k++) { if (vr[k] > 8) return fmi2Error; v[k] = m->r[vr[k]]; }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    Model *m = (Model *)c;
    for (size_t k = 0; k < n; k++) { if (vr[k] > 1) return fmi2Error; v[k] = m->i[vr[k]]; }
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    Model *m = (Model *)c;
    update(m);
    for (size_t k = 0; k < n; k++) {
        if (vr[k] == 0) v[k] = m->label; else if (vr[k] == 1) v[k] = m->tag; else return fmi2Error;
    }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Model *m = (Model *)c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] > 8 || vr[k] == DX || vr[k] == TIME_OUT) return fmi2Error;
        m->r[vr[k]] = v[k];
    }
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    Model *m = (Model *)c;
    for (size_t k = 0; k < n; k++) { if (vr[k] != 0) return fmi2Error; m->i[0] = v[k]; }
    return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    Model *m = (Model *)c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] != 0 || !v[k]) return fmi2Error;
        strncpy(m->label, v[k], sizeof m->label - 1);
        m->label[sizeof m->label - 1] = 0;
    }
    return fmi2OK;
}

/* FMU state: not supported (canGetAndSetFMUstate is false) */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference k[], size_t nk, const fmi2Real dk[], fmi2Real du[]) {
    return fmi2Error;
}

/* ---------------------------------------------------------------- Model Exchange */
fmi2Status fmi2EnterEventMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *e) {
    Model *m = (Model *)c;
    e->newDiscreteStatesNeeded = fmi2False;
    e->terminateSimulation = fmi2False;
    e->nominalsOfContinuousStatesChanged = fmi2False;
    e->valuesOfContinuousStatesChanged = fmi2False;
    if (m->r[T_KICK] >= 0.0 && !m->kicked && m->time >= m->r[T_KICK] - 1e-12) {
        m->r[X] = m->r[X_KICK];
        m->kicked = fmi2True;
        e->valuesOfContinuousStatesChanged = fmi2True;
    }
    e->nextEventTimeDefined = (m->r[T_KICK] >= 0.0 && !m->kicked) ? fmi2True : fmi2False;
    e->nextEventTime = m->r[T_KICK];
    update(m);
    return fmi2OK;
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSet, fmi2Boolean *enter, fmi2Boolean *term) {
    *enter = fmi2False;
    *term = fmi2False;
    return fmi2OK;
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { ((Model *)c)->time = t; return fmi2OK; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    Model *m = (Model *)c;
    if (nx != 1) return fmi2Error;
    m->r[X] = x[0];
    return fmi2OK;
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    Model *m = (Model *)c;
    if (nx != 1) return fmi2Error;
    update(m);
    dx[0] = m->r[DX];
    return fmi2OK;
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) { return nz ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    if (nx != 1) return fmi2Error;
    x[0] = ((Model *)c)->r[X];
    return fmi2OK;
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    if (nx != 1) return fmi2Error;
    x[0] = 1.0;
    return fmi2OK;
}

/* ---------------------------------------------------------------- Co-Simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer o[], const fmi2Real v[]) { return fmi2Error; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer o[], fmi2Real v[]) { return fmi2Error; }
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSet) {
    Model *m = (Model *)c;
    fmi2Real a = m->r[A], u = m->r[U], target = t + h;
    fmi2Boolean ending = m->r[T_END] > 0.0 && target > m->r[T_END] + 1e-12;
    if (ending) target = m->r[T_END];
    fmi2Real dt = target - t;
    fmi2Real xs = a != 0.0 ? u / a : 0.0;
    m->r[X] = a != 0.0 ? xs + (m->r[X] - xs) * exp(-a * dt) : m->r[X] + u * dt;
    m->time = target;
    m->last_ok = target;
    m->i[1] += 1;
    update(m);
    if (ending) {
        m->terminated = m->i[0] == 0 ? fmi2True : fmi2False;
        if (m->cb.logger)
            m->cb.logger(m->cb.componentEnvironment, m->name, fmi2Discard, "logStatusDiscard",
                         m->terminated ? "end of the counter reached at t=%g" : "step discarded at t=%g", target);
        return fmi2Discard;
    }
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { return fmi2Discard; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = ((Model *)c)->last_ok;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    if (s != fmi2Terminated) return fmi2Discard;
    *v = ((Model *)c)->terminated;
    return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { return fmi2Discard; }
