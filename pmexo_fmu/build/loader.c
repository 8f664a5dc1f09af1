/* The Linux binary of every pmexo FMU: a loader in front of pythonfmu's library.
 *
 * pythonfmu's library (shipped beside this one as libpythonfmu-export.so) leaves
 * libpython's symbols unresolved: it loads only into a process that already holds
 * libpython with global symbols, as Python hosts (fmpy, libcosimpy) do. A C host
 * (a simulation tool, a test bench) that dlopens the FMU gets "undefined symbol".
 *
 * This loader exports the FMI 2.0 functions. Each fmi2Instantiate first checks what it is
 * given: a co-simulation fmuType, fmuResourceLocation as a file URI (percent-decoded; a
 * folder pythonfmu's library would mangle is handed to it as /proc/self/fd/N), and the GUID
 * the build wrote into resources/pmexo_build.json; anything else is refused with NULL and a logged
 * message (docs/using-fmus.md). At the first fmi2Instantiate it
 *   1. uses the Python already in the process if there is one (refusing, with a
 *      message, a version outside PMEXO_PY_MIN..PMEXO_PY_MAX), or else loads a shared
 *      libpython with global symbols: the version the FMU was built with, else each other
 *      supported version, newest first; for each version trying in order $PYTHONHOME/lib,
 *      the interpreter the FMU was built with (for its version), each python3.X on PATH,
 *      and the dynamic linker's own search;
 *   2. says through the host's logger which Python it took (a warning when it is not
 *      the build's version; otherwise a message when logging is on);
 *   3. tells that interpreter where its home is (the prefix holding lib/python3.X/os.py
 *      above the library found), unless PYTHONHOME is set or Python already runs;
 *   4. loads pythonfmu's library beside this file and forwards every call to it,
 *      except the three a co-simulation makes at every step (below).
 * When no suitable Python is found, fmi2Instantiate logs what it tried through the
 * host's logger and returns NULL.
 *
 * The step calls. pythonfmu's library turns each FMI call into a Python method call
 * through generic machinery (a format string parsed per value, the method looked up by
 * name, three strings made to look for log messages), which costs more than the model
 * code of a stage. A pmexo slave hands itself to this loader while it is constructed
 * (pmexo_fmi_register, called from Python while fmi2Instantiate or fmi2Reset runs), and
 * fmi2SetReal, fmi2GetReal and fmi2DoStep then call its set_real, get_real and do_step
 * directly, with the same arguments pythonfmu passes them and the same statuses:
 * fmi2OK, fmi2Discard when do_step returns False, fmi2Fatal when a method raises.
 * Messages the slave queued are handed to pythonfmu's library, which reports them as
 * it reports its own (a call of fmi2GetReal with no references drains its queue). The
 * loader keeps the last successful time and the terminate flag that fmi2DoStep sets and
 * answers fmi2GetRealStatus and fmi2GetBooleanStatus for them, as pythonfmu does (and
 * clears them at fmi2Reset, which pythonfmu does not). An
 * instance that did not register (a slave of another class) takes pythonfmu's path for
 * every call. The loader hands the host its own instance record, which holds
 * pythonfmu's instance.
 *
 * Misuse. A pmexo slave that detects a misused call (an output set, an unknown value
 * reference, a call out of the FMI state machine) calls pmexo_fmi_status during that call,
 * and the call returns fmi2Error (pythonfmu's library answers fmi2OK or fmi2Fatal only). The
 * functions of capabilities the model description does not claim return fmi2Error.
 *
 * Threads. The libraries and Python's functions are looked up once, under a lock; what a
 * call passes between the loader and a slave is thread-local. One instance is called from
 * one thread at a time, as FMI requires; different instances from any threads.
 *
 * Built by `pmexo build` with the machine's C compiler:
 *   cc -shared -fPIC -O2 -fvisibility=hidden -DPMEXO_PY_VERSION='"3.11"' -DPMEXO_PY_MIN=8
 *      -DPMEXO_PY_MAX=13 -DPMEXO_LIBPYTHON='"/prefix/lib/libpython3.11.so.1.0"' loader.c -ldl -lpthread
 */
#define _GNU_SOURCE
#include <ctype.h>
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <pthread.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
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
#ifndef PMEXO_PY_MIN
#error "define PMEXO_PY_MIN and PMEXO_PY_MAX, the supported minor versions of Python 3, e.g. -DPMEXO_PY_MIN=8"
#endif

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

enum { fmi2OK = 0, fmi2Warning = 1, fmi2Discard = 2, fmi2Fatal = 4 };
enum { fmi2LastSuccessfulTime = 2, fmi2Terminated = 3 };

/* -- the part of Python's C API the step calls use: functions (no macros, no struct
 * layouts), found in the process once Python runs, so that one loader serves any
 * Python 3 a host brings -- */
typedef struct _object PyObject;
static struct {
    int (*IsInitialized)(void);
    int (*GILState_Ensure)(void);
    void (*GILState_Release)(int);
    PyObject *(*List_New)(ptrdiff_t);
    int (*List_SetItem)(PyObject *, ptrdiff_t, PyObject *);
    PyObject *(*List_GetItem)(PyObject *, ptrdiff_t);
    ptrdiff_t (*List_Size)(PyObject *);
    PyObject *(*Long_FromUnsignedLong)(unsigned long);
    PyObject *(*Float_FromDouble)(double);
    double (*Float_AsDouble)(PyObject *);
    PyObject *(*CallFunctionObjArgs)(PyObject *, ...);
    PyObject *(*CallMethod)(PyObject *, const char *, const char *, ...);
    PyObject *(*GetAttrString)(PyObject *, const char *);
    int (*IsTrue)(PyObject *);
    PyObject *(*Err_Occurred)(void);
    void (*Err_Fetch)(PyObject **, PyObject **, PyObject **);
    PyObject *(*Repr)(PyObject *);
    const char *(*Unicode_AsUTF8)(PyObject *);
    void (*IncRef)(PyObject *);
    void (*DecRef)(PyObject *);
} py;
static int py_state; /* 0: not looked up yet, 1: found, -1: missing */

static int find_python_api(void) {
    if (py_state) return py_state > 0;
#define FIND(field, symbol) if (!(*(void **)&py.field = dlsym(RTLD_DEFAULT, symbol))) { py_state = -1; return 0; }
    FIND(IsInitialized, "Py_IsInitialized") FIND(GILState_Ensure, "PyGILState_Ensure")
    FIND(GILState_Release, "PyGILState_Release") FIND(List_New, "PyList_New") FIND(List_SetItem, "PyList_SetItem")
    FIND(List_GetItem, "PyList_GetItem") FIND(List_Size, "PyList_Size")
    FIND(Long_FromUnsignedLong, "PyLong_FromUnsignedLong") FIND(Float_FromDouble, "PyFloat_FromDouble")
    FIND(Float_AsDouble, "PyFloat_AsDouble") FIND(CallFunctionObjArgs, "PyObject_CallFunctionObjArgs")
    FIND(CallMethod, "PyObject_CallMethod") FIND(GetAttrString, "PyObject_GetAttrString")
    FIND(IsTrue, "PyObject_IsTrue") FIND(Err_Occurred, "PyErr_Occurred") FIND(Err_Fetch, "PyErr_Fetch")
    FIND(Repr, "PyObject_Repr") FIND(Unicode_AsUTF8, "PyUnicode_AsUTF8") FIND(IncRef, "Py_IncRef")
    FIND(DecRef, "Py_DecRef")
#undef FIND
    py_state = 1;
    return 1;
}

/* The host's handle on an instance. */
typedef struct {
    fmi2Component real;                  /* pythonfmu's instance */
    PyObject *slave, *set_real, *get_real, *do_step, *log_queue; /* NULL: pythonfmu's path */
    const fmi2CallbackFunctions *functions;
    char *name;
    int logging;
    double last_successful_time;
    int terminated;
    int direct_allowed;                  /* PMEXO_FAST_PATHS keeps the direct step calls */
    int resources_fd;                    /* the resources folder held open for pythonfmu, or -1 */
    void *next_live;                     /* the registry of live instances (below) */
} Instance;

#define REAL(c) (((Instance *)(c))->real)

/* -- the live instances: a call on an instance fmi2FreeInstance has freed (or a second
 * fmi2FreeInstance) is an error message through that instance's logger, never a crash. The
 * registry is searched before a handle is used, so a freed one is never read; the last
 * N_FREED freed handles keep their logger and name for the message. -- */
static pthread_mutex_t live_lock = PTHREAD_MUTEX_INITIALIZER;
static Instance *live_head;
#define N_FREED 32
static struct {
    const void *handle;
    const void *functions;
    char name[64];
} freed_handles[N_FREED];
static int next_freed;

static int is_live(const void *c) {
    int found = 0;
    if (!c) return 0;
    pthread_mutex_lock(&live_lock);
    for (Instance *p = live_head; p && !found; p = p->next_live) found = p == c;
    pthread_mutex_unlock(&live_lock);
    return found;
}

static void register_live(Instance *in) {
    pthread_mutex_lock(&live_lock);
    for (int i = 0; i < N_FREED; i++) /* the allocator gave a freed handle's memory to this one */
        if (freed_handles[i].handle == in) freed_handles[i].handle = NULL;
    in->next_live = live_head;
    live_head = in;
    pthread_mutex_unlock(&live_lock);
}

static void unregister_live(Instance *in) {
    pthread_mutex_lock(&live_lock);
    for (Instance **p = &live_head; *p; p = (Instance **)&(*p)->next_live)
        if (*p == in) {
            *p = in->next_live;
            break;
        }
    freed_handles[next_freed].handle = in;
    freed_handles[next_freed].functions = in->functions;
    snprintf(freed_handles[next_freed].name, sizeof freed_handles[next_freed].name, "%s", in->name ? in->name : "");
    next_freed = (next_freed + 1) % N_FREED;
    pthread_mutex_unlock(&live_lock);
}

static void log_error(const fmi2CallbackFunctions *functions, const char *name, const char *fmt, ...);

/* The handle `c` of `function`'s call if it is a live instance; else NULL, with a message
 * when it is one fmi2FreeInstance freed. */
static Instance *live(fmi2Component c, const char *function) {
    const fmi2CallbackFunctions *functions = NULL;
    char name[64] = "";
    int known = 0;
    if (is_live(c)) return (Instance *)c;
    if (!c) return NULL;
    pthread_mutex_lock(&live_lock);
    for (int i = 0; i < N_FREED && !known; i++)
        if (freed_handles[i].handle == c) {
            known = 1;
            functions = freed_handles[i].functions;
            snprintf(name, sizeof name, "%s", freed_handles[i].name);
        }
    pthread_mutex_unlock(&live_lock);
    if (known)
        log_error(functions, name, "%s on an instance that fmi2FreeInstance has freed (call ignored)", function);
    return NULL;
}

/* Set by pmexo_fmi_register while this thread instantiates or resets an instance. */
static __thread int registering, registrations;
static __thread PyObject *registered;

/* The status a slave asked for during the current call on this thread (pmexo_fmi_status):
 * a misuse the slave detects (an output set, an unknown value reference, a call out of
 * the FMI state machine) is fmi2Error from the call itself. pythonfmu's library can only
 * answer fmi2OK or, on an exception, fmi2Fatal. */
static __thread int call_status;

/* Called from Python by a pmexo slave (through ctypes, with the GIL held) during an FMI
 * call: that call returns at least `status`. */
EXPORT void pmexo_fmi_status(int status) {
    if (status > call_status) call_status = status;
}

static fmi2Status at_least(fmi2Status status) {
    int asked = call_status;
    call_status = 0;
    return status < asked ? asked : status;
}

/* -- the forwarded functions: a pointer each, resolved once the real library is loaded -- */
#define FMI2_PLAIN_FUNCTIONS(X)                                                                                    \
    X(fmi2Status, fmi2SetupExperiment,                                                                             \
      (fmi2Component c, fmi2Boolean tol_def, fmi2Real tol, fmi2Real start, fmi2Boolean stop_def, fmi2Real stop),   \
      (c, tol_def, tol, start, stop_def, stop))                                                                    \
    X(fmi2Status, fmi2EnterInitializationMode, (fmi2Component c), (c))                                             \
    X(fmi2Status, fmi2ExitInitializationMode, (fmi2Component c), (c))                                              \
    X(fmi2Status, fmi2Terminate, (fmi2Component c), (c))                                                           \
    X(fmi2Status, fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]),     \
      (c, vr, n, v))                                                                                               \
    X(fmi2Status, fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]),     \
      (c, vr, n, v))                                                                                               \
    X(fmi2Status, fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]),       \
      (c, vr, n, v))                                                                                               \
    X(fmi2Status, fmi2SetInteger,                                                                                  \
      (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]), (c, vr, n, v))            \
    X(fmi2Status, fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]), \
      (c, vr, n, v))                                                                                               \
    X(fmi2Status, fmi2GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status *v), (c, k, v))              \
    X(fmi2Status, fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer *v), (c, k, v))      \
    X(fmi2Status, fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String *v), (c, k, v))

/* The functions of capabilities the model description does not claim (canGetAndSetFMUstate,
 * canSerializeFMUstate, providesDirectionalDerivative, canInterpolateInputs,
 * maxOutputDerivativeOrder, canRunAsynchronuously are all false or 0): refused with fmi2Error
 * and a message, never passed to pythonfmu. */
#define FMI2_UNCLAIMED_FUNCTIONS(X)                                                                                \
    X(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *s), "canGetAndSetFMUstate")                                 \
    X(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), "canGetAndSetFMUstate")                                  \
    X(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *s), "canGetAndSetFMUstate")                                \
    X(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t *n), "canSerializeFMUstate")            \
    X(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n), "canSerializeFMUstate")    \
    X(fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s),                   \
      "canSerializeFMUstate")                                                                                      \
    X(fmi2GetDirectionalDerivative,                                                                                \
      (fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[], size_t nz,          \
       const fmi2Real dz[], fmi2Real du[]), "providesDirectionalDerivative")                                       \
    X(fmi2SetRealInputDerivatives,                                                                                 \
      (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[]),       \
      "canInterpolateInputs")                                                                                      \
    X(fmi2GetRealOutputDerivatives,                                                                                \
      (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[]),             \
      "maxOutputDerivativeOrder")                                                                                  \
    X(fmi2CancelStep, (fmi2Component c), "canRunAsynchronuously")

/* The functions the loader takes part in (below). */
#define FMI2_OWN_FUNCTIONS(X)                                                                                     \
    X(fmi2Status, fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]),       \
      (c, on, n, cat))                                                                                            \
    X(fmi2Status, fmi2Reset, (fmi2Component c), (c))                                                              \
    X(fmi2Status, fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]),          \
      (c, vr, n, v))                                                                                              \
    X(fmi2Status, fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]),    \
      (c, vr, n, v))                                                                                              \
    X(fmi2Status, fmi2DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean discard), (c, t, h, discard)) \
    X(fmi2Status, fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Real *v), (c, k, v))           \
    X(fmi2Status, fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v), (c, k, v))  \
    X(fmi2Status, fmi2SetBoolean,                                                                                 \
      (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]), (c, vr, n, v))

#define FMI2_FUNCTIONS(X) FMI2_PLAIN_FUNCTIONS(X) FMI2_OWN_FUNCTIONS(X)

#define DECLARE(ret, name, params, args) typedef ret(*name##_fn) params; static name##_fn real_##name;
FMI2_FUNCTIONS(DECLARE)

typedef fmi2Component (*fmi2Instantiate_fn)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                           const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef void (*fmi2FreeInstance_fn)(fmi2Component);
static fmi2Instantiate_fn real_fmi2Instantiate;
static fmi2FreeInstance_fn real_fmi2FreeInstance;

/* Calls before a successful fmi2Instantiate have no instance to act on: fmi2Error.
 * Every function names its instance `c`: the forwarders pass pythonfmu's own on. */
#define FORWARD(ret, name, params, args) \
    static ret forward_##name params { \
        if (!real_##name || !live(c, #name)) return fmi2Error; \
        c = REAL(c); \
        call_status = 0; \
        return at_least(real_##name args); \
    }
FMI2_FUNCTIONS(FORWARD)
#define EXPORTED(ret, name, params, args) \
    EXPORT ret name params { return forward_##name args; }
FMI2_PLAIN_FUNCTIONS(EXPORTED)

/* fmi2SetBoolean: an fmi2Boolean is fmi2True (1) or fmi2False (0); pythonfmu's library would
 * take any other integer as true. */
EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    Instance *in = live(c, "fmi2SetBoolean");
    if (!in) return fmi2Error;
    for (size_t i = 0; i < n; i++)
        if (v[i] != 0 && v[i] != 1) {
            log_error(in->functions, in->name, "fmi2SetBoolean with value reference %u: %d is neither fmi2True (1) "
                      "nor fmi2False (0) (call ignored)", vr[i], v[i]);
            return fmi2Error;
        }
    return forward_fmi2SetBoolean(c, vr, n, v);
}

/* An error of an instance, through the host's logger (whether or not logging is on: FMI
 * reports errors to the logger always). */
static void log_error(const fmi2CallbackFunctions *functions, const char *name, const char *fmt, ...) {
    char text[2048];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    if (functions && functions->logger)
        functions->logger(functions->componentEnvironment, name ? name : "", fmi2Error, "logStatusError", "%s", text);
    else
        fprintf(stderr, "%s: %s\n", name && *name ? name : "FMU", text);
}

#define UNCLAIMED(fn, params, capability) \
    EXPORT fmi2Status fn params { \
        Instance *in = live(c, #fn); \
        if (in) \
            log_error(in->functions, in->name, \
                      #fn " is not supported: the model description has " capability " false (or 0)"); \
        return fmi2Error; \
    }
FMI2_UNCLAIMED_FUNCTIONS(UNCLAIMED)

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

/* The prefix above `library` that holds lib/python<version>/os.py, or "" when there is none. */
static void home_of(const char *library, const char *version, char *home, size_t size) {
    char dir[PATH_MAX], probe[PATH_MAX + 64];
    home[0] = '\0';
    if (!realpath(library, dir)) return;
    for (int up = 0; up < 4; up++) {
        char *slash = strrchr(dir, '/');
        if (!slash || slash == dir) return;
        *slash = '\0';
        snprintf(probe, sizeof probe, "%s/lib/python%s/os.py", dir, version);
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

/* The minor version of "3.X..." if X is in the supported range, else -1. */
static int supported_minor(const char *version) {
    if (version[0] != '3' || version[1] != '.' || version[2] < '0' || version[2] > '9') return -1;
    int minor = atoi(version + 2);
    return minor >= PMEXO_PY_MIN && minor <= PMEXO_PY_MAX ? minor : -1;
}

/* libpython of Python `version` ("3.12"): $PYTHONHOME/lib, the interpreter the FMU was
 * built with (for the build's version), each python<version> on PATH, the dynamic
 * linker's own search. */
static void *open_python(const char *version, char *tried, size_t size) {
    char soname[64], path[PATH_MAX + 64];
    void *h = NULL;
    snprintf(soname, sizeof soname, "libpython%s.so.1.0", version);
    const char *env_home = getenv("PYTHONHOME");
    if (env_home && *env_home) {
        snprintf(path, sizeof path, "%s/lib/%s", env_home, soname);
        h = try_open(path, tried, size);
    }
    if (!h && PMEXO_LIBPYTHON[0] && strcmp(version, PMEXO_PY_VERSION) == 0)
        h = try_open(PMEXO_LIBPYTHON, tried, size);
    if (!h) {
        const char *p = getenv("PATH");
        char *copy = p ? strdup(p) : NULL, *save = NULL;
        for (char *d = copy ? strtok_r(copy, ":", &save) : NULL; d && !h; d = strtok_r(NULL, ":", &save)) {
            char exe[PATH_MAX + 32], real[PATH_MAX];
            snprintf(exe, sizeof exe, "%s/python%s", d, version);
            if (!is_file(exe) || !realpath(exe, real)) continue;
            char *slash = strrchr(real, '/');
            if (slash) *slash = '\0'; /* .../bin */
            slash = strrchr(real, '/');
            if (slash) *slash = '\0'; /* the prefix */
            snprintf(path, sizeof path, "%s/lib/%s", real, soname);
            if (is_file(path)) h = try_open(path, tried, size);
        }
        free(copy);
    }
    if (!h) h = try_open(soname, tried, size); /* LD_LIBRARY_PATH, ld.so.cache, /lib, /usr/lib */
    return h;
}

/* Load libpython with global symbols; 0 on success, else `why` says what was tried. What
 * was taken, when the loader loaded a Python itself, goes into `taken` (a message for the
 * host's log) and `*other` says whether it is another version than the build's. */
static int load_python(char *why, size_t size, char *taken, size_t taken_size, int *other) {
    char tried[12288] = "", version[16] = PMEXO_PY_VERSION;
    void *h = NULL;
    *other = 0;

    /* A Python already in the process (a Python host such as fmpy): pythonfmu's
     * library runs on any supported Python 3 it finds there. */
    const char *(*get_version)(void) = (const char *(*)(void))dlsym(RTLD_DEFAULT, "Py_GetVersion");
    if (get_version) {
        const char *v = get_version();
        if (supported_minor(v) >= 0) return 0;
        snprintf(why, size, "this process runs Python %.*s; this FMU runs on Python 3.%d to 3.%d",
                 (int)(strcspn(v, " ") < 20 ? strcspn(v, " ") : 20), v, PMEXO_PY_MIN, PMEXO_PY_MAX);
        return -1;
    }

    /* The build's Python, else the other supported ones, newest first. */
    if (supported_minor(PMEXO_PY_VERSION) >= 0) h = open_python(PMEXO_PY_VERSION, tried, sizeof tried);
    for (int minor = PMEXO_PY_MAX; !h && minor >= PMEXO_PY_MIN; minor--) {
        snprintf(version, sizeof version, "3.%d", minor);
        if (strcmp(version, PMEXO_PY_VERSION) != 0) h = open_python(version, tried, sizeof tried);
    }
    if (!h) {
        snprintf(why, size,
                 "no Python 3.%d to 3.%d found: this FMU (built with Python %s) runs on a Python 3 shared library "
                 "(libpython3.X.so.1.0) and found none. Tried:%s\n"
                 "Install Python 3.%d to 3.%d with its shared library (e.g. the libpython3.X package), "
                 "or set PYTHONHOME to its prefix.",
                 PMEXO_PY_MIN, PMEXO_PY_MAX, PMEXO_PY_VERSION, tried, PMEXO_PY_MIN, PMEXO_PY_MAX);
        return -1;
    }

    Dl_info info;
    void *sym = dlsym(h, "Py_Initialize");
    const char *file = sym && dladdr(sym, &info) && info.dli_fname ? info.dli_fname : "libpython";
    *other = strcmp(version, PMEXO_PY_VERSION) != 0;
    if (*other)
        snprintf(taken, taken_size, "took Python %s (%s): Python %s, which this FMU was built with, was not found",
                 version, file, PMEXO_PY_VERSION);
    else
        snprintf(taken, taken_size, "took Python %s (%s)", version, file);
    const char *env_home = getenv("PYTHONHOME");
    if (!(env_home && *env_home)) {
        if (file[0] == '/') home_of(file, version, python_home, sizeof python_home);
        if (python_home[0]) {
            wchar_t *(*decode)(const char *, size_t *) = (wchar_t *(*)(const char *, size_t *))dlsym(h, "Py_DecodeLocale");
            void (*set_home)(const wchar_t *) = (void (*)(const wchar_t *))dlsym(h, "Py_SetPythonHome");
            wchar_t *w = decode ? decode(python_home, NULL) : NULL;
            if (w && set_home) set_home(w); /* kept: Python reads it at initialization */
        }
    }
    return 0;
}

static int load_real(char *why, size_t size, char *taken, size_t taken_size, int *other) {
    if (real_library) return 0;
    if (load_python(why, size, taken, taken_size, other)) return -1;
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
    /* Every function this loader forwards, checked now: none is found missing mid-run. */
    char missing[2048] = "";
#define CHECK(ret, name, params, args) if (!real_##name) append(missing, sizeof missing, " " #name);
    FMI2_FUNCTIONS(CHECK)
#undef CHECK
    if (!real_fmi2Instantiate) append(missing, sizeof missing, " fmi2Instantiate");
    if (!real_fmi2FreeInstance) append(missing, sizeof missing, " fmi2FreeInstance");
    if (missing[0]) {
        snprintf(why, size, "%s does not export the FMI 2.0 functions this FMU forwards to it; missing:%s", path,
                 missing);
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
    find_python_api(); /* once, under the load lock: py and py_state are only read after this */
    real_library = h;
    return 0;
}

/* -- the slave's own methods for the step calls ------------------------------------- */

/* The switch (docs/using-fmus.md): PMEXO_FAST_PATHS unset, empty, "all" or "1" keeps every
 * fast path, "none" or "0" none, else it is a comma-separated list of those to keep among
 * exchange, loader and master (pmexo_fmu/components/shared/exchange.py reads it the same way). 1 when
 * it keeps this loader's direct step calls, 0 when it does not, -1 (with `why`) when it
 * names something that is not a fast path. */
static int direct_calls_allowed(char *why, size_t size) {
    const char *value = getenv("PMEXO_FAST_PATHS");
    char words[8][16];
    int n = 0, loader = 0;
    for (const char *p = value ? value : ""; *p;) {
        size_t len = strcspn(p, ",");
        const char *a = p, *b = p + len;
        while (a < b && (*a == ' ' || *a == '\t')) a++;
        while (b > a && (b[-1] == ' ' || b[-1] == '\t')) b--;
        if (b > a) {
            if (n == 8 || b - a >= 16) {
                snprintf(why, size, "PMEXO_FAST_PATHS='%s': '%.*s' is not a fast path; give 'all', 'none' or a "
                         "comma-separated list of exchange, loader, master", value, (int)(b - a), a);
                return -1;
            }
            memcpy(words[n], a, (size_t)(b - a));
            words[n++][b - a] = '\0';
        }
        p += len + (p[len] == ',');
    }
    if (n == 0 || (n == 1 && (!strcmp(words[0], "all") || !strcmp(words[0], "1")))) return 1;
    if (n == 1 && (!strcmp(words[0], "none") || !strcmp(words[0], "0"))) return 0;
    for (int i = 0; i < n; i++) {
        if (strcmp(words[i], "exchange") && strcmp(words[i], "loader") && strcmp(words[i], "master")) {
            snprintf(why, size, "PMEXO_FAST_PATHS='%s': '%s' is not a fast path; give 'all', 'none' or a "
                     "comma-separated list of exchange, loader, master", value, words[i]);
            return -1;
        }
        loader |= !strcmp(words[i], "loader");
    }
    return loader;
}

/* Called from Python by a pmexo slave under construction (with the GIL held): while
 * this thread instantiates or resets an instance, that instance's slave. */
EXPORT void pmexo_fmi_register(PyObject *slave) {
    if (!registering || !find_python_api()) return;
    py.IncRef(slave);
    py.DecRef(registered);
    registered = slave;
    registrations++;
}

/* 1 when this instance's step calls go straight to its slave's methods, else 0 (for
 * diagnostics: whether a host gets the direct calls). */
EXPORT int pmexo_fmi_direct(fmi2Component c) { return is_live(c) && ((Instance *)c)->slave != NULL; }

static void drop_slave(Instance *in) { /* with the GIL held */
    PyObject **refs[] = {&in->slave, &in->set_real, &in->get_real, &in->do_step, &in->log_queue};
    for (size_t i = 0; i < sizeof refs / sizeof refs[0]; i++) {
        py.DecRef(*refs[i]);
        *refs[i] = NULL;
    }
}

/* Take the slave registered during fmi2Instantiate or fmi2Reset for the step calls: the
 * one slave constructed then (two, a slave that makes another, leave it unclear which
 * one pythonfmu calls: neither is taken). */
static void adopt_slave(Instance *in) {
    PyObject *slave = registered;
    int count = registrations;
    registered = NULL;
    registrations = 0;
    if (!slave && !in->slave) return;
    int g = py.GILState_Ensure();
    drop_slave(in);
    if (count != 1) {
        py.DecRef(slave);
        slave = NULL;
    }
    if (slave) {
        in->set_real = py.GetAttrString(slave, "set_real");
        in->get_real = py.GetAttrString(slave, "get_real");
        in->do_step = py.GetAttrString(slave, "do_step");
        in->log_queue = py.CallMethod(slave, "_get_log_queue", NULL);
        in->slave = slave;
        if (!in->set_real || !in->get_real || !in->do_step || !in->log_queue || py.List_Size(in->log_queue) < 0) {
            PyObject *type, *value, *tb;
            py.Err_Fetch(&type, &value, &tb); /* pythonfmu's path then serves every call */
            py.DecRef(type);
            py.DecRef(value);
            py.DecRef(tb);
            drop_slave(in);
        }
    }
    py.GILState_Release(g);
}

/* A method raised (with the GIL held): fmi2Fatal, reported as pythonfmu reports it. */
static fmi2Status raised(Instance *in, const char *what) {
    PyObject *type, *value, *tb, *repr = NULL;
    py.Err_Fetch(&type, &value, &tb);
    if (value) repr = py.Repr(value);
    const char *text = repr ? py.Unicode_AsUTF8(repr) : NULL;
    if (in->logging && in->functions && in->functions->logger)
        in->functions->logger(in->functions->componentEnvironment, in->name, fmi2Fatal, "logStatusFatal",
                              "Fatal py exception encountered: %s\n%s", what, text ? text : "unknown error");
    if (!text && py.Err_Occurred()) {
        PyObject *t2, *v2, *tb2;
        py.Err_Fetch(&t2, &v2, &tb2);
        py.DecRef(t2);
        py.DecRef(v2);
        py.DecRef(tb2);
    }
    py.DecRef(repr);
    py.DecRef(type);
    py.DecRef(value);
    py.DecRef(tb);
    return fmi2Fatal;
}

/* Messages the slave queued go through pythonfmu's library, which reports them as it
 * reports its own: any of its calls ends by draining the queue (with the GIL held). */
static void report_queued(Instance *in) {
    if (py.List_Size(in->log_queue) > 0) real_fmi2GetReal(in->real, NULL, 0, NULL);
}

static PyObject *reference_list(const fmi2ValueReference vr[], size_t n) {
    PyObject *list = py.List_New((ptrdiff_t)n);
    for (size_t i = 0; list && i < n; i++) {
        PyObject *x = py.Long_FromUnsignedLong(vr[i]);
        if (!x || py.List_SetItem(list, (ptrdiff_t)i, x) < 0) {
            py.DecRef(list);
            return NULL;
        }
    }
    return list;
}

EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Instance *in = live(c, "fmi2SetReal");
    if (!in) return fmi2Error;
    if (!in->slave) return forward_fmi2SetReal(c, vr, n, v);
    int g = py.GILState_Ensure();
    PyObject *refs = reference_list(vr, n), *values = refs ? py.List_New((ptrdiff_t)n) : NULL, *r = NULL;
    for (size_t i = 0; values && i < n; i++) {
        PyObject *x = py.Float_FromDouble(v[i]);
        if (!x || py.List_SetItem(values, (ptrdiff_t)i, x) < 0) {
            py.DecRef(values);
            values = NULL;
        }
    }
    call_status = 0;
    if (values) r = py.CallFunctionObjArgs(in->set_real, refs, values, NULL);
    py.DecRef(refs);
    py.DecRef(values);
    fmi2Status status = at_least(r ? fmi2OK : raised(in, "[setReal] PyObject_CallMethod"));
    py.DecRef(r);
    report_queued(in);
    py.GILState_Release(g);
    return status;
}

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Instance *in = live(c, "fmi2GetReal");
    if (!in) return fmi2Error;
    if (!in->slave) return forward_fmi2GetReal(c, vr, n, v);
    int g = py.GILState_Ensure();
    call_status = 0;
    PyObject *refs = reference_list(vr, n), *r = refs ? py.CallFunctionObjArgs(in->get_real, refs, NULL) : NULL;
    py.DecRef(refs);
    const char *failed = r ? NULL : "[getReal] PyObject_CallMethod";
    if (r && py.List_Size(r) != (ptrdiff_t)n)
        failed = "[getReal] get_real did not return a list of one value per reference";
    for (size_t i = 0; !failed && i < n; i++) {
        double x = py.Float_AsDouble(py.List_GetItem(r, (ptrdiff_t)i));
        if (x == -1.0 && py.Err_Occurred()) failed = "[getReal] a value is not a number";
        v[i] = x;
    }
    py.DecRef(r);
    fmi2Status status = at_least(failed ? raised(in, failed) : fmi2OK);
    report_queued(in);
    py.GILState_Release(g);
    return status;
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean discard) {
    Instance *in = live(c, "fmi2DoStep");
    fmi2Status status;
    if (!in) return fmi2Error;
    if (!in->slave) {
        status = forward_fmi2DoStep(c, t, h, discard);
    }
    else {
        int g = py.GILState_Ensure();
        PyObject *pt = py.Float_FromDouble(t), *ph = py.Float_FromDouble(h);
        call_status = 0;
        PyObject *r = pt && ph ? py.CallFunctionObjArgs(in->do_step, pt, ph, NULL) : NULL;
        py.DecRef(pt);
        py.DecRef(ph);
        int ok = r ? py.IsTrue(r) : -1;
        py.DecRef(r);
        status = at_least(ok < 0 ? raised(in, "[doStep] PyObject_CallMethod") : ok ? fmi2OK : fmi2Discard);
        report_queued(in);
        py.GILState_Release(g);
    }
    if (in && status == fmi2OK) /* as pythonfmu keeps them */
        in->last_successful_time = t + h;
    else if (in && status == fmi2Discard) {
        in->last_successful_time = t;
        in->terminated = 1;
    }
    return status;
}

EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    if (!live(c, "fmi2GetRealStatus")) return fmi2Error;
    if (k == fmi2LastSuccessfulTime && v) {
        *v = ((Instance *)c)->last_successful_time;
        return fmi2OK;
    }
    return forward_fmi2GetRealStatus(c, k, v);
}

EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    if (!live(c, "fmi2GetBooleanStatus")) return fmi2Error;
    if (k == fmi2Terminated && v) {
        *v = ((Instance *)c)->terminated;
        return fmi2OK;
    }
    return forward_fmi2GetBooleanStatus(c, k, v);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    fmi2Status status = forward_fmi2SetDebugLogging(c, on, n, cat);
    if (status <= 1 && is_live(c)) ((Instance *)c)->logging = on != 0;
    return status;
}

EXPORT fmi2Status fmi2Reset(fmi2Component c) {
    if (!live(c, "fmi2Reset")) return fmi2Error;
    /* pythonfmu's reset constructs a new slave: the new one registers in its place */
    registering = c ? ((Instance *)c)->direct_allowed : 0;
    registrations = 0;
    fmi2Status status = forward_fmi2Reset(c);
    registering = 0;
    if (c && py_state > 0) adopt_slave((Instance *)c);
    if (c && status <= 1) { /* as after fmi2Instantiate (pythonfmu's library keeps them) */
        ((Instance *)c)->last_successful_time = 0.0 / 0.0;
        ((Instance *)c)->terminated = 0;
    }
    return status;
}

/* -- what fmi2Instantiate checks before it loads anything -------------------------- */

static int hex_digit(int ch) {
    return ch >= '0' && ch <= '9' ? ch - '0' : ch >= 'a' && ch <= 'f' ? ch - 'a' + 10
         : ch >= 'A' && ch <= 'F' ? ch - 'A' + 10 : -1;
}

/* fmuResourceLocation (RFC 3986 file URI: file:///p, file://localhost/p or file:/p, %XX
 * escapes decoded, every other character taken as it is) as the path of a folder: 0, or
 * -1 with `why`. Any byte a Linux file name allows comes through, escaped or not, except
 * NUL, which no path can hold. */
static int resource_folder(const char *uri, char *path, size_t size, char *why, size_t why_size) {
    if (!uri) {
        snprintf(why, why_size, "fmuResourceLocation is NULL: give the FMU's resources folder as a file URI "
                 "(file:///path/to/unzipped/resources)");
        return -1;
    }
    if (strncasecmp(uri, "file:", 5) != 0) {
        snprintf(why, why_size, "fmuResourceLocation '%.512s' is not a file URI (file:///path/to/resources)", uri);
        return -1;
    }
    const char *p = uri + 5;
    if (p[0] == '/' && p[1] == '/') { /* an authority: empty or localhost */
        const char *host = p + 2, *end = strchr(host, '/');
        size_t n = end ? (size_t)(end - host) : strlen(host);
        if (!end || (n && !(n == 9 && strncasecmp(host, "localhost", 9) == 0))) {
            snprintf(why, why_size, "fmuResourceLocation '%.512s' %s", uri,
                     end ? "names another host: the resources must be a local folder" : "has no path");
            return -1;
        }
        p = end;
    }
    if (*p != '/') {
        snprintf(why, why_size, "fmuResourceLocation '%.512s' is not an absolute file URI (file:///...)", uri);
        return -1;
    }
    size_t o = 0;
    for (; *p; p++) {
        int ch = (unsigned char)*p;
        if (ch == '%') {
            int hi = hex_digit(p[1]), lo = hi < 0 ? -1 : hex_digit(p[2]);
            if (lo < 0 || hi * 16 + lo == 0) {
                snprintf(why, why_size, "fmuResourceLocation '%.512s' is malformed: '%%' at offset %d %s", uri,
                         (int)(p - uri), lo < 0 ? "is not followed by two hexadecimal digits (write %25 for '%')"
                                                : "encodes a NUL byte, which no path can hold");
                return -1;
            }
            ch = hi * 16 + lo;
            p += 2;
        }
        if (o + 1 >= size) {
            snprintf(why, why_size, "fmuResourceLocation '%.512s' is longer than a path can be", uri);
            return -1;
        }
        path[o++] = (char)ch;
    }
    path[o] = '\0';
    struct stat st;
    if (stat(path, &st) != 0 || !S_ISDIR(st.st_mode)) {
        snprintf(why, why_size, "fmuResourceLocation '%.512s' is not a folder (%.512s): %s", uri, path,
                 stat(path, &st) != 0 ? strerror(errno) : "not a directory");
        return -1;
    }
    return 0;
}

/* Whether pythonfmu's library takes `path` as it is: it replaces every "%20" of the
 * location with a space, strips the first "file://" and makes a Python str of it (UTF-8). */
static int pythonfmu_takes(const char *path) {
    if (strstr(path, "%20") || strstr(path, "file://")) return 0;
    for (const unsigned char *p = (const unsigned char *)path; *p;) { /* well-formed UTF-8 */
        int n = *p < 0x80 ? 0 : (*p & 0xE0) == 0xC0 && *p >= 0xC2 ? 1 : (*p & 0xF0) == 0xE0 ? 2
              : (*p & 0xF8) == 0xF0 && *p <= 0xF4 ? 3 : -1;
        if (n < 0) return 0;
        for (int i = 1; i <= n; i++)
            if ((p[i] & 0xC0) != 0x80) return 0;
        p += n + 1;
    }
    return 1;
}

/* The FMU's GUID, as the build wrote it into resources/pmexo_build.json (a host may extract
 * only resources/ and binaries/, as fmpy's simulate_fmu does): 0, or -1 with `why`. */
static int model_guid(const char *resources, char *guid, size_t size, char *why, size_t why_size) {
    char file[PATH_MAX + 32], text[8192];
    snprintf(file, sizeof file, "%s/pmexo_build.json", resources);
    FILE *f = fopen(file, "rb");
    int error = errno;
    size_t len = f ? fread(text, 1, sizeof text - 1, f) : 0;
    if (f) fclose(f);
    text[len] = '\0';
    const char *p = strstr(text, "\"guid\"");
    if (p) {
        p += 6;
        while (isspace((unsigned char)*p)) p++;
        if (*p++ == ':') {
            while (isspace((unsigned char)*p)) p++;
            const char *close = *p == '"' ? strchr(p + 1, '"') : NULL;
            if (close && (size_t)(close - p - 1) < size) {
                memcpy(guid, p + 1, (size_t)(close - p - 1));
                guid[close - p - 1] = '\0';
                return 0;
            }
        }
    }
    snprintf(why, why_size, "cannot read this FMU's GUID from %.1024s (in the resources folder fmuResourceLocation "
             "names): %s", file, f ? "no \"guid\"" : strerror(error));
    return -1;
}

/* Everything fmi2Instantiate can refuse before it loads Python: the kind, the resources
 * folder and the GUID. 0 with the location to hand pythonfmu in `location` (and `*fd` the
 * folder held open when pythonfmu must reach it by /proc/self/fd), or -1 with `why`. */
static int check_instantiation(fmi2Type type, fmi2String guid, fmi2String resources, char *location, size_t size,
                               int *fd, char *why, size_t why_size) {
    char path[PATH_MAX], own[256];
    *fd = -1;
    if (type != 1) { /* fmi2CoSimulation */
        snprintf(why, why_size, "fmi2Instantiate as fmuType %d (%s): this FMU is for co-simulation only "
                 "(fmi2CoSimulation, 1)", type, type == 0 ? "model exchange" : "unknown");
        return -1;
    }
    if (resource_folder(resources, path, sizeof path, why, why_size)) return -1;
    if (model_guid(path, own, sizeof own, why, why_size)) return -1;
    if (!guid || strcmp(guid, own) != 0) {
        snprintf(why, why_size, "fmuGUID '%.256s' is not this FMU's GUID '%s' (its modelDescription.xml): "
                 "the host loaded another FMU's binary, or another version's", guid ? guid : "(NULL)", own);
        return -1;
    }
    if (pythonfmu_takes(path)) {
        snprintf(location, size, "file://%s", path);
        return 0;
    }
    *fd = open(path, O_PATH | O_DIRECTORY | O_CLOEXEC);
    if (*fd < 0) {
        snprintf(why, why_size, "cannot open the resources folder %.1024s: %s", path, strerror(errno));
        return -1;
    }
    snprintf(location, size, "file:///proc/self/fd/%d", *fd);
    return 0;
}

/* -- instances ------------------------------------------------------------------------ */

static void refuse(const fmi2CallbackFunctions *functions, fmi2String instanceName, const char *why) {
    log_error(functions, instanceName, "%s", why);
}

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type type, fmi2String guid,
                                     fmi2String resources, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn) {
    char why[16384] = "", taken[PATH_MAX + 160] = "", location[PATH_MAX + 32];
    int other = 0, fd = -1;
    /* FMI 2.0: the callback functions and their logger are given, the instance name is not empty */
    if (!functions || !functions->logger) {
        log_error(NULL, instanceName, "fmi2Instantiate without %s: this FMU reports every refusal through "
                  "the host's logger (instance not made)", functions ? "a logger" : "callback functions");
        return NULL;
    }
    if (!instanceName || !instanceName[strspn(instanceName, " \t\r\n")]) {
        refuse(functions, "", instanceName ? "fmi2Instantiate with an empty instance name: FMI 2.0 asks for a "
               "non-empty one, which names the instance in every message (instance not made)" :
               "fmi2Instantiate with no instance name (NULL): FMI 2.0 asks for a non-empty one (instance not made)");
        return NULL;
    }
    if (check_instantiation(type, guid, resources, location, sizeof location, &fd, why, sizeof why)) {
        refuse(functions, instanceName, why);
        return NULL;
    }
    pthread_mutex_lock(&load_lock);
    int failed = load_real(why, sizeof why, taken, sizeof taken, &other);
    pthread_mutex_unlock(&load_lock);
    int direct = failed ? 0 : direct_calls_allowed(why, sizeof why);
    failed = failed || direct < 0;
    if (!failed && taken[0] && functions && functions->logger && (other || loggingOn))
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "",
                          other ? fmi2Warning : fmi2OK, other ? "logStatusWarning" : "logAll", "%s", taken);
    Instance *in = failed ? NULL : calloc(1, sizeof *in);
    char *name = in ? strdup(instanceName ? instanceName : "") : NULL;
    if (!name) {
        refuse(functions, instanceName, failed ? why : "out of memory");
        if (fd >= 0) close(fd);
        free(in);
        return NULL;
    }
    registering = direct;
    registrations = 0;
    call_status = 0;
    in->real = real_fmi2Instantiate(instanceName, type, guid, location, functions, visible, loggingOn);
    registering = 0;
    call_status = 0;
    if (!in->real) {
        if (registered) { /* constructed, then failed: let the slave go */
            int g = py.GILState_Ensure();
            py.DecRef(registered);
            registered = NULL;
            py.GILState_Release(g);
        }
        registrations = 0;
        if (fd >= 0) close(fd);
        free(name);
        free(in);
        return NULL;
    }
    in->functions = functions;
    in->name = name;
    in->direct_allowed = direct;
    in->resources_fd = fd;
    in->logging = loggingOn != 0;
    in->last_successful_time = 0.0 / 0.0; /* NaN until a step succeeds, as pythonfmu has it */
    if (py_state > 0) adopt_slave(in);
    register_live(in);
    return in;
}

EXPORT void fmi2FreeInstance(fmi2Component c) {
    Instance *in = live(c, "fmi2FreeInstance");
    if (!in) return;
    unregister_live(in);
    if (in->slave && py.IsInitialized()) {
        int g = py.GILState_Ensure();
        drop_slave(in);
        py.GILState_Release(g);
    }
    if (real_fmi2FreeInstance) real_fmi2FreeInstance(in->real);
    if (in->resources_fd >= 0) close(in->resources_fd);
    free(in->name);
    free(in);
}

/* pythonfmu's library stays loaded once loaded (it has unique C++ symbols, which glibc
 * never unloads), so unloading this loader leaves it in place for the next load. */
