/* plant_layout.h - the indices of the plant's state and parameter vectors.
 *
 * Generated from hil/sim/plant_layout.py (python -m ehss.hil.sim.plant_layout); do not
 * edit. The parameter vector is the K_ scalars, then one block of E_FIELDS numbers
 * per edge (EDGE_*) from K_EDGES on: field f of edge e is at K_EDGES + e * E_FIELDS + f.
 */
#ifndef EHSS_PLANT_LAYOUT_H
#define EHSS_PLANT_LAYOUT_H

/* The state vector. */
enum {
    ST_XV = 0,      /* spool position, fraction of L */
    ST_VV = 1,      /* spool velocity, 1/s */
    ST_Y = 2,       /* piston position from the rodless end, m */
    ST_V = 3,       /* piston velocity, m/s */
    ST_M1 = 4,      /* oil in chamber A as a volume at zero pressure, m^3 */
    ST_M2 = 5,      /* oil in chamber B as a volume at zero pressure, m^3 */
    ST_ML1 = 6,     /* oil in load chamber 1, m^3 */
    ST_ML2 = 7,     /* oil in load chamber 2, m^3 */
    ST_QA = 8,      /* net flow into chamber A, integrated, m^3 */
    ST_QB = 9,      /* net flow into chamber B, integrated, m^3 */
    ST_TEMP_C = 10, /* oil temperature, degC */
    EHSS_PLANT_NSTATE = 11
};

/* The scalar parameters; the edge blocks follow. */
enum {
    K_WALTHER_A = 0,   /* Walther law constant A */
    K_WALTHER_B = 1,   /* Walther law constant B */
    K_NU = 2,          /* kinematic viscosity, m^2/s */
    K_RHO = 3,         /* oil density, kg/m^3 */
    K_W = 4,           /* area gradient, m */
    K_L = 5,           /* maximum opening, m */
    K_NU_WALTHER = 6,  /* 1: viscosity from the Walther law at the state's temperature */
    K_LAP_SHARP = 7,   /* 1: sharp underlap edges */
    K_P_S = 8,         /* supply pressure, Pa */
    K_P_R = 9,         /* tank pressure, Pa */
    K_WV = 10,         /* spool natural frequency, rad/s */
    K_ZETA = 11,       /* spool damping ratio */
    K_A1 = 12,         /* rodless piston area, m^2 */
    K_A2 = 13,         /* rod-side piston area, m^2 */
    K_STROKE = 14,     /* stroke, m */
    K_VH = 15,         /* hose volume per chamber, m^3 */
    K_BETA = 16,       /* bulk modulus, Pa */
    K_M = 17,          /* moving mass, kg */
    K_B = 18,          /* viscous friction coefficient, N s/m */
    K_FC = 19,         /* Coulomb friction, N */
    K_VC = 20,         /* Coulomb friction smoothing velocity, m/s */
    K_CL = 21,         /* cross-port leakage, m^3/(s Pa) */
    K_AL1 = 22,        /* load cylinder piston area, m^2 */
    K_AL2 = 23,        /* load cylinder annulus area, m^2 */
    K_VLH = 24,        /* load cylinder hose volume per chamber, m^3 */
    K_KRV = 25,        /* relief valve flow gain, m^3/(s Pa) */
    K_KCK = 26,        /* check valve flow gain, m^3/(s Pa) */
    K_PC = 27,         /* load charge pressure, Pa */
    K_RELIEF_EXT = 28, /* relief setting of load chamber 1 (extending), Pa */
    K_RELIEF_RET = 29, /* relief setting of load chamber 2 (retracting), Pa */
    K_F_EXT = 30,      /* external force, positive opposes extension, N */
    K_TEMP_RATE = 31,  /* oil warming rate, degC/s */
    K_TEMP_END = 32,   /* oil temperature where its profile ends, degC */
    K_EDGES = 33
};

/* The fields of one edge's block. */
enum {
    E_LAW = 0,       /* law code (LAW_*) */
    E_C_DT = 1,      /* turbulent discharge coefficient */
    E_R_C = 2,       /* laminar resistance coefficient */
    E_P_CR = 3,      /* critical pressure of law pcr, Pa */
    E_UNDERLAP = 4,  /* underlap (overlap < 0), fraction of L */
    E_LEAKAGE = 5,   /* laminar leakage, m^3/(s Pa) */
    E_TABLE_AT = 6,  /* start of its grid in the table */
    E_FIELDS = 7
};

/* The edges, in the order of their blocks. */
enum {
    EDGE_PA = 0,  /* edge PA */
    EDGE_AT = 1,  /* edge AT */
    EDGE_PB = 2,  /* edge PB */
    EDGE_BT = 3,  /* edge BT */
    EDGE_COUNT = 4
};

/* The law codes of E_LAW. */
enum {
    LAW_PAPER = 0,  /* law paper */
    LAW_PCR = 1,    /* law pcr */
    LAW_TABLE = 2,  /* law table */
    LAW_COUNT = 3
};

/* Numbers in the parameter vector. */
#define EHSS_PLANT_NPARAMS 61

#endif
