/*
 * main_bench.c - main of the test/benchmark image: at reset it only checks that the startup
 * code set .data and .bss up (ehss_bench_boot = 1 when both probes hold their C values), then
 * idles; the Unicorn runner calls ehss_compensate, ehss_loop_step, the task and the float
 * anchor directly (the link keeps them with --undefined). Same objects and flags as the flash
 * image.
 */
#include <stdint.h>

int main(void);

/* Probes of the startup code: one initialised (.data), one zero-initialised (.bss). */
volatile uint32_t ehss_bench_data_probe = 0x5EED1234u;
volatile uint32_t ehss_bench_bss_probe;
volatile uint32_t ehss_bench_boot;

int main(void)
{
    ehss_bench_boot = (ehss_bench_data_probe == 0x5EED1234u && ehss_bench_bss_probe == 0u)
                          ? 1u : 2u;
    for (;;) {
        __asm__ volatile("wfi");
    }
}
