/*
 * The study benchmark's reference: a plain C loop over the packed Segway FMU's binary through the FMI 2.0 C API,
 * what the native engine's runs per second are measured against (`bash scripts/study.sh bench` compiles it with
 * the machine's `cc -O2` and runs it beside the engines).
 *
 * One instance, reused: for each run fmi2Reset (but before the first), fmi2SetupExperiment, fmi2SetReal of
 * theta_i and t_hold, fmi2EnterInitializationMode, fmi2ExitInitializationMode, then stop/h times fmi2GetReal of
 * the five outputs and fmi2DoStep, and fmi2GetReal once more at the end. No figures are computed and nothing is
 * checked but the statuses: this is the floor a master cannot go below, not a study.
 *
 *   plain_loop BINARY GUID RESOURCE_URI STEP STOP VR_THETA_I VR_T_HOLD VR_X VR_V VR_THETA VR_OMEGA VR_TORQUE
 *
 * reads the runs from stdin, one "theta_i t_hold" pair a line, and prints one line: runs, wall seconds, CPU
 * seconds (both of the runs alone, the loading left out) and the sum of the final x over the runs (a check that
 * it ran what the engines ran).
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef int fmi2Status;

typedef struct {
    void (*logger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*Instantiate)(fmi2String, int, fmi2String, fmi2String, const fmi2CallbackFunctions *,
                                     fmi2Boolean, fmi2Boolean);
typedef fmi2Status (*Transition)(fmi2Component);
typedef fmi2Status (*SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
typedef fmi2Status (*Reals)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
typedef fmi2Status (*SetReals)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Real *);
typedef fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String format, ...)
{
    va_list args;
    (void)env;
    va_start(args, format);
    fprintf(stderr, "%s [%d %s] ", name, status, category);
    vfprintf(stderr, format, args);
    fputc('\n', stderr);
    va_end(args);
}

static void *symbol(void *library, const char *name)
{
    void *f = dlsym(library, name);
    if (!f) {
        fprintf(stderr, "plain_loop: %s is missing\n", name);
        exit(2);
    }
    return f;
}

static double seconds(clockid_t clock)
{
    struct timespec t;
    clock_gettime(clock, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

#define CHECK(call)                                                                                                  \
    do {                                                                                                             \
        if ((call) != 0) {                                                                                           \
            fprintf(stderr, "plain_loop: run %ld: %s failed\n", runs, #call);                                        \
            return 1;                                                                                                \
        }                                                                                                            \
    } while (0)

int main(int argc, char **argv)
{
    if (argc != 13) {
        fprintf(stderr, "usage: plain_loop BINARY GUID RESOURCE_URI STEP STOP VR_THETA_I VR_T_HOLD VR_X VR_V VR_THETA "
                        "VR_OMEGA VR_TORQUE < runs\n");
        return 2;
    }
    void *library = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!library) {
        fprintf(stderr, "plain_loop: %s\n", dlerror());
        return 2;
    }
    Instantiate instantiate = (Instantiate)symbol(library, "fmi2Instantiate");
    Transition reset = (Transition)symbol(library, "fmi2Reset");
    SetupExperiment setup = (SetupExperiment)symbol(library, "fmi2SetupExperiment");
    Transition enter = (Transition)symbol(library, "fmi2EnterInitializationMode");
    Transition leave = (Transition)symbol(library, "fmi2ExitInitializationMode");
    SetReals set_real = (SetReals)symbol(library, "fmi2SetReal");
    Reals get_real = (Reals)symbol(library, "fmi2GetReal");
    DoStep do_step = (DoStep)symbol(library, "fmi2DoStep");
    void (*free_instance)(fmi2Component) = (void (*)(fmi2Component))symbol(library, "fmi2FreeInstance");

    double h = atof(argv[4]), stop = atof(argv[5]);
    long steps = lround(stop / h);
    fmi2ValueReference parameters[2] = {(fmi2ValueReference)atoi(argv[6]), (fmi2ValueReference)atoi(argv[7])};
    fmi2ValueReference outputs[5];
    for (int i = 0; i < 5; i++)
        outputs[i] = (fmi2ValueReference)atoi(argv[8 + i]);

    /* Every run's parameters first, so that reading them is not timed. */
    size_t capacity = 1024, count = 0;
    double *values = malloc(2 * capacity * sizeof *values);
    while (values && scanf("%lf %lf", &values[2 * count], &values[2 * count + 1]) == 2) {
        if (++count == capacity) {
            capacity *= 2;
            values = realloc(values, 2 * capacity * sizeof *values);
        }
    }
    if (!values)
        return 2;

    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("plain", 1 /* fmi2CoSimulation */, argv[2], argv[3], &callbacks, 0, 0);
    if (!c) {
        fprintf(stderr, "plain_loop: fmi2Instantiate failed\n");
        return 1;
    }
    double wall = seconds(CLOCK_MONOTONIC), cpu = seconds(CLOCK_PROCESS_CPUTIME_ID), x_sum = 0.0;
    long runs;
    for (runs = 0; runs < (long)count; runs++) {
        double y[5];
        if (runs > 0)
            CHECK(reset(c));
        CHECK(setup(c, 0, 0.0, 0.0, 1, stop));
        CHECK(set_real(c, parameters, 2, &values[2 * runs]));
        CHECK(enter(c));
        CHECK(leave(c));
        for (long k = 0; k < steps; k++) {
            CHECK(get_real(c, outputs, 5, y));
            CHECK(do_step(c, k * h, h, 1));
        }
        CHECK(get_real(c, outputs, 5, y));
        x_sum += y[0];
    }
    wall = seconds(CLOCK_MONOTONIC) - wall;
    cpu = seconds(CLOCK_PROCESS_CPUTIME_ID) - cpu;
    free_instance(c);
    printf("%ld %.9f %.9f %.17g\n", runs, wall, cpu, x_sum);
    return 0;
}
