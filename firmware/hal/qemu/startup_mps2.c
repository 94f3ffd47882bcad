/* Startup of the QEMU self-test image: vector table, FPU on, .data/.bss, run the self-test,
 * report through Arm semihosting (SYS_WRITE0, SYS_EXIT_EXTENDED: QEMU's exit code is the
 * number of failed checks). */
#include <stdint.h>

#include "selftest.h"

extern uint32_t _estack, _sidata, _sdata, _edata, _sbss, _ebss;
void Reset_Handler(void);
static void Fault_Handler(void);

__attribute__((section(".isr_vector"), used))
static void (*const vectors[16])(void) = {
    (void (*)(void))(uintptr_t)&_estack, Reset_Handler, Fault_Handler, Fault_Handler,
    Fault_Handler, Fault_Handler, Fault_Handler, 0, 0, 0, 0, Fault_Handler, Fault_Handler, 0,
    Fault_Handler, Fault_Handler,
};

static uint32_t semihost(uint32_t op, const void *arg) {
    register uint32_t r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void selftest_print(const char *s) { semihost(0x04u, s); } /* SYS_WRITE0 */

static void semihost_exit(uint32_t code) {
    const uint32_t block[2] = {0x20026u /* ADP_Stopped_ApplicationExit */, code};
    semihost(0x20u, block); /* SYS_EXIT_EXTENDED */
    for (;;) {}
}

static void Fault_Handler(void) {
    selftest_print("selftest: fault\n");
    semihost_exit(101);
}

void Reset_Handler(void) {
    /* Enable CP10/CP11 (the FPU) before any float instruction. */
    *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20;
    __asm__ volatile("dsb\n isb" ::: "memory");
    for (uint32_t *s = &_sidata, *d = &_sdata; d < &_edata;) *d++ = *s++;
    for (uint32_t *d = &_sbss; d < &_ebss;) *d++ = 0;
    selftest_print("selftest: Cortex-M4F (fpv4-sp-d16, hard float) on mps2-an386\n");
    int f = selftest_run();
    semihost_exit(f > 100 ? 100u : (uint32_t)f);
}
