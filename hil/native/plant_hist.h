/*
 * plant_hist.h - the native plant's histograms: 1 us bins, EHSS_HIST_BINS of them plus an
 * overflow bin, the exact maximum and the sum; one per measured quantity.
 */
#ifndef EHSS_PLANT_HIST_H
#define EHSS_PLANT_HIST_H

#include <stdint.h>

#define EHSS_HIST_BINS 32768   /* 1 us bins: 0..32.767 ms, then the overflow bin */

typedef struct {
    uint32_t bins[EHSS_HIST_BINS];
    uint32_t overflow;
    uint64_t n;
    int64_t max_ns;
    int64_t sum_ns;
} hist_t;

/* The histograms, by what they measure (docs/realtime.md: the summary keys). */
enum { H_LATENCY, H_WAKE, H_SEND, H_MISS, H_COMPUTE, H_COUNT };

/* Their names in the result file, in the order of the enum. */
extern const char *const hist_names[H_COUNT];

/* The histograms themselves, filled by the loops, written out by plant_result.c. */
extern hist_t hists[H_COUNT];

/* Count one duration of ns nanoseconds (negative counts as 0). */
void hist_add(hist_t *h, int64_t ns);

#endif /* EHSS_PLANT_HIST_H */
