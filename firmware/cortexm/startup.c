/*
 * startup.c - reset handler and vector table for the ehss Cortex-M images (ARMv6-M, ARMv7-M,
 * ARMv7E-M; C99, no assembler file).
 *
 * At reset the core loads SP from word 0 of the vector table and jumps to word 1
 * (Reset_Handler). Reset_Handler copies .data from its load address in flash to RAM, zeroes
 * .bss, grants full access to the FPU (CP10/CP11 in CPACR) when the image is built for one,
 * calls ehss_board_init() (weak, empty by default: clocks and pins), then main(). Every other
 * exception lands in Default_Handler, which parks the core; SysTick_Handler and the CAN
 * interrupt handlers are weak aliases that a port module overrides.
 *
 * The linker script (cortexm.ld.in) provides the symbols used here:
 *   _estack          top of the stack (end of RAM)
 *   _sidata          load address of .data in flash
 *   _sdata, _edata   .data in RAM
 *   _sbss, _ebss     .bss in RAM
 */
#include <stdint.h>

extern uint32_t _estack;
extern uint32_t _sidata;
extern uint32_t _sdata;
extern uint32_t _edata;
extern uint32_t _sbss;
extern uint32_t _ebss;

int main(void);
void Reset_Handler(void);
void Default_Handler(void);
void ehss_board_init(void);

/* Board hook (clocks, pins): called before main with .data and .bss ready. */
__attribute__((weak)) void ehss_board_init(void)
{
}

/* An unexpected exception: stop here so a debugger shows where (the fault output stays as the
 * last control step left it; a watchdog, if the board has one, resets the part). */
void Default_Handler(void)
{
    for (;;) {
    }
}

#define EHSS_WEAK_HANDLER(name) void name(void) __attribute__((weak, alias("Default_Handler")))
EHSS_WEAK_HANDLER(NMI_Handler);
EHSS_WEAK_HANDLER(HardFault_Handler);
EHSS_WEAK_HANDLER(MemManage_Handler);
EHSS_WEAK_HANDLER(BusFault_Handler);
EHSS_WEAK_HANDLER(UsageFault_Handler);
EHSS_WEAK_HANDLER(SVC_Handler);
EHSS_WEAK_HANDLER(DebugMon_Handler);
EHSS_WEAK_HANDLER(PendSV_Handler);
EHSS_WEAK_HANDLER(SysTick_Handler);
/* STM32F4 device interrupts used by the bxCAN port (IRQ numbers 19..22). */
EHSS_WEAK_HANDLER(CAN1_TX_IRQHandler);
EHSS_WEAK_HANDLER(CAN1_RX0_IRQHandler);
EHSS_WEAK_HANDLER(CAN1_RX1_IRQHandler);
EHSS_WEAK_HANDLER(CAN1_SCE_IRQHandler);

typedef void (*ehss_vector_t)(void);

/* Number of device (external) interrupt vectors kept in the table; 23 covers CAN1 on STM32F4
 * (IRQ 19..22). Unused device vectors point at Default_Handler. */
#define EHSS_DEVICE_VECTORS 23

/* The vector table: word 0 is the initial stack pointer, then the 15 system exceptions
 * (ARMv6-M leaves MemManage/BusFault/UsageFault/DebugMon reserved: the handlers are still
 * listed, the core never takes them), then the device interrupts. Placed first in flash by the
 * linker script's KEEP(*(.isr_vector)). */
__attribute__((section(".isr_vector"), used))
const ehss_vector_t ehss_vectors[16 + EHSS_DEVICE_VECTORS] = {
    (ehss_vector_t)(uintptr_t)&_estack,
    Reset_Handler,
    NMI_Handler,
    HardFault_Handler,
    MemManage_Handler,
    BusFault_Handler,
    UsageFault_Handler,
    0, 0, 0, 0,
    SVC_Handler,
    DebugMon_Handler,
    0,
    PendSV_Handler,
    SysTick_Handler,
    /* device IRQ 0..18: not used by ehss */
    Default_Handler, Default_Handler, Default_Handler, Default_Handler, Default_Handler,
    Default_Handler, Default_Handler, Default_Handler, Default_Handler, Default_Handler,
    Default_Handler, Default_Handler, Default_Handler, Default_Handler, Default_Handler,
    Default_Handler, Default_Handler, Default_Handler, Default_Handler,
    CAN1_TX_IRQHandler,  /* IRQ 19 */
    CAN1_RX0_IRQHandler, /* IRQ 20 */
    CAN1_RX1_IRQHandler, /* IRQ 21 */
    CAN1_SCE_IRQHandler, /* IRQ 22 */
};

/* GCC would turn the two loops into memcpy/memset calls, which a bare image does not have
 * before .data exists (and does not link at all with -nostdlib). */
#if defined(__GNUC__) && !defined(__clang__)
__attribute__((optimize("no-tree-loop-distribute-patterns")))
#endif
void Reset_Handler(void)
{
    const uint32_t *src = &_sidata;
    uint32_t *dst;

    for (dst = &_sdata; dst < &_edata; ++dst) {
        *dst = *src++;
    }
    for (dst = &_sbss; dst < &_ebss; ++dst) {
        *dst = 0u;
    }
#if defined(__ARM_FP)
    /* CPACR (0xE000ED88): CP10 and CP11 full access (bits 20..23), then let the write settle
     * before the first floating-point instruction. */
    *(volatile uint32_t *)0xE000ED88u |= (0xFu << 20);
    __asm__ volatile("dsb\n\tisb" ::: "memory");
#endif
    ehss_board_init();
    (void)main();
    for (;;) {
    }
}
