/* Unit tests of the joint's side of the bus protocol (joint/joint_node.h): accepted frames act
 * on the core, every kind of invalid frame is counted and dropped without acting, and the
 * module's frames come out at their rates with the right content. Frames are made by a
 * "vehicle" sender of the protocol layer (uvms_bus_encode) and read back by a bus monitor. */
#include <math.h>
#include <string.h>

#include "fw/fw_test.h"
#include "joint/joint_node.h"
#include "joint_test_support.h"
#include "protocol/bus_e2e.h"
#include "protocol/uvms_bus.h"

static joint_core g_c;
static joint_node g_n;
static uvms_bus_tx g_vehicle;

/* Module 4 (C2: clamping arm, node 2): the encoder reversed, not the first entry. */
#define MODULE 4u

static joint_board_sample rest(void)
{
    return jt_sample(&g_c.cal, 0.0f, 0.0f, 0u);
}

static void start_at(float angle)
{
    joint_board_sample s;
    FW_CHECK(joint_core_init(&g_c, joint_calibration(MODULE), NULL));
    FW_CHECK(joint_node_init(&g_n, MODULE));
    uvms_bus_tx_init(&g_vehicle);
    s = jt_sample(&g_c.cal, 0.0f, angle, 0u);
    (void)joint_core_step(&g_c, &s);
}

static void start(void)
{
    start_at(0.0f);
}

static fw_can_frame torque_frame(float t)
{
    uvms_bus_msg m;
    fw_can_frame f;
    memset(&m, 0, sizeof m);
    m.kind = UVMS_MSG_JOINT_TORQUE_CMD;
    m.node = 2;
    m.u.torque_cmd.torque_nm = t;
    FW_CHECK(UVMS_TX_SENT(uvms_bus_encode(&g_vehicle, FW_BUS_CLAMPING_ARM, &m, &f)));
    return f;
}

static fw_can_frame enable_frame(bool on)
{
    uvms_bus_msg m;
    fw_can_frame f;
    memset(&m, 0, sizeof m);
    m.kind = UVMS_MSG_JOINT_ENABLE;
    m.node = 2;
    m.u.enable.enable = on;
    FW_CHECK(UVMS_TX_SENT(uvms_bus_encode(&g_vehicle, FW_BUS_CLAMPING_ARM, &m, &f)));
    return f;
}

static void test_init_per_module(void)
{
    uint8_t m;
    for (m = 0; m < UVMS_JOINT_COUNT; ++m) {
        FW_CHECK(joint_node_init(&g_n, m));
        FW_CHECK_EQ_INT(g_n.bus, m < 3u ? FW_BUS_WORKING_ARM : FW_BUS_CLAMPING_ARM);
        FW_CHECK_EQ_INT(g_n.node, 1 + m % 3u);
    }
    FW_CHECK(!joint_node_init(&g_n, UVMS_JOINT_COUNT));
}

static void test_accepted_frames_act_on_the_core(void)
{
    fw_can_frame f;
    uvms_bus_msg m;
    start();
    f = enable_frame(true);
    FW_CHECK_EQ_INT(joint_node_receive(&g_n, &g_c, &f), UVMS_RX_ACCEPTED);
    FW_CHECK_EQ_INT(g_c.state, JOINT_STATE_ENABLED);
    f = torque_frame(1.25f);
    FW_CHECK_EQ_INT(joint_node_receive(&g_n, &g_c, &f), UVMS_RX_ACCEPTED);
    FW_CHECK_NEAR(g_c.torque_cmd, 1.25f, 0.0005f);
    f = torque_frame(-20.0f); /* the DBC's end of range: taken, clipped to the capacity */
    FW_CHECK_EQ_INT(joint_node_receive(&g_n, &g_c, &f), UVMS_RX_ACCEPTED);
    FW_CHECK_NEAR(g_c.torque_cmd, -UVMS_JOINT_CAPACITY_NM, 0.0f);
    FW_CHECK(g_c.cmd_limited);
    f = enable_frame(false);
    FW_CHECK_EQ_INT(joint_node_receive(&g_n, &g_c, &f), UVMS_RX_ACCEPTED);
    FW_CHECK_EQ_INT(g_c.state, JOINT_STATE_DISABLED);
    /* A clear frame clears exactly its mask. */
    (void)joint_core_command_torque(&g_c, NAN);
    (void)joint_core_hash_word(&g_c, 0, (const uint8_t *)"abcd");
    memset(&m, 0, sizeof m);
    m.kind = UVMS_MSG_JOINT_ERROR_CLEAR;
    m.node = 2;
    m.u.error_clear.mask = UVMS_JOINT_ERR_PARAM_HASH;
    FW_CHECK(UVMS_TX_SENT(uvms_bus_encode(&g_vehicle, FW_BUS_CLAMPING_ARM, &m, &f)));
    FW_CHECK_EQ_INT(joint_node_receive(&g_n, &g_c, &f), UVMS_RX_ACCEPTED);
    FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_COMMAND_INVALID);
    f = enable_frame(true); /* refused: an error is latched */
    FW_CHECK_EQ_INT(joint_node_receive(&g_n, &g_c, &f), UVMS_RX_ACCEPTED);
    FW_CHECK_EQ_INT(g_c.state, JOINT_STATE_FAULT);
    FW_CHECK_EQ_INT(g_n.counters.enables, 2);
    FW_CHECK_EQ_INT(g_n.counters.enables_refused, 1);
    FW_CHECK_EQ_INT(g_n.counters.disables, 1);
    FW_CHECK_EQ_INT(g_n.counters.clears, 1);
    FW_CHECK_EQ_INT(g_n.counters.commands, 2);
}

/* A frame that must be dropped: the result, no effect on the core's command or state. */
static void check_dropped(const fw_can_frame *f, uvms_rx_result why, bool counts_as_error)
{
    float cmd = g_c.torque_cmd;
    joint_state st = g_c.state;
    uint32_t level = g_c.bus_error_level;
    uint32_t dropped = g_n.rx.counters.dropped[why];
    FW_CHECK_EQ_INT(joint_node_receive(&g_n, &g_c, f), why);
    FW_CHECK_NEAR(g_c.torque_cmd, cmd, 0.0f);
    FW_CHECK_EQ_INT(g_c.state, st);
    FW_CHECK_EQ_INT(g_n.rx.counters.dropped[why], dropped + 1u);
    FW_CHECK_EQ_INT(g_c.bus_error_level, counts_as_error ? level + JOINT_BUS_ERROR_WEIGHT : level);
}

static void test_invalid_frames_are_counted_and_dropped(void)
{
    fw_can_frame f, g;
    start();
    f = enable_frame(true);
    (void)joint_node_receive(&g_n, &g_c, &f);
    f = torque_frame(1.0f);
    (void)joint_node_receive(&g_n, &g_c, &f);
    /* Failed CRC: one bit of the torque flipped. */
    g = torque_frame(3.0f);
    g.data[2] ^= 0x10u;
    check_dropped(&g, UVMS_RX_BAD_CRC, true);
    /* Bad length. */
    g = torque_frame(3.0f);
    g.dlc = 3;
    g.data[3] = 0;
    check_dropped(&g, UVMS_RX_BAD_LENGTH, true);
    /* Content out of range with a valid CRC: raw torque 30000 (30 N m) > 20000. */
    g = torque_frame(3.0f);
    g.data[2] = (uint8_t)(30000 & 0xFF);
    g.data[3] = (uint8_t)(30000 >> 8);
    uvms_e2e_seal(&g, uvms_e2e_counter(&g));
    check_dropped(&g, UVMS_RX_BAD_CONTENT, true);
    /* Repeated counter: the last accepted command frame again. */
    check_dropped(&f, UVMS_RX_REPEATED, true);
    /* Out of sequence: a counter 8 ahead of the last accepted one. */
    g = torque_frame(3.0f);
    uvms_e2e_seal(&g, (uint8_t)(uvms_e2e_counter(&f) + 8u));
    check_dropped(&g, UVMS_RX_OUT_OF_SEQUENCE, true);
    /* Unknown id, another node's command, our own kind of frame: dropped, not errors. */
    g = torque_frame(3.0f);
    g.id = 0x7F0u;
    uvms_e2e_seal(&g, 0);
    check_dropped(&g, UVMS_RX_UNKNOWN_ID, false);
    {
        uvms_bus_msg m;
        memset(&m, 0, sizeof m);
        m.kind = UVMS_MSG_JOINT_TORQUE_CMD;
        m.node = 1;
        m.u.torque_cmd.torque_nm = 3.0f;
        FW_CHECK(UVMS_TX_SENT(uvms_bus_encode(&g_vehicle, FW_BUS_CLAMPING_ARM, &m, &g)));
        check_dropped(&g, UVMS_RX_NOT_ADDRESSED, false);
        m.kind = UVMS_MSG_JOINT_FEEDBACK;
        m.node = 2;
        FW_CHECK(UVMS_TX_SENT(uvms_bus_encode(&g_vehicle, FW_BUS_CLAMPING_ARM, &m, &g)));
        check_dropped(&g, UVMS_RX_NOT_ADDRESSED, false);
    }
    FW_CHECK_NEAR(g_c.torque_cmd, 1.0f, 0.0005f);
    FW_CHECK_EQ_INT(g_c.errors, 0);
    FW_CHECK_EQ_INT(g_n.counters.commands, 1);
}

static void test_bus_error_rate_latches_from_frames(void)
{
    fw_can_frame f;
    int k;
    start();
    for (k = 0; k < 15; ++k) {
        f = torque_frame(1.0f);
        f.data[1] ^= 0x40u; /* an unused bit: the CRC fails */
        (void)joint_node_receive(&g_n, &g_c, &f);
    }
    FW_CHECK_EQ_INT(g_c.errors, 0);
    f = torque_frame(1.0f);
    f.data[0] ^= 0xFFu;
    (void)joint_node_receive(&g_n, &g_c, &f);
    FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_BUS_ERRORS);
    FW_CHECK_EQ_INT(g_n.rx.counters.dropped[UVMS_RX_BAD_CRC], 16);
}

/* Run one period: step the core with @p s and collect the frames. */
static size_t period(const joint_board_sample *s, fw_can_frame *out)
{
    (void)joint_core_step(&g_c, s);
    return joint_node_transmit(&g_n, &g_c, out, JOINT_NODE_MAX_TX);
}

static void test_feedback_every_outer_period_and_heartbeat(void)
{
    fw_can_frame out[JOINT_NODE_MAX_TX], f;
    uvms_bus_rx mon;
    uvms_bus_msg m;
    joint_board_sample s;
    uint32_t k, feedbacks = 0, heartbeats = 0, last_fb = 0;
    float sum = 0.0f, mean_sent = 0.0f, angle = 0.25f, seal_max = 0.0f;
    start_at(0.25f);
    uvms_rx_init_monitor(&mon);
    f = enable_frame(true);
    (void)joint_node_receive(&g_n, &g_c, &f);
    for (k = 1; k <= 2000u; ++k) {
        size_t n, i;
        float t = 0.5f + 0.01f * (float)(k % 20u);
        if (k % 20u == 1u) {
            f = torque_frame(0.2f);
            (void)joint_node_receive(&g_n, &g_c, &f);
            sum = 0.0f;
        }
        /* The joint turns (0.2 rad/s) so that the seal estimate is not 0: the feedback
         * torque is the sensed torque less it (the link's torque), not the sensed one. */
        angle = 0.25f + 2e-5f * (float)k;
        s = jt_sample(&g_c.cal, t, angle, 0u);
        n = period(&s, out);
        sum += g_c.sensed_torque_nm - g_c.seal_estimate_nm;
        seal_max = fmaxf(seal_max, fabsf(g_c.seal_estimate_nm));
        for (i = 0; i < n; ++i) {
            FW_CHECK_EQ_INT(uvms_rx_accept(&mon, FW_BUS_CLAMPING_ARM, &out[i], &m),
                            UVMS_RX_ACCEPTED);
            FW_CHECK_EQ_INT(m.node, 2);
            if (m.kind == UVMS_MSG_JOINT_FEEDBACK) {
                ++feedbacks;
                FW_CHECK(k - last_fb == 20u);
                last_fb = k;
                mean_sent = m.u.feedback.torque_nm;
                FW_CHECK_NEAR(mean_sent, sum / 20.0f, 0.00125f + 1e-4f);
                FW_CHECK_NEAR(m.u.feedback.angle_rad, g_c.angle_rad, 0.63e-5f);
                FW_CHECK_NEAR(m.u.feedback.angle_rad, angle, 1e-4f);
                FW_CHECK(m.u.feedback.enabled);
                FW_CHECK(!m.u.feedback.fault);
            } else if (m.kind == UVMS_MSG_JOINT_HEARTBEAT) {
                ++heartbeats;
                FW_CHECK_EQ_INT(g_c.periods % 1000u, JOINT_HEARTBEAT_PHASE);
                FW_CHECK_EQ_INT(m.u.heartbeat.state, JOINT_STATE_ENABLED);
                FW_CHECK_EQ_INT(m.u.heartbeat.errors, 0);
                FW_CHECK_EQ_INT(m.u.heartbeat.uptime_ms, g_c.periods / 10u);
            } else {
                FW_CHECK(0); /* nothing else was asked for */
            }
        }
    }
    FW_CHECK_EQ_INT(feedbacks, 100);
    FW_CHECK_EQ_INT(heartbeats, 2);
    FW_CHECK(seal_max > 0.2f); /* the seal estimate is large enough to tell the two apart */
    /* A fault shows in both. */
    (void)joint_core_command_torque(&g_c, NAN);
    for (k = 0; k < 1000u; ++k) {
        size_t n, i;
        s = jt_sample(&g_c.cal, 0.0f, angle, 0u);
        n = period(&s, out);
        for (i = 0; i < n; ++i) {
            FW_CHECK_EQ_INT(uvms_rx_accept(&mon, FW_BUS_CLAMPING_ARM, &out[i], &m),
                            UVMS_RX_ACCEPTED);
            if (m.kind == UVMS_MSG_JOINT_FEEDBACK) {
                FW_CHECK(m.u.feedback.fault && !m.u.feedback.enabled);
            } else if (m.kind == UVMS_MSG_JOINT_HEARTBEAT) {
                FW_CHECK_EQ_INT(m.u.heartbeat.state, JOINT_STATE_FAULT);
                FW_CHECK_EQ_INT(m.u.heartbeat.errors, UVMS_JOINT_ERR_COMMAND_INVALID);
            }
        }
    }
}

static void test_hash_query_and_reply(void)
{
    static const uint8_t hash[32] = UVMS_JOINT_PARAMS_SHA256_BYTES;
    fw_can_frame out[JOINT_NODE_MAX_TX], f;
    uvms_bus_rx mon;
    uvms_bus_msg q, m;
    joint_board_sample s = jt_sample(joint_calibration(MODULE), 0.0f, 0.0f, 0u);
    size_t n, i;
    uint8_t w;
    start();
    uvms_rx_init_monitor(&mon);
    memset(&q, 0, sizeof q);
    q.kind = UVMS_MSG_JOINT_HASH_QUERY;
    q.node = 2;
    for (w = 0; w < 8u; ++w) {
        q.u.hash_word.index = w;
        memcpy(q.u.hash_word.bytes, &hash[4u * w], 4);
        FW_CHECK(UVMS_TX_SENT(uvms_bus_encode(&g_vehicle, FW_BUS_CLAMPING_ARM, &q, &f)));
        FW_CHECK_EQ_INT(joint_node_receive(&g_n, &g_c, &f), UVMS_RX_ACCEPTED);
    }
    n = period(&s, out);
    FW_CHECK_EQ_INT(n, 8);
    for (i = 0; i < n; ++i) {
        FW_CHECK_EQ_INT(uvms_rx_accept(&mon, FW_BUS_CLAMPING_ARM, &out[i], &m), UVMS_RX_ACCEPTED);
        FW_CHECK_EQ_INT(m.kind, UVMS_MSG_JOINT_HASH_REPLY);
        FW_CHECK_EQ_INT(m.u.hash_word.index, i);
        FW_CHECK(memcmp(m.u.hash_word.bytes, &hash[4u * i], 4) == 0);
    }
    FW_CHECK_EQ_INT(g_c.hash_words_matched, 0xFF);
    FW_CHECK_EQ_INT(g_c.errors, 0);
    /* A different word: the error latches and the reply still carries our word. */
    q.u.hash_word.index = 5;
    memset(q.u.hash_word.bytes, 0, 4);
    FW_CHECK(UVMS_TX_SENT(uvms_bus_encode(&g_vehicle, FW_BUS_CLAMPING_ARM, &q, &f)));
    (void)joint_node_receive(&g_n, &g_c, &f);
    FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_PARAM_HASH);
    n = period(&s, out);
    FW_CHECK_EQ_INT(n, 1);
    FW_CHECK_EQ_INT(uvms_rx_accept(&mon, FW_BUS_CLAMPING_ARM, &out[0], &m), UVMS_RX_ACCEPTED);
    FW_CHECK(memcmp(m.u.hash_word.bytes, &hash[20], 4) == 0);
    /* Nine queries in one period: the ninth reply does not fit and is counted. */
    for (w = 0; w < 9u; ++w) {
        q.u.hash_word.index = (uint8_t)(w % 8u);
        memcpy(q.u.hash_word.bytes, &hash[4u * (w % 8u)], 4);
        FW_CHECK(UVMS_TX_SENT(uvms_bus_encode(&g_vehicle, FW_BUS_CLAMPING_ARM, &q, &f)));
        (void)joint_node_receive(&g_n, &g_c, &f);
    }
    FW_CHECK_EQ_INT(g_n.counters.replies_dropped, 1);
    FW_CHECK_EQ_INT(period(&s, out), 8);
    /* A short output buffer takes what fits. */
    q.u.hash_word.index = 0;
    memcpy(q.u.hash_word.bytes, hash, 4);
    FW_CHECK(UVMS_TX_SENT(uvms_bus_encode(&g_vehicle, FW_BUS_CLAMPING_ARM, &q, &f)));
    (void)joint_node_receive(&g_n, &g_c, &f);
    (void)joint_core_step(&g_c, &s);
    FW_CHECK_EQ_INT(joint_node_transmit(&g_n, &g_c, out, 0), 0);
}

static void test_a_restarted_vehicle_is_followed_after_a_timeout(void)
{
    /* The vehicle stops (timeout latched), restarts with its counters at 0: after the
     * timeout the node drops the command's sequence reference, so the restarted sender's
     * first frame is accepted instead of being out of sequence. */
    fw_can_frame out[JOINT_NODE_MAX_TX], f;
    joint_board_sample s;
    uint32_t k;
    int i;
    start();
    f = enable_frame(true);
    (void)joint_node_receive(&g_n, &g_c, &f);
    for (i = 0; i < 7; ++i) { /* the command counter is now at 7 */
        f = torque_frame(0.5f);
        (void)joint_node_receive(&g_n, &g_c, &f);
    }
    for (k = 0; k < 200u; ++k) {
        s = rest();
        s.torque_adc += (int32_t)(k & 1u);
        (void)period(&s, out);
    }
    FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_COMMAND_TIMEOUT);
    uvms_bus_tx_init(&g_vehicle); /* restarted */
    f = torque_frame(0.5f);       /* counter 0: 9 behind the last accepted */
    FW_CHECK_EQ_INT(joint_node_receive(&g_n, &g_c, &f), UVMS_RX_ACCEPTED);
}

static const fw_test_case k_tests[] = {
    FW_TEST(test_init_per_module),
    FW_TEST(test_accepted_frames_act_on_the_core),
    FW_TEST(test_invalid_frames_are_counted_and_dropped),
    FW_TEST(test_bus_error_rate_latches_from_frames),
    FW_TEST(test_feedback_every_outer_period_and_heartbeat),
    FW_TEST(test_hash_query_and_reply),
    FW_TEST(test_a_restarted_vehicle_is_followed_after_a_timeout),
};

int main(void)
{
    return fw_test_main("joint_node", k_tests, FW_TEST_COUNT(k_tests));
}
