/*
 * systick.h - the control tick from the core's SysTick timer (every Cortex-M has one).
 *
 * Registers (ARMv6-M/ARMv7-M System Control Space):
 *   SYST_CSR 0xE000E010  bit 0 ENABLE, bit 1 TICKINT (exception on wrap), bit 2 CLKSOURCE
 *                        (1 = core clock), bit 16 COUNTFLAG
 *   SYST_RVR 0xE000E014  reload value, 24 bits: period in core clocks - 1
 *   SYST_CVR 0xE000E018  current value, counts down; any write clears it
 */
#ifndef EHSS_SYSTICK_H
#define EHSS_SYSTICK_H

#include <stdint.h>

/* Start SysTick from the core clock with one exception every period_us microseconds.
 * Returns 0, or -1 if the period does not fit the 24-bit reload (period * clock > 2^24). */
int ehss_systick_init(uint32_t core_hz, uint32_t period_us);

/* Ticks since ehss_systick_init (wraps at 2^32). */
uint32_t ehss_systick_ticks(void);

/* Wait (WFI, low power) until the next tick; returns how many ticks elapsed since the last
 * call (1 when the control step kept its deadline, more when it overran). */
uint32_t ehss_systick_wait(void);

/* Without waiting: ticks elapsed since the last call of this or ehss_systick_wait (0 when
 * none; for a main loop that polls other work between ticks). */
uint32_t ehss_systick_elapsed(void);

#endif /* EHSS_SYSTICK_H */
