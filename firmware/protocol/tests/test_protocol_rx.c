/* Receive-side validation (protocol/bus_rx.h): every drop reason, counted and never acted on;
 * every 1-, 2- and 3-bit error of a frame caught; the receiver profiles. */
#include <string.h>

#include "fw/fw_test.h"
#include "protocol/bus_e2e.h"
#include "protocol/bus_messages.h"
#include "protocol/bus_rx.h"

static fw_can_frame feedback_frame(uint8_t node, uint8_t counter)
{
    uvms_bus_msg m;
    fw_can_frame f;
    memset(&m, 0, sizeof m);
    m.kind = UVMS_MSG_JOINT_FEEDBACK;
    m.node = node;
    m.u.feedback.angle_rad = 0.7f;
    m.u.feedback.rate_rad_s = -0.05f;
    m.u.feedback.torque_nm = 3.2f;
    m.u.feedback.enabled = true;
    (void)uvms_bus_pack(FW_BUS_WORKING_ARM, &m, counter, &f);
    return f;
}

static fw_can_frame torque_frame(uint8_t node, uint8_t counter, float torque)
{
    uvms_bus_msg m;
    fw_can_frame f;
    memset(&m, 0, sizeof m);
    m.kind = UVMS_MSG_JOINT_TORQUE_CMD;
    m.node = node;
    m.u.torque_cmd.torque_nm = torque;
    (void)uvms_bus_pack(FW_BUS_WORKING_ARM, &m, counter, &f);
    return f;
}

/* A rejected frame leaves the output as it was (filled with a pattern beforehand). */
static int rejected_untouched(uvms_bus_rx *rx, fw_bus bus, const fw_can_frame *f,
                              uvms_rx_result want)
{
    uvms_bus_msg out, pattern;
    memset(&pattern, 0xA5, sizeof pattern);
    out = pattern;
    return FW_CHECK_EQ_INT(uvms_rx_accept(rx, bus, f, &out), want) &&
           FW_CHECK(memcmp(&out, &pattern, sizeof out) == 0);
}

static void test_each_reason_is_counted_and_dropped(void)
{
    uvms_bus_rx rx;
    uvms_bus_msg out;
    fw_can_frame f, g;
    uvms_rx_init_vehicle(&rx);
    f = feedback_frame(1u, 0u);
    FW_CHECK_EQ_INT(uvms_rx_accept(&rx, FW_BUS_WORKING_ARM, &f, &out), UVMS_RX_ACCEPTED);
    FW_CHECK(out.kind == UVMS_MSG_JOINT_FEEDBACK && out.node == 1u && out.counter == 0u);
    rejected_untouched(&rx, FW_BUS_COUNT, &f, UVMS_RX_BAD_ARGUMENT);
    FW_CHECK_EQ_INT(uvms_rx_accept(&rx, FW_BUS_WORKING_ARM, 0, &out), UVMS_RX_BAD_ARGUMENT);
    FW_CHECK_EQ_INT(uvms_rx_accept(&rx, FW_BUS_WORKING_ARM, &f, 0), UVMS_RX_BAD_ARGUMENT);
    FW_CHECK_EQ_INT(uvms_rx_accept(0, FW_BUS_WORKING_ARM, &f, &out), UVMS_RX_BAD_ARGUMENT);
    rejected_untouched(&rx, FW_BUS_HOST, &f, UVMS_RX_UNKNOWN_ID); /* arm id on the host link */
    g = f;
    g.id = 0x7FFu;
    rejected_untouched(&rx, FW_BUS_WORKING_ARM, &g, UVMS_RX_UNKNOWN_ID);
    g.id = 0x1031u; /* not an 11-bit id */
    rejected_untouched(&rx, FW_BUS_WORKING_ARM, &g, UVMS_RX_UNKNOWN_ID);
    g = torque_frame(1u, 0u, 1.0f); /* the vehicle's own kind of frame */
    rejected_untouched(&rx, FW_BUS_WORKING_ARM, &g, UVMS_RX_NOT_ADDRESSED);
    g = feedback_frame(1u, 1u);
    g.dlc = 7u;
    uvms_e2e_seal(&g, 1u); /* even with a CRC that matches the short frame */
    rejected_untouched(&rx, FW_BUS_WORKING_ARM, &g, UVMS_RX_BAD_LENGTH);
    g.dlc = 0u;
    rejected_untouched(&rx, FW_BUS_WORKING_ARM, &g, UVMS_RX_BAD_LENGTH);
    g = feedback_frame(1u, 1u);
    g.data[0] ^= 0x01u;
    rejected_untouched(&rx, FW_BUS_WORKING_ARM, &g, UVMS_RX_BAD_CRC);
    /* Content: sealed with a valid CRC, but the bits say something the encoder never sends. */
    g = feedback_frame(1u, 1u);
    g.data[2] = 0xFFu; /* angle raw = 0x7FFFF-ish: beyond +-pi */
    g.data[3] = 0xFFu;
    g.data[4] = (uint8_t)(g.data[4] | 0x03u);
    g.data[4] = (uint8_t)(g.data[4] & ~0x04u);
    uvms_e2e_seal(&g, 1u);
    rejected_untouched(&rx, FW_BUS_WORKING_ARM, &g, UVMS_RX_BAD_CONTENT);
    f = feedback_frame(1u, 1u);
    FW_CHECK_EQ_INT(uvms_rx_accept(&rx, FW_BUS_WORKING_ARM, &f, &out), UVMS_RX_ACCEPTED);
    rejected_untouched(&rx, FW_BUS_WORKING_ARM, &f, UVMS_RX_REPEATED);
    f = feedback_frame(1u, 9u);
    rejected_untouched(&rx, FW_BUS_WORKING_ARM, &f, UVMS_RX_OUT_OF_SEQUENCE);
    f = feedback_frame(1u, 10u); /* follows the resynchronised sender */
    FW_CHECK_EQ_INT(uvms_rx_accept(&rx, FW_BUS_WORKING_ARM, &f, &out), UVMS_RX_ACCEPTED);
    f = feedback_frame(1u, 13u); /* two lost */
    FW_CHECK_EQ_INT(uvms_rx_accept(&rx, FW_BUS_WORKING_ARM, &f, &out), UVMS_RX_ACCEPTED);
    FW_CHECK_EQ_INT(rx.counters.accepted, 4);
    FW_CHECK_EQ_INT(rx.counters.lost, 2);
    FW_CHECK_EQ_INT(rx.counters.dropped[UVMS_RX_ACCEPTED], 0);
    FW_CHECK_EQ_INT(rx.counters.dropped[UVMS_RX_BAD_ARGUMENT], 3); /* rx NULL: nothing to count */
    FW_CHECK_EQ_INT(rx.counters.dropped[UVMS_RX_UNKNOWN_ID], 3);
    FW_CHECK_EQ_INT(rx.counters.dropped[UVMS_RX_NOT_ADDRESSED], 1);
    FW_CHECK_EQ_INT(rx.counters.dropped[UVMS_RX_BAD_LENGTH], 2);
    FW_CHECK_EQ_INT(rx.counters.dropped[UVMS_RX_BAD_CRC], 1);
    FW_CHECK_EQ_INT(rx.counters.dropped[UVMS_RX_BAD_CONTENT], 1);
    FW_CHECK_EQ_INT(rx.counters.dropped[UVMS_RX_REPEATED], 1);
    FW_CHECK_EQ_INT(rx.counters.dropped[UVMS_RX_OUT_OF_SEQUENCE], 1);
}

/* Unused bits must be 0 and integers within range, even with a valid CRC. */
static void test_unused_bits_and_ranges(void)
{
    uvms_bus_rx rx;
    fw_can_frame f;
    int bit;
    uvms_rx_init_joint(&rx, FW_BUS_WORKING_ARM, 1u);
    for (bit = 12; bit < 16; ++bit) { /* JointTorqueCmd: bits 12..15 unused */
        f = torque_frame(1u, 0u, 1.0f);
        f.data[1] = (uint8_t)(f.data[1] | (1u << (bit - 8)));
        uvms_e2e_seal(&f, 0u);
        rejected_untouched(&rx, FW_BUS_WORKING_ARM, &f, UVMS_RX_BAD_CONTENT);
    }
    f = torque_frame(1u, 0u, 1.0f);
    f.data[2] = 0x21u; /* raw 20001 = 20.001 N m: beyond the DBC range */
    f.data[3] = 0x4Eu;
    uvms_e2e_seal(&f, 0u);
    rejected_untouched(&rx, FW_BUS_WORKING_ARM, &f, UVMS_RX_BAD_CONTENT);
    f.data[2] = 0x20u; /* raw 20000: the end of the range is valid */
    uvms_e2e_seal(&f, 0u);
    {
        uvms_bus_msg out;
        FW_CHECK_EQ_INT(uvms_rx_accept(&rx, FW_BUS_WORKING_ARM, &f, &out), UVMS_RX_ACCEPTED);
        FW_CHECK_NEAR(out.u.torque_cmd.torque_nm, 20.0f, 1e-6f);
    }
}

static int flipped_is_rejected(uvms_bus_rx *rx, const fw_can_frame *good, int a, int b, int c)
{
    fw_can_frame f = *good;
    uvms_bus_msg out;
    uvms_rx_result r;
    f.data[a / 8] ^= (uint8_t)(1u << (a % 8));
    if (b >= 0) {
        f.data[b / 8] ^= (uint8_t)(1u << (b % 8));
    }
    if (c >= 0) {
        f.data[c / 8] ^= (uint8_t)(1u << (c % 8));
    }
    r = uvms_rx_accept(rx, FW_BUS_WORKING_ARM, &f, &out);
    return r == UVMS_RX_BAD_CRC || r == UVMS_RX_BAD_CONTENT;
}

/* CRC-8/AUTOSAR has Hamming distance 4 at these lengths: every error of 1, 2 or 3 bits
 * anywhere in the 64 data bits (CRC and counter included) is caught before the sequence check. */
static void test_every_error_of_up_to_three_bits_is_caught(void)
{
    uvms_bus_rx rx;
    fw_can_frame good = feedback_frame(2u, 6u);
    long missed = 0, tried = 0;
    int a, b, c;
    uvms_rx_init_vehicle(&rx);
    for (a = 0; a < 64; ++a) {
        tried++;
        missed += !flipped_is_rejected(&rx, &good, a, -1, -1);
        for (b = a + 1; b < 64; ++b) {
            tried++;
            missed += !flipped_is_rejected(&rx, &good, a, b, -1);
            for (c = b + 1; c < 64; ++c) {
                tried++;
                missed += !flipped_is_rejected(&rx, &good, a, b, c);
            }
        }
    }
    FW_CHECK_EQ_INT(tried, 64 + 2016 + 41664);
    FW_CHECK_EQ_INT(missed, 0);
    FW_CHECK_EQ_INT(rx.counters.accepted, 0);
}

static void test_joint_profile(void)
{
    uvms_bus_rx rx;
    uvms_bus_msg out;
    fw_can_frame f;
    const uvms_bus_descriptor *t = uvms_bus_table();
    unsigned i;
    int bus, n = 0;
    FW_CHECK(uvms_rx_init_joint(&rx, FW_BUS_CLAMPING_ARM, 2u));
    for (bus = 0; bus < (int)FW_BUS_COUNT; ++bus) {
        for (i = 0; i < UVMS_BUS_N_MESSAGES; ++i) {
            if (rx.listen[bus][i]) {
                ++n;
                FW_CHECK((bus == FW_BUS_CLAMPING_ARM &&
                          (t[i].id == 0x012u || t[i].id == 0x022u || t[i].id == 0x042u ||
                           t[i].id == 0x052u)) ||
                         (bus == FW_BUS_SIM && t[i].id == 0x214u)); /* module 4 = C2 */
            }
        }
    }
    FW_CHECK_EQ_INT(n, 5);
    f = torque_frame(2u, 0u, 1.0f);
    FW_CHECK_EQ_INT(uvms_rx_accept(&rx, FW_BUS_CLAMPING_ARM, &f, &out), UVMS_RX_ACCEPTED);
    rejected_untouched(&rx, FW_BUS_WORKING_ARM, &f, UVMS_RX_NOT_ADDRESSED); /* other arm */
    f = torque_frame(3u, 0u, 1.0f);
    rejected_untouched(&rx, FW_BUS_CLAMPING_ARM, &f, UVMS_RX_NOT_ADDRESSED); /* other node */
    f = feedback_frame(1u, 0u);
    rejected_untouched(&rx, FW_BUS_CLAMPING_ARM, &f, UVMS_RX_NOT_ADDRESSED);
    FW_CHECK(!uvms_rx_init_joint(&rx, FW_BUS_HOST, 1u));
    FW_CHECK(!uvms_rx_init_joint(&rx, FW_BUS_WORKING_ARM, 0u));
    rejected_untouched(&rx, FW_BUS_WORKING_ARM, &f, UVMS_RX_NOT_ADDRESSED); /* takes nothing */
}

static void test_other_profiles(void)
{
    uvms_bus_rx rx;
    const uvms_bus_descriptor *t = uvms_bus_table();
    unsigned i;
    int bus, n;
    uvms_rx_init_vehicle(&rx);
    n = 0;
    for (bus = 0; bus < (int)FW_BUS_COUNT; ++bus) {
        for (i = 0; i < UVMS_BUS_N_MESSAGES; ++i) {
            n += rx.listen[bus][i];
        }
    }
    /* 3 nodes x (feedback, hash reply, heartbeat) x 2 arm buses + operator command, gains and
     * disturbance wrench + 4 Nav + period sync. */
    FW_CHECK_EQ_INT(n, 18 + 3 + 4 + 1);
    FW_CHECK(rx.listen[FW_BUS_HOST][uvms_bus_find(0x102u) - t]);
    FW_CHECK(rx.listen[FW_BUS_CLAMPING_ARM][uvms_bus_find(0x073u) - t]);
    FW_CHECK(rx.listen[FW_BUS_SIM][uvms_bus_find(0x200u) - t]);
    FW_CHECK(!rx.listen[FW_BUS_HOST][uvms_bus_find(0x180u) - t]);
    uvms_rx_init_simulator(&rx);
    n = 0;
    for (i = 0; i < UVMS_BUS_N_MESSAGES; ++i) {
        n += rx.listen[FW_BUS_SIM][i];
    }
    FW_CHECK_EQ_INT(n, 6 + 2);
    uvms_rx_init_operator(&rx);
    n = 0;
    for (i = 0; i < UVMS_BUS_N_MESSAGES; ++i) {
        n += rx.listen[FW_BUS_HOST][i];
    }
    FW_CHECK_EQ_INT(n, 5); /* VehicleStatus, Valve, Force, Moment, Disturbance */
    FW_CHECK(rx.listen[FW_BUS_HOST][uvms_bus_find(0x184u) - t]);
    uvms_rx_init_monitor(&rx);
    n = 0;
    for (bus = 0; bus < (int)FW_BUS_COUNT; ++bus) {
        for (i = 0; i < UVMS_BUS_N_MESSAGES; ++i) {
            n += rx.listen[bus][i];
        }
    }
    FW_CHECK_EQ_INT(n, 21 * 2 + 12 + 15); /* arm kinds on both arms, 12 host, 15 sim */
    uvms_rx_init(&rx);
    FW_CHECK(uvms_rx_listen(&rx, FW_BUS_HOST, UVMS_MSG_VEHICLE_STATUS, 0u));
    FW_CHECK(!uvms_rx_listen(&rx, FW_BUS_WORKING_ARM, UVMS_MSG_VEHICLE_STATUS, 0u));
    FW_CHECK(!uvms_rx_listen(&rx, FW_BUS_WORKING_ARM, UVMS_MSG_JOINT_FEEDBACK, 4u));
}

/* A sender that restarted (counter back to 0): without a resync its first frames may look
 * repeated or old; after the receiver's timeout calls uvms_rx_resync the next one is taken. */
static void test_resync_after_timeout(void)
{
    uvms_bus_rx rx;
    uvms_bus_msg out;
    fw_can_frame f;
    uvms_rx_init_joint(&rx, FW_BUS_WORKING_ARM, 1u);
    f = torque_frame(1u, 0u, 1.0f);
    FW_CHECK_EQ_INT(uvms_rx_accept(&rx, FW_BUS_WORKING_ARM, &f, &out), UVMS_RX_ACCEPTED);
    FW_CHECK(uvms_rx_resync(&rx, FW_BUS_WORKING_ARM, UVMS_MSG_JOINT_TORQUE_CMD, 1u));
    FW_CHECK_EQ_INT(uvms_rx_accept(&rx, FW_BUS_WORKING_ARM, &f, &out), UVMS_RX_ACCEPTED);
    FW_CHECK(!uvms_rx_resync(&rx, FW_BUS_HOST, UVMS_MSG_JOINT_TORQUE_CMD, 1u));
    FW_CHECK(!uvms_rx_resync(&rx, FW_BUS_WORKING_ARM, UVMS_MSG_JOINT_TORQUE_CMD, 9u));
}

static void test_result_names(void)
{
    int r;
    for (r = 0; r < (int)UVMS_RX_RESULT_COUNT; ++r) {
        FW_CHECK(strcmp(uvms_rx_result_name((uvms_rx_result)r), "unknown") != 0);
    }
    FW_CHECK(strcmp(uvms_rx_result_name(UVMS_RX_BAD_CRC), "bad_crc") == 0);
    FW_CHECK(strcmp(uvms_rx_result_name(UVMS_RX_RESULT_COUNT), "unknown") == 0);
}

static const fw_test_case k_tests[] = {
    FW_TEST(test_each_reason_is_counted_and_dropped),
    FW_TEST(test_unused_bits_and_ranges),
    FW_TEST(test_every_error_of_up_to_three_bits_is_caught),
    FW_TEST(test_joint_profile),
    FW_TEST(test_other_profiles),
    FW_TEST(test_resync_after_timeout),
    FW_TEST(test_result_names),
};

int main(void)
{
    return fw_test_main("protocol_rx", k_tests, FW_TEST_COUNT(k_tests));
}
