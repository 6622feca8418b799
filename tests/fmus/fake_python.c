/*
 * A fake CPython DLL, for checking from the outside how the FMUs' Windows binary
 * (components/fmu/native/fmu_binary.c) looks for a Python: no real Windows CPython can be had
 * where the tests run, so this stands in for one. Put where the binary looks (a folder of
 * the PATH, a PEP 514 registry InstallPath, TESTBED_PYTHON) under the name python3N.dll, it
 * shows which of those places the binary really walks and what it does with what it loads.
 *
 * It exports every function of the Python C API that the binary binds as required (bind_api
 * in fmu_binary.c), so that the binary takes it for a CPython library, and Py_GetVersion
 * returns FAKE_VERSION, given when it is compiled. With a version older than 3.9 the binary
 * must load the DLL, bind it, read the version and refuse it, saying so, without starting the
 * "interpreter": of all these functions only Py_GetVersion may be called. Every other one
 * therefore writes "fake python: NAME called" to the standard error (with the kernel's
 * WriteFile, so that no C runtime is shared with the host) before it returns 0 or NULL, and a
 * test can tell a binary that went further than it should from one that did not.
 *
 * With FAKE_INCOMPLETE defined, Py_IsInitialized is left out: the DLL is then not a CPython
 * library, which the binary must notice when it binds the API and say which function is missing.
 *
 * Built with (the tests do it):
 *     zig cc -target x86_64-windows-gnu -shared -O2 -DFAKE_VERSION="\"3.8.18 (fake)\""
 *         -o python311.dll fake_python.c
 */

#define WIN32_LEAN_AND_MEAN
#include <windows.h>
#include <stddef.h>
#include <string.h>

#ifndef FAKE_VERSION
#error "define FAKE_VERSION, the version Py_GetVersion returns: -DFAKE_VERSION=\"\\\"3.8.18 (fake)\\\"\""
#endif

#define EXPORT __declspec(dllexport)

typedef void PyObject;
typedef long long Py_ssize_t;

/* Say on the standard error that ``name`` was called, which no test expects. */
static void called(const char *name)
{
    HANDLE err = GetStdHandle(STD_ERROR_HANDLE);
    DWORD written;
    if (err == NULL || err == INVALID_HANDLE_VALUE)
        return;
    WriteFile(err, "fake python: ", 13, &written, NULL);
    WriteFile(err, name, (DWORD)strlen(name), &written, NULL);
    WriteFile(err, " called\r\n", 9, &written, NULL);
}

/* What the binary reads first, and the only function it may call on a Python older than 3.9. */
EXPORT const char *Py_GetVersion(void) { return FAKE_VERSION; }

#ifndef FAKE_INCOMPLETE
EXPORT int Py_IsInitialized(void) { called("Py_IsInitialized"); return 0; }
#endif

/* Starting the interpreter and taking its lock. */
EXPORT void Py_InitializeEx(int initsigs) { (void)initsigs; called("Py_InitializeEx"); }
EXPORT void *PyEval_SaveThread(void) { called("PyEval_SaveThread"); return NULL; }
EXPORT int PyGILState_Ensure(void) { called("PyGILState_Ensure"); return 0; }
EXPORT void PyGILState_Release(int state) { (void)state; called("PyGILState_Release"); }

/* Modules, attributes and calls. */
EXPORT PyObject *PyImport_ImportModule(const char *name) { (void)name; called("PyImport_ImportModule"); return NULL; }
EXPORT PyObject *PyObject_GetAttrString(PyObject *o, const char *name)
{
    (void)o, (void)name;
    called("PyObject_GetAttrString");
    return NULL;
}
EXPORT PyObject *PyObject_CallObject(PyObject *callable, PyObject *args)
{
    (void)callable, (void)args;
    called("PyObject_CallObject");
    return NULL;
}
EXPORT PyObject *PyObject_CallFunctionObjArgs(PyObject *callable, ...)
{
    (void)callable;
    called("PyObject_CallFunctionObjArgs");
    return NULL;
}
EXPORT int PyObject_IsTrue(PyObject *o) { (void)o; called("PyObject_IsTrue"); return 0; }

/* Dictionaries and tuples. */
EXPORT PyObject *PyDict_New(void) { called("PyDict_New"); return NULL; }
EXPORT PyObject *PyDict_GetItemString(PyObject *d, const char *key)
{
    (void)d, (void)key;
    called("PyDict_GetItemString");
    return NULL;
}
EXPORT int PyDict_SetItemString(PyObject *d, const char *key, PyObject *v)
{
    (void)d, (void)key, (void)v;
    called("PyDict_SetItemString");
    return 0;
}
EXPORT PyObject *PyTuple_New(Py_ssize_t n) { (void)n; called("PyTuple_New"); return NULL; }
EXPORT int PyTuple_SetItem(PyObject *t, Py_ssize_t i, PyObject *v)
{
    (void)t, (void)i, (void)v;
    called("PyTuple_SetItem");
    return 0;
}
EXPORT PyObject *PyTuple_GetItem(PyObject *t, Py_ssize_t i)
{
    (void)t, (void)i;
    called("PyTuple_GetItem");
    return NULL;
}
EXPORT Py_ssize_t PyTuple_Size(PyObject *t) { (void)t; called("PyTuple_Size"); return 0; }

/* Numbers and strings. */
EXPORT PyObject *PyFloat_FromDouble(double v) { (void)v; called("PyFloat_FromDouble"); return NULL; }
EXPORT double PyFloat_AsDouble(PyObject *o) { (void)o; called("PyFloat_AsDouble"); return 0.0; }
EXPORT PyObject *PyLong_FromLong(long v) { (void)v; called("PyLong_FromLong"); return NULL; }
EXPORT PyObject *PyLong_FromUnsignedLong(unsigned long v) { (void)v; called("PyLong_FromUnsignedLong"); return NULL; }
EXPORT long PyLong_AsLong(PyObject *o) { (void)o; called("PyLong_AsLong"); return 0; }
EXPORT PyObject *PyUnicode_FromString(const char *s) { (void)s; called("PyUnicode_FromString"); return NULL; }
EXPORT PyObject *PyUnicode_DecodeFSDefault(const char *s) { (void)s; called("PyUnicode_DecodeFSDefault"); return NULL; }
EXPORT const char *PyUnicode_AsUTF8(PyObject *o) { (void)o; called("PyUnicode_AsUTF8"); return NULL; }

/* References and errors. */
EXPORT void Py_DecRef(PyObject *o) { (void)o; called("Py_DecRef"); }
EXPORT void Py_IncRef(PyObject *o) { (void)o; called("Py_IncRef"); }
EXPORT PyObject *PyErr_Occurred(void) { called("PyErr_Occurred"); return NULL; }
EXPORT void PyErr_Clear(void) { called("PyErr_Clear"); }
