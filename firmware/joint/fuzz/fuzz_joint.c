/* libFuzzer harness of the joint module's frame-to-actuation path (scripts/fuzz_joint.py builds
 * and runs it; tests/test_joint_firmware_fuzz.py runs it briefly). Built with
 * clang -fsanitize=fuzzer,address,undefined.
 *
 * Two modules run side by side on the same sensor samples:
 *   A  the firmware as the image runs it: every frame goes through joint_node_receive()
 *      (protocol validation, then the core), every period joint_core_step() and
 *      joint_node_transmit();
 *   B  the bare core, fed only what an independent oracle judges valid: the oracle has its own
 *      CRC-8/AUTOSAR table, its own id/length/layout knowledge of the four messages a joint
 *      takes (from the DBC, written out here), its own sequence-counter model, and decodes the
 *      valid frames itself into joint_core_enable/command_torque/clear_errors/hash_word calls;
 *      it reports to B's bus-error rate exactly the frames that a check must reject.
 * Invalid frames may do nothing but count: so A and B must be identical after every frame and
 * every period (state, errors, duty, integrator, command, counters of the rate). The harness
 * aborts (a libFuzzer crash) when they differ, when the duty leaves +-duty_limit, when a module
 * that was not enabled in this period and the one before has a duty other than 0, when a
 * module that never saw a valid enable drives at all, or when A sends a frame that is not one
 * of its own, well-formed. Sanitizers catch memory errors and undefined behaviour on the way.
 *
 * Input: byte 0 picks the module (0..5) and the options; then 12-byte records. Bit 6 of a
 * record's byte 0 makes it a sample record: bytes 1-2 the ADC reading (int16, out of range
 * allowed), bytes 3-4 the encoder step (int16 counts per period), byte 5 the hardware fault
 * bits, byte 6 the periods to run (1..8, x 4 when bit 7 is set: 100 periods, the timeout,
 * take four records; sustained saturation (1000) is the unit tests'). Otherwise a frame record:
 * bytes 1-2 the id (11 bits), byte 3 the dlc (mod 9), bytes 4-11 the data; bit 7 of byte 0
 * asks the harness to put the right CRC into byte 0 of the data, bits 0-1 replace the id by
 * one of the node's four (enable, torque, clear, hash) so that the fuzzer reaches the content
 * and sequence checks and the actions.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "joint/joint_core.h"
#include "joint/joint_node.h"

#define FAIL(...)                                                       \
    do {                                                                \
        fprintf(stderr, "fuzz_joint: oracle violated: " __VA_ARGS__);   \
        fputc('\n', stderr);                                            \
        abort();                                                        \
    } while (0)

#define RECORD 12u

/* ------------------------------------------------------------ the oracle's own facts */

enum { MSG_ENABLE, MSG_TORQUE, MSG_CLEAR, MSG_HASH, MSG_N };
static const uint32_t k_base[MSG_N] = {0x010u, 0x020u, 0x040u, 0x050u}; /* + node id */
static const uint8_t k_dlc[MSG_N] = {2u, 4u, 4u, 6u};
static const uint8_t k_periodic[MSG_N] = {0u, 1u, 0u, 0u};

static uint8_t g_crc[256];

static void crc_init(void)
{
    int i, b;
    for (i = 0; i < 256; ++i) {
        uint8_t c = (uint8_t)i;
        for (b = 0; b < 8; ++b) {
            c = (uint8_t)((c & 0x80u) ? (c << 1) ^ 0x2Fu : (c << 1));
        }
        g_crc[i] = c;
    }
}

static uint8_t oracle_crc(const fw_can_frame *f)
{
    uint8_t c = 0xFFu;
    int i;
    c = g_crc[c ^ (uint8_t)(f->id & 0xFFu)];
    c = g_crc[c ^ (uint8_t)((f->id >> 8) & 0xFFu)];
    for (i = 1; i < f->dlc; ++i) {
        c = g_crc[c ^ f->data[i]];
    }
    return (uint8_t)(c ^ 0xFFu);
}

typedef struct seq {
    uint8_t have, last;
} seq;

typedef struct world {
    joint_core a_core, b_core;
    joint_node a_node;
    uint8_t node;
    seq model[MSG_N];
    int resynced;
    int ever_enabled;    /* B took a valid enable at some point */
    int enabled_prev;    /* A was enabled in the previous period */
    uint32_t count;      /* encoder count */
} world;

static world g_w;

/* Content rules of the DBC for each message (unused bits 0, raw values in range). */
static int content_ok(int kind, const fw_can_frame *f)
{
    int16_t raw;
    switch (kind) {
    case MSG_ENABLE:
        return (f->data[1] & 0xE0u) == 0u;
    case MSG_TORQUE:
        raw = (int16_t)(uint16_t)(f->data[2] | (f->data[3] << 8));
        return (f->data[1] & 0xF0u) == 0u && raw >= -20000 && raw <= 20000;
    case MSG_CLEAR:
        return (f->data[1] & 0xF0u) == 0u;
    case MSG_HASH:
        return (f->data[1] >> 4) <= 7u;
    default:
        return 0;
    }
}

/* docs/protocol.md rule 7, written again. Returns 1 fresh, 0 dropped. */
static int seq_fresh(seq *s, uint8_t counter, int periodic)
{
    int d;
    if (!s->have) {
        s->have = 1;
        s->last = counter;
        return 1;
    }
    d = (counter - s->last + 16) % 16;
    if (d == 0) {
        return 0;
    }
    s->last = counter;
    return !(periodic && d > 4);
}

/* The oracle's verdict and, for a valid frame, its action on B. */
static void oracle(world *w, const fw_can_frame *f)
{
    int kind = -1, k;
    for (k = 0; k < MSG_N; ++k) {
        if (f->id == k_base[k] + w->node) {
            kind = k;
        }
    }
    if (kind < 0) {
        return; /* another node's, another bus's or no message: not addressed, not an error */
    }
    if (f->dlc != k_dlc[kind] || f->data[0] != oracle_crc(f) || !content_ok(kind, f) ||
        !seq_fresh(&w->model[kind], f->data[1] & 0x0Fu, k_periodic[kind])) {
        joint_core_bus_frame(&w->b_core, true);
        return;
    }
    joint_core_bus_frame(&w->b_core, false);
    switch (kind) {
    case MSG_ENABLE:
        if ((f->data[1] >> 4) & 1u) {
            if (joint_core_enable(&w->b_core, true)) {
                w->ever_enabled = 1;
            }
        } else {
            (void)joint_core_enable(&w->b_core, false);
        }
        break;
    case MSG_TORQUE: {
        int16_t raw = (int16_t)(uint16_t)(f->data[2] | (f->data[3] << 8));
        (void)joint_core_command_torque(&w->b_core, (float)raw * 0.001f);
        break;
    }
    case MSG_CLEAR:
        joint_core_clear_errors(&w->b_core, (uint32_t)(f->data[2] | (f->data[3] << 8)));
        break;
    case MSG_HASH:
        (void)joint_core_hash_word(&w->b_core, (uint8_t)(f->data[1] >> 4), &f->data[2]);
        break;
    default:
        break;
    }
}

/* A and B agree on everything the actuation depends on. */
static void same(const world *w, const char *when)
{
    const joint_core *a = &w->a_core, *b = &w->b_core;
    if (a->state != b->state || a->errors != b->errors || a->duty != b->duty ||
        memcmp(&a->integrator, &b->integrator, sizeof a->integrator) != 0 ||
        memcmp(&a->torque_cmd, &b->torque_cmd, sizeof a->torque_cmd) != 0 ||
        memcmp(&a->torque_rate_nm_s, &b->torque_rate_nm_s, sizeof a->torque_rate_nm_s) != 0 ||
        a->periods_since_cmd != b->periods_since_cmd ||
        a->bus_error_level != b->bus_error_level ||
        a->hash_words_matched != b->hash_words_matched) {
        FAIL("%s: firmware (state %d errors 0x%x duty %d cmd %g level %u) differs from the "
             "valid-frames-only core (state %d errors 0x%x duty %d cmd %g level %u)",
             when, (int)a->state, (unsigned)a->errors, (int)a->duty, (double)a->torque_cmd,
             (unsigned)a->bus_error_level, (int)b->state, (unsigned)b->errors, (int)b->duty,
             (double)b->torque_cmd, (unsigned)b->bus_error_level);
    }
}

static void check_sent(const world *w, const fw_can_frame *f)
{
    /* The module's own frames: feedback 0x030, hash reply 0x060, heartbeat 0x070 + node. */
    uint32_t base = f->id - w->node;
    uint8_t dlc = base == 0x030u ? 8u : (base == 0x060u ? 6u : (base == 0x070u ? 8u : 0u));
    if (dlc == 0u || f->dlc != dlc || f->data[0] != oracle_crc(f)) {
        FAIL("the module sent id 0x%03x dlc %u, not one of its frames or a bad CRC",
             (unsigned)f->id, f->dlc);
    }
}

static void run_periods(world *w, int32_t adc, int32_t step, uint32_t faults, uint32_t n)
{
    uint32_t i;
    for (i = 0; i < n; ++i) {
        joint_board_sample s;
        fw_can_frame out[JOINT_NODE_MAX_TX];
        size_t m, j;
        int32_t hw;
        w->count += (uint32_t)step;
        s.torque_adc = adc;
        s.encoder_count = (int32_t)w->count;
        s.hw_faults = faults;
        hw = joint_core_step(&w->a_core, &s);
        (void)joint_core_step(&w->b_core, &s);
        m = joint_node_transmit(&w->a_node, &w->a_core, out, JOINT_NODE_MAX_TX);
        for (j = 0; j < m; ++j) {
            check_sent(w, &out[j]);
        }
        /* The node drops the command's sequence reference once per timeout. */
        if ((w->b_core.errors & JOINT_ERR_COMMAND_TIMEOUT) != 0u) {
            if (!w->resynced) {
                w->model[MSG_TORQUE].have = 0;
                w->resynced = 1;
            }
        } else {
            w->resynced = 0;
        }
        same(w, "after a period");
        if (hw > w->a_core.cal.duty_limit || hw < -w->a_core.cal.duty_limit) {
            FAIL("duty %d beyond the limit %d", (int)hw, (int)w->a_core.cal.duty_limit);
        }
        if (hw != 0 && (!w->ever_enabled ||
                        (w->a_core.state != JOINT_STATE_ENABLED && !w->enabled_prev))) {
            FAIL("duty %d in state %d (enabled before: %d, ever enabled: %d)", (int)hw,
                 (int)w->a_core.state, w->enabled_prev, w->ever_enabled);
        }
        w->enabled_prev = w->a_core.state == JOINT_STATE_ENABLED;
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    world *w = &g_w;
    uint8_t module;
    joint_core_options o;
    if (size < 1u) {
        return 0;
    }
    if (g_crc[1] == 0u) {
        crc_init();
    }
    memset(w, 0, sizeof *w);
    module = (uint8_t)(data[0] % UVMS_JOINT_COUNT);
    o = joint_core_default_options();
    o.friction_compensation = (data[0] & 0x40u) == 0u;
    /* The images' beta (0) or the bench's (0.7): both paths of the loop law are reached. */
    o.back_emf_feedforward = (data[0] & 0x80u) ? JOINT_BACK_EMF_FEEDFORWARD_DEFAULT : 0.7f;
    if (!joint_core_init(&w->a_core, joint_calibration(module), &o) ||
        !joint_core_init(&w->b_core, joint_calibration(module), &o) ||
        !joint_node_init(&w->a_node, module)) {
        FAIL("module %u refused", module);
    }
    w->node = w->a_node.node;
    w->count = (uint32_t)w->a_core.cal.encoder_zero_counts;
    ++data;
    --size;
    while (size >= RECORD) {
        if (data[0] & 0x40u) {
            int32_t adc = (int16_t)(uint16_t)(data[1] | (data[2] << 8));
            int32_t step = (int16_t)(uint16_t)(data[3] | (data[4] << 8));
            uint32_t n = 1u + (data[6] & 7u);
            if (data[6] & 0x80u) {
                n *= 4u;
            }
            run_periods(w, adc, step, data[5] & 7u, n);
        } else {
            fw_can_frame f;
            memset(&f, 0, sizeof f);
            f.id = (uint32_t)(data[1] | (data[2] << 8)) & FW_CAN_MAX_STD_ID;
            switch (data[0] & 0x03u) {
            case 1u:
                f.id = k_base[MSG_ENABLE] + w->node;
                break;
            case 2u:
                f.id = k_base[MSG_TORQUE] + w->node;
                break;
            case 3u:
                f.id = k_base[(data[1] & 1u) ? MSG_HASH : MSG_CLEAR] + w->node;
                break;
            default:
                break;
            }
            f.dlc = (uint8_t)(data[3] % (FW_CAN_MAX_DLC + 1u));
            memcpy(f.data, &data[4], f.dlc);
            if ((data[0] & 0x80u) && f.dlc >= 2u) {
                f.data[0] = oracle_crc(&f);
            }
            (void)joint_node_receive(&w->a_node, &w->a_core, &f);
            oracle(w, &f);
            same(w, "after a frame");
        }
        data += RECORD;
        size -= RECORD;
    }
    return 0;
}
