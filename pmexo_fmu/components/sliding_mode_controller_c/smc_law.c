/* The sliding-mode law (see smc_law.h). Each function names the Python function of
 * pmexo_fmu/components it ports; the expressions keep Python's order of operations. */
#include "smc_law.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* snprintf, truncating quietly: a message longer than its buffer is cut, never overrun */
static int put(char *dst, size_t size, const char *format, ...) {
    va_list args;
    int n;
    va_start(args, format);
    n = vsnprintf(dst, size, format, args);
    va_end(args);
    return n < 0 ? 0 : (size_t)n >= size ? (int)(size ? size - 1 : 0) : n;
}

/* -- Python's float repr and the messages of ModelDomainError and ParameterError ------------ */

const char *smc_repr(double x, char *buf) {
    char digits[40], tmp[40];
    int prec, exp10, n, i, neg;
    const char *mant;
    char *e;
    if (x != x) return strcpy(buf, "nan");
    if (x == HUGE_VAL) return strcpy(buf, "inf");
    if (x == -HUGE_VAL) return strcpy(buf, "-inf");
    /* the shortest mantissa that reads back as x */
    for (prec = 1; prec <= 17; prec++) {
        sprintf(tmp, "%.*e", prec - 1, x);
        if (strtod(tmp, NULL) == x) break;
    }
    neg = tmp[0] == '-';
    mant = tmp + neg;
    e = strchr(tmp, 'e');
    exp10 = atoi(e + 1);
    n = 0;
    for (i = 0; mant + i < e; i++)
        if (mant[i] != '.') digits[n++] = mant[i];
    while (n > 1 && digits[n - 1] == '0') n--;
    digits[n] = '\0';
    e = buf;
    if (neg) *e++ = '-';
    if (exp10 >= -5 + 1 && exp10 < 16) { /* Python's repr: positional for 1e-4 <= |x| < 1e16 */
        if (exp10 < 0) {
            *e++ = '0';
            *e++ = '.';
            for (i = 0; i < -exp10 - 1; i++) *e++ = '0';
            for (i = 0; i < n; i++) *e++ = digits[i];
        }
        else {
            for (i = 0; i <= exp10; i++) *e++ = i < n ? digits[i] : '0';
            *e++ = '.';
            if (n > exp10 + 1)
                for (i = exp10 + 1; i < n; i++) *e++ = digits[i];
            else
                *e++ = '0';
        }
        *e = '\0';
    }
    else {
        *e++ = digits[0];
        if (n > 1) {
            *e++ = '.';
            for (i = 1; i < n; i++) *e++ = digits[i];
        }
        sprintf(e, "e%c%02d", exp10 < 0 ? '-' : '+', abs(exp10));
    }
    return buf;
}

static int domain_error(char *message, const char *component, const char *variable, double value,
                        const char *requirement) {
    char v[40];
    put(message, SMC_MESSAGE, "%s.%s = %s is outside the model's range: %s", component, variable,
             smc_repr(value, v), requirement);
    return -1;
}

static int parameter_error(char *message, const char *owner, const char *name, const char *value,
                           const char *requirement) {
    put(message, SMC_MESSAGE, "%s.%s = %s is invalid: %s", owner, name, value, requirement);
    return -1;
}

#define REQUIRE(owner, name, ok, requirement) \
    do { \
        if (!(ok)) return parameter_error(message, owner, #name, smc_repr(p->name, v), requirement); \
    } while (0)

int smc_check_params(const SmcParams *p, const char *saturation_repr, char message[SMC_MESSAGE]) {
    char v[40];
    /* GasParams */
    REQUIRE("GasParams", gamma, p->gamma > 1.0, "must be > 1");
    REQUIRE("GasParams", R, p->R > 0.0, "must be > 0 J/(kg K)");
    REQUIRE("GasParams", T, p->T > 0.0, "must be > 0 K");
    REQUIRE("GasParams", P_atm, p->P_atm > 0.0, "must be > 0 Pa");
    /* ValveParams (the controller's ideal valve: its voltage map keeps the defaults) */
    REQUIRE("ValveParams", A_max, p->A_max > 0.0, "must be > 0 m^2");
    REQUIRE("ValveParams", P_s, 0.0 < p->P_s && p->P_s <= SMC_P_GAUGE_MAX, SMC_P_S_REQUIREMENT);
    REQUIRE("ValveParams", C_f, 0.0 < p->C_f && p->C_f <= 1.0, "must be in (0, 1]");
    REQUIRE("ValveParams", C_r, 0.0 < p->C_r && p->C_r < 1.0, "must be in (0, 1)");
    REQUIRE("ValveParams", laminar_ratio, p->C_r < p->laminar_ratio && p->laminar_ratio <= 1.0,
            "must be in (C_r, 1]");
    /* MuscleGeometry */
    REQUIRE("MuscleGeometry", r, p->r > 0.0, "must be > 0 m");
    REQUIRE("MuscleGeometry", a3, p->a3 > 0.0, "must be > 0 m^3 (volume at zero contraction)");
    if (!(p->muscles_per_side >= 1)) {
        sprintf(v, "%d", p->muscles_per_side);
        return parameter_error(message, "MuscleGeometry", "muscles_per_side", v, "must be an integer >= 1");
    }
    /* ForceParams */
    if (p->k_switch_continuous)
        REQUIRE("ForceParams", K1_low, p->K1_low != p->K1_high,
                "the K(P) pieces must not be parallel for a continuous switch");
    /* LoadParams */
    REQUIRE("LoadParams", J, p->J > 0.0, "must be > 0 kg m^2");
    REQUIRE("LoadParams", xi, p->xi >= 0.0, "must be >= 0 N m s/rad");
    REQUIRE("LoadParams", G, p->G >= 0.0, "must be >= 0 N m");
    REQUIRE("LoadParams", stop_flexion, p->stop_flexion > p->stop_extension, "must be above stop_extension");
    REQUIRE("LoadParams", stop_stiffness, p->stop_stiffness >= 0.0, "must be >= 0 N m/rad");
    REQUIRE("LoadParams", stop_damping, p->stop_damping >= 0.0, "must be >= 0 N m s/rad");
    /* ControllerParams */
    REQUIRE("ControllerParams", lam, p->lam > 0.0, "must be > 0");
    REQUIRE("ControllerParams", k1, p->k1 > 0.0, "must be > 0");
    REQUIRE("ControllerParams", phi1, p->phi1 > 0.0, "must be > 0");
    REQUIRE("ControllerParams", k2, p->k2 > 0.0, "must be > 0");
    REQUIRE("ControllerParams", phi2, p->phi2 > 0.0, "must be > 0");
    REQUIRE("ControllerParams", period, p->period > 0.0, "must be > 0");
    REQUIRE("ControllerParams", integral_limit, p->integral_limit >= 0.0, "must be >= 0 rad s (0: no anti-windup)");
    if (p->saturation < 0)
        return parameter_error(message, "ControllerParams", "saturation", saturation_repr, SMC_SATURATION_REQUIREMENT);
    REQUIRE("ControllerParams", J_plant_min, p->J_plant_min > 0.0,
            "must be > 0 kg m^2 (the lightest plant the robust gain serves: the mechanism alone)");
    REQUIRE("ControllerParams", J_plant_max, p->J_plant_max >= p->J_plant_min,
            "must be >= J_plant_min kg m^2 (the heaviest strapped leg, from its subject's height and weight)");
    return 0;
}

/* -- Python's min and max: the first argument unless the second is strictly beyond it ---- */

static double pymin(double a, double b) { return b < a ? b : a; }
static double pymax(double a, double b) { return b > a ? b : a; }

/* -- force.py -------------------------------------------------------------------------------- */

static double switch_bar(const SmcParams *p) {
    if (!p->k_switch_continuous) return p->k_switch_bar;
    return (p->K0_high - p->K0_low) / (p->K1_low - p->K1_high);
}

static void stiffness(double p_bar, const SmcParams *p, double *K, double *dK) {
    if (p_bar <= switch_bar(p)) {
        *K = p->K0_low + p->K1_low * p_bar;
        *dK = p->K1_low;
    }
    else {
        *K = p->K0_high + p->K1_high * p_bar;
        *dK = p->K1_high;
    }
}

static void damping(double p_bar, int inflating, const SmcParams *p, double *B, double *dB) {
    if (inflating) {
        *B = p->B0_inflation + p->B1_inflation * p_bar;
        *dB = p->B1_inflation;
    }
    else {
        *B = p->B0_deflation + p->B1_deflation * p_bar;
        *dB = p->B1_deflation;
    }
}

static double force_law(double P, double x, double dx, int inflating, const SmcParams *p) {
    double pb = P / SMC_PA_PER_BAR, K, dK, B, dB;
    stiffness(pb, p, &K, &dK);
    damping(pb, inflating, p, &B, &dB);
    return p->F0 + p->F1 * pb + B * dx + K * x;
}

static double force_law_dP(double P, double x, double dx, int inflating, const SmcParams *p) {
    double pb = P / SMC_PA_PER_BAR, K, dK, B, dB;
    stiffness(pb, p, &K, &dK);
    damping(pb, inflating, p, &B, &dB);
    return (p->F1 + dB * dx + dK * x) / SMC_PA_PER_BAR;
}

static int flow_mode(double mdot, int previous) {
    if (mdot > 0.0) return 1;
    if (mdot < 0.0) return 0;
    return previous;
}

/* -- pressure.py ----------------------------------------------------------------------------- */

static int muscle_volume(double x, const SmcParams *p, double *V, char *message) {
    *V = p->muscles_per_side * ((p->a1 * x + p->a2) * x + p->a3);
    if (!(*V > 0.0))
        return domain_error(message, "muscle_pressure", "x", x,
                            "the volume fit of eq 9 is not positive at this contraction");
    return 0;
}

static double volume_rate(double x, double dx, const SmcParams *p) {
    return p->muscles_per_side * (2.0 * p->a1 * x + p->a2) * dx;
}

/* -- valve.py -------------------------------------------------------------------------------- */

static double unchoked(double ratio, double p_up, const SmcParams *p) {
    double g = p->gamma;
    double root = pow(ratio, 2.0 / g) - pow(ratio, (g + 1.0) / g);
    return p->C_f * p_up * sqrt(2.0 * g / (p->R * p->T * (g - 1.0))) * sqrt(pymax(root, 0.0));
}

static int flow_function(double p_up, double p_down, const SmcParams *p, double *lam, char *message) {
    double ratio, g, b;
    char v[40], req[96];
    if (!(p_down > 0.0)) return domain_error(message, "valve", "p_down_abs", p_down, "absolute pressure must be > 0 Pa");
    if (p_up < p_down) {
        put(req, sizeof req, "must be >= p_down_abs = %s", smc_repr(p_down, v));
        return domain_error(message, "valve", "p_up_abs", p_up, req);
    }
    ratio = p_down / p_up;
    g = p->gamma;
    if (ratio <= p->C_r) {
        *lam = p->C_f * p_up * sqrt(g / (p->R * p->T)) * pow(2.0 / (g + 1.0), (g + 1.0) / (2.0 * (g - 1.0)));
        return 0;
    }
    b = p->laminar_ratio;
    if (ratio <= b)
        *lam = unchoked(ratio, p_up, p);
    else
        *lam = unchoked(b, p_up, p) * (1.0 - ratio) / (1.0 - b);
    return 0;
}

static double saturate_area(double A, const SmcParams *p) { return pymax(-p->A_max, pymin(p->A_max, A)); }

static double valve_voltage(double A, const SmcParams *p) {
    double band = SMC_CENTER_BAND * p->A_max, U;
    if (A > band)
        U = SMC_U_SLOPE * A + SMC_U_OPEN;
    else if (A < -band)
        U = SMC_U_SLOPE * A + SMC_U_EXHAUST;
    else
        U = SMC_U_CENTER_SLOPE * A + SMC_U_CENTER;
    return pymax(SMC_U_MIN, pymin(SMC_U_MAX, U));
}

/* -- controller.py --------------------------------------------------------------------------- */

typedef struct {
    double a, da_dtheta, da_ddtheta, da_dP_F, da_dP_E, f_F, f_E, g_F, g_E;
} ModelTerms;

static double gravity_torque(double theta, const SmcParams *p) { return -p->G * sin(theta - p->theta_h); }

static int model_terms(double theta, double dtheta, double P_F, double P_E, int inflating_F, int inflating_E,
                       const SmcParams *p, ModelTerms *t, char *message) {
    double n = (double)p->muscles_per_side, r = p->r;
    double x_F = r * (theta - p->theta_F0), x_E = r * (p->theta_E0 - theta);
    double dx_F = r * dtheta, dx_E = -r * dtheta;
    double LF = force_law(P_F, x_F, dx_F, inflating_F, p), LE = force_law(P_E, x_E, dx_E, inflating_E, p);
    double cF = (p->cable_slack && LF < 0.0) ? 0.0 : 1.0, cE = (p->cable_slack && LE < 0.0) ? 0.0 : 1.0;
    double tau = n * r * (cF * LF - cE * LE), pF, pE, K_F, K_E, B_F, B_E, dK, dB, V_F, V_E, g;
    t->a = (tau - p->xi * dtheta + gravity_torque(theta, p)) / p->J;
    if (cF == 0.0 && cE == 0.0) cF = cE = 1.0;
    pF = P_F / SMC_PA_PER_BAR;
    pE = P_E / SMC_PA_PER_BAR;
    stiffness(pF, p, &K_F, &dK);
    stiffness(pE, p, &K_E, &dK);
    damping(pF, inflating_F, p, &B_F, &dB);
    damping(pE, inflating_E, p, &B_E, &dB);
    t->da_dtheta = (n * r * r * (cF * K_F + cE * K_E) - p->G * cos(theta - p->theta_h)) / p->J;
    t->da_ddtheta = (n * r * r * (cF * B_F + cE * B_E) - p->xi) / p->J;
    t->da_dP_F = n * r * cF * force_law_dP(P_F, x_F, dx_F, inflating_F, p) / p->J;
    t->da_dP_E = -n * r * cE * force_law_dP(P_E, x_E, dx_E, inflating_E, p) / p->J;
    if (muscle_volume(x_F, p, &V_F, message) || muscle_volume(x_E, p, &V_E, message)) return -1;
    g = p->gamma;
    t->f_F = -g * (P_F + p->P_atm) * volume_rate(x_F, dx_F, p) / V_F;
    t->f_E = -g * (P_E + p->P_atm) * volume_rate(x_E, dx_E, p) / V_E;
    t->g_F = g * p->R * p->T / V_F;
    t->g_E = g * p->R * p->T / V_E;
    return 0;
}

static double sat(double s) { return pymax(-1.0, pymin(1.0, s)); }

static int area_for_flow(double mdot, double P, const SmcParams *p, double *A, char *message) {
    double pa, p_up, p_down, sign, lam;
    *A = 0.0;
    if (mdot == 0.0) return 0;
    pa = P + p->P_atm;
    if (mdot > 0.0) {
        p_up = p->P_s + p->P_atm;
        p_down = pa;
        sign = 1.0;
    }
    else {
        p_up = pa;
        p_down = p->P_atm;
        sign = -1.0;
    }
    if (!(p_up > p_down && p_down > 0.0)) return 0;
    if (flow_function(p_up, p_down, p, &lam, message)) return -1;
    if (lam <= 0.0) {
        *A = sign * p->A_max;
        return 0;
    }
    *A = saturate_area(mdot / lam, p);
    return 0;
}

static int flow_box(double P, const SmcParams *p, double box[2], char *message) {
    double pa = P + p->P_atm, p_s, lam;
    char req[128], v[40];
    if (!(pa > 0.0)) {
        put(v, sizeof v, "%g", -p->P_atm);
        put(req, sizeof req, "must be above %s Pa gauge (a positive absolute pressure)", v);
        return domain_error(message, "controller", "P", P, req);
    }
    p_s = p->P_s + p->P_atm;
    box[1] = 0.0;
    if (p_s > pa) {
        if (flow_function(p_s, pa, p, &lam, message)) return -1;
        box[1] = p->A_max * lam;
    }
    box[0] = 0.0;
    if (pa > p->P_atm) {
        if (flow_function(pa, p->P_atm, p, &lam, message)) return -1;
        box[0] = -p->A_max * lam;
    }
    return 0;
}

static double clamp(double x, double lo, double hi) { return pymax(lo, pymin(hi, x)); }

static void allocate(double w_F, double w_E, const double box_F[2], const double box_E[2], double q3, double q4,
                     double v2, int saturation, double *out_F, double *out_E) {
    double loF = box_F[0], hiF = box_F[1], loE = box_E[0], hiE = box_E[1], a, b, f;
    if (loF <= w_F && w_F <= hiF && loE <= w_E && w_E <= hiE) {
        *out_F = w_F;
        *out_E = w_E;
        return;
    }
    if (saturation == SMC_SCALE) {
        double s = 1.0;
        if (w_F > hiF)
            s = pymin(s, hiF / w_F);
        else if (w_F < loF)
            s = pymin(s, loF / w_F);
        if (w_E > hiE)
            s = pymin(s, hiE / w_E);
        else if (w_E < loE)
            s = pymin(s, loE / w_E);
        *out_F = s * w_F;
        *out_E = s * w_E;
        return;
    }
    /* pressure: sigma2's line q3 w_F + q4 w_E = v2 crosses the box where w_F lies in [a, b] */
    a = pymax(loF, (v2 - q4 * hiE) / q3);
    b = pymin(hiF, (v2 - q4 * loE) / q3);
    if (a > b) {
        if (v2 > q3 * hiF + q4 * hiE) {
            *out_F = hiF;
            *out_E = hiE;
        }
        else {
            *out_F = loF;
            *out_E = loE;
        }
        return;
    }
    f = clamp(w_F, a, b);
    *out_F = f;
    *out_E = clamp((v2 - q3 * f) / q4, loE, hiE);
}

/* Python's tuple comparison of the candidates' keys: (miss,), (miss, 0) or (miss, 1, r2, r1). */
typedef struct {
    int n;
    double k[4];
} Key;

static int key_less(const Key *a, const Key *b) {
    int i;
    for (i = 0; i < a->n && i < b->n; i++) {
        if (a->k[i] < b->k[i]) return 1;
        if (a->k[i] > b->k[i]) return 0;
    }
    return a->n < b->n;
}

int smc_control(double theta, double dtheta, double P_F, double P_E, const SmcReference *ref,
                const SmcParams *p, const int previous_modes[2], double ddtheta_measured, double integral,
                SmcOutput *out, char message[SMC_MESSAGE]) {
    static const int all[4][2] = {{1, 1}, {1, 0}, {0, 1}, {0, 0}};
    int candidates[4][2], nc = 0, i, found = 0, allocated = p->saturation != SMC_CLIP;
    int measured = p->acceleration_measured, integral_surface = p->surface_integral;
    double lam = p->lam, e = theta - ref->theta, de = dtheta - ref->dtheta;
    double sigma2 = 0.5 * (P_F + P_E) - ref->P0, v2_rob = -p->k2 * sat(sigma2 / p->phi2);
    /* ControllerParams.gain_factor (D27): 1/zeta1 at the plants' geometric centre, or 1 */
    double gain_factor = p->robust_gain_eq49 ? sqrt(p->J_plant_min * p->J_plant_max) / p->J : 1.0;
    double box_F[2] = {0.0, 0.0}, box_E[2] = {0.0, 0.0}, last_det = 0.0;
    double best_F = 0.0, best_E = 0.0, best_sigma1 = 0.0, w_F, w_E, z_next;
    int best_mF = 1, best_mE = 1, mF, mE;
    Key best_key = {0, {0.0, 0.0, 0.0, 0.0}};
    char v[40];
    if (!isfinite(integral)) {
        return parameter_error(message, "smc_control", "integral", smc_repr(integral, v), "must be finite");
    }
    if (allocated && (flow_box(P_F, p, box_F, message) || flow_box(P_E, p, box_E, message))) return -1;
    candidates[nc][0] = previous_modes[0];
    candidates[nc++][1] = previous_modes[1];
    for (i = 0; i < 4; i++)
        if (!(all[i][0] == previous_modes[0] && all[i][1] == previous_modes[1])) {
            candidates[nc][0] = all[i][0];
            candidates[nc++][1] = all[i][1];
        }
    for (i = 0; i < nc; i++) {
        ModelTerms t;
        double acc, dde, sigma1, s1, h1, h2, s2, v1, v2, q1, q2, q3, q4, det, miss;
        Key key = {1, {0.0, 0.0, 0.0, 0.0}};
        int consistent_rank = 1; /* rank () or (0,) */
        mF = candidates[i][0];
        mE = candidates[i][1];
        if (model_terms(theta, dtheta, P_F, P_E, mF, mE, p, &t, message)) return -1;
        acc = measured ? ddtheta_measured : t.a;
        dde = acc - ref->ddtheta;
        if (integral_surface) {
            sigma1 = pow(lam, 3) * integral + 3.0 * lam * lam * e + 3.0 * lam * de + dde;
            s1 = pow(lam, 3) * e + 3.0 * lam * lam * de + 3.0 * lam * dde - ref->dddtheta;
        }
        else {
            sigma1 = lam * lam * e + 2.0 * lam * de + dde;
            s1 = lam * lam * de + 2.0 * lam * dde - ref->dddtheta;
        }
        h1 = t.da_dtheta * dtheta + t.da_ddtheta * acc + t.da_dP_F * t.f_F + t.da_dP_E * t.f_E;
        h2 = 0.5 * (t.f_F + t.f_E);
        s2 = -ref->dP0;
        v1 = -h1 - s1 - p->k1 * gain_factor * sat(sigma1 / p->phi1);
        v2 = -h2 - s2 + v2_rob;
        q1 = t.da_dP_F * t.g_F;
        q2 = t.da_dP_E * t.g_E;
        q3 = 0.5 * t.g_F;
        q4 = 0.5 * t.g_E;
        det = q1 * q4 - q2 * q3;
        if (!(det > 0.0)) { /* this flow-direction assumption gives the model no authority */
            last_det = det;
            continue;
        }
        w_F = (q4 * v1 - q2 * v2) / det;
        w_E = (q1 * v2 - q3 * v1) / det;
        if (allocated) { /* the direction resolution sees the flows the valves can give (D25) */
            double a_F, a_E;
            allocate(w_F, w_E, box_F, box_E, q3, q4, v2, p->saturation, &a_F, &a_E);
            if (a_F != w_F || a_E != w_E) {
                double r2 = fabs(q3 * a_F + q4 * a_E - v2);
                r2 = r2 <= 1e-9 * (fabs(v2) + q3 * fabs(a_F) + q4 * fabs(a_E)) ? 0.0 : r2;
                key.n = 4;
                key.k[1] = 1.0;
                key.k[2] = r2;
                key.k[3] = fabs(q1 * a_F + q2 * a_E - v1);
                consistent_rank = 0;
            }
            else {
                key.n = 2;
                key.k[1] = 0.0;
            }
            w_F = a_F;
            w_E = a_E;
        }
        /* flow that runs against the direction assumed for it, per side */
        miss = (flow_mode(w_F, mF) == mF ? 0.0 : fabs(w_F)) + (flow_mode(w_E, mE) == mE ? 0.0 : fabs(w_E));
        key.k[0] = miss;
        if (!found || key_less(&key, &best_key)) {
            found = 1;
            best_key = key;
            best_F = w_F;
            best_E = w_E;
            best_sigma1 = sigma1;
            best_mF = mF;
            best_mE = mE;
        }
        if (miss == 0.0 && consistent_rank) break;
    }
    if (!found)
        return domain_error(message, "controller", "det_Q", last_det,
                            "the model has lost control authority (d theta''/d P has the wrong sign)");
    mF = flow_mode(best_F, best_mF);
    mE = flow_mode(best_E, best_mE);
    if (area_for_flow(best_F, P_F, p, &out->A_F, message) || area_for_flow(best_E, P_E, p, &out->A_E, message))
        return -1;
    z_next = 0.0;
    if (integral_surface) {
        z_next = integral + p->period * e; /* forward Euler at the sampling period */
        if (p->integral_limit > 0.0) z_next = pymax(-p->integral_limit, pymin(p->integral_limit, z_next));
    }
    out->U_F = valve_voltage(out->A_F, p);
    out->U_E = valve_voltage(out->A_E, p);
    out->sigma1 = best_sigma1;
    out->sigma2 = sigma2;
    out->mdot_F = best_F;
    out->mdot_E = best_E;
    out->inflating_F = mF;
    out->inflating_E = mE;
    out->integral = z_next;
    return 0;
}
