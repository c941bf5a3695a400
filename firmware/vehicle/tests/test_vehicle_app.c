/* Unit tests of vehicle_app.h: every transition of the state machine, every failsafe with its
 * reaction and the periods to reach it, the output guard, settings. The system is simulated
 * as perfect tracking: each period the joints and navigation report the configuration the
 * firmware asked for in the period before (so the loop stays closed along the task). */
#include <math.h>
#include <string.h>

#include "fw/fw_test.h"
#include "vehicle/vehicle_app.h"
#include "vehicle_test_support.h"

static vehicle_app g_app;
static vehicle_outputs g_out;
static vehicle_inputs g_in;
static float g_q0[UVMS_N_ALL];

/* IDLE with healthy inputs seen for a few periods. */
static void setup_idle(void)
{
    (void)vts_closed_configuration(g_q0);
    (void)vehicle_app_init(&g_app, NULL);
    vts_healthy_inputs(g_q0, &g_in);
    vts_run(&g_app, &g_in, 3, &g_out);
}

static void setup_armed(void)
{
    setup_idle();
    vts_command(&g_app, &g_in, VEHICLE_CMD_ARM, &g_out);
}

/* The inputs of perfect tracking: the configuration the firmware will control to next. */
static void track(void)
{
    vts_healthy_inputs(g_app.q_all_d, &g_in);
}

/* The disturbance of params/default.toml's [disturbance] (20 N at 45 deg), measured. */
static void add_disturbance(vehicle_inputs *in)
{
    static const float f_d[VEHICLE_N_BODY] = UVMSF_DEFAULT_DISTURBANCE;
    in->disturbance.received = true;
    memcpy(in->disturbance.f_d, f_d, sizeof f_d);
}

/* RUNNING for @p n periods of perfect tracking; with @p loaded the measured disturbance is
 * compensated, so that the joints carry torque from the first period on. */
static void setup_running_as(int n, bool loaded)
{
    int i;
    setup_idle();
    if (loaded) {
        g_in.op.source_received = true;
        g_in.op.disturbance_source = VEHICLE_DISTURBANCE_MEASURED;
        add_disturbance(&g_in);
        vehicle_app_period(&g_app, &g_in, &g_out);
        g_in.op.source_received = false;
    }
    vts_command(&g_app, &g_in, VEHICLE_CMD_ARM, &g_out);
    vts_command(&g_app, &g_in, VEHICLE_CMD_START, &g_out);
    for (i = 0; i < n; ++i) {
        track();
        if (loaded) {
            add_disturbance(&g_in);
        }
        vehicle_app_period(&g_app, &g_in, &g_out);
    }
}

static void setup_running(int n)
{
    setup_running_as(n, false);
}

static int all_joints(const vehicle_outputs *o, int send_enable, int enable)
{
    int i;
    for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
        if ((o->joints[i].send_enable ? 1 : 0) != send_enable ||
            (o->joints[i].enable ? 1 : 0) != enable) {
            return 0;
        }
    }
    return 1;
}

static float max_torque(const vehicle_outputs *o)
{
    float m = 0.0f;
    int i;
    for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
        m = fmaxf(m, fabsf(o->joints[i].torque_nm));
    }
    return m;
}

static int thrust_zero(const vehicle_outputs *o)
{
    int i;
    for (i = 0; i < VEHICLE_N_BODY; ++i) {
        if (o->wrench[i] != 0.0f) {
            return 0;
        }
    }
    for (i = 0; i < VEHICLE_N_THRUSTERS; ++i) {
        if (o->thrusters.esc_pulse_us[i] != VEHICLE_PULSE_NEUTRAL_US) {
            return 0;
        }
    }
    return 1;
}

/* ------------------------------------------------------------------ transitions */

static void test_start_up_is_idle_and_disables_the_joints(void)
{
    vehicle_inputs none;
    memset(&none, 0, sizeof none);
    FW_CHECK(vehicle_app_init(&g_app, NULL));
    vehicle_app_period(&g_app, &none, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_IDLE);
    FW_CHECK(all_joints(&g_out, 1, 0));
    FW_CHECK(max_torque(&g_out) == 0.0f && thrust_zero(&g_out));
    FW_CHECK_EQ_INT(g_out.faults, 0);
    FW_CHECK((g_out.readiness & VEHICLE_FAULT_JOINT_TIMEOUT) != 0u);
    FW_CHECK((g_out.readiness & VEHICLE_FAULT_NAV_TIMEOUT) != 0u);
    FW_CHECK_EQ_INT(g_out.joints_ok, 0);
    FW_CHECK(vts_outputs_in_range(&g_out, UVMSF_JOINT_CAPACITY));
    /* The disable is repeated every enable_refresh_periods, not every period. */
    vehicle_app_period(&g_app, &none, &g_out);
    FW_CHECK(all_joints(&g_out, 0, 0));
    vts_run(&g_app, &none, g_app.cfg.enable_refresh_periods - 2, &g_out);
    FW_CHECK(all_joints(&g_out, 0, 0));
    vehicle_app_period(&g_app, &none, &g_out);
    FW_CHECK(all_joints(&g_out, 1, 0));
}

static void test_healthy_idle_is_ready(void)
{
    setup_idle();
    FW_CHECK_EQ_INT(g_out.readiness, 0);
    FW_CHECK_EQ_INT(g_out.joints_ok, 0x3F);
    FW_CHECK(g_out.telemetry.residual >= 0.0f && g_out.telemetry.residual < 1e-5f);
}

static void test_arm_enables_joints_with_zero_torque(void)
{
    setup_armed();
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_ARMED);
    FW_CHECK(all_joints(&g_out, 1, 1));
    FW_CHECK(max_torque(&g_out) == 0.0f && thrust_zero(&g_out));
    vehicle_app_period(&g_app, &g_in, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_ARMED);
    FW_CHECK(all_joints(&g_out, 0, 1));
    FW_CHECK(max_torque(&g_out) == 0.0f);
}

/* Each arming condition on its own refuses ARM (state stays IDLE, the flag is set, the
 * readiness bit names it). */
static void test_arm_is_refused_unless_ready(void)
{
    static const uint16_t expect[6] = {VEHICLE_FAULT_JOINT_TIMEOUT, VEHICLE_FAULT_JOINT_ERROR,
                                       VEHICLE_FAULT_JOINT_HASH, VEHICLE_FAULT_NAV_TIMEOUT,
                                       VEHICLE_FAULT_CLOSURE, VEHICLE_FAULT_CLOSURE};
    int c;
    for (c = 0; c < 6; ++c) {
        setup_idle();
        switch (c) {
        case 0: g_in.joints[4].received = false; break;
        case 1: g_in.joints[2].fault = true; break;
        case 2: g_in.joints[5].hash_ok = false; break;
        case 3: g_in.nav.received = false; break;
        case 4: g_in.joints[1].angle_rad += 0.1f; break;
        default: g_in.nav.eta[1] += 0.05f; break;
        }
        vts_run(&g_app, &g_in, 8, &g_out);
        FW_CHECK((g_out.readiness & expect[c]) != 0u);
        vts_command(&g_app, &g_in, VEHICLE_CMD_ARM, &g_out);
        FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_IDLE);
        FW_CHECK((g_out.flags & VEHICLE_FLAG_COMMAND_REFUSED) != 0u);
        FW_CHECK(all_joints(&g_out, 0, 0));
        FW_CHECK_EQ_INT(g_out.faults, 0);
    }
}

/* The dry run of the kernels refuses ARM when the controller would refuse to run: weights
 * that are positive but so far apart that the distribution overflows. */
static void test_arm_is_refused_when_the_kernels_would_fail(void)
{
    int i;
    setup_idle();
    g_in.op.weights_received = true;
    for (i = 0; i < UVMS_N_R; ++i) {
        g_in.op.weights[i] = i < 6 ? 1e-38f : 1e38f;
    }
    vehicle_app_period(&g_app, &g_in, &g_out);
    FW_CHECK(g_out.flags == 0u);
    g_in.op.weights_received = false;
    vts_command(&g_app, &g_in, VEHICLE_CMD_ARM, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_IDLE);
    FW_CHECK((g_out.flags & VEHICLE_FLAG_COMMAND_REFUSED) != 0u);
    FW_CHECK(g_out.telemetry.kernel_status != UVMS_OK);
}

static void test_disarm_from_armed_is_idle_at_once(void)
{
    setup_armed();
    vts_command(&g_app, &g_in, VEHICLE_CMD_DISARM, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_IDLE);
    FW_CHECK(all_joints(&g_out, 1, 0));
}

/* START: bumpless (q_d = q at t = 0, rates 0: zero command), then the task moves. */
static void test_start_is_bumpless_and_runs_the_task(void)
{
    float v0;
    int i;
    setup_armed();
    v0 = g_app.q_all[UVMS_IDX_VALVE];
    vts_command(&g_app, &g_in, VEHICLE_CMD_START, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_RUNNING);
    FW_CHECK(max_torque(&g_out) == 0.0f && thrust_zero(&g_out));
    FW_CHECK(memcmp(g_out.telemetry.q_all_d, g_out.telemetry.q_all, sizeof g_out.telemetry.q_all) == 0);
    FW_CHECK(g_out.telemetry.t == 0.0f);
    for (i = 0; i < 500; ++i) {
        track();
        vehicle_app_period(&g_app, &g_in, &g_out);
    }
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_RUNNING);
    FW_CHECK_NEAR(g_out.telemetry.t, 500.0f / UVMSF_CONTROL_RATE_HZ, 1e-5f);
    FW_CHECK(g_app.q_all_d[UVMS_IDX_VALVE] > v0);
    FW_CHECK(max_torque(&g_out) > 0.0f);
    FW_CHECK(g_out.telemetry.residual < 1e-4f);
    FW_CHECK(vts_outputs_in_range(&g_out, UVMSF_JOINT_CAPACITY));
}

static void test_start_is_refused_unless_armed(void)
{
    setup_idle();
    vts_command(&g_app, &g_in, VEHICLE_CMD_START, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_IDLE);
    FW_CHECK((g_out.flags & VEHICLE_FLAG_COMMAND_REFUSED) != 0u);
}

/* Settings changed in ARMED that the kernels refuse make START refused, not a fault. */
static void test_start_is_refused_when_the_kernels_would_fail(void)
{
    int i;
    setup_armed();
    g_in.op.weights_received = true;
    for (i = 0; i < UVMS_N_R; ++i) {
        g_in.op.weights[i] = i < 6 ? 1e-38f : 1e38f;
    }
    vehicle_app_period(&g_app, &g_in, &g_out);
    g_in.op.weights_received = false;
    vts_command(&g_app, &g_in, VEHICLE_CMD_START, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_ARMED);
    FW_CHECK((g_out.flags & VEHICLE_FLAG_COMMAND_REFUSED) != 0u);
    FW_CHECK_EQ_INT(g_out.faults, 0);
}

/* The whole valve turn with perfect tracking: DONE when the motion ends (ramp 3 s + turn /
 * peak speed, params/default.toml [task]), the valve turned by UVMSF_VALVE_TURN, the residual
 * of the measured (= desired) configuration small all along; DONE holds; DISARM ramps the
 * torques to 0 and disables. Run at a period of 10 ms to keep the test short under QEMU
 * (tests/test_vehicle_reference.py runs the whole task at the parameter file's rate). */
static void test_run_to_done_hold_and_disarm(void)
{
    const float ramp_time = 3.0f; /* params/default.toml task.ramp_time */
    const float t_end = ramp_time + UVMSF_VALVE_TURN / UVMSF_PEAK_SPEED;
    const float dt = 0.01f;
    float v0, worst_residual = 0.0f, t_done = -1.0f, hold[VEHICLE_N_JOINTS];
    int i, n = (int)(t_end / dt) + 50;
    vehicle_config cfg;
    (void)vts_closed_configuration(g_q0);
    vehicle_config_default(&cfg);
    cfg.dt = dt;
    FW_CHECK(vehicle_app_init(&g_app, &cfg));
    vts_healthy_inputs(g_q0, &g_in);
    vts_run(&g_app, &g_in, 3, &g_out);
    vts_command(&g_app, &g_in, VEHICLE_CMD_ARM, &g_out);
    v0 = g_app.q_all[UVMS_IDX_VALVE];
    vts_command(&g_app, &g_in, VEHICLE_CMD_START, &g_out);
    for (i = 0; i < n && g_out.state == VEHICLE_STATE_RUNNING; ++i) {
        track();
        vehicle_app_period(&g_app, &g_in, &g_out);
        worst_residual = fmaxf(worst_residual, g_out.telemetry.residual);
        if (g_out.state == VEHICLE_STATE_DONE) {
            t_done = g_out.telemetry.t;
        }
    }
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_DONE);
    FW_CHECK_NEAR(t_done, t_end, 2.0f * dt);
    FW_CHECK_NEAR(g_app.q_all_d[UVMS_IDX_VALVE] - v0, UVMSF_VALVE_TURN, 1e-3f);
    FW_CHECK(worst_residual < 1e-3f);
    FW_CHECK(g_out.faults == 0u);
    /* DONE holds the final configuration. */
    track();
    vts_run(&g_app, &g_in, 100, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_DONE);
    FW_CHECK(all_joints(&g_out, 0, 1));
    for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
        hold[i] = g_out.joints[i].torque_nm;
    }
    /* START again is refused; DISARM ramps down. */
    vts_command(&g_app, &g_in, VEHICLE_CMD_START, &g_out);
    FW_CHECK((g_out.flags & VEHICLE_FLAG_COMMAND_REFUSED) != 0u);
    vts_command(&g_app, &g_in, VEHICLE_CMD_DISARM, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_IDLE);
    FW_CHECK((g_out.flags & VEHICLE_FLAG_RAMPING) != 0u);
    for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
        float share = (float)(g_app.cfg.fault_ramp_periods - 1) / g_app.cfg.fault_ramp_periods;
        FW_CHECK_NEAR(g_out.joints[i].torque_nm, hold[i] * share, 1e-5f);
    }
    vts_command(&g_app, &g_in, VEHICLE_CMD_ARM, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_IDLE); /* not while ramping */
    vts_run(&g_app, &g_in, g_app.cfg.fault_ramp_periods - 3, &g_out);
    FW_CHECK(all_joints(&g_out, 0, 1));
    vehicle_app_period(&g_app, &g_in, &g_out);
    FW_CHECK(max_torque(&g_out) == 0.0f);
    FW_CHECK(all_joints(&g_out, 1, 0));
    vts_command(&g_app, &g_in, VEHICLE_CMD_ARM, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_ARMED);
}

static void test_disarm_is_refused_while_running(void)
{
    setup_running(10);
    vts_command(&g_app, &g_in, VEHICLE_CMD_DISARM, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_RUNNING);
    FW_CHECK((g_out.flags & VEHICLE_FLAG_COMMAND_REFUSED) != 0u);
}

/* ------------------------------------------------------------------ failsafes */

enum failsafe {
    FS_JOINT_TIMEOUT,
    FS_JOINT_ERROR,
    FS_JOINT_HASH,
    FS_KERNEL,
    FS_NAV_TIMEOUT,
    FS_STOP,
    FS_CLOSURE,
    FS_COUNT
};

/* Apply failure @p f to this period's inputs. */
static void inject(int f, vehicle_inputs *in)
{
    switch (f) {
    case FS_JOINT_TIMEOUT: in->joints[3].received = false; break;
    case FS_JOINT_ERROR: in->joints[1].fault = true; break;
    case FS_JOINT_HASH: in->joints[4].hash_ok = false; break;
    case FS_KERNEL: in->joints[0].rate_rad_s = 1e38f; break; /* K_D x rate overflows */
    case FS_NAV_TIMEOUT: in->nav.received = false; break;
    case FS_STOP: in->op.command = VEHICLE_CMD_STOP; break;
    default: in->joints[5].angle_rad += 0.2f; break; /* C3 slipped: the loop opens */
    }
}

/* Periods from the failure's first period to its detection: the timeouts (vehicle_config). */
static int detection_periods(int f, const vehicle_config *c)
{
    if (f == FS_JOINT_TIMEOUT) {
        return c->joint_timeout_periods;
    }
    if (f == FS_NAV_TIMEOUT) {
        return c->nav_timeout_periods;
    }
    return 1;
}

static const uint16_t k_fault_bit[FS_COUNT] = {
    VEHICLE_FAULT_JOINT_TIMEOUT, VEHICLE_FAULT_JOINT_ERROR, VEHICLE_FAULT_JOINT_HASH,
    VEHICLE_FAULT_KERNEL,        VEHICLE_FAULT_NAV_TIMEOUT, VEHICLE_FAULT_STOP,
    VEHICLE_FAULT_CLOSURE};

/* The failure, from RUNNING under load (a compensated disturbance): no reaction before detection; in the period of
 * detection FAULTED with exactly that bit, thrust zero, every torque the first step of a
 * linear ramp from the last command; the ramp reaches 0 after fault_ramp_periods and disables
 * the joints; CLEAR is refused until then, then IDLE with every joint told to clear. */
static void check_failsafe(int f)
{
    float last[VEHICLE_N_JOINTS];
    uint16_t servo[VEHICLE_N_THRUSTERS];
    const int ramp = (int)g_app.cfg.fault_ramp_periods;
    const int detect = detection_periods(f, &g_app.cfg);
    int i, k;
    setup_running_as(20, true);
    FW_CHECK(max_torque(&g_out) > 0.5f);
    for (k = 1; k < detect; ++k) {
        track();
        add_disturbance(&g_in);
        inject(f, &g_in);
        vehicle_app_period(&g_app, &g_in, &g_out);
        FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_RUNNING);
    }
    for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
        last[i] = g_out.joints[i].torque_nm;
    }
    FW_CHECK(!thrust_zero(&g_out)); /* the thrusters carry the compensation until then */
    memcpy(servo, g_out.thrusters.servo_pulse_us, sizeof servo);
    track();
    add_disturbance(&g_in);
    inject(f, &g_in);
    vehicle_app_period(&g_app, &g_in, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_FAULTED);
    FW_CHECK_EQ_INT(g_out.faults, k_fault_bit[f]);
    FW_CHECK(thrust_zero(&g_out));
    FW_CHECK(memcmp(servo, g_out.thrusters.servo_pulse_us, sizeof servo) == 0); /* tilts held */
    FW_CHECK(vts_outputs_in_range(&g_out, UVMSF_JOINT_CAPACITY));
    for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
        FW_CHECK_NEAR(g_out.joints[i].torque_nm, last[i] * (float)(ramp - 1) / (float)ramp,
                      1e-5f);
    }
    FW_CHECK(all_joints(&g_out, 0, 1));
    /* The failure persists (STOP: once). */
    if (f == FS_STOP) {
        g_in.op.command = VEHICLE_CMD_NONE;
    }
    vts_command(&g_app, &g_in, VEHICLE_CMD_CLEAR_FAULTS, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_FAULTED);
    FW_CHECK((g_out.flags & VEHICLE_FLAG_COMMAND_REFUSED) != 0u);
    for (k = 3; k < ramp; ++k) {
        float share = (float)(ramp - k) / (float)ramp;
        vehicle_app_period(&g_app, &g_in, &g_out);
        FW_CHECK(thrust_zero(&g_out));
        FW_CHECK(all_joints(&g_out, 0, 1));
        for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
            if (!FW_CHECK_NEAR(g_out.joints[i].torque_nm, last[i] * share, 1e-5f)) {
                return;
            }
        }
    }
    vehicle_app_period(&g_app, &g_in, &g_out);
    FW_CHECK(max_torque(&g_out) == 0.0f);
    FW_CHECK(all_joints(&g_out, 1, 0));
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_FAULTED);
    /* Nothing re-enables the joints in FAULTED. */
    vts_command(&g_app, &g_in, VEHICLE_CMD_ARM, &g_out);
    vts_command(&g_app, &g_in, VEHICLE_CMD_START, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_FAULTED);
    FW_CHECK(max_torque(&g_out) == 0.0f && !g_out.joints[0].enable);
    vts_command(&g_app, &g_in, VEHICLE_CMD_CLEAR_FAULTS, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_IDLE);
    FW_CHECK_EQ_INT(g_out.faults, 0);
    for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
        FW_CHECK(g_out.joints[i].send_clear);
    }
}

static void test_failsafe_joint_timeout(void) { check_failsafe(FS_JOINT_TIMEOUT); }
static void test_failsafe_joint_error(void) { check_failsafe(FS_JOINT_ERROR); }
static void test_failsafe_joint_hash(void) { check_failsafe(FS_JOINT_HASH); }
static void test_failsafe_kernel_status(void) { check_failsafe(FS_KERNEL); }
static void test_failsafe_nav_timeout(void) { check_failsafe(FS_NAV_TIMEOUT); }
static void test_failsafe_stop(void) { check_failsafe(FS_STOP); }
static void test_failsafe_closure(void) { check_failsafe(FS_CLOSURE); }

/* One lost joint frame (less than the timeout) is bridged with the last feedback. */
static void test_one_lost_feedback_is_not_a_fault(void)
{
    setup_running(50);
    track();
    g_in.joints[2].received = false;
    vehicle_app_period(&g_app, &g_in, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_RUNNING);
    track();
    vehicle_app_period(&g_app, &g_in, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_RUNNING);
    FW_CHECK_EQ_INT(g_out.faults, 0);
}

/* A failsafe while ARMED faults too (torques were 0: the ramp is of zeros). */
static void test_failsafe_while_armed(void)
{
    setup_armed();
    g_in.joints[0].fault = true;
    vehicle_app_period(&g_app, &g_in, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_FAULTED);
    FW_CHECK_EQ_INT(g_out.faults, VEHICLE_FAULT_JOINT_ERROR);
    FW_CHECK(max_torque(&g_out) == 0.0f && thrust_zero(&g_out));
}

/* Two failures in one period: both bits latched. */
static void test_simultaneous_failures_latch_both(void)
{
    setup_running(20);
    track();
    g_in.joints[1].fault = true;
    g_in.op.command = VEHICLE_CMD_STOP;
    vehicle_app_period(&g_app, &g_in, &g_out);
    FW_CHECK_EQ_INT(g_out.faults, VEHICLE_FAULT_JOINT_ERROR | VEHICLE_FAULT_STOP);
}

/* ------------------------------------------------------------------ guard, settings, inputs */

/* Gains far above the defaults saturate the command: every torque is clipped to the joint
 * capacity and flagged. */
static void test_torques_are_clipped_to_capacity(void)
{
    int i, n = 0;
    setup_idle();
    for (i = 0; i < UVMS_N_U; ++i) {
        g_in.op.gains_received[i] = true;
        g_in.op.kp[i] = 6000.0f;
        g_in.op.kd[i] = 20.0f;
    }
    vehicle_app_period(&g_app, &g_in, &g_out);
    memset(g_in.op.gains_received, 0, sizeof g_in.op.gains_received);
    vts_command(&g_app, &g_in, VEHICLE_CMD_ARM, &g_out);
    vts_command(&g_app, &g_in, VEHICLE_CMD_START, &g_out);
    /* The measured configuration stays at the start: the error grows with the task. */
    for (i = 0; i < 1000 && g_out.state == VEHICLE_STATE_RUNNING; ++i) {
        vehicle_app_period(&g_app, &g_in, &g_out);
        FW_CHECK(vts_outputs_in_range(&g_out, UVMSF_JOINT_CAPACITY));
        n += (g_out.flags & VEHICLE_FLAG_TORQUE_LIMITED) != 0u;
    }
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_RUNNING);
    FW_CHECK(n > 0);
    FW_CHECK(max_torque(&g_out) == UVMSF_JOINT_CAPACITY);
}

static void test_settings_only_in_idle_and_armed(void)
{
    setup_idle();
    g_in.op.gains_received[1] = true;
    g_in.op.kp[1] = 250.0f;
    g_in.op.kd[1] = 15.0f;
    g_in.op.source_received = true;
    g_in.op.disturbance_source = VEHICLE_DISTURBANCE_MEASURED;
    g_in.op.command = VEHICLE_CMD_SET_MODE;
    g_in.op.mode = UVMS_MODE_VEHICLE_COMPENSATION;
    vehicle_app_period(&g_app, &g_in, &g_out);
    FW_CHECK(g_out.flags == 0u);
    FW_CHECK(g_app.kp[1] == 250.0f && g_app.kd[1] == 15.0f);
    FW_CHECK_EQ_INT(g_out.mode, UVMS_MODE_VEHICLE_COMPENSATION);
    FW_CHECK_EQ_INT(g_out.disturbance_source, VEHICLE_DISTURBANCE_MEASURED);
    /* Invalid values are refused in any state. */
    g_in.op.kp[1] = -1.0f;
    g_in.op.source_received = false;
    g_in.op.mode = 3;
    vehicle_app_period(&g_app, &g_in, &g_out);
    FW_CHECK((g_out.flags & VEHICLE_FLAG_COMMAND_REFUSED) != 0u);
    FW_CHECK(g_app.kp[1] == 250.0f);
    FW_CHECK_EQ_INT(g_out.mode, UVMS_MODE_VEHICLE_COMPENSATION);
    g_in.op.kp[1] = NAN;
    g_in.op.command = VEHICLE_CMD_NONE;
    vehicle_app_period(&g_app, &g_in, &g_out);
    FW_CHECK((g_out.flags & VEHICLE_FLAG_COMMAND_REFUSED) != 0u);
    g_in.op.gains_received[1] = false;
    g_in.op.weights_received = true;
    memcpy(g_in.op.weights, g_app.weights, sizeof g_in.op.weights);
    g_in.op.weights[7] = 0.0f;
    vehicle_app_period(&g_app, &g_in, &g_out);
    FW_CHECK((g_out.flags & VEHICLE_FLAG_COMMAND_REFUSED) != 0u);
    FW_CHECK(g_app.weights[7] > 0.0f);
    g_in.op.weights_received = false;
    /* While running: refused, unchanged. */
    vts_command(&g_app, &g_in, VEHICLE_CMD_ARM, &g_out);
    vts_command(&g_app, &g_in, VEHICLE_CMD_START, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_RUNNING);
    g_in.op.gains_received[0] = true;
    g_in.op.kp[0] = 100.0f;
    g_in.op.kd[0] = 10.0f;
    g_in.op.command = VEHICLE_CMD_SET_MODE;
    g_in.op.mode = UVMS_MODE_COOPERATIVE;
    vehicle_app_period(&g_app, &g_in, &g_out);
    FW_CHECK((g_out.flags & VEHICLE_FLAG_COMMAND_REFUSED) != 0u);
    FW_CHECK(g_app.kp[0] == 300.0f);
    FW_CHECK_EQ_INT(g_out.mode, UVMS_MODE_VEHICLE_COMPENSATION);
}

/* The measured disturbance reaches the compensation (vehicle-only mode: the wrench moves by
 * exactly -f_d); source zero ignores it. */
static void test_measured_disturbance_is_compensated(void)
{
    vehicle_app measured;
    vehicle_outputs out_measured;
    int i;
    setup_idle();
    g_in.op.command = VEHICLE_CMD_SET_MODE;
    g_in.op.mode = UVMS_MODE_VEHICLE_COMPENSATION;
    vehicle_app_period(&g_app, &g_in, &g_out);
    g_in.op.command = VEHICLE_CMD_NONE;
    vts_command(&g_app, &g_in, VEHICLE_CMD_ARM, &g_out);
    vts_command(&g_app, &g_in, VEHICLE_CMD_START, &g_out);
    for (i = 0; i < 200; ++i) {
        track();
        g_in.disturbance.received = true;
        g_in.disturbance.f_d[0] = 12.0f;
        g_in.disturbance.f_d[5] = -2.0f;
        vehicle_app_period(&g_app, &g_in, &g_out);
    }
    /* Source zero (the default) ignored the measurement all along; the same period with the
     * measured source (set directly: settings change only in IDLE and ARMED) compensates. */
    FW_CHECK_EQ_INT(g_out.disturbance_source, VEHICLE_DISTURBANCE_ZERO);
    track();
    measured = g_app;
    measured.disturbance_source = VEHICLE_DISTURBANCE_MEASURED;
    vehicle_app_period(&g_app, &g_in, &g_out);
    vehicle_app_period(&measured, &g_in, &out_measured);
    FW_CHECK(fabsf(g_out.wrench[0]) < 1.0f);
    FW_CHECK(out_measured.wrench[0] == g_out.wrench[0] - 12.0f);
    FW_CHECK(out_measured.wrench[5] == g_out.wrench[5] + 2.0f);
    for (i = 1; i < 5; ++i) {
        FW_CHECK(out_measured.wrench[i] == g_out.wrench[i]);
    }
    for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
        FW_CHECK(out_measured.joints[i].torque_nm == g_out.joints[i].torque_nm);
    }
}

/* One observer period as the firmware should run it, computed here from the documented inputs
 * (the configuration assembled this period, the joint rates received, the tau_r of the period
 * before: the allocated wrench and the joint torques the modules report now, the parameter file's bandwidth and friction): the app's estimate must be
 * exactly this (same kernel, same inputs). */
static void observer_reference_dt(const float q_all[UVMS_N_ALL], const vehicle_inputs *in,
                                  const float tau_prev[UVMS_N_R],
                                  float state[VEHICLE_OBSERVER_STATE], float dt,
                                  float f_hat[VEHICLE_N_BODY])
{
    static const float friction[3] = UVMSF_DEFAULT_VALVE_FRICTION;
    static uvmsf_disturbance_observer_in oi;
    static uvmsf_disturbance_observer_out oo;
    static uvmsf_disturbance_observer_work ow;
    int i;
    memcpy(oi.q_all, q_all, sizeof oi.q_all);
    for (i = 0; i < UVMS_N_U; ++i) {
        oi.q_u_dot[i] = in->joints[i].rate_rad_s;
    }
    memcpy(oi.tau_r, tau_prev, sizeof oi.tau_r);
    memcpy(oi.observer_state, state, sizeof oi.observer_state);
    oi.dt = dt;
    oi.observer_bandwidth = UVMSF_FIRMWARE_OBSERVER_BANDWIDTH;
    memcpy(oi.valve_friction, friction, sizeof oi.valve_friction);
    FW_CHECK_EQ_INT(uvmsf_disturbance_observer(&oi, &oo, &ow), UVMS_OK);
    memcpy(state, oo.observer_state_next, sizeof oo.observer_state_next);
    memcpy(f_hat, oo.f_d_hat, sizeof oo.f_d_hat);
}

static void observer_reference(const float q_all[UVMS_N_ALL], const vehicle_inputs *in,
                               const float tau_prev[UVMS_N_R], float state[VEHICLE_OBSERVER_STATE],
                               float f_hat[VEHICLE_N_BODY])
{
    observer_reference_dt(q_all, in, tau_prev, state, 1.0f / UVMSF_CONTROL_RATE_HZ, f_hat);
}

/* IDLE as setup_idle, with the observer unsliced (all its steps in one period), the
 * disturbance source OBSERVER selected. */
static void setup_idle_observer(uint8_t steps)
{
    vehicle_config c;
    vehicle_config_default(&c);
    c.observer_steps_per_period = steps;
    (void)vts_closed_configuration(g_q0);
    FW_CHECK(vehicle_app_init(&g_app, &c));
    vts_healthy_inputs(g_q0, &g_in);
    vts_run(&g_app, &g_in, 3, &g_out);
    g_in.op.source_received = true;
    g_in.op.disturbance_source = VEHICLE_DISTURBANCE_OBSERVER;
    vehicle_app_period(&g_app, &g_in, &g_out);
    g_in.op.source_received = false;
}

/* The observer's tau_r of a period: the allocated thrusts' wrench of the period's outputs and
 * the joint torques of the JointFeedback that comes in the next period (observer_joints). */
static void observer_wrench(const vehicle_outputs *o, float tau[UVMS_N_R])
{
    int i;
    for (i = 0; i < VEHICLE_N_BODY; ++i) {
        tau[i] = o->telemetry.thrust_wrench[i];
    }
}

static void observer_joints(const vehicle_inputs *in, float tau[UVMS_N_R])
{
    int i;
    for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
        tau[VEHICLE_N_BODY + i] = in->joints[i].torque_nm;
    }
}

/* Feedback torques that differ from the commands and change every period, so that the
 * observer's joint input is seen to be the feedback's of the right period. */
static void vary_feedback_torques(vehicle_inputs *in, int k)
{
    int i;
    for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
        in->joints[i].torque_nm = 0.3f * (float)(i + 1) - 0.7f + 0.05f * (float)(k % 7);
    }
}

static int same(const float *a, const float *b, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (!(a[i] == b[i])) {
            return 0;
        }
    }
    return 1;
}

/* Source OBSERVER, unsliced (all steps in one period): reset (estimate 0, state from the joint
 * rates) in the ARM period; then every period the estimate of the kernel at the firmware's own
 * inputs, in ARMED (tau 0: the filter approaches the static residual as 1 - (1 - a)^k,
 * a = 1 - exp(-K dt)) and in RUNNING, where it is the f_d of the compensation; DISARM forgets
 * it, the next ARM starts again from 0. */
static void test_observer_runs_on_the_firmware_inputs_and_resets_on_arm(void)
{
    float state[VEHICLE_OBSERVER_STATE], f_ref[VEHICLE_N_BODY], tau_prev[UVMS_N_R];
    float first[VEHICLE_N_BODY];
    const float a = 1.0f - expf(-UVMSF_FIRMWARE_OBSERVER_BANDWIDTH / UVMSF_CONTROL_RATE_HZ);
    int round, k, i;
    setup_idle_observer((uint8_t)UVMSF_DISTURBANCE_OBSERVER_N_STEPS);
    FW_CHECK_EQ_INT(g_out.disturbance_source, VEHICLE_DISTURBANCE_OBSERVER);
    for (i = 0; i < VEHICLE_N_BODY; ++i) {
        FW_CHECK(g_out.telemetry.f_d_hat[i] == 0.0f); /* IDLE: not running */
    }
    /* At rest with tau = 0 the residual is 0 (the model is in equilibrium there): joint rates
     * (held, not integrated) give the damping terms of n_hat, i.e. a residual to estimate. */
    for (i = 0; i < UVMS_N_U; ++i) {
        g_in.joints[i].rate_rad_s = 0.05f * (float)(i + 1);
    }
    vary_feedback_torques(&g_in, 0); /* held while ARMED: a constant residual */
    for (round = 0; round < 2; ++round) {
        vts_command(&g_app, &g_in, VEHICLE_CMD_ARM, &g_out);
        FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_ARMED);
        memset(state, 0, sizeof state); /* the first call's state: the rates of the ARM period */
        for (i = 0; i < UVMS_N_U; ++i) {
            state[i] = g_in.joints[i].rate_rad_s;
        }
        observer_wrench(&g_out, tau_prev);
        for (i = 0; i < VEHICLE_N_BODY; ++i) {
            FW_CHECK(g_out.telemetry.f_d_hat[i] == 0.0f);
        }
        for (k = 1; k <= 40; ++k) {
            vehicle_app_period(&g_app, &g_in, &g_out);
            observer_joints(&g_in, tau_prev);
            observer_reference(g_out.telemetry.q_all, &g_in, tau_prev, state, f_ref);
            observer_wrench(&g_out, tau_prev);
            FW_CHECK(same(g_out.telemetry.f_d_hat, f_ref, VEHICLE_N_BODY));
            if (k == 1) {
                if (round == 0) {
                    memcpy(first, f_ref, sizeof first);
                } else {
                    FW_CHECK(same(first, f_ref, VEHICLE_N_BODY)); /* nothing left of round 0 */
                }
            }
        }
        /* the low pass: f_40 = (1 - (1 - a)^40) f_meas and f_1 = a f_meas */
        for (i = 0; i < 2; ++i) {
            float f_meas = first[i] / a;
            float expect = (1.0f - powf(1.0f - a, 40.0f)) * f_meas;
            FW_CHECK(fabsf(f_meas) > 1e-3f);
            FW_CHECK(fabsf(g_out.telemetry.f_d_hat[i] - expect) <= 1e-4f * fabsf(f_meas));
        }
        for (i = 2; i < VEHICLE_N_BODY; ++i) {
            FW_CHECK(g_out.telemetry.f_d_hat[i] == 0.0f);
        }
        if (round == 0) {
            vts_command(&g_app, &g_in, VEHICLE_CMD_DISARM, &g_out);
            FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_IDLE);
            for (i = 0; i < VEHICLE_N_BODY; ++i) {
                FW_CHECK(g_out.telemetry.f_d_hat[i] == 0.0f);
            }
        }
    }
    vts_command(&g_app, &g_in, VEHICLE_CMD_START, &g_out);
    observer_joints(&g_in, tau_prev);
    observer_reference(g_out.telemetry.q_all, &g_in, tau_prev, state, f_ref);
    observer_wrench(&g_out, tau_prev);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_RUNNING);
    for (k = 0; k < 100; ++k) {
        track();
        vary_feedback_torques(&g_in, k);
        vehicle_app_period(&g_app, &g_in, &g_out);
        observer_joints(&g_in, tau_prev);
        observer_reference(g_out.telemetry.q_all, &g_in, tau_prev, state, f_ref);
        observer_wrench(&g_out, tau_prev);
        FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_RUNNING);
        FW_CHECK(same(g_out.telemetry.f_d_hat, f_ref, VEHICLE_N_BODY));
        FW_CHECK(same(g_out.telemetry.f_d, f_ref, VEHICLE_N_BODY)); /* what was compensated */
    }
}

/* The default, sliced: an evaluation opens at a period's configuration, rates and the mean
 * tau_r since the last one, over dt = their number of periods; 4 steps a period, so its result
 * is the estimate from the period of its last step (ceil(N_STEPS / 4) periods later) until the
 * next result; exactly the one-shot kernel's at the held inputs. */
static void test_observer_sliced_over_periods(void)
{
    const int every = (UVMSF_DISTURBANCE_OBSERVER_N_STEPS + 3) / 4;
    float state[VEHICLE_OBSERVER_STATE], f_ref[VEHICLE_N_BODY], f_now[VEHICLE_N_BODY];
    float tau_sum[UVMS_N_R], tau_mean[UVMS_N_R], tau_now[UVMS_N_R], q_cap[UVMS_N_ALL];
    float dt_cap = 0.0f;
    vehicle_inputs cap;
    int k, i, n = 0, updates = 0;
    FW_CHECK(every > 1);
    setup_idle_observer(4u);
    for (i = 0; i < UVMS_N_U; ++i) {
        g_in.joints[i].rate_rad_s = 0.05f * (float)(i + 1); /* a residual (see above) */
    }
    vts_command(&g_app, &g_in, VEHICLE_CMD_ARM, &g_out); /* the reset: the rates only */
    memset(state, 0, sizeof state);
    for (i = 0; i < UVMS_N_U; ++i) {
        state[i] = g_in.joints[i].rate_rad_s;
    }
    memset(tau_sum, 0, sizeof tau_sum);
    observer_wrench(&g_out, tau_sum); /* the ARM period's (0) */
    n = 1;
    memset(f_now, 0, sizeof f_now);
    /* j = 0: the START period, which opens the first evaluation (over the ARM period) */
    for (k = 0; k < 10 * every; ++k) {
        if (k == 0) {
            g_in.op.command = VEHICLE_CMD_START;
        } else {
            track();
            g_in.joints[0].rate_rad_s = 0.01f * (float)(k % 5); /* varying rates */
        }
        vary_feedback_torques(&g_in, k);
        vehicle_app_period(&g_app, &g_in, &g_out);
        g_in.op.command = VEHICLE_CMD_NONE;
        FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_RUNNING);
        for (i = 0; i < VEHICLE_N_JOINTS; ++i) { /* the feedback: the last period's torques */
            tau_sum[VEHICLE_N_BODY + i] += g_in.joints[i].torque_nm;
        }
        if (k % every == 0) { /* capture */
            for (i = 0; i < UVMS_N_R; ++i) {
                tau_mean[i] = tau_sum[i] / (float)n;
            }
            dt_cap = (float)n / UVMSF_CONTROL_RATE_HZ;
            memcpy(q_cap, g_out.telemetry.q_all, sizeof q_cap);
            cap = g_in;
            memset(tau_sum, 0, sizeof tau_sum);
            n = 0;
        }
        if (k % every == every - 1) { /* last step: the result */
            observer_reference_dt(q_cap, &cap, tau_mean, state, dt_cap, f_ref);
            memcpy(f_now, f_ref, sizeof f_now);
            ++updates;
        }
        observer_wrench(&g_out, tau_now);
        for (i = 0; i < VEHICLE_N_BODY; ++i) {
            tau_sum[i] += tau_now[i];
        }
        ++n;
        FW_CHECK(same(g_out.telemetry.f_d_hat, f_now, VEHICLE_N_BODY));
        FW_CHECK(same(g_out.telemetry.f_d, f_now, VEHICLE_N_BODY));
    }
    FW_CHECK_EQ_INT(updates, 10);
    FW_CHECK(fabsf(f_now[0]) > 1e-3f || fabsf(f_now[1]) > 1e-3f);
}

/* The estimate is held at the end of the turn: it changes while the desired valve speed is
 * above observer_hold_speed (or before the valve has been that fast: the start of the turn),
 * and from the period after the speed falls below it on the way to rest it stays exactly as
 * it was, through DONE; the next ARM runs it again. */
static void test_observer_estimate_held_at_the_end_of_the_turn(void)
{
    const float ramp_time = 3.0f; /* params/default.toml task.ramp_time */
    const float dt = 0.01f;
    const int n = (int)((ramp_time + UVMSF_VALVE_TURN / UVMSF_PEAK_SPEED) / dt) + 50;
    float held[VEHICLE_N_BODY], last_valve_d = 0.0f;
    bool fast = false, slow_again = false;
    int k, i, changes_before = 0, changes_after = 0, held_periods = 0;
    vehicle_config cfg;
    (void)vts_closed_configuration(g_q0);
    vehicle_config_default(&cfg);
    cfg.dt = dt;
    cfg.observer_steps_per_period = (uint8_t)UVMSF_DISTURBANCE_OBSERVER_N_STEPS;
    FW_CHECK(cfg.observer_hold_speed > 0.0f && cfg.observer_hold_speed < UVMSF_PEAK_SPEED);
    FW_CHECK(vehicle_app_init(&g_app, &cfg));
    vts_healthy_inputs(g_q0, &g_in);
    vts_run(&g_app, &g_in, 3, &g_out);
    g_in.op.source_received = true;
    g_in.op.disturbance_source = VEHICLE_DISTURBANCE_OBSERVER;
    vts_command(&g_app, &g_in, VEHICLE_CMD_ARM, &g_out);
    g_in.op.source_received = false;
    vts_command(&g_app, &g_in, VEHICLE_CMD_START, &g_out);
    last_valve_d = g_app.q_all_d[UVMS_IDX_VALVE];
    memcpy(held, g_out.telemetry.f_d_hat, sizeof held);
    for (k = 0; k < n + 100; ++k) {
        float speed;
        track();
        vary_feedback_torques(&g_in, k); /* a residual that changes every period */
        vehicle_app_period(&g_app, &g_in, &g_out);
        FW_CHECK(g_out.state == VEHICLE_STATE_RUNNING || g_out.state == VEHICLE_STATE_DONE);
        if (slow_again) { /* the speed fell below the hold speed last period or before */
            changes_after += !same(g_out.telemetry.f_d_hat, held, VEHICLE_N_BODY);
            ++held_periods;
        } else {
            changes_before += !same(g_out.telemetry.f_d_hat, held, VEHICLE_N_BODY);
        }
        memcpy(held, g_out.telemetry.f_d_hat, sizeof held);
        speed = fabsf(g_app.q_all_d[UVMS_IDX_VALVE] - last_valve_d) / dt;
        last_valve_d = g_app.q_all_d[UVMS_IDX_VALVE];
        fast = fast || speed >= cfg.observer_hold_speed;
        slow_again = slow_again || (fast && speed < cfg.observer_hold_speed) ||
                     g_out.state == VEHICLE_STATE_DONE;
    }
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_DONE);
    FW_CHECK(fast && slow_again);
    FW_CHECK(changes_before > n / 2);
    FW_CHECK(held_periods > 100);
    FW_CHECK_EQ_INT(changes_after, 0);
    for (i = 0; i < 2; ++i) {
        FW_CHECK(fabsf(held[i]) > 1e-3f); /* an estimate, not the reset's 0 */
    }
    /* DISARM and ARM: it runs again. */
    vts_command(&g_app, &g_in, VEHICLE_CMD_DISARM, &g_out);
    vts_run(&g_app, &g_in, g_app.cfg.fault_ramp_periods + 2, &g_out);
    vts_command(&g_app, &g_in, VEHICLE_CMD_ARM, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_ARMED);
    vehicle_app_period(&g_app, &g_in, &g_out);
    vary_feedback_torques(&g_in, 3);
    memcpy(held, g_out.telemetry.f_d_hat, sizeof held);
    vehicle_app_period(&g_app, &g_in, &g_out);
    FW_CHECK(!same(g_out.telemetry.f_d_hat, held, VEHICLE_N_BODY));
}

/* The compensation uses the estimate: the same period with the estimate zeroed gives another
 * command (vehicle-only mode: the wrench moves by exactly -f_d_hat). */
static void test_observer_estimate_is_compensated(void)
{
    vehicle_app zeroed;
    vehicle_outputs out_zeroed;
    int i;
    setup_idle();
    g_in.op.command = VEHICLE_CMD_SET_MODE;
    g_in.op.mode = UVMS_MODE_VEHICLE_COMPENSATION;
    g_in.op.source_received = true;
    g_in.op.disturbance_source = VEHICLE_DISTURBANCE_OBSERVER;
    vehicle_app_period(&g_app, &g_in, &g_out);
    g_in.op.command = VEHICLE_CMD_NONE;
    g_in.op.source_received = false;
    for (i = 0; i < UVMS_N_U; ++i) {
        g_in.joints[i].rate_rad_s = 0.05f * (float)(i + 1); /* a residual (see above) */
    }
    vts_command(&g_app, &g_in, VEHICLE_CMD_ARM, &g_out);
    vts_run(&g_app, &g_in, 20, &g_out);
    vts_command(&g_app, &g_in, VEHICLE_CMD_START, &g_out);
    for (i = 0; i < 5; ++i) {
        track();
        vehicle_app_period(&g_app, &g_in, &g_out);
    }
    track();
    zeroed = g_app;
    zeroed.disturbance_source = VEHICLE_DISTURBANCE_ZERO;
    vehicle_app_period(&g_app, &g_in, &g_out);
    vehicle_app_period(&zeroed, &g_in, &out_zeroed);
    FW_CHECK(fabsf(g_out.telemetry.f_d_hat[0]) > 1e-3f || fabsf(g_out.telemetry.f_d_hat[1]) > 1e-3f);
    for (i = 0; i < VEHICLE_N_BODY; ++i) {
        FW_CHECK(out_zeroed.telemetry.f_d[i] == 0.0f);
        FW_CHECK(g_out.wrench[i] == out_zeroed.wrench[i] - g_out.telemetry.f_d_hat[i]);
    }
}

/* An observer kernel status other than UVMS_OK is the kernel failsafe: unsliced in the period
 * of the failing evaluation; sliced (the default) when the next evaluation opens, i.e. within
 * ceil(N_STEPS / steps per period) periods (the inputs are checked when it opens). */
static void test_observer_failure_is_a_kernel_fault(void)
{
    const int every = (UVMSF_DISTURBANCE_OBSERVER_N_STEPS + 3) / 4;
    int i, round, k;
    for (round = 0; round < 2; ++round) {
        setup_idle_observer(round == 0 ? (uint8_t)UVMSF_DISTURBANCE_OBSERVER_N_STEPS : 4u);
        vts_command(&g_app, &g_in, VEHICLE_CMD_ARM, &g_out);
        vts_command(&g_app, &g_in, VEHICLE_CMD_START, &g_out);
        for (i = 0; i < 5; ++i) {
            track();
            vehicle_app_period(&g_app, &g_in, &g_out);
        }
        FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_RUNNING);
        g_app.cfg.observer_bandwidth = -1.0f; /* outside the kernel's domain */
        for (k = 1; k <= every; ++k) {
            track();
            vehicle_app_period(&g_app, &g_in, &g_out);
            if (g_out.state != VEHICLE_STATE_RUNNING) {
                break;
            }
        }
        FW_CHECK(k <= (round == 0 ? 1 : every));
        FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_FAULTED);
        FW_CHECK((g_out.faults & VEHICLE_FAULT_KERNEL) != 0u);
        FW_CHECK_EQ_INT(g_out.telemetry.kernel_status, UVMS_ERR_INVALID_INPUT);
        for (i = 0; i < VEHICLE_N_BODY; ++i) {
            FW_CHECK(g_out.wrench[i] == 0.0f);
            FW_CHECK(g_out.telemetry.f_d_hat[i] == 0.0f);
        }
    }
}

/* Under the compensated disturbance the body wrench goes through the thruster allocation: the
 * ESCs leave neutral and, once the tilts have settled (no rate limit, no saturation this
 * period), the allocated thrusts give the demanded wrench to float round-off (1e-3 N, N m). Idle and armed keep every ESC at neutral. */
static void test_running_drives_the_thrusters_with_the_wrench(void)
{
    const uint32_t unsettled = THRUSTER_ALLOC_SATURATED | THRUSTER_ALLOC_TILT_RATE_LIMITED |
                               THRUSTER_ALLOC_TILT_AT_LIMIT | THRUSTER_ALLOC_THRUST_CLIPPED;
    int i, k, settled = 0;
    setup_armed();
    FW_CHECK(thrust_zero(&g_out));
    setup_running_as(5, true);
    FW_CHECK(!thrust_zero(&g_out));
    for (k = 0; k < 400; ++k) {
        track();
        add_disturbance(&g_in);
        vehicle_app_period(&g_app, &g_in, &g_out);
        FW_CHECK((g_out.flags & VEHICLE_FLAG_THRUST_SATURATED) == 0u);
        if ((g_out.telemetry.alloc_flags & unsettled) != 0u) {
            continue;
        }
        ++settled;
        for (i = 0; i < VEHICLE_N_BODY; ++i) {
            if (!FW_CHECK_NEAR(g_out.telemetry.thrust_wrench[i], g_out.wrench[i], 1e-3f)) {
                return;
            }
        }
    }
    /* Measured here: 156 of 400 periods settled (the wrench turns along the task, and the
     * tilts follow at their rate limit), |X| + |Y| + |N| = 5.8 at the end. */
    FW_CHECK(settled > 100);
    FW_CHECK(fabsf(g_out.wrench[0]) + fabsf(g_out.wrench[1]) + fabsf(g_out.wrench[5]) > 2.0f);
}

/* A wrench beyond the vehicle's capacity is flagged (VEHICLE_FLAG_THRUST_SATURATED) and every
 * pulse stays in range. */
static void test_a_wrench_beyond_capacity_is_flagged(void)
{
    int k;
    setup_running_as(5, true);
    for (k = 0; k < 50; ++k) {
        track();
        add_disturbance(&g_in);
        g_in.disturbance.f_d[0] = 1e4f; /* far beyond Table 2's surge capacity */
        vehicle_app_period(&g_app, &g_in, &g_out);
        FW_CHECK(vts_outputs_in_range(&g_out, UVMSF_JOINT_CAPACITY));
    }
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_RUNNING);
    FW_CHECK((g_out.flags & VEHICLE_FLAG_THRUST_SATURATED) != 0u);
    FW_CHECK((g_out.telemetry.alloc_flags & THRUSTER_ALLOC_CAPACITY_CLIPPED) != 0u);
}

/* A joint angle reported wrapped by 2 pi (the bus sends -pi..pi) gives the same command. */
static void test_wrapped_angles_are_unwrapped(void)
{
    vehicle_app copy;
    vehicle_outputs a, b;
    vehicle_inputs wrapped;
    int i;
    setup_running(100);
    track();
    copy = g_app;
    vehicle_app_period(&g_app, &g_in, &a);
    wrapped = g_in;
    wrapped.joints[1].angle_rad -= 6.28318531f;
    wrapped.nav.eta[5] += 6.28318531f;
    vehicle_app_period(&copy, &wrapped, &b);
    FW_CHECK_EQ_INT(b.state, VEHICLE_STATE_RUNNING);
    for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
        FW_CHECK_NEAR(b.joints[i].torque_nm, a.joints[i].torque_nm, 2e-3f);
    }
}

/* Non-finite messages are dropped (and age like missing ones). */
static void test_nonfinite_messages_are_dropped(void)
{
    setup_running(20);
    track();
    g_in.joints[0].angle_rad = NAN;
    g_in.nav.nu[2] = INFINITY;
    g_in.disturbance.received = true;
    g_in.disturbance.f_d[3] = NAN;
    vehicle_app_period(&g_app, &g_in, &g_out);
    FW_CHECK((g_out.flags & VEHICLE_FLAG_INPUT_REJECTED) != 0u);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_RUNNING);
    FW_CHECK(vts_outputs_in_range(&g_out, UVMSF_JOINT_CAPACITY));
    FW_CHECK(isfinite(g_app.joints[0].angle) && g_app.f_d_measured[3] == 0.0f);
    vehicle_app_period(&g_app, &g_in, &g_out);
    FW_CHECK_EQ_INT(g_out.state, VEHICLE_STATE_FAULTED);
    FW_CHECK((g_out.faults & VEHICLE_FAULT_JOINT_TIMEOUT) != 0u);
}

/* xorshift32: reproducible pseudo-random inputs on every board. */
static uint32_t g_rng = 0x12345678u;
static uint32_t rnd(void)
{
    g_rng ^= g_rng << 13;
    g_rng ^= g_rng >> 17;
    g_rng ^= g_rng << 5;
    return g_rng;
}

static float wild(float nominal)
{
    static const float specials[6] = {0.0f, 1e38f, -1e38f, 1e-38f, 3.0e4f, -7.0f};
    uint32_t r = rnd() % 16u;
    if (r == 0u) {
        return NAN;
    }
    if (r == 1u) {
        return (rnd() & 1u) ? INFINITY : -INFINITY;
    }
    if (r == 2u) {
        return specials[rnd() % 6u];
    }
    return nominal + ((float)(rnd() % 2001u) - 1000.0f) * 1e-5f;
}

/* Whatever arrives, nothing non-finite or out of range leaves: 2000 periods of random
 * commands, dropouts, special values and settings, checked every period. */
static void test_no_input_drives_an_output_out_of_range(void)
{
    int k, i, bad = 0;
    setup_idle();
    for (k = 0; k < 2000; ++k) {
        vehicle_inputs in;
        vts_healthy_inputs(g_app.state == VEHICLE_STATE_RUNNING ? g_app.q_all_d : g_q0, &in);
        for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
            in.joints[i].received = (rnd() % 50u) != 0u;
            in.joints[i].angle_rad = wild(in.joints[i].angle_rad);
            in.joints[i].rate_rad_s = wild(0.0f);
            in.joints[i].torque_nm = wild(0.0f);
            in.joints[i].fault = (rnd() % 400u) == 0u;
        }
        for (i = 0; i < VEHICLE_N_BODY; ++i) {
            in.nav.eta[i] = wild(in.nav.eta[i]);
            in.nav.nu[i] = wild(0.0f);
            in.disturbance.f_d[i] = wild(5.0f);
        }
        in.disturbance.received = (rnd() & 1u) != 0u;
        in.op.command = (uint8_t)(rnd() % 8u);
        in.op.mode = (uint8_t)(rnd() % 4u);
        in.op.source_received = (rnd() % 10u) == 0u;
        in.op.disturbance_source = (uint8_t)(rnd() % 3u);
        in.op.gains_received[rnd() % 3u] = (rnd() % 10u) == 0u;
        for (i = 0; i < UVMS_N_U; ++i) {
            in.op.kp[i] = wild(300.0f);
            in.op.kd[i] = wild(20.0f);
        }
        in.op.weights_received = (rnd() % 20u) == 0u;
        for (i = 0; i < UVMS_N_R; ++i) {
            in.op.weights[i] = wild(2.0f);
        }
        vehicle_app_period(&g_app, &in, &g_out);
        bad += !vts_outputs_in_range(&g_out, UVMSF_JOINT_CAPACITY);
        bad += !vehicle_all_finite(g_out.telemetry.q_all, UVMS_N_ALL);
        bad += !vehicle_all_finite(g_out.telemetry.tau_r, UVMS_N_R);
        bad += !isfinite(g_out.telemetry.residual) || !isfinite(g_out.telemetry.valve_rate);
    }
    FW_CHECK_EQ_INT(bad, 0);
}

static void test_invalid_config_is_replaced_by_the_default(void)
{
    vehicle_config c;
    vehicle_config_default(&c);
    c.dt = NAN;
    FW_CHECK(!vehicle_app_init(&g_app, &c));
    FW_CHECK(g_app.cfg.dt == 1.0f / UVMSF_CONTROL_RATE_HZ);
    vehicle_config_default(&c);
    c.fault_ramp_periods = 0u;
    FW_CHECK(!vehicle_app_init(&g_app, &c));
    FW_CHECK(g_app.cfg.fault_ramp_periods > 0u);
    vehicle_config_default(&c);
    c.fault_ramp_periods = 7u;
    FW_CHECK(vehicle_app_init(&g_app, &c));
    FW_CHECK_EQ_INT(g_app.cfg.fault_ramp_periods, 7);
    vehicle_config_default(&c);
    c.observer_bandwidth = 0.0f;
    FW_CHECK(!vehicle_app_init(&g_app, &c));
    FW_CHECK(g_app.cfg.observer_bandwidth == UVMSF_FIRMWARE_OBSERVER_BANDWIDTH);
    vehicle_config_default(&c);
    c.observer_steps_per_period = 0u;
    FW_CHECK(!vehicle_app_init(&g_app, &c));
    FW_CHECK(g_app.cfg.observer_steps_per_period > 0u);
    vehicle_config_default(&c);
    c.observer_hold_speed = NAN;
    FW_CHECK(!vehicle_app_init(&g_app, &c));
    c.observer_hold_speed = -1.0f;
    FW_CHECK(!vehicle_app_init(&g_app, &c));
    FW_CHECK(g_app.cfg.observer_hold_speed > 0.0f);
    c.observer_hold_speed = 0.0f; /* valid: held in DONE only */
    FW_CHECK(vehicle_app_init(&g_app, &c));
    vehicle_config_default(&c);
    c.valve_friction[2] = 0.0f;
    FW_CHECK(!vehicle_app_init(&g_app, &c));
    FW_CHECK(g_app.cfg.valve_friction[2] > 0.0f);
}

static const fw_test_case k_tests[] = {
    FW_TEST(test_start_up_is_idle_and_disables_the_joints),
    FW_TEST(test_healthy_idle_is_ready),
    FW_TEST(test_arm_enables_joints_with_zero_torque),
    FW_TEST(test_arm_is_refused_unless_ready),
    FW_TEST(test_arm_is_refused_when_the_kernels_would_fail),
    FW_TEST(test_disarm_from_armed_is_idle_at_once),
    FW_TEST(test_start_is_bumpless_and_runs_the_task),
    FW_TEST(test_start_is_refused_unless_armed),
    FW_TEST(test_start_is_refused_when_the_kernels_would_fail),
    FW_TEST(test_run_to_done_hold_and_disarm),
    FW_TEST(test_disarm_is_refused_while_running),
    FW_TEST(test_failsafe_joint_timeout),
    FW_TEST(test_failsafe_joint_error),
    FW_TEST(test_failsafe_joint_hash),
    FW_TEST(test_failsafe_kernel_status),
    FW_TEST(test_failsafe_nav_timeout),
    FW_TEST(test_failsafe_stop),
    FW_TEST(test_failsafe_closure),
    FW_TEST(test_one_lost_feedback_is_not_a_fault),
    FW_TEST(test_failsafe_while_armed),
    FW_TEST(test_simultaneous_failures_latch_both),
    FW_TEST(test_torques_are_clipped_to_capacity),
    FW_TEST(test_settings_only_in_idle_and_armed),
    FW_TEST(test_measured_disturbance_is_compensated),
    FW_TEST(test_observer_runs_on_the_firmware_inputs_and_resets_on_arm),
    FW_TEST(test_observer_sliced_over_periods),
    FW_TEST(test_observer_estimate_held_at_the_end_of_the_turn),
    FW_TEST(test_observer_estimate_is_compensated),
    FW_TEST(test_observer_failure_is_a_kernel_fault),
    FW_TEST(test_running_drives_the_thrusters_with_the_wrench),
    FW_TEST(test_a_wrench_beyond_capacity_is_flagged),
    FW_TEST(test_wrapped_angles_are_unwrapped),
    FW_TEST(test_nonfinite_messages_are_dropped),
    FW_TEST(test_no_input_drives_an_output_out_of_range),
    FW_TEST(test_invalid_config_is_replaced_by_the_default),
};

int main(void)
{
    return fw_test_main("vehicle_app", k_tests, FW_TEST_COUNT(k_tests));
}
