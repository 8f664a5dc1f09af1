/* The Linux binary of every pmexo FMU: a loader in front of pythonfmu's library.
 *
 * pythonfmu's library (shipped beside this one as libpythonfmu-export.so) leaves
 * libpython's symbols unresolved: it loads only into a process that already holds
 * libpython with global symbols, as Python hosts (fmpy, libcosimpy) do. A C host
 * (a simulation tool, a test bench) that dlopens the FMU gets "undefined symbol".
 *
 * This loader exports the FMI 2.0 functions. At the first fmi2Instantiate it
 *   1. uses the Python already in the process if there is one, or else loads the
 *      shared libpython of the version the FMU was built for, with global symbols,
 *      trying in order: $PYTHONHOME/lib, the interpreter the FMU was built with,
 *      each python3.X on PATH, and the dynamic linker's own search;
 *   2. tells that interpreter where its home is (the prefix holding lib/python3.X/os.py
 *      above the library found), unless PYTHONHOME is set or Python already runs;
 *   3. loads pythonfmu's library beside this file and forwards every call to it.
 * When no suitable Python is found, fmi2Instantiate logs what it tried through the
 * host's logger and returns NULL.
 *
 * Built by `pmexo build` with the machine's C compiler:
 *   cc -shared -fPIC -O2 -fvisibility=hidden -DPMEXO_PY_VERSION='"3.11"'
 *      -DPMEXO_LIBPYTHON='"/prefix/lib/libpython3.11.so.1.0"' loader.c -ldl -lpthread
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#include <wchar.h>

#ifndef PMEXO_PY_VERSION
#error "define PMEXO_PY_VERSION, e.g. -DPMEXO_PY_VERSION='\"3.11\"'"
#endif
#ifndef PMEXO_LIBPYTHON
#define PMEXO_LIBPYTHON ""
#endif
#define REAL_LIBRARY "libpythonfmu-export.so"
#define SONAME "libpython" PMEXO_PY_VERSION ".so.1.0"

#define EXPORT __attribute__((visibility("default")))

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
typedef int fmi2Status; /* fmi2OK .. fmi2Pending */
typedef int fmi2Type;
typedef int fmi2StatusKind;
typedef struct {
    void (*logger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

enum { fmi2Error = 3 };

static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;
static void *real_library;
extern int __cxa_atexit(void (*)(void *), void *, void *);
static char python_home[PATH_MAX];

/* -- the forwarded functions: a pointer each, resolved once the real library is loaded -- */
#define FMI2_FUNCTIONS(X)                                                                              \
    X(fmi2Status, fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]), \
      (c, on, n, cat))                                                                                 \
    X(fmi2Status, fmi2SetupExperiment,                                                                 \
      (fmi2Component c, fmi2Boolean tol_def, fmi2Real tol, fmi2Real start, fmi2Boolean stop_def, fmi2Real stop), \
      (c, tol_def, tol, start, stop_def, stop))                                                        \
    X(fmi2Status, fmi2EnterInitializationMode, (fmi2Component c), (c))                                \
    X(fmi2Status, fmi2ExitInitializationMode, (fmi2Component c), (c))                                 \
    X(fmi2Status, fmi2Terminate, (fmi2Component c), (c))                                              \
    X(fmi2Status, fmi2Reset, (fmi2Component c), (c))                                                  \
    X(fmi2Status, fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]), (c, vr, n, v)) \
    X(fmi2Status, fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]), \
      (c, vr, n, v))                                                                                   \
    X(fmi2Status, fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]), \
      (c, vr, n, v))                                                                                   \
    X(fmi2Status, fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), \
      (c, vr, n, v))                                                                                   \
    X(fmi2Status, fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]), \
      (c, vr, n, v))                                                                                   \
    X(fmi2Status, fmi2SetInteger,                                                                      \
      (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]), (c, vr, n, v)) \
    X(fmi2Status, fmi2SetBoolean,                                                                      \
      (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]), (c, vr, n, v)) \
    X(fmi2Status, fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]), \
      (c, vr, n, v))                                                                                   \
    X(fmi2Status, fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))                        \
    X(fmi2Status, fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), (c, s))                         \
    X(fmi2Status, fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))                       \
    X(fmi2Status, fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t *n), (c, s, n)) \
    X(fmi2Status, fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n), (c, s, b, n)) \
    X(fmi2Status, fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s), \
      (c, b, n, s))                                                                                    \
    X(fmi2Status, fmi2GetDirectionalDerivative,                                                        \
      (fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[], size_t nz, \
       const fmi2Real dz[], fmi2Real du[]),                                                            \
      (c, u, nu, z, nz, dz, du))                                                                       \
    X(fmi2Status, fmi2SetRealInputDerivatives,                                                         \
      (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[]), \
      (c, vr, n, o, v))                                                                                \
    X(fmi2Status, fmi2GetRealOutputDerivatives,                                                        \
      (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[]), \
      (c, vr, n, o, v))                                                                                \
    X(fmi2Status, fmi2DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean discard), (c, t, h, discard)) \
    X(fmi2Status, fmi2CancelStep, (fmi2Component c), (c))                                             \
    X(fmi2Status, fmi2GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status *v), (c, k, v)) \
    X(fmi2Status, fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Real *v), (c, k, v)) \
    X(fmi2Status, fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer *v), (c, k, v)) \
    X(fmi2Status, fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v), (c, k, v)) \
    X(fmi2Status, fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String *v), (c, k, v))

#define DECLARE(ret, name, params, args) typedef ret(*name##_fn) params; static name##_fn real_##name;
FMI2_FUNCTIONS(DECLARE)

typedef fmi2Component (*fmi2Instantiate_fn)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                           const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef void (*fmi2FreeInstance_fn)(fmi2Component);
static fmi2Instantiate_fn real_fmi2Instantiate;
static fmi2FreeInstance_fn real_fmi2FreeInstance;

/* Calls before a successful fmi2Instantiate have no instance to act on: fmi2Error. */
#define FORWARD(ret, name, params, args) \
    EXPORT ret name params { return real_##name ? real_##name args : fmi2Error; }
FMI2_FUNCTIONS(FORWARD)

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

/* -- finding Python ------------------------------------------------------------------ */

static void append(char *buf, size_t size, const char *fmt, ...) {
    size_t len = strlen(buf);
    if (len + 1 >= size) return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf + len, size - len, fmt, ap);
    va_end(ap);
}

static int is_file(const char *path) {
    struct stat st;
    return stat(path, &st) == 0 && S_ISREG(st.st_mode);
}

/* The prefix above `library` that holds lib/python3.X/os.py, or "" when there is none. */
static void home_of(const char *library, char *home, size_t size) {
    char dir[PATH_MAX], probe[PATH_MAX + 64];
    home[0] = '\0';
    if (!realpath(library, dir)) return;
    for (int up = 0; up < 4; up++) {
        char *slash = strrchr(dir, '/');
        if (!slash || slash == dir) return;
        *slash = '\0';
        snprintf(probe, sizeof probe, "%s/lib/python%s/os.py", dir, PMEXO_PY_VERSION);
        if (is_file(probe)) {
            snprintf(home, size, "%s", dir);
            return;
        }
    }
}

static void *try_open(const char *path, char *tried, size_t size) {
    void *h = dlopen(path, RTLD_NOW | RTLD_GLOBAL);
    if (!h) {
        const char *e = dlerror();
        append(tried, size, "\n  %s: %s", path, e ? e : "not loadable");
    }
    return h;
}

/* Load libpython with global symbols; 0 on success, else `why` says what was tried. */
static int load_python(char *why, size_t size) {
    char tried[4096] = "", path[PATH_MAX + 64];
    void *h = NULL;

    /* A Python already in the process (a Python host such as fmpy): pythonfmu's
     * library runs on any Python 3 it finds there. */
    const char *(*get_version)(void) = (const char *(*)(void))dlsym(RTLD_DEFAULT, "Py_GetVersion");
    if (get_version) {
        const char *v = get_version();
        if (v[0] == '3' && v[1] == '.') return 0;
        snprintf(why, size, "this process runs Python %.20s; the FMU needs Python 3", v);
        return -1;
    }

    const char *env_home = getenv("PYTHONHOME");
    if (env_home && *env_home) {
        snprintf(path, sizeof path, "%s/lib/%s", env_home, SONAME);
        h = try_open(path, tried, sizeof tried);
    }
    if (!h && PMEXO_LIBPYTHON[0])
        h = try_open(PMEXO_LIBPYTHON, tried, sizeof tried);
    if (!h) {
        const char *p = getenv("PATH");
        char *copy = p ? strdup(p) : NULL, *save = NULL;
        for (char *d = copy ? strtok_r(copy, ":", &save) : NULL; d && !h; d = strtok_r(NULL, ":", &save)) {
            char exe[PATH_MAX + 32], real[PATH_MAX];
            snprintf(exe, sizeof exe, "%s/python%s", d, PMEXO_PY_VERSION);
            if (!is_file(exe) || !realpath(exe, real)) continue;
            char *slash = strrchr(real, '/');
            if (slash) *slash = '\0'; /* .../bin */
            slash = strrchr(real, '/');
            if (slash) *slash = '\0'; /* the prefix */
            snprintf(path, sizeof path, "%s/lib/%s", real, SONAME);
            if (is_file(path)) h = try_open(path, tried, sizeof tried);
        }
        free(copy);
    }
    if (!h) h = try_open(SONAME, tried, sizeof tried); /* LD_LIBRARY_PATH, ld.so.cache, /lib, /usr/lib */
    if (!h) {
        snprintf(why, size,
                 "no Python %s found: this FMU runs on the Python %s shared library (%s) and found none. Tried:%s\n"
                 "Install Python %s with its shared library (e.g. the libpython%s package), "
                 "or set PYTHONHOME to its prefix.",
                 PMEXO_PY_VERSION, PMEXO_PY_VERSION, SONAME, tried, PMEXO_PY_VERSION, PMEXO_PY_VERSION);
        return -1;
    }

    if (!(env_home && *env_home)) {
        Dl_info info;
        void *sym = dlsym(h, "Py_Initialize");
        if (sym && dladdr(sym, &info) && info.dli_fname) home_of(info.dli_fname, python_home, sizeof python_home);
        if (python_home[0]) {
            wchar_t *(*decode)(const char *, size_t *) = (wchar_t *(*)(const char *, size_t *))dlsym(h, "Py_DecodeLocale");
            void (*set_home)(const wchar_t *) = (void (*)(const wchar_t *))dlsym(h, "Py_SetPythonHome");
            wchar_t *w = decode ? decode(python_home, NULL) : NULL;
            if (w && set_home) set_home(w); /* kept: Python reads it at initialization */
        }
    }
    return 0;
}

static int load_real(char *why, size_t size) {
    if (real_library) return 0;
    if (load_python(why, size)) return -1;
    Dl_info self;
    char path[PATH_MAX + 64];
    if (!dladdr((void *)&load_real, &self) || !self.dli_fname) {
        snprintf(why, size, "cannot locate the FMU's own library to find %s beside it", REAL_LIBRARY);
        return -1;
    }
    snprintf(path, sizeof path, "%s", self.dli_fname);
    char *slash = strrchr(path, '/');
    if (slash) slash[1] = '\0'; else path[0] = '\0';
    append(path, sizeof path, "%s", REAL_LIBRARY);
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        const char *e = dlerror();
        snprintf(why, size, "cannot load pythonfmu's library %s: %s", path, e ? e : "unknown error");
        return -1;
    }
#define RESOLVE(ret, name, params, args) real_##name = (name##_fn)dlsym(h, #name);
    FMI2_FUNCTIONS(RESOLVE)
    real_fmi2Instantiate = (fmi2Instantiate_fn)dlsym(h, "fmi2Instantiate");
    real_fmi2FreeInstance = (fmi2FreeInstance_fn)dlsym(h, "fmi2FreeInstance");
    if (!real_fmi2Instantiate || !real_fmi2FreeInstance || !real_fmi2DoStep) {
        snprintf(why, size, "%s does not export the FMI 2.0 functions", path);
        return -1;
    }
    /* pythonfmu 0.7.0 ends its interpreter state in a library destructor that runs at
     * exit after the C++ static destructors have already freed that state (a use after
     * free that corrupts the heap at exit, now and then). Ending it from an exit handler
     * registered after the library's static constructors runs first and leaves the
     * destructor nothing to do. The handler is pythonfmu's own function, registered for
     * the process (not for this loader, which a host may unload first): the library it
     * lives in is never unloaded, and the interpreter still ends at exit, as before. */
    void (*finalize)(void) = (void (*)(void))dlsym(h, "finalizePythonInterpreter");
    if (finalize) __cxa_atexit((void (*)(void *))finalize, NULL, NULL);
    real_library = h;
    return 0;
}

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type type, fmi2String guid,
                                     fmi2String resources, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn) {
    char why[6144] = "";
    pthread_mutex_lock(&load_lock);
    int failed = load_real(why, sizeof why);
    pthread_mutex_unlock(&load_lock);
    if (failed) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName ? instanceName : "", fmi2Error,
                              "logStatusError", "%s", why);
        else
            fprintf(stderr, "%s: %s\n", instanceName ? instanceName : "FMU", why);
        return NULL;
    }
    return real_fmi2Instantiate(instanceName, type, guid, resources, functions, visible, loggingOn);
}

EXPORT void fmi2FreeInstance(fmi2Component c) {
    if (real_fmi2FreeInstance && c) real_fmi2FreeInstance(c);
}

/* pythonfmu's library stays loaded once loaded (it has unique C++ symbols, which glibc
 * never unloads), so unloading this loader leaves it in place for the next load. */
