/*
 * The FMI 2.0 co-simulation binary of the test-bed FMUs: binaries/linux64/<model>.so and
 * binaries/win64/<model>.dll, the same source for both, cross-built by components/fmu/build.py
 * with the zig toolchain of the project's Python environment (Linux: glibc 2.17 and newer,
 * no C++ runtime; Windows: x86-64, the system's DLLs only). One binary serves every model:
 * the model identifier is the binary's own file name.
 *
 * It runs the FMU's Python slave (pythonfmu's Fmi2Slave, components/fmu/slaves) itself, through
 * functions of the Python C API that every CPython from 3.9 on exports, looked up at run
 * time: it links no libpython and needs no Python headers. What it does, and why:
 *
 * 1. It finds a Python. In a Python host (fmpy, libcosimpy, ...) the FMU runs in the host's
 *    interpreter. Elsewhere (OMSimulator, fmusim, the Compliance Checker, ecos) it loads a
 *    CPython 3.9 or newer, in this order, taking the first that loads, is 3.9 or newer and
 *    has its standard library beside it (a folder above the library holding
 *    lib/python3.N/os.py; on Windows the DLL's folder holding Lib\os.py or python3N.zip):
 *      a. the interpreter already in the process;
 *      b. TESTBED_PYTHON, a libpython (or python3N.dll) or a Python executable, whose
 *         library is then looked for beside it; when it is set, nothing else is tried;
 *      c. the library of the Python that built the FMU (resources/python.txt);
 *      d. Linux: each python3 on the PATH and the libpython3.N beside it (bin/../lib,
 *         bin/../lib/x86_64-linux-gnu, bin/../lib64, the links resolved);
 *         Windows: each folder of the PATH holding python3N.dll (a python.exe's folder);
 *      e. Windows: the PEP 514 registry keys, HKEY_CURRENT_USER then HKEY_LOCAL_MACHINE,
 *         Software\Python\PythonCore\3.N\InstallPath;
 *      f. the loader's search path: libpython3.N.so.1.0 (Windows: python3N.dll),
 *    N from 13 down to 9 wherever a version is not named. When none works, fmi2Instantiate
 *    returns NULL and logs every place it tried and why each failed. The interpreter is
 *    started without signal handlers, with its home set to the installation of the library
 *    (unless PYTHONHOME is set), and is never finalized: it ends with the process.
 *
 * 2. Every FMI call reaches the slave through a small Python bridge (BRIDGE below). A call
 *    returns the worst status the slave logged during it: the slaves refuse a call by
 *    logging its reason at fmi2Error and never raise. An exception that escapes the slave
 *    nonetheless is logged with its message and leaves the instance refusing every later
 *    call but fmi2FreeInstance.
 *
 * 3. Logging that reaches the host. Messages at fmi2Warning and worse always go to the host's
 *    logger (a host that did not turn logging on, e.g. libcosim, still learns why a call was
 *    refused); others only with logging on, in the categories the host chose. A '%' is
 *    doubled, since hosts pass the message to printf as the format.
 *
 * 4. fmi2Instantiate refuses a GUID other than the FMU's (the build's, in its code), naming
 *    both, and a resource location it cannot read; the location is a file: URI decoded as
 *    RFC 3986 says (percent-encoded UTF-8; a path given unencoded is taken as it is).
 *
 * 5. fmi2GetRealStatus (fmi2LastSuccessfulTime) and fmi2GetBooleanStatus (fmi2Terminated)
 *    are answered here: the FMU never asks to terminate.
 *
 * 6. Short calls. The three calls of the stepping loop (fmi2GetReal of every output in order,
 *    fmi2SetReal of inputs, fmi2DoStep's usual step) call the slave's own fast methods
 *    (components/fmu/slaves/_base.py, TestbedSlave.short_calls) with no bridge in between. Each
 *    either does exactly what the usual call does, with nothing to log, or changes nothing
 *    and says so, and the call then takes the usual path (a refusal, a parameter, a step of
 *    another size); a step that fails returns its message, logged here at fmi2Error.
 */

#ifdef _WIN32
#define WIN32_LEAN_AND_MEAN
#include <windows.h>
#define EXPORT __declspec(dllexport)
#else
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <sys/stat.h>
#include <unistd.h>
#define EXPORT __attribute__((visibility("default")))
#endif
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <wchar.h>

#define NEWEST_MINOR 13
#define OLDEST_MINOR 9
#define ENV_PYTHON "TESTBED_PYTHON"

/* ------------------------------------------------------------------ FMI 2.0 types */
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

/* ------------------------------------------------------------------ the Python C API */
typedef void PyObject;
typedef long long Py_ssize;
static struct {
    int (*IsInitialized)(void);
    void (*InitializeEx)(int);
    void *(*Eval_SaveThread)(void);
    const char *(*GetVersion)(void);
    void (*SetPythonHome)(const wchar_t *);          /* optional */
    wchar_t *(*DecodeLocale)(const char *, size_t *); /* optional */
    int (*GILState_Ensure)(void);
    void (*GILState_Release)(int);
    PyObject *(*Import_ImportModule)(const char *);
    PyObject *(*Object_GetAttrString)(PyObject *, const char *);
    PyObject *(*Object_CallObject)(PyObject *, PyObject *);
    PyObject *(*Object_CallFunctionObjArgs)(PyObject *, ...);
    PyObject *(*Dict_New)(void);
    PyObject *(*Dict_GetItemString)(PyObject *, const char *);
    int (*Dict_SetItemString)(PyObject *, const char *, PyObject *);
    PyObject *(*Tuple_New)(Py_ssize);
    int (*Tuple_SetItem)(PyObject *, Py_ssize, PyObject *);
    PyObject *(*Tuple_GetItem)(PyObject *, Py_ssize);
    Py_ssize (*Tuple_Size)(PyObject *);
    PyObject *(*Float_FromDouble)(double);
    double (*Float_AsDouble)(PyObject *);
    PyObject *(*Long_FromLong)(long);
    PyObject *(*Long_FromUnsignedLong)(unsigned long);
    long (*Long_AsLong)(PyObject *);
    int (*Object_IsTrue)(PyObject *);
    PyObject *(*Unicode_FromString)(const char *);
    PyObject *(*Unicode_DecodeFSDefault)(const char *);
    const char *(*Unicode_AsUTF8)(PyObject *);
    void (*DecRef)(PyObject *);
    void (*IncRef)(PyObject *);
    PyObject *(*Err_Occurred)(void);
    void (*Err_Clear)(void);
} py;

/* ------------------------------------------------------------------ the bridge (2.) */
static const char BRIDGE[] =
    "import importlib.util, os, sys\n"
    "\n"
    "def _drain(slave):\n"
    "    queue = getattr(slave, 'log_queue', None)\n"
    "    if not queue:\n"
    "        return ()\n"
    "    out = tuple((int(m.status), str(m.category or 'logAll'), str(m.msg)) for m in queue)\n"
    "    del queue[:]\n"
    "    return out\n"
    "\n"
    "def _failure(err):\n"
    "    return '%s: %s' % (type(err).__name__, err)\n"
    "\n"
    "_classes = {}\n"
    "\n"
    "def _slave_class(resources, model):\n"
    "    \"\"\"The slave class of the FMU unzipped at ``resources``: its entry module (slavemodule.txt) is\n"
    "    run once per process and folder, as Python imports a module once.\"\"\"\n"
    "    cls = _classes.get((resources, model))\n"
    "    if cls is None:\n"
    "        with open(os.path.join(resources, 'slavemodule.txt'), encoding='utf-8') as f:\n"
    "            entry = f.readline().strip()\n"
    "        path = os.path.join(resources, entry + '.py')\n"
    "        sys.path.insert(0, resources)\n"
    "        try:\n"
    "            spec = importlib.util.spec_from_file_location(entry, path)\n"
    "            module = importlib.util.module_from_spec(spec)\n"
    "            spec.loader.exec_module(module)\n"
    "        finally:\n"
    "            if resources in sys.path:\n"
    "                sys.path.remove(resources)\n"
    "        cls = getattr(module, model)\n"
    "        if not getattr(cls, '_unloadable', False):\n"
    "            _classes[(resources, model)] = cls\n"
    "    return cls\n"
    "\n"
    "def instantiate(resources, model, name, guid, visible):\n"
    "    \"\"\"(0, slave, logs, short calls or None) or (status, message, logs, None).\"\"\"\n"
    "    try:\n"
    "        cls = _slave_class(resources, model)\n"
    "        own = getattr(cls, 'fmu_guid', None)\n"
    "        if own and guid != own:\n"
    "            return (3, 'fmi2Instantiate refused: the GUID given, %s, is not this FMU\\'s, %s (the '\n"
    "                       'modelDescription.xml read is of another build of %s)' % (guid, own, model), (), None)\n"
    "        slave = cls(instance_name=name, resources=resources, visible=bool(visible))\n"
    "    except BaseException as err:\n"
    "        return (3, _failure(err), (), None)\n"
    "    calls = getattr(slave, 'short_calls', None)\n"
    "    try:\n"
    "        calls = calls() if calls is not None else None\n"
    "    except BaseException:\n"
    "        calls = None\n"
    "    return (0, slave, _drain(slave), calls)\n"
    "\n"
    "_CONVERT = {'get_real': float, 'get_integer': int, 'get_boolean': lambda v: 1 if v else 0, 'get_string': str}\n"
    "\n"
    "def call(slave, method, args):\n"
    "    \"\"\"(0, result, logs) or (4, message, logs): the slave's method, its log emptied.\"\"\"\n"
    "    try:\n"
    "        result = getattr(slave, method)(*args)\n"
    "        convert = _CONVERT.get(method)\n"
    "        if convert is not None:\n"
    "            result = tuple(convert(v) for v in result)\n"
    "            if len(result) != len(args[0]):\n"
    "                raise ValueError('%s returned %d values for %d value references'\n"
    "                                 % (method, len(result), len(args[0])))\n"
    "        elif method == 'do_step':\n"
    "            result = 1 if result else 0\n"
    "        return (0, result, _drain(slave))\n"
    "    except BaseException as err:\n"
    "        return (4, method + ' raised ' + _failure(err), _drain(slave))\n";

/* The bridge is a module of the interpreter, made once per process and bridge text: a binary loaded
 * again (a host that unloads the FMU after each instance) finds it in sys.modules. */
static const char LOADER[] =
    "import sys, types\n"
    "_m = sys.modules.get(NAME)\n"
    "if _m is None:\n"
    "    _m = types.ModuleType(NAME, 'The bridge of the test-bed FMUs\\' binary to their Python slaves.')\n"
    "    exec(compile(SOURCE, '<' + NAME + '>', 'exec'), _m.__dict__)\n"
    "    sys.modules[NAME] = _m\n"
    "instantiate, call, NONE = _m.instantiate, _m.call, None\n";

/* ------------------------------------------------------------------ the platform */
static char load_error[16384];       /* empty, or why no Python could be had */
static size_t load_error_len;
static char model_id[256];           /* this binary's name without its extension */
static PyObject *bridge_instantiate, *bridge_call, *py_none;
static int python_found;

static void note(const char *fmt, ...)
{
    va_list ap;
    int n;
    if (load_error_len + 8 >= sizeof load_error)
        return;
    if (load_error_len > 0) {
        memcpy(load_error + load_error_len, "; ", 2);
        load_error_len += 2;
    }
    va_start(ap, fmt);
    n = vsnprintf(load_error + load_error_len, sizeof load_error - load_error_len, fmt, ap);
    va_end(ap);
    if (n > 0)
        load_error_len += (size_t)n < sizeof load_error - load_error_len ? (size_t)n
                                                                      : sizeof load_error - load_error_len - 1;
}

#ifdef _WIN32
#define SEP '\\'
typedef HMODULE Library;
static wchar_t *widen(const char *s)
{
    int n = MultiByteToWideChar(CP_UTF8, 0, s, -1, NULL, 0);
    wchar_t *w = n > 0 ? malloc((size_t)n * sizeof *w) : NULL;
    if (w != NULL)
        MultiByteToWideChar(CP_UTF8, 0, s, -1, w, n);
    return w;
}
static void narrow(const wchar_t *w, char *out, size_t size)
{
    if (WideCharToMultiByte(CP_UTF8, 0, w, -1, out, (int)size, NULL, NULL) == 0)
        out[0] = '\0';
}
static const char *system_error(const char *path)
{
    static char text[512];
    char raw[512], *insert;
    DWORD code = GetLastError();
    size_t n;
    if (FormatMessageA(FORMAT_MESSAGE_FROM_SYSTEM | FORMAT_MESSAGE_IGNORE_INSERTS, NULL, code, 0, raw,
                       sizeof raw, NULL) == 0)
        snprintf(raw, sizeof raw, "error %lu", (unsigned long)code);
    if ((insert = strstr(raw, "%1")) != NULL)   /* "%1 is not a valid Win32 application" */
        snprintf(text, sizeof text, "%.*s%s%s", (int)(insert - raw), raw, path, insert + 2);
    else
        snprintf(text, sizeof text, "%s", raw);
    n = strlen(text);
    while (n > 0 && (text[n - 1] == '\n' || text[n - 1] == '\r' || text[n - 1] == ' ' || text[n - 1] == '.'))
        text[--n] = '\0';
    return text;
}
static Library lib_open(const char *path, const char **why)
{
    wchar_t *w = widen(path), *p;
    HMODULE h = NULL;
    if (w != NULL) {
        int full = wcschr(w, L'\\') != NULL || wcschr(w, L'/') != NULL;
        for (p = w; *p; p++)
            if (*p == L'/')
                *p = L'\\';            /* LOAD_WITH_ALTERED_SEARCH_PATH wants backslashes */
        /* a full path: its dependencies (vcruntime140.dll) from its own folder */
        h = LoadLibraryExW(w, NULL, full ? LOAD_WITH_ALTERED_SEARCH_PATH : 0);
        free(w);
    }
    if (h == NULL)
        *why = system_error(path);
    return h;
}
static void *lib_sym(Library h, const char *name) { return (void *)GetProcAddress(h, name); }
static void lib_close(Library h) { FreeLibrary(h); }
static int lib_path(Library h, char *out, size_t size)
{
    wchar_t w[32768];
    DWORD n = GetModuleFileNameW(h, w, 32768);
    if (n == 0 || n >= 32768)
        return 0;
    narrow(w, out, size);
    return out[0] != '\0';
}
static int file_exists(const char *path)
{
    wchar_t *w = widen(path);
    DWORD a = w ? GetFileAttributesW(w) : INVALID_FILE_ATTRIBUTES;
    free(w);
    return a != INVALID_FILE_ATTRIBUTES && !(a & FILE_ATTRIBUTE_DIRECTORY);
}
static int dir_exists(const char *path)
{
    wchar_t *w = widen(path);
    DWORD a = w ? GetFileAttributesW(w) : INVALID_FILE_ATTRIBUTES;
    free(w);
    return a != INVALID_FILE_ATTRIBUTES && (a & FILE_ATTRIBUTE_DIRECTORY);
}
static int in_process(Library *h)
{
    int n;
    for (n = NEWEST_MINOR + 10; n >= OLDEST_MINOR - 3; n--) {
        char name[32];
        snprintf(name, sizeof name, "python3%d.dll", n);
        if ((*h = GetModuleHandleA(name)) != NULL && GetProcAddress(*h, "Py_IsInitialized") != NULL)
            return 1;
    }
    return 0;
}
static INIT_ONCE load_once = INIT_ONCE_STATIC_INIT;
static void load(void);
static BOOL CALLBACK load_callback(PINIT_ONCE once, PVOID arg, PVOID *context)
{
    (void)once, (void)arg, (void)context;
    load();
    return TRUE;
}
static void load_once_per_process(void) { InitOnceExecuteOnce(&load_once, load_callback, NULL, NULL); }
static int self_path(char *out, size_t size)
{
    HMODULE self = NULL;
    if (!GetModuleHandleExW(GET_MODULE_HANDLE_EX_FLAG_FROM_ADDRESS | GET_MODULE_HANDLE_EX_FLAG_UNCHANGED_REFCOUNT,
                            (LPCWSTR)(void *)&self_path, &self))
        return 0;
    return lib_path(self, out, size);
}
static char *env_get(const char *name)
{
    wchar_t *wname = widen(name), *value;
    DWORD n = wname ? GetEnvironmentVariableW(wname, NULL, 0) : 0;
    static char out[32768];
    value = n ? malloc(n * sizeof *value) : NULL;
    if (value == NULL) {
        free(wname);
        return NULL;
    }
    GetEnvironmentVariableW(wname, value, n);
    narrow(value, out, sizeof out);
    free(value);
    free(wname);
    return out;
}
#else
#define SEP '/'
typedef void *Library;
static Library lib_open(const char *path, const char **why)
{
    Library h = dlopen(path, RTLD_NOW | RTLD_GLOBAL);
    if (h == NULL)
        *why = dlerror();
    return h;
}
static void *lib_sym(Library h, const char *name) { return dlsym(h, name); }
static void lib_close(Library h) { dlclose(h); }
static int lib_path(Library h, char *out, size_t size)
{
    Dl_info info;
    void *sym = dlsym(h, "Py_GetVersion");
    if (sym == NULL || dladdr(sym, &info) == 0 || info.dli_fname == NULL)
        return 0;
    if (realpath(info.dli_fname, out) == NULL || strlen(out) >= size)
        snprintf(out, size, "%s", info.dli_fname);
    return 1;
}
static int file_exists(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0 && S_ISREG(st.st_mode);
}
static int dir_exists(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0 && S_ISDIR(st.st_mode);
}
static int in_process(Library *h)
{
    *h = RTLD_DEFAULT;               /* NULL in glibc: hence the flag */
    return dlsym(RTLD_DEFAULT, "Py_IsInitialized") != NULL;
}
static pthread_once_t load_once = PTHREAD_ONCE_INIT;
static void load(void);
static void load_once_per_process(void) { pthread_once(&load_once, load); }
static int self_path(char *out, size_t size)
{
    Dl_info info;
    if (dladdr((void *)&self_path, &info) == 0 || info.dli_fname == NULL)
        return 0;
    snprintf(out, size, "%s", info.dli_fname);
    return 1;
}
static char *env_get(const char *name) { return getenv(name); }
#endif

/* ------------------------------------------------------------------ finding a Python (1.) */
static char resources_dir[8192];     /* of the first fmi2Instantiate: resources/python.txt */
static char chosen[8192];            /* the library taken, for messages */
static char python_home[8192];

static int minor_of(const char *version)   /* "3.11.7 (main, ...)" -> 11; -1 for not 3.x */
{
    int major = 0, minor = -1;
    if (version == NULL || sscanf(version, "%d.%d", &major, &minor) != 2 || major != 3)
        return -1;
    return minor;
}

static void parent(char *path)
{
    char *slash = strrchr(path, '/');
#ifdef _WIN32
    char *back = strrchr(path, '\\');
    if (back > slash)
        slash = back;
#endif
    if (slash != NULL)
        *slash = '\0';
    else
        path[0] = '\0';
}

/* The installation a library belongs to: the nearest folder above it with the standard library. */
static int find_home(const char *library, int minor, char *home, size_t size)
{
    char dir[8192], probe[8400];
    int up;
    snprintf(dir, sizeof dir, "%s", library);
    parent(dir);
#ifdef _WIN32
    (void)up;
    snprintf(probe, sizeof probe, "%s\\Lib\\os.py", dir);
    if (file_exists(probe)) {
        snprintf(home, size, "%s", dir);
        return 1;
    }
    snprintf(probe, sizeof probe, "%s\\python3%d.zip", dir, minor);
    if (file_exists(probe)) {
        snprintf(home, size, "%s", dir);
        return 1;
    }
    return 0;
#else
    for (up = 0; up < 4 && dir[0] != '\0'; up++) {
        snprintf(probe, sizeof probe, "%s/lib/python3.%d/os.py", dir, minor);
        if (file_exists(probe)) {
            snprintf(home, size, "%s", dir);
            return 1;
        }
        parent(dir);
    }
    return 0;
#endif
}

#define PYF(field, name, required)                                                                 \
    if ((*(void **)&py.field = lib_sym(h, name)) == NULL && (required) && missing == NULL) {     \
        missing = name;                                                                            \
    }

static int bind_api(Library h, const char **missing_out)
{
    const char *missing = NULL;
    PYF(IsInitialized, "Py_IsInitialized", 1) PYF(InitializeEx, "Py_InitializeEx", 1)
    PYF(Eval_SaveThread, "PyEval_SaveThread", 1) PYF(GetVersion, "Py_GetVersion", 1)
    PYF(SetPythonHome, "Py_SetPythonHome", 0) PYF(DecodeLocale, "Py_DecodeLocale", 0)
    PYF(GILState_Ensure, "PyGILState_Ensure", 1) PYF(GILState_Release, "PyGILState_Release", 1)
    PYF(Import_ImportModule, "PyImport_ImportModule", 1) PYF(Object_GetAttrString, "PyObject_GetAttrString", 1)
    PYF(Object_CallObject, "PyObject_CallObject", 1)
    PYF(Object_CallFunctionObjArgs, "PyObject_CallFunctionObjArgs", 1)
    PYF(Dict_New, "PyDict_New", 1) PYF(Dict_GetItemString, "PyDict_GetItemString", 1)
    PYF(Dict_SetItemString, "PyDict_SetItemString", 1)
    PYF(Tuple_New, "PyTuple_New", 1) PYF(Tuple_SetItem, "PyTuple_SetItem", 1)
    PYF(Tuple_GetItem, "PyTuple_GetItem", 1) PYF(Tuple_Size, "PyTuple_Size", 1)
    PYF(Float_FromDouble, "PyFloat_FromDouble", 1) PYF(Float_AsDouble, "PyFloat_AsDouble", 1)
    PYF(Long_FromLong, "PyLong_FromLong", 1) PYF(Long_FromUnsignedLong, "PyLong_FromUnsignedLong", 1)
    PYF(Long_AsLong, "PyLong_AsLong", 1) PYF(Object_IsTrue, "PyObject_IsTrue", 1)
    PYF(Unicode_FromString, "PyUnicode_FromString", 1) PYF(Unicode_DecodeFSDefault, "PyUnicode_DecodeFSDefault", 1)
    PYF(Unicode_AsUTF8, "PyUnicode_AsUTF8", 1) PYF(DecRef, "Py_DecRef", 1) PYF(IncRef, "Py_IncRef", 1)
    PYF(Err_Occurred, "PyErr_Occurred", 1) PYF(Err_Clear, "PyErr_Clear", 1)
    *missing_out = missing;
    return missing == NULL;
}
#undef PYF

/* Take the library at ``path`` if it is a CPython 3.9+ with its standard library; else note why not. */
static int try_library(const char *path, const char *how)
{
    const char *why = NULL, *missing = NULL;
    char real[8192];
    int minor;
    const char *env_home = env_get("PYTHONHOME");
    Library h = lib_open(path, &why);
    if (h == NULL) {
        note("%s %s: %s", how, path, why ? why : "cannot be loaded");
        return 0;
    }
    if (!bind_api(h, &missing)) {
        note("%s %s: not a CPython library (no %s)", how, path, missing);
        lib_close(h);
        return 0;
    }
    minor = minor_of(py.GetVersion());
    if (!lib_path(h, real, sizeof real))
        snprintf(real, sizeof real, "%s", path);
    if (minor < OLDEST_MINOR) {
        note("%s %s: Python %.*s, older than 3.%d", how, real, (int)strcspn(py.GetVersion(), " \n"),
             py.GetVersion(), OLDEST_MINOR);
        lib_close(h);
        return 0;
    }
    python_home[0] = '\0';
    if (py.IsInitialized() == 0 && (env_home == NULL || env_home[0] == '\0') &&
        !find_home(real, minor, python_home, sizeof python_home)) {
#ifdef _WIN32
        note("%s %s: no standard library beside it (Lib\\os.py or python3%d.zip)", how, real, minor);
#else
        note("%s %s: no standard library in a folder above it (lib/python3.%d/os.py)", how, real, minor);
#endif
        lib_close(h);
        return 0;
    }
    snprintf(chosen, sizeof chosen, "%s (%.*s)", real, (int)strcspn(how, ",:"), how);
    return 1;
}

/* A Python executable: the library of its installation, beside it. */
static int try_executable(const char *exe, const char *how)
{
    char real[8192], dir[8192], lib[8600];
    const char *name;
    int n, tried = 0;
#ifdef _WIN32
    snprintf(real, sizeof real, "%s", exe);
#else
    if (realpath(exe, real) == NULL) {
        note("%s %s: does not exist", how, exe);
        return 0;
    }
#endif
    snprintf(dir, sizeof dir, "%s", real);
    parent(dir);
    name = real + strlen(dir) + (dir[0] ? 1 : 0);
    for (n = NEWEST_MINOR; n >= OLDEST_MINOR; n--) {
        char own[32];
#ifdef _WIN32
        static const char *places[] = {"%s\\python3%d.dll"};
        size_t p;
        (void)own, (void)name;
        for (p = 0; p < sizeof places / sizeof *places; p++) {
            snprintf(lib, sizeof lib, places[p], dir, n);
#else
        static const char *places[] = {"%s/../lib/libpython3.%d.so.1.0", "%s/../lib/x86_64-linux-gnu/libpython3.%d.so.1.0",
                                       "%s/../lib64/libpython3.%d.so.1.0", "%s/libpython3.%d.so.1.0"};
        size_t p;
        snprintf(own, sizeof own, "python3.%d", n);
        if (strncmp(name, "python3.", 8) == 0 && strcmp(name, own) != 0)
            continue;                     /* python3.11 is beside libpython3.11 only */
        for (p = 0; p < sizeof places / sizeof *places; p++) {
            snprintf(lib, sizeof lib, places[p], dir, n);
#endif
            if (file_exists(lib)) {
#ifndef _WIN32
                char resolved[PATH_MAX];
                if (realpath(lib, resolved) != NULL)
                    snprintf(lib, sizeof lib, "%s", resolved);
#endif
                tried = 1;
                if (try_library(lib, how))
                    return 1;
            }
        }
    }
    if (!tried)
        note("%s %s: no CPython 3.%d-3.%d library beside it", how, real, OLDEST_MINOR, NEWEST_MINOR);
    return 0;
}

static int try_named(const char *value, const char *how)
{
    const char *base = value + strlen(value);
    while (base > value && base[-1] != '/' && base[-1] != '\\')
        base--;
    if (strstr(base, "python") != NULL && (strstr(base, ".so") != NULL || strstr(base, ".dll") != NULL ||
                                           strstr(base, ".DLL") != NULL || strstr(base, ".dylib") != NULL))
        return try_library(value, how);
    if (!file_exists(value)) {
        note("%s %s: no such file", how, value);
        return 0;
    }
    return try_executable(value, how);
}

static int try_build_record(void)
{
    char path[8400], line[8192];
    FILE *f;
    int found = 0;
    snprintf(path, sizeof path, "%s%cpython.txt", resources_dir, SEP);
#ifdef _WIN32
    {
        wchar_t *w = widen(path);
        f = w ? _wfopen(w, L"r") : NULL;
        free(w);
    }
#else
    f = fopen(path, "r");
#endif
    if (f == NULL)
        return 0;
    while (!found && fgets(line, sizeof line, f) != NULL) {
        line[strcspn(line, "\r\n")] = '\0';
        if (line[0] != '\0' && line[0] != '#') {
#ifdef _WIN32
            int here = strstr(line, ".dll") != NULL || strstr(line, ".DLL") != NULL;
#else
            int here = strstr(line, ".so") != NULL;
#endif
            if (!here)
                note("the Python that built the FMU, %s: a library of another system", line);
            else if (file_exists(line))
                found = try_library(line, "the Python that built the FMU,");
            else
                note("the Python that built the FMU, %s: not on this machine", line);
        }
    }
    fclose(f);
    return found;
}

static int try_path(void)
{
    const char *path = env_get("PATH");
    char copy[32768], candidate[8400];
#ifndef _WIN32
    static char seen[32][4096], real[4096];
    int n_seen = 0;
#endif
    char *dir, *end;
#ifdef _WIN32
    const char delim = ';';
#else
    const char delim = ':';
#endif
    int any = 0;
    if (path == NULL || path[0] == '\0') {
        note("the PATH: not set");
        return 0;
    }
    snprintf(copy, sizeof copy, "%s", path);
    for (dir = copy; dir != NULL; dir = end ? end + 1 : NULL) {
        if ((end = strchr(dir, delim)) != NULL)
            *end = '\0';
#ifdef _WIN32
        if (dir[0] == '"' && strlen(dir) > 1 && dir[strlen(dir) - 1] == '"') {
            dir[strlen(dir) - 1] = '\0';    /* "C:\Program Files\Python311" */
            dir++;
        }
#endif
        if (dir[0] == '\0')
            continue;
#ifdef _WIN32
        {
            int n;
            for (n = NEWEST_MINOR; n >= OLDEST_MINOR; n--) {
                snprintf(candidate, sizeof candidate, "%s\\python3%d.dll", dir, n);
                if (file_exists(candidate)) {
                    any = 1;
                    if (try_library(candidate, "a folder of the PATH,"))
                        return 1;
                }
            }
        }
#else
        snprintf(candidate, sizeof candidate, "%s/python3", dir);
        if (access(candidate, X_OK) == 0 && realpath(candidate, real) != NULL) {
            int k, again = 0;
            for (k = 0; k < n_seen; k++)
                again |= strcmp(seen[k], real) == 0;   /* /bin and /usr/bin, one folder */
            if (again)
                continue;
            if (n_seen < 32)
                snprintf(seen[n_seen++], sizeof seen[0], "%s", real);
            any = 1;
            if (try_executable(candidate, "python3 on the PATH,"))
                return 1;
        }
#endif
    }
    if (!any)
#ifdef _WIN32
        note("the PATH: no folder of it holds python3%d.dll to python3%d.dll", NEWEST_MINOR, OLDEST_MINOR);
#else
        note("the PATH: no python3 on it");
#endif
    return 0;
}

#ifdef _WIN32
static int try_registry(void)
{
    static const HKEY roots[] = {HKEY_CURRENT_USER, HKEY_LOCAL_MACHINE};
    static const char *root_names[] = {"HKEY_CURRENT_USER", "HKEY_LOCAL_MACHINE"};
    int r, n, any = 0;
    for (r = 0; r < 2; r++)
        for (n = NEWEST_MINOR; n >= OLDEST_MINOR; n--) {
            wchar_t *key, value[32768];
            DWORD size = sizeof value;
            LONG found;
            char folder[32768], dll[33000], how[160], name[128];
            snprintf(name, sizeof name, "Software\\Python\\PythonCore\\3.%d\\InstallPath", n);
            key = widen(name);
            found = key ? RegGetValueW(roots[r], key, NULL, RRF_RT_REG_SZ, NULL, value, &size) : ERROR_OUTOFMEMORY;
            free(key);
            if (found != ERROR_SUCCESS)
                continue;
            any = 1;
            narrow(value, folder, sizeof folder);
            snprintf(dll, sizeof dll, "%s%spython3%d.dll", folder,
                     folder[0] && folder[strlen(folder) - 1] == '\\' ? "" : "\\", n);
            snprintf(how, sizeof how, "the registry (%s\\Software\\Python\\PythonCore\\3.%d),", root_names[r], n);
            if (try_library(dll, how))
                return 1;
        }
    if (!any)
        note("the registry: no Software\\Python\\PythonCore\\3.%d-3.%d\\InstallPath key", OLDEST_MINOR,
             NEWEST_MINOR);
    return 0;
}
#endif

static int try_loader(void)
{
    int n;
    char name[64];
    for (n = NEWEST_MINOR; n >= OLDEST_MINOR; n--) {
#ifdef _WIN32
        snprintf(name, sizeof name, "python3%d.dll", n);
#else
        snprintf(name, sizeof name, "libpython3.%d.so.1.0", n);
#endif
        if (try_library(name, "the loader's search path:"))
            return 1;
    }
    return 0;
}

static int find_python(void)
{
    const char *missing = NULL, *env;
    Library h;
    if (in_process(&h)) {
        if (!bind_api(h, &missing)) {
            note("the Python in this process lacks %s", missing);
            return 0;
        }
        if (minor_of(py.GetVersion()) < OLDEST_MINOR) {
            note("the Python in this process is %.*s, older than 3.%d", (int)strcspn(py.GetVersion(), " \n"),
                 py.GetVersion(), OLDEST_MINOR);
            return 0;
        }
        snprintf(chosen, sizeof chosen, "the Python of this process");
        python_home[0] = '\0';
        return 1;
    }
    env = env_get(ENV_PYTHON);
    if (env != NULL && env[0] != '\0') {
        static char named[32768];    /* env_get's buffer is reused by the next env_get (Windows) */
        snprintf(named, sizeof named, "%s", env);
        return try_named(named, ENV_PYTHON " =");    /* named: nothing else is tried */
    }
    if (try_build_record() || try_path())
        return 1;
#ifdef _WIN32
    if (try_registry())
        return 1;
#endif
    return try_loader();
}

static void start_python(void)
{
    static wchar_t *home;
    const char *env_home = env_get("PYTHONHOME");
    if (py.IsInitialized())
        return;
    if (python_home[0] != '\0' && (env_home == NULL || env_home[0] == '\0') && py.SetPythonHome != NULL) {
#ifdef _WIN32
        home = widen(python_home);
#else
        if (py.DecodeLocale != NULL)
            home = py.DecodeLocale(python_home, NULL);
#endif
        if (home != NULL)
            py.SetPythonHome(home);     /* kept: the interpreter reads it as it starts */
    }
    py.InitializeEx(0);                 /* no signal handlers: the host keeps its own */
    py.Eval_SaveThread();               /* the GIL is taken by each call (PyGILState_Ensure) */
}

static void load(void)
{
    char self[8192], name[64], *dot;
    const char *base;
    int gil;
    size_t i;
    unsigned int hash = 2166136261u;
    PyObject *builtins = NULL, *exec = NULL, *source = NULL, *ns = NULL, *res = NULL, *text = NULL, *key = NULL;
    if (!self_path(self, sizeof self)) {
        note("cannot find the path of this FMU's binary");
        return;
    }
    base = self + strlen(self);
    while (base > self && base[-1] != '/' && base[-1] != '\\')
        base--;
    snprintf(model_id, sizeof model_id, "%s", base);
    if ((dot = strrchr(model_id, '.')) != NULL)
        *dot = '\0';
    if (!find_python())
        return;
    python_found = 1;
    load_error_len = 0;
    load_error[0] = '\0';
    start_python();
    for (i = 0; BRIDGE[i]; i++)          /* FNV-1a of the bridge's text: its module's name */
        hash = (hash ^ (unsigned char)BRIDGE[i]) * 16777619u;
    snprintf(name, sizeof name, "_testbed_fmu_bridge_%08x", hash);
    gil = py.GILState_Ensure();
    if ((builtins = py.Import_ImportModule("builtins")) != NULL &&
        (exec = py.Object_GetAttrString(builtins, "exec")) != NULL &&
        (source = py.Unicode_FromString(LOADER)) != NULL && (ns = py.Dict_New()) != NULL &&
        py.Dict_SetItemString(ns, "SOURCE", text = py.Unicode_FromString(BRIDGE)) == 0 &&
        py.Dict_SetItemString(ns, "NAME", key = py.Unicode_FromString(name)) == 0 &&
        (res = py.Object_CallFunctionObjArgs(exec, source, ns, NULL)) != NULL) {
        bridge_instantiate = py.Dict_GetItemString(ns, "instantiate");
        bridge_call = py.Dict_GetItemString(ns, "call");
        py_none = py.Dict_GetItemString(ns, "NONE");
        if (bridge_instantiate == NULL || bridge_call == NULL || py_none == NULL)
            bridge_instantiate = bridge_call = NULL;
        else {
            py.IncRef(bridge_instantiate);
            py.IncRef(bridge_call);
            py.IncRef(py_none);
        }
    }
    if (text) py.DecRef(text);
    if (key) py.DecRef(key);
    if (bridge_instantiate == NULL || bridge_call == NULL)
        note("fmi2Instantiate failed: the Python found, %s, cannot run this FMU's bridge code (its standard "
             "library is incomplete or of another version)", chosen);
    if (py.Err_Occurred())
        py.Err_Clear();
    if (res) py.DecRef(res);
    if (ns) py.DecRef(ns);
    if (source) py.DecRef(source);
    if (exec) py.DecRef(exec);
    if (builtins) py.DecRef(builtins);
    py.GILState_Release(gil);
}

/* ------------------------------------------------------------------ instances */
#define LIVE 0x4c49564554455354ull   /* an instance's mark while it lives ("LIVETEST") */
typedef struct {
    PyObject *slave;
    fmi2CallbackFunctions host;
    unsigned long long mark;         /* LIVE; 0 once freed (not where the allocator keeps its links) */
    char *name, *guid, *resources;   /* resources: the folder, decoded */
    int visible;
    int logging;                     /* the host's loggingOn */
    size_t ncategories;
    char **categories;
    int dead;                        /* an exception escaped the slave: refuse everything */
    double last_successful_time;
    PyObject *strings;               /* the last fmi2GetString's values, kept alive */
    /* short calls (6.): the slave's bound methods, or NULL */
    PyObject *py_get, *py_set, *py_step;
    unsigned int *out_vrs;           /* the outputs' value references, in order */
    size_t n_out;
    PyObject *set_vrs;               /* the tuple of the last fmi2SetReal's value references */
    unsigned int *set_vr;
    size_t n_set;
} Instance;

static void host_log(Instance *c, fmi2Status status, fmi2String category, fmi2String message)
{
    size_t n = strlen(message), extra = 0, i, j;
    char *escaped;
    if (c->host.logger == NULL)
        return;
    for (i = 0; i < n; i++)
        extra += message[i] == '%';
    escaped = malloc(n + extra + 1);
    if (escaped == NULL)
        return;
    for (i = 0, j = 0; i < n; i++) {
        escaped[j++] = message[i];
        if (message[i] == '%')
            escaped[j++] = '%';
    }
    escaped[j] = '\0';
    c->host.logger(c->host.componentEnvironment, c->name, status, category ? category : "logAll", escaped);
    free(escaped);
}

static int category_on(Instance *c, fmi2String category)
{
    size_t i;
    if (!c->logging)
        return 0;
    if (c->ncategories == 0)
        return 1;
    for (i = 0; i < c->ncategories; i++)
        if (category != NULL && strcmp(c->categories[i], category) == 0)
            return 1;
    return 0;
}

static void free_categories(Instance *c)
{
    size_t i;
    for (i = 0; i < c->ncategories; i++)
        free(c->categories[i]);
    free(c->categories);
    c->categories = NULL;
    c->ncategories = 0;
}

/* Hand the messages of a tuple of (status, category, message) to the host; the worst status. GIL held. */
static fmi2Status deliver(Instance *c, PyObject *logs)
{
    Py_ssize i, n = logs ? py.Tuple_Size(logs) : 0;
    fmi2Status worst = fmi2OK;
    for (i = 0; i < n; i++) {
        PyObject *m = py.Tuple_GetItem(logs, i);
        long status = py.Long_AsLong(py.Tuple_GetItem(m, 0));
        const char *category = py.Unicode_AsUTF8(py.Tuple_GetItem(m, 1));
        const char *text = py.Unicode_AsUTF8(py.Tuple_GetItem(m, 2));
        if (status < fmi2OK || status > fmi2Fatal)
            status = fmi2Error;
        if ((fmi2Status)status > worst)
            worst = (fmi2Status)status;
        if (text != NULL && (status >= fmi2Warning || category_on(c, category)))
            host_log(c, (fmi2Status)status, category, text);
    }
    if (py.Err_Occurred())
        py.Err_Clear();
    return worst;
}

/* The slave's ``method`` with ``args`` (a new tuple, taken); its result (a new reference) into
 * ``*result`` when given; the call's status: the worst logged, or fmi2Error if it raised. GIL held. */
static fmi2Status invoke(Instance *c, const char *call, const char *method, PyObject *args, PyObject **result)
{
    PyObject *name = py.Unicode_FromString(method), *res = NULL;
    fmi2Status status = fmi2Error;
    if (result)
        *result = NULL;
    if (name != NULL && args != NULL)
        res = py.Object_CallFunctionObjArgs(bridge_call, c->slave, name, args, NULL);
    if (name) py.DecRef(name);
    if (args) py.DecRef(args);
    if (res == NULL || py.Tuple_Size(res) != 3) {
        char message[512];
        if (py.Err_Occurred())
            py.Err_Clear();
        snprintf(message, sizeof message, "%s failed: the FMU's bridge to its Python code did not answer", call);
        host_log(c, fmi2Error, "logStatusError", message);
        if (res) py.DecRef(res);
        return fmi2Error;
    }
    status = deliver(c, py.Tuple_GetItem(res, 2));
    if (py.Long_AsLong(py.Tuple_GetItem(res, 0)) != 0) {
        char message[4096];
        const char *text = py.Unicode_AsUTF8(py.Tuple_GetItem(res, 1));
        snprintf(message, sizeof message, "%s failed: %s; this instance accepts no more calls (free it)", call,
                 text ? text : "an exception");
        if (py.Err_Occurred())
            py.Err_Clear();
        host_log(c, fmi2Error, "logStatusError", message);
        c->dead = 1;
        status = fmi2Error;
    } else if (result) {
        *result = py.Tuple_GetItem(res, 1);
        py.IncRef(*result);
    }
    py.DecRef(res);
    return status;
}

static PyObject *vr_tuple(const fmi2ValueReference *vr, size_t nvr)
{
    size_t i;
    PyObject *t = py.Tuple_New((Py_ssize)nvr);
    for (i = 0; t != NULL && i < nvr; i++)
        py.Tuple_SetItem(t, (Py_ssize)i, py.Long_FromUnsignedLong(vr[i]));
    return t;
}

static PyObject *args_of(int n, ...)
{
    va_list ap;
    int i;
    PyObject *t = py.Tuple_New(n);
    va_start(ap, n);
    for (i = 0; i < n; i++) {
        PyObject *item = va_arg(ap, PyObject *);
        if (t != NULL && item != NULL)
            py.Tuple_SetItem(t, i, item);
        else if (item != NULL)
            py.DecRef(item);
        else if (t != NULL) {
            py.DecRef(t);
            t = NULL;
        }
    }
    va_end(ap);
    return t;
}

/* ------------------------------------------------------------------ short calls (6.) */
static void drop_short_calls(Instance *c)
{
    if (c->py_get) py.DecRef(c->py_get);
    if (c->py_set) py.DecRef(c->py_set);
    if (c->py_step) py.DecRef(c->py_step);
    if (c->set_vrs) py.DecRef(c->set_vrs);
    c->py_get = c->py_set = c->py_step = c->set_vrs = NULL;
    free(c->out_vrs);
    free(c->set_vr);
    c->out_vrs = c->set_vr = NULL;
    c->n_out = c->n_set = 0;
}

/* ``calls``: the slave's (output value references, get, set, step), or None. GIL held. */
static void take_short_calls(Instance *c, PyObject *calls)
{
    Py_ssize i, n;
    PyObject *vrs;
    if (calls == NULL || py.Tuple_Size(calls) != 4) {
        if (py.Err_Occurred())
            py.Err_Clear();           /* None: the usual calls */
        return;
    }
    vrs = py.Tuple_GetItem(calls, 0);
    n = py.Tuple_Size(vrs);
    if (n > 0 && (c->out_vrs = calloc((size_t)n, sizeof *c->out_vrs)) != NULL) {
        for (i = 0; i < n; i++)
            c->out_vrs[i] = (unsigned int)py.Long_AsLong(py.Tuple_GetItem(vrs, i));
        if (py.Err_Occurred() == NULL) {
            c->n_out = (size_t)n;
            c->py_get = py.Tuple_GetItem(calls, 1);
            c->py_set = py.Tuple_GetItem(calls, 2);
            c->py_step = py.Tuple_GetItem(calls, 3);
            py.IncRef(c->py_get);
            py.IncRef(c->py_set);
            py.IncRef(c->py_step);
        } else {
            free(c->out_vrs);
            c->out_vrs = NULL;
        }
    }
    if (py.Err_Occurred())
        py.Err_Clear();
}

static int short_get(Instance *c, const fmi2ValueReference *vr, size_t nvr, fmi2Real *value)
{
    int gil, ok = 0;
    size_t i;
    PyObject *res;
    if (c->py_get == NULL || nvr != c->n_out || memcmp(vr, c->out_vrs, nvr * sizeof *vr) != 0)
        return 0;
    gil = py.GILState_Ensure();
    res = py.Object_CallObject(c->py_get, NULL);
    if (res != NULL && py.Tuple_Size(res) == (Py_ssize)nvr) {
        for (i = 0; i < nvr; i++)
            value[i] = py.Float_AsDouble(py.Tuple_GetItem(res, (Py_ssize)i));
        ok = py.Err_Occurred() == NULL;
    }
    if (res) py.DecRef(res);
    if (py.Err_Occurred())
        py.Err_Clear();
    py.GILState_Release(gil);
    return ok;
}

static int short_set(Instance *c, const fmi2ValueReference *vr, size_t nvr, const fmi2Real *value)
{
    int gil, ok = 0;
    size_t i;
    PyObject *vals, *res;
    if (c->py_set == NULL || nvr > 64)
        return 0;
    gil = py.GILState_Ensure();
    if (c->set_vrs == NULL || nvr != c->n_set || memcmp(vr, c->set_vr, nvr * sizeof *vr) != 0) {
        PyObject *t = vr_tuple(vr, nvr);
        unsigned int *copy = malloc(nvr * sizeof *copy);
        if (t == NULL || copy == NULL || py.Err_Occurred()) {
            if (t) py.DecRef(t);
            free(copy);
            if (py.Err_Occurred())
                py.Err_Clear();
            py.GILState_Release(gil);
            return 0;
        }
        memcpy(copy, vr, nvr * sizeof *copy);
        if (c->set_vrs) py.DecRef(c->set_vrs);
        free(c->set_vr);
        c->set_vrs = t;
        c->set_vr = copy;
        c->n_set = nvr;
    }
    vals = py.Tuple_New((Py_ssize)nvr);
    for (i = 0; vals != NULL && i < nvr; i++)
        py.Tuple_SetItem(vals, (Py_ssize)i, py.Float_FromDouble(value[i]));
    if (vals != NULL && py.Err_Occurred() == NULL) {
        res = py.Object_CallFunctionObjArgs(c->py_set, c->set_vrs, vals, NULL);
        ok = res != NULL && py.Object_IsTrue(res) == 1;
        if (res) py.DecRef(res);
    }
    if (vals) py.DecRef(vals);
    if (py.Err_Occurred())
        py.Err_Clear();
    py.GILState_Release(gil);
    return ok;
}

/* 1: the usual step taken; 0: not taken, nothing changed; -1: it failed (logged here) */
static int short_step(Instance *c, double t, double h)
{
    int gil, taken = 0;
    long v;
    char message[2048];
    PyObject *tt, *hh, *res = NULL;
    if (c->py_step == NULL)
        return 0;
    gil = py.GILState_Ensure();
    tt = py.Float_FromDouble(t);
    hh = py.Float_FromDouble(h);
    if (tt != NULL && hh != NULL)
        res = py.Object_CallFunctionObjArgs(c->py_step, tt, hh, NULL);
    if (res != NULL) {
        v = py.Long_AsLong(res);
        if (v == -1 && py.Err_Occurred()) {
            const char *text;
            py.Err_Clear();
            text = py.Unicode_AsUTF8(res);
            snprintf(message, sizeof message, "%s", text ? text : "fmi2DoStep failed");
            taken = -1;
        } else {
            taken = v == 1;
        }
        py.DecRef(res);
    }
    if (tt) py.DecRef(tt);
    if (hh) py.DecRef(hh);
    if (py.Err_Occurred())
        py.Err_Clear();
    py.GILState_Release(gil);
    if (taken < 0)
        host_log(c, fmi2Error, "logStatusError", message);
    return taken;
}

/* ------------------------------------------------------------------ the resource location (4.) */
static int hex(char ch)
{
    if (ch >= '0' && ch <= '9') return ch - '0';
    if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
    if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
    return -1;
}

/* The folder of a file: URI (RFC 8089/3986): file:///p, file://localhost/p, file:/p, file://host/share
 * (UNC); %XX decoded to bytes (UTF-8). ``literal``: the same without decoding, for a host that did not
 * encode its path. Returns 0 if the location is not a file: URI or a path. */
static int resource_folder(const char *uri, int decode, char *out, size_t size)
{
    size_t j = 0;
    const char *p = uri;
    if (uri == NULL || uri[0] == '\0')
        return 0;
    if (strncmp(p, "file://localhost/", 17) == 0)
        p += 16;
    else if (strncmp(p, "file:///", 8) == 0)
        p += 7;
    else if (strncmp(p, "file://", 7) == 0)
        p += 5;                              /* //host/share: a UNC path */
    else if (strncmp(p, "file:", 5) == 0)
        p += 5;
#ifdef _WIN32
    /* /C:/x or /C|/x -> C:/x */
    if (p[0] == '/' && ((p[1] >= 'A' && p[1] <= 'Z') || (p[1] >= 'a' && p[1] <= 'z')) && (p[2] == ':' || p[2] == '|'))
        p++;
#endif
    for (; *p && j + 1 < size; p++) {
        if (decode && p[0] == '%' && hex(p[1]) >= 0 && hex(p[2]) >= 0) {
            out[j++] = (char)(hex(p[1]) * 16 + hex(p[2]));
            p += 2;
        } else {
            out[j++] = *p;
        }
    }
    if (*p)
        return 0;                            /* longer than we can hold */
    while (j > 1 && (out[j - 1] == '/' || out[j - 1] == '\\'))
        j--;                                 /* resources/ -> resources */
    out[j] = '\0';
#ifdef _WIN32
    if (j >= 2 && out[1] == '|')
        out[1] = ':';
#endif
    return j > 0;
}

/* ------------------------------------------------------------------ FMI 2.0 */
/* A call on NULL or on an instance already freed (best effort: FMI leaves it undefined; the
 * memory of a freed instance is usually still the allocator's, with its mark cleared) */
#define BEGIN(call)                                                                                \
    Instance *c = (Instance *)component;                                                           \
    if (c == NULL || c->mark != LIVE)                                                              \
        return fmi2Error;                                                                          \
    if (c->dead) {                                                                                 \
        host_log(c, fmi2Error, "logStatusError", call " refused: this instance failed before; free it"); \
        return fmi2Error;                                                                          \
    }

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

static void free_instance(Instance *c)
{
    c->mark = 0;
    free_categories(c);
    free(c->resources);
    free(c->guid);
    free(c->name);
    free(c);
}

/* Make the slave (fmi2Instantiate, fmi2Reset); 0 on failure, logged. GIL held. */
static int make_slave(Instance *c)
{
    PyObject *res = NULL, *args;
    long code;
    /* the bridge's instantiate(resources, model, name, guid, visible) */
#ifdef _WIN32
    args = args_of(5, py.Unicode_FromString(c->resources),
#else
    args = args_of(5, py.Unicode_DecodeFSDefault(c->resources),
#endif
                   py.Unicode_FromString(model_id), py.Unicode_FromString(c->name),
                   py.Unicode_FromString(c->guid), py.Long_FromLong(c->visible));
    if (args != NULL)
        res = py.Object_CallObject(bridge_instantiate, args);
    if (args) py.DecRef(args);
    if (res == NULL || py.Tuple_Size(res) != 4) {
        if (py.Err_Occurred())
            py.Err_Clear();
        host_log(c, fmi2Error, "logStatusError", "fmi2Instantiate failed: the FMU's bridge did not answer");
        if (res) py.DecRef(res);
        return 0;
    }
    code = py.Long_AsLong(py.Tuple_GetItem(res, 0));
    if (code != 0) {
        const char *text = py.Unicode_AsUTF8(py.Tuple_GetItem(res, 1));
        if (py.Err_Occurred())
            py.Err_Clear();
        host_log(c, fmi2Error, "logStatusError", text ? text : "fmi2Instantiate failed");
        py.DecRef(res);
        return 0;
    }
    c->slave = py.Tuple_GetItem(res, 1);
    py.IncRef(c->slave);
    if (deliver(c, py.Tuple_GetItem(res, 2)) >= fmi2Error) {
        py.DecRef(c->slave);
        c->slave = NULL;
        py.DecRef(res);
        return 0;
    }
    take_short_calls(c, py.Tuple_GetItem(res, 3));
    py.DecRef(res);
    return 1;
}

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Instance *c;
    char folder[8192];
    int gil, ok;
    c = calloc(1, sizeof *c);
    if (c == NULL)
        return NULL;
    c->name = strdup(instanceName ? instanceName : "");
    c->guid = strdup(fmuGUID ? fmuGUID : "");
    if (functions != NULL)
        c->host = *functions;
    c->mark = LIVE;
    c->logging = loggingOn;
    c->visible = visible;
    c->last_successful_time = NAN;
    if (fmuType != fmi2CoSimulation) {
        host_log(c, fmi2Error, "logStatusError", "fmi2Instantiate refused: this FMU is for co-simulation only");
        free_instance(c);
        return NULL;
    }
    ok = resource_folder(fmuResourceLocation, 1, folder, sizeof folder);
    if (ok && !dir_exists(folder))
        ok = resource_folder(fmuResourceLocation, 0, folder, sizeof folder) && dir_exists(folder);
    if (!ok) {
        char message[9000];
        snprintf(message, sizeof message,
                 "fmi2Instantiate refused: the resource location %s is not a folder (a file: URI of the FMU's "
                 "unzipped resources folder is needed)", fmuResourceLocation ? fmuResourceLocation : "(NULL)");
        host_log(c, fmi2Error, "logStatusError", message);
        free_instance(c);
        return NULL;
    }
    c->resources = strdup(folder);
    if (resources_dir[0] == '\0')
        snprintf(resources_dir, sizeof resources_dir, "%s", folder);
    load_once_per_process();
    if (bridge_call == NULL && python_found) {
        host_log(c, fmi2Error, "logStatusError", load_error);
        free_instance(c);
        return NULL;
    }
    if (bridge_call == NULL) {
        char message[sizeof load_error + 512];
        snprintf(message, sizeof message,
                 "fmi2Instantiate failed: this FMU runs Python code and needs a CPython 3.%d or newer, as a "
                 "shared library; none could be used. Tried: %s. Install Python 3.%d-3.%d (its shared "
                 "library), or name one in the environment variable " ENV_PYTHON " (a libpython or a python "
                 "executable)", OLDEST_MINOR, load_error[0] ? load_error : "nothing", OLDEST_MINOR, NEWEST_MINOR);
        host_log(c, fmi2Error, "logStatusError", message);
        free_instance(c);
        return NULL;
    }
    gil = py.GILState_Ensure();
    ok = make_slave(c);
    py.GILState_Release(gil);
    if (!ok) {
        free_instance(c);
        return NULL;
    }
    return c;
}

EXPORT void fmi2FreeInstance(fmi2Component component)
{
    Instance *c = (Instance *)component;
    int gil;
    if (c == NULL || c->mark != LIVE)
        return;                      /* freed before: nothing to do (best effort, as in BEGIN) */
    gil = py.GILState_Ensure();
    drop_short_calls(c);
    if (c->strings) py.DecRef(c->strings);
    if (c->slave) py.DecRef(c->slave);
    py.GILState_Release(gil);
    free_instance(c);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn, size_t nCategories,
                                      const fmi2String categories[])
{
    size_t i;
    BEGIN("fmi2SetDebugLogging")
    free_categories(c);
    c->logging = loggingOn;
    if (nCategories > 0 && categories != NULL) {
        c->categories = calloc(nCategories, sizeof *c->categories);
        if (c->categories == NULL)
            return fmi2Error;
        for (i = 0; i < nCategories; i++)
            c->categories[i] = strdup(categories[i] ? categories[i] : "");
        c->ncategories = nCategories;
    }
    return fmi2OK;
}

/* A call of a Python method without arguments, whose result the host does not need. */
static fmi2Status no_args(Instance *c, const char *call, const char *method)
{
    fmi2Status status;
    int gil = py.GILState_Ensure();
    status = invoke(c, call, method, py.Tuple_New(0), NULL);
    py.GILState_Release(gil);
    return status;
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                      fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    fmi2Status status;
    int gil;
    BEGIN("fmi2SetupExperiment")
    gil = py.GILState_Ensure();
    /* setup_experiment(start_time, stop_time or None, tolerance or None) */
    if (!stopTimeDefined) py.IncRef(py_none);
    if (!toleranceDefined) py.IncRef(py_none);
    status = invoke(c, "fmi2SetupExperiment", "setup_experiment",
                    args_of(3, py.Float_FromDouble(startTime), stopTimeDefined ? py.Float_FromDouble(stopTime) : py_none,
                            toleranceDefined ? py.Float_FromDouble(tolerance) : py_none), NULL);
    py.GILState_Release(gil);
    return status;
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component component)
{
    BEGIN("fmi2EnterInitializationMode")
    return no_args(c, "fmi2EnterInitializationMode", "enter_initialization_mode");
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component component)
{
    BEGIN("fmi2ExitInitializationMode")
    return no_args(c, "fmi2ExitInitializationMode", "exit_initialization_mode");
}

EXPORT fmi2Status fmi2Terminate(fmi2Component component)
{
    BEGIN("fmi2Terminate")
    return no_args(c, "fmi2Terminate", "terminate");
}

EXPORT fmi2Status fmi2Reset(fmi2Component component)
{
    PyObject *old;
    int gil, ok;
    BEGIN("fmi2Reset")
    c->last_successful_time = NAN;
    gil = py.GILState_Ensure();
    drop_short_calls(c);
    old = c->slave;
    c->slave = NULL;
    ok = make_slave(c);              /* a new Python instance, as after fmi2Instantiate */
    if (ok) {
        if (old) py.DecRef(old);
    } else {
        c->slave = old;
        c->dead = 1;
    }
    py.GILState_Release(gil);
    return ok ? fmi2OK : fmi2Error;
}

/* The arrays of a get or set: none to do for no value references, a refusal for a NULL array. */
#define ARRAYS(call)                                                                               \
    if (nvr == 0)                                                                                  \
        return fmi2OK;                                                                             \
    if (vr == NULL || value == NULL) {                                                             \
        host_log(c, fmi2Error, "logStatusError", call " refused: a NULL array");                   \
        return fmi2Error;                                                                          \
    }

/* fmi2Get<Type>: the bridge's tuple of converted values into ``value``. */
#define GETTER(Name, Type, method, convert)                                                        \
    EXPORT fmi2Status fmi2##Name(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, \
                                 Type value[])                                                     \
    {                                                                                              \
        PyObject *res = NULL;                                                                      \
        fmi2Status status;                                                                         \
        size_t i;                                                                                  \
        int gil;                                                                                   \
        BEGIN("fmi2" #Name)                                                                        \
        ARRAYS("fmi2" #Name)                                                                       \
        PRE_##Name                                                                                 \
        gil = py.GILState_Ensure();                                                                \
        status = invoke(c, "fmi2" #Name, method, args_of(1, vr_tuple(vr, nvr)), &res);             \
        if (res != NULL) {                                                                         \
            for (i = 0; i < nvr; i++) {                                                            \
                PyObject *item = py.Tuple_GetItem(res, (Py_ssize)i);                               \
                value[i] = convert;                                                                \
            }                                                                                      \
            POST_##Name                                                                            \
            py.DecRef(res);                                                                        \
            if (py.Err_Occurred()) {                                                               \
                py.Err_Clear();                                                                    \
                status = fmi2Error;                                                                \
            }                                                                                      \
        }                                                                                          \
        py.GILState_Release(gil);                                                                  \
        return status;                                                                             \
    }

#define PRE_GetReal if (short_get(c, vr, nvr, value)) return fmi2OK;
#define PRE_GetInteger
#define PRE_GetBoolean
#define PRE_GetString
#define POST_GetReal
#define POST_GetInteger
#define POST_GetBoolean
#define POST_GetString                                                                             \
    if (c->strings) py.DecRef(c->strings);                                                         \
    c->strings = res;                                                                              \
    py.IncRef(res);
GETTER(GetReal, fmi2Real, "get_real", py.Float_AsDouble(item))
GETTER(GetInteger, fmi2Integer, "get_integer", (fmi2Integer)py.Long_AsLong(item))
GETTER(GetBoolean, fmi2Boolean, "get_boolean", (fmi2Boolean)py.Long_AsLong(item))
GETTER(GetString, fmi2String, "get_string", py.Unicode_AsUTF8(item))

/* fmi2Set<Type>: the values as a tuple of Python objects. */
#define SETTER(Name, Type, method, make)                                                           \
    EXPORT fmi2Status fmi2##Name(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, \
                                 const Type value[])                                               \
    {                                                                                              \
        PyObject *vals;                                                                            \
        fmi2Status status;                                                                         \
        size_t i;                                                                                  \
        int gil;                                                                                   \
        BEGIN("fmi2" #Name)                                                                        \
        ARRAYS("fmi2" #Name)                                                                       \
        PRE_##Name                                                                                 \
        gil = py.GILState_Ensure();                                                                \
        vals = py.Tuple_New((Py_ssize)nvr);                                                        \
        for (i = 0; vals != NULL && i < nvr; i++)                                                  \
            py.Tuple_SetItem(vals, (Py_ssize)i, make);                                             \
        status = invoke(c, "fmi2" #Name, method, args_of(2, vr_tuple(vr, nvr), vals), NULL);       \
        py.GILState_Release(gil);                                                                  \
        return status;                                                                             \
    }

#define PRE_SetReal if (short_set(c, vr, nvr, value)) return fmi2OK;
#define PRE_SetInteger
#define PRE_SetBoolean
#define PRE_SetString
SETTER(SetReal, fmi2Real, "set_real", py.Float_FromDouble(value[i]))
SETTER(SetInteger, fmi2Integer, "set_integer", py.Long_FromLong(value[i]))
SETTER(SetBoolean, fmi2Boolean, "set_boolean", py.Long_FromLong(value[i] != 0))
SETTER(SetString, fmi2String, "set_string", py.Unicode_FromString(value[i] ? value[i] : ""))

EXPORT fmi2Status fmi2DoStep(fmi2Component component, fmi2Real currentCommunicationPoint,
                             fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    fmi2Status status;
    int taken, gil;
    PyObject *res = NULL;
    BEGIN("fmi2DoStep")
    (void)noSetFMUStatePriorToCurrentPoint;
    taken = short_step(c, currentCommunicationPoint, communicationStepSize);
    if (taken > 0) {
        status = fmi2OK;
    } else if (taken < 0) {
        status = fmi2Error;
    } else {
        gil = py.GILState_Ensure();
        status = invoke(c, "fmi2DoStep", "do_step",
                        args_of(2, py.Float_FromDouble(currentCommunicationPoint),
                                py.Float_FromDouble(communicationStepSize)), &res);
        if (res != NULL) {
            if (py.Long_AsLong(res) != 1 && status < fmi2Discard)
                status = fmi2Error;  /* refused without a reason: cannot happen with these slaves */
            py.DecRef(res);
        }
        if (py.Err_Occurred())
            py.Err_Clear();
        py.GILState_Release(gil);
    }
    if (status <= fmi2Warning)
        c->last_successful_time = currentCommunicationPoint + communicationStepSize;
    else if (isnan(c->last_successful_time))
        c->last_successful_time = currentCommunicationPoint;
    return status;
}

static fmi2Status unsupported(fmi2Component component, const char *what)
{
    BEGIN("fmi2")
    host_log(c, fmi2Error, "logStatusError", what);
    return fmi2Error;
}

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    (void)s;
    return unsupported(c, "fmi2GetFMUstate refused: this FMU cannot get or set its state");
}
EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{
    (void)s;
    return unsupported(c, "fmi2SetFMUstate refused: this FMU cannot get or set its state");
}
EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    (void)s;
    return unsupported(c, "fmi2FreeFMUstate refused: this FMU cannot get or set its state");
}
EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{
    (void)s, (void)n;
    return unsupported(c, "fmi2SerializedFMUstateSize refused: this FMU cannot serialize its state");
}
EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{
    (void)s, (void)b, (void)n;
    return unsupported(c, "fmi2SerializeFMUstate refused: this FMU cannot serialize its state");
}
EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{
    (void)s, (void)b, (void)n;
    return unsupported(c, "fmi2DeSerializeFMUstate refused: this FMU cannot serialize its state");
}
EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference k[], size_t nk, const fmi2Real dk[],
                                               fmi2Real du[])
{
    (void)u, (void)nu, (void)k, (void)nk, (void)dk, (void)du;
    return unsupported(c, "fmi2GetDirectionalDerivative refused: not provided by this FMU");
}
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                              const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr, (void)n, (void)order, (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives refused: this FMU does not interpolate its inputs");
}
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                               const fmi2Integer order[], fmi2Real value[])
{
    (void)vr, (void)n, (void)order, (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives refused: not provided by this FMU");
}
EXPORT fmi2Status fmi2CancelStep(fmi2Component c)
{
    return unsupported(c, "fmi2CancelStep refused: fmi2DoStep never returns fmi2Pending");
}
EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s, (void)value;
    return unsupported(c, "fmi2GetStatus refused: fmi2DoStep never returns fmi2Pending");
}
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind s, fmi2Real *value)
{
    BEGIN("fmi2GetRealStatus")
    if (s != fmi2LastSuccessfulTime || value == NULL)
        return unsupported(component, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is provided");
    *value = c->last_successful_time;
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s, (void)value;
    return unsupported(c, "fmi2GetIntegerStatus: no integer status is provided");
}
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component component, const fmi2StatusKind s, fmi2Boolean *value)
{
    BEGIN("fmi2GetBooleanStatus")
    if (s != fmi2Terminated || value == NULL)
        return unsupported(component, "fmi2GetBooleanStatus: only fmi2Terminated is provided");
    *value = 0;                      /* this FMU never asks to end the simulation */
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s, (void)value;
    return unsupported(c, "fmi2GetStringStatus: no string status is provided");
}
