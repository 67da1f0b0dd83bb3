/*
 * main_qemu_canopen.c - the whole-image test of the CANopen device (can.profile = "cia408")
 * for QEMU's mps2-an385 (Cortex-M3) and mps2-an386 (Cortex-M4): boots from its vector table
 * like the flash image, starts SysTick, then runs the device over a canned script of CANopen
 * frames (ehss_script.h, which `ehss firmware` writes: an SDO upload and NMT start, then each
 * period's RPDOs and SYNC), one period per tick: the period's frames to co_node_receive,
 * co_node_process, and every frame the device sent (through the in-memory port of
 * firmware/linux/ehss_port_shim.c) printed through semihosting; exits with status 0 (3 if
 * SysTick could not be started). The host test feeds the same frames to the host build and
 * compares every line.
 *
 * Output lines:
 *   F <period> <id> <len> <data bytes...>     a frame the device sent (boot-up: period 0)
 *   E <periods> <loop steps> <ticks elapsed>
 */
#include <stdint.h>

#include "co_node.h"
#include "ehss_port_shim.h"
#include "ehss_script.h"
#include "semihost.h"
#include "systick.h"

#ifndef EHSS_CORE_HZ
#define EHSS_CORE_HZ 25000000u /* the mps2 boards' core clock in QEMU */
#endif
#ifndef EHSS_PERIOD_US
#define EHSS_PERIOD_US 1000u
#endif

static char line[160];
static co_node_t node;

static void emit(char tag, uint32_t index, const int32_t *vals, uint32_t nvals)
{
    uint32_t pos = 0u;
    uint32_t k;
    line[pos++] = tag;
    line[pos++] = ' ';
    ehss_sh_put_i32(line, &pos, (int32_t)index);
    for (k = 0u; k < nvals; ++k) {
        line[pos++] = ' ';
        ehss_sh_put_i32(line, &pos, vals[k]);
    }
    line[pos++] = '\n';
    line[pos] = '\0';
    ehss_sh_write0(line);
}

static void emit_sent(uint32_t period)
{
    int32_t v[10];
    uint32_t id;
    uint8_t len;
    uint8_t data[8];
    while (ehss_shim_pop_tx(&id, &len, data) == 1) {
        uint32_t b;
        v[0] = (int32_t)id;
        v[1] = len;
        for (b = 0u; b < len && b < 8u; ++b) {
            v[2u + b] = data[b];
        }
        emit('F', period, v, 2u + b);
    }
}

int main(void)
{
    uint32_t k;
    uint32_t j = 0u;
    int32_t v[2];

    if (ehss_systick_init(EHSS_CORE_HZ, EHSS_PERIOD_US) != 0) {
        ehss_sh_write0("SysTick: period does not fit\n");
        ehss_sh_exit(3u);
    }
    ehss_shim_reset();
    co_node_init(&node, 0u);
    emit_sent(0u);
    for (k = 0u; k < EHSS_SCRIPT_PERIODS; ++k) {
        uint32_t now = k * EHSS_PERIOD_US;
        (void)ehss_systick_wait();
        while (j < EHSS_SCRIPT_NFRAMES && ehss_script[j].period == k) {
            ehss_frame_t f;
            uint32_t b;
            f.id = ehss_script[j].id;
            f.len = ehss_script[j].len;
            for (b = 0u; b < 8u; ++b) {
                f.data[b] = ehss_script[j].data[b];
            }
            co_node_receive(&node, &f, now);
            ++j;
        }
        co_node_process(&node, now);
        emit_sent(k);
    }
    v[0] = (int32_t)node.app.steps;
    v[1] = (int32_t)ehss_systick_ticks();
    emit('E', EHSS_SCRIPT_PERIODS, v, 2u);
    ehss_sh_exit(0u);
}
