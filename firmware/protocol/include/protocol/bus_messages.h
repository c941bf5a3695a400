/**
 * @file bus_messages.h
 * The messages of uvms_bus.dbc in physical units, and how they become frames. The bit layout
 * is cantools' generated code (generated_c/protocol/uvms_bus.{h,c}, raw integers only); this
 * layer scales in float (no double anywhere, so it runs on the Cortex-M4F's FPU), adds the
 * sequence counter and CRC (protocol/bus_e2e.h) and knows which bus each message travels on.
 * Receiving is protocol/bus_rx.h: a frame is decoded only after every check has passed.
 *
 * Encoding rules: a float signal outside its DBC range is clamped to it (UVMS_TX_CLAMPED, the
 * frame is produced); a non-finite float produces no frame (UVMS_TX_NONFINITE); an integer
 * signal (enumeration, index, count, pulse width) outside its range, an unknown kind or node,
 * or a bus the message does not travel on produces no frame (UVMS_TX_INVALID). Floats are
 * rounded to the nearest LSB (half away from zero), so decode(encode(x)) is within half an LSB.
 */
#ifndef PROTOCOL_BUS_MESSAGES_H
#define PROTOCOL_BUS_MESSAGES_H

#include <stdbool.h>
#include <stdint.h>

#include "fw/can_frame.h"
#include "protocol/uvms_bus_meta.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Joint modules per arm bus (node ids 1..3). */
#define UVMS_BUS_NODES_PER_ARM 3u
/** Joint modules in all (module index 0..5 = W1 W2 W3 C1 C2 C3). */
#define UVMS_BUS_N_MODULES 6u
/** Thrusters (ESC and tilt servo each). */
#define UVMS_BUS_N_THRUSTERS 4u
/** Bytes of the parameter hash (sha256) and its 4-byte words. */
#define UVMS_HASH_BYTES 32u
#define UVMS_HASH_WORDS 8u

/* JointHeartbeat.errors bits (the DBC comment of the signal names the same bits). */
#define UVMS_JOINT_ERR_COMMAND_TIMEOUT (1u << 0)
#define UVMS_JOINT_ERR_TORQUE_SENSOR_RANGE (1u << 1)
#define UVMS_JOINT_ERR_TORQUE_SENSOR_STUCK (1u << 2)
#define UVMS_JOINT_ERR_ENCODER (1u << 3)
#define UVMS_JOINT_ERR_OVER_TORQUE (1u << 4)
#define UVMS_JOINT_ERR_SATURATION (1u << 5)
#define UVMS_JOINT_ERR_BUS_ERRORS (1u << 6)
#define UVMS_JOINT_ERR_PARAM_HASH (1u << 7)
#define UVMS_JOINT_ERR_DRIVER (1u << 8)
#define UVMS_JOINT_ERR_COMMAND_INVALID (1u << 9)
#define UVMS_JOINT_ERR_WATCHDOG_RESET (1u << 10)

/* VehicleStatus.faults bits (the DBC comment of the signal names the same bits). */
#define UVMS_VEHICLE_FAULT_JOINT_TIMEOUT (1u << 0)
#define UVMS_VEHICLE_FAULT_JOINT_ERROR (1u << 1)
#define UVMS_VEHICLE_FAULT_JOINT_HASH (1u << 2)
#define UVMS_VEHICLE_FAULT_KERNEL (1u << 3)
#define UVMS_VEHICLE_FAULT_NAV_TIMEOUT (1u << 4)
#define UVMS_VEHICLE_FAULT_STOP (1u << 5)
#define UVMS_VEHICLE_FAULT_THRUST_SATURATED (1u << 6)
#define UVMS_VEHICLE_FAULT_OVERRUN (1u << 7)

/** JointEnable: enable (true) or disable the torque loop. */
typedef struct uvms_joint_enable {
    bool enable;
} uvms_joint_enable;

/** JointTorqueCmd: output torque set point. */
typedef struct uvms_joint_torque_cmd {
    float torque_nm; /**< -20..20 N m, LSB 1 mN m */
} uvms_joint_torque_cmd;

/** JointFeedback: output-side state of a module. */
typedef struct uvms_joint_feedback {
    float angle_rad;   /**< -pi..pi, LSB 1.25e-5 rad */
    float rate_rad_s;  /**< -3.2768..3.2766 rad/s, LSB 2e-4 rad/s */
    float torque_nm;   /**< -20.48..20.4775 N m, LSB 2.5 mN m */
    bool enabled;      /**< torque loop enabled */
    bool fault;        /**< an error bit is latched */
    bool saturated;    /**< duty at its limit in this period */
    bool limited;      /**< last command clipped to the capacity */
} uvms_joint_feedback;

/** JointErrorClear: error bits to clear. */
typedef struct uvms_joint_error_clear {
    uint16_t mask; /**< UVMS_JOINT_ERR_* bits, 0xFFFF all */
} uvms_joint_error_clear;

/** JointHashQuery and JointHashReply: one 4-byte word of a parameter hash. */
typedef struct uvms_hash_word {
    uint8_t index;    /**< 0..7: hash bytes 4*index .. 4*index+3 */
    uint8_t bytes[4]; /**< those bytes in order */
} uvms_hash_word;

/** JointHeartbeat: state, latched errors, uptime. */
typedef struct uvms_joint_heartbeat {
    uint8_t state;      /**< UVMS_BUS_JOINT_HEARTBEAT_STATE_* (0..3) */
    uint16_t errors;    /**< UVMS_JOINT_ERR_* bits (bits 11..15 must be 0) */
    uint32_t uptime_ms; /**< ms since start-up */
} uvms_joint_heartbeat;

/** OperatorCommand: a state-machine request. */
typedef struct uvms_operator_command {
    uint8_t command; /**< UVMS_BUS_OPERATOR_COMMAND_COMMAND_* (1..7) */
    uint8_t mode;    /**< UVMS_BUS_OPERATOR_COMMAND_MODE_* (0..2) = UVMS_MODE_* */
    uint8_t source;  /**< UVMS_BUS_OPERATOR_COMMAND_SOURCE_* (0..2), used by set_source */
} uvms_operator_command;

/** OperatorGains: PD gains of one independent joint. */
typedef struct uvms_operator_gains {
    uint8_t joint; /**< 0..2: W1..W3 */
    float kp;      /**< 0..6553.5 N m/rad, LSB 0.1 */
    float kd;      /**< 0..655.35 N m s/rad, LSB 0.01 */
} uvms_operator_gains;

/** Three components: NavPosition (x y z, m), NavAttitude (phi theta psi, rad),
 *  NavLinearVelocity (u v w, m/s), NavAngularVelocity (p q r, rad/s), VehicleForce
 *  (fx fy fz, N), VehicleMoment (mx my mz, N m), DisturbanceWrench (fx fy in N, mz in N m). */
typedef struct uvms_vec3 {
    float v[3];
} uvms_vec3;

/** VehicleStatus. */
typedef struct uvms_vehicle_status {
    uint8_t state;            /**< UVMS_BUS_VEHICLE_STATUS_STATE_* (0..4) */
    uint8_t mode;             /**< UVMS_MODE_* (0..2) */
    uint16_t faults;          /**< UVMS_VEHICLE_FAULT_* bits (bits 8..15 must be 0) */
    uint8_t joints_ok;        /**< bit per module W1..C3 (0..63) */
    uint8_t kernel_status;    /**< UVMS_OK .. UVMS_ERR_NONFINITE_OUT (0..5) */
    uint16_t period_overruns; /**< saturating count */
} uvms_vehicle_status;

/** VehicleValve: valve task telemetry. */
typedef struct uvms_vehicle_valve {
    float angle_rad;         /**< LSB 1e-4 rad */
    float angle_desired_rad; /**< LSB 1e-4 rad */
    float rate_rad_s;        /**< LSB 1e-4 rad/s */
} uvms_vehicle_valve;

/** VehicleDisturbance: the disturbance observer's estimate. */
typedef struct uvms_vehicle_disturbance {
    uint8_t source;    /**< compensation source in use (0..2) */
    float fx_hat;      /**< N, LSB 0.01 */
    float fy_hat;      /**< N, LSB 0.01 */
    float unexplained; /**< max |r_unexplained|, N m, LSB 0.001, 0..65.535 */
} uvms_vehicle_disturbance;

/** PeriodSync: start of a control period in a lock-step run. */
typedef struct uvms_period_sync {
    uint32_t period;
} uvms_period_sync;

/** JointSimSample: a module's sensors for one torque-loop period (joint_board_sample). */
typedef struct uvms_joint_sim_sample {
    uint16_t torque_adc;    /**< 0..4095 */
    uint8_t hw_faults;      /**< JOINT_HW_FAULT_* bits (0..7) */
    uint32_t encoder_count; /**< free running, modulo 2^32 */
} uvms_joint_sim_sample;

/** JointSimDuty: the duty a module applied. */
typedef struct uvms_joint_sim_duty {
    int16_t duty; /**< -4096..4096 */
} uvms_joint_sim_duty;

/** VehicleThrusterEsc / VehicleThrusterServo: four pulse widths. */
typedef struct uvms_thruster_pulses {
    uint16_t pulse_us[UVMS_BUS_N_THRUSTERS]; /**< 1100..1900 us, 1500 neutral */
} uvms_thruster_pulses;

/** A message of any kind. */
typedef struct uvms_bus_msg {
    uvms_msg_kind kind;
    uint8_t node;    /**< per-node kinds: arm node id 1..3, or module 0..5 for JointSim*; else 0 */
    uint8_t counter; /**< sequence counter of a received frame (encoding takes its own) */
    union {
        uvms_joint_enable enable;
        uvms_joint_torque_cmd torque_cmd;
        uvms_joint_feedback feedback;
        uvms_joint_error_clear error_clear;
        uvms_hash_word hash_word; /**< JointHashQuery and JointHashReply */
        uvms_joint_heartbeat heartbeat;
        uvms_operator_command operator_command;
        uvms_operator_gains gains;
        uvms_vec3 vec3; /**< Nav*, VehicleForce, VehicleMoment, DisturbanceWrench */
        uvms_vehicle_status vehicle_status;
        uvms_vehicle_valve valve;
        uvms_vehicle_disturbance disturbance;
        uvms_period_sync period_sync;
        uvms_joint_sim_sample sim_sample;
        uvms_joint_sim_duty sim_duty;
        uvms_thruster_pulses pulses; /**< VehicleThrusterEsc and VehicleThrusterServo */
    } u;
} uvms_bus_msg;

/** Result of encoding. */
typedef enum uvms_tx_status {
    UVMS_TX_OK = 0,        /**< frame produced */
    UVMS_TX_CLAMPED = 1,   /**< frame produced, a float signal was clamped to its range */
    UVMS_TX_NONFINITE = 2, /**< no frame: a float signal is NaN or infinite */
    UVMS_TX_INVALID = 3    /**< no frame: kind, node, bus or an integer signal invalid */
} uvms_tx_status;

/** Whether @p s produced a frame. */
#define UVMS_TX_SENT(s) ((s) == UVMS_TX_OK || (s) == UVMS_TX_CLAMPED)

/** The message table of the DBC (UVMS_BUS_N_MESSAGES rows, sorted by id). */
const uvms_bus_descriptor *uvms_bus_table(void);

/** The descriptor of frame id @p id, or NULL when the DBC has none. */
const uvms_bus_descriptor *uvms_bus_find(uint32_t id);

/** The descriptor of @p kind for @p node (ignored by kinds that are not per node), or NULL
 *  when the kind has no message for that node. */
const uvms_bus_descriptor *uvms_bus_lookup(uvms_msg_kind kind, uint8_t node);

/** Whether bus @p bus carries messages of class @p bus_class (UVMS_BUS_CLASS_*): the arm class
 *  travels on FW_BUS_WORKING_ARM and FW_BUS_CLAMPING_ARM, host on FW_BUS_HOST, sim on FW_BUS_SIM. */
bool uvms_bus_carries(fw_bus bus, uint8_t bus_class);

/** Module index (0..5, W1..C3) of arm node @p node (1..3) on arm bus @p arm; 0xFF if invalid. */
uint8_t uvms_bus_module_index(fw_bus arm, uint8_t node);

/**
 * Encode @p msg as a frame of @p bus with sequence counter @p counter (mod 16) and its CRC.
 * On UVMS_TX_NONFINITE or UVMS_TX_INVALID @p out is zeroed (id 0, dlc 0) and must not be sent.
 */
uvms_tx_status uvms_bus_pack(fw_bus bus, const uvms_bus_msg *msg, uint8_t counter,
                             fw_can_frame *out);

/** Sequence counters of a sender, one per (bus, message). Zero-initialise with uvms_bus_tx_init. */
typedef struct uvms_bus_tx {
    uint8_t next[FW_BUS_COUNT][UVMS_BUS_N_MESSAGES];
} uvms_bus_tx;

/** Start every counter at 0. */
void uvms_bus_tx_init(uvms_bus_tx *tx);

/** uvms_bus_pack() with the sender's next counter for (bus, message); the counter advances
 *  only when a frame is produced. */
uvms_tx_status uvms_bus_encode(uvms_bus_tx *tx, fw_bus bus, const uvms_bus_msg *msg,
                               fw_can_frame *out);

/** Collects the four Nav frames of one navigation sample (same counter value). */
typedef struct uvms_nav_collector {
    float eta[6];        /**< last complete sample: x y z phi theta psi */
    float nu[6];         /**< last complete sample: u v w p q r */
    float pending[12];   /**< parts of the sample being collected */
    uint8_t have;        /**< bits of the parts collected (position, attitude, linear, angular) */
    uint8_t counter;     /**< counter of the sample being collected */
    uint32_t samples;    /**< complete samples so far */
} uvms_nav_collector;

/** Start collecting (no sample yet). */
void uvms_nav_init(uvms_nav_collector *c);

/**
 * Take an accepted message. Returns true when it completes a sample: all four Nav parts with
 * one counter value; eta and nu then hold it. A part with another counter starts a new sample
 * (the parts of the old one are dropped). Messages of other kinds are ignored (false).
 */
bool uvms_nav_collect(uvms_nav_collector *c, const uvms_bus_msg *m);

/** Parse a 64-digit hex sha256 (UVMS_PARAMS_SHA256) into bytes; false when malformed. */
bool uvms_hash_from_hex(const char *hex, uint8_t out[UVMS_HASH_BYTES]);

/** Word @p index (0..7) of @p hash; false for an index out of range. */
bool uvms_hash_word_of(const uint8_t hash[UVMS_HASH_BYTES], uint8_t index, uvms_hash_word *w);

/** Whether @p w equals the same word of @p hash (false for an index out of range). */
bool uvms_hash_word_matches(const uint8_t hash[UVMS_HASH_BYTES], const uvms_hash_word *w);

#ifdef __cplusplus
}
#endif

#endif /* PROTOCOL_BUS_MESSAGES_H */
