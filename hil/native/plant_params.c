/*
 * plant_params.c - the native plant's parameter file (the format: plant_params.h): read it
 * defensively (header, count, one finite number a line, nothing more) and check every field's
 * range; a bad file is one line on stderr naming the file, the line and what is allowed.
 */
#define _DEFAULT_SOURCE 1

#include "plant_params.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "plant_core.h"

#define TEMP_MIN_C (-60.0)     /* the oil temperatures a plant may have (as a flow test's) */
#define TEMP_MAX_C 250.0
#define AXIS_MAX 128           /* nodes per table axis (ehss.hil.sim.flow_table.AXIS_MAX) */

double ehss_pf[EHSS_PF_COUNT];
double ehss_pf_table[EHSS_PLANT_TABLE_MAX];

static int pf_fail(const char *path, long line, const char *what)
{
    fprintf(stderr, EHSS_PLANT_PROG ": parameter file %s line %ld: %s\n", path, line, what);
    return -1;
}

/* One number (and an optional '# comment') from line s; 0 or -1. */
static int parse_number(const char *s, double *out)
{
    char *end = NULL;
    double v;
    while (*s == ' ' || *s == '\t') {
        s++;
    }
    if (*s == '\0' || *s == '\n' || *s == '#') {
        return -1;
    }
    errno = 0;
    v = strtod(s, &end);
    if (end == s || errno == ERANGE) {
        return -1;
    }
    while (*end == ' ' || *end == '\t') {
        end++;
    }
    if (*end == '\r') {
        end++;
    }
    if (*end != '\0' && *end != '\n' && *end != '#') {
        return -1;
    }
    if (!isfinite(v)) {
        return -1;
    }
    *out = v;
    return 0;
}

static int read_params(const char *path)
{
    double *pf = ehss_pf;
    char buf[256];
    char magic[32];
    int version = 0;
    int count = 0;
    char extra = 0;
    long line = 1;
    size_t len;
    int i;
    FILE *fh = fopen(path, "r");
    if (fh == NULL) {
        fprintf(stderr, EHSS_PLANT_PROG ": parameter file %s: %s\n", path, strerror(errno));
        return -1;
    }
    if (fgets(buf, sizeof buf, fh) == NULL || strchr(buf, '\n') == NULL
        || sscanf(buf, "%31s %d %d %c", magic, &version, &count, &extra) != 3
        || strcmp(magic, EHSS_PF_MAGIC) != 0) {
        fclose(fh);
        return pf_fail(path, 1, "header is not 'ehss-plant-params VERSION COUNT'");
    }
    if (version != EHSS_PF_VERSION || count < EHSS_PF_COUNT
        || count > EHSS_PF_COUNT + EHSS_PLANT_TABLE_MAX) {
        fclose(fh);
        snprintf(buf, sizeof buf, "version %d with %d numbers; allowed: version %d with %d to "
                 "%d", version, count, EHSS_PF_VERSION, (int)EHSS_PF_COUNT,
                 (int)EHSS_PF_COUNT + EHSS_PLANT_TABLE_MAX);
        return pf_fail(path, 1, buf);
    }
    for (i = 0; i < count; i++) {
        line++;
        if (fgets(buf, sizeof buf, fh) == NULL) {
            fclose(fh);
            return pf_fail(path, line, "missing: fewer numbers than the header says");
        }
        len = strlen(buf);   /* a NUL byte inside the line ends it early: refused too */
        if (len == 0 || (buf[len - 1] != '\n' && !feof(fh))) {
            fclose(fh);
            return pf_fail(path, line, "line longer than 255 characters or holding a NUL byte");
        }
        if (parse_number(buf, i < EHSS_PF_COUNT ? &pf[i] : &ehss_pf_table[i - EHSS_PF_COUNT])
            != 0) {
            fclose(fh);
            return pf_fail(path, line, "not one finite number");
        }
    }
    while (fgets(buf, sizeof buf, fh) != NULL) {
        line++;
        if (strspn(buf, " \t\r\n") != strlen(buf)) {
            fclose(fh);
            return pf_fail(path, line, "more numbers than the header says");
        }
    }
    fclose(fh);
    if (pf[EHSS_PF_TABLE_N] != (double)(count - EHSS_PF_COUNT)) {
        snprintf(buf, sizeof buf, "got %g; allowed: the %d table numbers the header counts",
                 pf[EHSS_PF_TABLE_N], count - EHSS_PF_COUNT);
        return pf_fail(path, 2 + EHSS_PF_TABLE_N, buf);
    }
    return 0;
}

static int whole(double v, double lo, double hi)
{
    return v >= lo && v <= hi && floor(v) == v;
}

/* The oil: its temperature (the state's and the profile's end) in range; a fixed viscosity
 * > 0, or a Walther law (nu_walther 1) that gives a finite viscosity > 0 over the profile (the
 * law is monotonic, so at its two ends). */
static int check_oil(const char *path)
{
    const double *k = ehss_pf + EHSS_PF_PARAMS;
    const double t0 = ehss_pf[EHSS_PF_STATE + ST_TEMP_C], t1 = k[K_TEMP_END];
    const long nu_line = 2 + EHSS_PF_PARAMS + K_NU;
    if (!(t0 >= TEMP_MIN_C && t0 <= TEMP_MAX_C)) {
        return pf_fail(path, 2 + EHSS_PF_STATE + ST_TEMP_C,
                       "oil temperature: allowed: -60 .. 250 degC");
    }
    if (!(t1 >= TEMP_MIN_C && t1 <= TEMP_MAX_C)) {
        return pf_fail(path, 2 + EHSS_PF_PARAMS + K_TEMP_END,
                       "oil temperature at the profile's end: allowed: -60 .. 250 degC");
    }
    if (!whole(k[K_NU_WALTHER], 0.0, 1.0)) {
        return pf_fail(path, 2 + EHSS_PF_PARAMS + K_NU_WALTHER, "allowed: 0 or 1");
    }
    if (k[K_NU_WALTHER] > 0.0) {
        double a = ehss_plant_viscosity(k, t0), b = ehss_plant_viscosity(k, t1);
        if (!(isfinite(a) && isfinite(b) && a > 0.0 && b > 0.0)) {
            return pf_fail(path, 2 + EHSS_PF_PARAMS, "the Walther law gives no finite "
                           "viscosity > 0 over the oil's temperatures");
        }
    } else if (!(k[K_NU] > 0.0)) {
        return pf_fail(path, nu_line, "viscosity: allowed: > 0");
    }
    return 0;
}

/* The grid of a table edge at table[at]: within the table, 2..AXIS_MAX nodes per axis, axes
 * strictly increasing, the drop axis above 0. */
static int check_grid(const char *path, long line, double at_d)
{
    const double n = ehss_pf[EHSS_PF_TABLE_N];
    const double *g;
    int at, ns, nd, i;
    if (!whole(at_d, 0.0, n - 2.0)) {
        return pf_fail(path, line, "table_at: allowed: a whole number within the table");
    }
    at = (int)at_d;
    g = ehss_pf_table + at;
    if (!whole(g[0], 2.0, AXIS_MAX) || !whole(g[1], 2.0, AXIS_MAX)) {
        return pf_fail(path, line, "its grid: allowed: 2 .. 128 nodes per axis");
    }
    ns = (int)g[0];
    nd = (int)g[1];
    if ((double)at + 2.0 + ns + nd + (double)ns * nd > n) {
        return pf_fail(path, line, "its grid runs past the end of the table");
    }
    for (i = 1; i < ns + nd; i++) {
        if (i != ns && !(g[2 + i] > g[1 + i])) {
            return pf_fail(path, line, "its grid: allowed: strictly increasing axes");
        }
    }
    if (!(g[2 + ns] > 0.0)) {
        return pf_fail(path, line, "its grid: allowed: drops above 0");
    }
    return 0;
}

/* Every edge: law 0 (paper, R_c > 0), 1 (pcr, p_cr > 0) or 2 (table, a good grid). */
static int check_edges(const char *path)
{
    const double *k = ehss_pf + EHSS_PF_PARAMS;
    int e;
    if (!(k[K_W] > 0.0)) {
        return pf_fail(path, 2 + EHSS_PF_PARAMS + K_W, "port width: allowed: > 0");
    }
    for (e = 0; e < 4; e++) {
        const double *b = k + K_EDGES + e * E_FIELDS;
        long line = 2 + EHSS_PF_PARAMS + K_EDGES + e * E_FIELDS;
        if (!whole(b[E_LAW], 0.0, 2.0)) {
            return pf_fail(path, line, "edge law: allowed: 0 (paper), 1 (pcr) or 2 (table)");
        }
        if (b[E_LAW] < 0.5 && !(b[E_R_C] > 0.0)) {
            return pf_fail(path, line + E_R_C, "R_c of a paper edge: allowed: > 0");
        }
        if (b[E_LAW] > 0.5 && b[E_LAW] < 1.5 && !(b[E_P_CR] > 0.0)) {
            return pf_fail(path, line + E_P_CR, "p_cr of a pcr edge: allowed: > 0 Pa");
        }
        if (b[E_LAW] > 1.5 && check_grid(path, line + E_TABLE_AT, b[E_TABLE_AT]) != 0) {
            return -1;
        }
    }
    return 0;
}

/* The ranges of the fields; -1 (message printed) on the first that is out. */
static int check_params(const char *path, unsigned sensor_len)
{
    /* rho, L, stroke, Vh, beta, M, vc, VLh: divisors, or volumes that must not vanish */
    static const int positive[] = {3, 5, 14, 15, 16, 17, 20, 24};
    const double *pf = ehss_pf;
    const double *k = pf + EHSS_PF_PARAMS;
    double per = pf[EHSS_PF_PERIOD_S];
    size_t i;
    char why[160];
    for (i = 0; i < sizeof positive / sizeof positive[0]; i++) {
        if (!(k[positive[i]] > 0.0)) {
            snprintf(why, sizeof why, "plant parameter %d: got %g; allowed: > 0", positive[i],
                     k[positive[i]]);
            return pf_fail(path, 2 + positive[i], why);
        }
    }
#define NEED(cond, idx, text)                                           \
    do {                                                                \
        if (!(cond)) {                                                  \
            snprintf(why, sizeof why, "got %g; allowed: %s", pf[idx], text); \
            return pf_fail(path, 2 + (idx), why);                       \
        }                                                               \
    } while (0)
    NEED(pf[EHSS_PF_P_LSB_PA] > 0.0, EHSS_PF_P_LSB_PA, "pressure LSB > 0 Pa");
    NEED(whole(pf[EHSS_PF_P_MAX_COUNTS], 1.0, 65535.0), EHSS_PF_P_MAX_COUNTS,
         "a whole number 1..65535");
    NEED(pf[EHSS_PF_X_LSB_M] > 0.0, EHSS_PF_X_LSB_M, "position LSB > 0 m");
    NEED(whole(pf[EHSS_PF_X_MAX_COUNTS], 1.0, 16777215.0), EHSS_PF_X_MAX_COUNTS,
         "a whole number 1..2^24-1");
    NEED(per >= 1e-5 && per <= 1.0, EHSS_PF_PERIOD_S, "10 us .. 1 s");
    NEED(whole(pf[EHSS_PF_SUBSTEPS], 1.0, 100000.0), EHSS_PF_SUBSTEPS,
         "a whole number 1..100000");
    NEED(pf[EHSS_PF_STEP_H_S] > 0.0
         && fabs(pf[EHSS_PF_STEP_H_S] * pf[EHSS_PF_SUBSTEPS] - per) <= 1e-9 * per,
         EHSS_PF_STEP_H_S, "period / substeps");
    NEED(whole(pf[EHSS_PF_MODE], 0.0, 1.0), EHSS_PF_MODE, "0 (lockstep) or 1 (real time)");
    NEED(whole(pf[EHSS_PF_PERIODS], 1.0, 1e9), EHSS_PF_PERIODS, "a whole number 1..1e9");
    NEED(pf[EHSS_PF_PEER_TIMEOUT_S] >= 0.0 && pf[EHSS_PF_PEER_TIMEOUT_S] <= 3600.0,
         EHSS_PF_PEER_TIMEOUT_S, "0 .. 3600 s");
    NEED(pf[EHSS_PF_START_DELAY_S] >= 0.0 && pf[EHSS_PF_START_DELAY_S] <= 60.0,
         EHSS_PF_START_DELAY_S, "0 .. 60 s");
    NEED(pf[EHSS_PF_END_GRACE_S] >= 0.0 && pf[EHSS_PF_END_GRACE_S] <= 60.0,
         EHSS_PF_END_GRACE_S, "0 .. 60 s");
    NEED(whole(pf[EHSS_PF_COMMAND_TIMEOUT_PERIODS], 1.0, 1000.0),
         EHSS_PF_COMMAND_TIMEOUT_PERIODS, "a whole number 1..1000");
    NEED(pf[EHSS_PF_FAILSAFE_OPENING] >= -1.0 && pf[EHSS_PF_FAILSAFE_OPENING] <= 1.0,
         EHSS_PF_FAILSAFE_OPENING, "-1 .. 1");
    NEED(whole(pf[EHSS_PF_PS_BITS], 1.0, 16.0), EHSS_PF_PS_BITS, "a whole number 1..16");
    NEED(whole(pf[EHSS_PF_PS_START_BIT], 16.0,
               8.0 * (double)sensor_len - pf[EHSS_PF_PS_BITS]),
         EHSS_PF_PS_START_BIT, "a whole number 16..(8 x the sensor frame's bytes) - PS_BITS");
#undef NEED
    for (i = 0; i < EHSS_PLANT_NSTATE; i++) {
        if (i == ST_M1 || i == ST_M2 ? !(pf[EHSS_PF_STATE + i] >= 0.0) : 0) {
            return pf_fail(path, 2 + EHSS_PF_STATE + (long)i, "chamber oil: allowed: >= 0");
        }
    }
    return check_oil(path) != 0 || check_edges(path) != 0 ? -1 : 0;
}

int ehss_pf_load(const char *path, unsigned sensor_len)
{
    return read_params(path) != 0 || check_params(path, sensor_len) != 0 ? -1 : 0;
}
