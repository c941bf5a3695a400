/* The board loop (joint/joint_app.h) on the host board's simulated module
 * (boards/host/joint_board_host.h): frames in through the board's queue, the module on the test
 * rig, frames out; the command timeout, a hardware fault and a module index that names no
 * module, end to end. Host only (the QEMU board's loop is the processor-in-the-loop test). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fw/fw_test.h"
#include "joint/joint_app.h"
#include "joint_board_host.h"
#include "protocol/bus_rx.h"

static joint_app g_app;
static uvms_bus_tx g_vehicle;
static uvms_bus_rx g_monitor;

static void push(uvms_msg_kind kind, float torque, bool enable)
{
    uvms_bus_msg m;
    fw_can_frame f;
    memset(&m, 0, sizeof m);
    m.kind = kind;
    m.node = 1;
    m.u.torque_cmd.torque_nm = torque;
    if (kind == UVMS_MSG_JOINT_ENABLE) {
        m.u.enable.enable = enable;
    }
    FW_CHECK(UVMS_TX_SENT(uvms_bus_encode(&g_vehicle, FW_BUS_WORKING_ARM, &m, &f)));
    FW_CHECK(joint_board_host_push(&f));
}

/* Frames the module sent since the last call, by kind; the last feedback into @p fb. */
static uint32_t drain(uvms_msg_kind kind, uvms_joint_feedback *fb)
{
    fw_can_frame f;
    uvms_bus_msg m;
    uint32_t n = 0;
    while (joint_board_host_pop(&f)) {
        FW_CHECK_EQ_INT(uvms_rx_accept(&g_monitor, FW_BUS_WORKING_ARM, &f, &m), UVMS_RX_ACCEPTED);
        if (m.kind == kind) {
            ++n;
        }
        if (m.kind == UVMS_MSG_JOINT_FEEDBACK && fb != NULL) {
            *fb = m.u.feedback;
        }
    }
    return n;
}

static void start(uint8_t module)
{
    joint_board_host_reset(module);
    joint_board_host_real_time(false);
    joint_board_init();
    uvms_bus_tx_init(&g_vehicle);
    uvms_rx_init_monitor(&g_monitor);
}

static void test_module_follows_commands_and_times_out(void)
{
    uvms_joint_feedback fb;
    uint32_t k, feedbacks = 0;
    int32_t before = 0, first, second;
    start(0);
    FW_CHECK(joint_app_init(&g_app));
    joint_board_wait_tick();
    joint_app_period(&g_app);
    push(UVMS_MSG_JOINT_ENABLE, 0.0f, true);
    /* 2 N m at 500 Hz for 3 s: the rig's torque loop is slow (its motor-load mode is at
     * ~2 Hz with the back-EMF feed-forward), so the delivered torque is checked after 3 s,
     * against the true seal's residue (< 0.2 N m: a tenth of Tc and of b x rate). */
    for (k = 0; k < 30000u; ++k) {
        if (k % UVMS_JOINT_TORQUE_LOOPS_PER_OUTER == 0u) {
            push(UVMS_MSG_JOINT_TORQUE_CMD, 2.0f, false);
        }
        joint_board_wait_tick();
        joint_app_period(&g_app);
        feedbacks += drain(UVMS_MSG_JOINT_FEEDBACK, &fb);
    }
    FW_CHECK_EQ_INT(g_app.core.state, JOINT_STATE_ENABLED);
    FW_CHECK_EQ_INT(g_app.core.errors, 0);
    FW_CHECK_EQ_INT(feedbacks, 30000u / UVMS_JOINT_TORQUE_LOOPS_PER_OUTER);
    FW_CHECK(fb.enabled && !fb.fault);
    FW_CHECK_NEAR((float)joint_board_host_output_torque(), 2.0f, 0.2f);
    /* The feedback torque is the link's (sensed less the seal estimate), not the sensor's. */
    /* Measured: feedback 2.00, output 1.91, sensed 2.26 N m (the true seal is off the
     * calibration: params true_seal_scale). The feedback is the module's sensed torque less
     * its seal estimate (a period mean against this step's value: 7.5 mN m apart); with the
     * loop tracking, that is also close to the command: test_joint_node.c tells the two apart. */
    FW_CHECK_NEAR(fb.torque_nm, g_app.core.sensed_torque_nm - g_app.core.seal_estimate_nm, 0.02f);
    FW_CHECK_NEAR(fb.torque_nm, (float)joint_board_host_output_torque(), 0.15f);
    FW_CHECK(fabs(joint_board_host_sensed_torque() - joint_board_host_output_torque()) > 0.3);
    FW_CHECK_EQ_INT(joint_board_host_watchdog_kicks(), 30001);
    FW_CHECK_EQ_INT(g_app.tx_dropped, 0);
    /* The commands stop (the last one came 20 periods ago): 5 outer periods after it the
     * timeout latches, 2 periods later the duty is 0. */
    for (k = 0; k < 80u; ++k) {
        joint_board_wait_tick();
        joint_app_period(&g_app);
        before = joint_board_host_duty();
        FW_CHECK_EQ_INT(g_app.core.errors, 0);
    }
    joint_board_wait_tick();
    joint_app_period(&g_app);
    first = joint_board_host_duty();
    FW_CHECK_EQ_INT(g_app.core.errors, JOINT_ERR_COMMAND_TIMEOUT);
    joint_board_wait_tick();
    joint_app_period(&g_app);
    second = joint_board_host_duty();
    FW_CHECK(before != 0);
    FW_CHECK(abs(first) <= abs(before) / 2);
    FW_CHECK_EQ_INT(second, 0);
    for (k = 0; k < 40u; ++k) {
        joint_board_wait_tick();
        joint_app_period(&g_app);
        FW_CHECK_EQ_INT(joint_board_host_duty(), 0);
    }
    (void)drain(UVMS_MSG_JOINT_FEEDBACK, &fb);
    FW_CHECK(fb.fault && !fb.enabled);
}

static void test_hardware_fault_reaches_the_core(void)
{
    uint32_t k;
    start(2);
    FW_CHECK(joint_app_init(&g_app));
    joint_board_host_inject_faults(JOINT_HW_FAULT_DRIVER);
    for (k = 0; k < 5u; ++k) {
        joint_board_wait_tick();
        joint_app_period(&g_app);
    }
    FW_CHECK_EQ_INT(g_app.core.errors, JOINT_ERR_DRIVER);
    FW_CHECK_EQ_INT(joint_board_host_duty(), 0);
}

static void test_unknown_module_index_stays_safe_and_silent(void)
{
    uint32_t k;
    start(7);
    FW_CHECK(!joint_app_init(&g_app));
    push(UVMS_MSG_JOINT_ENABLE, 0.0f, true);
    for (k = 0; k < 2000u; ++k) {
        if (k % UVMS_JOINT_TORQUE_LOOPS_PER_OUTER == 0u) {
            push(UVMS_MSG_JOINT_TORQUE_CMD, 5.0f, false);
        }
        joint_board_wait_tick();
        joint_app_period(&g_app);
        FW_CHECK_EQ_INT(joint_board_host_duty(), 0);
    }
    FW_CHECK_EQ_INT(drain(UVMS_MSG_JOINT_FEEDBACK, NULL), 0);
    FW_CHECK_EQ_INT(g_app.rx_frames, 101);
    FW_CHECK_EQ_INT(joint_board_host_watchdog_kicks(), 2000);
}

static const fw_test_case k_tests[] = {
    FW_TEST(test_module_follows_commands_and_times_out),
    FW_TEST(test_hardware_fault_reaches_the_core),
    FW_TEST(test_unknown_module_index_stays_safe_and_silent),
};

int main(void)
{
    return fw_test_main("joint_app", k_tests, FW_TEST_COUNT(k_tests));
}
