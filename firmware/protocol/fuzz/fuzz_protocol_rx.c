/* libFuzzer harness of the receive side (scripts/fuzz_protocol.py builds and runs it;
 * tests/test_protocol_fuzz.py runs it briefly). Raw bytes -> frames -> uvms_rx_accept ->
 * messages, and an oracle that is independent of the library where it can be: its own
 * table-driven CRC, its own id/length table (cantools' macros), its own sequence model and id
 * ranges. It aborts (a libFuzzer crash) when
 *   - an accepted frame has an unknown id, the wrong length, a bad CRC, a stale or repeated
 *     counter, or does not re-encode to itself;
 *   - a joint accepts a frame that is not for its bus/node/module;
 *   - a rejected frame wrote to the output message, or a drop reason contradicts the frame;
 *   - the counters do not add up.
 * Sanitizers (address, undefined) catch memory errors and undefined behaviour on the way.
 *
 * Input: byte 0 picks the handler (k_handlers), byte 1 configures it; the rest is frames of
 * 12 bytes: flags/bus, id (2, little endian), dlc, data (8). Bit 7 of the flags byte asks the
 * harness to seal the frame with the right CRC for the record's counter (so that the fuzzer
 * reaches the content and sequence checks instead of stopping at the CRC), bits 0..2 are the
 * bus (values 4..7 are invalid buses). The frame-link handler instead feeds the bytes to the
 * frame-link decoder (fw/frame_link.h) and validates what comes out.
 *
 * Extending: a handler is a function (cfg, data, n); add one to k_handlers (the joint core's
 * frame-to-actuation path will be one: run its frame handler on each accepted message and
 * assert that no invalid frame changes the duty).
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fw/frame_link.h"
#include "protocol/bus_e2e.h"
#include "protocol/bus_messages.h"
#include "protocol/bus_rx.h"
#include "protocol/uvms_bus.h"

#define FAIL(...)                                                           \
    do {                                                                    \
        fprintf(stderr, "fuzz_protocol: oracle violated: " __VA_ARGS__);    \
        fputc('\n', stderr);                                                \
        abort();                                                            \
    } while (0)

/* ------------------------------------------------------------ independent facts */

typedef struct known_msg {
    uint32_t id;
    uint8_t length;
    uint8_t periodic;
} known_msg;

/* cantools' macros (not the layer's table); periodic = GenMsgSendType Cyclic in the DBC. */
static const known_msg k_known[] = {
    {UVMS_BUS_JOINT_ENABLE1_FRAME_ID, UVMS_BUS_JOINT_ENABLE1_LENGTH, 0},
    {UVMS_BUS_JOINT_ENABLE2_FRAME_ID, UVMS_BUS_JOINT_ENABLE2_LENGTH, 0},
    {UVMS_BUS_JOINT_ENABLE3_FRAME_ID, UVMS_BUS_JOINT_ENABLE3_LENGTH, 0},
    {UVMS_BUS_JOINT_TORQUE_CMD1_FRAME_ID, UVMS_BUS_JOINT_TORQUE_CMD1_LENGTH, 1},
    {UVMS_BUS_JOINT_TORQUE_CMD2_FRAME_ID, UVMS_BUS_JOINT_TORQUE_CMD2_LENGTH, 1},
    {UVMS_BUS_JOINT_TORQUE_CMD3_FRAME_ID, UVMS_BUS_JOINT_TORQUE_CMD3_LENGTH, 1},
    {UVMS_BUS_JOINT_FEEDBACK1_FRAME_ID, UVMS_BUS_JOINT_FEEDBACK1_LENGTH, 1},
    {UVMS_BUS_JOINT_FEEDBACK2_FRAME_ID, UVMS_BUS_JOINT_FEEDBACK2_LENGTH, 1},
    {UVMS_BUS_JOINT_FEEDBACK3_FRAME_ID, UVMS_BUS_JOINT_FEEDBACK3_LENGTH, 1},
    {UVMS_BUS_JOINT_ERROR_CLEAR1_FRAME_ID, UVMS_BUS_JOINT_ERROR_CLEAR1_LENGTH, 0},
    {UVMS_BUS_JOINT_ERROR_CLEAR2_FRAME_ID, UVMS_BUS_JOINT_ERROR_CLEAR2_LENGTH, 0},
    {UVMS_BUS_JOINT_ERROR_CLEAR3_FRAME_ID, UVMS_BUS_JOINT_ERROR_CLEAR3_LENGTH, 0},
    {UVMS_BUS_JOINT_HASH_QUERY1_FRAME_ID, UVMS_BUS_JOINT_HASH_QUERY1_LENGTH, 0},
    {UVMS_BUS_JOINT_HASH_QUERY2_FRAME_ID, UVMS_BUS_JOINT_HASH_QUERY2_LENGTH, 0},
    {UVMS_BUS_JOINT_HASH_QUERY3_FRAME_ID, UVMS_BUS_JOINT_HASH_QUERY3_LENGTH, 0},
    {UVMS_BUS_JOINT_HASH_REPLY1_FRAME_ID, UVMS_BUS_JOINT_HASH_REPLY1_LENGTH, 0},
    {UVMS_BUS_JOINT_HASH_REPLY2_FRAME_ID, UVMS_BUS_JOINT_HASH_REPLY2_LENGTH, 0},
    {UVMS_BUS_JOINT_HASH_REPLY3_FRAME_ID, UVMS_BUS_JOINT_HASH_REPLY3_LENGTH, 0},
    {UVMS_BUS_JOINT_HEARTBEAT1_FRAME_ID, UVMS_BUS_JOINT_HEARTBEAT1_LENGTH, 1},
    {UVMS_BUS_JOINT_HEARTBEAT2_FRAME_ID, UVMS_BUS_JOINT_HEARTBEAT2_LENGTH, 1},
    {UVMS_BUS_JOINT_HEARTBEAT3_FRAME_ID, UVMS_BUS_JOINT_HEARTBEAT3_LENGTH, 1},
    {UVMS_BUS_OPERATOR_COMMAND_FRAME_ID, UVMS_BUS_OPERATOR_COMMAND_LENGTH, 0},
    {UVMS_BUS_OPERATOR_GAINS_FRAME_ID, UVMS_BUS_OPERATOR_GAINS_LENGTH, 0},
    {UVMS_BUS_DISTURBANCE_WRENCH_FRAME_ID, UVMS_BUS_DISTURBANCE_WRENCH_LENGTH, 1},
    {UVMS_BUS_NAV_POSITION_FRAME_ID, UVMS_BUS_NAV_POSITION_LENGTH, 1},
    {UVMS_BUS_NAV_ATTITUDE_FRAME_ID, UVMS_BUS_NAV_ATTITUDE_LENGTH, 1},
    {UVMS_BUS_NAV_LINEAR_VELOCITY_FRAME_ID, UVMS_BUS_NAV_LINEAR_VELOCITY_LENGTH, 1},
    {UVMS_BUS_NAV_ANGULAR_VELOCITY_FRAME_ID, UVMS_BUS_NAV_ANGULAR_VELOCITY_LENGTH, 1},
    {UVMS_BUS_VEHICLE_STATUS_FRAME_ID, UVMS_BUS_VEHICLE_STATUS_LENGTH, 1},
    {UVMS_BUS_VEHICLE_VALVE_FRAME_ID, UVMS_BUS_VEHICLE_VALVE_LENGTH, 1},
    {UVMS_BUS_VEHICLE_FORCE_FRAME_ID, UVMS_BUS_VEHICLE_FORCE_LENGTH, 1},
    {UVMS_BUS_VEHICLE_MOMENT_FRAME_ID, UVMS_BUS_VEHICLE_MOMENT_LENGTH, 1},
    {UVMS_BUS_VEHICLE_DISTURBANCE_FRAME_ID, UVMS_BUS_VEHICLE_DISTURBANCE_LENGTH, 1},
    {UVMS_BUS_PERIOD_SYNC_FRAME_ID, UVMS_BUS_PERIOD_SYNC_LENGTH, 1},
    {UVMS_BUS_JOINT_SIM_SAMPLE0_FRAME_ID, UVMS_BUS_JOINT_SIM_SAMPLE0_LENGTH, 1},
    {UVMS_BUS_JOINT_SIM_SAMPLE1_FRAME_ID, UVMS_BUS_JOINT_SIM_SAMPLE1_LENGTH, 1},
    {UVMS_BUS_JOINT_SIM_SAMPLE2_FRAME_ID, UVMS_BUS_JOINT_SIM_SAMPLE2_LENGTH, 1},
    {UVMS_BUS_JOINT_SIM_SAMPLE3_FRAME_ID, UVMS_BUS_JOINT_SIM_SAMPLE3_LENGTH, 1},
    {UVMS_BUS_JOINT_SIM_SAMPLE4_FRAME_ID, UVMS_BUS_JOINT_SIM_SAMPLE4_LENGTH, 1},
    {UVMS_BUS_JOINT_SIM_SAMPLE5_FRAME_ID, UVMS_BUS_JOINT_SIM_SAMPLE5_LENGTH, 1},
    {UVMS_BUS_JOINT_SIM_DUTY0_FRAME_ID, UVMS_BUS_JOINT_SIM_DUTY0_LENGTH, 1},
    {UVMS_BUS_JOINT_SIM_DUTY1_FRAME_ID, UVMS_BUS_JOINT_SIM_DUTY1_LENGTH, 1},
    {UVMS_BUS_JOINT_SIM_DUTY2_FRAME_ID, UVMS_BUS_JOINT_SIM_DUTY2_LENGTH, 1},
    {UVMS_BUS_JOINT_SIM_DUTY3_FRAME_ID, UVMS_BUS_JOINT_SIM_DUTY3_LENGTH, 1},
    {UVMS_BUS_JOINT_SIM_DUTY4_FRAME_ID, UVMS_BUS_JOINT_SIM_DUTY4_LENGTH, 1},
    {UVMS_BUS_JOINT_SIM_DUTY5_FRAME_ID, UVMS_BUS_JOINT_SIM_DUTY5_LENGTH, 1},
    {UVMS_BUS_VEHICLE_THRUSTER_ESC_FRAME_ID, UVMS_BUS_VEHICLE_THRUSTER_ESC_LENGTH, 1},
    {UVMS_BUS_VEHICLE_THRUSTER_SERVO_FRAME_ID, UVMS_BUS_VEHICLE_THRUSTER_SERVO_LENGTH, 1},
};

static const known_msg *known(uint32_t id)
{
    size_t i;
    for (i = 0; i < sizeof k_known / sizeof k_known[0]; ++i) {
        if (k_known[i].id == id) {
            return &k_known[i];
        }
    }
    return NULL;
}

/* Id ranges of the DBC: 0x000-0x0FF arm buses, 0x100-0x1FF host link, 0x200-0x2FF simulation. */
static int id_on_bus(uint32_t id, int bus)
{
    switch (id >> 8) {
    case 0:
        return bus == FW_BUS_WORKING_ARM || bus == FW_BUS_CLAMPING_ARM;
    case 1:
        return bus == FW_BUS_HOST;
    case 2:
        return bus == FW_BUS_SIM;
    default:
        return 0;
    }
}

/* Table-driven CRC-8/AUTOSAR (the library's is bitwise). */
static uint8_t crc_table[256];

static void crc_table_init(void)
{
    int i, b;
    for (i = 0; i < 256; ++i) {
        uint8_t c = (uint8_t)i;
        for (b = 0; b < 8; ++b) {
            c = (uint8_t)((c & 0x80u) ? (c << 1) ^ 0x2Fu : (c << 1));
        }
        crc_table[i] = c;
    }
}

static uint8_t oracle_crc(const fw_can_frame *f)
{
    uint8_t c = 0xFFu;
    int i;
    c = crc_table[c ^ (uint8_t)(f->id & 0xFFu)];
    c = crc_table[c ^ (uint8_t)((f->id >> 8) & 0xFFu)];
    for (i = 1; i < f->dlc; ++i) {
        c = crc_table[c ^ f->data[i]];
    }
    return (uint8_t)(c ^ 0xFFu);
}

/* The sequence rules of docs/protocol.md, written again. */
typedef struct seq_model {
    uint8_t have[FW_BUS_COUNT][0x300];
    uint8_t last[FW_BUS_COUNT][0x300];
} seq_model;

enum { MODEL_FRESH, MODEL_REPEATED, MODEL_OUT_OF_SEQUENCE };

static int model_step(seq_model *s, int bus, uint32_t id, int counter, int periodic)
{
    int d;
    if (!s->have[bus][id]) {
        s->have[bus][id] = 1;
        s->last[bus][id] = (uint8_t)counter;
        return MODEL_FRESH;
    }
    d = (counter - s->last[bus][id] + 16) % 16;
    if (d == 0) {
        return MODEL_REPEATED;
    }
    s->last[bus][id] = (uint8_t)counter;
    if (periodic && d > 4) {
        return MODEL_OUT_OF_SEQUENCE;
    }
    return MODEL_FRESH;
}

/* ------------------------------------------------------------ the oracle */

typedef struct harness {
    uvms_bus_rx rx;
    seq_model model;
    uint32_t calls;
    /* joint profile: the frames it may accept */
    int joint;
    int joint_bus;
    int joint_node;
} harness;

static int joint_may_take(const harness *h, int bus, uint32_t id)
{
    int module = (h->joint_bus == FW_BUS_WORKING_ARM ? 0 : 3) + h->joint_node - 1;
    if (bus == h->joint_bus) {
        return id == 0x010u + (uint32_t)h->joint_node || id == 0x020u + (uint32_t)h->joint_node ||
               id == 0x040u + (uint32_t)h->joint_node || id == 0x050u + (uint32_t)h->joint_node;
    }
    return bus == FW_BUS_SIM && id == 0x210u + (uint32_t)module;
}

static void validate(harness *h, int bus, const fw_can_frame *f)
{
    uvms_bus_msg out, canary;
    uvms_rx_result r;
    const known_msg *k = ((unsigned)bus < FW_BUS_COUNT) ? known(f->id) : NULL;
    int valid_frame = k != NULL && id_on_bus(f->id, bus) && f->dlc == k->length &&
                      f->data[0] == oracle_crc(f);
    memset(&canary, 0x5A, sizeof canary);
    out = canary;
    r = uvms_rx_accept(&h->rx, (fw_bus)bus, f, &out);
    h->calls++;
    if (r != UVMS_RX_ACCEPTED && memcmp(&out, &canary, sizeof out) != 0) {
        FAIL("rejected frame (%s) wrote the output", uvms_rx_result_name(r));
    }
    switch (r) {
    case UVMS_RX_ACCEPTED:
    case UVMS_RX_REPEATED:
    case UVMS_RX_OUT_OF_SEQUENCE: {
        int verdict;
        if (!valid_frame) {
            FAIL("id 0x%03x dlc %u on bus %d passed the id, length and CRC checks (%s)",
                 (unsigned)f->id, f->dlc, bus, uvms_rx_result_name(r));
        }
        verdict = model_step(&h->model, bus, f->id, f->data[1] & 0x0F, k->periodic);
        if ((r == UVMS_RX_ACCEPTED) != (verdict == MODEL_FRESH) ||
            (r == UVMS_RX_REPEATED) != (verdict == MODEL_REPEATED)) {
            FAIL("id 0x%03x counter %d: library says %s, model %d", (unsigned)f->id,
                 f->data[1] & 0x0F, uvms_rx_result_name(r), verdict);
        }
        break;
    }
    case UVMS_RX_BAD_CRC:
        if (k == NULL || f->dlc != k->length || f->data[0] == oracle_crc(f)) {
            FAIL("bad_crc for a frame whose CRC is right or that should have failed earlier");
        }
        break;
    case UVMS_RX_BAD_LENGTH:
        if (k == NULL || f->dlc == k->length) {
            FAIL("bad_length for id 0x%03x dlc %u", (unsigned)f->id, f->dlc);
        }
        break;
    case UVMS_RX_UNKNOWN_ID:
        if (k != NULL && id_on_bus(f->id, bus)) {
            FAIL("unknown_id for id 0x%03x on bus %d", (unsigned)f->id, bus);
        }
        break;
    case UVMS_RX_BAD_ARGUMENT:
        if ((unsigned)bus < FW_BUS_COUNT) {
            FAIL("bad_argument for bus %d", bus);
        }
        break;
    case UVMS_RX_NOT_ADDRESSED:
    case UVMS_RX_BAD_CONTENT:
    case UVMS_RX_RESULT_COUNT:
    default:
        break;
    }
    if (r == UVMS_RX_ACCEPTED) {
        fw_can_frame again;
        const uvms_bus_descriptor *d = uvms_bus_lookup(out.kind, out.node);
        if (d == NULL || d->id != f->id) {
            FAIL("accepted id 0x%03x decoded as kind %d node %u", (unsigned)f->id, (int)out.kind,
                 out.node);
        }
        if (uvms_bus_pack((fw_bus)bus, &out, out.counter, &again) != UVMS_TX_OK ||
            again.id != f->id || again.dlc != f->dlc ||
            memcmp(again.data, f->data, f->dlc) != 0) {
            FAIL("accepted id 0x%03x does not re-encode to itself", (unsigned)f->id);
        }
        if (h->joint && !joint_may_take(h, bus, f->id)) {
            FAIL("joint %d/%d accepted id 0x%03x on bus %d", h->joint_bus, h->joint_node,
                 (unsigned)f->id, bus);
        }
    }
    {
        uint32_t sum = h->rx.counters.accepted;
        int i;
        for (i = 0; i < (int)UVMS_RX_RESULT_COUNT; ++i) {
            sum += h->rx.counters.dropped[i];
        }
        if (sum != h->calls) {
            FAIL("counters add up to %u after %u frames", (unsigned)sum, (unsigned)h->calls);
        }
    }
}

/* ------------------------------------------------------------ handlers */

#define RECORD 12u

/* Frames from 12-byte records, each validated by h. */
static void run_records(harness *h, const uint8_t *data, size_t n)
{
    while (n >= RECORD) {
        fw_can_frame f;
        int bus = data[0] & 0x07;
        memset(&f, 0, sizeof f);
        f.id = (uint32_t)data[1] | ((uint32_t)(data[2] & 0x0Fu) << 8); /* up to 0xFFF */
        f.dlc = (uint8_t)(data[3] % 10u);                                /* 0..9 */
        memcpy(f.data, &data[4], 8);
        if (f.dlc < FW_CAN_MAX_DLC) {
            memset(&f.data[f.dlc], 0, (size_t)(FW_CAN_MAX_DLC - f.dlc)); /* fw_can_frame rule */
        }
        if ((data[0] & 0x80u) && f.dlc >= 2u && f.dlc <= 8u) {
            f.data[0] = oracle_crc(&f);
        }
        validate(h, bus, &f);
        data += RECORD;
        n -= RECORD;
    }
}

static harness g_h; /* large (sequence model): static storage, reset for every input */

static void handle_joint(uint8_t cfg, const uint8_t *data, size_t n)
{
    g_h.joint = 1;
    g_h.joint_bus = (cfg & 1u) ? FW_BUS_CLAMPING_ARM : FW_BUS_WORKING_ARM;
    g_h.joint_node = 1 + (cfg >> 1) % 3;
    if (!uvms_rx_init_joint(&g_h.rx, (fw_bus)g_h.joint_bus, (uint8_t)g_h.joint_node)) {
        FAIL("joint profile refused");
    }
    run_records(&g_h, data, n);
}

static void handle_vehicle(uint8_t cfg, const uint8_t *data, size_t n)
{
    (void)cfg;
    uvms_rx_init_vehicle(&g_h.rx);
    run_records(&g_h, data, n);
}

static void handle_simulator(uint8_t cfg, const uint8_t *data, size_t n)
{
    (void)cfg;
    uvms_rx_init_simulator(&g_h.rx);
    run_records(&g_h, data, n);
}

static void handle_operator(uint8_t cfg, const uint8_t *data, size_t n)
{
    (void)cfg;
    uvms_rx_init_operator(&g_h.rx);
    run_records(&g_h, data, n);
}

static void handle_monitor(uint8_t cfg, const uint8_t *data, size_t n)
{
    (void)cfg;
    uvms_rx_init_monitor(&g_h.rx);
    run_records(&g_h, data, n);
}

/* Raw bytes through the frame-link decoder (a UART stream), then validation. */
static void handle_frame_link(uint8_t cfg, const uint8_t *data, size_t n)
{
    fw_link_decoder dec;
    size_t i;
    (void)cfg;
    uvms_rx_init_monitor(&g_h.rx);
    fw_link_decoder_init(&dec);
    for (i = 0; i < n; ++i) {
        fw_bus bus;
        fw_can_frame f;
        if (fw_link_decoder_push(&dec, data[i], &bus, &f)) {
            if ((unsigned)bus >= FW_BUS_COUNT || f.dlc > FW_CAN_MAX_DLC ||
                f.id > FW_CAN_MAX_STD_ID) {
                FAIL("frame link delivered an invalid frame");
            }
            validate(&g_h, (int)bus, &f);
        }
    }
}

typedef struct handler {
    const char *name;
    void (*run)(uint8_t cfg, const uint8_t *data, size_t n);
} handler;

static const handler k_handlers[] = {
    {"joint", handle_joint},         {"vehicle", handle_vehicle},
    {"simulator", handle_simulator}, {"operator", handle_operator},
    {"monitor", handle_monitor},     {"frame_link", handle_frame_link},
};

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const handler *h;
    if (size < 2) {
        return 0;
    }
    if (crc_table[1] == 0) {
        crc_table_init();
    }
    memset(&g_h, 0, sizeof g_h);
    h = &k_handlers[data[0] % (sizeof k_handlers / sizeof k_handlers[0])];
    h->run(data[1], data + 2, size - 2);
    return 0;
}
