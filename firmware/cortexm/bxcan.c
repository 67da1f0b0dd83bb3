/*
 * bxcan.c - polled bxCAN (CAN1) driver implementing the CAN half of ehss_port.h.
 * Register map and bits: see bxcan.h (RM0090, "Controller area network (bxCAN)").
 */
#include "bxcan.h"

#include "ehss_port.h"

#define CAN1_BASE 0x40006400u
#define CAN_REG(off) (*(volatile uint32_t *)(CAN1_BASE + (off)))

#define CAN_MCR CAN_REG(0x000u)
#define CAN_MSR CAN_REG(0x004u)
#define CAN_TSR CAN_REG(0x008u)
#define CAN_RF0R CAN_REG(0x00Cu)
#define CAN_ESR CAN_REG(0x018u)
#define CAN_BTR CAN_REG(0x01Cu)
#define CAN_TIR(mb) CAN_REG(0x180u + 16u * (mb))
#define CAN_TDTR(mb) CAN_REG(0x184u + 16u * (mb))
#define CAN_TDLR(mb) CAN_REG(0x188u + 16u * (mb))
#define CAN_TDHR(mb) CAN_REG(0x18Cu + 16u * (mb))
#define CAN_RI0R CAN_REG(0x1B0u)
#define CAN_RDT0R CAN_REG(0x1B4u)
#define CAN_RDL0R CAN_REG(0x1B8u)
#define CAN_RDH0R CAN_REG(0x1BCu)
#define CAN_FMR CAN_REG(0x200u)
#define CAN_FM1R CAN_REG(0x204u)
#define CAN_FS1R CAN_REG(0x20Cu)
#define CAN_FFA1R CAN_REG(0x214u)
#define CAN_FA1R CAN_REG(0x21Cu)
#define CAN_F0R1 CAN_REG(0x240u)
#define CAN_F0R2 CAN_REG(0x244u)

#define MCR_INRQ (1u << 0)
#define MCR_SLEEP (1u << 1)
#define MCR_TXFP (1u << 2)
#define MCR_ABOM (1u << 6)
#define MSR_INAK (1u << 0)
#define MSR_SLAK (1u << 1)
#define TSR_TME0 (1u << 26)
#define RF0R_FMP0 (3u << 0)
#define RF0R_FOVR0 (1u << 4)
#define RF0R_RFOM0 (1u << 5)
#define ESR_BOFF (1u << 2)
#define TIR_TXRQ (1u << 0)
#define RIR_RTR (1u << 1)
#define RIR_IDE (1u << 2)
#define FMR_FINIT (1u << 0)

/* Bounded waits for a mode acknowledge (the controller needs 11 recessive bits to leave init;
 * at 125 kbit/s and 180 MHz that is about 16000 core clocks, far inside this count). */
#define BXCAN_WAIT_LOOPS 1000000u

static ehss_bxcan_stats_t bxcan_stats;

static int bxcan_wait_msr(uint32_t mask, uint32_t want)
{
    uint32_t n;
    for (n = 0u; n < BXCAN_WAIT_LOOPS; ++n) {
        if ((CAN_MSR & mask) == want) {
            return 0;
        }
    }
    return -1;
}

int ehss_bxcan_init(uint32_t pclk_hz, uint32_t bitrate)
{
    uint32_t ntq;
    uint32_t btr = 0u;
    int found = 0;

    if (bitrate == 0u) {
        return -2;
    }
    /* the longest bit (most quanta, so the finest sample point) that divides the clock */
    for (ntq = 16u; ntq >= 8u && !found; --ntq) {
        uint32_t per_bit = bitrate * ntq;
        if (per_bit / ntq == bitrate && pclk_hz % per_bit == 0u) {
            uint32_t brp = pclk_hz / per_bit;
            uint32_t ts2 = (ntq + 4u) / 8u; /* segment 2 about 12.5 % of the bit */
            uint32_t ts1 = ntq - 1u - ts2;  /* sync segment is one quantum */
            if (brp >= 1u && brp <= 1024u) {
                btr = (brp - 1u) | ((ts1 - 1u) << 16) | ((ts2 - 1u) << 20) | (0u << 24);
                found = 1;
            }
        }
    }
    if (!found) {
        return -2;
    }

    CAN_MCR = (CAN_MCR & ~MCR_SLEEP) | MCR_INRQ;
    if (bxcan_wait_msr(MSR_INAK | MSR_SLAK, MSR_INAK) != 0) {
        return -1;
    }
    CAN_BTR = btr;
    CAN_MCR = MCR_INRQ | MCR_TXFP | MCR_ABOM;

    /* filter bank 0: 32-bit mask mode, identifier 0, mask 0 (accept all) into FIFO 0 */
    CAN_FMR |= FMR_FINIT;
    CAN_FA1R &= ~1u;
    CAN_FM1R &= ~1u;
    CAN_FS1R |= 1u;
    CAN_FFA1R &= ~1u;
    CAN_F0R1 = 0u;
    CAN_F0R2 = 0u;
    CAN_FA1R |= 1u;
    CAN_FMR &= ~FMR_FINIT;

    CAN_MCR = MCR_TXFP | MCR_ABOM; /* leave init: joins the bus after 11 recessive bits */
    if (bxcan_wait_msr(MSR_INAK, 0u) != 0) {
        return -1;
    }
    bxcan_stats.tx_full = 0u;
    bxcan_stats.rx_overrun = 0u;
    bxcan_stats.rx_ignored = 0u;
    return 0;
}

const ehss_bxcan_stats_t *ehss_bxcan_stats(void)
{
    return &bxcan_stats;
}

static uint32_t bytes_to_word(const uint8_t *b)
{
    return (uint32_t)b[0] | ((uint32_t)b[1] << 8) | ((uint32_t)b[2] << 16) |
           ((uint32_t)b[3] << 24);
}

static void word_to_bytes(uint32_t w, uint8_t *b)
{
    b[0] = (uint8_t)(w & 0xFFu);
    b[1] = (uint8_t)((w >> 8) & 0xFFu);
    b[2] = (uint8_t)((w >> 16) & 0xFFu);
    b[3] = (uint8_t)((w >> 24) & 0xFFu);
}

int ehss_port_can_send(const ehss_frame_t *frame)
{
    uint32_t tsr = CAN_TSR;
    uint32_t mb;
    uint32_t len = frame->len > 8u ? 8u : frame->len;

    if ((CAN_ESR & ESR_BOFF) != 0u) {
        return -2; /* bus-off: ABOM brings the controller back after 128 x 11 recessive bits */
    }
    for (mb = 0u; mb < 3u; ++mb) {
        if ((tsr & (TSR_TME0 << mb)) != 0u) {
            break;
        }
    }
    if (mb == 3u) {
        bxcan_stats.tx_full++;
        return -1;
    }
    CAN_TDTR(mb) = len;
    CAN_TDLR(mb) = bytes_to_word(&frame->data[0]);
    CAN_TDHR(mb) = bytes_to_word(&frame->data[4]);
    CAN_TIR(mb) = ((frame->id & 0x7FFu) << 21) | TIR_TXRQ;
    return 0;
}

int ehss_port_can_recv(ehss_frame_t *frame)
{
    for (;;) {
        uint32_t rf0r = CAN_RF0R;
        uint32_t rir;
        if ((rf0r & RF0R_FOVR0) != 0u) {
            CAN_RF0R = RF0R_FOVR0; /* write 1 to clear */
            bxcan_stats.rx_overrun++;
            return -1;
        }
        if ((rf0r & RF0R_FMP0) == 0u) {
            return 0;
        }
        rir = CAN_RI0R;
        if ((rir & (RIR_IDE | RIR_RTR)) != 0u) {
            CAN_RF0R = RF0R_RFOM0; /* not ours: release and look at the next */
            bxcan_stats.rx_ignored++;
            continue;
        }
        frame->id = (rir >> 21) & 0x7FFu;
        frame->len = (uint8_t)(CAN_RDT0R & 0xFu);
        if (frame->len > 8u) {
            frame->len = 8u;
        }
        word_to_bytes(CAN_RDL0R, &frame->data[0]);
        word_to_bytes(CAN_RDH0R, &frame->data[4]);
        CAN_RF0R = RF0R_RFOM0;
        return 1;
    }
}
