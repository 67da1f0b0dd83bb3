/*
 * ehss_port_linux.c - SocketCAN / stdio port for the native Linux node (see the header).
 */
#define _DEFAULT_SOURCE 1

#include "ehss_port_linux.h"

#include <errno.h>
#include <fcntl.h>
#include <net/if.h>
#include <poll.h>
#include <stdio.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <linux/can.h>
#include <linux/can/raw.h>

#include "ehss_port.h"

#define REC 16  /* bytes per stdio record: the layout of struct can_frame */

static int use_stdio;
static int fd_rx = -1;
static int fd_tx = -1;
static int at_eof;
static uint8_t inbuf[REC * 64];
static size_t inlen;
static uint32_t n_rx, n_tx, n_tx_err;
static uint8_t fault_out;

int ehss_linux_open_can(const char *ifname, const uint32_t *ids, int n_ids)
{
    struct sockaddr_can addr;
    struct ifreq ifr;
    struct can_filter filt[8];
    int i;
    int s = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (s < 0) {
        fprintf(stderr, "ehss-node: socket(AF_CAN): %s (no SocketCAN in this kernel?)\n",
                strerror(errno));
        return -1;
    }
    memset(&ifr, 0, sizeof ifr);
    if (strlen(ifname) >= sizeof ifr.ifr_name) {
        fprintf(stderr, "ehss-node: interface name too long: %s\n", ifname);
        close(s);
        return -1;
    }
    strncpy(ifr.ifr_name, ifname, sizeof ifr.ifr_name - 1u);
    if (ioctl(s, SIOCGIFINDEX, &ifr) < 0) {
        fprintf(stderr, "ehss-node: no CAN interface %s: %s\n", ifname, strerror(errno));
        close(s);
        return -1;
    }
    if (n_ids > 8) {
        n_ids = 8;
    }
    for (i = 0; i < n_ids; i++) {
        filt[i].can_id = ids[i];
        filt[i].can_mask = CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG;
    }
    if (n_ids > 0 && setsockopt(s, SOL_CAN_RAW, CAN_RAW_FILTER, filt,
                                (socklen_t)((size_t)n_ids * sizeof filt[0])) < 0) {
        fprintf(stderr, "ehss-node: CAN_RAW_FILTER: %s\n", strerror(errno));
        close(s);
        return -1;
    }
    memset(&addr, 0, sizeof addr);
    addr.can_family = AF_CAN;
    addr.can_ifindex = ifr.ifr_ifindex;
    if (bind(s, (struct sockaddr *)&addr, sizeof addr) < 0) {
        fprintf(stderr, "ehss-node: bind %s: %s\n", ifname, strerror(errno));
        close(s);
        return -1;
    }
    if (fcntl(s, F_SETFL, fcntl(s, F_GETFL) | O_NONBLOCK) < 0) {
        fprintf(stderr, "ehss-node: O_NONBLOCK: %s\n", strerror(errno));
        close(s);
        return -1;
    }
    fd_rx = fd_tx = s;
    use_stdio = 0;
    return 0;
}

int ehss_linux_open_stdio(void)
{
    fd_rx = 0;
    fd_tx = 1;
    use_stdio = 1;
    (void)fcntl(0, F_SETFL, fcntl(0, F_GETFL) | O_NONBLOCK);
    return 0;
}

int64_t ehss_linux_now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000 + (int64_t)(ts.tv_nsec / 1000);
}

int ehss_linux_wait(int64_t timeout_us)
{
    struct pollfd p;
    int ms;
    int rc;
    if (at_eof) {
        return -1;
    }
    if (use_stdio && inlen >= REC) {
        return 1;
    }
    if (timeout_us < 0) {
        timeout_us = 0;
    }
    ms = (int)((timeout_us + 999) / 1000);
    p.fd = fd_rx;
    p.events = POLLIN;
    p.revents = 0;
    rc = poll(&p, 1u, ms);
    if (rc < 0) {
        return errno == EINTR ? 0 : -1;
    }
    if (rc > 0 && (p.revents & (POLLIN | POLLHUP)) != 0) {
        return 1;
    }
    if (rc > 0 && (p.revents & (POLLERR | POLLNVAL)) != 0) {
        return -1;
    }
    return 0;
}

void ehss_linux_counts(uint32_t *rx, uint32_t *tx, uint32_t *tx_err)
{
    *rx = n_rx;
    *tx = n_tx;
    *tx_err = n_tx_err;
}

static void put32(uint8_t *b, uint32_t v)
{
    b[0] = (uint8_t)(v & 0xFFu);
    b[1] = (uint8_t)((v >> 8) & 0xFFu);
    b[2] = (uint8_t)((v >> 16) & 0xFFu);
    b[3] = (uint8_t)((v >> 24) & 0xFFu);
}

int ehss_port_can_send(const ehss_frame_t *frame)
{
    uint8_t i;
    if (use_stdio) {
        uint8_t rec[REC];
        memset(rec, 0, sizeof rec);
        put32(rec, frame->id);
        rec[4] = frame->len;
        for (i = 0u; i < 8u; i++) {
            rec[8 + i] = frame->data[i];
        }
        if (write(fd_tx, rec, sizeof rec) != (ssize_t)sizeof rec) {
            n_tx_err++;
            return -1;
        }
    } else {
        struct can_frame cf;
        memset(&cf, 0, sizeof cf);
        cf.can_id = frame->id & CAN_SFF_MASK;
        cf.len = frame->len > 8u ? 8u : frame->len;
        for (i = 0u; i < cf.len; i++) {
            cf.data[i] = frame->data[i];
        }
        if (write(fd_tx, &cf, sizeof cf) != (ssize_t)sizeof cf) {
            n_tx_err++;
            return -1;
        }
    }
    n_tx++;
    return 0;
}

int ehss_port_can_recv(ehss_frame_t *frame)
{
    uint8_t i;
    if (use_stdio) {
        if (inlen < REC) {
            ssize_t r = read(fd_rx, inbuf + inlen, sizeof inbuf - inlen);
            if (r == 0) {
                at_eof = 1;
                return -1;
            }
            if (r < 0) {
                return (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) ? 0 : -1;
            }
            inlen += (size_t)r;
            if (inlen < REC) {
                return 0;
            }
        }
        frame->id = (uint32_t)inbuf[0] | ((uint32_t)inbuf[1] << 8) | ((uint32_t)inbuf[2] << 16)
                    | ((uint32_t)inbuf[3] << 24);
        frame->len = inbuf[4];
        for (i = 0u; i < 8u; i++) {
            frame->data[i] = inbuf[8 + i];
        }
        inlen -= REC;
        memmove(inbuf, inbuf + REC, inlen);
    } else {
        struct can_frame cf;
        ssize_t r = read(fd_rx, &cf, sizeof cf);
        if (r < 0) {
            return (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) ? 0 : -1;
        }
        if (r != (ssize_t)sizeof cf) {
            return -1;
        }
        frame->id = cf.can_id & CAN_SFF_MASK;
        frame->len = cf.len;
        for (i = 0u; i < 8u; i++) {
            frame->data[i] = cf.data[i];
        }
    }
    n_rx++;
    return 1;
}

void ehss_port_fault(uint8_t on)
{
    fault_out = on;
}

uint32_t ehss_port_micros(void)
{
    return (uint32_t)((uint64_t)ehss_linux_now_us() & 0xFFFFFFFFu);
}
