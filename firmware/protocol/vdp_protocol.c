/* Framing (COBS, CRC-16/CCITT-FALSE) and the streaming decoder; see vdp_protocol.h. */
#include "vdp_protocol.h"

#include <string.h>

uint16_t vdp_crc16(const uint8_t *data, size_t n) {
    uint16_t crc = 0xFFFFu;
    for (size_t i = 0; i < n; i++) {
        crc ^= (uint16_t)((uint16_t)data[i] << 8);
        for (int b = 0; b < 8; b++)
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
    }
    return crc;
}

size_t vdp_cobs_encode(const uint8_t *in, size_t n, uint8_t *out) {
    /* Cheshire & Baker: a full 254-byte block at the very end takes no extra code byte. */
    size_t code_i = 0, o = 1;
    uint8_t code = 1;
    for (size_t i = 0; i < n; i++) {
        if (in[i] == 0) {
            out[code_i] = code;
            code_i = o++;
            code = 1;
        } else {
            out[o++] = in[i];
            if (++code == 0xFF) {
                out[code_i] = code;
                if (i + 1 == n) return o;
                code_i = o++;
                code = 1;
            }
        }
    }
    out[code_i] = code;
    return o;
}

long vdp_cobs_decode(const uint8_t *in, size_t n, uint8_t *out) {
    size_t i = 0, o = 0;
    while (i < n) {
        uint8_t code = in[i++];
        if (code == 0 || i + code - 1u > n) return -1;
        for (uint8_t k = 1; k < code; k++) {
            if (in[i] == 0) return -1;
            out[o++] = in[i++];
        }
        if (code != 0xFF && i < n) out[o++] = 0;
    }
    return (long)o;
}

size_t vdp_frame_encode(uint8_t type, uint16_t seq, const uint8_t *payload, size_t n,
                        uint8_t *out) {
    uint8_t body[VDP_MAX_BODY];
    if (n > VDP_MAX_PAYLOAD) return 0;
    body[0] = (uint8_t)VDP_PROTOCOL_VERSION;
    body[1] = type;
    vdp_put_u16(body + 2, seq);
    if (n) memcpy(body + VDP_HEADER_BYTES, payload, n);
    vdp_put_u16(body + VDP_HEADER_BYTES + n, vdp_crc16(body, VDP_HEADER_BYTES + n));
    size_t w = vdp_cobs_encode(body, VDP_HEADER_BYTES + n + VDP_CRC_BYTES, out);
    out[w++] = 0;
    return w;
}

void vdp_decoder_init(vdp_decoder *d) { memset(d, 0, sizeof *d); }

static int finish_frame(vdp_decoder *d, vdp_frame *out) {
    uint8_t body[VDP_MAX_WIRE];
    long m = vdp_cobs_decode(d->buf, d->n, body);
    if (m < 0) { d->bad_cobs++; return 0; }
    if ((size_t)m < VDP_HEADER_BYTES + VDP_CRC_BYTES
        || (size_t)m > VDP_MAX_BODY) { d->bad_length++; return 0; }
    size_t plen = (size_t)m - VDP_HEADER_BYTES - VDP_CRC_BYTES;
    if (vdp_crc16(body, (size_t)m - VDP_CRC_BYTES) != vdp_get_u16(body + m - VDP_CRC_BYTES)) {
        d->bad_crc++;
        return 0;
    }
    if (body[0] != VDP_PROTOCOL_VERSION) { d->bad_version++; return 0; }
    out->type = body[1];
    out->seq = vdp_get_u16(body + 2);
    out->length = (uint16_t)plen;
    memcpy(out->payload, body + VDP_HEADER_BYTES, plen);
    d->frames_ok++;
    return 1;
}

int vdp_decoder_push(vdp_decoder *d, uint8_t byte, vdp_frame *out) {
    if (byte == 0) {
        int got = 0;
        if (d->overflow) d->overflow = 0;
        else if (d->n) got = finish_frame(d, out);
        d->n = 0;
        return got;
    }
    if (d->overflow) return 0;
    if (d->n == sizeof d->buf) {
        d->overflow = 1;
        d->overflows++;
        d->n = 0;
        return 0;
    }
    d->buf[d->n++] = byte;
    return 0;
}

void vdp_put_u16(uint8_t *p, uint16_t v) { p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); }
void vdp_put_u32(uint8_t *p, uint32_t v) {
    for (int i = 0; i < 4; i++) p[i] = (uint8_t)(v >> (8 * i));
}
void vdp_put_f32(uint8_t *p, float v) { uint32_t u; memcpy(&u, &v, 4); vdp_put_u32(p, u); }
uint16_t vdp_get_u16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }
uint32_t vdp_get_u32(const uint8_t *p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16)
           | ((uint32_t)p[3] << 24);
}
float vdp_get_f32(const uint8_t *p) { uint32_t u = vdp_get_u32(p); float f; memcpy(&f, &u, 4);
    return f; }
