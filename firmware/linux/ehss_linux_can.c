/*
 * ehss_linux_can.c - the Linux CAN transport shared by ehss-node and ehss-plant (see the
 * header): SocketCAN socket opening with identifier filters, the stdio records, one frame
 * sent or received.
 */
#define _DEFAULT_SOURCE 1

#include "ehss_linux_can.h"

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

#define DATA_MAX EHSS_LINUX_CAN_DATA_MAX

int ehss_linux_can_open_socket(ehss_linux_can_t *t, const char *prog, const char *ifname,
                               const uint32_t *ids, int n_ids)
{
    struct sockaddr_can addr;
    struct ifreq ifr;
    struct can_filter filt[EHSS_LINUX_CAN_MAX_FILTERS];
    int i;
    int s = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (s < 0) {
        fprintf(stderr, "%s: socket(AF_CAN): %s (no SocketCAN in this kernel?)\n", prog,
                strerror(errno));
        return -1;
    }
    memset(&ifr, 0, sizeof ifr);
    if (strlen(ifname) >= sizeof ifr.ifr_name) {
        fprintf(stderr, "%s: interface name too long: %s\n", prog, ifname);
        close(s);
        return -1;
    }
    strncpy(ifr.ifr_name, ifname, sizeof ifr.ifr_name - 1u);
    if (ioctl(s, SIOCGIFINDEX, &ifr) < 0) {
        fprintf(stderr, "%s: no CAN interface %s: %s\n", prog, ifname, strerror(errno));
        close(s);
        return -1;
    }
    if (n_ids > EHSS_LINUX_CAN_MAX_FILTERS) {
        n_ids = EHSS_LINUX_CAN_MAX_FILTERS;
    }
    for (i = 0; i < n_ids; i++) {
        filt[i].can_id = ids[i];
        filt[i].can_mask = CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG;
    }
    if (n_ids > 0 && setsockopt(s, SOL_CAN_RAW, CAN_RAW_FILTER, filt,
                                (socklen_t)((size_t)n_ids * sizeof filt[0])) < 0) {
        fprintf(stderr, "%s: CAN_RAW_FILTER: %s\n", prog, strerror(errno));
        close(s);
        return -1;
    }
    memset(&addr, 0, sizeof addr);
    addr.can_family = AF_CAN;
    addr.can_ifindex = ifr.ifr_ifindex;
    if (bind(s, (struct sockaddr *)&addr, sizeof addr) < 0) {
        fprintf(stderr, "%s: bind %s: %s\n", prog, ifname, strerror(errno));
        close(s);
        return -1;
    }
    /* the socket stays blocking: every send and recv below passes MSG_DONTWAIT */
    memset(t, 0, sizeof *t);
    t->fd_rx = t->fd_tx = s;
    t->kind = EHSS_LINUX_CAN_SOCKET;
    return 0;
}

void ehss_linux_can_open_stdio(ehss_linux_can_t *t, unsigned flags)
{
    memset(t, 0, sizeof *t);
    t->fd_rx = 0;
    t->fd_tx = 1;
    t->kind = EHSS_LINUX_CAN_STDIO;
    t->rec = EHSS_LINUX_CAN_REC;
    if ((flags & EHSS_LINUX_CAN_STDIN_NONBLOCK) != 0u) {
        (void)fcntl(0, F_SETFL, fcntl(0, F_GETFL) | O_NONBLOCK);
    }
    if ((flags & EHSS_LINUX_CAN_STDOUT_NONBLOCK) != 0u) {
        /* records are 16 or 72 bytes < PIPE_BUF: a non-blocking write is whole or EAGAIN */
        (void)fcntl(1, F_SETFL, fcntl(1, F_GETFL) | O_NONBLOCK);
    }
}

int ehss_linux_can_use_fd(ehss_linux_can_t *t, const char *prog, int brs)
{
    t->canfd = 1;
    t->brs = brs != 0;
    t->rec = EHSS_LINUX_CAN_FD_REC;
    if (t->kind == EHSS_LINUX_CAN_SOCKET) {
        int on = 1;
        if (setsockopt(t->fd_rx, SOL_CAN_RAW, CAN_RAW_FD_FRAMES, &on, sizeof on) < 0) {
            fprintf(stderr, "%s: CAN_RAW_FD_FRAMES: %s (a kernel without CAN FD?)\n", prog,
                    strerror(errno));
            return -1;
        }
    }
    return 0;
}

static void put32(uint8_t *b, uint32_t v)
{
    b[0] = (uint8_t)(v & 0xFFu);
    b[1] = (uint8_t)((v >> 8) & 0xFFu);
    b[2] = (uint8_t)((v >> 16) & 0xFFu);
    b[3] = (uint8_t)((v >> 24) & 0xFFu);
}

int ehss_linux_can_send(ehss_linux_can_t *t, uint32_t id, uint8_t len, const uint8_t *data)
{
    if (t->kind == EHSS_LINUX_CAN_STDIO) {
        uint8_t rec[EHSS_LINUX_CAN_FD_REC];
        size_t n = t->canfd ? (size_t)DATA_MAX : 8u;
        memset(rec, 0, sizeof rec);
        put32(rec, id);
        rec[4] = len;
        if (t->canfd && t->brs) {
            rec[5] = CANFD_BRS;
        }
        memcpy(rec + 8, data, n);
        return write(t->fd_tx, rec, t->rec) == (ssize_t)t->rec ? 0 : -1;
    }
    if (t->kind == EHSS_LINUX_CAN_SOCKET && t->canfd) {
        struct canfd_frame cf;
        memset(&cf, 0, sizeof cf);
        cf.can_id = id & CAN_SFF_MASK;
        cf.len = len > DATA_MAX ? (uint8_t)DATA_MAX : len;
        cf.flags = (uint8_t)(t->brs ? CANFD_BRS : 0);
        memcpy(cf.data, data, cf.len);
        return send(t->fd_tx, &cf, sizeof cf, MSG_DONTWAIT) == (ssize_t)sizeof cf ? 0 : -1;
    }
    if (t->kind == EHSS_LINUX_CAN_SOCKET) {
        struct can_frame cf;
        memset(&cf, 0, sizeof cf);
        cf.can_id = id & CAN_SFF_MASK;
        cf.len = len > 8u ? 8u : len;
        memcpy(cf.data, data, cf.len);
        return send(t->fd_tx, &cf, sizeof cf, MSG_DONTWAIT) == (ssize_t)sizeof cf ? 0 : -1;
    }
    return 0;   /* no bus: nowhere to go, never fails */
}

int ehss_linux_can_wait(ehss_linux_can_t *t, int timeout_ms)
{
    struct pollfd p;
    int rc;
    if (t->kind == EHSS_LINUX_CAN_NONE) {
        if (timeout_ms > 0) {
            struct timespec ts;
            ts.tv_sec = (time_t)(timeout_ms / 1000);
            ts.tv_nsec = (long)(timeout_ms % 1000) * 1000000L;
            nanosleep(&ts, NULL);
        }
        return 0;
    }
    if (t->at_eof) {
        return -1;
    }
    if (t->kind == EHSS_LINUX_CAN_STDIO && t->inlen >= t->rec) {
        return 1;
    }
    p.fd = t->fd_rx;
    p.events = POLLIN;
    p.revents = 0;
    rc = poll(&p, 1u, timeout_ms);
    if (rc < 0) {
        return errno == EINTR ? 0 : -1;
    }
    if (rc == 0) {
        return 0;
    }
    /* only POLLIN was asked for: anything else is POLLERR or POLLNVAL */
    return (p.revents & (POLLIN | POLLHUP)) != 0 ? 1 : -1;
}

int ehss_linux_can_read(ehss_linux_can_t *t, uint32_t *id, uint8_t *len, uint8_t *data)
{
    if (t->kind == EHSS_LINUX_CAN_STDIO) {
        if (t->inlen < t->rec) {
            /* whole records only in the buffer's room: it holds 64 of either size */
            size_t room = (sizeof t->inbuf / t->rec) * t->rec - t->inlen;
            ssize_t r = read(t->fd_rx, t->inbuf + t->inlen, room);
            if (r == 0) {
                t->at_eof = 1;
                return -1;
            }
            if (r < 0) {
                return (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) ? 0 : -1;
            }
            t->inlen += (size_t)r;
            if (t->inlen < t->rec) {
                return 0;
            }
        }
        *id = (uint32_t)t->inbuf[0] | ((uint32_t)t->inbuf[1] << 8)
              | ((uint32_t)t->inbuf[2] << 16) | ((uint32_t)t->inbuf[3] << 24);
        *len = t->inbuf[4];
        memset(data, 0, DATA_MAX);
        memcpy(data, t->inbuf + 8, t->rec - 8u);
        t->inlen -= t->rec;
        memmove(t->inbuf, t->inbuf + t->rec, t->inlen);
        return 1;
    }
    if (t->kind == EHSS_LINUX_CAN_SOCKET && t->canfd) {
        struct canfd_frame cf;
        ssize_t r = recv(t->fd_rx, &cf, sizeof cf, MSG_DONTWAIT);
        if (r < 0) {
            return (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) ? 0 : -1;
        }
        if (r != (ssize_t)CANFD_MTU && r != (ssize_t)CAN_MTU) {
            return -1;
        }
        if ((cf.can_id & (CAN_ERR_FLAG | CAN_RTR_FLAG)) != 0u) {
            return 0;
        }
        *id = cf.can_id & CAN_SFF_MASK;
        *len = cf.len > DATA_MAX ? (uint8_t)DATA_MAX : cf.len;
        memset(data, 0, DATA_MAX);
        memcpy(data, cf.data, *len);
        return 1;
    }
    if (t->kind == EHSS_LINUX_CAN_SOCKET) {
        struct can_frame cf;
        ssize_t r = recv(t->fd_rx, &cf, sizeof cf, MSG_DONTWAIT);
        if (r < 0) {
            return (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) ? 0 : -1;
        }
        if (r != (ssize_t)sizeof cf) {
            return -1;
        }
        if ((cf.can_id & (CAN_ERR_FLAG | CAN_RTR_FLAG)) != 0u) {
            return 0;
        }
        *id = cf.can_id & CAN_SFF_MASK;
        *len = cf.len > 8u ? 8u : cf.len;
        memset(data, 0, DATA_MAX);
        memcpy(data, cf.data, *len);
        return 1;
    }
    return 0;
}
