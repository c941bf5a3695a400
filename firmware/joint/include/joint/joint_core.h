/**
 * @file joint_core.h
 * The joint module's portable core: the torque loop and the safety logic, no hardware and no
 * bus (joint/joint_node.h turns frames into the commands below). All state lives in a
 * joint_core the caller owns; the calibration is copied in at joint_core_init().
 *
 * Every torque-loop period T = 1 / UVMS_JOINT_TORQUE_LOOP_HZ, joint_core_step():
 *
 *   sensors   T_s   = (adc - torque_offset_counts) * torque_gain                  (N m)
 *             d     = encoder count - last count (wrap-safe), dtheta = dir * d * 2 pi / cpr
 *             v     = a v + (1 - a) dtheta / T,  a = exp(-2 pi UVMS_JOINT_VELOCITY_FILTER_HZ T)
 *             r     = a_r r + (1 - a_r) (T_s - T_s,prev) / T,
 *                     a_r = exp(-2 pi UVMS_JOINT_TORQUE_RATE_FILTER_HZ T)   (0 until 2 readings)
 *   seal      F     = s Tc + (F - s Tc) exp(-sigma0 |dtheta| / Tc), s = sgn(dtheta)
 *                     (Dahl, alpha = 1, exact for any step: DESIGN.md 2.7), T_hat = F + b v
 *   loop      T_ref = T_cmd + T_hat          (the sensor sits before the seal)
 *             e     = T_ref - T_s
 *             u     = kp e + (I + ki T e) + beta (k_e N / V_count) v - k_dt r   (duty counts)
 *                     k_dt = torque_rate_gain: the torque-rate (D) term on the measurement,
 *                     outside the integrator; it damps the arm's link-on-spring mode
 *                     (50-67 Hz) that the coupled analysis finds unstable with PI alone
 *             duty  = clamp(u, last duty +- duty_slew, +-duty_limit), rounded
 *             the integrator takes I + ki T e unless the duty is limited (magnitude or slew)
 *             and e pushes it further into that limit: conditional integration, so the
 *             integrator never winds up and the loop leaves a limit as soon as the error
 *             changes sign (test_joint_core.c checks the recovery bound).
 *   PWM       motor_direction * duty; a duty written in period k acts in period k + 1.
 *
 * Latched errors (JOINT_ERR_*) hold the duty at 0 until joint_core_clear_errors(); the duty
 * goes to 0 within JOINT_FAULT_RAMP_PERIODS periods of the detection (half of it in the period
 * of the detection, 0 in the next). Disabling ramps the same way. Clearing leaves the module
 * disabled: it drives again only after a new enable. A cause that persists latches again at
 * the next step.
 */
#ifndef JOINT_CORE_H
#define JOINT_CORE_H

#include <stdbool.h>
#include <stdint.h>

#include "joint/joint_board.h"
#include "joint/uvms_joint_config.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ---------------------------------------------------------------- error bits
 * The bit numbers of JointHeartbeat.errors (firmware/protocol/uvms_bus.dbc; joint_node.c checks
 * them against protocol/bus_messages.h at compile time). */
/** No accepted torque command for command_timeout_periods outer periods while enabled. */
#define JOINT_ERR_COMMAND_TIMEOUT (1u << 0)
/** Torque-sensor reading outside [UVMS_JOINT_ADC_VALID_MIN, UVMS_JOINT_ADC_VALID_MAX], or the
 *  board reports the conversion missing (JOINT_HW_FAULT_ADC). */
#define JOINT_ERR_TORQUE_SENSOR_RANGE (1u << 1)
/** Torque-sensor reading unchanged for JOINT_STUCK_PERIODS while the duty moved by at least
 *  JOINT_STUCK_DUTY_SPAN counts. */
#define JOINT_ERR_TORQUE_SENSOR_STUCK (1u << 2)
/** JOINT_HW_FAULT_ENCODER, or an encoder step larger than JOINT_ENCODER_MAX_RATE_RAD_S allows. */
#define JOINT_ERR_ENCODER (1u << 3)
/** |sensed torque| above the calibration's over_torque for JOINT_OVER_TORQUE_SAMPLES periods. */
#define JOINT_ERR_OVER_TORQUE (1u << 4)
/** Duty at +-duty_limit for JOINT_SATURATION_PERIODS consecutive periods. */
#define JOINT_ERR_SATURATION (1u << 5)
/** Rejected bus frames above the rate of the JOINT_BUS_ERROR_* leaky bucket. */
#define JOINT_ERR_BUS_ERRORS (1u << 6)
/** A parameter-hash word from the vehicle differs from UVMS_JOINT_PARAMS_SHA256_BYTES. */
#define JOINT_ERR_PARAM_HASH (1u << 7)
/** The motor driver reports a fault (JOINT_HW_FAULT_DRIVER). */
#define JOINT_ERR_DRIVER (1u << 8)
/** A torque command that is not finite or beyond +-JOINT_COMMAND_MAX_NM. */
#define JOINT_ERR_COMMAND_INVALID (1u << 9)
/** Every error bit this firmware latches. (Bit 10, watchdog_reset, needs the reset cause,
 *  which joint_board.h does not give yet.) */
#define JOINT_ERR_ALL 0x3FFu

/* ---------------------------------------------------------------- limits and their reasons */
/** Periods from the detection of an error (or a disable) to duty 0. */
#define JOINT_FAULT_RAMP_PERIODS 2
/** Largest |torque command| that is a command at all (N m): the sensor's +-20 N m range and the
 *  DBC's. Valid commands above the capacity (UVMS_JOINT_CAPACITY_NM) are clipped to it and
 *  reported as limited. */
#define JOINT_COMMAND_MAX_NM 20.0f
/** Sustained saturation: 1000 periods = 100 ms at the duty limit. The torque loop settles in
 *  ~20 ms on a locked output; 100 ms at the limit means the module cannot deliver the command
 *  (output driven too fast for the bus voltage, or a sensor that does not respond). */
#define JOINT_SATURATION_PERIODS 1000u
/** Stuck sensor: the raw reading identical for 500 periods (50 ms) while the duty moved by at
 *  least JOINT_STUCK_DUTY_SPAN. 64 counts of duty change the torque of a locked output by
 *  6.8 N m (700 ADC counts) within the loop's ~20 ms settling time, and the amplifier's 1 count
 *  RMS noise alone changes the reading within a few periods; a steady loop (duty still) never
 *  trips it. */
#define JOINT_STUCK_PERIODS 500u
/** Duty excursion (counts) during which an unchanged reading counts as stuck. */
#define JOINT_STUCK_DUTY_SPAN 64
/** Over-torque is latched after this many consecutive samples above the limit (200 us): one
 *  corrupted conversion does not trip it, a real overload does at once. */
#define JOINT_OVER_TORQUE_SAMPLES 2u
/** Fastest plausible output rate (rad/s): 6.6 x the motor's no-load speed at the full 24 V
 *  (4370 rpm / 100 = 4.6 rad/s). A larger encoder step in one period (63 counts at 2^17
 *  counts/rev) is a fault (lost lines, a corrupted count), not motion. */
#define JOINT_ENCODER_MAX_RATE_RAD_S 30.0f
/** Bus-error leaky bucket (the CAN error counters' scheme): a rejected frame adds
 *  JOINT_BUS_ERROR_WEIGHT, an accepted one takes 1 away; JOINT_BUS_ERROR_LIMIT latches
 *  JOINT_ERR_BUS_ERRORS. It trips on more than one rejected frame in 9 sustained, or on 16 in a
 *  row; at 500 commands/s a single corrupted frame now and then never accumulates. */
#define JOINT_BUS_ERROR_WEIGHT 8u
#define JOINT_BUS_ERROR_LIMIT 128u
/** Back-EMF constant of the motor (V s/rad = its torque constant in SI): maxon EC 60 flat
 *  100 W, 24 V winding, 52.5 mN m/A (params/default.toml joint_module.motor.torque_constant;
 *  tests/test_joint_firmware.py checks that the two agree: uvms_joint_config.h does not carry
 *  it yet). */
#define JOINT_MOTOR_BACK_EMF_V_S_PER_RAD 0.0525f
/** Default fraction beta of the back EMF N k_e w fed forward (docs in firmware/README.md): 0,
 *  off. The winding's back EMF acts as a N^2 k_t^2 / R = 96 N m s/rad damper on a moving output;
 *  cancelling part of it speeds the torque loop up on the test rig (beta = 0.7 keeps the rig's
 *  motor-load mode at damping 0.63, 1.96 Hz, where beta = 0 leaves it at 0.53 Hz; beta = 1 is
 *  unstable there), but in the arm that damper is the only collocated one the heavy
 *  vehicle-and-arm modes have: with beta = 0.7 their phase margin falls below the ideal-torque
 *  loop's (10.8 deg against 12.5, validation/coupled_analysis.py; docs/joint.md). The images
 *  run without it; tests and the bench switch it on through joint_core_options. */
#define JOINT_BACK_EMF_FEEDFORWARD_DEFAULT 0.0f

/** Module states (the values of JointHeartbeat.state). */
typedef enum joint_state {
    JOINT_STATE_INIT = 0,     /**< no sensor sample yet */
    JOINT_STATE_DISABLED = 1, /**< duty 0, torque commands are taken but not followed */
    JOINT_STATE_ENABLED = 2,  /**< the torque loop follows the commands */
    JOINT_STATE_FAULT = 3     /**< an error bit is latched: duty 0 until cleared */
} joint_state;

/** Result of joint_core_command_torque(). */
typedef enum joint_command_result {
    JOINT_COMMAND_ACCEPTED = 0, /**< taken as given */
    JOINT_COMMAND_LIMITED = 1,  /**< taken, clipped to +-UVMS_JOINT_CAPACITY_NM */
    JOINT_COMMAND_REJECTED = 2  /**< not finite or beyond +-JOINT_COMMAND_MAX_NM: dropped,
                                     JOINT_ERR_COMMAND_INVALID latched */
} joint_command_result;

/** What the loop compensates: the firmware images use joint_core_default_options(); tests
 *  and the software-in-the-loop library switch parts off to measure their effect. */
typedef struct joint_core_options {
    bool friction_compensation;  /**< add the Dahl + viscous seal estimate to T_ref */
    float back_emf_feedforward;  /**< beta, 0..1: fraction of the back EMF fed forward */
} joint_core_options;

/** The core's state (caller-owned; no globals). Fields are read by the bus layer and tests;
 *  only the functions below write them. */
typedef struct joint_core {
    bool configured;          /**< joint_core_init() accepted the calibration */
    uvms_joint_calibration cal;
    joint_core_options opt;
    /* derived from the calibration at init */
    float rad_per_count;      /**< 2 pi / encoder_counts_per_rev, with the direction's sign */
    float velocity_alpha;     /**< a of the rate filter */
    float ki_t;               /**< pi_ki * T */
    float dahl_decay_per_rad; /**< sigma0 / Tc (0 when Tc <= 0) */
    float emf_duty_per_rad_s; /**< beta k_e N / V_count (duty counts per rad/s) */
    float torque_rate_alpha;  /**< a of the torque-rate filter */
    int32_t encoder_max_step; /**< largest |counts| per period that is motion */
    uint32_t timeout_periods; /**< command timeout in torque-loop periods */
    /* state machine */
    joint_state state;
    uint32_t errors;          /**< latched JOINT_ERR_* bits */
    uint32_t errors_seen;     /**< every bit ever latched (diagnostics; not cleared) */
    /* command */
    float torque_cmd;         /**< last accepted command (N m, clipped to the capacity) */
    bool cmd_limited;         /**< the last accepted command was clipped */
    uint32_t periods_since_cmd;
    uint32_t commands_rejected;
    /* sensors and estimates */
    bool have_encoder;
    uint32_t last_count;
    float angle_rad;          /**< output angle, wrapped to [-pi, pi] */
    float velocity_rad_s;     /**< filtered encoder rate */
    float dahl_nm;            /**< Dahl state F */
    float seal_estimate_nm;   /**< T_hat of this period */
    float sensed_torque_nm;   /**< T_s of this period */
    bool have_torque;         /**< sensed_torque_nm holds a reading (the rate needs two) */
    float last_torque_nm;     /**< T_s of the previous period with a reading */
    float torque_rate_nm_s;   /**< r: filtered backward difference of T_s (N m/s) */
    int32_t last_adc;
    /* loop */
    float integrator;         /**< I (duty counts) */
    int32_t duty;             /**< duty written in this period (loop sign: + = + torque) */
    bool saturated;           /**< |duty| at duty_limit in this period */
    int32_t ramp_step;        /**< counts per period of the current ramp to 0 */
    /* monitors */
    uint32_t saturation_periods;
    uint32_t over_torque_samples;
    uint32_t stuck_periods;
    int32_t stuck_duty_min, stuck_duty_max;
    uint32_t bus_error_level;
    uint32_t hash_words_matched; /**< bit i: word i of the vehicle's hash equalled ours */
    uint32_t periods;            /**< joint_core_step() calls (uptime in periods) */
} joint_core;

/** The calibration of module @p module_index (joint_board_module_index()) from
 *  UVMS_JOINT_CALIBRATIONS, or NULL when there is no such module. */
const uvms_joint_calibration *joint_calibration(uint8_t module_index);

/** Friction compensation on, beta = JOINT_BACK_EMF_FEEDFORWARD_DEFAULT. */
joint_core_options joint_core_default_options(void);

/**
 * Start the core disabled with duty 0 (state JOINT_STATE_INIT until the first step).
 * @return false (and @p c stays inert: every step gives duty 0 in JOINT_STATE_FAULT) when @p cal
 *         is NULL or unusable: encoder_counts_per_rev <= 0, a direction other than +-1, a duty
 *         limit outside 0..UVMS_JOINT_DUTY_FULL_SCALE, a negative slew or timeout, non-finite
 *         gains, or a @p opt beta outside 0..1.
 */
bool joint_core_init(joint_core *c, const uvms_joint_calibration *cal,
                     const joint_core_options *opt);

/** A torque command (output torque, N m) from the vehicle; restarts the command timeout when
 *  taken. Taken in every state; enabling starts again from T_cmd = 0 until the next command,
 *  so a command from before a disable is never followed. */
joint_command_result joint_core_command_torque(joint_core *c, float torque_nm);

/** Enable (true) or disable the torque loop. Enabling is refused (returns false) while an error
 *  is latched or before the first sample; it starts from I = 0 and T_cmd = 0 with a fresh
 *  command timeout. Disabling always succeeds and ramps the duty to 0. */
bool joint_core_enable(joint_core *c, bool enable);

/** Clear the latched errors of @p mask (JOINT_ERR_*); with none left the module is disabled. */
void joint_core_clear_errors(joint_core *c, uint32_t mask);

/** Compare word @p index (0..7, hash bytes 4 index .. 4 index + 3) of the vehicle's parameter
 *  hash with ours; latches JOINT_ERR_PARAM_HASH on a difference. Returns whether it matched
 *  (false, with nothing latched, for an index out of range). */
bool joint_core_hash_word(joint_core *c, uint8_t index, const uint8_t bytes[4]);

/** Our parameter hash word @p index (0..7) into @p bytes; false for an index out of range. */
bool joint_core_own_hash_word(uint8_t index, uint8_t bytes[4]);

/** Account one frame for the bus-error rate: @p rejected true for a frame dropped by a check
 *  (length, CRC, content, sequence), false for an accepted one. */
void joint_core_bus_frame(joint_core *c, bool rejected);

/** One torque-loop period: the sample of this period in, the duty to write out (hardware
 *  sign: motor_direction applied; always within +-duty_limit, 0 in any state but enabled
 *  apart from the ramp to 0). */
int32_t joint_core_step(joint_core *c, const joint_board_sample *s);

#ifdef __cplusplus
}
#endif

#endif /* JOINT_CORE_H */
