/**
 * @file vehicle_app.h
 * The vehicle firmware's portable core: state machine, failsafes and the control period
 * around the generated float kernels (vehicle_control.h). No hardware and no bus: the caller
 * owns a vehicle_app, decodes this period's messages into vehicle_inputs and calls
 * vehicle_app_period() once per control period (UVMSF_CONTROL_RATE_HZ); it sends what
 * vehicle_outputs says. vehicle_bus.h maps frames to and from these structs; vehicle_main.c is
 * the board loop; vehicle_sil.h drives it from Python.
 *
 * States (values = the DBC's VehicleStatus.state):
 *
 *     IDLE --arm [ready]--> ARMED --start--> RUNNING --end of motion--> DONE
 *      ^  <------disarm-----'                  |                         |
 *      '-------------------- disarm (torques ramped to 0) ---------------'
 *     ARMED/RUNNING/DONE --failsafe or stop--> FAULTED --clear [safe]--> IDLE
 *
 * - IDLE: joints disabled, torque commands 0, thrust 0. The monitoring runs (readiness bits).
 * - ARM is accepted when ready: all six joints answering (a feedback within the timeout), none
 *   with a latched error, each with the vehicle's parameter hash; navigation fresh; the
 *   configuration closes (assembly residual <= closure_tolerance); and a dry run of both
 *   kernels at the measured configuration (settings of this moment) returns UVMS_OK.
 *   Otherwise refused (VEHICLE_FLAG_COMMAND_REFUSED, state unchanged).
 * - ARMED: joints enabled, torque commands 0, thrust 0; every failsafe is watched.
 * - START (from ARMED, when the dry run passes again with the settings of this moment): task
 *   time 0, q_all_d = the measured q_all (bumpless: e = 0, and the desired rates start at 0),
 *   then the control period runs.
 * - RUNNING: trajectory + controller every period; joint torques out, and the body wrench
 *   through the thruster allocation (firmware/vehicle/allocation, docs/thrusters.md) as ESC
 *   and servo pulses; a wrench the thrusters cannot deliver sets VEHICLE_FLAG_THRUST_SATURATED
 *   (the strategy, primary axes first, is the allocation's).
 * - DONE: the trajectory has come to rest (its rates, after having moved, are exactly 0 again:
 *   the end of the valve motion); the controller keeps holding the final desired configuration.
 * - DISARM from DONE: the torques ramp to 0 over fault_ramp_periods, then the joints are
 *   disabled, in IDLE. From ARMED: IDLE at once. Refused while RUNNING (STOP is the way out).
 * - FAULTED: the safe stop below; CLEAR_FAULTS is accepted only once it is complete (torques
 *   0, joints disabled), then IDLE with the latched faults cleared and a clear request to every
 *   joint module. STOP in IDLE changes nothing; in FAULTED it adds its bit.
 *
 * Safe stop (the one reaction to every failsafe and to STOP), in the period of detection:
 * body wrench 0, every ESC at its neutral pulse (thrust 0) and the servos at their last tilt;
 * each joint torque ramps linearly from its last valid command to 0 over fault_ramp_periods,
 * after which the joints are disabled. The first ramped command is sent in the period of
 * detection, so the reaction is reached within the same period (0 periods after detection;
 * the detection delays are in vehicle_config).
 */
#ifndef VEHICLE_APP_H
#define VEHICLE_APP_H

#include <stdbool.h>
#include <stdint.h>

#include "thruster_allocation.h"
#include "vehicle/vehicle_board.h"
#include "vehicle/vehicle_control.h"

#ifdef __cplusplus
extern "C" {
#endif

/** States (= UVMS_BUS_VEHICLE_STATUS_STATE_*). */
typedef enum vehicle_state {
    VEHICLE_STATE_IDLE = 0,
    VEHICLE_STATE_ARMED = 1,
    VEHICLE_STATE_RUNNING = 2,
    VEHICLE_STATE_DONE = 3,
    VEHICLE_STATE_FAULTED = 4
} vehicle_state;

/** Operator commands (= UVMS_BUS_OPERATOR_COMMAND_COMMAND_*; 0: none this period). */
typedef enum vehicle_command {
    VEHICLE_CMD_NONE = 0,
    VEHICLE_CMD_ARM = 1,
    VEHICLE_CMD_DISARM = 2,
    VEHICLE_CMD_START = 3,
    VEHICLE_CMD_STOP = 4,
    VEHICLE_CMD_CLEAR_FAULTS = 5,
    VEHICLE_CMD_SET_MODE = 6
} vehicle_command;

/** Size of the disturbance observer's state (vehicle_app.c checks it against the kernel's). */
#define VEHICLE_OBSERVER_STATE 8

/** Where the compensation's disturbance wrench f_d comes from. */
typedef enum vehicle_disturbance_source {
    VEHICLE_DISTURBANCE_ZERO = 0,     /**< no compensation (f_d = 0) */
    VEHICLE_DISTURBANCE_MEASURED = 1, /**< the measured wrench of the disturbance message (paper) */
    /** the disturbance observer's estimate (uvmsf_disturbance_observer, docs/observer.md): runs
     *  every period in ARMED, RUNNING and DONE, reset when it was not running (so on ARM) */
    VEHICLE_DISTURBANCE_OBSERVER = 2,
    VEHICLE_DISTURBANCE_COUNT = 3
} vehicle_disturbance_source;

/* Fault bits (latched until CLEAR_FAULTS). Bits 0..5 are the DBC's VehicleStatus.faults bits
 * of the same name; VEHICLE_FAULT_CLOSURE has no DBC bit (the bus adapter reports it as
 * KERNEL). */
#define VEHICLE_FAULT_JOINT_TIMEOUT (1u << 0) /**< a joint module stopped answering */
#define VEHICLE_FAULT_JOINT_ERROR (1u << 1)   /**< a joint module reports a latched error */
#define VEHICLE_FAULT_JOINT_HASH (1u << 2)    /**< a joint module's parameter hash differs */
#define VEHICLE_FAULT_KERNEL (1u << 3)        /**< a kernel returned a status other than UVMS_OK */
#define VEHICLE_FAULT_NAV_TIMEOUT (1u << 4)   /**< navigation stopped */
#define VEHICLE_FAULT_STOP (1u << 5)          /**< the operator's STOP */
#define VEHICLE_FAULT_CLOSURE (1u << 8)       /**< the measured configuration does not close */

/* Flags of one period (not latched). */
#define VEHICLE_FLAG_COMMAND_REFUSED (1u << 0) /**< an operator request was refused */
#define VEHICLE_FLAG_TORQUE_LIMITED (1u << 1)  /**< a torque was clipped to the joint capacity */
#define VEHICLE_FLAG_NONFINITE_OUTPUT (1u << 2) /**< the guard replaced a non-finite value */
#define VEHICLE_FLAG_INPUT_REJECTED (1u << 3)  /**< a message with a non-finite value was dropped */
#define VEHICLE_FLAG_RAMPING (1u << 4)         /**< joint torques are ramping down */
/** The thrusters could not deliver the body wrench in full this period (capacity clip or
 *  scaling of the thruster allocation: telemetry.alloc_flags says which). */
#define VEHICLE_FLAG_THRUST_SATURATED (1u << 5)

/** Runtime configuration; vehicle_config_default() gives the documented defaults. */
typedef struct vehicle_config {
    float dt;                        /**< control period (s): 1 / UVMSF_CONTROL_RATE_HZ */
    float joint_capacity;            /**< |torque| limit of every joint (N m): UVMSF_JOINT_CAPACITY */
    float closure_tolerance;         /**< max |g| of a configuration that closes (m, rad) */
    uint16_t joint_timeout_periods;  /**< periods without feedback that make a joint lost */
    uint16_t nav_timeout_periods;    /**< periods without navigation that make it lost */
    uint16_t fault_ramp_periods;     /**< periods of the torque ramp to 0 of the safe stop */
    uint16_t enable_refresh_periods; /**< a disable request is repeated this often */
    uint8_t valve_iterations;        /**< Gauss-Newton steps per period for q_v */
    uint8_t first_valve_iterations;  /**< steps after vehicle_valve_search (no last q_v) */
    float observer_bandwidth;        /**< observer bandwidth K (1/s): UVMSF_FIRMWARE_OBSERVER_BANDWIDTH */
    float valve_friction[3];         /**< valve friction the observer assumes: UVMSF_DEFAULT_VALVE_FRICTION */
    /** desired valve speed (rad/s) below which, once the turn has been faster, the observer's
     *  estimate is held until the next reset: 10 x the friction's smoothing speed */
    float observer_hold_speed;
    /** observer kernel steps per period (1..UVMSF_DISTURBANCE_OBSERVER_N_STEPS): one estimate
     *  every ceil(N_STEPS / this) periods */
    uint8_t observer_steps_per_period;
} vehicle_config;

/** The defaults: dt 1/UVMSF_CONTROL_RATE_HZ, capacity UVMSF_JOINT_CAPACITY, closure 0.01,
 *  joint timeout 2, navigation timeout 5, ramp 50 periods, disable refresh 50, valve steps 1
 *  per period and 8 after the search (README "Vehicle firmware" gives the reasons). */
void vehicle_config_default(vehicle_config *cfg);

/** One joint module's messages of this period, decoded. */
typedef struct vehicle_joint_input {
    bool received;    /**< an accepted JointFeedback arrived this period */
    float angle_rad;  /**< output angle (wrapped or not: the core unwraps) */
    float rate_rad_s; /**< output rate */
    float torque_nm;  /**< measured output torque (telemetry) */
    bool fault;       /**< the module reports a latched error (feedback bit or heartbeat bits) */
    bool hash_ok;     /**< the module's parameter hash was compared and equals the vehicle's */
} vehicle_joint_input;

/** The navigation message (the four Nav frames of one sample). */
typedef struct vehicle_nav_input {
    bool received;              /**< a complete sample arrived this period */
    float eta[VEHICLE_N_BODY];  /**< x y z (m), phi theta psi (rad) in {O} */
    float nu[VEHICLE_N_BODY];   /**< body velocity u v w (m/s), p q r (rad/s) */
} vehicle_nav_input;

/** The operator's requests of this period. */
typedef struct vehicle_operator_input {
    uint8_t command;                  /**< vehicle_command; VEHICLE_CMD_NONE when none */
    uint8_t mode;                     /**< UVMS_MODE_* of a SET_MODE command */
    bool gains_received[UVMS_N_U];    /**< new K_P, K_D for joint W1..W3 */
    float kp[UVMS_N_U];               /**< N m/rad, finite and > 0 */
    float kd[UVMS_N_U];               /**< N m s/rad, finite and > 0 */
    bool weights_received;            /**< new diagonal of W */
    float weights[UVMS_N_R];          /**< finite and > 0 */
    bool source_received;             /**< a new disturbance source */
    uint8_t disturbance_source;       /**< vehicle_disturbance_source */
} vehicle_operator_input;

/** The measured disturbance wrench (the paper's assumption: the disturbance thruster's force). */
typedef struct vehicle_disturbance_input {
    bool received;
    float f_d[VEHICLE_N_BODY]; /**< body wrench X Y Z (N), K M N (N m) */
} vehicle_disturbance_input;

/** Everything decoded in one period. Zero-initialise: "nothing arrived". */
typedef struct vehicle_inputs {
    vehicle_joint_input joints[VEHICLE_N_JOINTS];
    vehicle_nav_input nav;
    vehicle_operator_input op;
    vehicle_disturbance_input disturbance;
} vehicle_inputs;

/** What goes to one joint module this period. */
typedef struct vehicle_joint_output {
    float torque_nm;   /**< JointTorqueCmd, sent every period: finite, |.| <= joint_capacity */
    bool enable;       /**< the torque-loop state the vehicle wants */
    bool send_enable;  /**< send JointEnable(enable) this period */
    bool send_clear;   /**< send JointErrorClear (every bit) this period */
} vehicle_joint_output;

/** Telemetry of one period. */
typedef struct vehicle_telemetry {
    uint32_t period;              /**< periods since vehicle_app_init */
    float t;                      /**< task time (s); 0 outside RUNNING/DONE */
    float q_all[UVMS_N_ALL];      /**< last assembled configuration */
    float q_all_d[UVMS_N_ALL];    /**< desired configuration of this period */
    float q_u_dot_d[UVMS_N_U];    /**< desired rates of this period */
    float tau_r[UVMS_N_R];        /**< commanded efforts after the guard (ramp included) */
    float residual;               /**< closure residual of the assembly (m, rad); -1 when none was possible */
    float rho_G_v;                /**< controller's G_v indicator of this period (0 if not run) */
    float valve_rate;             /**< q_v change over the last period / dt (rad/s) */
    int kernel_status;            /**< last kernel status (UVMS_*) */
    float thrust[VEHICLE_N_THRUSTERS];  /**< allocated thrust per thruster (N); 0 when stopped */
    float tilt[VEHICLE_N_THRUSTERS];    /**< commanded tilt per thruster (rad) */
    float thrust_wrench[VEHICLE_N_BODY]; /**< body wrench the allocated thrusts give (N, N m) */
    uint32_t alloc_flags;         /**< thruster_alloc_flag bits of this period (0 when stopped) */
    float f_d[VEHICLE_N_BODY];    /**< disturbance wrench the compensation used this period */
    float f_d_hat[VEHICLE_N_BODY]; /**< observer estimate (0 when the observer is not running) */
    float r_unexplained[UVMS_N_U]; /**< observer's model-error indicator (N m; 0 when not running) */
} vehicle_telemetry;

/** Everything the caller sends this period. */
typedef struct vehicle_outputs {
    vehicle_joint_output joints[VEHICLE_N_JOINTS];
    float wrench[VEHICLE_N_BODY];        /**< body wrench demanded of the thrusters (N, N m) */
    vehicle_thruster_output thrusters;   /**< ESC and servo pulses, within 1100..1900 us */
    uint8_t state;                       /**< vehicle_state after this period */
    uint8_t mode;                        /**< UVMS_MODE_* in use */
    uint8_t disturbance_source;          /**< vehicle_disturbance_source in use */
    uint16_t faults;                     /**< latched VEHICLE_FAULT_* bits */
    uint16_t readiness;                  /**< VEHICLE_FAULT_* conditions failing now (IDLE: why ARM would be refused) */
    uint8_t joints_ok;                   /**< bit per module W1..C3: answering, no error, hash equal */
    uint16_t flags;                      /**< VEHICLE_FLAG_* of this period */
    vehicle_telemetry telemetry;
} vehicle_outputs;

/** A joint as the core tracks it. */
typedef struct vehicle_joint_track {
    float angle;     /**< unwrapped angle of the last accepted feedback */
    float rate;
    float torque;
    uint16_t age;    /**< periods since the last accepted feedback (saturating) */
    bool have;       /**< at least one feedback since start-up */
    bool fault;
    bool hash_ok;
} vehicle_joint_track;

/** The core's state. Owned by the caller; initialise with vehicle_app_init(). */
typedef struct vehicle_app {
    vehicle_config cfg;
    vehicle_state state;
    uint16_t faults;
    /* settings */
    uint8_t mode;
    uint8_t disturbance_source;
    float kp[UVMS_N_U], kd[UVMS_N_U], weights[UVMS_N_R];
    /* inputs as tracked */
    vehicle_joint_track joints[VEHICLE_N_JOINTS];
    float eta[VEHICLE_N_BODY], nu[VEHICLE_N_BODY];
    uint16_t nav_age;
    bool nav_have;
    float f_d_measured[VEHICLE_N_BODY];
    /* disturbance observer (source VEHICLE_DISTURBANCE_OBSERVER), sliced over periods */
    bool obs_running;                       /**< it ran last period: state and sums are valid */
    bool obs_turning;                       /**< the desired valve speed passed the hold speed */
    bool obs_held;                          /**< the turn is ending or done: estimate held */
    float obs_state[VEHICLE_OBSERVER_STATE]; /**< the kernel's observer_state */
    float obs_tau_sum[UVMS_N_R];            /**< allocated wrench + reported joint torques since the last capture, summed */
    uint16_t obs_periods;                   /**< periods since the last capture */
    int obs_step;                           /**< next kernel step; -1: no evaluation open */
    float f_d_hat[VEHICLE_N_BODY];
    float r_unexplained[UVMS_N_U];
    uvmsf_disturbance_observer_in obs_in;   /**< inputs of the open evaluation (held) */
    uvmsf_disturbance_observer_out obs_out;
    uvmsf_disturbance_observer_work obs_work;
    /* configuration */
    float q_all[UVMS_N_ALL];
    float residual;
    bool q_v_have;
    /* task */
    float q_all_d[UVMS_N_ALL];
    float t;
    uint32_t task_period;
    bool moved;
    /* outputs kept between periods */
    float last_torque[VEHICLE_N_JOINTS];   /**< last valid (guarded) torque commands */
    float ramp_from[VEHICLE_N_JOINTS];
    uint16_t ramp_left;                    /**< periods of the torque ramp still to go */
    bool joints_enabled;
    uint16_t enable_age;
    uint16_t servo_pulse_us[VEHICLE_N_THRUSTERS];  /**< last servo pulses: held while stopped */
    thruster_allocation_state alloc;             /**< tilts of the last allocation */
    thruster_allocation_config alloc_cfg;        /**< parameter file's strategy */
    uint32_t period;
    int kernel_status;
    vehicle_kernel_work work;
} vehicle_app;

/**
 * Start-up: IDLE, no faults, settings from the parameter file (UVMSF_DEFAULT_KP/KD/WEIGHTS,
 * mode cooperative, disturbance source zero), no measurement yet. @p cfg NULL gives
 * vehicle_config_default(); a config with a non-finite or non-positive dt, capacity or
 * closure tolerance, or a zero timeout or ramp, is replaced by the default (returns false).
 */
bool vehicle_app_init(vehicle_app *app, const vehicle_config *cfg);

/**
 * One control period: take @p in, run the state machine, the failsafes and (RUNNING, DONE) the
 * control step, and fill @p out. Every value in @p out is finite and in range whatever @p in
 * holds (non-finite messages are dropped and age like missing ones).
 */
void vehicle_app_period(vehicle_app *app, const vehicle_inputs *in, vehicle_outputs *out);

/** Name of a state ("idle", "armed", "running", "done", "faulted"; "?" otherwise). */
const char *vehicle_state_name(int state);

#ifdef __cplusplus
}
#endif

#endif /* VEHICLE_APP_H */
