/* A C host that misuses an FMI 2.0 co-simulation FMU in one way and reports what each call
 * answered: "status N" per call (or "instance NULL"), "log S: message" per message.
 *
 *   misuse_host LIBRARY RESOURCE_URI GUID REAL_OUTPUT_VR BOOLEAN_PARAMETER_VR CASE
 *
 * The cases are the misuse matrix of tests/test_fmi_misuse_matrix.py; a host that misuses an
 * FMU must get an error status from the call and a message, never a crash. */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef int fmi2Status;
typedef void (*Logger)(void *, const char *, fmi2Status, const char *, const char *, ...);
typedef struct {
    Logger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, fmi2Status);
    void *componentEnvironment;
} Callbacks;

static void logger(void *env, const char *name, fmi2Status status, const char *category, const char *message, ...) {
    char text[4096];
    va_list ap;
    (void)env;
    (void)category;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message, ap);
    va_end(ap);
    printf("log %d: [%s] %s\n", status, name ? name : "(null)", text);
}

static void *lib;
#define F(name) ((void *)dlsym(lib, #name))
typedef fmi2Component (*Instantiate)(const char *, int, const char *, const char *, const Callbacks *, int, int);
typedef fmi2Status (*Setup)(fmi2Component, int, double, double, int, double);
typedef fmi2Status (*Plain)(fmi2Component);
typedef fmi2Status (*GetReal)(fmi2Component, const fmi2ValueReference *, size_t, double *);
typedef fmi2Status (*SetBoolean)(fmi2Component, const fmi2ValueReference *, size_t, const int *);
typedef fmi2Status (*DoStep)(fmi2Component, double, double, int);
typedef void (*Free)(fmi2Component);

static void status(fmi2Status s) { printf("status %d\n", s); }

int main(int argc, char **argv) {
    Callbacks cb = {logger, calloc, free, NULL, NULL};
    Callbacks no_logger = {NULL, calloc, free, NULL, NULL};
    const char *uri, *guid, *c;
    fmi2ValueReference out, flag;
    fmi2Component inst;
    double v = 0.0;
    int five = 5;
    if (argc != 7) {
        fprintf(stderr, "usage: misuse_host LIBRARY RESOURCE_URI GUID REAL_OUTPUT_VR BOOLEAN_PARAMETER_VR CASE\n");
        return 2;
    }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "%s\n", dlerror());
        return 2;
    }
    uri = argv[2], guid = argv[3], out = (fmi2ValueReference)atoi(argv[4]), flag = (fmi2ValueReference)atoi(argv[5]);
    c = argv[6];
    Instantiate instantiate = (Instantiate)F(fmi2Instantiate);
    Setup setup = (Setup)F(fmi2SetupExperiment);
    Plain enter = (Plain)F(fmi2EnterInitializationMode), leave = (Plain)F(fmi2ExitInitializationMode);
    Plain terminate = (Plain)F(fmi2Terminate);
    GetReal get = (GetReal)F(fmi2GetReal);
    SetBoolean set_boolean = (SetBoolean)F(fmi2SetBoolean);
    DoStep step = (DoStep)F(fmi2DoStep);
    Free free_instance = (Free)F(fmi2FreeInstance);
#define MAKE(name, callbacks) (inst = instantiate(name, 1, guid, uri, callbacks, 0, 1))
#define READY() (status(setup(inst, 0, 0.0, 0, 1, 0.05)), status(enter(inst)), status(leave(inst)))
    if (!strcmp(c, "name NULL") || !strcmp(c, "name empty") || !strcmp(c, "name blank") ||
        !strcmp(c, "functions NULL") || !strcmp(c, "logger NULL")) {
        if (!strcmp(c, "name NULL")) MAKE(NULL, &cb);
        else if (!strcmp(c, "name empty")) MAKE("", &cb);
        else if (!strcmp(c, "name blank")) MAKE("  ", &cb);
        else if (!strcmp(c, "functions NULL")) MAKE("misuse", NULL);
        else MAKE("misuse", &no_logger);
        printf("instance %s\n", inst ? "made" : "NULL");
        if (inst) free_instance(inst);
        return 0;
    }
    MAKE("misuse", &cb);
    if (!inst) {
        printf("instance NULL\n");
        return 1;
    }
    if (!strcmp(c, "get before initialization")) status(get(inst, &out, 1, &v));
    else if (!strcmp(c, "terminate after instantiate")) status(terminate(inst));
    else if (!strcmp(c, "terminate in initialization")) {
        status(setup(inst, 0, 0.0, 0, 0, 0.0));
        status(enter(inst));
        status(terminate(inst));
    }
    else if (!strcmp(c, "setBoolean 5")) status(set_boolean(inst, &flag, 1, &five));
    else if (!strcmp(c, "a step past the stop time")) {
        READY();
        status(step(inst, 0.0, 0.1, 1));
    }
    else if (!strcmp(c, "free twice")) {
        free_instance(inst);
        free_instance(inst);
        printf("returned\n");
        return 0;
    }
    else if (!strcmp(c, "a step after free")) {
        free_instance(inst);
        status(step(inst, 0.0, 0.01, 1));
        return 0;
    }
    else if (!strcmp(c, "a correct sequence")) {
        READY();
        status(get(inst, &out, 1, &v));
        status(step(inst, 0.0, 0.01, 1));
        status(terminate(inst));
    }
    else {
        fprintf(stderr, "unknown case %s\n", c);
        return 2;
    }
    free_instance(inst);
    return 0;
}
