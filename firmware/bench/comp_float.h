/*
 * comp_float.h - the benchmark anchor: the laminar-flow compensator and the P loop step in
 * single-precision float, the formula of codegen/model.py (`compensate`) written plainly.
 * Not part of any product image; `make bench` compares its instruction count with the
 * fixed-point ehss_compensate.
 *
 * Constants come in as macros (the bench build passes them from the design, as float literals):
 *   EHSS_F_LAMBDA     lambda
 *   EHSS_F_MU         mu = w / L
 *   EHSS_F_INV_DN     1 / (P_S - P_R) in 1/counts (pressure counts)
 *   EHSS_F_DELTA_MIN  delta clamp
 *   EHSS_F_KP_COUNTS  loop gain: opening fraction per position count
 *   EHSS_F_U_LIMIT    loop output limit, fraction of full opening
 */
#ifndef EHSS_COMP_FLOAT_H
#define EHSS_COMP_FLOAT_H

#include <stdint.h>

/* u' in Q15 for the demand u_q15 (Q15) and the pressures in counts, as ehss_compensate. */
int16_t ehss_compensate_f32(int16_t u_q15, uint16_t p1, uint16_t ps, uint16_t pr);

/* One P-loop step: demand from the position error, then the compensator. Q15 out. */
int16_t ehss_loop_step_f32(int32_t ref_counts, int32_t pos_counts, uint16_t p1, uint16_t ps,
                           uint16_t pr);

#endif /* EHSS_COMP_FLOAT_H */
