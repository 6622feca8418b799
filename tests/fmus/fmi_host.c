/*
 * A small native FMI 2.0 co-simulation host with no Python of its own, for comparing runs
 * of an FMU's binary bit for bit across machines and Pythons (tests/fmus/test_travel_linux.py).
 *
 *     fmi_host BINARY RESOURCES_URI GUID STEPS [VR=VALUE ...] -- OUT_VR ...
 *
 * loads BINARY (dlopen), instantiates it for co-simulation, sets the experiment up at t = 0,
 * enters initialization, sets the Real inputs VR=VALUE, exits initialization, then makes
 * STEPS steps of 0.005 s, setting the same inputs before each step, and after each step
 * prints the Real outputs OUT_VR in order as C99 hex floats (%a), separated by spaces, one
 * line per step: two runs print the same text exactly when their values are the same bits.
 *
 * Every message the FMU hands to the logger is printed on stdout as
 *     log INSTANCE STATUS CATEGORY: MESSAGE
 * After the last step (the instance terminated and freed) one line is printed for every
 * CPython library mapped into the process,
 *     python PATH VERSION
 * found with dl_iterate_phdr (no /proc needed, so it also works in a bare chroot), its
 * version from its own Py_GetVersion (a newline in it printed as a space): which Python the
 * binary took.
 *
 * Exit status: 0; 1 when an FMI call fails (the message names the call and its status);
 * 2 for bad arguments or a binary that cannot be loaded.
 *
 * Built for glibc 2.17 like the FMUs' binaries, so that one executable runs on old and new
 * Linux systems alike:
 *     python -m ziglang cc -target x86_64-linux-gnu.2.17 -O1 -o fmi_host fmi_host.c -ldl
 */

#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <link.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define STEP_SIZE 0.005
#define MAX_VALUES 256

typedef void *fmi2Component;
typedef void (*fmi2CallbackLogger)(void *, const char *, int, const char *, const char *, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, int);
    void *componentEnvironment;
} fmi2CallbackFunctions;

static const char *STATUS_NAMES[] = {"fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal",
                                     "fmi2Pending"};

static const char *status_name(int status)
{
    return status >= 0 && status <= 5 ? STATUS_NAMES[status] : "not an fmi2Status";
}

static void logger(void *env, const char *instance, int status, const char *category, const char *message, ...)
{
    va_list ap;
    (void)env;
    printf("log %s %d %s: ", instance ? instance : "", status, category ? category : "");
    va_start(ap, message);
    vprintf(message ? message : "", ap);
    va_end(ap);
    printf("\n");
    fflush(stdout);
}

/* The call's status is acceptable (fmi2OK or fmi2Warning); otherwise say which call failed. */
static int ok(int status, const char *call, int step)
{
    if (status == 0 || status == 1)
        return 1;
    if (step >= 0)
        printf("%s failed at step %d: status %d (%s)\n", call, step, status, status_name(status));
    else
        printf("%s failed: status %d (%s)\n", call, status, status_name(status));
    return 0;
}

static int parse_vr(const char *text, unsigned int *vr)
{
    char *end;
    unsigned long v;
    errno = 0;
    v = strtoul(text, &end, 10);
    if (errno != 0 || end == text || *end != '\0' || text[0] == '-' || v > 0xffffffffUL)
        return 0;
    *vr = (unsigned int)v;
    return 1;
}

static int parse_input(const char *arg, unsigned int *vr, double *value)
{
    char head[64], *end;
    const char *eq = strchr(arg, '=');
    if (eq == NULL || (size_t)(eq - arg) >= sizeof head)
        return 0;
    memcpy(head, arg, (size_t)(eq - arg));
    head[eq - arg] = '\0';
    if (!parse_vr(head, vr))
        return 0;
    errno = 0;
    *value = strtod(eq + 1, &end);
    return errno == 0 && end != eq + 1 && *end == '\0';
}

/* dl_iterate_phdr callback: print every mapped CPython library and its version. */
static int report_python(struct dl_phdr_info *info, size_t size, void *data)
{
    const char *name = info->dlpi_name, *base, *text;
    void *handle;
    const char *(*version)(void);
    (void)size, (void)data;
    if (name == NULL || name[0] == '\0')
        return 0;
    base = strrchr(name, '/');
    base = base ? base + 1 : name;
    if (strncmp(base, "libpython", 9) != 0)
        return 0;
    handle = dlopen(name, RTLD_NOW | RTLD_NOLOAD);      /* already loaded: only a new reference */
    version = handle ? (const char *(*)(void))dlsym(handle, "Py_GetVersion") : NULL;
    printf("python %s ", name);
    for (text = version ? version() : "(no Py_GetVersion)"; *text; text++)
        putchar(*text == '\n' ? ' ' : *text);    /* some builds' versions hold a newline */
    printf("\n");
    if (handle != NULL)
        dlclose(handle);
    return 0;
}

static void *symbol(void *lib, const char *name)
{
    void *f = dlsym(lib, name);
    if (f == NULL)
        printf("the binary does not export %s\n", name);
    return f;
}

int main(int argc, char **argv)
{
    unsigned int in_vr[MAX_VALUES], out_vr[MAX_VALUES];
    double in_value[MAX_VALUES], out_value[MAX_VALUES];
    size_t n_in = 0, n_out = 0, k;
    int a, step, steps;
    char *end;
    void *lib;
    fmi2Component c;
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component (*Instantiate)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *,
                                 int, int);
    int (*SetupExperiment)(fmi2Component, int, double, double, int, double);
    int (*EnterInitializationMode)(fmi2Component);
    int (*ExitInitializationMode)(fmi2Component);
    int (*SetReal)(fmi2Component, const unsigned int *, size_t, const double *);
    int (*GetReal)(fmi2Component, const unsigned int *, size_t, double *);
    int (*DoStep)(fmi2Component, double, double, int);
    int (*Terminate)(fmi2Component);
    void (*FreeInstance)(fmi2Component);

    if (argc < 6) {
        fprintf(stderr, "usage: fmi_host BINARY RESOURCES_URI GUID STEPS [VR=VALUE ...] -- OUT_VR ...\n");
        return 2;
    }
    steps = (int)strtol(argv[4], &end, 10);
    if (end == argv[4] || *end != '\0' || steps < 0) {
        fprintf(stderr, "fmi_host: STEPS must be a whole number >= 0, not %s\n", argv[4]);
        return 2;
    }
    for (a = 5; a < argc && strcmp(argv[a], "--") != 0; a++) {
        if (n_in == MAX_VALUES || !parse_input(argv[a], &in_vr[n_in], &in_value[n_in])) {
            fprintf(stderr, "fmi_host: an input must be VR=VALUE (at most %d), not %s\n", MAX_VALUES, argv[a]);
            return 2;
        }
        n_in++;
    }
    if (a == argc) {
        fprintf(stderr, "fmi_host: '--' and the output value references are missing\n");
        return 2;
    }
    for (a++; a < argc; a++) {
        if (n_out == MAX_VALUES || !parse_vr(argv[a], &out_vr[n_out])) {
            fprintf(stderr, "fmi_host: an output must be a value reference (at most %d), not %s\n", MAX_VALUES,
                    argv[a]);
            return 2;
        }
        n_out++;
    }
    if (n_out == 0) {
        fprintf(stderr, "fmi_host: no output value reference after '--'\n");
        return 2;
    }

    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        printf("dlopen failed: %s\n", dlerror());
        return 2;
    }
    *(void **)&Instantiate = symbol(lib, "fmi2Instantiate");
    *(void **)&SetupExperiment = symbol(lib, "fmi2SetupExperiment");
    *(void **)&EnterInitializationMode = symbol(lib, "fmi2EnterInitializationMode");
    *(void **)&ExitInitializationMode = symbol(lib, "fmi2ExitInitializationMode");
    *(void **)&SetReal = symbol(lib, "fmi2SetReal");
    *(void **)&GetReal = symbol(lib, "fmi2GetReal");
    *(void **)&DoStep = symbol(lib, "fmi2DoStep");
    *(void **)&Terminate = symbol(lib, "fmi2Terminate");
    *(void **)&FreeInstance = symbol(lib, "fmi2FreeInstance");
    if (!Instantiate || !SetupExperiment || !EnterInitializationMode || !ExitInitializationMode || !SetReal ||
        !GetReal || !DoStep || !Terminate || !FreeInstance)
        return 2;

    c = Instantiate("fmi_host", 1 /* fmi2CoSimulation */, argv[3], argv[2], &callbacks, 0, 0);
    if (c == NULL) {
        printf("fmi2Instantiate failed: it returned NULL\n");
        return 1;
    }
    if (!ok(SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), "fmi2SetupExperiment", -1) ||
        !ok(EnterInitializationMode(c), "fmi2EnterInitializationMode", -1) ||
        (n_in > 0 && !ok(SetReal(c, in_vr, n_in, in_value), "fmi2SetReal", -1)) ||
        !ok(ExitInitializationMode(c), "fmi2ExitInitializationMode", -1))
        return 1;
    for (step = 0; step < steps; step++) {
        if (n_in > 0 && !ok(SetReal(c, in_vr, n_in, in_value), "fmi2SetReal", step))
            return 1;
        if (!ok(DoStep(c, step * STEP_SIZE, STEP_SIZE, 1), "fmi2DoStep", step))
            return 1;
        if (!ok(GetReal(c, out_vr, n_out, out_value), "fmi2GetReal", step))
            return 1;
        for (k = 0; k < n_out; k++)
            printf(k ? " %a" : "%a", out_value[k]);
        printf("\n");
    }
    if (!ok(Terminate(c), "fmi2Terminate", -1))
        return 1;
    FreeInstance(c);
    /* the binary is not unloaded: the interpreter it started lives until the process ends */
    dl_iterate_phdr(report_python, NULL);
    fflush(stdout);
    return 0;
}
