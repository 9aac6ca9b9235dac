/* Dimensions, layout and settings of the generated TSC (written by `stepmpc codegen`; do not edit).
 * Input hash cbfedf104d61615180200b45cdceb0d13a6f787a959fd69afe594a31076f0ed4. */
#ifndef STEPMPC_TSC_DIMS_H
#define STEPMPC_TSC_DIMS_H

#define STEPMPC_TSC_NQ 25          /* configuration q */
#define STEPMPC_TSC_NV 24          /* velocity v, acceleration qdd */
#define STEPMPC_TSC_NJ 18          /* actuated joints, torques */
#define STEPMPC_TSC_NP 92         /* reference parameters p */
#define STEPMPC_TSC_NZ 36          /* QP variables */
#define STEPMPC_TSC_NC 58          /* QP constraint rows */
#define STEPMPC_TSC_INFINITY 1e+30  /* the bound of a free side (DAQP's DAQP_INF) */
/* DAQP's settings (config/tsc.toml [solver.daqp]) */
#define STEPMPC_TSC_DAQP_PRIMAL_TOL 1e-06
#define STEPMPC_TSC_DAQP_ITER_LIMIT 400
/* Effort limits, N m, actuated joint order (config/robot.toml) */
#define STEPMPC_TSC_TAU_MAX { \
    34.0, 34.0, 72.0, 144.0, 68.0, 34.0, \
    34.0, 34.0, 55.0, 34.0, 34.0, 72.0, \
    144.0, 68.0, 34.0, 34.0, 34.0, 55.0, \
}
/* stepmpc.config.tsc.generated_settings_digest of the settings this was generated from */
#define STEPMPC_TSC_SETTINGS_DIGEST "fe86d0781d124dee6f2b552b015aa29f0804176f3dd3266cbf4861c7355e832e"

/* Offsets into the parameter vector p (stepmpc/tsc_abi.py) */
#define STEPMPC_TSC_P_COM_POSITION 0  /* (3,) */
#define STEPMPC_TSC_P_COM_VELOCITY 3  /* (3,) */
#define STEPMPC_TSC_P_COM_ACCELERATION 6  /* (3,) */
#define STEPMPC_TSC_P_TORSO_ROTATION 9  /* (3, 3) */
#define STEPMPC_TSC_P_TORSO_ANGULAR_VELOCITY 18  /* (3,) */
#define STEPMPC_TSC_P_TORSO_ANGULAR_ACCELERATION 21  /* (3,) */
#define STEPMPC_TSC_P_JOINT_POSITIONS 24  /* (18,) */
#define STEPMPC_TSC_P_LEFT_CONTACT 42  /* (1,) */
#define STEPMPC_TSC_P_LEFT_REFERENCE_WRENCH 43  /* (6,) */
#define STEPMPC_TSC_P_LEFT_SWING_POSITION 49  /* (3,) */
#define STEPMPC_TSC_P_LEFT_SWING_VELOCITY 52  /* (3,) */
#define STEPMPC_TSC_P_LEFT_SWING_ACCELERATION 55  /* (3,) */
#define STEPMPC_TSC_P_LEFT_SWING_ROTATION 58  /* (3, 3) */
#define STEPMPC_TSC_P_RIGHT_CONTACT 67  /* (1,) */
#define STEPMPC_TSC_P_RIGHT_REFERENCE_WRENCH 68  /* (6,) */
#define STEPMPC_TSC_P_RIGHT_SWING_POSITION 74  /* (3,) */
#define STEPMPC_TSC_P_RIGHT_SWING_VELOCITY 77  /* (3,) */
#define STEPMPC_TSC_P_RIGHT_SWING_ACCELERATION 80  /* (3,) */
#define STEPMPC_TSC_P_RIGHT_SWING_ROTATION 83  /* (3, 3) */

/* Offsets into the decision vector z */
#define STEPMPC_TSC_Z_QDD 0  /* (24,) */
#define STEPMPC_TSC_Z_LEFT_WRENCH 24  /* (6,) */
#define STEPMPC_TSC_Z_RIGHT_WRENCH 30  /* (6,) */

/* First row and row count of each constraint block of A */
#define STEPMPC_TSC_ROWS_FLOATING_BASE 0
#define STEPMPC_TSC_NROWS_FLOATING_BASE 6
#define STEPMPC_TSC_ROWS_TORQUES 6
#define STEPMPC_TSC_NROWS_TORQUES 18
#define STEPMPC_TSC_ROWS_LEFT_CONTACT 24
#define STEPMPC_TSC_NROWS_LEFT_CONTACT 5
#define STEPMPC_TSC_ROWS_RIGHT_CONTACT 29
#define STEPMPC_TSC_NROWS_RIGHT_CONTACT 5
#define STEPMPC_TSC_ROWS_LEFT_CONE 34
#define STEPMPC_TSC_NROWS_LEFT_CONE 12
#define STEPMPC_TSC_ROWS_RIGHT_CONE 46
#define STEPMPC_TSC_NROWS_RIGHT_CONE 12

/* Work sizes of the CasADi function */
#define STEPMPC_TSC_CASADI_SZ_ARG 3
#define STEPMPC_TSC_CASADI_SZ_RES 7
#define STEPMPC_TSC_CASADI_SZ_IW 0
#define STEPMPC_TSC_CASADI_SZ_W 1488

#endif
