/*
 * ehss_port_linux.h - the Linux port of ehss_port.h: a raw SocketCAN socket (AF_CAN), or, on
 * hosts without kernel CAN, 16-byte struct can_frame records over stdin/stdout (a host
 * process bridges them to its CAN bus). Receive is non-blocking; wait with
 * ehss_linux_wait(). The transport itself is ehss_linux_can.[ch], shared with the native
 * plant (hil/native/plant_main.c).
 */
#ifndef EHSS_PORT_LINUX_H
#define EHSS_PORT_LINUX_H

#include <stdint.h>

/* Open SocketCAN interface ifname, receiving only the given identifiers. 0, or -1 with a
 * message on stderr. */
int ehss_linux_open_can(const char *ifname, const uint32_t *ids, int n_ids);

/* Use stdin/stdout as the frame transport. Always 0. */
int ehss_linux_open_stdio(void);

/* Wait up to timeout_us for a frame to be readable: 1 readable, 0 timeout, -1 end of input
 * or error (errno kept; EINTR is returned as 0). */
int ehss_linux_wait(int64_t timeout_us);

/* Monotonic clock in microseconds. */
int64_t ehss_linux_now_us(void);

/* Frames received and sent through the port, and send errors. */
void ehss_linux_counts(uint32_t *rx, uint32_t *tx, uint32_t *tx_err);

#endif /* EHSS_PORT_LINUX_H */
