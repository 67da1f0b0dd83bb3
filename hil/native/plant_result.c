/*
 * plant_result.c - the native plant's result file (see plant_result.h): one JSON object,
 * written to PATH.tmp and renamed, so a reader never sees half of it.
 */
#define _DEFAULT_SOURCE 1

#include "plant_result.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "plant_faults.h"
#include "plant_hist.h"
#include "plant_loops.h"
#include "plant_params.h"
#include "plant_protocol.h"
#include "plant_rx.h"

static void json_str(FILE *fh, const char *s)
{
    fputc('"', fh);
    for (; *s; s++) {
        unsigned char c = (unsigned char)*s;
        if (c == '"' || c == '\\') {
            fprintf(fh, "\\%c", c);
        } else if (c < 0x20u) {
            fprintf(fh, "\\u%04x", c);
        } else {
            fputc(c, fh);
        }
    }
    fputc('"', fh);
}

int plant_write_result(const char *path, const char *why, int status,
                       const ehss_linux_rt_t *rt)
{
    const plant_counts_t *c = &plant_count;
    char tmp[4096];
    FILE *fh;
    int i, j;
    if (snprintf(tmp, sizeof tmp, "%s.tmp", path) >= (int)sizeof tmp) {
        fprintf(stderr, EHSS_PLANT_PROG ": result path too long\n");
        return -1;
    }
    fh = fopen(tmp, "w");
    if (fh == NULL) {
        fprintf(stderr, EHSS_PLANT_PROG ": result file %s: %s\n", tmp, strerror(errno));
        return -1;
    }
    fprintf(fh, "{\"ehss_plant\": ");
    json_str(fh, why);
    fprintf(fh, ", \"exit_status\": %d, \"error\": ", status);
    if (plant_error[0]) {
        json_str(fh, plant_error);
    } else {
        fprintf(fh, "null");
    }
    fprintf(fh, ", \"mode\": \"%s\", \"periods\": %lu, \"steps\": %lu, \"frames_sent\": %lu, "
            "\"tx_failed\": %lu, \"commands_accepted\": %lu, \"commands_rejected\": %lu, "
            "\"reject_codes\": [%lu, %lu, %lu, %lu, %lu, %lu, %lu, %lu], "
            "\"commands_lost\": %lu, "
            "\"commands_mismatched\": %lu, \"commands_unmatched\": %lu, "
            "\"deadline_misses\": %lu, \"overruns\": %lu, \"rx_dropped\": %lu, "
            "\"rt\": {\"sched\": \"%s\", \"priority\": %d, \"mlock\": %s, \"cpu\": %d}, "
            "\"hist_bin_us\": 1, \"hist_bins\": %d, ",
            ehss_pf[EHSS_PF_MODE] == 0.0 ? "lockstep" : "realtime",
            (unsigned long)ehss_pf[EHSS_PF_PERIODS], (unsigned long)c->steps,
            (unsigned long)c->frames_sent, (unsigned long)c->tx_failed,
            (unsigned long)c->cmd_accepted, (unsigned long)c->cmd_rejected,
            (unsigned long)c->reject_codes[0], (unsigned long)c->reject_codes[1],
            (unsigned long)c->reject_codes[2], (unsigned long)c->reject_codes[3],
            (unsigned long)c->reject_codes[4], (unsigned long)c->reject_codes[5],
            (unsigned long)c->reject_codes[6], (unsigned long)c->reject_codes[7],
            (unsigned long)c->cmd_lost, (unsigned long)c->cmd_mismatched,
            (unsigned long)c->cmd_unmatched, (unsigned long)c->deadline_misses,
            (unsigned long)c->overruns, (unsigned long)ring_dropped,
            rt->fifo ? "fifo" : "other", rt->priority, rt->mlocked ? "true" : "false", rt->cpu,
            EHSS_HIST_BINS);
    fprintf(fh, "\"rejected_by_reason\": [");
    for (i = 0; i < RJ_COUNT; i++) {
        fprintf(fh, "%s%lu", i ? ", " : "", (unsigned long)c->rejected[i]);
    }
    fprintf(fh, "], \"setpoints_accepted\": %lu, \"pending_dropped\": %lu, "
            "\"periods_without_command\": %lu, \"command_timeouts\": %lu, "
            "\"failsafe_periods\": %lu, \"silence_periods\": %lu, "
            "\"failsafe_since_period\": ",
            (unsigned long)c->setpoints_accepted, (unsigned long)c->pending_dropped,
            (unsigned long)c->periods_without_command, (unsigned long)c->command_timeouts,
            (unsigned long)c->failsafe_periods, (unsigned long)c->silence_periods);
    if (c->failsafe_since >= 0) {
        fprintf(fh, "%lld", (long long)c->failsafe_since);
    } else {
        fprintf(fh, "null");
    }
    fprintf(fh, ", \"injections_applied\": ");
    plant_faults_write_applied(fh);
    fprintf(fh, ", \"state\": [");
    for (i = 0; i < EHSS_PLANT_NSTATE; i++) {
        if (isfinite(plant_state[i])) {
            fprintf(fh, "%s%.17g", i ? ", " : "", plant_state[i]);
        } else {
            fprintf(fh, "%snull", i ? ", " : "");
        }
    }
    fprintf(fh, "], \"hist\": {");
    for (i = 0; i < H_COUNT; i++) {
        const hist_t *h = &hists[i];
        int first = 1;
        fprintf(fh, "%s\"%s\": {\"n\": %llu, \"overflow\": %lu, \"max_ns\": %lld, "
                "\"sum_ns\": %lld, \"bins\": [", i ? ", " : "", hist_names[i],
                (unsigned long long)h->n, (unsigned long)h->overflow, (long long)h->max_ns,
                (long long)h->sum_ns);
        for (j = 0; j < EHSS_HIST_BINS; j++) {
            if (h->bins[j] != 0u) {
                fprintf(fh, "%s[%d, %lu]", first ? "" : ", ", j, (unsigned long)h->bins[j]);
                first = 0;
            }
        }
        fprintf(fh, "]}");
    }
    fprintf(fh, "}}\n");
    if (fclose(fh) != 0 || rename(tmp, path) != 0) {
        fprintf(stderr, EHSS_PLANT_PROG ": result file %s: %s\n", path, strerror(errno));
        return -1;
    }
    return 0;
}
