/* Receive-side validation (protocol/bus_rx.h). */
#include "protocol/bus_rx.h"

#include <string.h>

#include "bus_codec.h"

static void count(uint32_t *c)
{
    if (*c != UINT32_MAX) {
        ++*c;
    }
}

void uvms_rx_init(uvms_bus_rx *rx)
{
    memset(rx, 0, sizeof(*rx));
}

bool uvms_rx_listen(uvms_bus_rx *rx, fw_bus bus, uvms_msg_kind kind, uint8_t node)
{
    const uvms_bus_descriptor *d = uvms_bus_lookup(kind, node);
    if (d == 0 || !uvms_bus_carries(bus, d->bus_class)) {
        return false;
    }
    rx->listen[bus][uvms_bus_index(d)] = 1u;
    return true;
}

/* Take every message whose receivers include @p role, on every bus it travels on. */
static void listen_role(uvms_bus_rx *rx, uint8_t role)
{
    const uvms_bus_descriptor *t = uvms_bus_table();
    unsigned i;
    int bus;
    for (i = 0; i < UVMS_BUS_N_MESSAGES; ++i) {
        if ((t[i].receivers & role) == 0u) {
            continue;
        }
        for (bus = 0; bus < (int)FW_BUS_COUNT; ++bus) {
            if (uvms_bus_carries((fw_bus)bus, t[i].bus_class)) {
                rx->listen[bus][i] = 1u;
            }
        }
    }
}

bool uvms_rx_init_joint(uvms_bus_rx *rx, fw_bus arm, uint8_t node)
{
    const uvms_bus_descriptor *t = uvms_bus_table();
    uint8_t module = uvms_bus_module_index(arm, node);
    unsigned i;
    uvms_rx_init(rx);
    if (module == 0xFFu) {
        return false;
    }
    for (i = 0; i < UVMS_BUS_N_MESSAGES; ++i) {
        if ((t[i].receivers & UVMS_BUS_NODE_JOINT) == 0u) {
            continue;
        }
        if (t[i].bus_class == UVMS_BUS_CLASS_ARM && (!t[i].per_node || t[i].node == node)) {
            rx->listen[arm][i] = 1u;
        } else if (t[i].bus_class == UVMS_BUS_CLASS_SIM &&
                   (!t[i].per_node || t[i].node == module)) {
            rx->listen[FW_BUS_SIM][i] = 1u;
        }
    }
    return true;
}

void uvms_rx_init_vehicle(uvms_bus_rx *rx)
{
    uvms_rx_init(rx);
    listen_role(rx, UVMS_BUS_NODE_VEHICLE);
}

void uvms_rx_init_simulator(uvms_bus_rx *rx)
{
    uvms_rx_init(rx);
    listen_role(rx, UVMS_BUS_NODE_SIM);
}

void uvms_rx_init_operator(uvms_bus_rx *rx)
{
    uvms_rx_init(rx);
    listen_role(rx, UVMS_BUS_NODE_HOST);
}

void uvms_rx_init_monitor(uvms_bus_rx *rx)
{
    uvms_rx_init(rx);
    listen_role(rx, UVMS_BUS_NODE_VEHICLE | UVMS_BUS_NODE_JOINT | UVMS_BUS_NODE_HOST |
                        UVMS_BUS_NODE_SIM);
}

static uvms_rx_result check(uvms_bus_rx *rx, fw_bus bus, const fw_can_frame *f,
                            uvms_bus_msg *out)
{
    const uvms_bus_descriptor *d;
    unsigned i;
    uvms_bus_msg m;
    if (f == 0 || out == 0 || (unsigned)bus >= (unsigned)FW_BUS_COUNT) {
        return UVMS_RX_BAD_ARGUMENT;
    }
    d = uvms_bus_find(f->id);
    if (d == 0 || !uvms_bus_carries(bus, d->bus_class)) {
        return UVMS_RX_UNKNOWN_ID;
    }
    i = uvms_bus_index(d);
    if (!rx->listen[bus][i]) {
        return UVMS_RX_NOT_ADDRESSED;
    }
    if (f->dlc != d->dlc) {
        return UVMS_RX_BAD_LENGTH;
    }
    if (!uvms_e2e_crc_ok(f)) {
        return UVMS_RX_BAD_CRC;
    }
    /* Content: decode, encode again, compare. Catches unused bits that are set and raw values
     * outside their range (an out-of-range float is clamped, an integer refused, by the
     * encoder), and it is the property the fuzz harness checks of every accepted frame. */
    uvms_bus_decode_payload(d, f, &m);
    if (!uvms_bus_reencodes_as(d, bus, &m, f)) {
        return UVMS_RX_BAD_CONTENT;
    }
    switch (uvms_seq_check(&rx->seq[bus][i], m.counter, d->periodic != 0u, &rx->counters.lost)) {
    case UVMS_SEQ_REPEATED:
        return UVMS_RX_REPEATED;
    case UVMS_SEQ_OUT_OF_SEQUENCE:
        return UVMS_RX_OUT_OF_SEQUENCE;
    case UVMS_SEQ_FRESH:
    default:
        break;
    }
    *out = m;
    return UVMS_RX_ACCEPTED;
}

uvms_rx_result uvms_rx_accept(uvms_bus_rx *rx, fw_bus bus, const fw_can_frame *frame,
                              uvms_bus_msg *out)
{
    uvms_rx_result r;
    if (rx == 0) {
        return UVMS_RX_BAD_ARGUMENT;
    }
    r = check(rx, bus, frame, out);
    if (r == UVMS_RX_ACCEPTED) {
        count(&rx->counters.accepted);
    } else {
        count(&rx->counters.dropped[r]);
    }
    return r;
}

bool uvms_rx_resync(uvms_bus_rx *rx, fw_bus bus, uvms_msg_kind kind, uint8_t node)
{
    const uvms_bus_descriptor *d = uvms_bus_lookup(kind, node);
    if (d == 0 || !uvms_bus_carries(bus, d->bus_class)) {
        return false;
    }
    uvms_seq_reset(&rx->seq[bus][uvms_bus_index(d)]);
    return true;
}

const char *uvms_rx_result_name(uvms_rx_result r)
{
    switch (r) {
    case UVMS_RX_ACCEPTED:
        return "accepted";
    case UVMS_RX_BAD_ARGUMENT:
        return "bad_argument";
    case UVMS_RX_UNKNOWN_ID:
        return "unknown_id";
    case UVMS_RX_NOT_ADDRESSED:
        return "not_addressed";
    case UVMS_RX_BAD_LENGTH:
        return "bad_length";
    case UVMS_RX_BAD_CRC:
        return "bad_crc";
    case UVMS_RX_BAD_CONTENT:
        return "bad_content";
    case UVMS_RX_REPEATED:
        return "repeated";
    case UVMS_RX_OUT_OF_SEQUENCE:
        return "out_of_sequence";
    case UVMS_RX_RESULT_COUNT:
    default:
        return "unknown";
    }
}
