/*
 * systick.c - SysTick as the control tick, and ehss_port_micros() from it.
 *
 * The exception handler only counts; the control step runs in thread mode after
 * ehss_systick_wait() returns, so a long step delays the next one instead of nesting.
 * ehss_port_micros() combines the tick count with the down-counter, re-reading the count if a
 * wrap happened in between (so it never goes backwards).
 */
#include "systick.h"

#include "ehss_port.h"

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define SYST_CSR_ENABLE (1u << 0)
#define SYST_CSR_TICKINT (1u << 1)
#define SYST_CSR_CLKSOURCE (1u << 2)

static volatile uint32_t systick_count;
static uint32_t systick_seen;
static uint32_t systick_period_us;
static uint32_t systick_clocks_per_us;
static uint32_t systick_reload;

void SysTick_Handler(void);

void SysTick_Handler(void)
{
    systick_count = systick_count + 1u;
}

int ehss_systick_init(uint32_t core_hz, uint32_t period_us)
{
    uint32_t khz = core_hz / 1000u;
    uint32_t clocks;
    /* 32-bit arithmetic only (no 64-bit division helper pulled in on ARMv6-M) */
    if (khz == 0u || period_us > 0xFFFFFFFFu / khz) {
        return -1;
    }
    clocks = khz * period_us / 1000u;
    if (clocks < 2u || clocks > 0x01000000u) {
        return -1;
    }
    systick_period_us = period_us;
    systick_clocks_per_us = core_hz / 1000000u;
    systick_reload = clocks - 1u;
    SYST_CSR = 0u;
    SYST_RVR = systick_reload;
    SYST_CVR = 0u;
    systick_count = 0u;
    systick_seen = 0u;
    SYST_CSR = SYST_CSR_ENABLE | SYST_CSR_TICKINT | SYST_CSR_CLKSOURCE;
    return 0;
}

uint32_t ehss_systick_ticks(void)
{
    return systick_count;
}

uint32_t ehss_systick_wait(void)
{
    uint32_t now;
    uint32_t elapsed;
    while (systick_count == systick_seen) {
        __asm__ volatile("wfi");
    }
    now = systick_count;
    elapsed = now - systick_seen;
    systick_seen = now;
    return elapsed;
}

uint32_t ehss_systick_elapsed(void)
{
    uint32_t now = systick_count;
    uint32_t elapsed = now - systick_seen;
    systick_seen = now;
    return elapsed;
}

#if !defined(EHSS_SYSTICK_NO_PORT_MICROS) /* a test image whose port keeps its own clock */
uint32_t ehss_port_micros(void)
{
    uint32_t ticks;
    uint32_t cvr;
    do {
        ticks = systick_count;
        cvr = SYST_CVR;
    } while (ticks != systick_count);
    if (systick_clocks_per_us == 0u) {
        return ticks * systick_period_us;
    }
    return ticks * systick_period_us + (systick_reload - cvr) / systick_clocks_per_us;
}
#endif
