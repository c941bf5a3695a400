/* Unit tests of the joint core (joint/joint_core.h): every branch of the sensor processing,
 * the command checks, the state machine, each latched error and the ramp to 0, on synthetic
 * samples (no plant). The closed loop against the joint plant is test_joint_loop.c. */
#include <math.h>
#include <string.h>

#include "fw/fw_test.h"
#include "joint/joint_core.h"
#include "joint_test_support.h"

#define PI_F 3.14159265358979f

static joint_core g_c;

static const uvms_joint_calibration *cal0(void)
{
    return joint_calibration(0);
}

static joint_board_sample at(float torque, float angle)
{
    return jt_sample(&g_c.cal, torque, angle, 0u);
}

/* Initialised, one sample taken, enabled, duty 0. */
static void start_enabled(const uvms_joint_calibration *cal)
{
    joint_board_sample s;
    FW_CHECK(joint_core_init(&g_c, cal, NULL));
    s = at(0.0f, 0.0f);
    FW_CHECK_EQ_INT(joint_core_step(&g_c, &s), 0);
    FW_CHECK(joint_core_enable(&g_c, true));
}

/* Enabled with a torque error of 2 N m held for @p periods: the duty climbs at the slew rate.
 * The reading toggles by one count (sensor noise) so that it is never "stuck". Returns the
 * last loop-sign duty. */
static int32_t drive(uint32_t periods)
{
    uint32_t k;
    for (k = 0; k < periods; ++k) {
        joint_board_sample s = at(0.0f, 0.0f);
        s.torque_adc += (int32_t)(k & 1u);
        (void)joint_core_command_torque(&g_c, 2.0f);
        (void)joint_core_step(&g_c, &s);
    }
    return g_c.duty;
}

/* The ramp of JOINT_FAULT_RAMP_PERIODS: the step that sees the cause (or the first step after
 * a cause latched between steps) writes at most half of the previous duty, the next one 0. */
static void check_ramp(int32_t before, int32_t first, int32_t second)
{
    int32_t mag = before < 0 ? -before : before;
    int32_t m1 = first < 0 ? -first : first;
    FW_CHECK(mag > 0);
    FW_CHECK(m1 <= mag / 2);
    FW_CHECK(first == 0 || (first > 0) == (before > 0));
    FW_CHECK_EQ_INT(second, 0);
}

static void test_calibration_table_by_module_index(void)
{
    uint8_t m;
    for (m = 0; m < UVMS_JOINT_COUNT; ++m) {
        FW_CHECK(joint_calibration(m) != NULL);
    }
    FW_CHECK(joint_calibration(UVMS_JOINT_COUNT) == NULL);
    FW_CHECK(joint_calibration(255) == NULL);
    FW_CHECK_EQ_INT(joint_calibration(UVMS_JOINT_ENTRY_C2)->bus, UVMS_JOINT_BUS_CLAMPING);
    FW_CHECK_EQ_INT(joint_calibration(UVMS_JOINT_ENTRY_C2)->node_id, 2);
}

static void test_unusable_calibrations_are_refused_and_inert(void)
{
    uvms_joint_calibration bad;
    joint_core_options o = joint_core_default_options();
    joint_board_sample s;
    FW_CHECK(!joint_core_init(&g_c, NULL, NULL));
    bad = *cal0();
    bad.encoder_counts_per_rev = 0;
    FW_CHECK(!joint_core_init(&g_c, &bad, NULL));
    bad = *cal0();
    bad.encoder_direction = 2;
    FW_CHECK(!joint_core_init(&g_c, &bad, NULL));
    bad = *cal0();
    bad.motor_direction = 0;
    FW_CHECK(!joint_core_init(&g_c, &bad, NULL));
    bad = *cal0();
    bad.duty_limit = UVMS_JOINT_DUTY_FULL_SCALE + 1;
    FW_CHECK(!joint_core_init(&g_c, &bad, NULL));
    bad = *cal0();
    bad.duty_slew = -1;
    FW_CHECK(!joint_core_init(&g_c, &bad, NULL));
    bad = *cal0();
    bad.command_timeout_periods = 0;
    FW_CHECK(!joint_core_init(&g_c, &bad, NULL));
    bad = *cal0();
    bad.pi_kp = NAN;
    FW_CHECK(!joint_core_init(&g_c, &bad, NULL));
    bad = *cal0();
    bad.torque_rate_gain = -0.1f;
    FW_CHECK(!joint_core_init(&g_c, &bad, NULL));
    bad = *cal0();
    bad.torque_rate_gain = INFINITY;
    FW_CHECK(!joint_core_init(&g_c, &bad, NULL));
    bad = *cal0();
    bad.over_torque = 0.0f;
    FW_CHECK(!joint_core_init(&g_c, &bad, NULL));
    o.back_emf_feedforward = 1.5f;
    FW_CHECK(!joint_core_init(&g_c, cal0(), &o));
    /* An inert core never drives and takes no command. */
    s = jt_sample(cal0(), 0.0f, 0.0f, 0u);
    FW_CHECK_EQ_INT(joint_core_step(&g_c, &s), 0);
    FW_CHECK_EQ_INT(g_c.state, JOINT_STATE_FAULT);
    FW_CHECK(!joint_core_enable(&g_c, true));
    FW_CHECK_EQ_INT(joint_core_command_torque(&g_c, 1.0f), JOINT_COMMAND_REJECTED);
    joint_core_clear_errors(&g_c, JOINT_ERR_ALL);
    FW_CHECK_EQ_INT(joint_core_step(&g_c, &s), 0);
}

static void test_starts_in_init_then_disabled(void)
{
    joint_board_sample s;
    FW_CHECK(joint_core_init(&g_c, cal0(), NULL));
    FW_CHECK_EQ_INT(g_c.state, JOINT_STATE_INIT);
    FW_CHECK(!joint_core_enable(&g_c, true)); /* no sample yet */
    s = at(0.0f, 0.0f);
    FW_CHECK_EQ_INT(joint_core_step(&g_c, &s), 0);
    FW_CHECK_EQ_INT(g_c.state, JOINT_STATE_DISABLED);
    FW_CHECK(joint_core_enable(&g_c, true));
    FW_CHECK_EQ_INT(g_c.state, JOINT_STATE_ENABLED);
    FW_CHECK(joint_core_enable(&g_c, true)); /* again: no effect */
    FW_CHECK_EQ_INT(g_c.errors, 0);
}

static void test_torque_and_angle_scaling(void)
{
    uvms_joint_calibration k = *joint_calibration(UVMS_JOINT_ENTRY_C2); /* encoder reversed */
    joint_board_sample s;
    FW_CHECK(joint_core_init(&g_c, &k, NULL));
    s.torque_adc = 2100;
    s.encoder_count = k.encoder_zero_counts - 1000; /* dir -1: + angle */
    s.hw_faults = 0u;
    (void)joint_core_step(&g_c, &s);
    FW_CHECK_NEAR(g_c.sensed_torque_nm, (2100.0f - k.torque_offset_counts) * k.torque_gain,
                  1e-5f);
    FW_CHECK_NEAR(g_c.angle_rad, 1000.0f * 2.0f * PI_F / 131072.0f, 1e-6f);
    /* Half a turn away wraps to -pi..pi; a count beyond it lands on the other side. */
    s.encoder_count = k.encoder_zero_counts;
    FW_CHECK(joint_core_init(&g_c, &k, NULL));
    (void)joint_core_step(&g_c, &s);
    FW_CHECK_NEAR(g_c.angle_rad, 0.0f, 1e-9f);
    FW_CHECK(joint_core_init(&g_c, &k, NULL));
    s.encoder_count = k.encoder_zero_counts + 65536 + 10; /* dir -1 */
    (void)joint_core_step(&g_c, &s);
    FW_CHECK(g_c.angle_rad > 3.14f && g_c.angle_rad <= PI_F + 1e-6f);
    /* Sensor mounted reversed (negative gain, W2): counts above the offset are - torque. */
    FW_CHECK(joint_core_init(&g_c, joint_calibration(UVMS_JOINT_ENTRY_W2), NULL));
    s.torque_adc = 2100;
    s.encoder_count = 0;
    (void)joint_core_step(&g_c, &s);
    FW_CHECK(g_c.sensed_torque_nm < 0.0f);
}

static void test_encoder_count_wraps_modulo_2_32(void)
{
    uvms_joint_calibration k = *cal0();
    joint_board_sample s;
    k.encoder_zero_counts = 0;
    FW_CHECK(joint_core_init(&g_c, &k, NULL));
    s.torque_adc = 2061;
    s.hw_faults = 0u;
    s.encoder_count = (int32_t)0xFFFFFFF0u;
    (void)joint_core_step(&g_c, &s);
    s.encoder_count = 0x10; /* +32 counts across the wrap: motion, not a jump */
    (void)joint_core_step(&g_c, &s);
    FW_CHECK_EQ_INT(g_c.errors, 0);
    FW_CHECK(g_c.velocity_rad_s > 0.0f);
    FW_CHECK_NEAR(g_c.angle_rad, 16.0f * 2.0f * PI_F / 131072.0f, 1e-6f);
}

static void test_velocity_filter_converges_to_the_rate(void)
{
    /* 3 counts per period = 3 * 2 pi / 131072 / 1e-4 s = 1.438 rad/s; after 0.5 s (10 time
     * constants of the 20 Hz filter) the estimate is within 1e-4 of it. */
    int k;
    joint_board_sample s;
    FW_CHECK(joint_core_init(&g_c, cal0(), NULL));
    s.torque_adc = 2061;
    s.hw_faults = 0u;
    for (k = 0; k < 5000; ++k) {
        s.encoder_count = cal0()->encoder_zero_counts + 3 * k;
        (void)joint_core_step(&g_c, &s);
    }
    FW_CHECK_NEAR(g_c.velocity_rad_s, 3.0f * 2.0f * PI_F / 131072.0f / 1e-4f, 2e-4f);
}

/* Closed form of the Dahl recurrence after moving monotonically by dtheta from F0. */
static float dahl_closed_form(float f0, float dtheta, float sigma0, float tc)
{
    float s_tc = dtheta > 0.0f ? tc : -tc;
    return s_tc + (f0 - s_tc) * expf(-sigma0 * fabsf(dtheta) / tc);
}

static void test_dahl_update_is_exact_for_any_step(void)
{
    /* 40 counts in one period equal 40 periods of one count (the update is exact, float
     * rounding aside) and both equal the closed form; it saturates at +-Tc and reverses. */
    const uvms_joint_calibration *k = cal0();
    joint_core one;
    joint_board_sample s;
    float expect, rad = 40.0f * 2.0f * PI_F / 131072.0f;
    int i;
    s.torque_adc = 2061;
    s.hw_faults = 0u;
    FW_CHECK(joint_core_init(&one, k, NULL));
    FW_CHECK(joint_core_init(&g_c, k, NULL));
    s.encoder_count = 0;
    (void)joint_core_step(&one, &s);
    (void)joint_core_step(&g_c, &s);
    s.encoder_count = 40;
    (void)joint_core_step(&one, &s);
    for (i = 1; i <= 40; ++i) {
        s.encoder_count = i;
        (void)joint_core_step(&g_c, &s);
    }
    expect = dahl_closed_form(0.0f, rad, k->dahl_sigma0, k->dahl_tc);
    FW_CHECK_NEAR(one.dahl_nm, expect, 1e-5f);
    FW_CHECK_NEAR(g_c.dahl_nm, expect, 1e-5f);
    for (i = 41; i < 20000; i += 40) { /* 0.58 rad further: saturated at +Tc */
        s.encoder_count = i;
        (void)joint_core_step(&one, &s);
    }
    FW_CHECK_NEAR(one.dahl_nm, k->dahl_tc, 1e-5f);
    s.encoder_count -= 40; /* reversal: falls from +Tc by the closed form */
    (void)joint_core_step(&one, &s);
    FW_CHECK_NEAR(one.dahl_nm, dahl_closed_form(k->dahl_tc, -rad, k->dahl_sigma0, k->dahl_tc),
                  1e-5f);
    FW_CHECK_NEAR(one.seal_estimate_nm, one.dahl_nm + k->viscous_b * one.velocity_rad_s, 1e-6f);
}

static void test_loop_drives_toward_the_reference_at_the_slew_rate(void)
{
    int32_t d1, d2;
    start_enabled(cal0());
    FW_CHECK(cal0()->pi_kp * 2.0f > (float)cal0()->duty_slew); /* kp e beyond one slew step */
    d1 = drive(1);
    FW_CHECK_EQ_INT(d1, cal0()->duty_slew);
    FW_CHECK_NEAR(g_c.integrator, 0.0f, 0.0f); /* limited by the slew and e > 0: held */
    d2 = drive(1);
    FW_CHECK(d2 > d1 && d2 - d1 <= cal0()->duty_slew);
    FW_CHECK(g_c.integrator > 0.0f);
}

static void test_duty_limit_and_motor_direction(void)
{
    const uvms_joint_calibration *w2 = joint_calibration(UVMS_JOINT_ENTRY_W2); /* motor -1 */
    joint_board_sample s;
    int k, run = 0;
    int32_t hw = 0;
    start_enabled(w2);
    /* kp e = 420 counts, the integrator adds ki T e per period: at the limit within 1000
     * periods; stop after 50 periods there (before the saturation error). */
    for (k = 0; k < 3000 && run < 50; ++k) {
        s = at(0.0f, 0.0f);
        s.torque_adc += k & 1;
        (void)joint_core_command_torque(&g_c, 10.0f);
        hw = joint_core_step(&g_c, &s);
        FW_CHECK(hw >= -w2->duty_limit && hw <= w2->duty_limit);
        run = g_c.saturated ? run + 1 : 0;
    }
    FW_CHECK_EQ_INT(g_c.errors, 0);
    FW_CHECK_EQ_INT(g_c.duty, w2->duty_limit);
    FW_CHECK_EQ_INT(hw, -w2->duty_limit); /* mirrored phases: negative duty, + torque */
    FW_CHECK(g_c.saturated);
}

static void test_commands_limited_rejected_and_non_finite(void)
{
    int32_t before;
    start_enabled(cal0());
    FW_CHECK_EQ_INT(joint_core_command_torque(&g_c, 3.5f), JOINT_COMMAND_ACCEPTED);
    FW_CHECK_NEAR(g_c.torque_cmd, 3.5f, 0.0f);
    FW_CHECK(!g_c.cmd_limited);
    FW_CHECK_EQ_INT(joint_core_command_torque(&g_c, 12.0f), JOINT_COMMAND_LIMITED);
    FW_CHECK_NEAR(g_c.torque_cmd, UVMS_JOINT_CAPACITY_NM, 0.0f);
    FW_CHECK(g_c.cmd_limited);
    FW_CHECK_EQ_INT(joint_core_command_torque(&g_c, -20.0f), JOINT_COMMAND_LIMITED);
    FW_CHECK_NEAR(g_c.torque_cmd, -UVMS_JOINT_CAPACITY_NM, 0.0f);
    FW_CHECK_EQ_INT(g_c.errors, 0);
    before = drive(10);
    FW_CHECK_EQ_INT(joint_core_command_torque(&g_c, NAN), JOINT_COMMAND_REJECTED);
    FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_COMMAND_INVALID);
    FW_CHECK_NEAR(g_c.torque_cmd, 2.0f, 0.0f); /* the rejected value was not stored */
    {
        joint_board_sample s = at(0.0f, 0.0f);
        int32_t first = joint_core_step(&g_c, &s);
        int32_t second = joint_core_step(&g_c, &s);
        check_ramp(before, first, second);
    }
    start_enabled(cal0());
    FW_CHECK_EQ_INT(joint_core_command_torque(&g_c, INFINITY), JOINT_COMMAND_REJECTED);
    start_enabled(cal0());
    FW_CHECK_EQ_INT(joint_core_command_torque(&g_c, -INFINITY), JOINT_COMMAND_REJECTED);
    start_enabled(cal0());
    FW_CHECK_EQ_INT(joint_core_command_torque(&g_c, 20.001f), JOINT_COMMAND_REJECTED);
    FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_COMMAND_INVALID);
    FW_CHECK_EQ_INT(g_c.commands_rejected, 1);
}

static void test_command_timeout_after_the_calibrated_outer_periods(void)
{
    /* The last command before period 0; 5 outer periods x 20 = 100 periods later the timeout
     * latches and the duty ramps out in 2 periods. */
    joint_board_sample s = jt_sample(cal0(), 0.0f, 0.0f, 0u);
    uint32_t k, limit = (uint32_t)cal0()->command_timeout_periods * UVMS_JOINT_TORQUE_LOOPS_PER_OUTER;
    int32_t before = 0, first, second;
    start_enabled(cal0());
    (void)joint_core_command_torque(&g_c, 2.0f);
    for (k = 0; k < limit; ++k) {
        s.torque_adc = 2061 + (int32_t)(k & 1u);
        before = joint_core_step(&g_c, &s);
        FW_CHECK_EQ_INT(g_c.errors, 0);
    }
    FW_CHECK(before != 0);
    first = joint_core_step(&g_c, &s);
    FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_COMMAND_TIMEOUT);
    FW_CHECK_EQ_INT(g_c.state, JOINT_STATE_FAULT);
    second = joint_core_step(&g_c, &s);
    check_ramp(before, first, second);
    /* Disabled modules do not time out. */
    FW_CHECK(joint_core_init(&g_c, cal0(), NULL));
    for (k = 0; k < 3u * limit; ++k) {
        (void)joint_core_step(&g_c, &s);
    }
    FW_CHECK_EQ_INT(g_c.errors, 0);
}

static void test_a_command_every_outer_period_never_times_out(void)
{
    joint_board_sample s = jt_sample(cal0(), 0.0f, 0.0f, 0u);
    uint32_t k;
    start_enabled(cal0());
    for (k = 0; k < 5000u; ++k) {
        if (k % UVMS_JOINT_TORQUE_LOOPS_PER_OUTER == 0u) {
            (void)joint_core_command_torque(&g_c, 0.5f);
        }
        s.torque_adc = 2061 + (int32_t)(k & 1u);
        (void)joint_core_step(&g_c, &s);
    }
    FW_CHECK_EQ_INT(g_c.errors, 0);
    FW_CHECK_EQ_INT(g_c.state, JOINT_STATE_ENABLED);
}

static void test_torque_sensor_out_of_range(void)
{
    static const int32_t bad[] = {UVMS_JOINT_ADC_VALID_MIN - 1, UVMS_JOINT_ADC_VALID_MAX + 1, 0,
                                  4095};
    size_t i;
    for (i = 0; i < sizeof bad / sizeof bad[0]; ++i) {
        joint_board_sample s;
        int32_t before, first, second;
        start_enabled(cal0());
        before = drive(20);
        s = at(0.0f, 0.0f);
        s.torque_adc = bad[i];
        first = joint_core_step(&g_c, &s);
        FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_TORQUE_SENSOR_RANGE);
        second = joint_core_step(&g_c, &s);
        check_ramp(before, first, second);
    }
    /* The limits themselves are valid readings (over-torque set beyond them here). */
    {
        uvms_joint_calibration wide = *cal0();
        joint_board_sample s = at(0.0f, 0.0f);
        wide.over_torque = 25.0f;
        FW_CHECK(joint_core_init(&g_c, &wide, NULL));
        s.torque_adc = UVMS_JOINT_ADC_VALID_MIN;
        (void)joint_core_step(&g_c, &s);
        s.torque_adc = UVMS_JOINT_ADC_VALID_MAX;
        (void)joint_core_step(&g_c, &s);
        FW_CHECK_EQ_INT(g_c.errors, 0);
    }
    /* The board's missing-conversion flag. */
    {
        joint_board_sample s;
        int32_t before, first, second;
        start_enabled(cal0());
        before = drive(20);
        s = jt_sample(&g_c.cal, 0.0f, 0.0f, JOINT_HW_FAULT_ADC);
        first = joint_core_step(&g_c, &s);
        FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_TORQUE_SENSOR_RANGE);
        second = joint_core_step(&g_c, &s);
        check_ramp(before, first, second);
    }
}

static void test_torque_sensor_stuck_while_driving(void)
{
    joint_board_sample s;
    uint32_t k;
    int32_t before = 0, first, second;
    /* Identical reading, duty climbing by kp e = 120 counts: latches at JOINT_STUCK_PERIODS. */
    start_enabled(cal0());
    s = at(0.0f, 0.0f);
    for (k = 1; k < JOINT_STUCK_PERIODS; ++k) {
        (void)joint_core_command_torque(&g_c, 5.0f);
        before = joint_core_step(&g_c, &s);
        FW_CHECK_EQ_INT(g_c.errors, 0);
    }
    first = joint_core_step(&g_c, &s);
    FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_TORQUE_SENSOR_STUCK);
    second = joint_core_step(&g_c, &s);
    check_ramp(before, first, second);
    /* Identical reading with the duty still (steady loop, e = 0): never stuck. */
    start_enabled(cal0());
    for (k = 0; k < 4u * JOINT_STUCK_PERIODS; ++k) {
        (void)joint_core_command_torque(&g_c, g_c.sensed_torque_nm);
        (void)joint_core_step(&g_c, &s);
    }
    FW_CHECK_EQ_INT(g_c.errors, 0);
    FW_CHECK_EQ_INT(g_c.duty, 0);
    /* Disabled: not checked. */
    FW_CHECK(joint_core_init(&g_c, cal0(), NULL));
    for (k = 0; k < 2u * JOINT_STUCK_PERIODS; ++k) {
        (void)joint_core_step(&g_c, &s);
    }
    FW_CHECK_EQ_INT(g_c.errors, 0);
}

static void test_encoder_fault_flag_and_impossible_jump(void)
{
    joint_board_sample s;
    int32_t before, first, second;
    start_enabled(cal0());
    before = drive(20);
    s = at(0.0f, 0.0f);
    s.hw_faults = JOINT_HW_FAULT_ENCODER;
    first = joint_core_step(&g_c, &s);
    FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_ENCODER);
    second = joint_core_step(&g_c, &s);
    check_ramp(before, first, second);
    /* 63 counts in one period (30 rad/s) is motion; 64 is a fault. */
    FW_CHECK_EQ_INT(g_c.encoder_max_step, 63);
    start_enabled(cal0());
    before = drive(20);
    s = at(0.0f, 0.0f);
    s.encoder_count += 63;
    (void)joint_core_step(&g_c, &s);
    FW_CHECK_EQ_INT(g_c.errors, 0);
    before = g_c.duty;
    s.encoder_count -= 1;
    s.encoder_count += 65; /* +64 */
    first = joint_core_step(&g_c, &s);
    FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_ENCODER);
    second = joint_core_step(&g_c, &s);
    check_ramp(before, first, second);
    /* The step after the fault took its count as the new reference: the same count after
     * the clear is no jump, a count 5000 away is one again. */
    joint_core_clear_errors(&g_c, JOINT_ERR_ENCODER);
    (void)joint_core_step(&g_c, &s);
    FW_CHECK_EQ_INT(g_c.errors, 0);
    s.encoder_count += 5000;
    (void)joint_core_step(&g_c, &s);
    FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_ENCODER);
}

static void test_over_torque_needs_two_samples(void)
{
    joint_board_sample s, over;
    int32_t before, first, second;
    start_enabled(cal0());
    before = drive(20);
    over = at(cal0()->over_torque + 0.2f, 0.0f);
    s = at(0.0f, 0.0f);
    (void)joint_core_step(&g_c, &over); /* one sample: a glitch */
    (void)joint_core_step(&g_c, &s);
    (void)joint_core_step(&g_c, &over);
    FW_CHECK_EQ_INT(g_c.errors, 0);
    before = g_c.duty;
    first = joint_core_step(&g_c, &over);
    FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_OVER_TORQUE);
    second = joint_core_step(&g_c, &s);
    check_ramp(before, first, second);
    /* Negative direction, and while disabled too (an overloaded arm is reported at once). */
    FW_CHECK(joint_core_init(&g_c, cal0(), NULL));
    over = at(-cal0()->over_torque - 0.2f, 0.0f);
    (void)joint_core_step(&g_c, &over);
    (void)joint_core_step(&g_c, &over);
    FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_OVER_TORQUE);
}

static void test_sustained_saturation(void)
{
    /* The sensor says 0 N m whatever the duty (toggling by a count: not stuck), the command
     * 10 N m: the duty reaches the limit at the slew rate and stays there. */
    uint32_t k, at_limit = 0u;
    int32_t before = 0, first = 0, second;
    joint_board_sample s;
    start_enabled(cal0());
    for (k = 0; k < 5000u && g_c.errors == 0u; ++k) {
        s = at(0.0f, 0.0f);
        s.torque_adc += (int32_t)(k & 1u);
        (void)joint_core_command_torque(&g_c, 10.0f);
        before = g_c.duty;
        first = joint_core_step(&g_c, &s);
        /* Consecutive periods at the limit (the one-count toggle moves the torque-rate term
         * by a few counts, so the duty leaves the limit now and then while I catches up). */
        at_limit = g_c.errors == 0u && g_c.saturated ? at_limit + 1u
                   : (g_c.errors == 0u ? 0u : at_limit);
    }
    FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_SATURATION);
    FW_CHECK_EQ_INT(at_limit, JOINT_SATURATION_PERIODS);
    second = joint_core_step(&g_c, &s);
    check_ramp(before, first, second);
}

static void test_driver_fault(void)
{
    joint_board_sample s;
    int32_t before, first, second;
    start_enabled(cal0());
    before = drive(20);
    s = jt_sample(&g_c.cal, 0.0f, 0.0f, JOINT_HW_FAULT_DRIVER);
    first = joint_core_step(&g_c, &s);
    FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_DRIVER);
    s.hw_faults = 0u;
    second = joint_core_step(&g_c, &s);
    check_ramp(before, first, second);
}

static void test_bus_error_rate(void)
{
    uint32_t k;
    int32_t before, first, second;
    joint_board_sample s = jt_sample(cal0(), 0.0f, 0.0f, 0u);
    /* One rejected frame in 9 is balanced: never trips. */
    start_enabled(cal0());
    for (k = 0; k < 9000u; ++k) {
        joint_core_bus_frame(&g_c, k % 9u == 0u);
    }
    FW_CHECK_EQ_INT(g_c.errors, 0);
    /* One in 8 accumulates and trips. */
    for (k = 0; k < 9000u && g_c.errors == 0u; ++k) {
        joint_core_bus_frame(&g_c, k % 8u == 0u);
    }
    FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_BUS_ERRORS);
    /* A burst: 15 rejected in a row are held, the 16th trips. */
    start_enabled(cal0());
    before = drive(20);
    for (k = 0; k < 15u; ++k) {
        joint_core_bus_frame(&g_c, true);
    }
    FW_CHECK_EQ_INT(g_c.errors, 0);
    joint_core_bus_frame(&g_c, true);
    FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_BUS_ERRORS);
    first = joint_core_step(&g_c, &s);
    second = joint_core_step(&g_c, &s);
    check_ramp(before, first, second);
    /* Clearing empties the bucket. */
    joint_core_clear_errors(&g_c, JOINT_ERR_BUS_ERRORS);
    joint_core_bus_frame(&g_c, true);
    FW_CHECK_EQ_INT(g_c.errors, 0);
}

static void test_parameter_hash_words(void)
{
    static const uint8_t hash[32] = UVMS_JOINT_PARAMS_SHA256_BYTES;
    uint8_t w[4], own[4];
    uint8_t i;
    int32_t before, first, second;
    joint_board_sample s = jt_sample(cal0(), 0.0f, 0.0f, 0u);
    start_enabled(cal0());
    for (i = 0; i < 8u; ++i) {
        FW_CHECK(joint_core_own_hash_word(i, own));
        FW_CHECK(memcmp(own, &hash[4u * i], 4) == 0);
        FW_CHECK(joint_core_hash_word(&g_c, i, &hash[4u * i]));
    }
    FW_CHECK_EQ_INT(g_c.hash_words_matched, 0xFF);
    FW_CHECK_EQ_INT(g_c.errors, 0);
    FW_CHECK(!joint_core_own_hash_word(8, own));
    FW_CHECK(!joint_core_hash_word(&g_c, 8, w)); /* no such word: nothing latched */
    FW_CHECK_EQ_INT(g_c.errors, 0);
    before = drive(20);
    memcpy(w, &hash[12], 4);
    w[3] ^= 0x01u;
    FW_CHECK(!joint_core_hash_word(&g_c, 3, w));
    FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_PARAM_HASH);
    FW_CHECK_EQ_INT(g_c.hash_words_matched, 0xF7);
    first = joint_core_step(&g_c, &s);
    second = joint_core_step(&g_c, &s);
    check_ramp(before, first, second);
}

static void test_errors_hold_until_cleared_then_disabled(void)
{
    joint_board_sample s = jt_sample(cal0(), 0.0f, 0.0f, 0u);
    int k;
    start_enabled(cal0());
    (void)drive(20);
    (void)joint_core_command_torque(&g_c, NAN);
    joint_core_bus_frame(&g_c, false);
    for (k = 0; k < 100; ++k) {
        (void)joint_core_command_torque(&g_c, 5.0f); /* valid commands do not release it */
        FW_CHECK(!joint_core_enable(&g_c, true));
        if (k >= 1) {
            FW_CHECK_EQ_INT(joint_core_step(&g_c, &s), 0);
        } else {
            (void)joint_core_step(&g_c, &s);
        }
    }
    FW_CHECK_EQ_INT(g_c.state, JOINT_STATE_FAULT);
    (void)joint_core_hash_word(&g_c, 0, (const uint8_t *)"\0\0\0\0");
    FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_COMMAND_INVALID | JOINT_ERR_PARAM_HASH);
    joint_core_clear_errors(&g_c, JOINT_ERR_COMMAND_INVALID);
    FW_CHECK_EQ_INT(g_c.state, JOINT_STATE_FAULT); /* one bit left */
    joint_core_clear_errors(&g_c, 0xFFFFu);
    FW_CHECK_EQ_INT(g_c.errors, 0);
    FW_CHECK_EQ_INT(g_c.state, JOINT_STATE_DISABLED); /* not driving before a new enable */
    FW_CHECK_EQ_INT(g_c.errors_seen, JOINT_ERR_COMMAND_INVALID | JOINT_ERR_PARAM_HASH);
    (void)joint_core_command_torque(&g_c, 5.0f);
    FW_CHECK_EQ_INT(joint_core_step(&g_c, &s), 0);
    FW_CHECK(joint_core_enable(&g_c, true));
    FW_CHECK_NEAR(g_c.torque_cmd, 0.0f, 0.0f); /* enabling starts from 0 N m */
    /* A cause that persists latches again at the next step. */
    s.torque_adc = 0;
    (void)joint_core_step(&g_c, &s);
    FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_TORQUE_SENSOR_RANGE);
    joint_core_clear_errors(&g_c, JOINT_ERR_ALL);
    (void)joint_core_step(&g_c, &s);
    FW_CHECK_EQ_INT(g_c.errors, JOINT_ERR_TORQUE_SENSOR_RANGE);
}

static void test_disable_ramps_to_zero(void)
{
    joint_board_sample s = jt_sample(cal0(), 0.0f, 0.0f, 0u);
    int32_t before, first, second;
    start_enabled(cal0());
    before = drive(20);
    FW_CHECK(joint_core_enable(&g_c, false));
    FW_CHECK_EQ_INT(g_c.state, JOINT_STATE_DISABLED);
    first = joint_core_step(&g_c, &s);
    second = joint_core_step(&g_c, &s);
    check_ramp(before, first, second);
    FW_CHECK_EQ_INT(g_c.errors, 0);
    FW_CHECK(joint_core_enable(&g_c, false)); /* disabling twice is harmless */
    /* Negative duties ramp the same way. */
    start_enabled(cal0());
    {
        int k;
        for (k = 0; k < 20; ++k) {
            joint_board_sample n = at(0.0f, 0.0f);
            n.torque_adc += k & 1;
            (void)joint_core_command_torque(&g_c, -2.0f);
            (void)joint_core_step(&g_c, &n);
        }
    }
    before = g_c.duty;
    FW_CHECK(before < 0);
    (void)joint_core_enable(&g_c, false);
    first = joint_core_step(&g_c, &s);
    second = joint_core_step(&g_c, &s);
    check_ramp(before, first, second);
}

static void test_an_error_during_the_disable_ramp_does_not_slow_it(void)
{
    joint_board_sample s = jt_sample(cal0(), 0.0f, 0.0f, 0u);
    int32_t before, first, second;
    start_enabled(cal0());
    before = drive(20);
    (void)joint_core_enable(&g_c, false);
    first = joint_core_step(&g_c, &s);
    (void)joint_core_command_torque(&g_c, NAN); /* latches in the middle of the ramp */
    second = joint_core_step(&g_c, &s);
    check_ramp(before, first, second);
    FW_CHECK_EQ_INT(g_c.state, JOINT_STATE_FAULT);
}

static void test_non_finite_loop_output_never_reaches_the_pwm(void)
{
    /* A gain so large that the torque overflows to infinity: the loop's output is not finite
     * for the one period before the over-torque latches; the duty stays 0. */
    uvms_joint_calibration k = *cal0();
    joint_board_sample s;
    int i;
    k.torque_gain = 3.0e38f;
    k.torque_offset_counts = 2061.0f; /* the first samples read exactly 0 N m */
    start_enabled(&k);
    s = jt_sample(&k, 0.0f, 0.0f, 0u);
    s.torque_adc = 2500;
    for (i = 0; i < 4; ++i) {
        (void)joint_core_command_torque(&g_c, 1.0f);
        FW_CHECK_EQ_INT(joint_core_step(&g_c, &s), 0);
    }
    FW_CHECK(g_c.errors & JOINT_ERR_OVER_TORQUE);
}

static void test_feedforward_terms(void)
{
    /* Moving output at constant rate, sensor exactly at the reference's torque part: the duty
     * in the first period is kp (T_hat) + ki T T_hat + beta k_e N / V_count v (beta 0.7, the
     * bench's value; the images run with beta 0). The reading is constant: no torque rate. */
    joint_core_options o = joint_core_default_options();
    joint_board_sample s;
    const uvms_joint_calibration *k = cal0();
    int i;
    float v, t_hat, expect;
    FW_CHECK_NEAR(o.back_emf_feedforward, 0.0f, 0.0f);
    o.back_emf_feedforward = 0.7f;
    FW_CHECK(joint_core_init(&g_c, k, &o));
    s.torque_adc = 2061;
    s.hw_faults = 0u;
    for (i = 0; i < 3000; ++i) { /* 1 count per period: 0.479 rad/s */
        s.encoder_count = i;
        (void)joint_core_step(&g_c, &s);
    }
    FW_CHECK(joint_core_enable(&g_c, true));
    (void)joint_core_command_torque(&g_c, g_c.sensed_torque_nm); /* cancels the sensor part */
    s.encoder_count = i;
    (void)joint_core_step(&g_c, &s);
    v = g_c.velocity_rad_s;
    t_hat = g_c.dahl_nm + k->viscous_b * v;
    expect = k->pi_kp * t_hat + k->pi_ki * 1e-4f * t_hat +
             0.7f * 0.0525f * 100.0f / 0.005859375f * v;
    FW_CHECK_NEAR(g_c.torque_rate_nm_s, 0.0f, 0.0f);
    FW_CHECK_NEAR(v, 2.0f * PI_F / 131072.0f / 1e-4f, 2e-3f);
    FW_CHECK_NEAR(g_c.emf_duty_per_rad_s, 0.7f * 896.0f, 1e-2f);
    /* The slew limit holds the first period at duty_slew: compare the unlimited value. */
    FW_CHECK(expect > (float)k->duty_slew);
    FW_CHECK_EQ_INT(g_c.duty, k->duty_slew);
    /* With both terms off, a moving output and e = 0 give no duty. */
    o.friction_compensation = false;
    o.back_emf_feedforward = 0.0f;
    FW_CHECK(joint_core_init(&g_c, k, &o));
    for (i = 0; i < 3000; ++i) {
        s.encoder_count = i;
        (void)joint_core_step(&g_c, &s);
    }
    FW_CHECK(joint_core_enable(&g_c, true));
    (void)joint_core_command_torque(&g_c, g_c.sensed_torque_nm);
    s.encoder_count = i;
    FW_CHECK_EQ_INT(joint_core_step(&g_c, &s), 0);
}

/* The filtered backward difference r of the sensed torque, computed here from its definition
 * (a_r = exp(-2 pi f_r T), r += (1 - a_r) (dT / T - r)) on a ramp of readings, and its term in
 * the duty: -torque_rate_gain r, outside the integrator. */
static void test_torque_rate_term(void)
{
    joint_core_options o = joint_core_default_options();
    const uvms_joint_calibration *k = cal0();
    joint_board_sample s;
    const float T = 1e-4f;
    const float a = expf(-2.0f * PI_F * 1000.0f * T);
    float r = 0.0f, t_prev = 0.0f, t, integ, u_expect;
    int i;
    FW_CHECK_NEAR(UVMS_JOINT_TORQUE_RATE_FILTER_HZ, 1000.0f, 0.0f);
    FW_CHECK(k->torque_rate_gain > 0.0f);
    o.friction_compensation = false; /* encoder still: no seal term anyway */
    FW_CHECK(joint_core_init(&g_c, k, &o));
    FW_CHECK_NEAR(g_c.torque_rate_alpha, a, 1e-6f);
    /* Disabled: r follows the readings (one count up every period: 97.9 N m/s). */
    s.hw_faults = 0u;
    s.encoder_count = 0;
    for (i = 0; i < 40; ++i) {
        s.torque_adc = 2000 + i;
        (void)joint_core_step(&g_c, &s);
        t = ((float)s.torque_adc - k->torque_offset_counts) * k->torque_gain;
        if (i > 0) {
            r = a * r + (1.0f - a) * (t - t_prev) / T;
        }
        t_prev = t;
        FW_CHECK_NEAR(g_c.torque_rate_nm_s, r, 1e-3f * fabsf(r) + 1e-3f);
    }
    FW_CHECK_NEAR(r, k->torque_gain / T, 1e-3f * fabsf(k->torque_gain / T)); /* settled */
    /* Enabled, the command equal to the reading's next value: e = 0, so the duty is the
     * integrator (0) minus k_dt r, within the slew limit (6 counts at k_dt 0.15). */
    FW_CHECK(joint_core_enable(&g_c, true));
    s.torque_adc = 2040;
    t = ((float)s.torque_adc - k->torque_offset_counts) * k->torque_gain;
    r = a * r + (1.0f - a) * (t - t_prev) / T;
    (void)joint_core_command_torque(&g_c, t);
    (void)joint_core_step(&g_c, &s);
    integ = g_c.integrator;
    u_expect = -k->torque_rate_gain * r;
    FW_CHECK_NEAR(integ, 0.0f, 1e-4f);
    FW_CHECK(fabsf(u_expect) > 2.0f && fabsf(u_expect) < (float)k->duty_slew);
    FW_CHECK(fabsf((float)g_c.duty - u_expect) <= 0.5f + 1e-3f); /* rounded to a count */
    /* An out-of-range reading latches and restarts the difference: no spike after a clear. */
    s.torque_adc = 0;
    (void)joint_core_step(&g_c, &s);
    FW_CHECK(g_c.errors & JOINT_ERR_TORQUE_SENSOR_RANGE);
    FW_CHECK_NEAR(g_c.torque_rate_nm_s, 0.0f, 0.0f);
    s.torque_adc = 2500;
    (void)joint_core_step(&g_c, &s);
    FW_CHECK_NEAR(g_c.torque_rate_nm_s, 0.0f, 0.0f);
    s.torque_adc = 2501;
    (void)joint_core_step(&g_c, &s);
    FW_CHECK_NEAR(g_c.torque_rate_nm_s, (1.0f - a) * k->torque_gain / T, 1e-3f);
}

/* With torque_rate_gain 0 the loop is the PI alone: a changing reading with e held at 0 by
 * the command gives no duty. */
static void test_torque_rate_term_off(void)
{
    uvms_joint_calibration k = *cal0();
    joint_board_sample s;
    int i;
    k.torque_rate_gain = 0.0f;
    FW_CHECK(joint_core_init(&g_c, &k, NULL));
    s.hw_faults = 0u;
    s.encoder_count = 0;
    s.torque_adc = 2000;
    (void)joint_core_step(&g_c, &s);
    FW_CHECK(joint_core_enable(&g_c, true));
    for (i = 1; i < 20; ++i) {
        s.torque_adc = 2000 + 3 * i;
        (void)joint_core_command_torque(&g_c, ((float)s.torque_adc - k.torque_offset_counts) *
                                                  k.torque_gain);
        FW_CHECK_EQ_INT(joint_core_step(&g_c, &s), 0);
    }
    FW_CHECK(g_c.torque_rate_nm_s > 100.0f);
}

static const fw_test_case k_tests[] = {
    FW_TEST(test_calibration_table_by_module_index),
    FW_TEST(test_unusable_calibrations_are_refused_and_inert),
    FW_TEST(test_starts_in_init_then_disabled),
    FW_TEST(test_torque_and_angle_scaling),
    FW_TEST(test_encoder_count_wraps_modulo_2_32),
    FW_TEST(test_velocity_filter_converges_to_the_rate),
    FW_TEST(test_dahl_update_is_exact_for_any_step),
    FW_TEST(test_loop_drives_toward_the_reference_at_the_slew_rate),
    FW_TEST(test_duty_limit_and_motor_direction),
    FW_TEST(test_commands_limited_rejected_and_non_finite),
    FW_TEST(test_command_timeout_after_the_calibrated_outer_periods),
    FW_TEST(test_a_command_every_outer_period_never_times_out),
    FW_TEST(test_torque_sensor_out_of_range),
    FW_TEST(test_torque_sensor_stuck_while_driving),
    FW_TEST(test_encoder_fault_flag_and_impossible_jump),
    FW_TEST(test_over_torque_needs_two_samples),
    FW_TEST(test_sustained_saturation),
    FW_TEST(test_driver_fault),
    FW_TEST(test_bus_error_rate),
    FW_TEST(test_parameter_hash_words),
    FW_TEST(test_errors_hold_until_cleared_then_disabled),
    FW_TEST(test_disable_ramps_to_zero),
    FW_TEST(test_an_error_during_the_disable_ramp_does_not_slow_it),
    FW_TEST(test_non_finite_loop_output_never_reaches_the_pwm),
    FW_TEST(test_feedforward_terms),
    FW_TEST(test_torque_rate_term),
    FW_TEST(test_torque_rate_term_off),
};

int main(void)
{
    return fw_test_main("joint_core", k_tests, FW_TEST_COUNT(k_tests));
}
