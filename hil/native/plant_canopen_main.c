/*
 * plant_canopen_main.c - the native plant of a CANopen run (can.profile = "cia408"): the
 * plant's C inner loop (plant_core.c), its side of the device's PDOs (plant_canopen.c) and the
 * CAN transport in one executable, ehss-plant as the ehss profile's (plant_main.c), built from
 * these sources instead (ehss.hil.native.build). Hand-written.
 *
 * Usage: ehss-plant --params FILE --result FILE (--can IFNAME | --stdio) [--cpu N]
 *
 *   --can IFNAME   a raw SocketCAN socket on IFNAME, receiving the set-point PDO, SYNC and the
 *                  command PDO only
 *   --stdio        16-byte struct can_frame records on stdin/stdout (the host bridges them)
 *   --cpu N        pin the process to CPU N
 *
 * The parameters come from FILE (plant_params.h), its CO_* fields naming the PDOs; the run is
 * lockstep on the master's SYNC (plant_canopen.h). It keeps the scheduling it was started with
 * (as the ehss profile's plant in lockstep). On stderr: {"ehss_plant": "ready", ...} once the
 * transport is open; an error is one line. The counters and the latency histogram go to RESULT
 * (plant_result.c, the same JSON as the ehss profile's plant), also after a lost peer.
 *
 * Exit: 0 done, 2 bad argument or parameter file, 3 peer lost, 4 transport error, 5 stopped
 * by a signal (SIGINT or SIGTERM; the result file is written all the same).
 */
#define _DEFAULT_SOURCE 1

#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "ehss_linux_can.h"
#include "ehss_linux_rt.h"
#include "plant_canopen.h"
#include "plant_loops.h"
#include "plant_params.h"
#include "plant_protocol.h"
#include "plant_result.h"
#include "plant_rx.h"
#include "plant_time.h"

#define PROG EHSS_PLANT_PROG

static ehss_linux_rt_t rt = EHSS_LINUX_RT_INIT;

static int usage(const char *msg)
{
    fprintf(stderr, PROG ": %s; usage: " PROG " --params FILE --result FILE (--can IFNAME | "
            "--stdio) [--cpu N]\n", msg);
    return 2;
}

int main(int argc, char **argv)
{
    const char *params = NULL, *result = NULL, *ifname = NULL;
    int stdio_mode = 0, i, status;
    long cpu = -1;
    const char *why = "done";
    uint32_t rx_ids[3];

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
        } else if (strcmp(a, "--cpu") == 0 && has) {
            if (ehss_linux_rt_number(argv[++i], 0, EHSS_LINUX_RT_CPU_MAX, &cpu) != 0) {
                return usage("--cpu: allowed: a CPU number 0..1023");
            }
        } else {
            return usage("unknown or incomplete argument");
        }
    }
    if (params == NULL || result == NULL) {
        return usage("--params and --result are required");
    }
    if ((ifname != NULL) + stdio_mode != 1) {
        return usage("give exactly one of --can IFNAME and --stdio");
    }
    if (ehss_pf_load(params, 8u) != 0 || plant_canopen_check() != 0) {
        return 2;
    }
    memcpy(plant_state, ehss_pf + EHSS_PF_STATE, sizeof plant_state);
    if (cpu >= 0 && ehss_linux_rt_pin(&rt, PROG, (int)cpu) != 0) {
        return 2;
    }
    plant_canopen_rx_ids(rx_ids);
    if (ifname != NULL
        && ehss_linux_can_open_socket(&plant_bus, PROG, ifname, rx_ids, 3) != 0) {
        return 4;
    }
    if (stdio_mode) {
        ehss_linux_can_open_stdio(&plant_bus, EHSS_LINUX_CAN_STDOUT_NONBLOCK);
    }
    plant_catch_signals();
    fprintf(stderr, "{\"ehss_plant\": \"ready\", \"mode\": \"lockstep\", \"profile\": "
            "\"cia408\"}\n");
    status = plant_canopen_run_lockstep();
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
    return status;
}
