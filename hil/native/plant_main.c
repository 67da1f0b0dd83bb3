/*
 * plant_main.c - the native plant node: the plant's C inner loop (plant_core.c), the generated
 * CAN pack/unpack (ehss_can.c) and a CAN transport in one executable. Hand-written. This file
 * is its main: the arguments, the set-up, the loop chosen, the result file.
 *
 * Usage: ehss-plant --params FILE --result FILE (--can IFNAME | --stdio | --no-bus)
 *                   [--cpu N] [--priority P] [--no-rt] [--compute-bench]
 *                   [--inject KIND@PERIOD[,...]]
 *
 *   --can IFNAME   a raw SocketCAN socket on IFNAME (vcan0, can0, ...)
 *   --stdio        16-byte struct can_frame records on stdin/stdout (the host bridges them to
 *                  its python-can bus, as for the native controller node)
 *   --no-bus       frames are packed but go nowhere (the loop's timing without CAN)
 *   --cpu N        pin the process to CPU N
 *   --priority P   SCHED_FIFO priority 1..99 (default 50) in real time
 *   --no-rt        real time without SCHED_FIFO and mlockall
 *   --compute-bench  run the period's work (advance, measure, pack) PERIODS times back to back
 *                  and record its duration; no waiting, no bus
 *   --inject LIST  faults to inject (plant_faults.h; the kinds of ehss.hil.native.plant_faults), e.g.
 *                  bad-crc@100,sensor-stall@400
 *
 * The parameters (plant, initial state, sensor scaling, mode, periods, timeouts) come from
 * FILE, see plant_params.h. On stderr: at most one line about real-time privileges, then
 * {"ehss_plant": "ready", ...} once the transport is open; an error is one line. The counters
 * and histograms go to RESULT (JSON, written once at the end, also after a lost peer).
 *
 * The other files, one job each: plant_params.c (the parameter file), plant_time.c (clock,
 * sleeps, signals), plant_hist.c (histograms), plant_rx.c (receiving: the receive thread and
 * its ring), plant_protocol.c (the plant's side of the CAN protocol and its model, where the
 * injected faults take effect), plant_faults.c (the injected faults: the list, which apply at
 * a period, the record of those applied), plant_loops.c (lockstep, real time, compute
 * benchmark: how they run is described in plant_loops.h), plant_result.c (the result file);
 * shared with the native controller node:
 * firmware/linux/ehss_linux_can.c (the transport) and ehss_linux_rt.c (real-time set-up).
 *
 * Exit: 0 done, 2 bad argument or parameter file, 3 peer lost, 4 transport error, 5 stopped
 * by a signal (SIGINT or SIGTERM end the run at once; the result file is written all the same,
 * "terminated" to the host).
 */
#define _DEFAULT_SOURCE 1

#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "ehss_can.h"
#include "ehss_linux_can.h"
#include "ehss_linux_rt.h"
#include "plant_faults.h"
#include "plant_loops.h"
#include "plant_params.h"
#include "plant_protocol.h"
#include "plant_result.h"
#include "plant_rx.h"
#include "plant_time.h"

static ehss_linux_rt_t rt = EHSS_LINUX_RT_INIT;

static int usage(const char *msg)
{
    fprintf(stderr, EHSS_PLANT_PROG ": %s; usage: " EHSS_PLANT_PROG " --params FILE --result "
            "FILE (--can IFNAME | --stdio | --no-bus) [--cpu N] [--priority 1..99] [--no-rt] "
            "[--compute-bench] [--inject KIND@PERIOD[,...]]\n", msg);
    return 2;
}

int main(int argc, char **argv)
{
    static const uint32_t rx_ids[2] = {EHSS_CAN_COMMAND_ID, EHSS_CAN_SETPOINT_ID};
    const char *params = NULL, *result = NULL, *ifname = NULL;
    int stdio_mode = 0, no_bus = 0, use_rt = 1, compute_bench = 0;
    long cpu = -1, priority = 50;
    int i, status = 0, transports;
    const char *why = "done";
    pthread_t rx;
    int rx_started = 0;

    for (i = 1; i < argc; i++) {
        const char *a = argv[i];
        int has = i + 1 < argc;
        if (strcmp(a, "--params") == 0 && has) {
            params = argv[++i];
        } else if (strcmp(a, "--result") == 0 && has) {
            result = argv[++i];
        } else if (strcmp(a, "--can") == 0 && has) {
            ifname = argv[++i];
        } else if (strcmp(a, "--stdio") == 0) {
            stdio_mode = 1;
        } else if (strcmp(a, "--no-bus") == 0) {
            no_bus = 1;
        } else if (strcmp(a, "--no-rt") == 0) {
            use_rt = 0;
        } else if (strcmp(a, "--compute-bench") == 0) {
            compute_bench = 1;
        } else if (strcmp(a, "--inject") == 0 && has) {
            if (plant_faults_parse(argv[++i]) != 0) {
                return 2;
            }
        } else if (strcmp(a, "--cpu") == 0 && has) {
            if (ehss_linux_rt_number(argv[++i], 0, EHSS_LINUX_RT_CPU_MAX, &cpu) != 0) {
                return usage("--cpu: allowed: a CPU number 0..1023");
            }
        } else if (strcmp(a, "--priority") == 0 && has) {
            if (ehss_linux_rt_number(argv[++i], 1, 99, &priority) != 0) {
                return usage("--priority: allowed: 1..99");
            }
        } else {
            return usage("unknown or incomplete argument");
        }
    }
    transports = (ifname != NULL) + stdio_mode + no_bus;
    if (params == NULL || result == NULL) {
        return usage("--params and --result are required");
    }
    if (transports != 1 && !(compute_bench && transports == 0)) {
        return usage("give exactly one of --can IFNAME, --stdio and --no-bus");
    }
    if (ehss_pf_load(params, EHSS_CAN_SENSOR_LEN) != 0 || plant_faults_check() != 0) {
        return 2;
    }
    memcpy(plant_state, ehss_pf + EHSS_PF_STATE, sizeof plant_state);
    if (cpu >= 0 && ehss_linux_rt_pin(&rt, EHSS_PLANT_PROG, (int)cpu) != 0) {
        return 2;
    }
    if (ifname != NULL
        && ehss_linux_can_open_socket(&plant_bus, EHSS_PLANT_PROG, ifname, rx_ids, 2) != 0) {
        return 4;
    }
    if (stdio_mode) {
        ehss_linux_can_open_stdio(&plant_bus, EHSS_LINUX_CAN_STDOUT_NONBLOCK);
    }
#if EHSS_CAN_FD
    if ((ifname != NULL || stdio_mode)
        && ehss_linux_can_use_fd(&plant_bus, EHSS_PLANT_PROG, EHSS_CAN_BRS) != 0) {
        return 4;
    }
#endif
    plant_catch_signals();

    if (compute_bench) {
        ehss_linux_rt_setup(&rt, EHSS_PLANT_PROG, (int)priority, use_rt);
        fprintf(stderr, "{\"ehss_plant\": \"ready\", \"mode\": \"compute-bench\"}\n");
        plant_run_compute_bench();
    } else if (ehss_pf[EHSS_PF_MODE] == 0.0) {
        fprintf(stderr, "{\"ehss_plant\": \"ready\", \"mode\": \"lockstep\"}\n");
        status = plant_run_lockstep();
    } else {
        ehss_linux_rt_setup(&rt, EHSS_PLANT_PROG, (int)priority, use_rt);
        if (plant_bus.kind != EHSS_LINUX_CAN_NONE) {
            pthread_attr_t attr;
            pthread_attr_init(&attr);
            pthread_attr_setstacksize(&attr, 64u * 1024u);   /* locked memory stays small */
            if (pthread_create(&rx, &attr, plant_rx_thread, NULL) != 0) {
                fprintf(stderr, EHSS_PLANT_PROG ": cannot start the receive thread\n");
                return 4;
            }
            pthread_attr_destroy(&attr);
            rx_started = 1;
        }
        fprintf(stderr, "{\"ehss_plant\": \"ready\", \"mode\": \"realtime\", \"sched\": "
                "\"%s\", \"priority\": %d, \"mlock\": %s, \"cpu\": %d}\n",
                rt.fifo ? "fifo" : "other", rt.priority, rt.mlocked ? "true" : "false",
                rt.cpu);
        status = plant_run_realtime();
    }
    if (status == 3) {
        why = "peer lost";
    } else if (status == 4) {
        why = "transport error";
    } else if (status == 5) {
        why = "stopped";
        snprintf(plant_error, sizeof plant_error, "plant: stopped by a signal at step %lu",
                 (unsigned long)plant_count.steps);
    }
    if (plant_error[0] && status != 5) {
        fprintf(stderr, "%s\n", plant_error);
    }
    if (plant_write_result(result, why, status, &rt) != 0 && status == 0) {
        status = 4;
    }
    (void)rx_started;       /* returning from main ends the receive thread too */
    return status;
}
