/* What the project's C FMUs (SlidingModeControllerC, DelayN) share: the registry of live
 * instances, bounded formatting, and the FMI functions they answer alike (the statuses, and the
 * capabilities their model descriptions say they lack).
 *
 * Include it once, in the file of the FMI functions, after defining
 *   PMEXO_MODEL_NAME   the model name every message begins with, and
 *   Instance           a struct with the fields logger, env, name, logging, last_successful_time,
 *                      terminated_flag and next_live (void *),
 * and before any use of live(), put() or log_status(). */
#ifndef PMEXO_FMI2_COMMON_H
#define PMEXO_FMI2_COMMON_H

#include <stdarg.h>
#include <stdio.h>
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
