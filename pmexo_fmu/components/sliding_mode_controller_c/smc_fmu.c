/* SlidingModeControllerC: the FMI 2.0 co-simulation interface of the sliding-mode law in
 * smc_law.c, with no dependency beyond the C library and libm.
 *
 * It behaves as the Python FMU SlidingModeController does (pmexo_fmu/components/shared/base.py,
 * PmexoSlave and SampledSlave; pmexo_fmu/components/sliding_mode_controller/slave.py):
 * - sampled every `period` s from the start time with zero-order hold: at a communication
 *   point on a sample instant the outputs are computed from the inputs of that instant
 *   (direct feedthrough); between samples they hold; the state a sample produced (the flow
 *   directions and the integral of e) is committed when the step from that instant is taken;
 * - a communication step that does not divide the period, or is longer than it, is warned
 *   of once, at the first step;
 * - bad input (non-finite, outside the model's range), a bad parameter, an unknown value
 *   reference or a misuse of the calling sequence is logged with the same message as the
 *   Python FMU's (naming the FMU, the instance, the variable, the time and the value), and
 *   the next fmi2DoStep returns fmi2Discard: never a crash, never a value taken silently.
 * The variables, their value references, ranges and start values come from smc_model.h,
 * which the build generates from the Python FMU's declarations. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pmexo_fmi2.h"
#define SMC_MODEL_TABLES
#include "smc_law.h"

#define N_FAULTS 80
#define FAULT_TEXT (SMC_MESSAGE + 256)

typedef struct {
    char key[48];
    char text[FAULT_TEXT];
} Fault;

typedef struct {
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    char *name;
    int logging;
    /* the variables */
    double r[SMC_N_REAL + 1];
    int iv[SMC_N_INTEGER + 1];
    int bv[SMC_N_BOOLEAN + 1];
    char *sv[SMC_N_STRING + 1];
    /* PmexoSlave */
    int mode, dirty, configured, stepped, warned_rate;
    double time;
    Fault faults[N_FAULTS];
    int n_faults;
    SmcParams params;
    /* SampledSlave */
    double start, next_sample, computed_at, period;
    int has_computed_at, rate_checked, has_pending;
    int pending_modes[2];
    double pending_integral;
    /* SlidingModeController */
    int modes[2];
    double integral;
    /* what fmi2GetRealStatus and fmi2GetBooleanStatus answer */
    double last_successful_time;
    int terminated_flag;
    int misused; /* this call was a misuse: it answers fmi2Error (PmexoSlave._refuse_call) */
    int has_stop;
    double stop; /* the stop time fmi2SetupExperiment gave, if it gave one: no step ends after it */
    void *next_live; /* the registry of live instances (below) */
} Instance;

#define PMEXO_MODEL_NAME SMC_MODEL_NAME
#define PMEXO_GUID SMC_GUID
#define PMEXO_REPR smc_repr
#include "pmexo_fmi2_common.h" /* live(), put(), log_status() and the FMI functions both C FMUs share */

/* -- text ------------------------------------------------------------------------------------ */

static const char *repr_text(const char *s, char *buf, size_t size) { /* Python's repr of a str */
    size_t n = 0;
    char q = strchr(s, '\'') && !strchr(s, '"') ? '"' : '\'';
    if (size < 8) return "''";
    buf[n++] = q;
    for (; *s && n + 6 < size; s++) {
        unsigned char ch = (unsigned char)*s;
        if (ch == '\\' || ch == (unsigned char)q) {
            buf[n++] = '\\';
            buf[n++] = (char)ch;
        }
        else if (ch == '\n') { buf[n++] = '\\'; buf[n++] = 'n'; }
        else if (ch == '\t') { buf[n++] = '\\'; buf[n++] = 't'; }
        else if (ch == '\r') { buf[n++] = '\\'; buf[n++] = 'r'; }
        else if (ch < 32 || ch == 127) n += (size_t)sprintf(buf + n, "\\x%02x", ch);
        else buf[n++] = (char)ch;
    }
    buf[n++] = q;
    buf[n] = '\0';
    return buf;
}

/* -- logging and faults (PmexoSlave._log, _warn_once, _fault) ----------------------------------- */

static int fault_index(const Instance *in, const char *key) {
    int i;
    for (i = 0; i < in->n_faults; i++)
        if (strcmp(in->faults[i].key, key) == 0) return i;
    return -1;
}

static void fault(Instance *in, const char *key, const char *text) {
    int i = fault_index(in, key);
    if (i < 0 && in->n_faults < N_FAULTS) {
        i = in->n_faults++;
        put(in->faults[i].key, sizeof in->faults[i].key, "%s", key);
    }
    if (i >= 0) put(in->faults[i].text, FAULT_TEXT, "%s", text);
    log_status(in, fmi2Error, text);
}

static void pop_fault(Instance *in, const char *key) {
    int i = fault_index(in, key);
    if (i < 0) return;
    memmove(in->faults + i, in->faults + i + 1, (size_t)(in->n_faults - i - 1) * sizeof(Fault));
    in->n_faults--;
}

/* -- the instance's life --------------------------------------------------------------------- */

static void set_defaults(Instance *in) {
    int vr;
    for (vr = 0; vr < SMC_N_VARIABLES; vr++) {
        const SmcVariable *v = &SMC_VARIABLES[vr];
        switch (v->type) {
        case SMC_REAL: in->r[v->index] = v->start; break;
        case SMC_INTEGER: in->iv[v->index] = (int)v->start; break;
        case SMC_BOOLEAN: in->bv[v->index] = v->start != 0.0; break;
        default:
            free(in->sv[v->index]);
            in->sv[v->index] = copy_text(v->start_text);
        }
    }
    in->mode = M_INSTANTIATED;
    in->dirty = 1;
    in->configured = in->stepped = in->warned_rate = 0;
    in->time = 0.0;
    in->n_faults = 0;
    in->start = in->next_sample = 0.0;
    in->computed_at = 0.0;
    in->has_computed_at = in->rate_checked = in->has_pending = 0;
    in->period = NAN;
    in->modes[0] = in->modes[1] = 1;
    in->integral = 0.0;
    in->last_successful_time = 0.0;
    in->terminated_flag = 0;
}

static int saturation_code(const char *text) {
    int i;
    for (i = 0; i < 3; i++)
        if (strcmp(text, SMC_SATURATIONS[i]) == 0) return i;
    return -1;
}

/* SampledSlave._configure_safely: the parameters checked as the Python classes check them */
static void configure(Instance *in) {
    char message[SMC_MESSAGE], text[FAULT_TEXT], sat_repr[128];
    smc_params_from_variables(&in->params, in->r, in->iv, in->bv);
    in->params.saturation = saturation_code(in->sv[SMC_S_saturation]);
    repr_text(in->sv[SMC_S_saturation], sat_repr, sizeof sat_repr);
    if (smc_check_params(&in->params, sat_repr, message)) {
        put(text, sizeof text, "invalid parameters: %s", message);
        fault(in, "parameters", text);
        return;
    }
    in->configured = 1;
    pop_fault(in, "parameters");
    in->period = in->params.period;
}

static int at_sample(const Instance *in) { return in->time >= in->next_sample - 1e-6 * in->period; }

/* SlidingModeController.sample through SampledSlave.compute_outputs; -1 with the message */
static int compute_outputs(Instance *in, char message[SMC_MESSAGE]) {
    SmcReference ref;
    SmcOutput u;
    const double *r = in->r;
    if (!at_sample(in)) return 0; /* zero-order hold between samples */
    ref.theta = r[SMC_R_theta_ref];
    ref.dtheta = r[SMC_R_dtheta_ref];
    ref.ddtheta = r[SMC_R_ddtheta_ref];
    ref.dddtheta = r[SMC_R_dddtheta_ref];
    ref.P0 = r[SMC_R_P0_ref];
    ref.dP0 = r[SMC_R_dP0_ref];
    if (smc_control(r[SMC_R_theta], r[SMC_R_dtheta], r[SMC_R_P_F], r[SMC_R_P_E], &ref, &in->params, in->modes,
                    r[SMC_R_ddtheta], in->integral, &u, message))
        return -1;
    in->r[SMC_R_A_F] = u.A_F;
    in->r[SMC_R_A_E] = u.A_E;
    in->r[SMC_R_U_F] = u.U_F;
    in->r[SMC_R_U_E] = u.U_E;
    in->r[SMC_R_sigma1] = u.sigma1;
    in->r[SMC_R_sigma2] = u.sigma2;
    in->r[SMC_R_e_integral] = in->integral;
    in->has_pending = 1;
    in->pending_modes[0] = u.inflating_F;
    in->pending_modes[1] = u.inflating_E;
    in->pending_integral = u.integral;
    in->has_computed_at = 1;
    in->computed_at = in->time;
    return 0;
}

/* PmexoSlave._refresh */
static void refresh(Instance *in) {
    char message[SMC_MESSAGE], text[FAULT_TEXT], t[32];
    if (!in->configured) configure(in);
    if (in->configured && compute_outputs(in, message)) {
        put(text, sizeof text, "computing outputs at t = %s s failed: %s", fmt_time(in->time, t), message);
        fault(in, "outputs", text);
    }
    else
        pop_fault(in, "outputs");
    in->dirty = 0;
}

/* -- FMI functions ----------------------------------------------------------------------------- */

FMI2_EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid,
                                          fmi2String resources, const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *in = new_instance(instanceName, fmuType, guid, functions, loggingOn);
    (void)resources;
    (void)visible;
    if (!in) return NULL;
    set_defaults(in);
    register_live(in);
    return in;
}

FMI2_EXPORT void fmi2FreeInstance(fmi2Component c) {
    Instance *in = live(c, "fmi2FreeInstance");
    int i;
    if (!in) return;
    unregister_live(in);
    for (i = 0; i < SMC_N_STRING; i++) free(in->sv[i]);
    free(in->name);
    free(in);
}

FMI2_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                           fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *in = live(c, "fmi2SetupExperiment");
    if (!in) return fmi2Error;
    if (setup_experiment(in, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime))
        in->next_sample = startTime;
    return answer(in);
}

FMI2_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *in = live(c, "fmi2ExitInitializationMode");
    if (!in) return fmi2Error;
    if (!exit_initialization(in)) return answer(in);
    configure(in);
    in->dirty = 1;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2Reset(fmi2Component c) {
    Instance *in = live(c, "fmi2Reset");
    if (!in) return fmi2Error;
    set_defaults(in);
    return fmi2OK;
}

/* FmiState._refuse_get: no values to read before fmi2EnterInitializationMode (FMI 2.0) */
static int refused_get(Instance *in, const char *kind, size_t n) {
    char text[160];
    if (in->mode != M_INSTANTIATED || n == 0) return 0;
    put(text, sizeof text, "fmi2Get%s in instantiated mode: values are read from fmi2EnterInitializationMode on "
        "(call ignored)", kind);
    refuse_call(in, text);
    return 1;
}

/* PmexoSlave._checked: a reference of no variable, of another type, or not settable */
static int checked(Instance *in, const fmi2ValueReference vr[], size_t n, int type, const char *kind, int setting) {
    static const char *const causalities[] = {"input", "output", "parameter"};
    char text[FAULT_TEXT], what[160], t[32];
    size_t i;
    for (i = 0; i < n; i++) {
        const SmcVariable *v = vr[i] < SMC_N_VARIABLES ? &SMC_VARIABLES[vr[i]] : NULL;
        if (v && v->type == type && !(setting && v->causality == SMC_OUTPUT)) continue;
        if (!v)
            put(what, sizeof what, "no variable");
        else if (v->type != type)
            put(what, sizeof what, "variable '%s' is not %s", v->name, kind);
        else
            put(what, sizeof what, "'%s' is an %s: it cannot be set", v->name, causalities[v->causality]);
        put(text, sizeof text, "fmi2Get/Set%s with value reference %u: %s (at t = %s s)", kind, vr[i], what,
                 fmt_time(in->time, t));
        fault(in, "value_reference", text);
        refuse_call(in, NULL);
        return 0;
    }
    return 1;
}

/* the parameter setters' common refusal: fixed once initialization has ended */
static int parameter_fixed(Instance *in, const SmcVariable *v, const char *value_repr) {
    char text[FAULT_TEXT], t[32];
    if (in->mode != M_STEPPING && in->mode != M_TERMINATED) return 0;
    put(text, sizeof text, "parameter %s is fixed: it can be set before initialization ends, not at t = %s s "
             "(value %s ignored)", v->name, fmt_time(in->time, t), value_repr);
    fault(in, v->name, text);
    refuse_call(in, NULL);
    return 1;
}

static void parameter_set(Instance *in) {
    in->configured = 0;
    in->dirty = 1;
}

FMI2_EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Instance *in = live(c, "fmi2SetReal");
    char text[FAULT_TEXT], rv[40], t[32];
    size_t i;
    int accepted = 0;
    if (!in) return fmi2Error;
    if (!checked(in, vr, n, SMC_REAL, "Real", 1)) return answer(in);
    for (i = 0; i < n; i++) {
        const SmcVariable *v = &SMC_VARIABLES[vr[i]];
        double x = value[i];
        if (v->causality == SMC_INPUT) {
            if (!isfinite(x)) {
                put(text, sizeof text, "input %s = %s at t = %s s is not finite", v->name, smc_repr(x, rv),
                         fmt_time(in->time, t));
                fault(in, v->name, text);
            }
            else if (x < v->min || x > v->max) {
                put(text, sizeof text, "input %s = %s at t = %s s is outside the model's range %s", v->name,
                         smc_repr(x, rv), fmt_time(in->time, t), v->bounds);
                fault(in, v->name, text);
            }
            else {
                in->r[v->index] = x;
                pop_fault(in, v->name);
                accepted = 1;
            }
        }
        else if (!parameter_fixed(in, v, smc_repr(x, rv))) {
            if (!isfinite(x) || x < v->min || x > v->max) {
                put(text, sizeof text, "parameter %s = %s is outside its range %s", v->name, smc_repr(x, rv),
                         v->bounds);
                fault(in, v->name, text);
            }
            else {
                in->r[v->index] = x;
                parameter_set(in);
            }
        }
    }
    if (accepted) in->dirty = 1;
    return answer(in);
}

FMI2_EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                      const fmi2Integer value[]) {
    Instance *in = live(c, "fmi2SetInteger");
    char rv[32];
    size_t i;
    if (!in) return fmi2Error;
    if (!checked(in, vr, n, SMC_INTEGER, "Integer", 1)) return answer(in);
    for (i = 0; i < n; i++) {
        const SmcVariable *v = &SMC_VARIABLES[vr[i]];
        sprintf(rv, "%d", value[i]);
        if (parameter_fixed(in, v, rv)) continue;
        in->iv[v->index] = value[i];
        parameter_set(in);
    }
    return answer(in);
}

FMI2_EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                      const fmi2Boolean value[]) {
    Instance *in = live(c, "fmi2SetBoolean");
    size_t i;
    if (!in) return fmi2Error;
    if (!checked(in, vr, n, SMC_BOOLEAN, "Boolean", 1)) return answer(in);
    for (i = 0; i < n; i++)
        if (value[i] != fmi2True && value[i] != fmi2False) {
            char text[160];
            put(text, sizeof text, "fmi2SetBoolean with value reference %u: %d is neither fmi2True (1) nor fmi2False "
                "(0) (call ignored)", vr[i], (int)value[i]);
            refuse_call(in, text);
            return answer(in);
        }
    for (i = 0; i < n; i++) {
        const SmcVariable *v = &SMC_VARIABLES[vr[i]];
        if (parameter_fixed(in, v, value[i] ? "True" : "False")) continue;
        in->bv[v->index] = value[i] != 0;
        parameter_set(in);
    }
    return answer(in);
}

FMI2_EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                     const fmi2String value[]) {
    Instance *in = live(c, "fmi2SetString");
    char rv[FAULT_TEXT / 2];
    size_t i;
    if (!in) return fmi2Error;
    if (!checked(in, vr, n, SMC_STRING, "String", 1)) return answer(in);
    for (i = 0; i < n; i++) {
        const SmcVariable *v = &SMC_VARIABLES[vr[i]];
        char *copy;
        if (parameter_fixed(in, v, repr_text(value[i] ? value[i] : "", rv, sizeof rv))) continue;
        copy = copy_text(value[i]);
        if (!copy) return fmi2Error;
        free(in->sv[v->index]);
        in->sv[v->index] = copy;
        parameter_set(in);
    }
    return answer(in);
}

FMI2_EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Instance *in = live(c, "fmi2GetReal");
    size_t i;
    if (!in) return fmi2Error;
    if (refused_get(in, "Real", n) || !checked(in, vr, n, SMC_REAL, "Real", 0)) {
        for (i = 0; i < n; i++) value[i] = NAN;
        return answer(in);
    }
    if (in->dirty)
        for (i = 0; i < n; i++)
            if (SMC_VARIABLES[vr[i]].causality == SMC_OUTPUT) {
                refresh(in); /* an output read after an input changed is of this instant */
                break;
            }
    for (i = 0; i < n; i++) value[i] = in->r[SMC_VARIABLES[vr[i]].index];
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]) {
    Instance *in = live(c, "fmi2GetInteger");
    size_t i;
    if (!in) return fmi2Error;
    if (refused_get(in, "Integer", n) || !checked(in, vr, n, SMC_INTEGER, "Integer", 0)) {
        for (i = 0; i < n; i++) value[i] = 0;
        return answer(in);
    }
    for (i = 0; i < n; i++) value[i] = in->iv[SMC_VARIABLES[vr[i]].index];
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]) {
    Instance *in = live(c, "fmi2GetBoolean");
    size_t i;
    if (!in) return fmi2Error;
    if (refused_get(in, "Boolean", n) || !checked(in, vr, n, SMC_BOOLEAN, "Boolean", 0)) {
        for (i = 0; i < n; i++) value[i] = fmi2False;
        return answer(in);
    }
    for (i = 0; i < n; i++) value[i] = in->bv[SMC_VARIABLES[vr[i]].index];
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    Instance *in = live(c, "fmi2GetString");
    size_t i;
    if (!in) return fmi2Error;
    if (refused_get(in, "String", n) || !checked(in, vr, n, SMC_STRING, "String", 0)) {
        for (i = 0; i < n; i++) value[i] = "";
        return answer(in);
    }
    for (i = 0; i < n; i++) value[i] = in->sv[SMC_VARIABLES[vr[i]].index];
    return fmi2OK;
}

/* SampledSlave.do_step's check of the communication step against the sampling period */
static void check_rate(Instance *in, double h) {
    char text[FAULT_TEXT], a[32], b[32], f1[32], f2[32];
    double period = in->params.period, n = h > 0 ? period / h : 0.0;
    in->rate_checked = 1;
    if (n > 0 && fabs(n - floor(n + 0.5)) > 1e-6 && h < period) {
        int steps = (int)ceil(n - 1e-6);
        sprintf(a, "%g", h);
        sprintf(b, "%g", period);
        sprintf(f1, "%g", 1.0 / period);
        put(text, sizeof text, "communication step %s s does not divide the sampling period %s s: each sample "
                 "is taken at the first communication point at or after its instant, up to %s s late (%d or %d steps "
                 "apart; %s Hz on average) (reported once)", a, b, a, steps - 1, steps, f1);
    }
    else if (h > period * (1 + 1e-6)) {
        sprintf(a, "%g", h);
        sprintf(b, "%g", period);
        sprintf(f1, "%g", 1.0 / h);
        sprintf(f2, "%g", 1.0 / period);
        put(text, sizeof text, "communication step %s s is longer than the sampling period %s s: this instance "
                 "samples once per step, at %s Hz instead of %s Hz (reported once)", a, b, f1, f2);
    }
    else
        return;
    if (!in->warned_rate) {
        in->warned_rate = 1;
        log_status(in, fmi2Warning, text);
    }
}

/* PmexoSlave.do_step with SampledSlave's: 1 if the step was taken */
static int do_step(Instance *in, double t, double h) {
    char buf[FAULT_TEXT], text[4 * FAULT_TEXT], message[SMC_MESSAGE], ts[32];
    const char *why;
    int i;
    size_t len;
    if (!in->rate_checked && in->configured && in->mode == M_STEPPING) check_rate(in, h);
    why = step_misuse(in, t, h, buf, sizeof buf);
    if (why) {
        put(text, sizeof text, "%s: step refused", why);
        refuse_call(in, text);
        in->dirty = at_sample(in);
        return 0;
    }
    if (in->dirty) refresh(in);
    if (in->n_faults) {
        len = (size_t)put(text, sizeof text, "step at t = %s s discarded: ", fmt_time(t, ts));
        for (i = 0; i < in->n_faults && len < sizeof text; i++)
            len += (size_t)put(text + len, sizeof text - len, "%s%s", i ? "; " : "", in->faults[i].text);
        log_status(in, fmi2Discard, text);
        in->dirty = at_sample(in);
        return 0;
    }
    /* SampledSlave.advance */
    if (at_sample(in)) {
        if (!(in->has_computed_at && in->computed_at == in->time) && compute_outputs(in, message)) {
            put(text, sizeof text, "step at t = %s s failed: %s", fmt_time(t, ts), message);
            fault(in, "step", text);
            in->dirty = at_sample(in);
            return 0;
        }
        if (in->has_pending) { /* the flow directions and the integral of e after this sample */
            in->modes[0] = in->pending_modes[0];
            in->modes[1] = in->pending_modes[1];
            in->integral = in->pending_integral;
        }
        in->next_sample = in->start + (floor((in->time - in->start) / in->period + 1e-6) + 1) * in->period;
    }
    in->stepped = 1;
    in->time = t + h;
    in->dirty = at_sample(in);
    return 1;
}

FMI2_EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *in = live(c, "fmi2DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!in) return fmi2Error;
    if (do_step(in, t, h)) {
        in->last_successful_time = t + h;
        return fmi2OK;
    }
    if (in->misused) return answer(in); /* a misused call: fmi2Error, the step status untouched */
    in->last_successful_time = t;
    in->terminated_flag = 1;
    return fmi2Discard;
}
