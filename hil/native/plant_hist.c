/*
 * plant_hist.c - the native plant's histograms (see plant_hist.h). No allocation: they are
 * static, and hist_add is called inside the real-time loop.
 */
#include "plant_hist.h"

const char *const hist_names[H_COUNT] = {"latency", "wakeup_late", "send_late",
                                         "deadline_miss_late", "compute"};
hist_t hists[H_COUNT];

void hist_add(hist_t *h, int64_t ns)
{
    int64_t us;
    if (ns < 0) {
        ns = 0;
    }
    us = ns / 1000;
    if (us < EHSS_HIST_BINS) {
        h->bins[us]++;
    } else {
        h->overflow++;
    }
    h->n++;
    h->sum_ns += ns;
    if (ns > h->max_ns) {
        h->max_ns = ns;
    }
}
