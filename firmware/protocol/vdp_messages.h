/* Payload layouts: one table of field formats (the same as drivers/serial_protocol.py's
 * LAYOUTS and PROTOCOL.md), packed to and from an array of doubles. Format letters:
 * B u8, H u16, I u32, f float32, x one reserved byte (0 on send, ignored on receive). */
#ifndef VDP_MESSAGES_H
#define VDP_MESSAGES_H

#include <stddef.h>
#include <stdint.h>

#define VDP_MAX_FIELDS 96

/* Fixed-part and repeated-tail formats of a type; 0 if the type is unknown. */
int vdp_layout(uint8_t type, const char **head, const char **tail);
/* Unpack a payload into vals (head fields, then tail groups); returns the number of
 * values, or -1 for an unknown type or a length that fits no count of tail groups. */
int vdp_unpack(uint8_t type, const uint8_t *payload, size_t n, double *vals, int max_vals);
/* Pack n_vals values; returns the payload length, or 0 if the count does not fit. */
size_t vdp_pack(uint8_t type, const double *vals, int n_vals, uint8_t *out, size_t cap);

#endif
