/**
 * @file joint_node.h
 * The joint module's side of the bus protocol (firmware/protocol, docs/protocol.md): frames of
 * its arm bus in, commands to the core (joint/joint_core.h) out, and the frames it sends.
 *
 * In: every frame goes through uvms_rx_accept() with the joint profile of this module's bus and
 * node (uvms_rx_init_joint): a frame with an unknown id, another node's id, a bad length, a
 * failed CRC or content check, or a repeated or out-of-sequence counter is counted (in
 * joint_node.rx.counters, by reason) and dropped; nothing of it reaches the core. Accepted
 * frames: JointEnable -> joint_core_enable(), JointTorqueCmd -> joint_core_command_torque(),
 * JointErrorClear -> joint_core_clear_errors(), JointHashQuery -> joint_core_hash_word() and a
 * JointHashReply with our word. Frames dropped by a check (length, CRC, content, sequence)
 * feed the core's bus-error rate (joint_core_bus_frame()); unknown and not-addressed ids do
 * not (they are other nodes' traffic).
 *
 * Out, after each torque-loop step (joint_node_transmit()): JointFeedback every outer period
 * (UVMS_JOINT_TORQUE_LOOPS_PER_OUTER periods; the torque is the period's mean of the sensed
 * torque less the seal estimate, i.e. the torque on the link; saturated is set if the duty was at its limit in any of its periods), JointHeartbeat
 * every JOINT_HEARTBEAT_PERIODS (100 ms, the DBC's cycle), hash replies as queried.
 */
#ifndef JOINT_NODE_H
#define JOINT_NODE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "fw/can_frame.h"
#include "joint/joint_core.h"
#include "protocol/bus_messages.h"
#include "protocol/bus_rx.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Heartbeat period in torque-loop periods: 100 ms (JointHeartbeat's cycle in the DBC). */
#define JOINT_HEARTBEAT_PERIODS (UVMS_JOINT_TORQUE_LOOP_HZ / 10)
/** The heartbeat goes out this many periods after a feedback frame, not with it. */
#define JOINT_HEARTBEAT_PHASE 10u
/** Hash replies held between two transmits (eight queries can arrive in one period). */
#define JOINT_NODE_REPLY_QUEUE 8u
/** Most frames joint_node_transmit() writes in one period. */
#define JOINT_NODE_MAX_TX (2u + JOINT_NODE_REPLY_QUEUE)

/** Counters of what the node did with accepted frames. */
typedef struct joint_node_counters {
    uint32_t commands;        /**< torque commands taken by the core */
    uint32_t enables;         /**< enable requests (including refused ones) */
    uint32_t enables_refused; /**< enables refused by the core (an error latched) */
    uint32_t disables;
    uint32_t clears;
    uint32_t hash_queries;
    uint32_t replies_dropped; /**< hash replies lost because the queue was full */
} joint_node_counters;

/** The node's state (caller-owned). */
typedef struct joint_node {
    fw_bus bus;      /**< FW_BUS_WORKING_ARM or FW_BUS_CLAMPING_ARM */
    uint8_t node;    /**< node id 1..3 */
    uint8_t module;  /**< module index 0..5 */
    uvms_bus_rx rx;
    uvms_bus_tx tx;
    uint32_t phase;            /**< torque-loop periods since the last feedback frame */
    float torque_sum;          /**< output torque (sensed - seal estimate) summed over the outer period */
    uint32_t torque_samples;
    bool saturated_in_period;
    bool timeout_resynced;     /**< the command's sequence reference was dropped on timeout */
    uint8_t replies[JOINT_NODE_REPLY_QUEUE];
    uint8_t n_replies;
    joint_node_counters counters;
} joint_node;

/** Set up the node of module @p module_index (its calibration's bus and node id). False when
 *  there is no such module or its calibration names no valid bus/node. */
bool joint_node_init(joint_node *n, uint8_t module_index);

/** Validate one frame received on the module's arm bus and act on it (see the file comment).
 *  Returns the validation result (UVMS_RX_ACCEPTED when it was acted on). */
uvms_rx_result joint_node_receive(joint_node *n, joint_core *c, const fw_can_frame *frame);

/** After joint_core_step() of this period: write the frames due now into @p out (room for
 *  @p max frames; JOINT_NODE_MAX_TX always suffices) and return how many. */
size_t joint_node_transmit(joint_node *n, const joint_core *c, fw_can_frame *out, size_t max);

#ifdef __cplusplus
}
#endif

#endif /* JOINT_NODE_H */
