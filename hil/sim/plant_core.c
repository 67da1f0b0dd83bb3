/* Plant inner loop; see plant_core.h and the docstring of hil/sim/plant.py for the equations. */
#include "plant_core.h"
#include "plant_layout.h"

#include <math.h>
#include <string.h>

static double max0(double a) { return a > 0.0 ? a : 0.0; }

/* Signed laminar-turbulent orifice flow (ehss.codegen.model.orifice_flow), opening x >= 0. */
static double orifice(const double *k, const double *e, double x, double dp)
{
    double adp = fabs(dp);
    double b = e[E_R_C] * (k[K_W] + x) * k[K_NU];
    double cwx = e[E_C_DT] * k[K_W] * x;
    double kk = 32.0 * cwx * cwx * adp / k[K_RHO];
    double q = kk / (4.0 * (b + sqrt(b * b + kk)));
    return dp < 0.0 ? -q : q;
}

/* The critical-pressure form (ehss.codegen.model.orifice_flow_pcr). */
static double orifice_pcr(const double *k, const double *e, double x, double dp)
{
    return e[E_C_DT] * k[K_W] * x * sqrt(2.0 / k[K_RHO]) * dp
           / pow(dp * dp + e[E_P_CR] * e[E_P_CR], 0.25);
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
 * laminar leakage (ehss.hil.sim.plant.edge_flow). */
static double edge_flow(const double *k, const double *table, int edge, double s, double dp)
{
    const double *e = k + K_EDGES + edge * E_FIELDS;
    int law = (int)e[E_LAW];
    double q;
    if (law == LAW_TABLE) {
        q = ehss_plant_table_flow(table, (int)e[E_TABLE_AT], s, dp);
    } else {
        double sigma_s = edge == EDGE_PA || edge == EDGE_BT ? s : -s;
        double x = opening(sigma_s, e[E_UNDERLAP], k[K_LAP_SHARP] != 0.0) * k[K_L];
        q = law == LAW_PCR ? orifice_pcr(k, e, x, dp) : orifice(k, e, x, dp);
    }
    return q + e[E_LEAKAGE] * dp;
}

/* beta ln(m / V), floored at 0 (cavitation). */
static double chamber_pressure(double m, double vol, double beta)
{
    return m > vol ? beta * log(m / vol) : 0.0;
}

void ehss_plant_measure(const double *k, const double *x, double *m)
{
    double y = x[ST_Y];
    m[0] = chamber_pressure(x[ST_M1], k[K_VH] + k[K_A1] * y, k[K_BETA]);
    m[1] = chamber_pressure(x[ST_M2], k[K_VH] + k[K_A2] * (k[K_STROKE] - y), k[K_BETA]);
    m[2] = k[K_P_S];
    m[3] = k[K_P_R];
}

double ehss_plant_viscosity(const double *k, double temp_c)
{
    /* ehss.codegen.oil: Z of the Walther line, then nu = Z - 0.7 less ASTM D341's correction */
    double z = pow(10.0, pow(10.0, k[K_WALTHER_A] - k[K_WALTHER_B] * log10(temp_c + 273.15)));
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
    double y = x[ST_Y], v = x[ST_V];
    double v1 = k[K_VH] + k[K_A1] * y, v2 = k[K_VH] + k[K_A2] * (k[K_STROKE] - y);
    double vl1 = k[K_VLH] + k[K_AL1] * (k[K_STROKE] - y), vl2 = k[K_VLH] + k[K_AL2] * y;
    double p1 = chamber_pressure(x[ST_M1], v1, k[K_BETA]);
    double p2 = chamber_pressure(x[ST_M2], v2, k[K_BETA]);
    double pl1 = chamber_pressure(x[ST_ML1], vl1, k[K_BETA]);
    double pl2 = chamber_pressure(x[ST_ML2], vl2, k[K_BETA]);
    double s = x[ST_XV] / k[K_L];
    double leak, qa, qb, force;
    s = s > 1.0 ? 1.0 : (s < -1.0 ? -1.0 : s);
    leak = k[K_CL] * (p1 - p2);
    qa = edge_flow(k, table, EDGE_PA, s, k[K_P_S] - p1) - edge_flow(k, table, EDGE_AT, s, p1 - k[K_P_R])
         - leak;
    qb = edge_flow(k, table, EDGE_PB, s, k[K_P_S] - p2) - edge_flow(k, table, EDGE_BT, s, p2 - k[K_P_R])
         + leak;
    force = k[K_A1] * p1 - k[K_A2] * p2 - (k[K_AL1] * pl1 - k[K_AL2] * pl2) - k[K_F_EXT] - k[K_B] * v
            - k[K_FC] * tanh(v / k[K_VC]);
    d[ST_XV] = x[ST_VV];
    d[ST_VV] = k[K_WV] * k[K_WV] * (u_cmd * k[K_L] - x[ST_XV]) - 2.0 * k[K_ZETA] * k[K_WV] * x[ST_VV];
    d[ST_Y] = v;
    d[ST_V] = force / k[K_M];
    d[ST_M1] = qa;
    d[ST_M2] = qb;
    d[ST_ML1] = k[K_KCK] * max0(k[K_PC] - pl1) - k[K_KRV] * max0(pl1 - k[K_RELIEF_EXT]);
    d[ST_ML2] = k[K_KCK] * max0(k[K_PC] - pl2) - k[K_KRV] * max0(pl2 - k[K_RELIEF_RET]);
    d[ST_QA] = qa;
    d[ST_QB] = qb;
    d[ST_TEMP_C] = k[K_TEMP_RATE];
}

void ehss_plant_advance(const double *params, const double *table, double *x, double u_cmd,
                        double h, int n)
{
    double k1[EHSS_PLANT_NSTATE], k2[EHSS_PLANT_NSTATE], k3[EHSS_PLANT_NSTATE];
    double k4[EHSS_PLANT_NSTATE], t[EHSS_PLANT_NSTATE];
    double k[EHSS_PLANT_NPARAMS];   /* params with this call's viscosity */
    int step, i;
    memcpy(k, params, sizeof k);
    if (k[K_NU_WALTHER] != 0.0) {
        k[K_NU] = ehss_plant_viscosity(k, x[ST_TEMP_C]);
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
        if (x[ST_Y] < 0.0) {
            x[ST_Y] = 0.0;
            if (x[ST_V] < 0.0) x[ST_V] = 0.0;
        } else if (x[ST_Y] > k[K_STROKE]) {
            x[ST_Y] = k[K_STROKE];
            if (x[ST_V] > 0.0) x[ST_V] = 0.0;
        }
        if ((k[K_TEMP_RATE] > 0.0 && x[ST_TEMP_C] > k[K_TEMP_END])
            || (k[K_TEMP_RATE] < 0.0 && x[ST_TEMP_C] < k[K_TEMP_END])) {
            x[ST_TEMP_C] = k[K_TEMP_END];
        }
    }
}
