/* A minimal FMI 2.0 co-simulation master in C, with no Python in it: it dlopens each
 * FMU's linux64 library, sets start values, initializes, and runs a multi-rate
 * Gauss-Seidel loop from a plan file, printing recorded values. The test suite runs it
 * with a cleared environment to show the FMUs load and run in a host that is not Python.
 *
 * Build: cc -O1 -o cosim_host cosim_host.c -ldl
 * Run:   cosim_host PLAN
 *
 * PLAN is a text file of lines (fields separated by spaces; a directory has no spaces):
 *   fmu NAME DIR MODEL_IDENTIFIER GUID DECIMATION   FMUs, numbered from 0 in this order
 *   start FMU TYPE VR VALUE                          start value before initialization (TYPE R, I, B or
 *                                                    S: a string without spaces)
 *   slots N                                          number of value slots
 *   op get FMU TYPE VR SLOT                          read an output into a slot
 *   op set FMU TYPE VR SLOT FACTOR OFFSET            set an input to FACTOR * slot + OFFSET (SLOT -1: OFFSET)
 *   run BASE_STEP TICKS RECORD_EVERY SLOT...         the experiment and the slots to print
 * The ops are in dependency order. At tick k the ops of the components due at k
 * (k % DECIMATION == 0) run, the recorded slots are printed every RECORD_EVERY ticks,
 * and then every due component steps by DECIMATION * BASE_STEP. Initialization runs
 * every op twice in initialization mode.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef int fmi2Status;
typedef struct {
    void (*logger)(void *, const char *, fmi2Status, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, fmi2Status);
    void *componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*Instantiate)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *,
                                     fmi2Boolean, fmi2Boolean);
typedef fmi2Status (*Setup)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
typedef fmi2Status (*Plain)(fmi2Component);
typedef fmi2Status (*SetR)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Real *);
typedef fmi2Status (*GetR)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
typedef fmi2Status (*SetI)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Integer *);
typedef fmi2Status (*GetI)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Integer *);
typedef fmi2Status (*SetS)(fmi2Component, const fmi2ValueReference *, size_t, const char *const *);
typedef fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
typedef void (*Free)(fmi2Component);

typedef struct {
    char name[64];
    int decimation;
    void *lib;
    fmi2Component c;
    Setup setup;
    Plain enter, exit_, terminate;
    SetR setReal;
    GetR getReal;
    SetI setInteger, setBoolean;
    GetI getInteger, getBoolean;
    SetS setString;
    DoStep doStep;
    Free freeInstance;
} Fmu;

typedef struct {
    int set, fmu, slot;
    char type;
    fmi2ValueReference vr;
    double factor, offset;
} Op;

static Fmu fmus[32];
static int n_fmus;
static Op ops[4096];
static int n_ops;
static double *slots;

static void logger(void *env, const char *instance, fmi2Status status, const char *category, const char *msg, ...) {
    va_list ap;
    va_start(ap, msg);
    fprintf(stderr, "[%s %d %s] ", instance, status, category);
    vfprintf(stderr, msg, ap);
    fprintf(stderr, "\n");
    va_end(ap);
}

static void *sym(Fmu *f, const char *name) {
    void *p = dlsym(f->lib, name);
    if (!p) { fprintf(stderr, "%s: no %s\n", f->name, name); exit(2); }
    return p;
}

static void check(Fmu *f, const char *what, fmi2Status s, double t) {
    if (s > 1) { fprintf(stderr, "%s: %s failed with status %d at t = %g s\n", f->name, what, s, t); exit(4); }
}

static void set_value(Fmu *f, char type, fmi2ValueReference vr, double v, double t) {
    if (type == 'R') {
        check(f, "fmi2SetReal", f->setReal(f->c, &vr, 1, &v), t);
    } else {
        fmi2Integer i = (fmi2Integer)(v < 0 ? v - 0.5 : v + 0.5);
        check(f, type == 'B' ? "fmi2SetBoolean" : "fmi2SetInteger",
              (type == 'B' ? f->setBoolean : f->setInteger)(f->c, &vr, 1, &i), t);
    }
}

static double get_value(Fmu *f, char type, fmi2ValueReference vr, double t) {
    if (type == 'R') {
        double v;
        check(f, "fmi2GetReal", f->getReal(f->c, &vr, 1, &v), t);
        return v;
    }
    fmi2Integer i;
    check(f, "fmi2GetInteger", (type == 'B' ? f->getBoolean : f->getInteger)(f->c, &vr, 1, &i), t);
    return (double)i;
}

static void run_ops(int tick, int all, double t) {
    for (int k = 0; k < n_ops; k++) {
        Op *o = &ops[k];
        Fmu *f = &fmus[o->fmu];
        if (!all && tick % f->decimation) continue;
        if (o->set)
            set_value(f, o->type, o->vr, (o->slot >= 0 ? o->factor * slots[o->slot] : 0.0) + o->offset, t);
        else
            slots[o->slot] = get_value(f, o->type, o->vr, t);
    }
}

int main(int argc, char **argv) {
    if (argc != 2) { fprintf(stderr, "usage: %s PLAN\n", argv[0]); return 2; }
    FILE *plan = fopen(argv[1], "r");
    if (!plan) { perror(argv[1]); return 2; }
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    char line[8192], kind[16];
    double base = 0.0;
    long ticks = 0, every = 1;
    int record[64], n_record = 0;
    while (fgets(line, sizeof line, plan)) {
        if (sscanf(line, "%15s", kind) != 1) continue;
        if (!strcmp(kind, "fmu")) {
            Fmu *f = &fmus[n_fmus++];
            char dir[4096], model[256], guid[256], path[4500], uri[4200];
            if (sscanf(line, "fmu %63s %4095s %255s %255s %d", f->name, dir, model, guid, &f->decimation) != 5) {
                fprintf(stderr, "bad line: %s", line);
                return 2;
            }
            snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, model);
            snprintf(uri, sizeof uri, "file://%s/resources", dir);
            f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
            if (!f->lib) { fprintf(stderr, "%s: dlopen: %s\n", f->name, dlerror()); return 3; }
            Instantiate inst = (Instantiate)sym(f, "fmi2Instantiate");
            f->setup = (Setup)sym(f, "fmi2SetupExperiment");
            f->enter = (Plain)sym(f, "fmi2EnterInitializationMode");
            f->exit_ = (Plain)sym(f, "fmi2ExitInitializationMode");
            f->terminate = (Plain)sym(f, "fmi2Terminate");
            f->setReal = (SetR)sym(f, "fmi2SetReal");
            f->getReal = (GetR)sym(f, "fmi2GetReal");
            f->setInteger = (SetI)sym(f, "fmi2SetInteger");
            f->setBoolean = (SetI)sym(f, "fmi2SetBoolean");
            f->getInteger = (GetI)sym(f, "fmi2GetInteger");
            f->getBoolean = (GetI)sym(f, "fmi2GetBoolean");
            f->setString = (SetS)sym(f, "fmi2SetString");
            f->doStep = (DoStep)sym(f, "fmi2DoStep");
            f->freeInstance = (Free)sym(f, "fmi2FreeInstance");
            f->c = inst(f->name, 1 /* co-simulation */, guid, uri, &cb, 0, 0);
            if (!f->c) { fprintf(stderr, "%s: fmi2Instantiate returned NULL\n", f->name); return 3; }
            int (*direct)(void *) = (int (*)(void *))dlsym(f->lib, "pmexo_fmi_direct"); /* a pmexo loader's */
            if (direct) fprintf(stderr, "%s: direct step calls %d\n", f->name, direct(f->c));
        } else if (!strcmp(kind, "start")) {
            int i;
            char type;
            unsigned vr;
            char text[1024];
            if (sscanf(line, "start %d %c %u %1023s", &i, &type, &vr, text) != 4) { fprintf(stderr, "bad line: %s", line); return 2; }
            if (type == 'S') {
                const char *value = text;
                fmi2ValueReference r = vr;
                check(&fmus[i], "fmi2SetString", fmus[i].setString(fmus[i].c, &r, 1, &value), 0.0);
            } else {
                set_value(&fmus[i], type, vr, strtod(text, NULL), 0.0);
            }
        } else if (!strcmp(kind, "slots")) {
            int n;
            if (sscanf(line, "slots %d", &n) != 1) return 2;
            slots = calloc((size_t)n + 1, sizeof *slots);
        } else if (!strcmp(kind, "op")) {
            Op *o = &ops[n_ops++];
            char what[8];
            unsigned vr;
            o->factor = 1.0;
            o->offset = 0.0;
            int got = sscanf(line, "op %7s %d %c %u %d %lf %lf", what, &o->fmu, &o->type, &vr, &o->slot, &o->factor,
                             &o->offset);
            o->set = !strcmp(what, "set");
            o->vr = vr;
            if (got != (o->set ? 7 : 5)) { fprintf(stderr, "bad line: %s", line); return 2; }
        } else if (!strcmp(kind, "run")) {
            char *p = line + 3;
            int used;
            if (sscanf(p, "%lf %ld %ld%n", &base, &ticks, &every, &used) != 3) return 2;
            p += used;
            while (n_record < 64 && sscanf(p, "%d%n", &record[n_record], &used) == 1) { n_record++; p += used; }
        }
    }
    fclose(plan);
    double stop = ticks * base;
    for (int i = 0; i < n_fmus; i++) check(&fmus[i], "fmi2SetupExperiment", fmus[i].setup(fmus[i].c, 0, 0.0, 0.0, 1, stop), 0.0);
    for (int i = 0; i < n_fmus; i++) check(&fmus[i], "fmi2EnterInitializationMode", fmus[i].enter(fmus[i].c), 0.0);
    run_ops(0, 1, 0.0);
    run_ops(0, 1, 0.0);
    for (int i = 0; i < n_fmus; i++) check(&fmus[i], "fmi2ExitInitializationMode", fmus[i].exit_(fmus[i].c), 0.0);
    for (long k = 0; k <= ticks; k++) {
        double t = k * base;
        run_ops((int)k, 0, t);
        if (k % every == 0) {
            printf("%.17g", t);
            for (int r = 0; r < n_record; r++) printf(" %.17g", slots[record[r]]);
            printf("\n");
        }
        if (k == ticks) break;
        for (int i = 0; i < n_fmus; i++)
            if (k % fmus[i].decimation == 0)
                check(&fmus[i], "fmi2DoStep", fmus[i].doStep(fmus[i].c, t, fmus[i].decimation * base, 1), t);
    }
    for (int i = 0; i < n_fmus; i++) {
        fmus[i].terminate(fmus[i].c);
        fmus[i].freeInstance(fmus[i].c);
    }
    return 0;
}
