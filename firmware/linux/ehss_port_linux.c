/*
 * ehss_port_linux.c - SocketCAN / stdio port for the native Linux node (see the header), over
 * the shared transport of ehss_linux_can.c.
 */
#define _DEFAULT_SOURCE 1

#include "ehss_port_linux.h"

#include <time.h>

#include "ehss_can.h"
#include "ehss_linux_can.h"
#include "ehss_port.h"

static ehss_linux_can_t bus;
static uint32_t n_rx, n_tx, n_tx_err;
static uint8_t fault_out;

/* A CAN FD message set: the transport carries CAN FD frames. */
static int set_frames(void)
{
#if EHSS_CAN_FD
    return ehss_linux_can_use_fd(&bus, "ehss-node", EHSS_CAN_BRS);
#else
    return 0;
#endif
}

int ehss_linux_open_can(const char *ifname, const uint32_t *ids, int n_ids)
{
    if (ehss_linux_can_open_socket(&bus, "ehss-node", ifname, ids, n_ids) != 0) {
        return -1;
    }
    return set_frames();
}

int ehss_linux_open_stdio(void)
{
    ehss_linux_can_open_stdio(&bus, EHSS_LINUX_CAN_STDIN_NONBLOCK);
    return set_frames();
}

int64_t ehss_linux_now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000 + (int64_t)(ts.tv_nsec / 1000);
}

int ehss_linux_wait(int64_t timeout_us)
{
    if (timeout_us < 0) {
        timeout_us = 0;
    }
    return ehss_linux_can_wait(&bus, (int)((timeout_us + 999) / 1000));
}

void ehss_linux_counts(uint32_t *rx, uint32_t *tx, uint32_t *tx_err)
{
    *rx = n_rx;
    *tx = n_tx;
    *tx_err = n_tx_err;
}

int ehss_port_can_send(const ehss_frame_t *frame)
{
    if (ehss_linux_can_send(&bus, frame->id, frame->len, frame->data) != 0) {
        n_tx_err++;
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
    fault_out = on;
}

uint32_t ehss_port_micros(void)
{
    return (uint32_t)((uint64_t)ehss_linux_now_us() & 0xFFFFFFFFu);
}
