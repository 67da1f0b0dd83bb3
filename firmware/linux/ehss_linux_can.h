/*
 * ehss_linux_can.h - the one Linux CAN transport of the two native programs: the controller
 * node (ehss_port_linux.c) and the plant (hil/native/plant_main.c). Plain C99 + POSIX.
 *
 * Two kinds of bus: a raw SocketCAN socket (AF_CAN, CAN_RAW) filtered to the identifiers the
 * program receives, or, where the bus is not SocketCAN, 16-byte records in the layout of
 * struct can_frame over stdin (frames in) and stdout (frames out), which a host process
 * bridges to its bus (ehss.hil.rig.stdio_bridge.StdioBridge). Record: identifier (u32, little
 * endian), length (u8), 3 pad bytes, 8 data bytes. For a CAN FD message set
 * (ehss_linux_can_use_fd) the frames are CAN FD: 72-byte records in the layout of struct
 * canfd_frame (identifier, length, flags with CANFD_BRS = 1, 2 pad bytes, 64 data bytes), and
 * the socket takes CAN FD frames (CAN_RAW_FD_FRAMES; the interface needs mtu 72).
 *
 * One frame at a time: ehss_linux_can_send() never blocks on the socket;
 * ehss_linux_can_wait() polls; ehss_linux_can_read() takes one frame if one is there. One
 * thread may read while another sends. Error messages go to stderr, one line each, starting
 * with the program name the caller passes in.
 */
#ifndef EHSS_LINUX_CAN_H
#define EHSS_LINUX_CAN_H

#include <stddef.h>
#include <stdint.h>

#define EHSS_LINUX_CAN_REC 16          /* bytes of one stdio record (struct can_frame) */
#define EHSS_LINUX_CAN_FD_REC 72       /* bytes of one CAN FD stdio record (struct canfd_frame) */
#define EHSS_LINUX_CAN_DATA_MAX 64     /* data bytes of a CAN FD frame, and of every data buffer */
#define EHSS_LINUX_CAN_MAX_FILTERS 8   /* identifiers a socket can be filtered to */

enum {
    EHSS_LINUX_CAN_NONE = 0,   /* no bus: sends go nowhere and succeed, nothing is received */
    EHSS_LINUX_CAN_SOCKET,     /* a raw SocketCAN socket */
    EHSS_LINUX_CAN_STDIO       /* records on stdin/stdout */
};

/* Stdio flags: which side of the pipe pair is made non-blocking (O_NONBLOCK). */
#define EHSS_LINUX_CAN_STDIN_NONBLOCK 1u
#define EHSS_LINUX_CAN_STDOUT_NONBLOCK 2u

typedef struct {
    int kind;        /* EHSS_LINUX_CAN_*; a zeroed struct is EHSS_LINUX_CAN_NONE */
    int fd_rx;
    int fd_tx;
    int at_eof;      /* stdio: stdin has ended */
    int canfd;       /* CAN FD frames (ehss_linux_can_use_fd) */
    int brs;         /* CAN FD: sent with the bit-rate switch */
    size_t rec;      /* stdio: bytes of a record, EHSS_LINUX_CAN_REC or _FD_REC */
    size_t inlen;    /* stdio: bytes buffered in inbuf */
    uint8_t inbuf[EHSS_LINUX_CAN_FD_REC * 64];
} ehss_linux_can_t;

/* Open a raw CAN socket on interface ifname (vcan0, can0, ...) that receives only the
 * standard data frames with the n_ids identifiers in ids (at most EHSS_LINUX_CAN_MAX_FILTERS;
 * 0: every frame). 0, or -1 with a line "PROG: ..." on stderr (prog: the program's name). */
int ehss_linux_can_open_socket(ehss_linux_can_t *t, const char *prog, const char *ifname,
                               const uint32_t *ids, int n_ids);

/* Use stdin/stdout records as the bus; flags: EHSS_LINUX_CAN_*_NONBLOCK. */
void ehss_linux_can_open_stdio(ehss_linux_can_t *t, unsigned flags);

/* After opening: the message set is CAN FD (sent with the bit-rate switch where brs != 0):
 * 72-byte records, or CAN_RAW_FD_FRAMES on the socket. 0, or -1 with a line on stderr. */
int ehss_linux_can_use_fd(ehss_linux_can_t *t, const char *prog, int brs);

/* Send one frame of len bytes (data holds EHSS_LINUX_CAN_DATA_MAX; a record carries all of
 * the frame's 8 or 64, a socket frame the first min(len, 8 or 64)) without waiting for the
 * socket's queue: 0 sent, -1 not (queue full, pipe closed, ...). With no bus: 0. */
int ehss_linux_can_send(ehss_linux_can_t *t, uint32_t id, uint8_t len, const uint8_t *data);

/* Wait up to timeout_ms (-1: forever) until a frame can be read: 1 readable (or a record
 * already buffered), 0 timeout or interrupted (EINTR), -1 end of input or error. With no bus:
 * sleeps timeout_ms (if > 0) and returns 0. */
int ehss_linux_can_wait(ehss_linux_can_t *t, int timeout_ms);

/* Take one frame if there is one, with at most one read: 1 with *id (11 bits), *len (at most
 * 8, CAN FD 64) and data[0..63] (zero past len) filled, 0 none yet (nothing readable, a
 * partial record, an error or remote frame skipped, EINTR), -1 end of input or error. Does not
 * block on a non-blocking descriptor, nor after ehss_linux_can_wait() returned 1. */
int ehss_linux_can_read(ehss_linux_can_t *t, uint32_t *id, uint8_t *len, uint8_t *data);

#endif /* EHSS_LINUX_CAN_H */
