/* Private to the protocol library: raw decoding of a frame's payload, used by bus_rx.c only
 * after the length and CRC checks (and followed by the re-encoding check). */
#ifndef PROTOCOL_BUS_CODEC_H
#define PROTOCOL_BUS_CODEC_H

#include "protocol/bus_messages.h"

/** Decode the payload of @p f as message @p d (dlc already checked) into @p m: kind, node,
 *  counter and values. Values are whatever the bits say: the caller re-encodes to check them. */
void uvms_bus_decode_payload(const uvms_bus_descriptor *d, const fw_can_frame *f,
                             uvms_bus_msg *m);

/** uvms_bus_pack with the descriptor @p d already known (NULL: refused, out zeroed): the
 *  receive check re-encodes a frame as the message its id names, without a second lookup. */
uvms_tx_status uvms_bus_pack_as(const uvms_bus_descriptor *d, fw_bus bus,
                                const uvms_bus_msg *msg, uint8_t counter, fw_can_frame *out);

/** True when @p msg encodes, as message @p d with its own counter, to exactly the bytes of @p f
 *  apart from the CRC byte data[0] (the receiver checked that one already: the CRC is a
 *  function of the id and data[1..dlc), so it is not computed a second time). */
bool uvms_bus_reencodes_as(const uvms_bus_descriptor *d, fw_bus bus, const uvms_bus_msg *msg,
                           const fw_can_frame *f);

/** Index of @p d in uvms_bus_table(). */
unsigned uvms_bus_index(const uvms_bus_descriptor *d);

#endif /* PROTOCOL_BUS_CODEC_H */
