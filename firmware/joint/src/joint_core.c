/* The joint module's torque loop and safety logic (joint/joint_core.h). Float only: the
 * Cortex-M4F's FPU is single precision, and the image check refuses double helpers. */
#include "joint/joint_core.h"

#include <math.h>
#include <string.h>

#define TWO_PI 6.28318530717958647692f

static const uvms_joint_calibration k_calibrations[UVMS_JOINT_COUNT] = UVMS_JOINT_CALIBRATIONS;
static const uint8_t k_params_hash[32] = UVMS_JOINT_PARAMS_SHA256_BYTES;

const uvms_joint_calibration *joint_calibration(uint8_t module_index)
{
    return module_index < UVMS_JOINT_COUNT ? &k_calibrations[module_index] : NULL;
}

joint_core_options joint_core_default_options(void)
{
    joint_core_options o;
    o.friction_compensation = true;
    o.back_emf_feedforward = JOINT_BACK_EMF_FEEDFORWARD_DEFAULT;
    return o;
}

static bool finite_f(float x)
{
    return isfinite(x) != 0;
}

static bool calibration_usable(const uvms_joint_calibration *k)
{
    return k->encoder_counts_per_rev > 0 &&
           (k->encoder_direction == 1 || k->encoder_direction == -1) &&
           (k->motor_direction == 1 || k->motor_direction == -1) && k->duty_limit >= 0 &&
           k->duty_limit <= UVMS_JOINT_DUTY_FULL_SCALE && k->duty_slew >= 0 &&
           k->command_timeout_periods > 0 && finite_f(k->torque_offset_counts) &&
           finite_f(k->torque_gain) && finite_f(k->dahl_sigma0) && k->dahl_sigma0 >= 0.0f &&
           finite_f(k->dahl_tc) && finite_f(k->viscous_b) && finite_f(k->pi_kp) &&
           finite_f(k->pi_ki) && finite_f(k->torque_rate_gain) && k->torque_rate_gain >= 0.0f &&
           finite_f(k->over_torque) && k->over_torque > 0.0f;
}

bool joint_core_init(joint_core *c, const uvms_joint_calibration *cal,
                     const joint_core_options *opt)
{
    joint_core_options o = opt != NULL ? *opt : joint_core_default_options();
    float max_step;
    memset(c, 0, sizeof *c);
    c->state = JOINT_STATE_FAULT;
    if (cal == NULL || !calibration_usable(cal) || !finite_f(o.back_emf_feedforward) ||
        o.back_emf_feedforward < 0.0f || o.back_emf_feedforward > 1.0f) {
        return false;
    }
    c->cal = *cal;
    c->opt = o;
    c->rad_per_count = (float)cal->encoder_direction * TWO_PI / (float)cal->encoder_counts_per_rev;
    c->velocity_alpha = expf(-TWO_PI * UVMS_JOINT_VELOCITY_FILTER_HZ *
                             UVMS_JOINT_TORQUE_LOOP_PERIOD_S);
    c->ki_t = cal->pi_ki * UVMS_JOINT_TORQUE_LOOP_PERIOD_S;
    c->torque_rate_alpha = expf(-TWO_PI * UVMS_JOINT_TORQUE_RATE_FILTER_HZ *
                                UVMS_JOINT_TORQUE_LOOP_PERIOD_S);
    c->dahl_decay_per_rad = cal->dahl_tc > 0.0f ? cal->dahl_sigma0 / cal->dahl_tc : 0.0f;
    c->emf_duty_per_rad_s = o.back_emf_feedforward * JOINT_MOTOR_BACK_EMF_V_S_PER_RAD *
                            UVMS_JOINT_GEAR_RATIO / UVMS_JOINT_SUPPLY_VOLTS_PER_COUNT;
    max_step = JOINT_ENCODER_MAX_RATE_RAD_S * UVMS_JOINT_TORQUE_LOOP_PERIOD_S *
               (float)cal->encoder_counts_per_rev / TWO_PI;
    c->encoder_max_step = (int32_t)ceilf(max_step);
    c->timeout_periods =
        (uint32_t)cal->command_timeout_periods * (uint32_t)UVMS_JOINT_TORQUE_LOOPS_PER_OUTER;
    c->state = JOINT_STATE_INIT;
    c->configured = true;
    return true;
}

/* Leave the driving state: the duty falls to 0 in JOINT_FAULT_RAMP_PERIODS periods (half of
 * it in the next step, the rest in the one after), the integrator is dropped. */
static void start_ramp(joint_core *c)
{
    int32_t mag = c->duty < 0 ? -c->duty : c->duty;
    int32_t step = (mag + (JOINT_FAULT_RAMP_PERIODS - 1)) / JOINT_FAULT_RAMP_PERIODS;
    /* A ramp already under way (a disable, then an error) is never slowed down. */
    if (step > c->ramp_step || mag == 0) {
        c->ramp_step = step;
    }
    c->integrator = 0.0f;
    c->saturation_periods = 0u;
    c->stuck_periods = 0u;
}

static void latch(joint_core *c, uint32_t bits)
{
    if (bits == 0u) {
        return;
    }
    c->errors |= bits;
    c->errors_seen |= bits;
    if (c->state != JOINT_STATE_FAULT) {
        c->state = JOINT_STATE_FAULT;
        start_ramp(c);
    }
}

joint_command_result joint_core_command_torque(joint_core *c, float torque_nm)
{
    if (!c->configured) {
        return JOINT_COMMAND_REJECTED;
    }
    if (!finite_f(torque_nm) || torque_nm > JOINT_COMMAND_MAX_NM ||
        torque_nm < -JOINT_COMMAND_MAX_NM) {
        ++c->commands_rejected;
        latch(c, JOINT_ERR_COMMAND_INVALID);
        return JOINT_COMMAND_REJECTED;
    }
    c->periods_since_cmd = 0u;
    c->cmd_limited = false;
    if (torque_nm > UVMS_JOINT_CAPACITY_NM) {
        torque_nm = UVMS_JOINT_CAPACITY_NM;
        c->cmd_limited = true;
    } else if (torque_nm < -UVMS_JOINT_CAPACITY_NM) {
        torque_nm = -UVMS_JOINT_CAPACITY_NM;
        c->cmd_limited = true;
    }
    c->torque_cmd = torque_nm;
    return c->cmd_limited ? JOINT_COMMAND_LIMITED : JOINT_COMMAND_ACCEPTED;
}

bool joint_core_enable(joint_core *c, bool enable)
{
    if (!enable) {
        if (c->state == JOINT_STATE_ENABLED) {
            c->state = JOINT_STATE_DISABLED;
            start_ramp(c);
        }
        return true;
    }
    if (!c->configured || c->errors != 0u || c->state == JOINT_STATE_INIT) {
        return false;
    }
    if (c->state != JOINT_STATE_ENABLED) {
        c->state = JOINT_STATE_ENABLED;
        c->integrator = 0.0f;
        c->torque_cmd = 0.0f;
        c->cmd_limited = false;
        c->periods_since_cmd = 0u;
        c->saturation_periods = 0u;
        c->stuck_periods = 0u;
    }
    return true;
}

void joint_core_clear_errors(joint_core *c, uint32_t mask)
{
    if (!c->configured) {
        return;
    }
    c->errors &= ~mask;
    if (mask & JOINT_ERR_BUS_ERRORS) {
        c->bus_error_level = 0u;
    }
    if (mask & JOINT_ERR_OVER_TORQUE) {
        c->over_torque_samples = 0u;
    }
    if (c->errors == 0u && c->state == JOINT_STATE_FAULT) {
        c->state = c->periods > 0u ? JOINT_STATE_DISABLED : JOINT_STATE_INIT;
    }
}

bool joint_core_own_hash_word(uint8_t index, uint8_t bytes[4])
{
    if (index >= 8u) {
        return false;
    }
    memcpy(bytes, &k_params_hash[4u * index], 4);
    return true;
}

bool joint_core_hash_word(joint_core *c, uint8_t index, const uint8_t bytes[4])
{
    if (index >= 8u) {
        return false;
    }
    if (memcmp(bytes, &k_params_hash[4u * index], 4) != 0) {
        c->hash_words_matched &= ~(1u << index);
        latch(c, JOINT_ERR_PARAM_HASH);
        return false;
    }
    c->hash_words_matched |= 1u << index;
    return true;
}

void joint_core_bus_frame(joint_core *c, bool rejected)
{
    if (rejected) {
        c->bus_error_level += JOINT_BUS_ERROR_WEIGHT;
        if (c->bus_error_level >= JOINT_BUS_ERROR_LIMIT) {
            c->bus_error_level = JOINT_BUS_ERROR_LIMIT;
            latch(c, JOINT_ERR_BUS_ERRORS);
        }
    } else if (c->bus_error_level > 0u) {
        --c->bus_error_level;
    }
}

/* ---------------------------------------------------------------- one period */

static void sense_torque(joint_core *c, const joint_board_sample *s)
{
    float t;
    if ((s->hw_faults & JOINT_HW_FAULT_ADC) != 0u || s->torque_adc < UVMS_JOINT_ADC_VALID_MIN ||
        s->torque_adc > UVMS_JOINT_ADC_VALID_MAX) {
        latch(c, JOINT_ERR_TORQUE_SENSOR_RANGE); /* the reading is not used */
        c->over_torque_samples = 0u;
        c->have_torque = false; /* the next rate starts afresh: no difference across a gap */
        c->torque_rate_nm_s = 0.0f;
        return;
    }
    t = ((float)s->torque_adc - c->cal.torque_offset_counts) * c->cal.torque_gain;
    c->sensed_torque_nm = t;
    if (c->have_torque && finite_f(t)) {
        /* Backward difference of two readings, filtered: the torque-rate term's r. */
        c->torque_rate_nm_s = c->torque_rate_alpha * c->torque_rate_nm_s +
                              (1.0f - c->torque_rate_alpha) * (t - c->last_torque_nm) /
                                  UVMS_JOINT_TORQUE_LOOP_PERIOD_S;
    }
    c->last_torque_nm = t;
    c->have_torque = finite_f(t);
    if (!finite_f(t) || t > c->cal.over_torque || t < -c->cal.over_torque) {
        if (++c->over_torque_samples >= JOINT_OVER_TORQUE_SAMPLES) {
            latch(c, JOINT_ERR_OVER_TORQUE);
        }
    } else {
        c->over_torque_samples = 0u;
    }
}

static float wrapped_angle(const joint_core *c, uint32_t count)
{
    int32_t cpr = c->cal.encoder_counts_per_rev;
    int32_t rel = (int32_t)(count - (uint32_t)c->cal.encoder_zero_counts) % cpr;
    if (rel >= cpr - cpr / 2) {
        rel -= cpr;
    } else if (rel < -(cpr / 2)) {
        rel += cpr;
    }
    return (float)rel * c->rad_per_count;
}

static void sense_encoder(joint_core *c, const joint_board_sample *s)
{
    uint32_t count = (uint32_t)s->encoder_count;
    float dtheta = 0.0f;
    if ((s->hw_faults & JOINT_HW_FAULT_ENCODER) != 0u) {
        latch(c, JOINT_ERR_ENCODER);
        c->have_encoder = false;
        c->velocity_rad_s = 0.0f;
        return;
    }
    if (c->have_encoder) {
        int32_t d = (int32_t)(count - c->last_count);
        if (d > c->encoder_max_step || d < -c->encoder_max_step) {
            latch(c, JOINT_ERR_ENCODER);
            c->have_encoder = false; /* take the next count as the new reference */
            c->velocity_rad_s = 0.0f;
            return;
        }
        dtheta = (float)d * c->rad_per_count;
    }
    c->have_encoder = true;
    c->last_count = count;
    c->angle_rad = wrapped_angle(c, count);
    c->velocity_rad_s = c->velocity_alpha * c->velocity_rad_s +
                        (1.0f - c->velocity_alpha) * (dtheta / UVMS_JOINT_TORQUE_LOOP_PERIOD_S);
    if (dtheta != 0.0f && c->dahl_decay_per_rad > 0.0f) {
        float s_tc = dtheta > 0.0f ? c->cal.dahl_tc : -c->cal.dahl_tc;
        c->dahl_nm = s_tc + (c->dahl_nm - s_tc) * expf(-c->dahl_decay_per_rad * fabsf(dtheta));
    }
}

static void monitor_driving(joint_core *c, const joint_board_sample *s)
{
    if (c->periods_since_cmd >= c->timeout_periods) {
        latch(c, JOINT_ERR_COMMAND_TIMEOUT);
    }
    c->saturation_periods = c->saturated ? c->saturation_periods + 1u : 0u;
    if (c->saturation_periods >= JOINT_SATURATION_PERIODS) {
        latch(c, JOINT_ERR_SATURATION);
    }
    if (s->torque_adc != c->last_adc || c->stuck_periods == 0u) {
        c->stuck_periods = 1u;
        c->stuck_duty_min = c->stuck_duty_max = c->duty;
    } else {
        ++c->stuck_periods;
        if (c->duty < c->stuck_duty_min) {
            c->stuck_duty_min = c->duty;
        }
        if (c->duty > c->stuck_duty_max) {
            c->stuck_duty_max = c->duty;
        }
        if (c->stuck_periods >= JOINT_STUCK_PERIODS &&
            c->stuck_duty_max - c->stuck_duty_min >= JOINT_STUCK_DUTY_SPAN) {
            latch(c, JOINT_ERR_TORQUE_SENSOR_STUCK);
        }
    }
}

static int32_t round_to_int(float x)
{
    return x >= 0.0f ? (int32_t)(x + 0.5f) : -(int32_t)(0.5f - x);
}

static void control(joint_core *c)
{
    const int32_t lim = c->cal.duty_limit;
    float lo = (float)(c->duty - c->cal.duty_slew), hi = (float)(c->duty + c->cal.duty_slew);
    float t_ref = c->torque_cmd, e, i_next, u, u_lim;
    if (c->opt.friction_compensation) {
        t_ref += c->seal_estimate_nm;
    }
    e = t_ref - c->sensed_torque_nm;
    i_next = c->integrator + c->ki_t * e;
    u = c->cal.pi_kp * e + i_next + c->emf_duty_per_rad_s * c->velocity_rad_s -
        c->cal.torque_rate_gain * c->torque_rate_nm_s;
    if (lo < (float)-lim) {
        lo = (float)-lim;
    }
    if (hi > (float)lim) {
        hi = (float)lim;
    }
    if (!finite_f(u)) {
        /* Unreachable with a usable calibration and in-range sensors (they latch first); the
         * PWM must still never see it. */
        c->integrator = 0.0f;
        u_lim = 0.0f;
        if (u_lim < lo) {
            u_lim = lo;
        } else if (u_lim > hi) {
            u_lim = hi;
        }
    } else {
        u_lim = u < lo ? lo : (u > hi ? hi : u);
        /* Conditional integration: hold I while the duty is limited and e drives it further. */
        if (!((u > hi && e > 0.0f) || (u < lo && e < 0.0f))) {
            c->integrator = i_next;
        }
    }
    c->duty = round_to_int(u_lim);
    if (c->duty > lim) {
        c->duty = lim;
    } else if (c->duty < -lim) {
        c->duty = -lim;
    }
    c->saturated = c->duty >= lim || c->duty <= -lim;
}

static void ramp_down(joint_core *c)
{
    if (c->duty > 0) {
        c->duty = c->duty > c->ramp_step ? c->duty - c->ramp_step : 0;
    } else if (c->duty < 0) {
        c->duty = -c->duty > c->ramp_step ? c->duty + c->ramp_step : 0;
    }
    c->saturated = false;
}

int32_t joint_core_step(joint_core *c, const joint_board_sample *s)
{
    int32_t lim;
    if (!c->configured) {
        c->state = JOINT_STATE_FAULT;
        c->duty = 0;
        return 0;
    }
    ++c->periods;
    sense_torque(c, s);
    sense_encoder(c, s);
    if ((s->hw_faults & JOINT_HW_FAULT_DRIVER) != 0u) {
        latch(c, JOINT_ERR_DRIVER);
    }
    if (c->state == JOINT_STATE_INIT) {
        c->state = JOINT_STATE_DISABLED;
    }
    c->seal_estimate_nm = c->dahl_nm + c->cal.viscous_b * c->velocity_rad_s;
    if (c->state == JOINT_STATE_ENABLED) {
        monitor_driving(c, s);
    }
    c->last_adc = s->torque_adc;
    if (c->state == JOINT_STATE_ENABLED) {
        control(c);
        ++c->periods_since_cmd;
    } else {
        ramp_down(c);
    }
    /* Defence in depth: the calibration's limit, then the driver's full scale. */
    lim = c->cal.duty_limit;
    if (c->duty > lim || c->duty < -lim) {
        c->duty = 0;
    }
    return c->cal.motor_direction * c->duty;
}
