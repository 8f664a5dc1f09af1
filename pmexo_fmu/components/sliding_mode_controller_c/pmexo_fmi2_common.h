/* What the project's C FMUs (SlidingModeControllerC, DelayN) share: the registry of live
 * instances, bounded formatting, and the FMI functions they answer alike (the statuses, and the
 * capabilities their model descriptions say they lack).
 *
 * Include it once, in the file of the FMI functions, after defining
 *   PMEXO_MODEL_NAME   the model name every message begins with,
 *   PMEXO_GUID         the GUID of its model description,
 *   PMEXO_REPR(x, buf) a function writing Python's repr of the double x into buf (40 chars), and
 *   Instance           a struct with the fields logger, env, name, logging, last_successful_time,
 *                      terminated_flag, next_live (void *), mode, misused, time, start, has_stop, stop,
 * and before any use of what it defines. Also shared: the calling sequence of FMI 2.0 (the modes,
 * fmi2Instantiate's checks, fmi2SetupExperiment, entering and leaving initialization, fmi2Terminate,
 * the checks of an fmi2DoStep), each misuse refused with fmi2Error at the call and a message. */
#ifndef PMEXO_FMI2_COMMON_H
#define PMEXO_FMI2_COMMON_H

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pmexo_fmi2.h"

/* -- the live instances: a call on an instance fmi2FreeInstance has freed (or a second
 * fmi2FreeInstance) is an error message through that instance's logger, never a crash or a
 * read of freed memory. The registry is searched before a handle is used; the last N_FREED
 * freed handles keep their logger and name for the message. Guarded by a spin lock where the
 * compiler has atomic builtins (GCC, Clang, MinGW); elsewhere instantiate and free one
 * instance at a time. -- */
#if defined(__GNUC__)
static volatile int live_lock;
#define LIVE_LOCK() while (__sync_lock_test_and_set(&live_lock, 1)) {}
#define LIVE_UNLOCK() __sync_lock_release(&live_lock)
#else
#define LIVE_LOCK()
#define LIVE_UNLOCK()
#endif
#define N_FREED 32
static Instance *live_head;
static struct {
    const void *handle;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    char name[64];
} freed_handles[N_FREED];
static int next_freed;

static void register_live(Instance *in) {
    int i;
    LIVE_LOCK();
    for (i = 0; i < N_FREED; i++) /* the allocator gave a freed handle's memory to this one */
        if (freed_handles[i].handle == (const void *)in) freed_handles[i].handle = NULL;
    in->next_live = live_head;
    live_head = in;
    LIVE_UNLOCK();
}

static void unregister_live(Instance *in) {
    Instance **p;
    LIVE_LOCK();
    for (p = &live_head; *p; p = (Instance **)&(*p)->next_live)
        if (*p == in) {
            *p = (Instance *)in->next_live;
            break;
        }
    freed_handles[next_freed].handle = in;
    freed_handles[next_freed].logger = in->logger;
    freed_handles[next_freed].env = in->env;
    strncpy(freed_handles[next_freed].name, in->name ? in->name : "", sizeof freed_handles[next_freed].name - 1);
    freed_handles[next_freed].name[sizeof freed_handles[next_freed].name - 1] = 0;
    next_freed = (next_freed + 1) % N_FREED;
    LIVE_UNLOCK();
}

/* The instance `c` names in `function`'s call if it is live; else NULL, with a message when it is
 * one fmi2FreeInstance freed. */
static Instance *live(fmi2Component c, const char *function) {
    Instance *p;
    fmi2CallbackLogger logger = NULL;
    fmi2ComponentEnvironment env = NULL;
    char name[64] = "";
    int i, known = 0;
    if (!c) return NULL;
    LIVE_LOCK();
    for (p = live_head; p; p = (Instance *)p->next_live)
        if (p == (Instance *)c) break;
    if (!p)
        for (i = 0; i < N_FREED && !known; i++)
            if (freed_handles[i].handle == (const void *)c) {
                known = 1;
                logger = freed_handles[i].logger;
                env = freed_handles[i].env;
                memcpy(name, freed_handles[i].name, sizeof name);
            }
    LIVE_UNLOCK();
    if (known && logger)
        logger(env, name, fmi2Error, "logStatusError", "%s '%s': %s on an instance that fmi2FreeInstance has freed "
               "(call ignored)", PMEXO_MODEL_NAME, name, function);
    return p;
}

/* snprintf, truncating quietly: a message longer than its buffer is cut, never overrun */
static int put(char *dst, size_t size, const char *format, ...) {
    va_list args;
    int n;
    va_start(args, format);
    n = vsnprintf(dst, size, format, args);
    va_end(args);
    return n < 0 ? 0 : (size_t)n >= size ? (int)(size ? size - 1 : 0) : n;
}

static void log_status(Instance *in, fmi2Status status, const char *message) {
    static const char *const categories[] = {"logAll", "logStatusWarning", "logStatusDiscard", "logStatusError",
                                             "logStatusFatal", "logAll"};
    if (!in->logging || !in->logger) return;
    in->logger(in->env, in->name, status, categories[status], "%s '%s': %s", PMEXO_MODEL_NAME, in->name, message);
}

/* -- text -- */

static const char *fmt_time(double t, char *buf) { /* Python's f"{t:.6g}" */
    sprintf(buf, "%.6g", t);
    return buf;
}

static char *copy_text(const char *s) {
    size_t n = strlen(s ? s : "") + 1;
    char *c = (char *)malloc(n);
    if (c) memcpy(c, s ? s : "", n);
    return c;
}

/* -- the calling sequence (PmexoSlave's, pmexo_fmu/components/shared/base.py) -- */

enum { M_INSTANTIATED, M_INITIALIZATION, M_STEPPING, M_TERMINATED };
#define PMEXO_TEXT 1024

static const char *mode_name(int mode) {
    static const char *const names[] = {"instantiated", "initialization", "stepping", "terminated"};
    return names[mode];
}

/* PmexoSlave._refuse_call: a misused call answers fmi2Error (logged, unless a fault said it) */
static void refuse_call(Instance *in, const char *message) {
    if (message) log_status(in, fmi2Error, message);
    in->misused = 1;
}

static fmi2Status answer(Instance *in) {
    int misused = in->misused;
    in->misused = 0;
    return misused ? fmi2Error : fmi2OK;
}

/* fmi2Instantiate's checks (FMI 2.0: callback functions with a logger, a non-empty instance name,
 * co-simulation, this build's GUID), then a zeroed instance with its name, logger and logging;
 * NULL with the reason said. The FMU then sets its defaults and registers it live. */
static Instance *new_instance(fmi2String instanceName, fmi2Type fmuType, fmi2String guid,
                              const fmi2CallbackFunctions *functions, fmi2Boolean loggingOn) {
    Instance *in;
    fmi2CallbackLogger logger = functions ? functions->logger : NULL;
    fmi2ComponentEnvironment env = functions ? functions->componentEnvironment : NULL;
    const char *name = instanceName ? instanceName : "";
    if (!logger) {
        fprintf(stderr, "%s '%s': fmi2Instantiate without %s: this FMU reports every refusal through the host's "
                "logger (instance not made)\n", PMEXO_MODEL_NAME, name, functions ? "a logger" : "callback functions");
        return NULL;
    }
    if (!name[strspn(name, " \t\r\n")]) {
        logger(env, name, fmi2Error, "logStatusError", "%s '': fmi2Instantiate with %s: FMI 2.0 asks for a non-empty "
               "one, which names the instance in every message (instance not made)", PMEXO_MODEL_NAME,
               instanceName ? "an empty instance name" : "no instance name (NULL)");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        logger(env, name, fmi2Error, "logStatusError",
               "%s '%s': this FMU is for co-simulation only (fmi2Instantiate with another fmuType)", PMEXO_MODEL_NAME,
               name);
        return NULL;
    }
    if (!guid || strcmp(guid, PMEXO_GUID) != 0) {
        logger(env, name, fmi2Error, "logStatusError", "%s '%s': fmi2Instantiate with GUID %s, but this FMU's is %s (a "
               "model description of another build)", PMEXO_MODEL_NAME, name, guid ? guid : "(none)", PMEXO_GUID);
        return NULL;
    }
    in = (Instance *)calloc(1, sizeof(Instance));
    if (!in) return NULL;
    in->name = copy_text(name);
    if (!in->name) {
        free(in);
        return NULL;
    }
    in->logger = logger;
    in->env = env;
    in->logging = loggingOn != 0;
    return in;
}

/* fmi2SetupExperiment's checks; 1 when the experiment is taken (time, start, stop set) */
static int setup_experiment(Instance *in, fmi2Boolean toleranceDefined, fmi2Real tolerance, fmi2Real startTime,
                            fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    char text[PMEXO_TEXT], a[40], b[40];
    if (in->mode != M_INSTANTIATED) {
        put(text, sizeof text, "fmi2SetupExperiment in %s mode: it comes before fmi2EnterInitializationMode "
            "(call ignored)", mode_name(in->mode));
        refuse_call(in, text);
    }
    else if (!isfinite(startTime)) {
        put(text, sizeof text, "fmi2SetupExperiment: start time %s s is not finite (call ignored)",
            PMEXO_REPR(startTime, a));
        refuse_call(in, text);
    }
    else if (stopTimeDefined && !(stopTime >= startTime && isfinite(stopTime))) {
        put(text, sizeof text, "fmi2SetupExperiment: stop time %s s is not a finite time at or after the start time "
            "%s s (call ignored)", PMEXO_REPR(stopTime, a), PMEXO_REPR(startTime, b));
        refuse_call(in, text);
    }
    else if (toleranceDefined && !(tolerance >= 0.0 && isfinite(tolerance))) {
        put(text, sizeof text, "fmi2SetupExperiment: tolerance %s is not a finite number >= 0 (call ignored)",
            PMEXO_REPR(tolerance, a));
        refuse_call(in, text);
    }
    else {
        in->time = in->start = startTime;
        in->has_stop = stopTimeDefined != 0;
        in->stop = stopTime;
        return 1;
    }
    return 0;
}

FMI2_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *in = live(c, "fmi2EnterInitializationMode");
    char text[PMEXO_TEXT], what[40];
    if (!in) return fmi2Error;
    if (in->mode != M_INSTANTIATED) {
        if (in->mode == M_INITIALIZATION) put(what, sizeof what, "twice");
        else put(what, sizeof what, "in %s mode", mode_name(in->mode));
        put(text, sizeof text, "fmi2EnterInitializationMode called %s: it is allowed once, after fmi2Instantiate "
            "(call ignored)", what);
        refuse_call(in, text);
        return answer(in);
    }
    in->mode = M_INITIALIZATION;
    return fmi2OK;
}

/* fmi2ExitInitializationMode's check; 1 when the instance is now stepping (the FMU then takes its
 * parameters) */
static int exit_initialization(Instance *in) {
    char text[PMEXO_TEXT], what[60];
    if (in->mode != M_INITIALIZATION) {
        if (in->mode == M_INSTANTIATED) put(what, sizeof what, "without fmi2EnterInitializationMode");
        else put(what, sizeof what, "in %s mode", mode_name(in->mode));
        put(text, sizeof text, "fmi2ExitInitializationMode called %s (call ignored)", what);
        refuse_call(in, text);
        return 0;
    }
    in->mode = M_STEPPING;
    return 1;
}

FMI2_EXPORT fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *in = live(c, "fmi2Terminate");
    char text[PMEXO_TEXT];
    if (!in) return fmi2Error;
    if (in->mode == M_TERMINATED) {
        refuse_call(in, "fmi2Terminate called twice (call ignored)");
        return answer(in);
    }
    if (in->mode != M_STEPPING) {
        put(text, sizeof text, "fmi2Terminate in %s mode: it ends a simulation that fmi2ExitInitializationMode "
            "started (call ignored)", mode_name(in->mode));
        refuse_call(in, text);
        return answer(in);
    }
    in->mode = M_TERMINATED;
    return fmi2OK;
}

/* PmexoSlave._misuse: why an fmi2DoStep from t by h cannot be taken, or NULL */
static const char *step_misuse(const Instance *in, double t, double h, char *buf, size_t size) {
    char a[40], b[40], ts[32];
    if (in->mode != M_STEPPING)
        return in->mode == M_TERMINATED ? "fmi2DoStep called after fmi2Terminate"
                                        : "fmi2DoStep called before fmi2ExitInitializationMode";
    if (!(isfinite(h) && h > 0.0)) {
        put(buf, size, "communication step %s s at t = %s s must be a finite number > 0", PMEXO_REPR(h, a),
            fmt_time(t, ts));
        return buf;
    }
    if (!(isfinite(t) && fabs(t - in->time) <= 1e-9 * (fabs(in->time) > 1.0 ? fabs(in->time) : 1.0))) {
        put(buf, size, "doStep from t = %s s, but this instance is at t = %s s (a co-simulation FMU cannot "
            "jump in time)", PMEXO_REPR(t, a), PMEXO_REPR(in->time, b));
        return buf;
    }
    if (in->has_stop && t + h > in->stop + 1e-9 * (fabs(in->stop) > 1.0 ? fabs(in->stop) : 1.0)) {
        char te[32];
        put(buf, size, "communication step %s s from t = %s s ends at %s s, after the stop time %s s that "
            "fmi2SetupExperiment gave", PMEXO_REPR(h, a), fmt_time(t, ts), fmt_time(t + h, te),
            PMEXO_REPR(in->stop, b));
        return buf;
    }
    return NULL;
}

/* -- the FMI functions both FMUs answer alike -- */

FMI2_EXPORT const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_EXPORT const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n,
                                           const fmi2String categories[]) {
    Instance *in = live(c, "fmi2SetDebugLogging");
    (void)n;
    (void)categories;
    if (!in) return fmi2Error;
    in->logging = loggingOn != 0;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2CancelStep(fmi2Component c) {
    (void)c;
    return fmi2Error; /* steps are never asynchronous */
}

FMI2_EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

FMI2_EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *in = live(c, "fmi2GetRealStatus");
    if (!in || s != fmi2LastSuccessfulTime || !value) return fmi2Discard;
    *value = in->last_successful_time;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

FMI2_EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *in = live(c, "fmi2GetBooleanStatus");
    if (!in || s != fmi2Terminated || !value) return fmi2Discard;
    *value = in->terminated_flag;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

/* -- what the model descriptions say these FMUs cannot do -- */

static fmi2Status unsupported(fmi2Component c, const char *function) {
    Instance *in = live(c, function);
    char text[160];
    if (!in) return fmi2Error;
    put(text, sizeof text, "%s is not supported (see the model description's capabilities)", function);
    log_status(in, fmi2Error, text);
    return fmi2Error;
}

FMI2_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
    (void)s;
    return unsupported(c, "fmi2GetFMUstate");
}
FMI2_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    (void)s;
    return unsupported(c, "fmi2SetFMUstate");
}
FMI2_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) {
    (void)s;
    return unsupported(c, "fmi2FreeFMUstate");
}
FMI2_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)s;
    (void)n;
    return unsupported(c, "fmi2SerializedFMUstateSize");
}
FMI2_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)s;
    (void)b;
    (void)n;
    return unsupported(c, "fmi2SerializeFMUstate");
}
FMI2_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)s;
    (void)b;
    (void)n;
    return unsupported(c, "fmi2DeSerializeFMUstate");
}
FMI2_EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                                    const fmi2ValueReference z[], size_t nz, const fmi2Real du[],
                                                    fmi2Real dz[]) {
    (void)u;
    (void)nu;
    (void)z;
    (void)nz;
    (void)du;
    (void)dz;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}
FMI2_EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                                   const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr;
    (void)n;
    (void)order;
    (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}
FMI2_EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                                    const fmi2Integer order[], fmi2Real value[]) {
    (void)vr;
    (void)n;
    (void)order;
    (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

#endif
