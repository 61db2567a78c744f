/*
 * A minimal FMI 2.0 Co-Simulation FMU of SegwayController's law in plain C: the benchmark's measure of what the
 * FMI layer should cost (scripts/bench.sh builds it with the machine's `cc -O2` into a shared library; the Rust
 * benchmark loads it like a master, by dlsym, and times fmi2SetReal(4 inputs) + fmi2DoStep + fmi2GetReal(torque)
 * on it alternately with the same three calls on SegwayController).
 *
 * It does what the standard asks of these calls and no more, in the manner of the Reference-FMUs: a NULL check of
 * the instance, the state machine as one bit mask per function, value references checked against the table,
 * causality checked on set, the communication point checked against the instance's time. The law is the
 * controller's (docs/model.md, "The two-mode controller"): mode 1 T = K1 (s - [0, v_ref, theta_i, 0]) until t_hold,
 * then the stop target x + stop_factor v latched at the first communication point at or after t_hold and
 * T = -K2 (s - [x_target, 0, 0, 0]). The gains and references are parameters, set by the master during
 * initialization (the benchmark sets the ones SegwayController designs), so that both compute the same torques.
 * Logging, FMU states and the other calls are left out: the benchmark does not use them.
 */
#include <math.h>
#include <stdlib.h>

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;

/* The variable table: inputs, the output, then the parameters. */
enum {
    VR_X, VR_V, VR_THETA, VR_OMEGA, /* inputs: the measured plant state */
    VR_TORQUE,                      /* output */
    VR_K1, VR_K2 = VR_K1 + 4,       /* parameters: the two gain rows */
    VR_V_REF = VR_K2 + 4, VR_THETA_I, VR_T_HOLD, VR_STOP_FACTOR, VR_TORQUE_LIMIT,
    VR_COUNT
};

/* States of the FMI 2.0 Co-Simulation state machine, one bit each. */
enum {
    INSTANTIATED = 1 << 0,
    INITIALIZATION_MODE = 1 << 1,
    STEP_COMPLETE = 1 << 2,
    TERMINATED = 1 << 3,
    ERROR_STATE = 1 << 4,
};

typedef struct {
    int state;
    double start_time, time;
    double values[VR_COUNT];
    int latched;
    double x_target;
    int dirty;
} Instance;

static int parameter(fmi2ValueReference vr) { return vr >= VR_K1; }

static int released(const Instance *c, double elapsed)
{
    double t_hold = c->values[VR_T_HOLD];
    return c->latched || elapsed >= t_hold - 1e-9 * fmax(fabs(t_hold), 1.0);
}

static void calculate(Instance *c)
{
    const double *p = c->values;
    double s[4] = {p[VR_X], p[VR_V], p[VR_THETA], p[VR_OMEGA]};
    double torque;
    if (!c->latched) c->x_target = s[0] + p[VR_STOP_FACTOR] * s[1];
    if (released(c, c->time - c->start_time)) {
        const double *k = p + VR_K2;
        torque = -(k[0] * (s[0] - c->x_target) + k[1] * s[1] + k[2] * s[2] + k[3] * s[3]);
    } else {
        const double *k = p + VR_K1;
        torque = k[0] * s[0] + k[1] * (s[1] - p[VR_V_REF]) + k[2] * (s[2] - p[VR_THETA_I]) + k[3] * s[3];
    }
    double limit = p[VR_TORQUE_LIMIT];
    if (limit > 0.0 && fabs(torque) > limit) torque = torque > 0.0 ? limit : -limit;
    c->values[VR_TORQUE] = torque;
    c->dirty = 0;
}

static fmi2Status fail(Instance *c)
{
    c->state = ERROR_STATE;
    return fmi2Error;
}

fmi2Component fmi2Instantiate(fmi2String name, int type, fmi2String guid, fmi2String resources,
                              const void *functions, fmi2Boolean visible, fmi2Boolean logging)
{
    (void)name, (void)type, (void)guid, (void)resources, (void)functions, (void)visible, (void)logging;
    Instance *c = calloc(1, sizeof *c);
    if (c) {
        c->state = INSTANTIATED;
        c->dirty = 1;
    }
    return c;
}

void fmi2FreeInstance(fmi2Component component) { free(component); }

fmi2Status fmi2Reset(fmi2Component component)
{
    Instance *c = component;
    if (!c) return fmi2Error;
    *c = (Instance){.state = INSTANTIATED, .dirty = 1};
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean tolerance_defined, fmi2Real tolerance,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop)
{
    Instance *c = component;
    (void)tolerance_defined, (void)tolerance, (void)stop_defined, (void)stop;
    if (!c) return fmi2Error;
    if (!(c->state & INSTANTIATED)) return fail(c);
    c->start_time = c->time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component component)
{
    Instance *c = component;
    if (!c) return fmi2Error;
    if (!(c->state & INSTANTIATED)) return fail(c);
    c->state = INITIALIZATION_MODE;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component component)
{
    Instance *c = component;
    if (!c) return fmi2Error;
    if (!(c->state & INITIALIZATION_MODE)) return fail(c);
    c->state = STEP_COMPLETE;
    c->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    Instance *c = component;
    if (!c) return fmi2Error;
    if (!(c->state & (INSTANTIATED | INITIALIZATION_MODE | STEP_COMPLETE))) return fail(c);
    if (nvr > 0 && (!vr || !value)) return fail(c);
    for (size_t i = 0; i < nvr; i++) {
        fmi2ValueReference r = vr[i];
        if (r >= VR_COUNT || r == VR_TORQUE || (parameter(r) && c->state == STEP_COMPLETE)) return fail(c);
        c->values[r] = value[i];
    }
    c->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Instance *c = component;
    if (!c) return fmi2Error;
    if (!(c->state & (INITIALIZATION_MODE | STEP_COMPLETE | TERMINATED | ERROR_STATE))) return fail(c);
    if (nvr > 0 && (!vr || !value)) return fail(c);
    if (c->dirty) calculate(c);
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= VR_COUNT) return fail(c);
        value[i] = c->values[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component component, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior)
{
    Instance *c = component;
    (void)no_set_prior;
    if (!c) return fmi2Error;
    if (!(c->state & STEP_COMPLETE)) return fail(c);
    if (!(h > 0.0) || fabs(t - c->time) > 1e-9 * fmax(fabs(c->time), 1.0)) return fail(c);
    /* The release: the inputs are the plant state at this communication point. */
    if (!c->latched && released(c, t - c->start_time)) {
        c->x_target = c->values[VR_X] + c->values[VR_STOP_FACTOR] * c->values[VR_V];
        c->latched = 1;
    }
    c->time = t + h;
    c->dirty = 1;
    return fmi2OK;
}
