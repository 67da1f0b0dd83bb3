/* Plant inner loop; see _plant.h and the docstring of hil/plant.py for the equations. */
#include "_plant.h"

#include <math.h>
#include <string.h>

enum { XV, VV, Y, V, M1, M2, ML1, ML2, QA, QB, TEMP = EHSS_PLANT_TEMP };
enum { WALTHER_A, WALTHER_B, NU, RHO, W, L, NU_WALTHER, LAP_SHARP, P_S, P_R, WV, ZETA, A1, A2,
       STROKE, VH, BETA, MASS, B, FC, VC, CL, AL1, AL2, VLH, KRV, KCK, PC, RELIEF_EXT,
       RELIEF_RET, F_EXT, TEMP_RATE, TEMP_END, EDGES };
/* one block per edge, from EDGES on, in the order PA, AT, PB, BT (hil/plant.py EDGE_FIELDS) */
enum { E_LAW, E_CDT, E_RC, E_PCR, E_LAP, E_LEAK, E_TABLE_AT, E_FIELDS };
enum { EDGE_PA, EDGE_AT, EDGE_PB, EDGE_BT };
enum { LAW_PAPER, LAW_PCR, LAW_TABLE };

static double max0(double a) { return a > 0.0 ? a : 0.0; }

/* Signed laminar-turbulent orifice flow (ehss.codegen.model.orifice_flow), opening x >= 0. */
static double orifice(const double *k, const double *e, double x, double dp)
{
    double adp = fabs(dp);
    double b = e[E_RC] * (k[W] + x) * k[NU];
    double cwx = e[E_CDT] * k[W] * x;
    double kk = 32.0 * cwx * cwx * adp / k[RHO];
    double q = kk / (4.0 * (b + sqrt(b * b + kk)));
    return dp < 0.0 ? -q : q;
}

/* The critical-pressure form (ehss.codegen.model.orifice_flow_pcr). */
static double orifice_pcr(const double *k, const double *e, double x, double dp)
{
    return e[E_CDT] * k[W] * x * sqrt(2.0 / k[RHO]) * dp
           / pow(dp * dp + e[E_PCR] * e[E_PCR], 0.25);
}

/* The opening (fraction of L) of an edge that opens as s grows (ehss.codegen.model.edge_opening). */
static double opening(double s, double lap, int sharp)
{
    if (sharp || lap < 0.0) {
        return max0(s + lap);
    }
    return 0.5 * (sqrt(s * s + lap * lap) + s);
}

/* Largest i in [0, n - 2] with axis[i] <= v, for v within the axis. */
static int cell(const double *axis, int n, double v)
{
    int lo = 0, hi = n - 1;
    while (hi - lo > 1) {
        int mid = lo + (hi - lo) / 2;
        if (axis[mid] <= v) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    return lo;
}

double ehss_plant_table_flow(const double *table, int at, double s, double dp)
{
    const double *g = table + at;
    int ns = (int)g[0], nd = (int)g[1];
    const double *sa = g + 2, *ra = sa + ns, *q = ra + nd;
    double adp = fabs(dp), r = sqrt(adp);
    double sc = s < sa[0] ? sa[0] : (s > sa[ns - 1] ? sa[ns - 1] : s);
    double rc = r < ra[0] ? ra[0] : (r > ra[nd - 1] ? ra[nd - 1] : r);
    int i = cell(sa, ns, sc), j = cell(ra, nd, rc);
    double ts = (sc - sa[i]) / (sa[i + 1] - sa[i]);
    double tr = (rc - ra[j]) / (ra[j + 1] - ra[j]);
    const double *q0 = q + i * nd, *q1 = q0 + nd;
    double lo = q0[j] * (1.0 - tr) + q0[j + 1] * tr;
    double hi = q1[j] * (1.0 - tr) + q1[j + 1] * tr;
    double out = lo * (1.0 - ts) + hi * ts;
    if (r < ra[0]) {
        out = out * (adp / (ra[0] * ra[0]));
    }
    if (r > ra[nd - 1]) {
        out = out * (r / ra[nd - 1]);
    }
    return dp < 0.0 ? -out : out;
}

/* Signed flow through one edge at spool position s under the drop dp: its law, plus its
 * laminar leakage (ehss.hil.plant.edge_flow). */
static double edge_flow(const double *k, const double *table, int edge, double s, double dp)
{
    const double *e = k + EDGES + edge * E_FIELDS;
    int law = (int)e[E_LAW];
    double q;
    if (law == LAW_TABLE) {
        q = ehss_plant_table_flow(table, (int)e[E_TABLE_AT], s, dp);
    } else {
        double sigma_s = edge == EDGE_PA || edge == EDGE_BT ? s : -s;
        double x = opening(sigma_s, e[E_LAP], k[LAP_SHARP] != 0.0) * k[L];
        q = law == LAW_PCR ? orifice_pcr(k, e, x, dp) : orifice(k, e, x, dp);
    }
    return q + e[E_LEAK] * dp;
}

/* beta ln(m / V), floored at 0 (cavitation). */
static double chamber_pressure(double m, double vol, double beta)
{
    return m > vol ? beta * log(m / vol) : 0.0;
}

void ehss_plant_measure(const double *k, const double *x, double *m)
{
    double y = x[Y];
    m[0] = chamber_pressure(x[M1], k[VH] + k[A1] * y, k[BETA]);
    m[1] = chamber_pressure(x[M2], k[VH] + k[A2] * (k[STROKE] - y), k[BETA]);
    m[2] = k[P_S];
    m[3] = k[P_R];
}

double ehss_plant_viscosity(const double *k, double temp_c)
{
    /* ehss.codegen.oil: Z of the Walther line, then nu = Z - 0.7 less ASTM D341's correction */
    double z = pow(10.0, pow(10.0, k[WALTHER_A] - k[WALTHER_B] * log10(temp_c + 273.15)));
    double nu = z - 0.7;
    int i;
    for (i = 0; i < 8; ++i) {
        nu = z - 0.7 - exp(-1.47 - 1.84 * nu - 0.51 * nu * nu);
    }
    return nu * 1e-6;
}

void ehss_plant_derivatives(const double *k, const double *table, const double *x,
                            double u_cmd, double *d)
{
    double y = x[Y], v = x[V];
    double v1 = k[VH] + k[A1] * y, v2 = k[VH] + k[A2] * (k[STROKE] - y);
    double vl1 = k[VLH] + k[AL1] * (k[STROKE] - y), vl2 = k[VLH] + k[AL2] * y;
    double p1 = chamber_pressure(x[M1], v1, k[BETA]);
    double p2 = chamber_pressure(x[M2], v2, k[BETA]);
    double pl1 = chamber_pressure(x[ML1], vl1, k[BETA]);
    double pl2 = chamber_pressure(x[ML2], vl2, k[BETA]);
    double s = x[XV] / k[L];
    double leak, qa, qb, force;
    s = s > 1.0 ? 1.0 : (s < -1.0 ? -1.0 : s);
    leak = k[CL] * (p1 - p2);
    qa = edge_flow(k, table, EDGE_PA, s, k[P_S] - p1) - edge_flow(k, table, EDGE_AT, s, p1 - k[P_R])
         - leak;
    qb = edge_flow(k, table, EDGE_PB, s, k[P_S] - p2) - edge_flow(k, table, EDGE_BT, s, p2 - k[P_R])
         + leak;
    force = k[A1] * p1 - k[A2] * p2 - (k[AL1] * pl1 - k[AL2] * pl2) - k[F_EXT] - k[B] * v
            - k[FC] * tanh(v / k[VC]);
    d[XV] = x[VV];
    d[VV] = k[WV] * k[WV] * (u_cmd * k[L] - x[XV]) - 2.0 * k[ZETA] * k[WV] * x[VV];
    d[Y] = v;
    d[V] = force / k[MASS];
    d[M1] = qa;
    d[M2] = qb;
    d[ML1] = k[KCK] * max0(k[PC] - pl1) - k[KRV] * max0(pl1 - k[RELIEF_EXT]);
    d[ML2] = k[KCK] * max0(k[PC] - pl2) - k[KRV] * max0(pl2 - k[RELIEF_RET]);
    d[QA] = qa;
    d[QB] = qb;
    d[TEMP] = k[TEMP_RATE];
}

void ehss_plant_advance(const double *params, const double *table, double *x, double u_cmd,
                        double h, int n)
{
    double k1[EHSS_PLANT_NSTATE], k2[EHSS_PLANT_NSTATE], k3[EHSS_PLANT_NSTATE];
    double k4[EHSS_PLANT_NSTATE], t[EHSS_PLANT_NSTATE];
    double k[EHSS_PLANT_NPARAMS];   /* params with this call's viscosity */
    int step, i;
    memcpy(k, params, sizeof k);
    if (k[NU_WALTHER] != 0.0) {
        k[NU] = ehss_plant_viscosity(k, x[TEMP]);
    }
    u_cmd = u_cmd > 1.0 ? 1.0 : (u_cmd < -1.0 ? -1.0 : u_cmd);
    for (step = 0; step < n; ++step) {
        ehss_plant_derivatives(k, table, x, u_cmd, k1);
        for (i = 0; i < EHSS_PLANT_NSTATE; ++i) t[i] = x[i] + 0.5 * h * k1[i];
        ehss_plant_derivatives(k, table, t, u_cmd, k2);
        for (i = 0; i < EHSS_PLANT_NSTATE; ++i) t[i] = x[i] + 0.5 * h * k2[i];
        ehss_plant_derivatives(k, table, t, u_cmd, k3);
        for (i = 0; i < EHSS_PLANT_NSTATE; ++i) t[i] = x[i] + h * k3[i];
        ehss_plant_derivatives(k, table, t, u_cmd, k4);
        for (i = 0; i < EHSS_PLANT_NSTATE; ++i)
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        if (x[Y] < 0.0) {
            x[Y] = 0.0;
            if (x[V] < 0.0) x[V] = 0.0;
        } else if (x[Y] > k[STROKE]) {
            x[Y] = k[STROKE];
            if (x[V] > 0.0) x[V] = 0.0;
        }
        if ((k[TEMP_RATE] > 0.0 && x[TEMP] > k[TEMP_END])
            || (k[TEMP_RATE] < 0.0 && x[TEMP] < k[TEMP_END])) {
            x[TEMP] = k[TEMP_END];
        }
    }
}
