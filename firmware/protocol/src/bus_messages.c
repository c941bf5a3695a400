/* Messages in physical units <-> frames (protocol/bus_messages.h) over cantools' raw
 * pack/unpack code. Per-node kinds use the code of their first node's message: the copies
 * have the same layout (tests/test_protocol.py compares the DBC, test_protocol_messages.c
 * the generated code). */
#include "protocol/bus_messages.h"

#include <math.h>
#include <string.h>

#include "bus_codec.h"
#include "protocol/bus_e2e.h"
#include "protocol/uvms_bus.h"

static const uvms_bus_descriptor k_table[UVMS_BUS_N_MESSAGES] = UVMS_BUS_MESSAGE_TABLE;

const uvms_bus_descriptor *uvms_bus_table(void)
{
    return k_table;
}

const uvms_bus_descriptor *uvms_bus_find(uint32_t id)
{
    unsigned lo = 0u, hi = UVMS_BUS_N_MESSAGES;
    while (lo < hi) {
        unsigned mid = lo + (hi - lo) / 2u;
        if (k_table[mid].id == id) {
            return &k_table[mid];
        }
        if (k_table[mid].id < id) {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    return 0;
}

/* Row of each kind's first message: a kind's rows are consecutive with consecutive nodes
 * (codegen/protocol.py first_rows checks it), so the lookup is O(1). It was a scan of the
 * table, about 100 instructions per frame sent and per frame received (re-encoding check). */
static const uint8_t k_first_row[UVMS_MSG_KIND_COUNT] = UVMS_BUS_KIND_FIRST_ROW;

const uvms_bus_descriptor *uvms_bus_lookup(uvms_msg_kind kind, uint8_t node)
{
    unsigned i;
    if ((unsigned)kind >= (unsigned)UVMS_MSG_KIND_COUNT) {
        return 0;
    }
    i = k_first_row[kind];
    if (k_table[i].per_node) {
        /* unsigned: a node below the first wraps to a row the kind check refuses */
        i += (unsigned)node - (unsigned)k_table[i].node;
        if (i >= UVMS_BUS_N_MESSAGES || k_table[i].kind != (uint8_t)kind ||
            k_table[i].node != node) {
            return 0;
        }
    }
    return &k_table[i];
}

unsigned uvms_bus_index(const uvms_bus_descriptor *d)
{
    return (unsigned)(d - k_table);
}

bool uvms_bus_carries(fw_bus bus, uint8_t bus_class)
{
    switch (bus) {
    case FW_BUS_WORKING_ARM:
    case FW_BUS_CLAMPING_ARM:
        return bus_class == UVMS_BUS_CLASS_ARM;
    case FW_BUS_HOST:
        return bus_class == UVMS_BUS_CLASS_HOST;
    case FW_BUS_SIM:
        return bus_class == UVMS_BUS_CLASS_SIM;
    case FW_BUS_COUNT:
    default:
        return false;
    }
}

uint8_t uvms_bus_module_index(fw_bus arm, uint8_t node)
{
    if (node < 1u || node > UVMS_BUS_NODES_PER_ARM) {
        return 0xFFu;
    }
    if (arm == FW_BUS_WORKING_ARM) {
        return (uint8_t)(node - 1u);
    }
    if (arm == FW_BUS_CLAMPING_ARM) {
        return (uint8_t)(UVMS_BUS_NODES_PER_ARM + node - 1u);
    }
    return 0xFFu;
}

/* ------------------------------------------------------------------ scaling */

static void raise_status(uvms_tx_status *st, uvms_tx_status s)
{
    if (s > *st) {
        *st = s;
    }
}

/* Nearest raw value, half away from zero; clamped to [lo, hi] (the DBC range). The clamp comes
 * first so that the conversion to int32 is always defined. */
static int32_t to_raw(float x, float inv_scale, int32_t lo, int32_t hi, uvms_tx_status *st)
{
    float r;
    int32_t i;
    float frac;
    if (!isfinite(x)) {
        raise_status(st, UVMS_TX_NONFINITE);
        return 0;
    }
    r = x * inv_scale;
    if (!(r < (float)hi + 0.5f)) {
        raise_status(st, UVMS_TX_CLAMPED);
        return hi;
    }
    if (!(r > (float)lo - 0.5f)) {
        raise_status(st, UVMS_TX_CLAMPED);
        return lo;
    }
    i = (int32_t)r;
    frac = r - (float)i;
    if (frac >= 0.5f) {
        ++i;
    } else if (frac <= -0.5f) {
        --i;
    }
    return i;
}

static float to_phys(int32_t raw, float scale)
{
    return (float)raw * scale;
}

/* Integer signals are never clamped: a value out of range makes the message invalid. */
static void check_int(int64_t v, int64_t lo, int64_t hi, uvms_tx_status *st)
{
    if (v < lo || v > hi) {
        raise_status(st, UVMS_TX_INVALID);
    }
}

#define RAW(x, SIG) \
    to_raw((x), UVMS_BUS_##SIG##_INV_SCALE, UVMS_BUS_##SIG##_RAW_MIN, UVMS_BUS_##SIG##_RAW_MAX, &st)
#define PHYS(raw, SIG) to_phys((int32_t)(raw), UVMS_BUS_##SIG##_SCALE)
#define CHECK(v, SIG) \
    check_int((int64_t)(v), (int64_t)UVMS_BUS_##SIG##_RAW_MIN, (int64_t)UVMS_BUS_##SIG##_RAW_MAX, &st)

static uint32_t word_of(const uint8_t b[4])
{
    return (uint32_t)b[0] | ((uint32_t)b[1] << 8) | ((uint32_t)b[2] << 16) | ((uint32_t)b[3] << 24);
}

static void bytes_of(uint32_t w, uint8_t b[4])
{
    b[0] = (uint8_t)(w & 0xFFu);
    b[1] = (uint8_t)((w >> 8) & 0xFFu);
    b[2] = (uint8_t)((w >> 16) & 0xFFu);
    b[3] = (uint8_t)((w >> 24) & 0xFFu);
}

/* ------------------------------------------------------------------ payloads */

/* Fill data[0..dlc) from @p m (E2E fields 0). Returns the status; data is meaningless when it
 * is NONFINITE or INVALID. */
static uvms_tx_status pack_payload(const uvms_bus_descriptor *d, const uvms_bus_msg *m,
                                   uint8_t *data)
{
    uvms_tx_status st = UVMS_TX_OK;
    int rc = 0;
    switch ((uvms_msg_kind)d->kind) {
    case UVMS_MSG_JOINT_ENABLE: {
        struct uvms_bus_joint_enable1_t s = {0};
        s.enable = m->u.enable.enable ? 1u : 0u;
        rc = uvms_bus_joint_enable1_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_JOINT_TORQUE_CMD: {
        struct uvms_bus_joint_torque_cmd1_t s = {0};
        s.torque = (int16_t)RAW(m->u.torque_cmd.torque_nm, JOINT_TORQUE_CMD_TORQUE);
        rc = uvms_bus_joint_torque_cmd1_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_JOINT_FEEDBACK: {
        struct uvms_bus_joint_feedback1_t s = {0};
        const uvms_joint_feedback *f = &m->u.feedback;
        s.enabled = f->enabled ? 1u : 0u;
        s.fault = f->fault ? 1u : 0u;
        s.saturated = f->saturated ? 1u : 0u;
        s.limited = f->limited ? 1u : 0u;
        s.angle = RAW(f->angle_rad, JOINT_FEEDBACK_ANGLE);
        s.rate = (int16_t)RAW(f->rate_rad_s, JOINT_FEEDBACK_RATE);
        s.torque = (int16_t)RAW(f->torque_nm, JOINT_FEEDBACK_TORQUE);
        rc = uvms_bus_joint_feedback1_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_JOINT_ERROR_CLEAR: {
        struct uvms_bus_joint_error_clear1_t s = {0};
        s.mask = m->u.error_clear.mask;
        rc = uvms_bus_joint_error_clear1_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_JOINT_HASH_QUERY: {
        struct uvms_bus_joint_hash_query1_t s = {0};
        CHECK(m->u.hash_word.index, JOINT_HASH_QUERY_WORD_INDEX);
        s.word_index = m->u.hash_word.index;
        s.word = word_of(m->u.hash_word.bytes);
        rc = uvms_bus_joint_hash_query1_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_JOINT_HASH_REPLY: {
        struct uvms_bus_joint_hash_reply1_t s = {0};
        CHECK(m->u.hash_word.index, JOINT_HASH_REPLY_WORD_INDEX);
        s.word_index = m->u.hash_word.index;
        s.word = word_of(m->u.hash_word.bytes);
        rc = uvms_bus_joint_hash_reply1_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_JOINT_HEARTBEAT: {
        struct uvms_bus_joint_heartbeat1_t s = {0};
        CHECK(m->u.heartbeat.state, JOINT_HEARTBEAT_STATE);
        if (m->u.heartbeat.errors > (UVMS_JOINT_ERR_WATCHDOG_RESET << 1) - 1u) {
            raise_status(&st, UVMS_TX_INVALID); /* reserved error bits */
        }
        s.state = m->u.heartbeat.state;
        s.errors = m->u.heartbeat.errors;
        s.uptime = m->u.heartbeat.uptime_ms;
        rc = uvms_bus_joint_heartbeat1_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_OPERATOR_COMMAND: {
        struct uvms_bus_operator_command_t s = {0};
        CHECK(m->u.operator_command.command, OPERATOR_COMMAND_COMMAND);
        CHECK(m->u.operator_command.mode, OPERATOR_COMMAND_MODE);
        CHECK(m->u.operator_command.source, OPERATOR_COMMAND_SOURCE);
        s.command = m->u.operator_command.command;
        s.mode = m->u.operator_command.mode;
        s.source = m->u.operator_command.source;
        rc = uvms_bus_operator_command_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_OPERATOR_GAINS: {
        struct uvms_bus_operator_gains_t s = {0};
        CHECK(m->u.gains.joint, OPERATOR_GAINS_JOINT);
        s.joint = m->u.gains.joint;
        s.kp = (uint16_t)RAW(m->u.gains.kp, OPERATOR_GAINS_KP);
        s.kd = (uint16_t)RAW(m->u.gains.kd, OPERATOR_GAINS_KD);
        rc = uvms_bus_operator_gains_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_NAV_POSITION: {
        struct uvms_bus_nav_position_t s = {0};
        s.x = RAW(m->u.vec3.v[0], NAV_POSITION_X);
        s.y = RAW(m->u.vec3.v[1], NAV_POSITION_Y);
        s.z = RAW(m->u.vec3.v[2], NAV_POSITION_Z);
        rc = uvms_bus_nav_position_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_NAV_ATTITUDE: {
        struct uvms_bus_nav_attitude_t s = {0};
        s.phi = RAW(m->u.vec3.v[0], NAV_ATTITUDE_PHI);
        s.theta = RAW(m->u.vec3.v[1], NAV_ATTITUDE_THETA);
        s.psi = RAW(m->u.vec3.v[2], NAV_ATTITUDE_PSI);
        rc = uvms_bus_nav_attitude_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_NAV_LINEAR_VELOCITY: {
        struct uvms_bus_nav_linear_velocity_t s = {0};
        s.u = RAW(m->u.vec3.v[0], NAV_LINEAR_VELOCITY_U);
        s.v = RAW(m->u.vec3.v[1], NAV_LINEAR_VELOCITY_V);
        s.w = RAW(m->u.vec3.v[2], NAV_LINEAR_VELOCITY_W);
        rc = uvms_bus_nav_linear_velocity_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_NAV_ANGULAR_VELOCITY: {
        struct uvms_bus_nav_angular_velocity_t s = {0};
        s.p = RAW(m->u.vec3.v[0], NAV_ANGULAR_VELOCITY_P);
        s.q = RAW(m->u.vec3.v[1], NAV_ANGULAR_VELOCITY_Q);
        s.r = RAW(m->u.vec3.v[2], NAV_ANGULAR_VELOCITY_R);
        rc = uvms_bus_nav_angular_velocity_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_VEHICLE_STATUS: {
        struct uvms_bus_vehicle_status_t s = {0};
        const uvms_vehicle_status *v = &m->u.vehicle_status;
        CHECK(v->state, VEHICLE_STATUS_STATE);
        CHECK(v->mode, VEHICLE_STATUS_MODE);
        CHECK(v->joints_ok, VEHICLE_STATUS_JOINTS_OK);
        CHECK(v->kernel_status, VEHICLE_STATUS_KERNEL_STATUS);
        if (v->faults > (UVMS_VEHICLE_FAULT_OVERRUN << 1) - 1u) {
            raise_status(&st, UVMS_TX_INVALID); /* reserved fault bits */
        }
        s.state = v->state;
        s.mode = v->mode;
        s.faults = v->faults;
        s.joints_ok = v->joints_ok;
        s.kernel_status = v->kernel_status;
        s.period_overruns = v->period_overruns;
        rc = uvms_bus_vehicle_status_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_VEHICLE_VALVE: {
        struct uvms_bus_vehicle_valve_t s = {0};
        s.valve_angle = (int16_t)RAW(m->u.valve.angle_rad, VEHICLE_VALVE_VALVE_ANGLE);
        s.valve_angle_desired =
            (int16_t)RAW(m->u.valve.angle_desired_rad, VEHICLE_VALVE_VALVE_ANGLE_DESIRED);
        s.valve_rate = (int16_t)RAW(m->u.valve.rate_rad_s, VEHICLE_VALVE_VALVE_RATE);
        rc = uvms_bus_vehicle_valve_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_VEHICLE_FORCE: {
        struct uvms_bus_vehicle_force_t s = {0};
        s.fx = (int16_t)RAW(m->u.vec3.v[0], VEHICLE_FORCE_FX);
        s.fy = (int16_t)RAW(m->u.vec3.v[1], VEHICLE_FORCE_FY);
        s.fz = (int16_t)RAW(m->u.vec3.v[2], VEHICLE_FORCE_FZ);
        rc = uvms_bus_vehicle_force_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_DISTURBANCE_WRENCH: {
        struct uvms_bus_disturbance_wrench_t s = {0};
        s.fx = (int16_t)RAW(m->u.vec3.v[0], DISTURBANCE_WRENCH_FX);
        s.fy = (int16_t)RAW(m->u.vec3.v[1], DISTURBANCE_WRENCH_FY);
        s.mz = (int16_t)RAW(m->u.vec3.v[2], DISTURBANCE_WRENCH_MZ);
        rc = uvms_bus_disturbance_wrench_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_VEHICLE_DISTURBANCE: {
        struct uvms_bus_vehicle_disturbance_t s = {0};
        const uvms_vehicle_disturbance *v = &m->u.disturbance;
        CHECK(v->source, VEHICLE_DISTURBANCE_SOURCE);
        s.source = v->source;
        s.fx_hat = (int16_t)RAW(v->fx_hat, VEHICLE_DISTURBANCE_FX_HAT);
        s.fy_hat = (int16_t)RAW(v->fy_hat, VEHICLE_DISTURBANCE_FY_HAT);
        s.unexplained = (uint16_t)RAW(v->unexplained, VEHICLE_DISTURBANCE_UNEXPLAINED);
        rc = uvms_bus_vehicle_disturbance_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_VEHICLE_MOMENT: {
        struct uvms_bus_vehicle_moment_t s = {0};
        s.mx = (int16_t)RAW(m->u.vec3.v[0], VEHICLE_MOMENT_MX);
        s.my = (int16_t)RAW(m->u.vec3.v[1], VEHICLE_MOMENT_MY);
        s.mz = (int16_t)RAW(m->u.vec3.v[2], VEHICLE_MOMENT_MZ);
        rc = uvms_bus_vehicle_moment_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_PERIOD_SYNC: {
        struct uvms_bus_period_sync_t s = {0};
        s.period = m->u.period_sync.period;
        rc = uvms_bus_period_sync_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_JOINT_SIM_SAMPLE: {
        struct uvms_bus_joint_sim_sample0_t s = {0};
        CHECK(m->u.sim_sample.torque_adc, JOINT_SIM_SAMPLE_TORQUE_ADC);
        CHECK(m->u.sim_sample.hw_faults, JOINT_SIM_SAMPLE_HW_FAULTS);
        s.torque_adc = m->u.sim_sample.torque_adc;
        s.hw_faults = m->u.sim_sample.hw_faults;
        s.encoder = m->u.sim_sample.encoder_count;
        rc = uvms_bus_joint_sim_sample0_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_JOINT_SIM_DUTY: {
        struct uvms_bus_joint_sim_duty0_t s = {0};
        CHECK(m->u.sim_duty.duty, JOINT_SIM_DUTY_DUTY);
        s.duty = m->u.sim_duty.duty;
        rc = uvms_bus_joint_sim_duty0_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_VEHICLE_THRUSTER_ESC: {
        struct uvms_bus_vehicle_thruster_esc_t s = {0};
        const uint16_t *p = m->u.pulses.pulse_us;
        CHECK(p[0], VEHICLE_THRUSTER_ESC_ESC0);
        CHECK(p[1], VEHICLE_THRUSTER_ESC_ESC1);
        CHECK(p[2], VEHICLE_THRUSTER_ESC_ESC2);
        CHECK(p[3], VEHICLE_THRUSTER_ESC_ESC3);
        s.esc0 = p[0];
        s.esc1 = p[1];
        s.esc2 = p[2];
        s.esc3 = p[3];
        rc = uvms_bus_vehicle_thruster_esc_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_VEHICLE_THRUSTER_SERVO: {
        struct uvms_bus_vehicle_thruster_servo_t s = {0};
        const uint16_t *p = m->u.pulses.pulse_us;
        CHECK(p[0], VEHICLE_THRUSTER_SERVO_SERVO0);
        CHECK(p[1], VEHICLE_THRUSTER_SERVO_SERVO1);
        CHECK(p[2], VEHICLE_THRUSTER_SERVO_SERVO2);
        CHECK(p[3], VEHICLE_THRUSTER_SERVO_SERVO3);
        s.servo0 = p[0];
        s.servo1 = p[1];
        s.servo2 = p[2];
        s.servo3 = p[3];
        rc = uvms_bus_vehicle_thruster_servo_pack(data, &s, d->dlc);
        break;
    }
    case UVMS_MSG_KIND_COUNT:
    default:
        return UVMS_TX_INVALID;
    }
    if (rc != (int)d->dlc) {
        raise_status(&st, UVMS_TX_INVALID);
    }
    return st;
}

void uvms_bus_decode_payload(const uvms_bus_descriptor *d, const fw_can_frame *f,
                             uvms_bus_msg *m)
{
    const uint8_t *data = f->data;
    size_t n = d->dlc;
    memset(m, 0, sizeof(*m));
    m->kind = (uvms_msg_kind)d->kind;
    m->node = d->per_node ? d->node : 0u;
    m->counter = uvms_e2e_counter(f);
    switch ((uvms_msg_kind)d->kind) {
    case UVMS_MSG_JOINT_ENABLE: {
        struct uvms_bus_joint_enable1_t s;
        (void)uvms_bus_joint_enable1_unpack(&s, data, n);
        m->u.enable.enable = s.enable != 0u;
        break;
    }
    case UVMS_MSG_JOINT_TORQUE_CMD: {
        struct uvms_bus_joint_torque_cmd1_t s;
        (void)uvms_bus_joint_torque_cmd1_unpack(&s, data, n);
        m->u.torque_cmd.torque_nm = PHYS(s.torque, JOINT_TORQUE_CMD_TORQUE);
        break;
    }
    case UVMS_MSG_JOINT_FEEDBACK: {
        struct uvms_bus_joint_feedback1_t s;
        uvms_joint_feedback *fb = &m->u.feedback;
        (void)uvms_bus_joint_feedback1_unpack(&s, data, n);
        fb->enabled = s.enabled != 0u;
        fb->fault = s.fault != 0u;
        fb->saturated = s.saturated != 0u;
        fb->limited = s.limited != 0u;
        fb->angle_rad = PHYS(s.angle, JOINT_FEEDBACK_ANGLE);
        fb->rate_rad_s = PHYS(s.rate, JOINT_FEEDBACK_RATE);
        fb->torque_nm = PHYS(s.torque, JOINT_FEEDBACK_TORQUE);
        break;
    }
    case UVMS_MSG_JOINT_ERROR_CLEAR: {
        struct uvms_bus_joint_error_clear1_t s;
        (void)uvms_bus_joint_error_clear1_unpack(&s, data, n);
        m->u.error_clear.mask = s.mask;
        break;
    }
    case UVMS_MSG_JOINT_HASH_QUERY: {
        struct uvms_bus_joint_hash_query1_t s;
        (void)uvms_bus_joint_hash_query1_unpack(&s, data, n);
        m->u.hash_word.index = s.word_index;
        bytes_of(s.word, m->u.hash_word.bytes);
        break;
    }
    case UVMS_MSG_JOINT_HASH_REPLY: {
        struct uvms_bus_joint_hash_reply1_t s;
        (void)uvms_bus_joint_hash_reply1_unpack(&s, data, n);
        m->u.hash_word.index = s.word_index;
        bytes_of(s.word, m->u.hash_word.bytes);
        break;
    }
    case UVMS_MSG_JOINT_HEARTBEAT: {
        struct uvms_bus_joint_heartbeat1_t s;
        (void)uvms_bus_joint_heartbeat1_unpack(&s, data, n);
        m->u.heartbeat.state = s.state;
        m->u.heartbeat.errors = s.errors;
        m->u.heartbeat.uptime_ms = s.uptime;
        break;
    }
    case UVMS_MSG_OPERATOR_COMMAND: {
        struct uvms_bus_operator_command_t s;
        (void)uvms_bus_operator_command_unpack(&s, data, n);
        m->u.operator_command.command = s.command;
        m->u.operator_command.mode = s.mode;
        m->u.operator_command.source = s.source;
        break;
    }
    case UVMS_MSG_OPERATOR_GAINS: {
        struct uvms_bus_operator_gains_t s;
        (void)uvms_bus_operator_gains_unpack(&s, data, n);
        m->u.gains.joint = s.joint;
        m->u.gains.kp = PHYS(s.kp, OPERATOR_GAINS_KP);
        m->u.gains.kd = PHYS(s.kd, OPERATOR_GAINS_KD);
        break;
    }
    case UVMS_MSG_NAV_POSITION: {
        struct uvms_bus_nav_position_t s;
        (void)uvms_bus_nav_position_unpack(&s, data, n);
        m->u.vec3.v[0] = PHYS(s.x, NAV_POSITION_X);
        m->u.vec3.v[1] = PHYS(s.y, NAV_POSITION_Y);
        m->u.vec3.v[2] = PHYS(s.z, NAV_POSITION_Z);
        break;
    }
    case UVMS_MSG_NAV_ATTITUDE: {
        struct uvms_bus_nav_attitude_t s;
        (void)uvms_bus_nav_attitude_unpack(&s, data, n);
        m->u.vec3.v[0] = PHYS(s.phi, NAV_ATTITUDE_PHI);
        m->u.vec3.v[1] = PHYS(s.theta, NAV_ATTITUDE_THETA);
        m->u.vec3.v[2] = PHYS(s.psi, NAV_ATTITUDE_PSI);
        break;
    }
    case UVMS_MSG_NAV_LINEAR_VELOCITY: {
        struct uvms_bus_nav_linear_velocity_t s;
        (void)uvms_bus_nav_linear_velocity_unpack(&s, data, n);
        m->u.vec3.v[0] = PHYS(s.u, NAV_LINEAR_VELOCITY_U);
        m->u.vec3.v[1] = PHYS(s.v, NAV_LINEAR_VELOCITY_V);
        m->u.vec3.v[2] = PHYS(s.w, NAV_LINEAR_VELOCITY_W);
        break;
    }
    case UVMS_MSG_NAV_ANGULAR_VELOCITY: {
        struct uvms_bus_nav_angular_velocity_t s;
        (void)uvms_bus_nav_angular_velocity_unpack(&s, data, n);
        m->u.vec3.v[0] = PHYS(s.p, NAV_ANGULAR_VELOCITY_P);
        m->u.vec3.v[1] = PHYS(s.q, NAV_ANGULAR_VELOCITY_Q);
        m->u.vec3.v[2] = PHYS(s.r, NAV_ANGULAR_VELOCITY_R);
        break;
    }
    case UVMS_MSG_VEHICLE_STATUS: {
        struct uvms_bus_vehicle_status_t s;
        uvms_vehicle_status *v = &m->u.vehicle_status;
        (void)uvms_bus_vehicle_status_unpack(&s, data, n);
        v->state = s.state;
        v->mode = s.mode;
        v->faults = s.faults;
        v->joints_ok = s.joints_ok;
        v->kernel_status = s.kernel_status;
        v->period_overruns = s.period_overruns;
        break;
    }
    case UVMS_MSG_VEHICLE_VALVE: {
        struct uvms_bus_vehicle_valve_t s;
        (void)uvms_bus_vehicle_valve_unpack(&s, data, n);
        m->u.valve.angle_rad = PHYS(s.valve_angle, VEHICLE_VALVE_VALVE_ANGLE);
        m->u.valve.angle_desired_rad =
            PHYS(s.valve_angle_desired, VEHICLE_VALVE_VALVE_ANGLE_DESIRED);
        m->u.valve.rate_rad_s = PHYS(s.valve_rate, VEHICLE_VALVE_VALVE_RATE);
        break;
    }
    case UVMS_MSG_VEHICLE_FORCE: {
        struct uvms_bus_vehicle_force_t s;
        (void)uvms_bus_vehicle_force_unpack(&s, data, n);
        m->u.vec3.v[0] = PHYS(s.fx, VEHICLE_FORCE_FX);
        m->u.vec3.v[1] = PHYS(s.fy, VEHICLE_FORCE_FY);
        m->u.vec3.v[2] = PHYS(s.fz, VEHICLE_FORCE_FZ);
        break;
    }
    case UVMS_MSG_DISTURBANCE_WRENCH: {
        struct uvms_bus_disturbance_wrench_t s;
        (void)uvms_bus_disturbance_wrench_unpack(&s, data, n);
        m->u.vec3.v[0] = PHYS(s.fx, DISTURBANCE_WRENCH_FX);
        m->u.vec3.v[1] = PHYS(s.fy, DISTURBANCE_WRENCH_FY);
        m->u.vec3.v[2] = PHYS(s.mz, DISTURBANCE_WRENCH_MZ);
        break;
    }
    case UVMS_MSG_VEHICLE_DISTURBANCE: {
        struct uvms_bus_vehicle_disturbance_t s;
        uvms_vehicle_disturbance *v = &m->u.disturbance;
        (void)uvms_bus_vehicle_disturbance_unpack(&s, data, n);
        v->source = s.source;
        v->fx_hat = PHYS(s.fx_hat, VEHICLE_DISTURBANCE_FX_HAT);
        v->fy_hat = PHYS(s.fy_hat, VEHICLE_DISTURBANCE_FY_HAT);
        v->unexplained = PHYS(s.unexplained, VEHICLE_DISTURBANCE_UNEXPLAINED);
        break;
    }
    case UVMS_MSG_VEHICLE_MOMENT: {
        struct uvms_bus_vehicle_moment_t s;
        (void)uvms_bus_vehicle_moment_unpack(&s, data, n);
        m->u.vec3.v[0] = PHYS(s.mx, VEHICLE_MOMENT_MX);
        m->u.vec3.v[1] = PHYS(s.my, VEHICLE_MOMENT_MY);
        m->u.vec3.v[2] = PHYS(s.mz, VEHICLE_MOMENT_MZ);
        break;
    }
    case UVMS_MSG_PERIOD_SYNC: {
        struct uvms_bus_period_sync_t s;
        (void)uvms_bus_period_sync_unpack(&s, data, n);
        m->u.period_sync.period = s.period;
        break;
    }
    case UVMS_MSG_JOINT_SIM_SAMPLE: {
        struct uvms_bus_joint_sim_sample0_t s;
        (void)uvms_bus_joint_sim_sample0_unpack(&s, data, n);
        m->u.sim_sample.torque_adc = s.torque_adc;
        m->u.sim_sample.hw_faults = s.hw_faults;
        m->u.sim_sample.encoder_count = s.encoder;
        break;
    }
    case UVMS_MSG_JOINT_SIM_DUTY: {
        struct uvms_bus_joint_sim_duty0_t s;
        (void)uvms_bus_joint_sim_duty0_unpack(&s, data, n);
        m->u.sim_duty.duty = s.duty;
        break;
    }
    case UVMS_MSG_VEHICLE_THRUSTER_ESC: {
        struct uvms_bus_vehicle_thruster_esc_t s;
        (void)uvms_bus_vehicle_thruster_esc_unpack(&s, data, n);
        m->u.pulses.pulse_us[0] = s.esc0;
        m->u.pulses.pulse_us[1] = s.esc1;
        m->u.pulses.pulse_us[2] = s.esc2;
        m->u.pulses.pulse_us[3] = s.esc3;
        break;
    }
    case UVMS_MSG_VEHICLE_THRUSTER_SERVO: {
        struct uvms_bus_vehicle_thruster_servo_t s;
        (void)uvms_bus_vehicle_thruster_servo_unpack(&s, data, n);
        m->u.pulses.pulse_us[0] = s.servo0;
        m->u.pulses.pulse_us[1] = s.servo1;
        m->u.pulses.pulse_us[2] = s.servo2;
        m->u.pulses.pulse_us[3] = s.servo3;
        break;
    }
    case UVMS_MSG_KIND_COUNT:
    default:
        break;
    }
}

/* ------------------------------------------------------------------ frames */

/* uvms_bus_pack_as without the CRC: id, dlc, payload and counter only (data[0] stays 0). */
static uvms_tx_status pack_unsealed(const uvms_bus_descriptor *d, fw_bus bus,
                                    const uvms_bus_msg *msg, uint8_t counter, fw_can_frame *out)
{
    uvms_tx_status st;
    memset(out, 0, sizeof(*out));
    if (d == 0 || !uvms_bus_carries(bus, d->bus_class)) {
        return UVMS_TX_INVALID;
    }
    st = pack_payload(d, msg, out->data);
    if (!UVMS_TX_SENT(st)) {
        memset(out, 0, sizeof(*out));
        return st;
    }
    out->id = d->id;
    out->dlc = d->dlc;
    out->data[1] = (uint8_t)((out->data[1] & 0xF0u) | (counter & 0x0Fu));
    return st;
}

uvms_tx_status uvms_bus_pack_as(const uvms_bus_descriptor *d, fw_bus bus,
                                const uvms_bus_msg *msg, uint8_t counter, fw_can_frame *out)
{
    uvms_tx_status st = pack_unsealed(d, bus, msg, counter, out);
    if (UVMS_TX_SENT(st)) {
        uvms_e2e_seal(out, counter);
    }
    return st;
}

bool uvms_bus_reencodes_as(const uvms_bus_descriptor *d, fw_bus bus, const uvms_bus_msg *msg,
                           const fw_can_frame *f)
{
    fw_can_frame again;
    uvms_tx_status st = pack_unsealed(d, bus, msg, msg->counter, &again);
    return st == UVMS_TX_OK && again.id == f->id && again.dlc == f->dlc && f->dlc >= 1u &&
           memcmp(&again.data[1], &f->data[1], (size_t)f->dlc - 1u) == 0;
}

uvms_tx_status uvms_bus_pack(fw_bus bus, const uvms_bus_msg *msg, uint8_t counter,
                             fw_can_frame *out)
{
    if (out == 0) {
        return UVMS_TX_INVALID;
    }
    if (msg == 0) {
        memset(out, 0, sizeof(*out));
        return UVMS_TX_INVALID;
    }
    return uvms_bus_pack_as(uvms_bus_lookup(msg->kind, msg->node), bus, msg, counter, out);
}

void uvms_bus_tx_init(uvms_bus_tx *tx)
{
    memset(tx, 0, sizeof(*tx));
}

uvms_tx_status uvms_bus_encode(uvms_bus_tx *tx, fw_bus bus, const uvms_bus_msg *msg,
                               fw_can_frame *out)
{
    const uvms_bus_descriptor *d;
    uvms_tx_status st;
    unsigned i;
    if (tx == 0 || msg == 0 || (unsigned)bus >= (unsigned)FW_BUS_COUNT) {
        if (out != 0) {
            memset(out, 0, sizeof(*out));
        }
        return UVMS_TX_INVALID;
    }
    d = uvms_bus_lookup(msg->kind, msg->node);
    if (d == 0) {
        return uvms_bus_pack_as(d, bus, msg, 0u, out); /* the same refusal, out zeroed */
    }
    i = uvms_bus_index(d);
    st = uvms_bus_pack_as(d, bus, msg, tx->next[bus][i], out);
    if (UVMS_TX_SENT(st)) {
        tx->next[bus][i] = (uint8_t)((tx->next[bus][i] + 1u) % UVMS_E2E_COUNTER_MODULO);
    }
    return st;
}

/* ------------------------------------------------------------------ navigation sample */

void uvms_nav_init(uvms_nav_collector *c)
{
    memset(c, 0, sizeof(*c));
}

bool uvms_nav_collect(uvms_nav_collector *c, const uvms_bus_msg *m)
{
    unsigned part;
    unsigned k;
    switch (m->kind) {
    case UVMS_MSG_NAV_POSITION:
        part = 0u;
        break;
    case UVMS_MSG_NAV_ATTITUDE:
        part = 1u;
        break;
    case UVMS_MSG_NAV_LINEAR_VELOCITY:
        part = 2u;
        break;
    case UVMS_MSG_NAV_ANGULAR_VELOCITY:
        part = 3u;
        break;
    default:
        return false;
    }
    if (c->have != 0u && m->counter != c->counter) {
        c->have = 0u; /* a part of a newer (or older) sample: start again from it */
    }
    c->counter = m->counter;
    for (k = 0; k < 3u; ++k) {
        c->pending[3u * part + k] = m->u.vec3.v[k];
    }
    c->have = (uint8_t)(c->have | (1u << part));
    if (c->have != 0x0Fu) {
        return false;
    }
    for (k = 0; k < 6u; ++k) {
        c->eta[k] = c->pending[k];
        c->nu[k] = c->pending[6u + k];
    }
    c->have = 0u;
    ++c->samples;
    return true;
}

/* ------------------------------------------------------------------ parameter hash */

static int hex_digit(char ch)
{
    if (ch >= '0' && ch <= '9') {
        return ch - '0';
    }
    if (ch >= 'a' && ch <= 'f') {
        return ch - 'a' + 10;
    }
    if (ch >= 'A' && ch <= 'F') {
        return ch - 'A' + 10;
    }
    return -1;
}

bool uvms_hash_from_hex(const char *hex, uint8_t out[UVMS_HASH_BYTES])
{
    unsigned i;
    if (hex == 0) {
        return false;
    }
    for (i = 0; i < UVMS_HASH_BYTES; ++i) {
        int hi = hex_digit(hex[2u * i]);
        int lo = hi < 0 ? -1 : hex_digit(hex[2u * i + 1u]);
        if (hi < 0 || lo < 0) {
            return false;
        }
        out[i] = (uint8_t)((hi << 4) | lo);
    }
    return hex[2u * UVMS_HASH_BYTES] == '\0';
}

bool uvms_hash_word_of(const uint8_t hash[UVMS_HASH_BYTES], uint8_t index, uvms_hash_word *w)
{
    if (index >= UVMS_HASH_WORDS) {
        return false;
    }
    w->index = index;
    memcpy(w->bytes, &hash[4u * index], 4u);
    return true;
}

bool uvms_hash_word_matches(const uint8_t hash[UVMS_HASH_BYTES], const uvms_hash_word *w)
{
    return w->index < UVMS_HASH_WORDS && memcmp(w->bytes, &hash[4u * w->index], 4u) == 0;
}
