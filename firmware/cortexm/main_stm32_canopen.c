/*
 * main_stm32_canopen.c - the flash image's main with can.profile = "cia408": bring up the CAN
 * port and the tick, then run the CANopen device (firmware/core/co_node.h): every received
 * frame goes to co_node_receive at once, and the device's timers (heartbeat, SYNC and master
 * heartbeat watchdogs, SDO timeout, event-timer PDOs) run in co_node_process on every pass.
 * The control loop steps on SYNC, inside co_node_receive.
 *
 * Build-time settings (the `ehss firmware` build passes them from the config):
 *   EHSS_CORE_HZ        core clock feeding SysTick, Hz
 *   EHSS_CAN_PCLK_HZ    APB1 clock feeding bxCAN, Hz
 *   EHSS_CAN_BITRATE    CAN bit rate, bit/s
 *   EHSS_PERIOD_US      SysTick period, microseconds (the time base of ehss_port_micros)
 * A failed bring-up (CAN controller silent, impossible bit timing or period) sets the fault
 * output and parks.
 */
#include <stdint.h>

#include "bxcan.h"
#include "co_node.h"
#include "ehss_port.h"
#include "systick.h"

#ifndef EHSS_CORE_HZ
#define EHSS_CORE_HZ 16000000u
#endif
#ifndef EHSS_CAN_PCLK_HZ
#define EHSS_CAN_PCLK_HZ 16000000u
#endif
#ifndef EHSS_CAN_BITRATE
#define EHSS_CAN_BITRATE 500000u
#endif
#ifndef EHSS_PERIOD_US
#define EHSS_PERIOD_US 1000u
#endif

int main(void)
{
    static co_node_t node;
    ehss_frame_t f;
    if (ehss_bxcan_init(EHSS_CAN_PCLK_HZ, EHSS_CAN_BITRATE) != 0 ||
        ehss_systick_init(EHSS_CORE_HZ, EHSS_PERIOD_US) != 0) {
        ehss_port_fault(1u);
        for (;;) {
        }
    }
    ehss_port_fault(0u);
    co_node_init(&node, ehss_port_micros());
    for (;;) {
        while (ehss_port_can_recv(&f) > 0) {
            co_node_receive(&node, &f, ehss_port_micros());
        }
        co_node_process(&node, ehss_port_micros());
    }
}
