/*
 * board_stm32f4.c - clocks, pins and the fault output for an STM32F4 board (laid out for the
 * STM32F4DISCOVERY: CAN1 on PB8/PB9, the red LED on PD14 as the fault output).
 *
 * Clocks stay at the reset configuration (HSI 16 MHz for the core and APB1), which the image's
 * defaults (EHSS_CORE_HZ, EHSS_CAN_PCLK_HZ) assume. In an STM32Cube project leave this file out:
 * Cube's SystemClock_Config and MX_CAN1_Init/MX_GPIO_Init do the same, and you pass your clock
 * frequencies to ehss_systick_init/ehss_bxcan_init.
 *
 * Registers touched:
 *   RCC_AHB1ENR 0x40023830  GPIOBEN (b1), GPIODEN (b3)
 *   RCC_APB1ENR 0x40023840  CAN1EN (b25)
 *   GPIOB_MODER 0x40020400  PB8, PB9 alternate function (0b10 in b16..19)
 *   GPIOB_AFRH  0x40020424  PB8, PB9 AF9 = CAN1 (b0..7)
 *   GPIOD_MODER 0x40020C00  PD14 output (0b01 in b28..29)
 *   GPIOD_BSRR  0x40020C18  PD14 set (b14) / reset (b30)
 */
#include <stdint.h>

#include "ehss_port.h"

#define REG(addr) (*(volatile uint32_t *)(addr))
#define RCC_AHB1ENR REG(0x40023830u)
#define RCC_APB1ENR REG(0x40023840u)
#define GPIOB_MODER REG(0x40020400u)
#define GPIOB_AFRH REG(0x40020424u)
#define GPIOD_MODER REG(0x40020C00u)
#define GPIOD_BSRR REG(0x40020C18u)

void ehss_board_init(void);

void ehss_board_init(void)
{
    RCC_AHB1ENR |= (1u << 1) | (1u << 3);
    RCC_APB1ENR |= (1u << 25);
    (void)RCC_APB1ENR; /* read back: the clock is running before the first register access */
    GPIOB_MODER = (GPIOB_MODER & ~(0xFu << 16)) | (0xAu << 16);
    GPIOB_AFRH = (GPIOB_AFRH & ~0xFFu) | 0x99u;
    GPIOD_MODER = (GPIOD_MODER & ~(3u << 28)) | (1u << 28);
}

void ehss_port_fault(uint8_t on)
{
    GPIOD_BSRR = on ? (1u << 14) : (1u << 30);
}
