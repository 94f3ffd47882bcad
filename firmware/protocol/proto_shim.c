/* A flat C ABI over the stream decoder for differential fuzzing against Python. */
#include <string.h>

#include "vdp_protocol.h"

/* Feed n bytes; accepted frames go to out as type u8, seq u16, length u16, payload.
 * counters: frames_ok, bad_cobs, bad_crc, bad_version, bad_length, overflows.
 * Returns the number of frames, or -1 if out is too small. */
int shim_decode(const uint8_t *data, size_t n, uint8_t *out, size_t cap,
                uint32_t counters[6]) {
    static vdp_decoder d;
    static vdp_frame f;
    size_t o = 0;
    int frames = 0;
    vdp_decoder_init(&d);
    for (size_t i = 0; i < n; i++) {
        if (vdp_decoder_push(&d, data[i], &f)) {
            if (o + 5u + f.length > cap) return -1;
            out[o] = f.type;
            vdp_put_u16(out + o + 1, f.seq);
            vdp_put_u16(out + o + 3, f.length);
            memcpy(out + o + 5, f.payload, f.length);
            o += 5u + f.length;
            frames++;
        }
    }
    counters[0] = d.frames_ok; counters[1] = d.bad_cobs; counters[2] = d.bad_crc;
    counters[3] = d.bad_version; counters[4] = d.bad_length; counters[5] = d.overflows;
    return frames;
}
