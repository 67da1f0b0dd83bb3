/*
 * main.c - the native Linux controller node: the generated controller and pack/unpack, the
 * portable task, and the Linux port (SocketCAN or stdio records).
 *
 * Usage: ehss-node (--can IFNAME | --stdio) [--compensator on|off] [--lockstep]
 *                  [--idle-timeout-ms N] [--cpu N] [--priority P] [--no-rt]
 *
 *   --cpu N        pin the process to CPU N
 *   --priority P   SCHED_FIFO priority 1..99 (default 40, below the native plant's 50) when
 *                  free-running; memory is locked too (ehss_linux_rt.c, as the plant does)
 *   --no-rt        free-running without SCHED_FIFO and mlockall
 * With --lockstep the node keeps the scheduling it was started with (as the plant in
 * lockstep), pinned if --cpu says so, and runs no timer: the task's watchdogs count the host's
 * setpoints as control periods (ehss_task.h).
 *
 * Runs until SIGINT/SIGTERM, the end of stdin (--stdio), or no frame for N ms (exit 3: the
 * peer is lost). On stderr: at most one line about real-time privileges, the ready line, and
 * on exit one JSON line of counters.
 * Exit: 0 stopped, 2 bad argument, 3 peer lost, 4 transport error.
 */
#define _DEFAULT_SOURCE 1

#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ehss_linux_rt.h"
#include "ehss_port_linux.h"
#include "ehss_task.h"

static volatile sig_atomic_t stop_flag;

static void on_signal(int sig)
{
    (void)sig;
    stop_flag = 1;
}

static ehss_linux_rt_t rt = EHSS_LINUX_RT_INIT;

static int usage(const char *msg)
{
    fprintf(stderr, "ehss-node: %s\nusage: ehss-node (--can IFNAME | --stdio) "
            "[--compensator on|off] [--lockstep] [--idle-timeout-ms N] [--cpu N] "
            "[--priority 1..99] [--no-rt]\n", msg);
    return 2;
}

static void print_rt(void)
{
    fprintf(stderr, "\"sched\": \"%s\", \"priority\": %d, \"mlock\": %s, \"cpu\": %d",
            rt.fifo ? "fifo" : "other", rt.priority, rt.mlocked ? "true" : "false", rt.cpu);
}

static void print_stats(const ehss_task_t *t, const char *why)
{
    uint32_t rx, tx, tx_err;
    ehss_linux_counts(&rx, &tx, &tx_err);
    fprintf(stderr, "{\"ehss_node\": \"%s\", \"steps\": %lu, \"rx_ok\": %lu, "
            "\"rx_rejected\": %lu, \"rx_lost\": %lu, \"rx_unpaired\": %lu, "
            "\"rx_ignored\": %lu, \"tx_ok\": %lu, \"tx_failed\": %lu, \"fault\": %u, "
            "\"exec_us_max\": %lu, \"port_rx\": %lu, \"port_tx\": %lu, \"rt\": {", why,
            (unsigned long)t->steps, (unsigned long)t->rx_ok, (unsigned long)t->rx_rejected,
            (unsigned long)t->rx_lost, (unsigned long)t->rx_unpaired,
            (unsigned long)t->rx_ignored, (unsigned long)t->tx_ok,
            (unsigned long)t->tx_failed, (unsigned)t->fault, (unsigned long)t->exec_us_max,
            (unsigned long)rx, (unsigned long)tx);
    print_rt();
    fprintf(stderr, "}}\n");
    (void)tx_err;
}

int main(int argc, char **argv)
{
    static ehss_task_t task;
    const char *ifname = NULL;
    int stdio_mode = 0;
    int lockstep = 0;
    int comp = 1;
    long idle_ms = 0;
    long cpu = -1, priority = 40;
    int use_rt = 1;
    int i;
    int64_t next_tick;
    int64_t last_rx;
    const int64_t period = (int64_t)EHSS_CTRL_PERIOD_US;
#if EHSS_CAN_FD
    const uint32_t ids[] = {EHSS_CAN_SENSOR_ID, EHSS_CAN_SETPOINT_ID};
#else
    const uint32_t ids[] = {EHSS_CAN_SENSOR_ID, EHSS_CAN_POSITION_ID, EHSS_CAN_SETPOINT_ID};
#endif
    struct sigaction sa;
    const char *why = "stopped";
    int status = 0;

    for (i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--can") == 0 && i + 1 < argc) {
            ifname = argv[++i];
        } else if (strcmp(argv[i], "--stdio") == 0) {
            stdio_mode = 1;
        } else if (strcmp(argv[i], "--lockstep") == 0) {
            lockstep = 1;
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
            char *end = NULL;
            idle_ms = strtol(argv[++i], &end, 10);
            if (end == NULL || *end != '\0' || idle_ms < 0) {
                return usage("--idle-timeout-ms: allowed: a whole number of ms >= 0");
            }
        } else {
            return usage("unknown or incomplete argument");
        }
    }
    if ((ifname == NULL) == (stdio_mode == 0)) {
        return usage("give exactly one of --can IFNAME and --stdio");
    }
    if (cpu >= 0 && ehss_linux_rt_pin(&rt, "ehss-node", (int)cpu) != 0) {
        return 2;
    }
    if (stdio_mode ? ehss_linux_open_stdio()
                   : ehss_linux_open_can(ifname, ids, (int)(sizeof ids / sizeof ids[0]))) {
        return 4;
    }
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);
    if (!lockstep) {
        ehss_linux_rt_setup(&rt, "ehss-node", (int)priority, use_rt);
    }

    ehss_task_init(&task, (uint8_t)comp);
    task.lockstep = (uint8_t)(lockstep ? 1u : 0u);
    fprintf(stderr, "{\"ehss_node\": \"ready\", ");
    print_rt();
    fprintf(stderr, "}\n");
    next_tick = ehss_linux_now_us() + period;
    last_rx = ehss_linux_now_us();
    while (!stop_flag) {
        int64_t now = ehss_linux_now_us();
        int64_t wait = lockstep ? 100000 : next_tick - now;
        int rc = ehss_linux_wait(wait);
        now = ehss_linux_now_us();
        if (rc < 0) {
            why = stdio_mode ? "end of input" : "receive error";
            status = stdio_mode ? 0 : 4;
            break;
        }
        if (rc > 0) {
            uint32_t before = task.rx_ok + task.rx_rejected + task.rx_ignored;
            (void)ehss_task_poll(&task);
            if (task.rx_ok + task.rx_rejected + task.rx_ignored != before) {
                last_rx = now;
            }
            if (task.rx_errors != 0u && stdio_mode) {
                why = "end of input";
                break;
            }
        }
        if (!lockstep) {
            while (now >= next_tick) {
                ehss_task_tick(&task);
                next_tick += period;
            }
        }
        if (idle_ms > 0 && now - last_rx > (int64_t)idle_ms * 1000) {
            why = "peer lost";
            status = 3;
            break;
        }
    }
    print_stats(&task, why);
    return status;
}
