/* The vehicle firmware's core: state machine, failsafes, control period (vehicle_app.h). */
#include "vehicle/vehicle_app.h"

#include <math.h>
#include <string.h>

/* The board's thruster outputs are the allocation's (C99: a negative array size fails). */
typedef char vehicle_thruster_count_matches[(VEHICLE_N_THRUSTERS == THRUSTER_ALLOC_N) ? 1 : -1];
typedef char vehicle_observer_state_matches[
    (sizeof(((uvmsf_disturbance_observer_in *)0)->observer_state) ==
     VEHICLE_OBSERVER_STATE * sizeof(float)) ? 1 : -1];

#define FAILSAFE_BITS                                                                     \
    (VEHICLE_FAULT_JOINT_TIMEOUT | VEHICLE_FAULT_JOINT_ERROR | VEHICLE_FAULT_JOINT_HASH | \
     VEHICLE_FAULT_KERNEL | VEHICLE_FAULT_NAV_TIMEOUT | VEHICLE_FAULT_CLOSURE)

void vehicle_config_default(vehicle_config *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->dt = 1.0f / UVMSF_CONTROL_RATE_HZ;
    cfg->joint_capacity = UVMSF_JOINT_CAPACITY;
    cfg->closure_tolerance = 0.01f;
    cfg->joint_timeout_periods = 2u;
    cfg->nav_timeout_periods = 5u;
    cfg->fault_ramp_periods = 50u;
    cfg->enable_refresh_periods = 50u;
    cfg->valve_iterations = 1u;
    cfg->first_valve_iterations = 8u;
    cfg->observer_bandwidth = UVMSF_FIRMWARE_OBSERVER_BANDWIDTH;
    cfg->observer_steps_per_period = 4u;
    {
        static const float friction[3] = UVMSF_DEFAULT_VALVE_FRICTION;
        memcpy(cfg->valve_friction, friction, sizeof cfg->valve_friction);
    }
    cfg->observer_hold_speed = 10.0f * cfg->valve_friction[2];
}

static bool config_valid(const vehicle_config *c)
{
    return isfinite(c->dt) && c->dt > 0.0f && isfinite(c->joint_capacity) &&
           c->joint_capacity > 0.0f && isfinite(c->closure_tolerance) &&
           c->closure_tolerance > 0.0f && c->joint_timeout_periods > 0u &&
           c->nav_timeout_periods > 0u && c->fault_ramp_periods > 0u &&
           c->enable_refresh_periods > 0u && c->valve_iterations > 0u &&
           c->first_valve_iterations > 0u && isfinite(c->observer_bandwidth) &&
           c->observer_bandwidth > 0.0f && isfinite(c->valve_friction[0]) &&
           c->valve_friction[0] >= 0.0f && isfinite(c->valve_friction[1]) &&
           c->valve_friction[1] >= 0.0f && isfinite(c->valve_friction[2]) &&
           c->valve_friction[2] > 0.0f && isfinite(c->observer_hold_speed) &&
           c->observer_hold_speed >= 0.0f && c->observer_steps_per_period > 0u &&
           c->observer_steps_per_period <= UVMSF_DISTURBANCE_OBSERVER_N_STEPS;
}

bool vehicle_app_init(vehicle_app *app, const vehicle_config *cfg)
{
    static const float kp[UVMS_N_U] = UVMSF_DEFAULT_KP;
    static const float kd[UVMS_N_U] = UVMSF_DEFAULT_KD;
    static const float weights[UVMS_N_R] = UVMSF_DEFAULT_WEIGHTS;
    bool ok = true;
    int i;
    memset(app, 0, sizeof *app);
    if (cfg != NULL && config_valid(cfg)) {
        app->cfg = *cfg;
    } else {
        ok = cfg == NULL;
        vehicle_config_default(&app->cfg);
    }
    app->state = VEHICLE_STATE_IDLE;
    app->mode = UVMS_MODE_COOPERATIVE;
    app->disturbance_source = VEHICLE_DISTURBANCE_ZERO;
    memcpy(app->kp, kp, sizeof app->kp);
    memcpy(app->kd, kd, sizeof app->kd);
    memcpy(app->weights, weights, sizeof app->weights);
    for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
        app->joints[i].age = UINT16_MAX;
    }
    app->nav_age = UINT16_MAX;
    app->residual = INFINITY;
    for (i = 0; i < VEHICLE_N_THRUSTERS; ++i) {
        app->servo_pulse_us[i] = (uint16_t)VEHICLE_PULSE_NEUTRAL_US;
    }
    thruster_allocation_init(&app->alloc);
    thruster_allocation_default_config(&app->alloc_cfg);
    /* Start-up sends a disable at once (the refresh counter is due). */
    app->enable_age = app->cfg.enable_refresh_periods;
    app->kernel_status = UVMS_OK;
    return ok;
}

const char *vehicle_state_name(int state)
{
    switch (state) {
    case VEHICLE_STATE_IDLE: return "idle";
    case VEHICLE_STATE_ARMED: return "armed";
    case VEHICLE_STATE_RUNNING: return "running";
    case VEHICLE_STATE_DONE: return "done";
    case VEHICLE_STATE_FAULTED: return "faulted";
    default: return "?";
    }
}

static uint16_t age_up(uint16_t age)
{
    return age == UINT16_MAX ? age : (uint16_t)(age + 1u);
}

/* Continuous angle: the modules and navigation send angles wrapped to [-pi, pi]; the
 * controller's error q_d - q must not jump by 2 pi when a joint crosses the wrap. */
static float unwrap(float last, float wrapped)
{
    return last + vehicle_wrap_angle(wrapped - last);
}

static void track_inputs(vehicle_app *app, const vehicle_inputs *in, uint16_t *flags)
{
    int i;
    for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
        const vehicle_joint_input *j = &in->joints[i];
        vehicle_joint_track *t = &app->joints[i];
        t->age = age_up(t->age);
        t->fault = j->fault;
        t->hash_ok = j->hash_ok;
        if (!j->received) {
            continue;
        }
        if (!isfinite(j->angle_rad) || !isfinite(j->rate_rad_s) || !isfinite(j->torque_nm)) {
            *flags |= VEHICLE_FLAG_INPUT_REJECTED;
            continue;
        }
        t->angle = t->have ? unwrap(t->angle, j->angle_rad) : j->angle_rad;
        t->rate = j->rate_rad_s;
        t->torque = j->torque_nm;
        t->age = 0u;
        t->have = true;
    }
    app->nav_age = age_up(app->nav_age);
    if (in->nav.received) {
        if (vehicle_all_finite(in->nav.eta, VEHICLE_N_BODY) &&
            vehicle_all_finite(in->nav.nu, VEHICLE_N_BODY)) {
            for (i = 0; i < VEHICLE_N_BODY; ++i) {
                bool angle = i >= UVMS_IDX_PHI;
                app->eta[i] = angle && app->nav_have ? unwrap(app->eta[i], in->nav.eta[i])
                                                     : in->nav.eta[i];
                app->nu[i] = in->nav.nu[i];
            }
            app->nav_age = 0u;
            app->nav_have = true;
        } else {
            *flags |= VEHICLE_FLAG_INPUT_REJECTED;
        }
    }
    if (in->disturbance.received) {
        if (vehicle_all_finite(in->disturbance.f_d, VEHICLE_N_BODY)) {
            memcpy(app->f_d_measured, in->disturbance.f_d, sizeof app->f_d_measured);
        } else {
            *flags |= VEHICLE_FLAG_INPUT_REJECTED;
        }
    }
}

static bool settings_allowed(const vehicle_app *app)
{
    return app->state == VEHICLE_STATE_IDLE || app->state == VEHICLE_STATE_ARMED;
}

/* Gains, weights, mode and source change only in IDLE and ARMED: a change while the task runs
 * would step the torques (a mode switch moves the vehicle's share onto the arms at once). */
static void apply_settings(vehicle_app *app, const vehicle_operator_input *op, uint16_t *flags)
{
    int i;
    for (i = 0; i < UVMS_N_U; ++i) {
        if (!op->gains_received[i]) {
            continue;
        }
        if (settings_allowed(app) && isfinite(op->kp[i]) && op->kp[i] > 0.0f &&
            isfinite(op->kd[i]) && op->kd[i] > 0.0f) {
            app->kp[i] = op->kp[i];
            app->kd[i] = op->kd[i];
        } else {
            *flags |= VEHICLE_FLAG_COMMAND_REFUSED;
        }
    }
    if (op->weights_received) {
        bool ok = settings_allowed(app) && vehicle_all_finite(op->weights, UVMS_N_R);
        for (i = 0; ok && i < UVMS_N_R; ++i) {
            ok = op->weights[i] > 0.0f;
        }
        if (ok) {
            memcpy(app->weights, op->weights, sizeof app->weights);
        } else {
            *flags |= VEHICLE_FLAG_COMMAND_REFUSED;
        }
    }
    if (op->source_received) {
        if (settings_allowed(app) && op->disturbance_source < VEHICLE_DISTURBANCE_COUNT) {
            app->disturbance_source = op->disturbance_source;
        } else {
            *flags |= VEHICLE_FLAG_COMMAND_REFUSED;
        }
    }
}

static bool joint_answering(const vehicle_app *app, int i)
{
    return app->joints[i].have && app->joints[i].age < app->cfg.joint_timeout_periods;
}

/* The failsafe conditions failing now, and the configuration when it can be assembled. */
static uint16_t monitor(vehicle_app *app, uint8_t *joints_ok)
{
    uint16_t bits = 0u;
    float q_w[UVMS_N_W], q_c[UVMS_N_C];
    vehicle_assembly a;
    int i;
    *joints_ok = 0u;
    for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
        bool answering = joint_answering(app, i);
        if (!answering) {
            bits |= VEHICLE_FAULT_JOINT_TIMEOUT;
        }
        if (app->joints[i].fault) {
            bits |= VEHICLE_FAULT_JOINT_ERROR;
        }
        if (!app->joints[i].hash_ok) {
            bits |= VEHICLE_FAULT_JOINT_HASH;
        }
        if (answering && !app->joints[i].fault && app->joints[i].hash_ok) {
            *joints_ok |= (uint8_t)(1u << i);
        }
    }
    if (!app->nav_have || app->nav_age >= app->cfg.nav_timeout_periods) {
        bits |= VEHICLE_FAULT_NAV_TIMEOUT;
    }
    if ((bits & (VEHICLE_FAULT_JOINT_TIMEOUT | VEHICLE_FAULT_NAV_TIMEOUT)) != 0u) {
        app->residual = INFINITY;
        return bits;
    }
    for (i = 0; i < UVMS_N_W; ++i) {
        q_w[i] = app->joints[i].angle;
        q_c[i] = app->joints[UVMS_N_W + i].angle;
    }
    if (app->q_v_have) {
        vehicle_assemble(app->eta, q_w, q_c, app->q_all[UVMS_IDX_VALVE],
                         app->cfg.valve_iterations, &a, &app->work);
    } else {
        float q_v0;
        a.status = vehicle_valve_search(app->eta, q_w, q_c, &q_v0, &app->work);
        if (a.status == UVMS_OK) {
            vehicle_assemble(app->eta, q_w, q_c, q_v0, app->cfg.first_valve_iterations, &a,
                             &app->work);
        }
    }
    if (a.status != UVMS_OK) {
        app->kernel_status = a.status;
        app->residual = INFINITY;
        app->q_v_have = false;
        return bits | VEHICLE_FAULT_KERNEL;
    }
    memcpy(app->q_all, a.q_all, sizeof app->q_all);
    app->residual = a.residual;
    /* A configuration that does not close gives no trustworthy q_v to continue from: search
     * again next period. */
    app->q_v_have = a.residual <= app->cfg.closure_tolerance;
    if (!app->q_v_have) {
        bits |= VEHICLE_FAULT_CLOSURE;
    }
    return bits;
}

static void disturbance_of(const vehicle_app *app, float f_d[VEHICLE_N_BODY])
{
    if (app->disturbance_source == VEHICLE_DISTURBANCE_MEASURED) {
        memcpy(f_d, app->f_d_measured, sizeof(float) * VEHICLE_N_BODY);
    } else if (app->disturbance_source == VEHICLE_DISTURBANCE_OBSERVER) {
        memcpy(f_d, app->f_d_hat, sizeof(float) * VEHICLE_N_BODY);
    } else {
        memset(f_d, 0, sizeof(float) * VEHICLE_N_BODY);
    }
}

static void control_input(const vehicle_app *app, vehicle_control_in *ci)
{
    int i;
    memcpy(ci->q_all, app->q_all, sizeof ci->q_all);
    for (i = 0; i < UVMS_N_U; ++i) {
        ci->q_u_dot[i] = app->joints[i].rate;
    }
    memcpy(ci->q_all_d, app->q_all_d, sizeof ci->q_all_d);
    ci->t = app->t;
    ci->dt = app->cfg.dt;
    disturbance_of(app, ci->f_d);
    memcpy(ci->kp, app->kp, sizeof ci->kp);
    memcpy(ci->kd, app->kd, sizeof ci->kd);
    memcpy(ci->weights, app->weights, sizeof ci->weights);
    ci->mode = (float)app->mode;
}

/* Both kernels at the measured configuration with e = 0, as START will run them. */
static int dry_run(vehicle_app *app)
{
    vehicle_control_in ci;
    vehicle_control_out co;
    int status;
    control_input(app, &ci);
    memcpy(ci.q_all_d, app->q_all, sizeof ci.q_all_d);
    ci.t = 0.0f;
    status = vehicle_control_step(&ci, &co, &app->work);
    app->kernel_status = status;
    return status;
}

static void start_ramp(vehicle_app *app)
{
    if (app->ramp_left == 0u && app->joints_enabled) {
        memcpy(app->ramp_from, app->last_torque, sizeof app->ramp_from);
        app->ramp_left = app->cfg.fault_ramp_periods;
    }
}

static void enter_fault(vehicle_app *app, uint16_t bits)
{
    app->faults |= bits;
    app->state = VEHICLE_STATE_FAULTED;
    start_ramp(app);
}

static bool active(vehicle_state s)
{
    return s == VEHICLE_STATE_ARMED || s == VEHICLE_STATE_RUNNING || s == VEHICLE_STATE_DONE;
}

static void set_enable(vehicle_app *app, vehicle_outputs *out, bool enable)
{
    int i;
    app->joints_enabled = enable;
    app->enable_age = 0u;
    for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
        out->joints[i].send_enable = true;
    }
}

static void start_task(vehicle_app *app)
{
    memcpy(app->q_all_d, app->q_all, sizeof app->q_all_d);
    app->t = 0.0f;
    app->task_period = 0u;
    app->moved = false;
    app->state = VEHICLE_STATE_RUNNING;
}

static void handle_command(vehicle_app *app, const vehicle_operator_input *op, uint16_t readiness,
                           vehicle_outputs *out, uint16_t *flags)
{
    int i;
    bool refused = false;
    switch ((vehicle_command)op->command) {
    case VEHICLE_CMD_NONE:
        break;
    case VEHICLE_CMD_ARM:
        if (app->state == VEHICLE_STATE_IDLE) {
            if (readiness == 0u && app->ramp_left == 0u && dry_run(app) == UVMS_OK) {
                app->state = VEHICLE_STATE_ARMED;
                memset(app->last_torque, 0, sizeof app->last_torque);
                set_enable(app, out, true);
            } else {
                refused = true;
            }
        } else if (app->state != VEHICLE_STATE_ARMED) {
            refused = true;
        }
        break;
    case VEHICLE_CMD_DISARM:
        if (app->state == VEHICLE_STATE_ARMED) {
            app->state = VEHICLE_STATE_IDLE;
            set_enable(app, out, false);
        } else if (app->state == VEHICLE_STATE_DONE) {
            app->state = VEHICLE_STATE_IDLE;
            start_ramp(app);
        } else if (app->state != VEHICLE_STATE_IDLE) {
            refused = true;
        }
        break;
    case VEHICLE_CMD_START:
        /* The dry run again: gains, weights and mode may have changed since ARM. */
        if (app->state == VEHICLE_STATE_ARMED && dry_run(app) == UVMS_OK) {
            start_task(app);
        } else {
            refused = true;
        }
        break;
    case VEHICLE_CMD_STOP:
        /* Also in FAULTED (e.g. a fault detected in the same period): the operator's stop is
         * recorded. */
        if (active(app->state) || app->state == VEHICLE_STATE_FAULTED) {
            enter_fault(app, VEHICLE_FAULT_STOP);
        }
        break;
    case VEHICLE_CMD_CLEAR_FAULTS:
        if (app->state == VEHICLE_STATE_FAULTED && app->ramp_left == 0u &&
            !app->joints_enabled) {
            app->state = VEHICLE_STATE_IDLE;
            app->faults = 0u;
        } else if (app->state != VEHICLE_STATE_IDLE) {
            refused = true;
        }
        if (!refused) {
            /* Also in IDLE: a module may have latched an error before arming (e.g. its
             * command timeout while the vehicle started). */
            for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
                out->joints[i].send_clear = true;
            }
        }
        break;
    case VEHICLE_CMD_SET_MODE:
        if (settings_allowed(app) && op->mode <= UVMS_MODE_VEHICLE_COMPENSATION) {
            app->mode = op->mode;
        } else {
            refused = true;
        }
        break;
    default:
        refused = true;
        break;
    }
    if (refused) {
        *flags |= VEHICLE_FLAG_COMMAND_REFUSED;
    }
}

static bool all_zero(const float *v, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (v[i] != 0.0f) {
            return false;
        }
    }
    return true;
}

/* Forget the observer: estimate 0, no evaluation open, and its next period only takes the
 * joint rates (the kernel's "first call" state: docs/observer.md). */
static void observer_reset(vehicle_app *app)
{
    app->obs_running = false;
    app->obs_turning = false;
    app->obs_held = false;
    app->obs_step = -1;
    memset(app->f_d_hat, 0, sizeof app->f_d_hat);
    memset(app->r_unexplained, 0, sizeof app->r_unexplained);
}

/* Open an evaluation at this period's configuration and joint rates, with the mean tau_r
 * applied since the last capture (the allocated thrusts' wrench and the modules' reported
 * joint torques, at least one period of them) over dt = their number of periods (the momentum
 * balance of docs/observer.md over that interval); false when the kernel refuses the inputs. */
static bool observer_capture(vehicle_app *app)
{
    uvmsf_disturbance_observer_in *oi = &app->obs_in;
    const float n = (float)app->obs_periods;
    int i, status;
    memcpy(oi->q_all, app->q_all, sizeof oi->q_all);
    for (i = 0; i < UVMS_N_U; ++i) {
        oi->q_u_dot[i] = app->joints[i].rate;
    }
    for (i = 0; i < UVMS_N_R; ++i) {
        oi->tau_r[i] = app->obs_tau_sum[i] / n;
    }
    memcpy(oi->observer_state, app->obs_state, sizeof oi->observer_state);
    oi->dt = n * app->cfg.dt;
    oi->observer_bandwidth = app->cfg.observer_bandwidth;
    memcpy(oi->valve_friction, app->cfg.valve_friction, sizeof oi->valve_friction);
    memset(app->obs_tau_sum, 0, sizeof app->obs_tau_sum);
    app->obs_periods = 0u;
    status = uvmsf_disturbance_observer_begin(oi, &app->obs_out, &app->obs_work);
    if (status != UVMS_OK) {
        app->kernel_status = status;
        return false;
    }
    app->obs_step = 0;
    return true;
}

/* One observer period (source OBSERVER, ARMED/RUNNING/DONE); false when the kernel failed.
 * The kernel is too long for one period next to the controller (firmware/README.md, "Cost"):
 * an evaluation is opened at a period's configuration (observer_capture) and runs
 * observer_steps_per_period of its steps per period; when its last step has run, its result
 * is the estimate and the next period opens the next evaluation. So the estimate is the
 * kernel's at the configuration of ceil(N_STEPS / steps) periods before, updated that often.
 * The first period after a reset only records the joint rates (the estimate starts at 0). */
static bool observe(vehicle_app *app)
{
    int i, last, status;
    if (!app->obs_running) {
        memset(app->obs_state, 0, sizeof app->obs_state);
        for (i = 0; i < UVMS_N_U; ++i) {
            app->obs_state[i] = app->joints[i].rate;
        }
        memset(app->obs_tau_sum, 0, sizeof app->obs_tau_sum);
        app->obs_periods = 0u;
        app->obs_step = -1;
        memset(app->f_d_hat, 0, sizeof app->f_d_hat);
        memset(app->r_unexplained, 0, sizeof app->r_unexplained);
        app->obs_running = true;
        app->obs_turning = false;
        app->obs_held = false;
        return true;
    }
    if (app->obs_held) {
        return true;
    }
    /* The joint torques that acted over the last period: the modules' JointFeedback torque
     * (sensed less their seal estimate), not the commands, whose torque-loop and seal errors
     * the observer would take for a disturbance (docs/firmware_pil.md, "Observer inputs").
     * A module whose feedback is missing this period counts with its last torque; for long
     * the joint failsafe takes over. */
    for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
        app->obs_tau_sum[VEHICLE_N_BODY + i] += app->joints[i].torque;
    }
    if (app->obs_step < 0 && !observer_capture(app)) {
        return false;
    }
    last = app->obs_step + (int)app->cfg.observer_steps_per_period;
    if (last > UVMSF_DISTURBANCE_OBSERVER_N_STEPS) {
        last = UVMSF_DISTURBANCE_OBSERVER_N_STEPS;
    }
    for (i = app->obs_step; i < last; ++i) {
        uvmsf_disturbance_observer_step(&app->obs_in, &app->obs_out, &app->obs_work, i);
    }
    app->obs_step = last;
    if (last < UVMSF_DISTURBANCE_OBSERVER_N_STEPS) {
        return true;
    }
    app->obs_step = -1;
    status = uvmsf_disturbance_observer_finish(&app->obs_in, &app->obs_out, &app->obs_work);
    if (status != UVMS_OK) {
        app->kernel_status = status;
        return false;
    }
    memcpy(app->obs_state, app->obs_out.observer_state_next, sizeof app->obs_state);
    memcpy(app->f_d_hat, app->obs_out.f_d_hat, sizeof app->f_d_hat);
    memcpy(app->r_unexplained, app->obs_out.r_unexplained, sizeof app->r_unexplained);
    return true;
}

/* RUNNING and DONE: one control step; false when a kernel failed. */
static bool control(vehicle_app *app, vehicle_outputs *out, uint16_t *flags)
{
    vehicle_control_in ci;
    vehicle_control_out co;
    bool limited = false, nonfinite = false;
    int i, status;
    control_input(app, &ci);
    status = vehicle_control_step(&ci, &co, &app->work);
    app->kernel_status = status;
    out->telemetry.rho_G_v = co.rho_G_v;
    if (status != UVMS_OK) {
        return false;
    }
    for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
        float tq = vehicle_guard_torque(co.tau_r[VEHICLE_N_BODY + i], app->cfg.joint_capacity,
                                        &limited, &nonfinite);
        out->joints[i].torque_nm = tq;
        app->last_torque[i] = tq;
    }
    for (i = 0; i < VEHICLE_N_BODY; ++i) {
        /* The kernel guarantees finite outputs; the guard stays as defence in depth. */
        out->wrench[i] = isfinite(co.tau_r[i]) ? co.tau_r[i] : 0.0f;
        nonfinite = nonfinite || !isfinite(co.tau_r[i]);
    }
    if (limited) {
        *flags |= VEHICLE_FLAG_TORQUE_LIMITED;
    }
    if (nonfinite) {
        *flags |= VEHICLE_FLAG_NONFINITE_OUTPUT;
    }
    memcpy(out->telemetry.q_all_d, app->q_all_d, sizeof out->telemetry.q_all_d);
    memcpy(out->telemetry.q_u_dot_d, co.q_u_dot_d, sizeof out->telemetry.q_u_dot_d);
    out->telemetry.t = app->t;
    if (app->state == VEHICLE_STATE_RUNNING) {
        /* At the end of the turn the valve comes to rest, where its friction can take any
         * value within +-Tc that the momentum residual cannot tell from the disturbance, and
         * the encoder rates' noise flips the model's smooth Coulomb term: the estimate is held
         * from when the desired valve speed falls below observer_hold_speed after it has been
         * above it (docs/firmware_pil.md, "Observer inputs"). */
        float valve_speed = fabsf(co.q_all_d_next[UVMS_IDX_VALVE] -
                                  app->q_all_d[UVMS_IDX_VALVE]) / app->cfg.dt;
        if (app->obs_running) {
            if (valve_speed >= app->cfg.observer_hold_speed) {
                app->obs_turning = true;
            } else if (app->obs_turning) {
                app->obs_held = true;
            }
        }
        memcpy(app->q_all_d, co.q_all_d_next, sizeof app->q_all_d);
        ++app->task_period;
        /* t from the period count: summing dt in float would drift by ~1e-4 s over 30 s. */
        app->t = (float)app->task_period * app->cfg.dt;
        if (!all_zero(co.q_u_dot_d, UVMS_N_U)) {
            app->moved = true;
        } else if (app->moved) {
            app->state = VEHICLE_STATE_DONE;
            app->obs_held = app->obs_running;
        }
    }
    return true;
}

/* The body wrench through the allocation while controlled; otherwise every ESC at neutral and
 * the servos where they are (a tilt swing with no thrust would only load the servos). */
static void drive_thrusters(vehicle_app *app, vehicle_outputs *out, bool controlled,
                            uint16_t *flags)
{
    int i;
    if (controlled) {
        thruster_allocation_output a;
        uint32_t f = thruster_allocate(&app->alloc, &app->alloc_cfg, out->wrench, app->cfg.dt, &a);
        for (i = 0; i < VEHICLE_N_THRUSTERS; ++i) {
            app->servo_pulse_us[i] = a.servo_pulse_us[i];
            out->thrusters.esc_pulse_us[i] = vehicle_guard_pulse(a.esc_pulse_us[i]);
            out->telemetry.thrust[i] = a.thrust[i];
            out->telemetry.tilt[i] = a.tilt[i];
        }
        memcpy(out->telemetry.thrust_wrench, a.wrench, sizeof out->telemetry.thrust_wrench);
        out->telemetry.alloc_flags = f;
        if ((f & THRUSTER_ALLOC_SATURATED) != 0u) {
            *flags |= VEHICLE_FLAG_THRUST_SATURATED;
        }
    } else {
        for (i = 0; i < VEHICLE_N_THRUSTERS; ++i) {
            out->thrusters.esc_pulse_us[i] = (uint16_t)VEHICLE_PULSE_NEUTRAL_US;
            out->telemetry.tilt[i] = app->alloc.tilt[i];
        }
    }
    for (i = 0; i < VEHICLE_N_THRUSTERS; ++i) {
        out->thrusters.servo_pulse_us[i] = vehicle_guard_pulse(app->servo_pulse_us[i]);
    }
}

static void ramp_outputs(vehicle_app *app, vehicle_outputs *out, uint16_t *flags)
{
    float share;
    int i;
    --app->ramp_left;
    share = (float)app->ramp_left / (float)app->cfg.fault_ramp_periods;
    for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
        out->joints[i].torque_nm =
            vehicle_guard_torque(app->ramp_from[i] * share, app->cfg.joint_capacity, NULL, NULL);
        app->last_torque[i] = out->joints[i].torque_nm;
    }
    *flags |= VEHICLE_FLAG_RAMPING;
    if (app->ramp_left == 0u) {
        set_enable(app, out, false);
    }
}

void vehicle_app_period(vehicle_app *app, const vehicle_inputs *in, vehicle_outputs *out)
{
    uint16_t flags = 0u, readiness, failing;
    uint8_t joints_ok;
    float q_v_before = app->q_all[UVMS_IDX_VALVE];
    bool controlled = false;
    int i;
    memset(out, 0, sizeof *out);
    ++app->period;
    track_inputs(app, in, &flags);
    apply_settings(app, &in->op, &flags);
    readiness = monitor(app, &joints_ok);

    failing = (uint16_t)(readiness & FAILSAFE_BITS);
    if (active(app->state) && failing != 0u) {
        enter_fault(app, failing);
    }
    handle_command(app, &in->op, readiness, out, &flags);

    if (active(app->state) && app->disturbance_source == VEHICLE_DISTURBANCE_OBSERVER) {
        if (!observe(app)) {
            observer_reset(app);
            enter_fault(app, VEHICLE_FAULT_KERNEL);
        }
    } else {
        observer_reset(app);
    }
    if (app->state == VEHICLE_STATE_RUNNING || app->state == VEHICLE_STATE_DONE) {
        controlled = control(app, out, &flags);
        if (!controlled) {
            enter_fault(app, VEHICLE_FAULT_KERNEL);
        }
    }
    if (!controlled) {
        memset(out->wrench, 0, sizeof out->wrench);
        for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
            out->joints[i].torque_nm = 0.0f;
        }
        if (app->ramp_left > 0u) {
            ramp_outputs(app, out, &flags);
        } else if (app->state != VEHICLE_STATE_ARMED) {
            memset(app->last_torque, 0, sizeof app->last_torque);
        }
    }

    /* Disabled modules get the disable again now and then (one that restarted or missed the
     * frame); an enable is sent only on the transition. */
    if (!app->joints_enabled) {
        app->enable_age = age_up(app->enable_age);
        if (app->enable_age >= app->cfg.enable_refresh_periods) {
            set_enable(app, out, false);
        }
    }
    for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
        out->joints[i].enable = app->joints_enabled;
    }
    drive_thrusters(app, out, controlled, &flags);

    out->state = (uint8_t)app->state;
    out->mode = app->mode;
    out->disturbance_source = app->disturbance_source;
    out->faults = app->faults;
    out->readiness = readiness;
    out->joints_ok = joints_ok;
    out->flags = flags;
    out->telemetry.period = app->period;
    memcpy(out->telemetry.q_all, app->q_all, sizeof out->telemetry.q_all);
    for (i = 0; i < VEHICLE_N_BODY; ++i) {
        out->telemetry.tau_r[i] = out->wrench[i];
    }
    for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
        out->telemetry.tau_r[VEHICLE_N_BODY + i] = out->joints[i].torque_nm;
    }
    /* The body wrench that acts over this period, the observer's next input: the allocated
     * thrusts' (not the demanded one: while a servo turns, the allocation withholds thrust,
     * and the demanded wrench would read as a disturbance). The joint torques of this period
     * come with the modules' next feedback (observe). */
    if (app->obs_running && !app->obs_held) {
        for (i = 0; i < VEHICLE_N_BODY; ++i) {
            app->obs_tau_sum[i] += out->telemetry.thrust_wrench[i];
        }
        ++app->obs_periods;
    }
    disturbance_of(app, out->telemetry.f_d);
    memcpy(out->telemetry.f_d_hat, app->f_d_hat, sizeof out->telemetry.f_d_hat);
    memcpy(out->telemetry.r_unexplained, app->r_unexplained,
           sizeof out->telemetry.r_unexplained);
    out->telemetry.residual = isfinite(app->residual) ? app->residual : -1.0f;
    {
        float rate = (app->q_all[UVMS_IDX_VALVE] - q_v_before) / app->cfg.dt;
        out->telemetry.valve_rate = isfinite(rate) ? rate : 0.0f;
    }
    out->telemetry.kernel_status = app->kernel_status;
}
