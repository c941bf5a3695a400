/* Closed-loop tests of the joint core against the generated joint plants
 * (generated_c/joint/uvms_joint_plant.h, run in single precision so that the same tests run on
 * the Cortex-M4F): the locked output (the design condition) and the test rig with the true
 * seal. The quantitative comparison with python-control's prediction is
 * tests/test_joint_firmware.py; these check the loop's properties on both boards. */
#include <math.h>

#include "fw/fw_format.h"
#include "fw/fw_test.h"
#include "joint/joint_core.h"
#include "joint_test_support.h"

/* One period of the 0.5 Hz sine, every 10th sample compared (8 KiB of RAM on the M4F). */
#define RIG_SAMPLES 2000
#define RIG_DECIMATE 10

static joint_core g_c;
static jt_plant g_p;

/* One period: the plant's sensors, the core, the plant. Returns the duty written. */
static int32_t period(float command)
{
    joint_board_sample s;
    int32_t duty;
    jt_plant_update_seal(&g_p);
    s = jt_sample(&g_c.cal, jt_plant_sensed(&g_p), jt_plant_angle(&g_p), 0u);
    (void)joint_core_command_torque(&g_c, command);
    duty = joint_core_step(&g_c, &s);
    jt_plant_step(&g_p, duty, g_c.cal.motor_direction);
    return duty;
}

static void start(const uvms_joint_calibration *cal, bool rig, const joint_core_options *o)
{
    joint_board_sample s;
    FW_CHECK(joint_core_init(&g_c, cal, o));
    jt_plant_init(&g_p, rig, true, 0);
    s = jt_sample(cal, 0.0f, 0.0f, 0u);
    (void)joint_core_step(&g_c, &s);
    FW_CHECK(joint_core_enable(&g_c, true));
}

static void print_figure(const char *what, float v)
{
    fw_print("         ");
    fw_print(what);
    fw_print(" ");
    fw_print_float(v);
    fw_print("\n");
}

static void test_locked_step_settles_without_steady_error(void)
{
    /* 2 N m on the locked output. The proportional part alone holds 82 % of it (loop gain
     * kp x 0.107 N m/count = 4.5); the integrator (ki chosen for the same slow pole as the PI-only
     * design's, ki G0 / (1 + kp G0) = 2.9 1/s) removes the rest
     * with a 0.33 s time constant, so the error is below 2 % after 1 s. The fast part overshoots
     * (the design's resonance peak): the peak stays below 2.2 N m. The slew limit holds in
     * every period. */
    int k;
    int32_t last = 0;
    float peak = 0.0f;
    start(joint_calibration(0), false, NULL);
    for (k = 0; k < 15000; ++k) {
        int32_t d = period(2.0f);
        int32_t step = d - last;
        FW_CHECK(step <= g_c.cal.duty_slew && step >= -g_c.cal.duty_slew);
        last = d;
        if (jt_plant_sensed(&g_p) > peak) {
            peak = jt_plant_sensed(&g_p);
        }
        if (k >= 10000) {
            FW_CHECK_NEAR(jt_plant_sensed(&g_p), 2.0f, 0.04f);
        }
    }
    FW_CHECK(peak < 2.2f);
    FW_CHECK_EQ_INT(g_c.errors, 0);
    print_figure("locked 2 N m step: peak (N m)", peak);
}

static void test_anti_windup_recovers_without_overshoot(void)
{
    /* Conditional integration. Duty limit 32 counts (3.4 N m stall on the locked output): a
     * 10 N m command holds the duty at the limit for 90 ms (below the 100 ms of
     * JOINT_SATURATION_PERIODS), then 3 N m (kp x the 0.4 N m error is within the limit). A
     * windup integrator would have gathered ki e t = 150 x 6.6 N m x 0.09 s = 89 counts, almost
     * three times the limit, and held the duty at the limit (the torque at 3.4 N m, 13 % above
     * the new command) for tens of ms after the command dropped. Here the integrator holds
     * while saturated, the duty leaves the limit in the first period, and the
     * torque never comes back above the new command by more than 2 % (the overshoot that windup
     * causes); below it, the loop's own transient (that of a fresh step) applies. */
    uvms_joint_calibration k = *joint_calibration(0);
    int i, below_at = -1;
    float t_sat, i_onset = 0.0f, high_after = -100.0f, low = 100.0f;
    bool seen_limit = false;
    k.duty_limit = 32;
    start(&k, false, NULL);
    for (i = 0; i < 900; ++i) {
        (void)period(10.0f);
        if (g_c.saturated && !seen_limit) {
            seen_limit = true;
            i_onset = g_c.integrator;
        }
    }
    t_sat = jt_plant_sensed(&g_p);
    FW_CHECK(g_c.saturated);
    FW_CHECK_EQ_INT(g_c.errors, 0);
    FW_CHECK_NEAR(g_c.integrator, i_onset, 1.0f);
    for (i = 0; i < 10000; ++i) {
        float t;
        (void)period(3.0f);
        t = jt_plant_sensed(&g_p);
        if (i == 0) {
            FW_CHECK(!g_c.saturated);
        }
        if (below_at < 0 && t < 3.0f * 1.02f) {
            below_at = i;
        }
        if (below_at >= 0 && t > high_after) {
            high_after = t;
        }
        if (t < low) {
            low = t;
        }
    }
    FW_CHECK_EQ_INT(g_c.errors, 0);
    FW_CHECK(below_at >= 0 && below_at < 200);
    FW_CHECK(high_after < 3.0f * 1.02f);
    FW_CHECK_NEAR(jt_plant_sensed(&g_p), 3.0f, 0.06f);
    print_figure("anti-windup: saturated torque (N m)", t_sat);
    print_figure("anti-windup: integrator at the limit (counts)", i_onset);
    print_figure("anti-windup: periods to below the new command + 2 %", (float)below_at);
    print_figure("anti-windup: highest torque after that (N m)", high_after);
    print_figure("anti-windup: lowest torque (N m)", low);
}

static void test_rig_seal_compensation_reduces_the_torque_error(void)
{
    /* 0.5 Hz, 5 N m sine on the rig with the true seal: the output torque's RMS error against
     * the same loop without a seal (ideal compensation) is several times smaller with the
     * friction feed-forward on than off (the figures against python-control are pytest's). */
    joint_core_options on = joint_core_default_options(), off = on;
    float err_on = 0.0f, err_off = 0.0f;
    static float ideal[RIG_SAMPLES];
    int pass, i;
    off.friction_compensation = false;
    for (pass = 0; pass < 3; ++pass) {
        /* pass 0: no seal and no compensation (the ideal); 1: seal, compensated; 2: seal. */
        start(joint_calibration(0), true, pass == 1 ? &on : &off);
        g_p.seal_on = pass != 0;
        for (i = 0; i < RIG_SAMPLES * RIG_DECIMATE; ++i) {
            float cmd = 5.0f * sinf(6.28318531f * 0.5f * (float)i * 1e-4f), d;
            (void)period(cmd);
            if (i % RIG_DECIMATE != 0) {
                continue;
            }
            if (pass == 0) {
                ideal[i / RIG_DECIMATE] = jt_plant_output_torque(&g_p);
            } else {
                d = jt_plant_output_torque(&g_p) - ideal[i / RIG_DECIMATE];
                if (pass == 1) {
                    err_on += d * d;
                } else {
                    err_off += d * d;
                }
            }
        }
        FW_CHECK_EQ_INT(g_c.errors, 0);
    }
    err_on = sqrtf(err_on / (float)RIG_SAMPLES);
    err_off = sqrtf(err_off / (float)RIG_SAMPLES);
    print_figure("rig 5 N m sine: RMS error vs no seal, compensation on (N m)", err_on);
    print_figure("rig 5 N m sine: RMS error vs no seal, compensation off (N m)", err_off);
    FW_CHECK(err_on * 3.0f < err_off);
}

static const fw_test_case k_tests[] = {
    FW_TEST(test_locked_step_settles_without_steady_error),
    FW_TEST(test_anti_windup_recovers_without_overshoot),
    FW_TEST(test_rig_seal_compensation_reduces_the_torque_error),
};

int main(void)
{
    return fw_test_main("joint_loop", k_tests, FW_TEST_COUNT(k_tests));
}
