/**
 * @file vehicle_control.h
 * The arithmetic of one control period, without state machine or hardware: assembling the
 * configuration q_all from the measurements, the desired trajectory and the cooperative
 * controller (the generated float kernels of generated_c/float), and the final guard on what
 * goes to the actuators. vehicle_app.h runs these once per period; the reference tests
 * (tests/test_vehicle_reference.py) compare them with the double-precision Python model.
 *
 * Configuration assembly. Navigation gives eta, the joint modules q_w and q_c; the valve angle
 * q_v is measured by nothing, so it is the least-squares solution of the closure g(q_all) = 0
 * (10 equations) in q_v alone: Gauss-Newton steps q_v -= (c . g) / (c . c) with c the valve
 * column of G = dg/dq_all (uvmsf_closure, uvmsf_constraint_jacobian). Started from the last
 * period's value, where the valve has moved by at most peak speed x period (1.3e-4 rad at the
 * default 500 Hz), two steps reach float round-off; the first assembly after start-up has no
 * last value and scans the valve circle first (vehicle_valve_search). The residual max |g|
 * after the steps says whether the measured configuration closes at all (the grips hold and
 * the sensors agree with the model).
 */
#ifndef VEHICLE_CONTROL_H
#define VEHICLE_CONTROL_H

#include <stdbool.h>
#include <stdint.h>

#include "uvmsf_closure.h"
#include "uvmsf_constraint_jacobian.h"
#include "uvmsf_cooperative_controller.h"
#include "uvmsf_disturbance_observer.h"
#include "uvmsf_trajectory_step.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Joint modules, in module order W1 W2 W3 C1 C2 C3 (the order of q_all and tau_r). */
#define VEHICLE_N_JOINTS (UVMS_N_W + UVMS_N_C)
/** Components of a body wrench or pose: X Y Z K M N, x y z phi theta psi. */
#define VEHICLE_N_BODY 6
/** Valve angles tried by vehicle_valve_search() around the circle. */
#define VEHICLE_VALVE_SEARCH_POINTS 24
/** Most Gauss-Newton steps per assembly (vehicle_config.valve_iterations is clipped to it). */
#define VEHICLE_VALVE_MAX_ITERATIONS 8

/** Scratch of the kernels of one period, owned by the caller (inside vehicle_app). Only one
 *  kernel runs at a time, so their workspaces and argument structs share memory. */
typedef struct vehicle_kernel_work {
    union {
        uvmsf_closure_work closure;
        uvmsf_constraint_jacobian_work jacobian;
        uvmsf_trajectory_step_work trajectory;
        uvmsf_cooperative_controller_work controller;
    } w;
    union {
        struct {
            uvmsf_closure_in in;
            uvmsf_closure_out out;
        } closure;
        struct {
            uvmsf_constraint_jacobian_in in;
            uvmsf_constraint_jacobian_out out;
        } jacobian;
        struct {
            uvmsf_trajectory_step_in in;
            uvmsf_trajectory_step_out out;
        } trajectory;
        struct {
            uvmsf_cooperative_controller_in in;
            uvmsf_cooperative_controller_out out;
        } controller;
    } io;
} vehicle_kernel_work;

/** Result of an assembly. */
typedef struct vehicle_assembly {
    float q_all[UVMS_N_ALL]; /**< eta, q_w, q_c as given and the solved q_v */
    float residual;          /**< max |g(q_all)| after the last step (m or rad) */
    int status;              /**< UVMS_OK, or the status of the kernel that failed */
} vehicle_assembly;

/**
 * The valve angle in [-pi, pi) of VEHICLE_VALVE_SEARCH_POINTS equally spaced ones that gives
 * the smallest |g| of the six working-arm closure equations (the only ones q_v enters): the
 * starting point of the first assembly, when no last value exists. Returns UVMS_OK or the
 * closure kernel's status (then @p q_v is 0).
 */
int vehicle_valve_search(const float eta[VEHICLE_N_BODY], const float q_w[UVMS_N_W],
                         const float q_c[UVMS_N_C], float *q_v, vehicle_kernel_work *work);

/**
 * Assemble q_all: @p iterations (1..VEHICLE_VALVE_MAX_ITERATIONS) Gauss-Newton steps on q_v
 * from @p q_v_start, then the residual max |g|. A kernel error ends it with that status (the
 * residual is then +inf and q_all holds the last finite q_v). Never writes a non-finite q_v:
 * a step is taken only when the valve column is not zero.
 */
void vehicle_assemble(const float eta[VEHICLE_N_BODY], const float q_w[UVMS_N_W],
                      const float q_c[UVMS_N_C], float q_v_start, int iterations,
                      vehicle_assembly *out, vehicle_kernel_work *work);

/** What the controller needs for one period besides the configuration. */
typedef struct vehicle_control_in {
    float q_all[UVMS_N_ALL];   /**< assembled configuration (vehicle_assemble) */
    float q_u_dot[UVMS_N_U];   /**< measured rates of the independent joints W1..W3 (rad/s) */
    float q_all_d[UVMS_N_ALL]; /**< desired configuration at time t */
    float t;                   /**< task time (s) */
    float dt;                  /**< control period (s) */
    float f_d[VEHICLE_N_BODY]; /**< disturbance wrench the compensation cancels (N, N m) */
    float kp[UVMS_N_U];        /**< K_P (N m/rad) */
    float kd[UVMS_N_U];        /**< K_D (N m s/rad) */
    float weights[UVMS_N_R];   /**< diagonal of W */
    float mode;                /**< UVMS_MODE_* */
} vehicle_control_in;

/** What one control step gives. */
typedef struct vehicle_control_out {
    float q_all_d_next[UVMS_N_ALL]; /**< desired configuration at t + dt */
    float q_u_dot_d[UVMS_N_U];      /**< desired rates of W1..W3 at t */
    float tau_r[UVMS_N_R];          /**< body wrench X..N, joint torques W1..C3 */
    float u[UVMS_N_U];              /**< joint-space command K_D e_dot + K_P e */
    float rho_G_v;                  /**< the controller's singularity indicator of G_v */
    int trajectory_status;          /**< status of uvmsf_trajectory_step */
    int controller_status;          /**< status of uvmsf_cooperative_controller */
} vehicle_control_out;

/**
 * One control period on an assembled configuration, as validation/closed_loop.py does it:
 * (q_all_d_next, q_u_dot_d) = trajectory_step(q_all_d, t, dt), then tau_r =
 * cooperative_controller(q_all, q_u_dot, q_all_d, q_u_dot_d, f_d, kp, kd, weights, mode).
 * The controller sees this period's q_all_d (not the next one). Returns UVMS_OK when both
 * kernels did; otherwise the first failing status, and every output is zero (the kernels'
 * contract), except that a failing controller leaves the trajectory outputs in place.
 */
int vehicle_control_step(const vehicle_control_in *in, vehicle_control_out *out,
                         vehicle_kernel_work *work);

/** Whether every one of @p n values is finite. */
bool vehicle_all_finite(const float *v, int n);

/** @p x wrapped into [-pi, pi). */
float vehicle_wrap_angle(float x);

/**
 * The final guard on a joint torque command: 0 for NaN or infinity, else clipped to
 * [-capacity, capacity]. Sets *@p limited when it changed a finite value, *@p nonfinite when
 * it replaced a non-finite one (either pointer may be NULL).
 */
float vehicle_guard_torque(float torque, float capacity, bool *limited, bool *nonfinite);

/** Pulse widths the board accepts (vehicle_board.h: it clamps to this range again). */
#define VEHICLE_PULSE_MIN_US 1100u
#define VEHICLE_PULSE_MAX_US 1900u
#define VEHICLE_PULSE_NEUTRAL_US 1500u

/** The final guard on a pulse width: clipped to [VEHICLE_PULSE_MIN_US, VEHICLE_PULSE_MAX_US]. */
uint16_t vehicle_guard_pulse(uint16_t pulse_us);

#ifdef __cplusplus
}
#endif

#endif /* VEHICLE_CONTROL_H */
