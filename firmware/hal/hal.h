/* The hardware layer the firmware application needs, and nothing more. Two
 * implementations: hal/stm32g4 (registers of the STM32G474) and hal/host (a board model
 * behind a simulated ADC/DAC, the UART on a pseudo-terminal, the host clock).
 *
 * Contract: after hal_sample_timer_start(rate), the HAL calls fw_on_sample(adc_code) once
 * per period in interrupt context (ADC end of conversion, triggered by a timer), and
 * fw_note_overrun() when a trigger arrived before the previous sample was handled. */
#ifndef VDP_HAL_H
#define VDP_HAL_H

#include <stddef.h>
#include <stdint.h>

/* Analog front end, both builds: 12-bit converters with a +-10 V conditioning stage,
 * code c <-> (c - 2048) * 20 V / 4096 (0 V is code 2048, the safe value). */
#define HAL_CONVERTER_BITS 12
#define HAL_RANGE_V 10.0f
#define HAL_SAFE_DAC_CODE 2048u

void hal_init(int argc, char **argv);
uint32_t hal_millis(void);
/* Returns 0, or -1 if the rate cannot be made by the timer. */
int hal_sample_timer_start(float rate_hz);
void hal_sample_timer_stop(void);
void hal_dac_write(uint16_t code);
size_t hal_uart_read(uint8_t *buf, size_t cap);         /* non-blocking */
size_t hal_uart_write(const uint8_t *buf, size_t n);    /* non-blocking, bytes accepted */
uint32_t hal_uart_baud(void);
void hal_watchdog_start(void);
void hal_watchdog_kick(void);
void hal_irq_disable(void);
void hal_irq_enable(void);
/* Main-loop idle: on the MCU returns at once (polling loop); on the host it runs the
 * sample "interrupts" that are due and sleeps until the next deadline or UART input. */
void hal_idle(void);
/* Event log for tests (host: a file; MCU: nothing). */
void hal_event(const char *what, uint32_t a, uint32_t b);

/* Implemented by the application. */
void fw_on_sample(uint16_t adc_code);
void fw_note_overrun(void);

#endif
