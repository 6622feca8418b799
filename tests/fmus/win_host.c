/*
 * A minimal Windows FMI 2.0 co-simulation host, for looking at an FMU's win64 binary from
 * the outside: what a Windows tool (OMSimulator, fmusim, the Compliance Checker) sees first.
 *
 *     win_host DLL RESOURCES_URI GUID
 *
 * 1. loads DLL with LoadLibraryW and prints "loaded", or "load failed: ..." and exits 2;
 * 2. looks up every function of the FMI 2.0 co-simulation interface with GetProcAddress and
 *    prints "missing: NAME ..." (or "missing: none");
 * 3. prints "version: ..." (fmi2GetVersion) and "types platform: ..." (fmi2GetTypesPlatform);
 * 4. calls fmi2Instantiate (co-simulation, not visible, logging on) with a logger that prints
 *    every message as "log STATUS CATEGORY: MESSAGE", one line each, and prints
 *    "instance: NULL", or "instance: created" and, once it is freed, "instance: freed"
 *    (exits 3 if fmi2Instantiate or fmi2FreeInstance is missing);
 * 5. prints "end" and exits 0.
 *
 * The arguments are read from the wide command line (CommandLineToArgvW) and kept as UTF-8, so
 * that a path with letters outside the ANSI code page arrives intact; the DLL's path is
 * turned back into UTF-16 for LoadLibraryW. The URI and the GUID go to fmi2Instantiate as
 * UTF-8, as FMI 2.0 says. Everything is printed in UTF-8.
 *
 * Built with: zig cc -target x86_64-windows-gnu -O1 -o win_host.exe win_host.c -lshell32
 */

#define WIN32_LEAN_AND_MEAN
#include <windows.h>
#include <shellapi.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *Component;
typedef void (*Logger)(void *, const char *, int, const char *, const char *, ...);
typedef struct {
    Logger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void *stepFinished;
    void *componentEnvironment;
} Callbacks;
typedef const char *(*GetStringFunction)(void);
typedef Component (*InstantiateFunction)(const char *, int, const char *, const char *, const Callbacks *, int,
                                         int);
typedef void (*FreeInstanceFunction)(Component);

#define CO_SIMULATION 1

/* The functions an FMI 2.0 co-simulation binary must export (FMI 2.0.x, sections 2.1 and 4.2). */
static const char *const FUNCTIONS[] = {
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate", "fmi2FreeInstance",
    "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
    "fmi2Reset", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal",
    "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative", "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives",
    "fmi2DoStep", "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus", "fmi2GetStringStatus",
};

static const char *status_name(int status)
{
    static const char *const names[] = {"fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal",
                                        "fmi2Pending"};
    return status >= 0 && status < (int)(sizeof names / sizeof *names) ? names[status] : "fmi2(unknown)";
}

/* The FMI logger: the message is a printf format with its arguments, as FMI 2.0 says. */
static void logger(void *env, const char *instance, int status, const char *category, const char *message, ...)
{
    va_list ap;
    (void)env, (void)instance;
    printf("log %s %s: ", status_name(status), category ? category : "(no category)");
    va_start(ap, message);
    vprintf(message ? message : "(no message)", ap);
    va_end(ap);
    printf("\n");
    fflush(stdout);
}

/* UTF-16 to a new UTF-8 string (NULL if it cannot be converted). */
static char *to_utf8(const wchar_t *w)
{
    int n = WideCharToMultiByte(CP_UTF8, 0, w, -1, NULL, 0, NULL, NULL);
    char *s = n > 0 ? malloc((size_t)n) : NULL;
    if (s != NULL && WideCharToMultiByte(CP_UTF8, 0, w, -1, s, n, NULL, NULL) == 0) {
        free(s);
        s = NULL;
    }
    return s;
}

/* UTF-8 to a new UTF-16 string (NULL if it is not valid UTF-8). */
static wchar_t *to_wide(const char *s)
{
    int n = MultiByteToWideChar(CP_UTF8, MB_ERR_INVALID_CHARS, s, -1, NULL, 0);
    wchar_t *w = n > 0 ? malloc((size_t)n * sizeof *w) : NULL;
    if (w != NULL && MultiByteToWideChar(CP_UTF8, MB_ERR_INVALID_CHARS, s, -1, w, n) == 0) {
        free(w);
        w = NULL;
    }
    return w;
}

/* The text of the system error ``code``, without its line end. */
static const char *error_text(DWORD code)
{
    static wchar_t wide[1024];
    static char text[4096];
    char *utf8;
    size_t n;
    text[0] = '\0';
    if (FormatMessageW(FORMAT_MESSAGE_FROM_SYSTEM | FORMAT_MESSAGE_IGNORE_INSERTS, NULL, code, 0, wide,
                       sizeof wide / sizeof *wide, NULL) != 0 &&
        (utf8 = to_utf8(wide)) != NULL) {
        snprintf(text, sizeof text, "%s", utf8);
        free(utf8);
    }
    n = strlen(text);
    while (n > 0 && (text[n - 1] == '\n' || text[n - 1] == '\r' || text[n - 1] == ' '))
        text[--n] = '\0';
    return text;
}

int main(void)
{
    wchar_t **wargv;
    char *args[4];
    wchar_t *dll_path;
    HMODULE dll;
    size_t i, missing = 0;
    GetStringFunction get_version, get_types_platform;
    InstantiateFunction instantiate;
    FreeInstanceFunction free_instance;
    Callbacks callbacks = {logger, calloc, free, NULL, NULL};
    Component instance;
    int argc = 0;

    wargv = CommandLineToArgvW(GetCommandLineW(), &argc);
    if (wargv == NULL || argc != 4) {
        fprintf(stderr, "usage: win_host DLL RESOURCES_URI GUID\n");
        return 2;
    }
    for (i = 0; i < 4; i++)
        if ((args[i] = to_utf8(wargv[i])) == NULL) {
            fprintf(stderr, "argument %u cannot be converted to UTF-8\n", (unsigned)i);
            return 2;
        }

    /* 1. the DLL */
    dll_path = to_wide(args[1]);
    dll = dll_path != NULL ? LoadLibraryW(dll_path) : NULL;
    if (dll == NULL) {
        DWORD code = GetLastError();
        printf("load failed: %s: error %lu: %s\n", args[1], (unsigned long)code, error_text(code));
        return 2;
    }
    printf("loaded\n");

    /* 2. the FMI 2.0 co-simulation functions */
    printf("missing:");
    for (i = 0; i < sizeof FUNCTIONS / sizeof *FUNCTIONS; i++)
        if (GetProcAddress(dll, FUNCTIONS[i]) == NULL) {
            printf(" %s", FUNCTIONS[i]);
            missing++;
        }
    printf("%s\n", missing ? "" : " none");

    /* 3. the version and the platform of the types */
    get_version = (GetStringFunction)(void (*)(void))GetProcAddress(dll, "fmi2GetVersion");
    get_types_platform = (GetStringFunction)(void (*)(void))GetProcAddress(dll, "fmi2GetTypesPlatform");
    if (get_version != NULL)
        printf("version: %s\n", get_version());
    if (get_types_platform != NULL)
        printf("types platform: %s\n", get_types_platform());
    fflush(stdout);

    /* 4. an instance */
    instantiate = (InstantiateFunction)(void (*)(void))GetProcAddress(dll, "fmi2Instantiate");
    free_instance = (FreeInstanceFunction)(void (*)(void))GetProcAddress(dll, "fmi2FreeInstance");
    if (instantiate == NULL || free_instance == NULL) {
        printf("cannot instantiate: fmi2Instantiate or fmi2FreeInstance is missing\n");
        return 3;
    }
    instance = instantiate("win_host", CO_SIMULATION, args[3], args[2], &callbacks, 0, 1);
    if (instance == NULL) {
        printf("instance: NULL\n");
    } else {
        printf("instance: created\n");
        fflush(stdout);
        free_instance(instance);
        printf("instance: freed\n");
    }

    /* 5. the end */
    printf("end\n");
    fflush(stdout);
    return 0;
}
