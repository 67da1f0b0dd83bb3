/*
 * comp_float.c - single-precision float form of the compensator (see comp_float.h):
 *
 *   a = |u|, dp = ps - p1 (u >= 0) or p1 - pr (u < 0), delta = max(dp / (P_S - P_R), delta_min)
 *   u'' = (a + sqrt(a^2 (1 + lambda^2 delta / 2) + 2 lambda mu delta a)) / (lambda delta)
 *   u'  = sign(u) min(u'', 1), rounded to Q15
 */
#include "comp_float.h"

#include <math.h>

#ifndef EHSS_F_LAMBDA
#define EHSS_F_LAMBDA 100.0f
#endif
#ifndef EHSS_F_MU
#define EHSS_F_MU 18.0f
#endif
#ifndef EHSS_F_INV_DN
#define EHSS_F_INV_DN (1.0f / 25000.0f)
#endif
#ifndef EHSS_F_DELTA_MIN
#define EHSS_F_DELTA_MIN 0.02f
#endif
#ifndef EHSS_F_KP_COUNTS
#define EHSS_F_KP_COUNTS 2.0e-5f
#endif
#ifndef EHSS_F_U_LIMIT
#define EHSS_F_U_LIMIT 1.0f
#endif

static int16_t q15_from_float_sat(float x)
{
    float r = x * 32767.0f;
    if (r >= 32767.0f) {
        return 32767;
    }
    if (r <= -32767.0f) {
        return -32767;
    }
    return (int16_t)(r >= 0.0f ? r + 0.5f : r - 0.5f);
}

int16_t ehss_compensate_f32(int16_t u_q15, uint16_t p1, uint16_t ps, uint16_t pr)
{
    const float lam = EHSS_F_LAMBDA;
    float u = (float)u_q15 * (1.0f / 32767.0f);
    float a = fabsf(u);
    float dp = u >= 0.0f ? (float)ps - (float)p1 : (float)p1 - (float)pr;
    float delta = dp * EHSS_F_INV_DN;
    float upp;
    if (delta < EHSS_F_DELTA_MIN) {
        delta = EHSS_F_DELTA_MIN;
    }
    upp = (a + sqrtf(a * a * (1.0f + lam * lam * 0.5f * delta) +
                     2.0f * lam * EHSS_F_MU * delta * a)) / (lam * delta);
    if (upp > 1.0f) {
        upp = 1.0f;
    }
    return q15_from_float_sat(u < 0.0f ? -upp : upp);
}

int16_t ehss_loop_step_f32(int32_t ref_counts, int32_t pos_counts, uint16_t p1, uint16_t ps,
                           uint16_t pr)
{
    float u = ((float)ref_counts - (float)pos_counts) * EHSS_F_KP_COUNTS;
    if (u > EHSS_F_U_LIMIT) {
        u = EHSS_F_U_LIMIT;
    } else if (u < -EHSS_F_U_LIMIT) {
        u = -EHSS_F_U_LIMIT;
    }
    return ehss_compensate_f32(q15_from_float_sat(u), p1, ps, pr);
}
