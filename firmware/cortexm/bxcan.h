/*
 * bxcan.h - polled driver for the bxCAN controller (CAN1) of STM32F4 parts, behind the ehss
 * port interface (ehss_port_can_send / ehss_port_can_recv in ehss_port.h).
 *
 * The same bxCAN block, at the same address (0x40006400) and with the same register layout, is
 * in STM32F0 (CAN), F1, F2, F3, F4 and F7 parts; only the clock enable and the pin set-up, which
 * live in the board file (board_stm32f4.c), differ between families.
 *
 * Registers touched (offsets from CAN1 = 0x40006400):
 *   MCR  0x000  INRQ (b0) init request, SLEEP (b1), TXFP (b2) transmit in request order,
 *               ABOM (b6) automatic bus-off recovery
 *   MSR  0x004  INAK (b0) init acknowledge, SLAK (b1) sleep acknowledge      (read only)
 *   TSR  0x008  TME0..2 (b26..28) transmit mailbox empty                      (read only)
 *   RF0R 0x00C  FMP0 (b0..1) frames pending in FIFO 0, FOVR0 (b4) overrun (write 1 to clear),
 *               RFOM0 (b5) release the FIFO's output mailbox
 *   ESR  0x018  BOFF (b2) bus-off                                             (read only)
 *   BTR  0x01C  BRP (b0..9) prescaler - 1, TS1 (b16..19) segment 1 - 1, TS2 (b20..22)
 *               segment 2 - 1, SJW (b24..25) jump width - 1
 *   TIxR/TDTxR/TDLxR/TDHxR  0x180 + 16 x   transmit mailbox x: STID (b21..31), TXRQ (b0);
 *               DLC (b0..3); data bytes 0..3 and 4..7, little-endian
 *   RI0R/RDT0R/RDL0R/RDH0R  0x1B0           FIFO 0 output mailbox, same layout; IDE (b2),
 *               RTR (b1)
 *   FMR  0x200  FINIT (b0) filter init mode
 *   FM1R 0x204, FS1R 0x20C, FFA1R 0x214, FA1R 0x21C   bank 0: mask mode, 32-bit, FIFO 0, active
 *   F0R1 0x240, F0R2 0x244                  bank 0 identifier and mask (0/0: accept every frame)
 *
 * No interrupts: the control task polls once per tick. FIFO 0 holds three frames, enough for the
 * two frames (sensor, setpoint) that arrive per control period; more between two polls is an
 * overrun, reported by ehss_port_can_recv as -1.
 */
#ifndef EHSS_BXCAN_H
#define EHSS_BXCAN_H

#include <stdint.h>

/* Leave sleep, enter init mode, program the bit timing for `bitrate` bit/s from the APB1 clock
 * `pclk_hz` (16 time quanta or fewer, sample point near 87.5 %), accept every standard frame
 * into FIFO 0 and join the bus. Returns 0, -1 if the controller did not acknowledge a mode
 * change, -2 if no prescaler gives the bit rate exactly. */
int ehss_bxcan_init(uint32_t pclk_hz, uint32_t bitrate);

/* Counters kept by the driver since init. */
typedef struct {
    uint32_t tx_full;     /* send found all three mailboxes busy */
    uint32_t rx_overrun;  /* FIFO 0 overran: frames lost */
    uint32_t rx_ignored;  /* extended or remote frames dropped */
} ehss_bxcan_stats_t;

/* The driver's counters. */
const ehss_bxcan_stats_t *ehss_bxcan_stats(void);

#endif /* EHSS_BXCAN_H */
