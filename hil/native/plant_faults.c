/*
 * plant_faults.c - the native plant's injected faults (see plant_faults.h).
 */
#include "plant_faults.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "plant_params.h"

static const char *const kind_names[PF_KINDS] = {
    "bad-crc", "repeated-counter", "counter-jump", "short-frame", "out-of-range",
    "stale-frame", "sensor-stall", "supply-loss"};
static const unsigned once_kinds = (1u << PF_BAD_CRC) | (1u << PF_REPEATED_COUNTER)
    | (1u << PF_SHORT_FRAME) | (1u << PF_OUT_OF_RANGE) | (1u << PF_STALE_FRAME);

typedef struct {
    int kind;
    uint32_t period;
} injection_t;

static injection_t inject[PF_MAX];
static unsigned inject_n;
static injection_t applied[PF_MAX * 2u];
static unsigned applied_n;

static int refuse(const char *item, const char *why)
{
    fprintf(stderr, EHSS_PLANT_PROG ": --inject: '%.*s': %s; allowed: KIND@PERIOD[,...] with "
            "KIND one of bad-crc, repeated-counter, counter-jump, short-frame, out-of-range, "
            "stale-frame, sensor-stall, supply-loss and PERIOD 0..1000000000 (1.. for "
            "repeated-counter and stale-frame), at most %u\n",
            (int)strcspn(item, ","), item, why, PF_MAX);
    return -1;
}

int plant_faults_parse(const char *arg)
{
    const char *s = arg;
    for (;;) {
        const char *at = strchr(s, '@');
        const char *end = s + strcspn(s, ",");
        char *num_end = NULL;
        unsigned long long period;
        int kind;
        if (at == NULL || at > end) {
            return refuse(s, "not KIND@PERIOD");
        }
        for (kind = 0; kind < PF_KINDS; kind++) {
            size_t n = strlen(kind_names[kind]);
            if ((size_t)(at - s) == n && strncmp(s, kind_names[kind], n) == 0) {
                break;
            }
        }
        if (kind == PF_KINDS) {
            return refuse(s, "unknown kind");
        }
        if (!(at[1] >= '0' && at[1] <= '9')) {
            return refuse(s, "period is not a whole number");
        }
        errno = 0;
        period = strtoull(at + 1, &num_end, 10);
        if (errno != 0 || num_end != end || period > 1000000000ull
            || ((kind == PF_REPEATED_COUNTER || kind == PF_STALE_FRAME) && period == 0ull)) {
            return refuse(s, "period out of range");
        }
        if (inject_n == PF_MAX) {
            return refuse(s, "too many injections");
        }
        inject[inject_n].kind = kind;
        inject[inject_n].period = (uint32_t)period;
        inject_n++;
        if (*end == '\0') {
            return 0;
        }
        s = end + 1;
    }
}

int plant_faults_check(void)
{
    double room = ldexp(1.0, (int)ehss_pf[EHSS_PF_PS_BITS]) - 1.0;
    if (plant_faults_since(PF_OUT_OF_RANGE) >= 0 && ehss_pf[EHSS_PF_P_MAX_COUNTS] >= room) {
        fprintf(stderr, EHSS_PLANT_PROG ": --inject: out-of-range: P_S's declared range "
                "0..%.0f fills its %.0f bits, so no raw value lies outside it; allowed: a "
                "pressure sensor whose max_counts is below %.0f\n",
                ehss_pf[EHSS_PF_P_MAX_COUNTS], ehss_pf[EHSS_PF_PS_BITS], room);
        return -1;
    }
    return 0;
}

unsigned plant_faults_at(uint32_t lo, uint32_t k)
{
    unsigned bits = 0u, i;
    for (i = 0u; i < inject_n; i++) {
        if (inject[i].period >= lo && inject[i].period <= k) {
            bits |= (1u << inject[i].kind) & once_kinds;
        }
    }
    return bits;
}

int64_t plant_faults_since(int kind)
{
    int64_t first = -1;
    unsigned i;
    for (i = 0u; i < inject_n; i++) {
        if (inject[i].kind == kind && (first < 0 || (int64_t)inject[i].period < first)) {
            first = (int64_t)inject[i].period;
        }
    }
    return first;
}

void plant_faults_applied(int kind, uint32_t k)
{
    if (applied_n < sizeof applied / sizeof applied[0]) {
        applied[applied_n].kind = kind;
        applied[applied_n].period = k;
        applied_n++;
    }
}

int plant_faults_nth(unsigned i, uint32_t *period)
{
    if (i >= inject_n) {
        return -1;
    }
    *period = inject[i].period;
    return inject[i].kind;
}

void plant_faults_write_applied(FILE *fh)
{
    unsigned i;
    fputc('[', fh);
    for (i = 0u; i < applied_n; i++) {
        fprintf(fh, "%s{\"kind\": \"%s\", \"period\": %lu}", i ? ", " : "",
                kind_names[applied[i].kind], (unsigned long)applied[i].period);
    }
    fputc(']', fh);
}
