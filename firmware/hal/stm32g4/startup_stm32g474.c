/* Vector table and reset for the STM32G474 (Cortex-M4F). Only the interrupts the
 * firmware uses have their own handlers; everything else traps in Default_Handler
 * (the watchdog then resets the chip). */
#include <stdint.h>

extern uint32_t _estack, _sidata, _sdata, _edata, _sbss, _ebss;
int main(int argc, char **argv);
void Reset_Handler(void);
void Default_Handler(void);
void SysTick_Handler(void);
void ADC1_2_IRQHandler(void);

#define N_IRQ 102 /* RM0440: 102 maskable interrupt positions on the G474 */

#define D Default_Handler
__attribute__((section(".isr_vector"), used))
static void (*const vectors[16 + N_IRQ])(void) = {
    /* system exceptions 0-15 */
    (void (*)(void))(uintptr_t)&_estack, Reset_Handler,
    D, D, D, D, D, D,
    D, D, D, D, D, D,
    D, SysTick_Handler, D, D, D, D,
    D, D, D, D, D, D,
    D, D, D, D, D, D,
    D, D, ADC1_2_IRQHandler, D, D, D,
    D, D, D, D, D, D,
    D, D, D, D, D, D,
    D, D, D, D, D, D,
    D, D, D, D, D, D,
    D, D, D, D, D, D,
    D, D, D, D, D, D,
    D, D, D, D, D, D,
    D, D, D, D, D, D,
    D, D, D, D, D, D,
    D, D, D, D, D, D,
    D, D, D, D, D, D,
    D, D, D, D, D, D,
    D, D, D, D, D, D,
    D, D,
}; /* D = Default_Handler; IRQ 18 (entry 34) is ADC1_2 */
#undef D

void Default_Handler(void) {
    for (;;) {}
}

void Reset_Handler(void) {
    *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20; /* CPACR: CP10/CP11 full access */
    __asm__ volatile("dsb\n isb" ::: "memory");
    for (uint32_t *s = &_sidata, *d = &_sdata; d < &_edata;) *d++ = *s++;
    for (uint32_t *d = &_sbss; d < &_ebss;) *d++ = 0;
    main(0, 0);
    for (;;) {}
}
