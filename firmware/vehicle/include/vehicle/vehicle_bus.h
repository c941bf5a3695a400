/**
 * @file vehicle_bus.h
 * The vehicle's side of the bus protocol (firmware/protocol, uvms_bus.dbc): frames of a period
 * -> vehicle_inputs, vehicle_outputs -> frames. Every received frame passes the protocol's
 * receive-side checks (protocol/bus_rx.h) before anything of it is used. Besides the mapping
 * it owns what the core should not know about frames:
 *
 * - the parameter-hash check of each joint module: while a module is not verified, one
 *   JointHashQuery word per period (word index cycling 0..7) carries the vehicle's
 *   UVMS_PARAMS_SHA256; the module is verified when all eight JointHashReply words equal the
 *   vehicle's, and mismatched as soon as one differs (vehicle_joint_input.hash_ok). A module
 *   whose heartbeat uptime goes back (it restarted) or that was lost (no feedback for
 *   VEHICLE_BUS_LOST_PERIODS) is checked again from scratch;
 * - a module's error state: the JointFeedback fault bit of the last feedback or any error bit
 *   of the last JointHeartbeat (vehicle_joint_input.fault);
 * - navigation: the four Nav frames of one sample (uvms_nav_collect);
 * - telemetry rates: VehicleStatus every VEHICLE_BUS_STATUS_PERIODS, VehicleValve,
 *   VehicleForce and VehicleMoment every VEHICLE_BUS_TELEMETRY_PERIODS, VehicleDisturbance
 *   (observer estimate) as often, half a telemetry period later;
 * - OperatorCommand set_source -> the core's disturbance source (op.source_received), and
 *   DisturbanceWrench (X, Y, N) -> the measured disturbance.
 *
 * The DBC carries no weights: on the bus they keep the parameter file's; the SIL interface
 * (vehicle_sil.h) sets them.
 */
#ifndef VEHICLE_BUS_H
#define VEHICLE_BUS_H

#include <stdbool.h>
#include <stdint.h>

#include "fw/can_frame.h"
#include "protocol/bus_messages.h"
#include "protocol/bus_rx.h"
#include "vehicle/vehicle_app.h"

#ifdef __cplusplus
extern "C" {
#endif

/** VehicleStatus period: 100 ms at 500 Hz (the DBC's cycle time). */
#define VEHICLE_BUS_STATUS_PERIODS 50u
/** VehicleValve / VehicleForce / VehicleMoment period: 20 ms (50 Hz, the DBC's cycle time). */
#define VEHICLE_BUS_TELEMETRY_PERIODS 10u
/** Periods without feedback after which a module's hash is checked again when it returns. */
#define VEHICLE_BUS_LOST_PERIODS 25u
/** Most frames vehicle_bus_transmit() produces in one period. */
#define VEHICLE_BUS_MAX_TX 32u

/** One frame to send and its bus. */
typedef struct vehicle_bus_frame {
    fw_bus bus;
    fw_can_frame frame;
} vehicle_bus_frame;

/** What the adapter knows of one joint module. */
typedef struct vehicle_bus_module {
    uint8_t words_ok;     /**< bit per hash word that matched since the last reset */
    bool mismatch;        /**< a word differed */
    uint8_t next_word;    /**< word index of the next query */
    bool feedback_fault;  /**< fault bit of the last feedback */
    uint16_t errors;      /**< error bits of the last heartbeat */
    uint32_t uptime_ms;   /**< uptime of the last heartbeat */
    bool have_heartbeat;
    uint16_t silent;      /**< periods since the last feedback (saturating) */
} vehicle_bus_module;

/** Adapter state (no globals: the caller owns it). */
typedef struct vehicle_bus {
    uvms_bus_rx rx;
    uvms_bus_tx tx;
    uvms_nav_collector nav;
    uint8_t hash[UVMS_HASH_BYTES];  /**< the vehicle's parameter hash (UVMS_PARAMS_SHA256) */
    vehicle_bus_module modules[VEHICLE_N_JOINTS];
    uint32_t period;
    uint32_t commands_overwritten;  /**< OperatorCommand frames replaced by a later one of the same period */
    uint32_t tx_refused;            /**< messages the protocol layer would not encode */
    uint16_t overruns;              /**< reported in VehicleStatus.period_overruns (set by the loop) */
} vehicle_bus;

/** Start-up: the vehicle's receive profile (uvms_rx_init_vehicle), counters at 0, no module
 *  verified. */
void vehicle_bus_init(vehicle_bus *b);

/** Start a period: @p in is cleared ("nothing arrived"). */
void vehicle_bus_begin(vehicle_bus *b, vehicle_inputs *in);

/** Take one received frame of @p bus into @p in (invalid frames are counted in b->rx and
 *  dropped). Returns whether it was accepted. */
bool vehicle_bus_receive(vehicle_bus *b, fw_bus bus, const fw_can_frame *frame,
                         vehicle_inputs *in);

/** After the last frame of the period: each module's fault and hash state into @p in. */
void vehicle_bus_finish(vehicle_bus *b, vehicle_inputs *in);

/**
 * The frames of this period from the core's @p out: per module its JointTorqueCmd (every
 * period), JointEnable and JointErrorClear when asked, a JointHashQuery while unverified;
 * the telemetry at its rates. Returns the number written to @p frames (at most
 * VEHICLE_BUS_MAX_TX).
 */
uint32_t vehicle_bus_transmit(vehicle_bus *b, const vehicle_outputs *out,
                              vehicle_bus_frame frames[VEHICLE_BUS_MAX_TX]);

/** VehicleStatus.faults bits (UVMS_VEHICLE_FAULT_*) of the core's VEHICLE_FAULT_* bits. */
uint16_t vehicle_bus_fault_bits(uint16_t faults);

#ifdef __cplusplus
}
#endif

#endif /* VEHICLE_BUS_H */
