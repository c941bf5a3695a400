/* Unit tests of the bus adapter (vehicle_bus.h): frames made by the protocol layer as the joint
 * modules and the operator station would send them, the vehicle's frames decoded by a bus
 * monitor (protocol/bus_rx.h). */
#include <math.h>
#include <string.h>

#include "fw/fw_test.h"
#include "protocol/uvms_bus.h"
#include "uvms_model.h"
#include "vehicle/vehicle_bus.h"

/* The senders around the vehicle: each joint module and the host station have their own
 * sequence counters. */
static uvms_bus_tx g_module_tx[VEHICLE_N_JOINTS];
static uvms_bus_tx g_host_tx;
static vehicle_bus g_bus;
static vehicle_inputs g_in;
static uint8_t g_hash[UVMS_HASH_BYTES];

static fw_bus arm_of(int m)
{
    return m < 3 ? FW_BUS_WORKING_ARM : FW_BUS_CLAMPING_ARM;
}

static void reset(void)
{
    int m;
    for (m = 0; m < VEHICLE_N_JOINTS; ++m) {
        uvms_bus_tx_init(&g_module_tx[m]);
    }
    uvms_bus_tx_init(&g_host_tx);
    vehicle_bus_init(&g_bus);
    (void)uvms_hash_from_hex(UVMS_PARAMS_SHA256, g_hash);
}

/* Module @p m sends @p msg (node filled in); the vehicle takes it. */
static bool from_module(int m, uvms_bus_msg *msg)
{
    fw_can_frame f;
    msg->node = (uint8_t)(m % 3 + 1);
    if (!UVMS_TX_SENT(uvms_bus_encode(&g_module_tx[m], arm_of(m), msg, &f))) {
        return false;
    }
    return vehicle_bus_receive(&g_bus, arm_of(m), &f, &g_in);
}

static bool from_host(uvms_bus_msg *msg)
{
    fw_can_frame f;
    if (!UVMS_TX_SENT(uvms_bus_encode(&g_host_tx, FW_BUS_HOST, msg, &f))) {
        return false;
    }
    return vehicle_bus_receive(&g_bus, FW_BUS_HOST, &f, &g_in);
}

static void feedback(int m, float angle, bool fault)
{
    uvms_bus_msg msg;
    memset(&msg, 0, sizeof msg);
    msg.kind = UVMS_MSG_JOINT_FEEDBACK;
    msg.u.feedback.angle_rad = angle;
    msg.u.feedback.rate_rad_s = 0.01f * (float)m;
    msg.u.feedback.torque_nm = -0.5f;
    msg.u.feedback.fault = fault;
    FW_CHECK(from_module(m, &msg));
}

static void heartbeat(int m, uint16_t errors, uint32_t uptime_ms)
{
    uvms_bus_msg msg;
    memset(&msg, 0, sizeof msg);
    msg.kind = UVMS_MSG_JOINT_HEARTBEAT;
    msg.u.heartbeat.state = 2u;
    msg.u.heartbeat.errors = errors;
    msg.u.heartbeat.uptime_ms = uptime_ms;
    FW_CHECK(from_module(m, &msg));
}

/* Module @p m answers a hash query for word @p index with its own hash: the vehicle's, or the
 * vehicle's with one bit flipped when @p other. */
static void hash_reply(int m, uint8_t index, bool other)
{
    uvms_bus_msg msg;
    memset(&msg, 0, sizeof msg);
    msg.kind = UVMS_MSG_JOINT_HASH_REPLY;
    (void)uvms_hash_word_of(g_hash, index, &msg.u.hash_word);
    if (other) {
        msg.u.hash_word.bytes[2] ^= 0x10u;
    }
    FW_CHECK(from_module(m, &msg));
}

/* Decoded frames of one vehicle_bus_transmit(). */
typedef struct decoded {
    uvms_bus_msg msg[VEHICLE_BUS_MAX_TX];
    fw_bus bus[VEHICLE_BUS_MAX_TX];
    uint32_t n;
} decoded;

static void transmit(const vehicle_outputs *out, decoded *d)
{
    vehicle_bus_frame frames[VEHICLE_BUS_MAX_TX];
    uvms_bus_rx monitor;
    uint32_t i, n;
    uvms_rx_init_monitor(&monitor);
    n = vehicle_bus_transmit(&g_bus, out, frames);
    d->n = 0;
    for (i = 0; i < n; ++i) {
        if (FW_CHECK_EQ_INT(uvms_rx_accept(&monitor, frames[i].bus, &frames[i].frame,
                                           &d->msg[d->n]),
                            UVMS_RX_ACCEPTED)) {
            d->bus[d->n++] = frames[i].bus;
        }
    }
}

static int count_kind(const decoded *d, uvms_msg_kind kind)
{
    uint32_t i;
    int c = 0;
    for (i = 0; i < d->n; ++i) {
        c += d->msg[i].kind == kind;
    }
    return c;
}

/* ------------------------------------------------------------------ receive */

static void test_feedback_and_navigation_become_inputs(void)
{
    uvms_bus_msg msg;
    int m;
    reset();
    vehicle_bus_begin(&g_bus, &g_in);
    for (m = 0; m < VEHICLE_N_JOINTS; ++m) {
        feedback(m, 0.1f * (float)(m + 1), false);
    }
    memset(&msg, 0, sizeof msg);
    msg.kind = UVMS_MSG_NAV_POSITION;
    msg.u.vec3.v[0] = -1.25f;
    msg.u.vec3.v[1] = 0.5f;
    msg.u.vec3.v[2] = 0.2f;
    FW_CHECK(from_host(&msg));
    FW_CHECK(!g_in.nav.received); /* a sample needs all four parts */
    msg.kind = UVMS_MSG_NAV_ATTITUDE;
    msg.u.vec3.v[2] = 0.3f;
    FW_CHECK(from_host(&msg));
    msg.kind = UVMS_MSG_NAV_LINEAR_VELOCITY;
    msg.u.vec3.v[0] = 0.01f;
    FW_CHECK(from_host(&msg));
    msg.kind = UVMS_MSG_NAV_ANGULAR_VELOCITY;
    FW_CHECK(from_host(&msg));
    vehicle_bus_finish(&g_bus, &g_in);
    for (m = 0; m < VEHICLE_N_JOINTS; ++m) {
        FW_CHECK(g_in.joints[m].received);
        /* within half an LSB of the DBC (angle 1.25e-5 rad, rate 2e-4 rad/s) */
        FW_CHECK_NEAR(g_in.joints[m].angle_rad, 0.1f * (float)(m + 1), 6.3e-6f);
        FW_CHECK_NEAR(g_in.joints[m].rate_rad_s, 0.01f * (float)m, 1e-4f);
        FW_CHECK(!g_in.joints[m].fault);
        FW_CHECK(!g_in.joints[m].hash_ok); /* not verified yet */
    }
    FW_CHECK(g_in.nav.received);
    FW_CHECK_NEAR(g_in.nav.eta[0], -1.25f, 2.5e-4f);
    FW_CHECK_NEAR(g_in.nav.eta[5], 0.3f, 2.5e-5f);
    FW_CHECK_NEAR(g_in.nav.nu[0], 0.01f, 5e-5f);
    /* The next period starts with nothing received. */
    vehicle_bus_begin(&g_bus, &g_in);
    FW_CHECK(!g_in.joints[0].received && !g_in.nav.received);
}

static void test_operator_messages_become_requests(void)
{
    uvms_bus_msg msg;
    reset();
    vehicle_bus_begin(&g_bus, &g_in);
    memset(&msg, 0, sizeof msg);
    msg.kind = UVMS_MSG_OPERATOR_COMMAND;
    msg.u.operator_command.command = UVMS_BUS_OPERATOR_COMMAND_COMMAND_SET_MODE;
    msg.u.operator_command.mode = UVMS_MODE_NON_COOPERATIVE;
    FW_CHECK(from_host(&msg));
    msg.kind = UVMS_MSG_OPERATOR_GAINS;
    msg.u.gains.joint = 2u;
    msg.u.gains.kp = 250.0f;
    msg.u.gains.kd = 12.5f;
    FW_CHECK(from_host(&msg));
    FW_CHECK_EQ_INT(g_in.op.command, VEHICLE_CMD_SET_MODE);
    FW_CHECK_EQ_INT(g_in.op.mode, UVMS_MODE_NON_COOPERATIVE);
    FW_CHECK(g_in.op.gains_received[2] && !g_in.op.gains_received[0]);
    FW_CHECK_NEAR(g_in.op.kp[2], 250.0f, 0.05f);
    FW_CHECK_NEAR(g_in.op.kd[2], 12.5f, 0.005f);
    /* Two commands in one period: the later one counts, and the overwrite is counted. */
    msg.kind = UVMS_MSG_OPERATOR_COMMAND;
    msg.u.operator_command.command = UVMS_BUS_OPERATOR_COMMAND_COMMAND_STOP;
    FW_CHECK(from_host(&msg));
    FW_CHECK_EQ_INT(g_in.op.command, VEHICLE_CMD_STOP);
    FW_CHECK_EQ_INT(g_bus.commands_overwritten, 1);
}

/* A corrupted frame is dropped whole: nothing of it reaches the inputs. */
static void test_corrupted_frames_are_dropped(void)
{
    uvms_bus_msg msg;
    fw_can_frame f;
    reset();
    vehicle_bus_begin(&g_bus, &g_in);
    memset(&msg, 0, sizeof msg);
    msg.kind = UVMS_MSG_JOINT_FEEDBACK;
    msg.node = 2u;
    msg.u.feedback.angle_rad = 1.0f;
    FW_CHECK(UVMS_TX_SENT(uvms_bus_encode(&g_module_tx[1], FW_BUS_WORKING_ARM, &msg, &f)));
    f.data[3] ^= 0x04u;
    FW_CHECK(!vehicle_bus_receive(&g_bus, FW_BUS_WORKING_ARM, &f, &g_in));
    FW_CHECK(!g_in.joints[1].received && g_in.joints[1].angle_rad == 0.0f);
    FW_CHECK_EQ_INT(g_bus.rx.counters.dropped[UVMS_RX_BAD_CRC], 1);
    /* Feedback of node 2 on the clamping arm is C2, not W2. */
    msg.u.feedback.angle_rad = 0.5f;
    FW_CHECK(UVMS_TX_SENT(uvms_bus_encode(&g_module_tx[4], FW_BUS_CLAMPING_ARM, &msg, &f)));
    FW_CHECK(vehicle_bus_receive(&g_bus, FW_BUS_CLAMPING_ARM, &f, &g_in));
    FW_CHECK(g_in.joints[4].received && !g_in.joints[1].received);
}

static void test_fault_from_feedback_bit_or_heartbeat(void)
{
    reset();
    vehicle_bus_begin(&g_bus, &g_in);
    feedback(0, 0.0f, true);
    heartbeat(4, UVMS_JOINT_ERR_ENCODER, 1000u);
    heartbeat(5, 0u, 1000u);
    vehicle_bus_finish(&g_bus, &g_in);
    FW_CHECK(g_in.joints[0].fault && g_in.joints[4].fault);
    FW_CHECK(!g_in.joints[5].fault && !g_in.joints[1].fault);
    /* The fault holds between messages, and clears with a clean feedback and heartbeat. */
    vehicle_bus_begin(&g_bus, &g_in);
    vehicle_bus_finish(&g_bus, &g_in);
    FW_CHECK(g_in.joints[0].fault && g_in.joints[4].fault);
    vehicle_bus_begin(&g_bus, &g_in);
    feedback(0, 0.0f, false);
    heartbeat(4, 0u, 1100u);
    vehicle_bus_finish(&g_bus, &g_in);
    FW_CHECK(!g_in.joints[0].fault && !g_in.joints[4].fault);
}

/* ------------------------------------------------------------------ parameter hash */

/* The vehicle queries one word per period while a module is unverified and answering; the
 * module is verified after all eight words equal the vehicle's, and queried no more. */
static void test_hash_is_verified_word_by_word(void)
{
    vehicle_outputs out;
    decoded d;
    uint32_t i;
    int k, m, queries[VEHICLE_N_JOINTS] = {0};
    reset();
    memset(&out, 0, sizeof out);
    for (k = 0; k < 12; ++k) {
        vehicle_bus_begin(&g_bus, &g_in);
        for (m = 0; m < VEHICLE_N_JOINTS; ++m) {
            feedback(m, 0.0f, false);
        }
        vehicle_bus_finish(&g_bus, &g_in);
        FW_CHECK((k >= 8) == g_in.joints[3].hash_ok);
        transmit(&out, &d);
        for (i = 0; i < d.n; ++i) {
            if (d.msg[i].kind == UVMS_MSG_JOINT_HASH_QUERY) {
                int mod = (d.bus[i] == FW_BUS_WORKING_ARM ? 0 : 3) + d.msg[i].node - 1;
                FW_CHECK(uvms_hash_word_matches(g_hash, &d.msg[i].u.hash_word));
                FW_CHECK_EQ_INT(d.msg[i].u.hash_word.index, queries[mod] % 8);
                ++queries[mod];
                /* every module answers the next period */
                hash_reply(mod, d.msg[i].u.hash_word.index, false);
            }
        }
    }
    for (m = 0; m < VEHICLE_N_JOINTS; ++m) {
        FW_CHECK_EQ_INT(queries[m], 8);
    }
    vehicle_bus_finish(&g_bus, &g_in);
    FW_CHECK(g_in.joints[0].hash_ok && g_in.joints[5].hash_ok);
}

static void verify_all(void)
{
    int m, w;
    for (m = 0; m < VEHICLE_N_JOINTS; ++m) {
        for (w = 0; w < 8; ++w) {
            hash_reply(m, (uint8_t)w, false);
        }
    }
}

static void test_hash_mismatch_and_restart(void)
{
    reset();
    vehicle_bus_begin(&g_bus, &g_in);
    verify_all();
    heartbeat(2, 0u, 5000u);
    vehicle_bus_finish(&g_bus, &g_in);
    FW_CHECK(g_in.joints[2].hash_ok);
    /* One differing word: mismatched, whatever else matches. */
    hash_reply(1, 3u, true);
    vehicle_bus_finish(&g_bus, &g_in);
    FW_CHECK(!g_in.joints[1].hash_ok && g_in.joints[0].hash_ok);
    /* A module whose uptime went back restarted: checked again from scratch. */
    heartbeat(2, 0u, 20u);
    vehicle_bus_finish(&g_bus, &g_in);
    FW_CHECK(!g_in.joints[2].hash_ok);
}

static void test_lost_module_is_checked_again(void)
{
    int k, m;
    reset();
    vehicle_bus_begin(&g_bus, &g_in);
    verify_all();
    for (m = 0; m < VEHICLE_N_JOINTS; ++m) {
        feedback(m, 0.0f, false);
    }
    for (k = 0; k < (int)VEHICLE_BUS_LOST_PERIODS - 1; ++k) {
        vehicle_bus_begin(&g_bus, &g_in);
        for (m = 0; m < VEHICLE_N_JOINTS; ++m) {
            if (m != 3) {
                feedback(m, 0.0f, false);
            }
        }
        vehicle_bus_finish(&g_bus, &g_in);
        FW_CHECK(g_in.joints[3].hash_ok); /* silent for less than VEHICLE_BUS_LOST_PERIODS */
    }
    vehicle_bus_begin(&g_bus, &g_in);
    vehicle_bus_finish(&g_bus, &g_in);
    FW_CHECK(!g_in.joints[3].hash_ok && g_in.joints[0].hash_ok);
}

/* ------------------------------------------------------------------ transmit */

static void test_torque_enable_clear_frames(void)
{
    vehicle_outputs out;
    decoded d;
    uint32_t i;
    int m, torques = 0;
    reset();
    memset(&out, 0, sizeof out);
    for (m = 0; m < VEHICLE_N_JOINTS; ++m) {
        out.joints[m].torque_nm = 0.5f * (float)m - 1.0f;
        out.joints[m].enable = true;
        out.joints[m].send_enable = m == 1 || m == 4;
        out.joints[m].send_clear = m == 5;
    }
    vehicle_bus_begin(&g_bus, &g_in);
    transmit(&out, &d);
    for (i = 0; i < d.n; ++i) {
        const uvms_bus_msg *msg = &d.msg[i];
        int mod = (d.bus[i] == FW_BUS_WORKING_ARM ? 0 : 3) + msg->node - 1;
        if (msg->kind == UVMS_MSG_JOINT_TORQUE_CMD) {
            FW_CHECK_NEAR(msg->u.torque_cmd.torque_nm, 0.5f * (float)mod - 1.0f, 5e-4f);
            ++torques;
        } else if (msg->kind == UVMS_MSG_JOINT_ENABLE) {
            FW_CHECK(mod == 1 || mod == 4);
            FW_CHECK(msg->u.enable.enable);
        } else if (msg->kind == UVMS_MSG_JOINT_ERROR_CLEAR) {
            FW_CHECK_EQ_INT(mod, 5);
            FW_CHECK_EQ_INT(msg->u.error_clear.mask, 0xFFFF);
        }
    }
    FW_CHECK_EQ_INT(torques, 6);
    FW_CHECK_EQ_INT(count_kind(&d, UVMS_MSG_JOINT_ENABLE), 2);
    FW_CHECK_EQ_INT(count_kind(&d, UVMS_MSG_JOINT_ERROR_CLEAR), 1);
    FW_CHECK_EQ_INT(g_bus.tx_refused, 0);
}

/* Telemetry at the DBC's rates: status every 50 periods, valve/force/moment every 10, with
 * the core's values. */
static void test_telemetry_rates_and_values(void)
{
    vehicle_outputs out;
    decoded d;
    uint32_t i;
    int k, status = 0, valve = 0, force = 0, moment = 0;
    reset();
    memset(&out, 0, sizeof out);
    out.state = VEHICLE_STATE_FAULTED;
    out.mode = UVMS_MODE_VEHICLE_COMPENSATION;
    out.faults = VEHICLE_FAULT_STOP | VEHICLE_FAULT_CLOSURE;
    out.joints_ok = 0x2Du;
    out.telemetry.kernel_status = UVMS_ERR_NEAR_SINGULAR;
    out.telemetry.q_all[UVMS_IDX_VALVE] = 1.2f;
    out.telemetry.q_all_d[UVMS_IDX_VALVE] = 1.25f;
    out.wrench[1] = -3.5f;
    out.wrench[5] = 0.75f;
    for (k = 0; k < 100; ++k) {
        vehicle_bus_begin(&g_bus, &g_in);
        transmit(&out, &d);
        for (i = 0; i < d.n; ++i) {
            const uvms_bus_msg *msg = &d.msg[i];
            FW_CHECK(d.bus[i] != FW_BUS_HOST || msg->kind >= UVMS_MSG_VEHICLE_STATUS);
            switch (msg->kind) {
            case UVMS_MSG_VEHICLE_STATUS:
                ++status;
                FW_CHECK_EQ_INT(msg->u.vehicle_status.state, VEHICLE_STATE_FAULTED);
                FW_CHECK_EQ_INT(msg->u.vehicle_status.mode, UVMS_MODE_VEHICLE_COMPENSATION);
                FW_CHECK_EQ_INT(msg->u.vehicle_status.faults,
                                UVMS_VEHICLE_FAULT_STOP | UVMS_VEHICLE_FAULT_KERNEL);
                FW_CHECK_EQ_INT(msg->u.vehicle_status.joints_ok, 0x2D);
                FW_CHECK_EQ_INT(msg->u.vehicle_status.kernel_status, UVMS_ERR_NEAR_SINGULAR);
                break;
            case UVMS_MSG_VEHICLE_VALVE:
                ++valve;
                FW_CHECK_NEAR(msg->u.valve.angle_rad, 1.2f, 1e-4f);
                FW_CHECK_NEAR(msg->u.valve.angle_desired_rad, 1.25f, 1e-4f);
                break;
            case UVMS_MSG_VEHICLE_FORCE:
                ++force;
                FW_CHECK_NEAR(msg->u.vec3.v[1], -3.5f, 0.01f);
                break;
            case UVMS_MSG_VEHICLE_MOMENT:
                ++moment;
                FW_CHECK_NEAR(msg->u.vec3.v[2], 0.75f, 0.01f);
                break;
            default:
                break;
            }
        }
    }
    FW_CHECK_EQ_INT(status, 2);
    FW_CHECK_EQ_INT(valve, 10);
    FW_CHECK_EQ_INT(force, 10);
    FW_CHECK_EQ_INT(moment, 10);
}

/* set_source selects the compensation source (a setting: no state-machine request), the
 * DisturbanceWrench is the measured disturbance (X, Y, N; Z, K, M zero), and VehicleDisturbance
 * reports the estimate every telemetry period, never in the period of VehicleValve. */
static void test_disturbance_messages(void)
{
    static const float expect[VEHICLE_N_BODY] = {12.34f, -5.6f, 0.0f, 0.0f, 0.0f, 1.5f};
    uvms_bus_msg msg;
    vehicle_outputs out;
    decoded d;
    uint32_t i;
    int k, seen = 0, valve_periods = 0, both = 0;
    reset();
    vehicle_bus_begin(&g_bus, &g_in);
    memset(&msg, 0, sizeof msg);
    msg.kind = UVMS_MSG_OPERATOR_COMMAND;
    msg.u.operator_command.command = UVMS_BUS_OPERATOR_COMMAND_COMMAND_SET_SOURCE;
    msg.u.operator_command.source = UVMS_BUS_OPERATOR_COMMAND_SOURCE_OBSERVER;
    FW_CHECK(from_host(&msg));
    FW_CHECK(g_in.op.source_received);
    FW_CHECK_EQ_INT(g_in.op.disturbance_source, VEHICLE_DISTURBANCE_OBSERVER);
    FW_CHECK_EQ_INT(g_in.op.command, VEHICLE_CMD_NONE);
    FW_CHECK(!g_in.disturbance.received);
    memset(&msg, 0, sizeof msg);
    msg.kind = UVMS_MSG_DISTURBANCE_WRENCH;
    msg.u.vec3.v[0] = 12.34f;
    msg.u.vec3.v[1] = -5.6f;
    msg.u.vec3.v[2] = 1.5f;
    FW_CHECK(from_host(&msg));
    FW_CHECK(g_in.disturbance.received);
    for (k = 0; k < VEHICLE_N_BODY; ++k) {
        FW_CHECK_NEAR(g_in.disturbance.f_d[k], expect[k], 0.005f);
    }
    /* the source numbers of the DBC are the core's */
    FW_CHECK_EQ_INT(UVMS_BUS_OPERATOR_COMMAND_SOURCE_NONE, VEHICLE_DISTURBANCE_ZERO);
    FW_CHECK_EQ_INT(UVMS_BUS_OPERATOR_COMMAND_SOURCE_MEASURED, VEHICLE_DISTURBANCE_MEASURED);

    memset(&out, 0, sizeof out);
    out.disturbance_source = VEHICLE_DISTURBANCE_OBSERVER;
    out.telemetry.f_d_hat[0] = 14.1f;
    out.telemetry.f_d_hat[1] = -14.2f;
    out.telemetry.r_unexplained[1] = -0.25f;
    out.telemetry.r_unexplained[2] = 0.125f;
    for (k = 0; k < 100; ++k) {
        int has_valve = 0, has_dist = 0;
        vehicle_bus_begin(&g_bus, &g_in);
        transmit(&out, &d);
        for (i = 0; i < d.n; ++i) {
            const uvms_bus_msg *m = &d.msg[i];
            has_valve |= m->kind == UVMS_MSG_VEHICLE_VALVE;
            if (m->kind == UVMS_MSG_VEHICLE_DISTURBANCE) {
                has_dist = 1;
                ++seen;
                FW_CHECK_EQ_INT(d.bus[i], FW_BUS_HOST);
                FW_CHECK_EQ_INT(m->u.disturbance.source, VEHICLE_DISTURBANCE_OBSERVER);
                FW_CHECK_NEAR(m->u.disturbance.fx_hat, 14.1f, 0.005f);
                FW_CHECK_NEAR(m->u.disturbance.fy_hat, -14.2f, 0.005f);
                FW_CHECK_NEAR(m->u.disturbance.unexplained, 0.25f, 0.0005f);
            }
        }
        valve_periods += has_valve;
        both += has_valve && has_dist;
    }
    FW_CHECK_EQ_INT(seen, 10);
    FW_CHECK_EQ_INT(valve_periods, 10);
    FW_CHECK_EQ_INT(both, 0);
}

static void test_fault_bit_mapping(void)
{
    FW_CHECK_EQ_INT(vehicle_bus_fault_bits(VEHICLE_FAULT_JOINT_TIMEOUT),
                    UVMS_VEHICLE_FAULT_JOINT_TIMEOUT);
    FW_CHECK_EQ_INT(vehicle_bus_fault_bits(VEHICLE_FAULT_JOINT_ERROR),
                    UVMS_VEHICLE_FAULT_JOINT_ERROR);
    FW_CHECK_EQ_INT(vehicle_bus_fault_bits(VEHICLE_FAULT_JOINT_HASH),
                    UVMS_VEHICLE_FAULT_JOINT_HASH);
    FW_CHECK_EQ_INT(vehicle_bus_fault_bits(VEHICLE_FAULT_KERNEL), UVMS_VEHICLE_FAULT_KERNEL);
    FW_CHECK_EQ_INT(vehicle_bus_fault_bits(VEHICLE_FAULT_NAV_TIMEOUT),
                    UVMS_VEHICLE_FAULT_NAV_TIMEOUT);
    FW_CHECK_EQ_INT(vehicle_bus_fault_bits(VEHICLE_FAULT_STOP), UVMS_VEHICLE_FAULT_STOP);
    FW_CHECK_EQ_INT(vehicle_bus_fault_bits(VEHICLE_FAULT_CLOSURE), UVMS_VEHICLE_FAULT_KERNEL);
    FW_CHECK_EQ_INT(vehicle_bus_fault_bits(0xFFFFu) & 0xFF00u, 0);
}

/* A non-finite torque produces no frame (the protocol refuses it; the core never asks). */
static void test_nonfinite_torque_is_not_sent(void)
{
    vehicle_outputs out;
    decoded d;
    reset();
    memset(&out, 0, sizeof out);
    out.joints[2].torque_nm = NAN;
    vehicle_bus_begin(&g_bus, &g_in);
    transmit(&out, &d);
    FW_CHECK_EQ_INT(count_kind(&d, UVMS_MSG_JOINT_TORQUE_CMD), 5);
    FW_CHECK_EQ_INT(g_bus.tx_refused, 1);
}

static const fw_test_case k_tests[] = {
    FW_TEST(test_feedback_and_navigation_become_inputs),
    FW_TEST(test_operator_messages_become_requests),
    FW_TEST(test_corrupted_frames_are_dropped),
    FW_TEST(test_fault_from_feedback_bit_or_heartbeat),
    FW_TEST(test_hash_is_verified_word_by_word),
    FW_TEST(test_hash_mismatch_and_restart),
    FW_TEST(test_lost_module_is_checked_again),
    FW_TEST(test_torque_enable_clear_frames),
    FW_TEST(test_telemetry_rates_and_values),
    FW_TEST(test_disturbance_messages),
    FW_TEST(test_fault_bit_mapping),
    FW_TEST(test_nonfinite_torque_is_not_sent),
};

int main(void)
{
    return fw_test_main("vehicle_bus", k_tests, FW_TEST_COUNT(k_tests));
}
