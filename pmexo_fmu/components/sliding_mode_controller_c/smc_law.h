/* The MIMO sliding-mode law of pmexo_fmu/components/sliding_mode_controller/model.py in C99 (docs/model.md,
 * eq 12-51, D10-D13, D23, D25): the same operations in the same order, so that its
 * results equal the Python controller's to rounding. */
#ifndef PMEXO_SMC_LAW_H
#define PMEXO_SMC_LAW_H

#include "smc_model.h" /* generated: the parameter table (SmcParams) and the model's constants */

enum { SMC_PRESSURE = 0, SMC_SCALE = 1, SMC_CLIP = 2 };

typedef struct {
    double theta, dtheta, ddtheta, dddtheta, P0, dP0;
} SmcReference;

typedef struct {
    double A_F, A_E, U_F, U_E, sigma1, sigma2, mdot_F, mdot_E;
    int inflating_F, inflating_E;
    double integral; /* the integral of e to carry to the next sample, rad s */
} SmcOutput;

#define SMC_MESSAGE 512

/* One evaluation of the law (smc_control). Returns 0, or -1 with the message the Python
 * controller's exception carries written into `message`. */
int smc_control(double theta, double dtheta, double P_F, double P_E, const SmcReference *ref,
                const SmcParams *p, const int previous_modes[2], double ddtheta_measured, double integral,
                SmcOutput *out, char message[SMC_MESSAGE]);

/* The checks the Python parameter classes make when they are built (GasParams, ValveParams,
 * MuscleGeometry, ForceParams, LoadParams, ControllerParams, in that order). A saturation
 * reading the law does not know is p->saturation < 0, named by saturation_repr (Python's
 * repr of the text). Returns 0, or -1 with ParameterError's message. */
int smc_check_params(const SmcParams *p, const char *saturation_repr, char message[SMC_MESSAGE]);

/* Python's repr of a float, into buf (at least 32 characters). */
const char *smc_repr(double x, char *buf);

#endif
