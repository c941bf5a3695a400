/* Frames <-> the core's typed messages (vehicle_bus.h). */
#include "vehicle/vehicle_bus.h"

#include <math.h>
#include <string.h>

#include "uvms_model.h"

#define ALL_WORDS 0xFFu

static fw_bus module_bus(int m)
{
    return m < (int)UVMS_BUS_NODES_PER_ARM ? FW_BUS_WORKING_ARM : FW_BUS_CLAMPING_ARM;
}

static uint8_t module_node(int m)
{
    return (uint8_t)(m % (int)UVMS_BUS_NODES_PER_ARM + 1);
}

static void reset_hash(vehicle_bus_module *mod)
{
    mod->words_ok = 0u;
    mod->mismatch = false;
    mod->next_word = 0u;
}

void vehicle_bus_init(vehicle_bus *b)
{
    int m;
    memset(b, 0, sizeof *b);
    uvms_rx_init_vehicle(&b->rx);
    uvms_bus_tx_init(&b->tx);
    uvms_nav_init(&b->nav);
    (void)uvms_hash_from_hex(UVMS_PARAMS_SHA256, b->hash);
    for (m = 0; m < VEHICLE_N_JOINTS; ++m) {
        b->modules[m].silent = UINT16_MAX;
    }
}

void vehicle_bus_begin(vehicle_bus *b, vehicle_inputs *in)
{
    int m;
    memset(in, 0, sizeof *in);
    ++b->period;
    for (m = 0; m < VEHICLE_N_JOINTS; ++m) {
        vehicle_bus_module *mod = &b->modules[m];
        if (mod->silent != UINT16_MAX) {
            ++mod->silent;
        }
        if (mod->silent == VEHICLE_BUS_LOST_PERIODS) {
            /* Lost: whatever answers next may have restarted, with other parameters. */
            reset_hash(mod);
            mod->have_heartbeat = false;
            (void)uvms_rx_resync(&b->rx, module_bus(m), UVMS_MSG_JOINT_FEEDBACK, module_node(m));
            (void)uvms_rx_resync(&b->rx, module_bus(m), UVMS_MSG_JOINT_HEARTBEAT,
                                 module_node(m));
        }
    }
}

static void take_feedback(vehicle_bus *b, int m, const uvms_joint_feedback *f,
                          vehicle_inputs *in)
{
    vehicle_joint_input *j = &in->joints[m];
    j->received = true;
    j->angle_rad = f->angle_rad;
    j->rate_rad_s = f->rate_rad_s;
    j->torque_nm = f->torque_nm;
    b->modules[m].feedback_fault = f->fault;
    b->modules[m].silent = 0u;
}

static void take_heartbeat(vehicle_bus_module *mod, const uvms_joint_heartbeat *h)
{
    if (mod->have_heartbeat && h->uptime_ms < mod->uptime_ms) {
        reset_hash(mod); /* restarted */
    }
    mod->have_heartbeat = true;
    mod->uptime_ms = h->uptime_ms;
    mod->errors = h->errors;
}

static void take_hash_reply(vehicle_bus *b, vehicle_bus_module *mod, const uvms_hash_word *w)
{
    if (w->index >= UVMS_HASH_WORDS) {
        return;
    }
    if (uvms_hash_word_matches(b->hash, w)) {
        mod->words_ok |= (uint8_t)(1u << w->index);
    } else {
        mod->mismatch = true;
    }
}

bool vehicle_bus_receive(vehicle_bus *b, fw_bus bus, const fw_can_frame *frame,
                         vehicle_inputs *in)
{
    uvms_bus_msg msg;
    int m = -1;
    if (uvms_rx_accept(&b->rx, bus, frame, &msg) != UVMS_RX_ACCEPTED) {
        return false;
    }
    if (bus == FW_BUS_WORKING_ARM || bus == FW_BUS_CLAMPING_ARM) {
        uint8_t idx = uvms_bus_module_index(bus, msg.node);
        m = idx < VEHICLE_N_JOINTS ? (int)idx : -1;
    }
    switch (msg.kind) {
    case UVMS_MSG_JOINT_FEEDBACK:
        if (m >= 0) {
            take_feedback(b, m, &msg.u.feedback, in);
        }
        break;
    case UVMS_MSG_JOINT_HEARTBEAT:
        if (m >= 0) {
            take_heartbeat(&b->modules[m], &msg.u.heartbeat);
        }
        break;
    case UVMS_MSG_JOINT_HASH_REPLY:
        if (m >= 0) {
            take_hash_reply(b, &b->modules[m], &msg.u.hash_word);
        }
        break;
    case UVMS_MSG_OPERATOR_COMMAND:
        if (in->op.command != VEHICLE_CMD_NONE) {
            ++b->commands_overwritten;
        }
        if (msg.u.operator_command.command == UVMS_BUS_OPERATOR_COMMAND_COMMAND_SET_SOURCE) {
            /* a setting, not a state-machine request: the core takes it as source_received
             * (and refuses it outside IDLE and ARMED) */
            in->op.source_received = true;
            in->op.disturbance_source = msg.u.operator_command.source;
            break;
        }
        in->op.command = msg.u.operator_command.command;
        in->op.mode = msg.u.operator_command.mode;
        break;
    case UVMS_MSG_DISTURBANCE_WRENCH:
        /* X, Y, N; Z, K, M do not enter the compensation (J_b rows zero: the DBC comment) */
        in->disturbance.received = true;
        memset(in->disturbance.f_d, 0, sizeof in->disturbance.f_d);
        in->disturbance.f_d[0] = msg.u.vec3.v[0];
        in->disturbance.f_d[1] = msg.u.vec3.v[1];
        in->disturbance.f_d[5] = msg.u.vec3.v[2];
        break;
    case UVMS_MSG_OPERATOR_GAINS:
        if (msg.u.gains.joint < UVMS_N_U) {
            in->op.gains_received[msg.u.gains.joint] = true;
            in->op.kp[msg.u.gains.joint] = msg.u.gains.kp;
            in->op.kd[msg.u.gains.joint] = msg.u.gains.kd;
        }
        break;
    case UVMS_MSG_NAV_POSITION:
    case UVMS_MSG_NAV_ATTITUDE:
    case UVMS_MSG_NAV_LINEAR_VELOCITY:
    case UVMS_MSG_NAV_ANGULAR_VELOCITY:
        if (uvms_nav_collect(&b->nav, &msg)) {
            in->nav.received = true;
            memcpy(in->nav.eta, b->nav.eta, sizeof in->nav.eta);
            memcpy(in->nav.nu, b->nav.nu, sizeof in->nav.nu);
        }
        break;
    default:
        break; /* PeriodSync is the board's tick */
    }
    return true;
}

void vehicle_bus_finish(vehicle_bus *b, vehicle_inputs *in)
{
    int m;
    for (m = 0; m < VEHICLE_N_JOINTS; ++m) {
        const vehicle_bus_module *mod = &b->modules[m];
        in->joints[m].fault = mod->feedback_fault || mod->errors != 0u;
        in->joints[m].hash_ok = !mod->mismatch && mod->words_ok == ALL_WORDS;
    }
}

uint16_t vehicle_bus_fault_bits(uint16_t faults)
{
    uint16_t bits = (uint16_t)(faults & (VEHICLE_FAULT_JOINT_TIMEOUT | VEHICLE_FAULT_JOINT_ERROR |
                                         VEHICLE_FAULT_JOINT_HASH | VEHICLE_FAULT_KERNEL |
                                         VEHICLE_FAULT_NAV_TIMEOUT | VEHICLE_FAULT_STOP));
    if ((faults & VEHICLE_FAULT_CLOSURE) != 0u) {
        bits |= UVMS_VEHICLE_FAULT_KERNEL;
    }
    return bits;
}

static void emit(vehicle_bus *b, fw_bus bus, const uvms_bus_msg *msg,
                 vehicle_bus_frame *frames, uint32_t *n)
{
    uvms_tx_status s;
    if (*n >= VEHICLE_BUS_MAX_TX) {
        ++b->tx_refused;
        return;
    }
    s = uvms_bus_encode(&b->tx, bus, msg, &frames[*n].frame);
    if (UVMS_TX_SENT(s)) {
        frames[*n].bus = bus;
        ++*n;
    } else {
        ++b->tx_refused;
    }
}

uint32_t vehicle_bus_transmit(vehicle_bus *b, const vehicle_outputs *out,
                              vehicle_bus_frame frames[VEHICLE_BUS_MAX_TX])
{
    uvms_bus_msg msg;
    uint32_t n = 0u;
    int m, i;
    for (m = 0; m < VEHICLE_N_JOINTS; ++m) {
        vehicle_bus_module *mod = &b->modules[m];
        fw_bus bus = module_bus(m);
        memset(&msg, 0, sizeof msg);
        msg.node = module_node(m);
        if (out->joints[m].send_enable) {
            msg.kind = UVMS_MSG_JOINT_ENABLE;
            msg.u.enable.enable = out->joints[m].enable;
            emit(b, bus, &msg, frames, &n);
        }
        msg.kind = UVMS_MSG_JOINT_TORQUE_CMD;
        msg.u.torque_cmd.torque_nm = out->joints[m].torque_nm;
        emit(b, bus, &msg, frames, &n);
        if (out->joints[m].send_clear) {
            msg.kind = UVMS_MSG_JOINT_ERROR_CLEAR;
            msg.u.error_clear.mask = 0xFFFFu;
            emit(b, bus, &msg, frames, &n);
        }
        if (mod->words_ok != ALL_WORDS && !mod->mismatch && mod->silent == 0u) {
            msg.kind = UVMS_MSG_JOINT_HASH_QUERY;
            (void)uvms_hash_word_of(b->hash, mod->next_word, &msg.u.hash_word);
            emit(b, bus, &msg, frames, &n);
            mod->next_word = (uint8_t)((mod->next_word + 1u) % UVMS_HASH_WORDS);
        }
    }
    memset(&msg, 0, sizeof msg);
    if (b->period % VEHICLE_BUS_STATUS_PERIODS == 1u) {
        msg.kind = UVMS_MSG_VEHICLE_STATUS;
        msg.u.vehicle_status.state = out->state;
        msg.u.vehicle_status.mode = out->mode;
        msg.u.vehicle_status.faults = vehicle_bus_fault_bits(out->faults);
        msg.u.vehicle_status.joints_ok = out->joints_ok;
        msg.u.vehicle_status.kernel_status =
            (uint8_t)(out->telemetry.kernel_status >= 0 && out->telemetry.kernel_status <= 5
                          ? out->telemetry.kernel_status
                          : 5);
        msg.u.vehicle_status.period_overruns = b->overruns;
        emit(b, FW_BUS_HOST, &msg, frames, &n);
    }
    if (b->period % VEHICLE_BUS_TELEMETRY_PERIODS == 1u) {
        msg.kind = UVMS_MSG_VEHICLE_VALVE;
        msg.u.valve.angle_rad = out->telemetry.q_all[UVMS_IDX_VALVE];
        msg.u.valve.angle_desired_rad = out->telemetry.q_all_d[UVMS_IDX_VALVE];
        msg.u.valve.rate_rad_s = out->telemetry.valve_rate;
        emit(b, FW_BUS_HOST, &msg, frames, &n);
        msg.kind = UVMS_MSG_VEHICLE_FORCE;
        for (i = 0; i < 3; ++i) {
            msg.u.vec3.v[i] = out->wrench[i];
        }
        emit(b, FW_BUS_HOST, &msg, frames, &n);
        msg.kind = UVMS_MSG_VEHICLE_MOMENT;
        for (i = 0; i < 3; ++i) {
            msg.u.vec3.v[i] = out->wrench[3 + i];
        }
        emit(b, FW_BUS_HOST, &msg, frames, &n);
    }
    /* Half a telemetry period later than the three above: the period with the most frames
     * does not grow (the period budget is a maximum). */
    if (b->period % VEHICLE_BUS_TELEMETRY_PERIODS == 1u + VEHICLE_BUS_TELEMETRY_PERIODS / 2u) {
        float u = 0.0f;
        memset(&msg, 0, sizeof msg);
        msg.kind = UVMS_MSG_VEHICLE_DISTURBANCE;
        msg.u.disturbance.source = out->disturbance_source;
        msg.u.disturbance.fx_hat = out->telemetry.f_d_hat[0];
        msg.u.disturbance.fy_hat = out->telemetry.f_d_hat[1];
        for (i = 0; i < UVMS_N_U; ++i) {
            float a = fabsf(out->telemetry.r_unexplained[i]);
            u = a > u ? a : u;
        }
        msg.u.disturbance.unexplained = u;
        emit(b, FW_BUS_HOST, &msg, frames, &n);
    }
    return n;
}
