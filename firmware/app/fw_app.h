/* The firmware application: commands, the sampled control loop, telemetry, safety. */
#ifndef FW_APP_H
#define FW_APP_H

#include <stdint.h>

#define FW_DEFAULT_SILENCE_MS 200u
#define FW_DAQ_MAX_RATE_HZ 2000.0f
#define FW_MAX_RATE_HZ 20000.0f
#define FW_RING_SAMPLES 512u

void fw_init(void);
void fw_poll(void);

#endif
