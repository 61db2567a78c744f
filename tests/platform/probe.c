/* A minimal FMI master in C that runs on every platform the FMUs are built for: natively on x86_64 Linux, under
 * wine for Windows, under qemu-user for Linux on ARM. It loads one FMU binary and executes a script read from
 * standard input, one call per line, printing one transcript line per call: the call, its status and the values
 * it read, every Real as %a (exact bits) and %.17g. tests/python/test_platforms.py writes the scripts and compares
 * the transcripts of the platforms line by line; the x86_64 Linux transcript is the reference, itself checked
 * against the standard's tables and the reference integrations by the Rust tests.
 *
 * Only the declarations the probe calls are written here (the FMI 2.0 and 3.0 C types, by their meaning in the
 * standards): the probe needs no FMI header and builds with any C99 compiler.
 *
 *   probe LIBRARY < SCRIPT
 *
 * Script lines (words separated by spaces; instances are numbered from 0 in the order they are made):
 *   symbol NAME                      is NAME exported? ("symbol NAME found" or "missing")
 *   instantiate2 NAME GUID TYPE      fmi2Instantiate, TYPE 0 = Model Exchange, 1 = Co-Simulation
 *   instantiate3cs NAME TOKEN        fmi3InstantiateCoSimulation (no event mode, no early return)
 *                                    (FMI 3.0 instances with loggingOn = true: with false, FMI 3.0, 2.3.1, calls
 *                                    no logger at all, and the refusals' messages are what the checks compare)
 *   instantiate3me NAME TOKEN        fmi3InstantiateModelExchange
 *   setup2 I START STOP              fmi2SetupExperiment
 *   init2 I / exit2 I                fmi2EnterInitializationMode / fmi2ExitInitializationMode
 *   init3 I START STOP / exit3 I     fmi3EnterInitializationMode / fmi3ExitInitializationMode
 *   setreal I VR VALUE, setbool I VR 0|1, getreal I VR..., getint I VR...   (fmi2 or fmi3 by the instance)
 *   steps I T0 H N                   N communication steps of H from T0 (fmi2DoStep or fmi3DoStep)
 *   save I FILE / restore I FILE     get and serialize the FMU state to FILE / deserialize FILE and set it
 *   terminate I / reset I / free I
 * Model Exchange (fmi2 or fmi3 by the instance; N is the number of continuous states or event indicators):
 *   settime I T                      fmi2SetTime / fmi3SetTime
 *   states I N / derivatives I N / indicators I N   the continuous states, their derivatives, the event indicators
 *   eventmode I / continuous I       fmi2EnterEventMode, fmi2EnterContinuousTimeMode (fmi3 alike)
 *   update I                         fmi2NewDiscreteStates (its fmi2EventInfo) / fmi3UpdateDiscreteStates (its six
 *                                    out-arguments); each flag printed as the FMU wrote it
 *   completed I                      fmi2CompletedIntegratorStep / fmi3CompletedIntegratorStep and its two flags
 *   euler I N T0 H STEPS             forward Euler over N states: STEPS steps of H from T0 (time from the step
 *                                    count), each derivatives, settime, setstates, completed; it stops early
 *                                    when the FMU asks for Event Mode or to terminate
 * The flags of the out-arguments start as 7 (fmi2, an int) or as true (fmi3, a bool): a flag the FMU does not
 * write shows as 7 (fmi2), and false is written by the FMU, not left by the probe.
 * An instance that could not be made is NULL: every call on it is still made, so that NULL refusals are tested.
 */
#include <stdarg.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
static void *open_library(const char *path) { return (void *)LoadLibraryA(path); }
static void *find_symbol(void *library, const char *name) {
    return (void *)GetProcAddress((HMODULE)library, name);
}
#else
#include <dlfcn.h>
static void *open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *find_symbol(void *library, const char *name) { return dlsym(library, name); }
#endif

/* ---- FMI 2.0 ---------------------------------------------------------------------------------------------- */
typedef void *fmi2Component;
typedef void *fmi2FMUstate;
typedef int fmi2Status;
typedef void (*fmi2Logger)(void *environment, const char *instance, fmi2Status status, const char *category,
                           const char *message, ...);
typedef struct {
    fmi2Logger logger;
    void *(*allocateMemory)(size_t count, size_t size);
    void (*freeMemory)(void *object);
    void (*stepFinished)(void *environment, fmi2Status status);
    void *componentEnvironment;
} fmi2CallbackFunctions;

/* ---- FMI 3.0 ---------------------------------------------------------------------------------------------- */
typedef void *fmi3Instance;
typedef void *fmi3FMUState;
typedef int fmi3Status;
typedef void (*fmi3LogMessage)(void *environment, fmi3Status status, const char *category, const char *message);

#define MAX_INSTANCES 64
#define MAX_VALUES 32

typedef struct {
    void *handle;
    int standard; /* 2 or 3 */
} Instance;

static void *library;
static Instance instances[MAX_INSTANCES];
static int instance_count;

static void *must(const char *name) {
    void *f = find_symbol(library, name);
    if (!f) {
        printf("missing export %s\n", name);
        exit(2);
    }
    return f;
}

/* The log messages go into the transcript after the line of the call that logged them (the tests look for the
 * problem's name in them); fmi2's logger is printf-like, and the FMU passes its message to a "%s" format. */
static char logged[1 << 16];
static size_t logged_length;

static void keep(const char *format, ...) {
    va_list args;
    int n;
    if (logged_length >= sizeof logged) return;
    va_start(args, format);
    n = vsnprintf(logged + logged_length, sizeof logged - logged_length, format, args);
    va_end(args);
    if (n > 0) logged_length += (size_t)n;
    if (logged_length > sizeof logged - 1) logged_length = sizeof logged - 1;
}

static void log_fmi2(void *environment, const char *instance, fmi2Status status, const char *category,
                     const char *message, ...) {
    char text[4096];
    va_list args;
    (void)environment;
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    keep("  log %s [%d] %s: %s\n", instance ? instance : "(null)", status, category ? category : "", text);
}

static void log_fmi3(void *environment, fmi3Status status, const char *category, const char *message) {
    (void)environment;
    keep("  log [%d] %s: %s\n", status, category ? category : "", message ? message : "");
}

static void print_real(double value) { printf(" %a=%.17g", value, value); }

static Instance *instance_at(const char *word) {
    int i = atoi(word);
    if (i < 0 || i >= instance_count) {
        printf("no instance %s\n", word);
        exit(2);
    }
    return &instances[i];
}

static void add_instance(void *handle, int standard) {
    if (instance_count == MAX_INSTANCES) {
        printf("too many instances\n");
        exit(2);
    }
    instances[instance_count].handle = handle;
    instances[instance_count].standard = standard;
    printf(" -> instance %d %s\n", instance_count, handle ? "made" : "NULL");
    instance_count++;
}

static int parse_vrs(char **words, int n, unsigned int *vrs) {
    int k;
    if (n > MAX_VALUES) n = MAX_VALUES;
    for (k = 0; k < n; k++) vrs[k] = (unsigned int)strtoul(words[k], NULL, 10);
    return n;
}

static fmi2CallbackFunctions callbacks2 = {log_fmi2, calloc, free, NULL, NULL};

static void save_state(Instance *in, const char *file) {
    void *state = NULL;
    size_t size = 0;
    unsigned char *bytes;
    int status;
    FILE *out;
    if (in->standard == 2) {
        status = ((fmi2Status(*)(fmi2Component, fmi2FMUstate *))must("fmi2GetFMUstate"))(in->handle, &state);
        if (status == 0)
            status = ((fmi2Status(*)(fmi2Component, fmi2FMUstate, size_t *))must("fmi2SerializedFMUstateSize"))(
                in->handle, state, &size);
    } else {
        status = ((fmi3Status(*)(fmi3Instance, fmi3FMUState *))must("fmi3GetFMUState"))(in->handle, &state);
        if (status == 0)
            status = ((fmi3Status(*)(fmi3Instance, fmi3FMUState, size_t *))must("fmi3SerializedFMUStateSize"))(
                in->handle, state, &size);
    }
    if (status != 0) {
        printf(" -> %d\n", status);
        return;
    }
    bytes = malloc(size);
    if (in->standard == 2) {
        status = ((fmi2Status(*)(fmi2Component, fmi2FMUstate, unsigned char *, size_t))must(
            "fmi2SerializeFMUstate"))(in->handle, state, bytes, size);
        ((fmi2Status(*)(fmi2Component, fmi2FMUstate *))must("fmi2FreeFMUstate"))(in->handle, &state);
    } else {
        status = ((fmi3Status(*)(fmi3Instance, fmi3FMUState, unsigned char *, size_t))must(
            "fmi3SerializeFMUState"))(in->handle, state, bytes, size);
        ((fmi3Status(*)(fmi3Instance, fmi3FMUState *))must("fmi3FreeFMUState"))(in->handle, &state);
    }
    out = fopen(file, "wb");
    if (!out || fwrite(bytes, 1, size, out) != size) {
        printf("cannot write %s\n", file);
        exit(2);
    }
    fclose(out);
    free(bytes);
    printf(" -> %d (%u bytes)\n", status, (unsigned)size);
}

static void restore_state(Instance *in, const char *file) {
    void *state = NULL;
    unsigned char *bytes;
    long size;
    int status;
    FILE *input = fopen(file, "rb");
    if (!input) {
        printf("cannot read %s\n", file);
        exit(2);
    }
    fseek(input, 0, SEEK_END);
    size = ftell(input);
    fseek(input, 0, SEEK_SET);
    bytes = malloc(size > 0 ? (size_t)size : 1);
    if (fread(bytes, 1, (size_t)size, input) != (size_t)size) {
        printf("cannot read %s\n", file);
        exit(2);
    }
    fclose(input);
    if (in->standard == 2) {
        status = ((fmi2Status(*)(fmi2Component, const unsigned char *, size_t, fmi2FMUstate *))must(
            "fmi2DeSerializeFMUstate"))(in->handle, bytes, (size_t)size, &state);
        if (status == 0) {
            status = ((fmi2Status(*)(fmi2Component, fmi2FMUstate))must("fmi2SetFMUstate"))(in->handle, state);
            ((fmi2Status(*)(fmi2Component, fmi2FMUstate *))must("fmi2FreeFMUstate"))(in->handle, &state);
        }
    } else {
        status = ((fmi3Status(*)(fmi3Instance, const unsigned char *, size_t, fmi3FMUState *))must(
            "fmi3DeserializeFMUState"))(in->handle, bytes, (size_t)size, &state);
        if (status == 0) {
            status = ((fmi3Status(*)(fmi3Instance, fmi3FMUState))must("fmi3SetFMUState"))(in->handle, state);
            ((fmi3Status(*)(fmi3Instance, fmi3FMUState *))must("fmi3FreeFMUState"))(in->handle, &state);
        }
    }
    free(bytes);
    printf(" -> %d\n", status);
}

static void steps(Instance *in, double t0, double h, long n) {
    long k;
    int status = 0;
    for (k = 0; k < n && status == 0; k++) {
        double t = t0 + (double)k * h; /* time from a step count, as the cross-check masters do */
        if (in->standard == 2) {
            status = ((fmi2Status(*)(fmi2Component, double, double, int))must("fmi2DoStep"))(in->handle, t, h, 1);
        } else {
            bool event = false, terminate = false, early = false;
            double last = 0.0;
            status = ((fmi3Status(*)(fmi3Instance, double, double, bool, bool *, bool *, bool *, double *))must(
                "fmi3DoStep"))(in->handle, t, h, true, &event, &terminate, &early, &last);
        }
    }
    printf(" -> %d after %ld steps\n", status, k);
}

/* ---- Model Exchange ------------------------------------------------------------------------------------- */
#define MAX_STATES 8

static int get_vector(Instance *in, const char *what, double *values, size_t n) {
    if (strcmp(what, "states") == 0)
        return in->standard == 2 ? ((fmi2Status(*)(fmi2Component, double *, size_t))must(
                                       "fmi2GetContinuousStates"))(in->handle, values, n)
                                 : ((fmi3Status(*)(fmi3Instance, double *, size_t))must(
                                       "fmi3GetContinuousStates"))(in->handle, values, n);
    if (strcmp(what, "derivatives") == 0)
        return in->standard == 2 ? ((fmi2Status(*)(fmi2Component, double *, size_t))must("fmi2GetDerivatives"))(
                                       in->handle, values, n)
                                 : ((fmi3Status(*)(fmi3Instance, double *, size_t))must(
                                       "fmi3GetContinuousStateDerivatives"))(in->handle, values, n);
    return in->standard == 2 ? ((fmi2Status(*)(fmi2Component, double *, size_t))must("fmi2GetEventIndicators"))(
                                   in->handle, values, n)
                             : ((fmi3Status(*)(fmi3Instance, double *, size_t))must("fmi3GetEventIndicators"))(
                                   in->handle, values, n);
}

static int set_time(Instance *in, double t) {
    return in->standard == 2 ? ((fmi2Status(*)(fmi2Component, double))must("fmi2SetTime"))(in->handle, t)
                             : ((fmi3Status(*)(fmi3Instance, double))must("fmi3SetTime"))(in->handle, t);
}

static int set_states(Instance *in, const double *x, size_t n) {
    return in->standard == 2 ? ((fmi2Status(*)(fmi2Component, const double *, size_t))must(
                                   "fmi2SetContinuousStates"))(in->handle, x, n)
                             : ((fmi3Status(*)(fmi3Instance, const double *, size_t))must(
                                   "fmi3SetContinuousStates"))(in->handle, x, n);
}

/* CompletedIntegratorStep with noSetFMUStatePriorToCurrentPoint true; its two flags as the FMU wrote them. */
static int completed(Instance *in, int *enter_event_mode, int *terminate) {
    int status;
    if (in->standard == 2) {
        *enter_event_mode = *terminate = 7;
        status = ((fmi2Status(*)(fmi2Component, int, int *, int *))must("fmi2CompletedIntegratorStep"))(
            in->handle, 1, enter_event_mode, terminate);
    } else {
        bool event = true, stop = true;
        status = ((fmi3Status(*)(fmi3Instance, bool, bool *, bool *))must("fmi3CompletedIntegratorStep"))(
            in->handle, true, &event, &stop);
        *enter_event_mode = event;
        *terminate = stop;
    }
    return status;
}

static void update(Instance *in) {
    int status;
    if (in->standard == 2) {
        struct {
            int newDiscreteStatesNeeded, terminateSimulation, nominalsOfContinuousStatesChanged,
                valuesOfContinuousStatesChanged, nextEventTimeDefined;
            double nextEventTime;
        } info = {7, 7, 7, 7, 7, -1.0};
        status = ((fmi2Status(*)(fmi2Component, void *))must("fmi2NewDiscreteStates"))(in->handle, &info);
        printf(" -> %d needed=%d terminate=%d nominals=%d values=%d defined=%d next", status,
               info.newDiscreteStatesNeeded, info.terminateSimulation, info.nominalsOfContinuousStatesChanged,
               info.valuesOfContinuousStatesChanged, info.nextEventTimeDefined);
        print_real(info.nextEventTime);
    } else {
        bool needed = true, terminate = true, nominals = true, values = true, defined = true;
        double next = -1.0;
        status = ((fmi3Status(*)(fmi3Instance, bool *, bool *, bool *, bool *, bool *, double *))must(
            "fmi3UpdateDiscreteStates"))(in->handle, &needed, &terminate, &nominals, &values, &defined, &next);
        printf(" -> %d needed=%d terminate=%d nominals=%d values=%d defined=%d next", status, needed, terminate,
               nominals, values, defined);
        print_real(next);
    }
    printf("\n");
}

static void euler(Instance *in, size_t n, double t0, double h, long count) {
    double x[MAX_STATES], dx[MAX_STATES];
    int status, event = 0, stop = 0;
    long k = 0;
    size_t j;
    status = get_vector(in, "states", x, n);
    while (status == 0 && k < count && !event && !stop) {
        status = get_vector(in, "derivatives", dx, n);
        for (j = 0; j < n; j++) x[j] += h * dx[j];
        k++;
        if (status == 0) status = set_time(in, t0 + (double)k * h); /* time from the step count */
        if (status == 0) status = set_states(in, x, n);
        if (status == 0) status = completed(in, &event, &stop);
    }
    printf(" -> %d after %ld steps event=%d terminate=%d", status, k, event, stop);
    for (j = 0; j < n; j++) print_real(x[j]);
    printf("\n");
}

static size_t count_at(const char *word) {
    long n = atol(word);
    if (n < 0 || n > MAX_STATES) {
        printf("bad count %s\n", word);
        exit(2);
    }
    return (size_t)n;
}

/* The Model Exchange commands; 0 when `command` is none of them. */
static int run_model_exchange(const char *command, Instance *in, char **w, int n) {
    double values[MAX_STATES];
    int status, event, stop;
    size_t count, j;
    if (strcmp(command, "settime") == 0 && n == 3) {
        printf(" -> %d\n", set_time(in, atof(w[2])));
    } else if ((strcmp(command, "states") == 0 || strcmp(command, "derivatives") == 0 ||
                strcmp(command, "indicators") == 0) && n == 3) {
        count = count_at(w[2]);
        memset(values, 0, sizeof values);
        printf(" -> %d", get_vector(in, command, values, count));
        for (j = 0; j < count; j++) print_real(values[j]);
        printf("\n");
    } else if (strcmp(command, "eventmode") == 0 || strcmp(command, "continuous") == 0) {
        const char *name = command[0] == 'e' ? (in->standard == 2 ? "fmi2EnterEventMode" : "fmi3EnterEventMode")
                                             : (in->standard == 2 ? "fmi2EnterContinuousTimeMode"
                                                                  : "fmi3EnterContinuousTimeMode");
        printf(" -> %d\n", ((int (*)(void *))must(name))(in->handle));
    } else if (strcmp(command, "update") == 0) {
        update(in);
    } else if (strcmp(command, "completed") == 0) {
        status = completed(in, &event, &stop);
        printf(" -> %d event=%d terminate=%d\n", status, event, stop);
    } else if (strcmp(command, "euler") == 0 && n == 6) {
        euler(in, count_at(w[2]), atof(w[3]), atof(w[4]), atol(w[5]));
    } else {
        return 0;
    }
    return 1;
}

static void run(char **w, int n) {
    unsigned int vrs[MAX_VALUES];
    const char *command = w[0];
    Instance *in = NULL;
    int status, k, count;
    if (strcmp(command, "symbol") == 0 && n == 2) {
        printf(" -> %s\n", find_symbol(library, w[1]) ? "found" : "missing");
        return;
    }
    if (strcmp(command, "instantiate2") == 0 && n == 4) {
        void *(*f)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *, int, int) =
            (void *(*)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *, int, int))
                must("fmi2Instantiate");
        add_instance(f(w[1], atoi(w[3]), w[2], "file:///probe/resources", &callbacks2, 0, 0), 2);
        return;
    }
    if ((strcmp(command, "instantiate3cs") == 0 || strcmp(command, "instantiate3me") == 0) && n == 3) {
        void *handle;
        if (command[12] == 'c') { /* instantiate3cs or instantiate3me */
            void *(*f)(const char *, const char *, const char *, bool, bool, bool, bool, const unsigned int *,
                       size_t, void *, fmi3LogMessage, void *) =
                (void *(*)(const char *, const char *, const char *, bool, bool, bool, bool, const unsigned int *,
                           size_t, void *, fmi3LogMessage, void *))must("fmi3InstantiateCoSimulation");
            handle = f(w[1], w[2], NULL, false, true, false, false, NULL, 0, NULL, log_fmi3, NULL);
        } else {
            void *(*f)(const char *, const char *, const char *, bool, bool, void *, fmi3LogMessage) =
                (void *(*)(const char *, const char *, const char *, bool, bool, void *, fmi3LogMessage))must(
                    "fmi3InstantiateModelExchange");
            handle = f(w[1], w[2], NULL, false, true, NULL, log_fmi3);
        }
        add_instance(handle, 3);
        return;
    }
    if (n < 2) {
        printf("bad line\n");
        exit(2);
    }
    in = instance_at(w[1]);
    if (run_model_exchange(command, in, w, n)) return;
    if (strcmp(command, "setup2") == 0 && n == 4) {
        status = ((fmi2Status(*)(fmi2Component, int, double, double, int, double))must("fmi2SetupExperiment"))(
            in->handle, 0, 0.0, atof(w[2]), 1, atof(w[3]));
    } else if (strcmp(command, "init2") == 0) {
        status = ((fmi2Status(*)(fmi2Component))must("fmi2EnterInitializationMode"))(in->handle);
    } else if (strcmp(command, "exit2") == 0) {
        status = ((fmi2Status(*)(fmi2Component))must("fmi2ExitInitializationMode"))(in->handle);
    } else if (strcmp(command, "init3") == 0 && n == 4) {
        status = ((fmi3Status(*)(fmi3Instance, bool, double, double, bool, double))must(
            "fmi3EnterInitializationMode"))(in->handle, false, 0.0, atof(w[2]), true, atof(w[3]));
    } else if (strcmp(command, "exit3") == 0) {
        status = ((fmi3Status(*)(fmi3Instance))must("fmi3ExitInitializationMode"))(in->handle);
    } else if (strcmp(command, "setreal") == 0 && n == 4) {
        double value = strtod(w[3], NULL);
        vrs[0] = (unsigned int)strtoul(w[2], NULL, 10);
        if (in->standard == 2)
            status = ((fmi2Status(*)(fmi2Component, const unsigned int *, size_t, const double *))must(
                "fmi2SetReal"))(in->handle, vrs, 1, &value);
        else
            status = ((fmi3Status(*)(fmi3Instance, const unsigned int *, size_t, const double *, size_t))must(
                "fmi3SetFloat64"))(in->handle, vrs, 1, &value, 1);
    } else if (strcmp(command, "setbool") == 0 && n == 4) {
        vrs[0] = (unsigned int)strtoul(w[2], NULL, 10);
        if (in->standard == 2) {
            int value = atoi(w[3]);
            status = ((fmi2Status(*)(fmi2Component, const unsigned int *, size_t, const int *))must(
                "fmi2SetBoolean"))(in->handle, vrs, 1, &value);
        } else {
            bool value = atoi(w[3]) != 0;
            status = ((fmi3Status(*)(fmi3Instance, const unsigned int *, size_t, const bool *, size_t))must(
                "fmi3SetBoolean"))(in->handle, vrs, 1, &value, 1);
        }
    } else if (strcmp(command, "getreal") == 0 || strcmp(command, "getint") == 0) {
        double reals[MAX_VALUES];
        int32_t integers[MAX_VALUES];
        int real = command[3] == 'r';
        count = parse_vrs(w + 2, n - 2, vrs);
        memset(reals, 0, sizeof reals);
        memset(integers, 0, sizeof integers);
        if (in->standard == 2 && real)
            status = ((fmi2Status(*)(fmi2Component, const unsigned int *, size_t, double *))must("fmi2GetReal"))(
                in->handle, vrs, (size_t)count, reals);
        else if (in->standard == 2)
            status = ((fmi2Status(*)(fmi2Component, const unsigned int *, size_t, int32_t *))must(
                "fmi2GetInteger"))(in->handle, vrs, (size_t)count, integers);
        else if (real)
            status = ((fmi3Status(*)(fmi3Instance, const unsigned int *, size_t, double *, size_t))must(
                "fmi3GetFloat64"))(in->handle, vrs, (size_t)count, reals, (size_t)count);
        else
            status = ((fmi3Status(*)(fmi3Instance, const unsigned int *, size_t, int32_t *, size_t))must(
                "fmi3GetInt32"))(in->handle, vrs, (size_t)count, integers, (size_t)count);
        printf(" -> %d", status);
        for (k = 0; k < count; k++) {
            if (real)
                print_real(reals[k]);
            else
                printf(" %d", (int)integers[k]);
        }
        printf("\n");
        return;
    } else if (strcmp(command, "steps") == 0 && n == 5) {
        steps(in, atof(w[2]), atof(w[3]), atol(w[4]));
        return;
    } else if (strcmp(command, "save") == 0 && n == 3) {
        save_state(in, w[2]);
        return;
    } else if (strcmp(command, "restore") == 0 && n == 3) {
        restore_state(in, w[2]);
        return;
    } else if (strcmp(command, "terminate") == 0) {
        status = in->standard == 2 ? ((fmi2Status(*)(fmi2Component))must("fmi2Terminate"))(in->handle)
                                   : ((fmi3Status(*)(fmi3Instance))must("fmi3Terminate"))(in->handle);
    } else if (strcmp(command, "reset") == 0) {
        status = in->standard == 2 ? ((fmi2Status(*)(fmi2Component))must("fmi2Reset"))(in->handle)
                                   : ((fmi3Status(*)(fmi3Instance))must("fmi3Reset"))(in->handle);
    } else if (strcmp(command, "free") == 0) {
        if (in->standard == 2)
            ((void (*)(fmi2Component))must("fmi2FreeInstance"))(in->handle);
        else
            ((void (*)(fmi3Instance))must("fmi3FreeInstance"))(in->handle);
        in->handle = NULL;
        printf(" -> freed\n");
        return;
    } else {
        printf("bad line\n");
        exit(2);
    }
    printf(" -> %d\n", status);
}

int main(int argc, char **argv) {
    char line[4096];
    if (argc != 2) {
        fprintf(stderr, "usage: %s LIBRARY < SCRIPT\n", argv[0]);
        return 2;
    }
    library = open_library(argv[1]);
    if (!library) {
        printf("cannot load %s\n", argv[1]);
        return 2;
    }
    setvbuf(stdout, NULL, _IOFBF, 1 << 16);
    while (fgets(line, sizeof line, stdin)) {
        char *words[MAX_VALUES + 4];
        int n = 0;
        char *word = strtok(line, " \t\r\n");
        while (word && n < MAX_VALUES + 4) {
            words[n++] = word;
            word = strtok(NULL, " \t\r\n");
        }
        if (n == 0 || words[0][0] == '#') continue;
        printf("%s", words[0]);
        for (int k = 1; k < n; k++) printf(" %s", words[k]);
        run(words, n);
        fputs(logged, stdout);
        logged_length = 0;
        logged[0] = '\0';
    }
    return 0;
}
