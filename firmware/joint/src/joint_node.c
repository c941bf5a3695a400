/* The joint module's side of the bus protocol (joint/joint_node.h). */
#include "joint/joint_node.h"

#include <string.h>

/* The core's error bits and states are the DBC's (protocol/bus_messages.h, uvms_bus_meta.h). */
#define JOINT_NODE_SAME(a, b) typedef char joint_node_same_##a[((a) == (b)) ? 1 : -1]
JOINT_NODE_SAME(JOINT_ERR_COMMAND_TIMEOUT, UVMS_JOINT_ERR_COMMAND_TIMEOUT);
JOINT_NODE_SAME(JOINT_ERR_TORQUE_SENSOR_RANGE, UVMS_JOINT_ERR_TORQUE_SENSOR_RANGE);
JOINT_NODE_SAME(JOINT_ERR_TORQUE_SENSOR_STUCK, UVMS_JOINT_ERR_TORQUE_SENSOR_STUCK);
JOINT_NODE_SAME(JOINT_ERR_ENCODER, UVMS_JOINT_ERR_ENCODER);
JOINT_NODE_SAME(JOINT_ERR_OVER_TORQUE, UVMS_JOINT_ERR_OVER_TORQUE);
JOINT_NODE_SAME(JOINT_ERR_SATURATION, UVMS_JOINT_ERR_SATURATION);
JOINT_NODE_SAME(JOINT_ERR_BUS_ERRORS, UVMS_JOINT_ERR_BUS_ERRORS);
JOINT_NODE_SAME(JOINT_ERR_PARAM_HASH, UVMS_JOINT_ERR_PARAM_HASH);
JOINT_NODE_SAME(JOINT_ERR_DRIVER, UVMS_JOINT_ERR_DRIVER);
JOINT_NODE_SAME(JOINT_ERR_COMMAND_INVALID, UVMS_JOINT_ERR_COMMAND_INVALID);
JOINT_NODE_SAME(JOINT_STATE_INIT, UVMS_BUS_JOINT_HEARTBEAT_STATE_INIT);
JOINT_NODE_SAME(JOINT_STATE_DISABLED, UVMS_BUS_JOINT_HEARTBEAT_STATE_DISABLED);
JOINT_NODE_SAME(JOINT_STATE_ENABLED, UVMS_BUS_JOINT_HEARTBEAT_STATE_ENABLED);
JOINT_NODE_SAME(JOINT_STATE_FAULT, UVMS_BUS_JOINT_HEARTBEAT_STATE_FAULT);

bool joint_node_init(joint_node *n, uint8_t module_index)
{
    const uvms_joint_calibration *cal = joint_calibration(module_index);
    memset(n, 0, sizeof *n);
    if (cal == NULL || cal->node_id < 1 || cal->node_id > (int32_t)UVMS_BUS_NODES_PER_ARM ||
        (cal->bus != UVMS_JOINT_BUS_WORKING && cal->bus != UVMS_JOINT_BUS_CLAMPING)) {
        return false;
    }
    n->bus = cal->bus == UVMS_JOINT_BUS_WORKING ? FW_BUS_WORKING_ARM : FW_BUS_CLAMPING_ARM;
    n->node = (uint8_t)cal->node_id;
    n->module = module_index;
    if (uvms_bus_module_index(n->bus, n->node) != module_index ||
        !uvms_rx_init_joint(&n->rx, n->bus, n->node)) {
        return false;
    }
    uvms_bus_tx_init(&n->tx);
    return true;
}

static bool rejected_by_a_check(uvms_rx_result r)
{
    return r == UVMS_RX_BAD_LENGTH || r == UVMS_RX_BAD_CRC || r == UVMS_RX_BAD_CONTENT ||
           r == UVMS_RX_REPEATED || r == UVMS_RX_OUT_OF_SEQUENCE;
}

uvms_rx_result joint_node_receive(joint_node *n, joint_core *c, const fw_can_frame *frame)
{
    uvms_bus_msg m;
    uvms_rx_result r = uvms_rx_accept(&n->rx, n->bus, frame, &m);
    if (r != UVMS_RX_ACCEPTED) {
        if (rejected_by_a_check(r)) {
            joint_core_bus_frame(c, true);
        }
        return r;
    }
    joint_core_bus_frame(c, false);
    switch (m.kind) {
    case UVMS_MSG_JOINT_TORQUE_CMD:
        if (joint_core_command_torque(c, m.u.torque_cmd.torque_nm) != JOINT_COMMAND_REJECTED) {
            ++n->counters.commands;
        }
        break;
    case UVMS_MSG_JOINT_ENABLE:
        if (m.u.enable.enable) {
            ++n->counters.enables;
            if (!joint_core_enable(c, true)) {
                ++n->counters.enables_refused;
            }
        } else {
            ++n->counters.disables;
            (void)joint_core_enable(c, false);
        }
        break;
    case UVMS_MSG_JOINT_ERROR_CLEAR:
        ++n->counters.clears;
        joint_core_clear_errors(c, m.u.error_clear.mask);
        break;
    case UVMS_MSG_JOINT_HASH_QUERY:
        ++n->counters.hash_queries;
        (void)joint_core_hash_word(c, m.u.hash_word.index, m.u.hash_word.bytes);
        if (n->n_replies < JOINT_NODE_REPLY_QUEUE) {
            n->replies[n->n_replies++] = m.u.hash_word.index;
        } else {
            ++n->counters.replies_dropped;
        }
        break;
    default:
        /* The joint profile takes nothing else on the arm bus (the simulator's sample travels
         * on FW_BUS_SIM and is the board's). */
        break;
    }
    return r;
}

static bool push(joint_node *n, const uvms_bus_msg *m, fw_can_frame *out, size_t max,
                 size_t *count)
{
    if (*count >= max) {
        return false;
    }
    if (!UVMS_TX_SENT(uvms_bus_encode(&n->tx, n->bus, m, &out[*count]))) {
        return false;
    }
    ++*count;
    return true;
}

size_t joint_node_transmit(joint_node *n, const joint_core *c, fw_can_frame *out, size_t max)
{
    size_t count = 0;
    uvms_bus_msg m;
    uint8_t i;
    /* After a command timeout the vehicle may restart its counter: follow it from its next
     * frame (docs/protocol.md, receive rule 7). */
    if ((c->errors & JOINT_ERR_COMMAND_TIMEOUT) != 0u) {
        if (!n->timeout_resynced) {
            (void)uvms_rx_resync(&n->rx, n->bus, UVMS_MSG_JOINT_TORQUE_CMD, n->node);
            n->timeout_resynced = true;
        }
    } else {
        n->timeout_resynced = false;
    }
    /* The sensor sits before the seal: the link gets the sensed torque less the seal's, so
     * the module reports its own seal estimate's residue (what the vehicle's disturbance
     * observer needs: firmware/README.md, "Disturbance observer"). */
    n->torque_sum += c->sensed_torque_nm - c->seal_estimate_nm;
    ++n->torque_samples;
    n->saturated_in_period = n->saturated_in_period || c->saturated;
    memset(&m, 0, sizeof m);
    m.node = n->node;
    if (++n->phase >= (uint32_t)UVMS_JOINT_TORQUE_LOOPS_PER_OUTER) {
        m.kind = UVMS_MSG_JOINT_FEEDBACK;
        m.u.feedback.angle_rad = c->angle_rad;
        m.u.feedback.rate_rad_s = c->velocity_rad_s;
        m.u.feedback.torque_nm = n->torque_sum / (float)n->torque_samples;
        m.u.feedback.enabled = c->state == JOINT_STATE_ENABLED;
        m.u.feedback.fault = c->errors != 0u;
        m.u.feedback.saturated = n->saturated_in_period;
        m.u.feedback.limited = c->cmd_limited;
        (void)push(n, &m, out, max, &count);
        n->phase = 0u;
        n->torque_sum = 0.0f;
        n->torque_samples = 0u;
        n->saturated_in_period = false;
    }
    if (c->periods % (uint32_t)JOINT_HEARTBEAT_PERIODS == JOINT_HEARTBEAT_PHASE) {
        memset(&m.u, 0, sizeof m.u);
        m.kind = UVMS_MSG_JOINT_HEARTBEAT;
        m.u.heartbeat.state = (uint8_t)c->state;
        m.u.heartbeat.errors = (uint16_t)(c->errors & 0xFFFFu);
        m.u.heartbeat.uptime_ms = c->periods / (uint32_t)(UVMS_JOINT_TORQUE_LOOP_HZ / 1000);
        (void)push(n, &m, out, max, &count);
    }
    for (i = 0; i < n->n_replies; ++i) {
        memset(&m.u, 0, sizeof m.u);
        m.kind = UVMS_MSG_JOINT_HASH_REPLY;
        m.u.hash_word.index = n->replies[i];
        if (joint_core_own_hash_word(n->replies[i], m.u.hash_word.bytes)) {
            (void)push(n, &m, out, max, &count);
        }
    }
    n->n_replies = 0u;
    return count;
}
