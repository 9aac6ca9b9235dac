/* Dimensions and layout of the generated LMPC (written by `stepmpc codegen`; do not edit).
 * Input hash c548f6c1b38b42202edc4250fffb57a01e605c8c020da3cd075ad329d73c2f67. */
#ifndef STEPMPC_LMPC_DIMS_H
#define STEPMPC_LMPC_DIMS_H

#define STEPMPC_LMPC_N 10          /* horizon */
#define STEPMPC_LMPC_NX 15
#define STEPMPC_LMPC_NU 6
#define STEPMPC_LMPC_NP 197         /* parameters */
#define STEPMPC_LMPC_NZ 216         /* QP variables */
#define STEPMPC_LMPC_NC 266         /* QP constraints */
#define STEPMPC_LMPC_NNZ_P 216
#define STEPMPC_LMPC_NNZ_A 1476
#define STEPMPC_LMPC_RHO 0.1  /* OSQP's configured initial rho */
/* u = S u~: scale of the QP's input variables (N, N m per unit) */
#define STEPMPC_LMPC_INPUT_SCALE {244.15644987000007, 244.15644987000007, 244.15644987000007, 12.207822493500004, 12.207822493500004, 12.207822493500004}

/* Offsets into the parameter vector p */
#define STEPMPC_LMPC_P_X_T 0  /* (15,) */
#define STEPMPC_LMPC_P_U_T 15  /* (6,) */
#define STEPMPC_LMPC_P_X_REF 21  /* (10, 15) */
#define STEPMPC_LMPC_P_ETA 171  /* (10,) */
#define STEPMPC_LMPC_P_TS 181  /* (1,) */
#define STEPMPC_LMPC_P_PLANE_NORMAL 182  /* (3,) */
#define STEPMPC_LMPC_P_PLANE_OFFSET 185  /* (1,) */
#define STEPMPC_LMPC_P_NOMINAL_STEPS 186  /* (2, 3) */
#define STEPMPC_LMPC_P_FOOT_YAW 192  /* (3,) */
#define STEPMPC_LMPC_P_FOOT_LENGTHS 195  /* (2,) */

/* Offsets into the decision vector z */
#define STEPMPC_LMPC_Z_X 0  /* (10, 15) */
#define STEPMPC_LMPC_Z_U 150  /* (10, 6) */
#define STEPMPC_LMPC_Z_DELTA_C_1 210  /* (3,) */
#define STEPMPC_LMPC_Z_DELTA_C_2 213  /* (3,) */

/* First row and row count of each constraint block of A */
#define STEPMPC_LMPC_ROWS_DYNAMICS 0
#define STEPMPC_LMPC_NROWS_DYNAMICS 150
#define STEPMPC_LMPC_ROWS_CONE 150
#define STEPMPC_LMPC_NROWS_CONE 100
#define STEPMPC_LMPC_ROWS_LEG_EXTENSION 250
#define STEPMPC_LMPC_NROWS_LEG_EXTENSION 8
#define STEPMPC_LMPC_ROWS_STEP_SIZE 258
#define STEPMPC_LMPC_NROWS_STEP_SIZE 6
#define STEPMPC_LMPC_ROWS_PLANE 264
#define STEPMPC_LMPC_NROWS_PLANE 2

/* Work sizes of the CasADi functions (the largest of the three) */
#define STEPMPC_LMPC_CASADI_SZ_ARG 3
#define STEPMPC_LMPC_CASADI_SZ_RES 5
#define STEPMPC_LMPC_CASADI_SZ_IW 0
#define STEPMPC_LMPC_CASADI_SZ_W 127

#endif
