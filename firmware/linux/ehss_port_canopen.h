/*
 * ehss_port_canopen.h - the Linux port of ehss_port.h for the native CANopen node
 * (main_canopen.c): classic CAN frames on a raw SocketCAN socket that receives every
 * identifier, or 16-byte struct can_frame records over stdin/stdout (ehss_linux_can.h), and
 * the node's clock: CLOCK_MONOTONIC, as the ehss profile's node (ehss_port_linux.c) counts it.
 * Receive is non-blocking; wait with ehss_canopen_port_wait().
 */
#ifndef EHSS_PORT_CANOPEN_H
#define EHSS_PORT_CANOPEN_H

#include <stdint.h>

/* Open SocketCAN interface ifname (every identifier: a master may move the SYNC, the PDOs and
 * its heartbeat by SDO). 0, or -1 with a message on stderr. */
int ehss_canopen_port_open_can(const char *ifname);

/* Use stdin/stdout records as the bus. */
void ehss_canopen_port_open_stdio(void);

/* Wait up to timeout_us for a frame: 1 readable, 0 timeout or EINTR, -1 end of input or error. */
int ehss_canopen_port_wait(int64_t timeout_us);

/* CLOCK_MONOTONIC in microseconds. */
int64_t ehss_canopen_port_now_us(void);

/* Frames received and sent through the port. */
void ehss_canopen_port_counts(uint32_t *rx, uint32_t *tx);

#endif /* EHSS_PORT_CANOPEN_H */
