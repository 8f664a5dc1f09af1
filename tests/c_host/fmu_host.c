/* A minimal FMI 2.0 co-simulation host in C: loads an FMU's shared library,
 * steps KneeLoad with its parameter theta_start set, and prints the knee angle.
 * Used by the test suite to show that the FMUs run in a non-Python host.
 * Build: cc -o fmu_host fmu_host.c -ldl
 * Run:   fmu_host UNZIPPED_DIR MODEL_IDENTIFIER GUID THETA_START_VR THETA_VR STEPS */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Boolean;
typedef int fmi2Status;
typedef struct {
    void (*logger)(void *, const char *, fmi2Status, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, fmi2Status);
    void *componentEnvironment;
} fmi2CallbackFunctions;

static void logger(void *env, const char *instance, fmi2Status status, const char *category, const char *msg, ...) {
    va_list ap;
    va_start(ap, msg);
    fprintf(stderr, "[%s %d] ", instance, status);
    vfprintf(stderr, msg, ap);
    fprintf(stderr, "\n");
    va_end(ap);
}

#define LOAD(name) name##_t name = (name##_t)dlsym(lib, #name); if (!name) { fprintf(stderr, "no %s\n", #name); return 2; }
typedef fmi2Component (*fmi2Instantiate_t)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef fmi2Status (*fmi2SetupExperiment_t)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
typedef fmi2Status (*fmi2EnterInitializationMode_t)(fmi2Component);
typedef fmi2Status (*fmi2ExitInitializationMode_t)(fmi2Component);
typedef fmi2Status (*fmi2SetReal_t)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Real *);
typedef fmi2Status (*fmi2GetReal_t)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
typedef fmi2Status (*fmi2DoStep_t)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
typedef fmi2Status (*fmi2Terminate_t)(fmi2Component);
typedef void (*fmi2FreeInstance_t)(fmi2Component);

int main(int argc, char **argv) {
    if (argc != 7) { fprintf(stderr, "usage: %s DIR MODEL GUID THETA_START_VR THETA_VR STEPS\n", argv[0]); return 2; }
    char path[4096], uri[4200];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", argv[1], argv[2]);
    snprintf(uri, sizeof uri, "file://%s/resources", argv[1]);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal) LOAD(fmi2GetReal) LOAD(fmi2DoStep)
    LOAD(fmi2Terminate) LOAD(fmi2FreeInstance)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("knee", 1 /* co-simulation */, argv[3], uri, &cb, 0, 1);
    if (!c) { fprintf(stderr, "instantiate failed\n"); return 3; }
    fmi2ValueReference vr_start = (fmi2ValueReference)atoi(argv[4]), vr_theta = (fmi2ValueReference)atoi(argv[5]);
    fmi2Real start = 0.5, theta = 0.0;
    int steps = atoi(argv[6]);
    if (fmi2SetReal(c, &vr_start, 1, &start)) return 4;
    if (fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) || fmi2EnterInitializationMode(c) || fmi2ExitInitializationMode(c)) return 5;
    for (int k = 0; k < steps; k++)
        if (fmi2DoStep(c, k * 1e-3, 1e-3, 1)) return 6;
    if (fmi2GetReal(c, &vr_theta, 1, &theta)) return 7;
    printf("%.17g\n", theta);
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    return 0;
}
