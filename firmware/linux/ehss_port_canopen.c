/*
 * ehss_port_canopen.c - the Linux port of the native CANopen node (see the header), over the
 * shared transport of ehss_linux_can.c.
 */
#define _DEFAULT_SOURCE 1

#include "ehss_port_canopen.h"

#include <time.h>

#include "ehss_linux_can.h"
#include "ehss_port.h"

#define PROG "ehss-canopen-node"

static ehss_linux_can_t bus;
static uint32_t n_rx, n_tx;

int ehss_canopen_port_open_can(const char *ifname)
{
    return ehss_linux_can_open_socket(&bus, PROG, ifname, NULL, 0);
}

void ehss_canopen_port_open_stdio(void)
{
    ehss_linux_can_open_stdio(&bus, EHSS_LINUX_CAN_STDIN_NONBLOCK);
}

int64_t ehss_canopen_port_now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000 + (int64_t)(ts.tv_nsec / 1000);
}

int ehss_canopen_port_wait(int64_t timeout_us)
{
    if (timeout_us < 0) {
        timeout_us = 0;
    }
    return ehss_linux_can_wait(&bus, (int)((timeout_us + 999) / 1000));
}

void ehss_canopen_port_counts(uint32_t *rx, uint32_t *tx)
{
    *rx = n_rx;
    *tx = n_tx;
}

int ehss_port_can_send(const ehss_frame_t *frame)
{
    uint8_t data[sizeof frame->data] = {0};
    uint8_t i;
    for (i = 0u; i < frame->len && i < 8u; i++) {
        data[i] = frame->data[i];
    }
    if (frame->len > 8u || ehss_linux_can_send(&bus, frame->id, frame->len, data) != 0) {
        return -1;
    }
    n_tx++;
    return 0;
}

int ehss_port_can_recv(ehss_frame_t *frame)
{
    int rc = ehss_linux_can_read(&bus, &frame->id, &frame->len, frame->data);
    if (rc > 0) {
        n_rx++;
    }
    return rc;
}

void ehss_port_fault(uint8_t on)
{
    (void)on;       /* no fault output on Linux: the device's state is in 0x6041 and its EMCY */
}

uint32_t ehss_port_micros(void)
{
    return (uint32_t)((uint64_t)ehss_canopen_port_now_us() & 0xFFFFFFFFu);
}
