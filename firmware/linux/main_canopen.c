/*
 * main_canopen.c - the native Linux controller node of the CiA 408 profile (can.profile =
 * "cia408"): the generated controller and object dictionary, the CANopen device of
 * firmware/core (co_node.c and its services) and the Linux port (SocketCAN or stdio records,
 * ehss_port_canopen.c, the ehss profile node's transport and clock).
 *
 * Usage: ehss-canopen-node (--can IFNAME | --stdio) [--compensator on|off]
 *                          [--idle-timeout-ms N] [--cpu N] [--priority P] [--no-rt]
 *
 *   --compensator  the value of 0x2102 after boot (default: the config's); an NMT reset node
 *                  sets the config's again
 *   --cpu N        pin the process to CPU N
 *   --priority P   SCHED_FIFO priority 1..99 (default 40, below the native plant's 50); memory
 *                  is locked too (ehss_linux_rt.c)
 *   --no-rt        without SCHED_FIFO and mlockall
 *
 * The device boots into pre-operational (its boot-up message) and waits for its master. Every
 * received frame goes to co_node_receive() as it is read; the timers (co_node_process():
 * heartbeat producer and consumer, SYNC watchdog, SDO timeout, event-driven TPDOs) run after
 * every batch of frames and at least every PROCESS_EVERY_US. Time is ehss_port_micros()
 * (CLOCK_MONOTONIC in us, wrapping at 2^32 as co_node expects). The socket receives every
 * identifier: a master may move the SYNC, the PDOs and the heartbeat it sends by SDO. Classic
 * CAN frames only (the device's PDOs are 8 bytes at most).
 *
 * Runs until SIGINT/SIGTERM, the end of stdin (--stdio), or no frame for N ms (exit 3: the
 * master is lost). On stderr: at most one line about real-time privileges, the ready line, and
 * on exit one JSON line of counters.
 * Exit: 0 stopped, 2 bad argument, 3 peer lost, 4 transport error.
 */
#define _DEFAULT_SOURCE 1

#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "co_node.h"
#include "ehss_linux_rt.h"
#include "ehss_port_canopen.h"

#define PROG "ehss-canopen-node"
#define PROCESS_EVERY_US 1000

static volatile sig_atomic_t stop_flag;

static void on_signal(int sig)
{
    (void)sig;
    stop_flag = 1;
}

static ehss_linux_rt_t rt = EHSS_LINUX_RT_INIT;

static int usage(const char *msg)
{
    fprintf(stderr, PROG ": %s\nusage: " PROG " (--can IFNAME | --stdio) "
            "[--compensator on|off] [--idle-timeout-ms N] [--cpu N] [--priority 1..99] "
            "[--no-rt]\n", msg);
    return 2;
}

static void print_rt(void)
{
    fprintf(stderr, "\"sched\": \"%s\", \"priority\": %d, \"mlock\": %s, \"cpu\": %d",
            rt.fifo ? "fifo" : "other", rt.priority, rt.mlocked ? "true" : "false", rt.cpu);
}

/* The counters of CanopenPythonNode.stop (hil/rig/canopen_node.py), and the port's. */
static void print_stats(const co_node_t *n, const char *why)
{
    uint32_t rx, tx;
    ehss_canopen_port_counts(&rx, &tx);
    fprintf(stderr, "{\"ehss_node\": \"%s\", \"profile\": \"cia408\", \"tx_ok\": %lu, "
            "\"tx_failed\": %lu, \"rx_frames\": %lu, \"rx_ignored\": %lu, \"emcy_sent\": %lu, "
            "\"steps\": %lu, \"fault\": %u, \"state\": %u, \"nmt_state\": %u, "
            "\"port_rx\": %lu, \"port_tx\": %lu, \"rt\": {", why,
            (unsigned long)n->tx_ok, (unsigned long)n->tx_failed,
            (unsigned long)n->rx_frames, (unsigned long)n->rx_ignored,
            (unsigned long)n->emcy_sent, (unsigned long)n->app.steps, (unsigned)n->app.fault,
            (unsigned)n->app.state, (unsigned)co_node_nmt_state(n), (unsigned long)rx,
            (unsigned long)tx);
    print_rt();
    fprintf(stderr, "}}\n");
}

int main(int argc, char **argv)
{
    static co_node_t node;
    const char *ifname = NULL;
    int stdio_mode = 0;
    int comp = -1;
    long idle_ms = 0;
    long cpu = -1, priority = 40;
    int use_rt = 1;
    int i;
    int64_t last_rx;
    struct sigaction sa;
    const char *why = "stopped";
    int status = 0;

    for (i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--can") == 0 && i + 1 < argc) {
            ifname = argv[++i];
        } else if (strcmp(argv[i], "--stdio") == 0) {
            stdio_mode = 1;
        } else if (strcmp(argv[i], "--compensator") == 0 && i + 1 < argc) {
            i++;
            if (strcmp(argv[i], "on") == 0) {
                comp = 1;
            } else if (strcmp(argv[i], "off") == 0) {
                comp = 0;
            } else {
                return usage("--compensator: allowed: on, off");
            }
        } else if (strcmp(argv[i], "--cpu") == 0 && i + 1 < argc) {
            if (ehss_linux_rt_number(argv[++i], 0, EHSS_LINUX_RT_CPU_MAX, &cpu) != 0) {
                return usage("--cpu: allowed: a CPU number 0..1023");
            }
        } else if (strcmp(argv[i], "--priority") == 0 && i + 1 < argc) {
            if (ehss_linux_rt_number(argv[++i], 1, 99, &priority) != 0) {
                return usage("--priority: allowed: 1..99");
            }
        } else if (strcmp(argv[i], "--no-rt") == 0) {
            use_rt = 0;
        } else if (strcmp(argv[i], "--idle-timeout-ms") == 0 && i + 1 < argc) {
            if (ehss_linux_rt_number(argv[++i], 0, 86400000L, &idle_ms) != 0) {
                return usage("--idle-timeout-ms: allowed: a whole number of ms 0..86400000");
            }
        } else {
            return usage("unknown or incomplete argument");
        }
    }
    if ((ifname == NULL) == (stdio_mode == 0)) {
        return usage("give exactly one of --can IFNAME and --stdio");
    }
    if (cpu >= 0 && ehss_linux_rt_pin(&rt, PROG, (int)cpu) != 0) {
        return 2;
    }
    if (stdio_mode) {
        ehss_canopen_port_open_stdio();
    } else if (ehss_canopen_port_open_can(ifname) != 0) {
        return 4;
    }
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);
    ehss_linux_rt_setup(&rt, PROG, (int)priority, use_rt);

    co_node_init(&node, ehss_port_micros());
    if (comp >= 0) {
        node.od.compensator_on = (uint8_t)comp;
    }
    fprintf(stderr, "{\"ehss_node\": \"ready\", \"profile\": \"cia408\", ");
    print_rt();
    fprintf(stderr, "}\n");
    last_rx = ehss_canopen_port_now_us();
    while (!stop_flag) {
        int rc = ehss_canopen_port_wait(PROCESS_EVERY_US);
        int64_t now = ehss_canopen_port_now_us();
        if (rc < 0) {
            why = stdio_mode ? "end of input" : "receive error";
            status = stdio_mode ? 0 : 4;
            break;
        }
        if (rc > 0) {
            ehss_frame_t f;
            int got;
            while ((got = ehss_port_can_recv(&f)) > 0) {
                if (f.len <= 8u) {      /* a record's length byte is not to be trusted */
                    co_node_receive(&node, &f, ehss_port_micros());
                }
                last_rx = now;
            }
            if (got < 0) {
                why = stdio_mode ? "end of input" : "receive error";
                status = stdio_mode ? 0 : 4;
                break;
            }
        }
        co_node_process(&node, ehss_port_micros());
        if (idle_ms > 0 && now - last_rx > (int64_t)idle_ms * 1000) {
            why = "peer lost";
            status = 3;
            break;
        }
    }
    print_stats(&node, why);
    return status;
}
