/* STM32G474 hardware layer, register level (no vendor SDK: addresses and bit positions
 * written from the RM0440 reference manual; verify on the bench before trusting them).
 *
 * Clock: HSI16 -> PLL (/4 x85 /2) = 170 MHz, boost mode, 4 flash wait states.
 * Sampling: TIM6 update -> TRGO -> ADC1 regular conversion of PA0 (ADC1_IN1), its EOC
 * interrupt (ADC1_2, IRQ 18, top priority) runs fw_on_sample; ADC OVR = an overrun.
 * DAC1 channel 1 on PA4, software-triggered (DHR -> output one APB clock later).
 * Link: LPUART1 on PA2/PA3 (AF12), the NUCLEO's ST-LINK virtual COM port, FIFO mode,
 * polled from the main loop (2 Mbaud = 5 us a byte; the 8-byte FIFOs cover 40 us).
 * Watchdog: IWDG, LSI 32 kHz /32, 100 ms. SysTick: 1 ms time base. */
#include <stdint.h>

#include "hal.h"

#define REG(addr) (*(volatile uint32_t *)(addr))

#define SYSCLK_HZ 170000000u
#define LINK_BAUD 2000000u

/* RCC */
#define RCC 0x40021000u
#define RCC_CR REG(RCC + 0x00)
#define RCC_CFGR REG(RCC + 0x08)
#define RCC_PLLCFGR REG(RCC + 0x0C)
#define RCC_AHB2ENR REG(RCC + 0x4C)
#define RCC_APB1ENR1 REG(RCC + 0x58)
#define RCC_APB1ENR2 REG(RCC + 0x5C)
#define RCC_CCIPR REG(RCC + 0x88)
/* FLASH, PWR */
#define FLASH_ACR REG(0x40022000u)
#define PWR_CR5 REG(0x40007000u + 0x80)
/* GPIOA */
#define GPIOA 0x48000000u
#define GPIOA_MODER REG(GPIOA + 0x00)
#define GPIOA_AFRL REG(GPIOA + 0x20)
/* LPUART1 */
#define LPUART1 0x40008000u
#define LPUART_CR1 REG(LPUART1 + 0x00)
#define LPUART_BRR REG(LPUART1 + 0x0C)
#define LPUART_ISR REG(LPUART1 + 0x1C)
#define LPUART_ICR REG(LPUART1 + 0x20)
#define LPUART_RDR REG(LPUART1 + 0x24)
#define LPUART_TDR REG(LPUART1 + 0x28)
/* TIM6 */
#define TIM6 0x40001000u
#define TIM6_CR1 REG(TIM6 + 0x00)
#define TIM6_CR2 REG(TIM6 + 0x04)
#define TIM6_SR REG(TIM6 + 0x10)
#define TIM6_EGR REG(TIM6 + 0x14)
#define TIM6_PSC REG(TIM6 + 0x28)
#define TIM6_ARR REG(TIM6 + 0x2C)
/* ADC1 and the ADC12 common block */
#define ADC1 0x50000000u
#define ADC_ISR REG(ADC1 + 0x00)
#define ADC_IER REG(ADC1 + 0x04)
#define ADC_CR REG(ADC1 + 0x08)
#define ADC_CFGR REG(ADC1 + 0x0C)
#define ADC_SMPR1 REG(ADC1 + 0x14)
#define ADC_SQR1 REG(ADC1 + 0x30)
#define ADC_DR REG(ADC1 + 0x40)
#define ADC12_CCR REG(0x50000300u + 0x08)
#define ADC_EXTSEL_TIM6_TRGO 13u /* RM0440 ADC12 external trigger 13 */
/* DAC1 */
#define DAC1 0x50000800u
#define DAC_CR REG(DAC1 + 0x00)
#define DAC_DHR12R1 REG(DAC1 + 0x08)
#define DAC_MCR REG(DAC1 + 0x3C)
/* IWDG */
#define IWDG 0x40003000u
#define IWDG_KR REG(IWDG + 0x00)
#define IWDG_PR REG(IWDG + 0x04)
#define IWDG_RLR REG(IWDG + 0x08)
#define IWDG_SR REG(IWDG + 0x0C)
/* Cortex-M4 core */
#define SYST_CSR REG(0xE000E010u)
#define SYST_RVR REG(0xE000E014u)
#define SYST_CVR REG(0xE000E018u)
#define NVIC_ISER0 REG(0xE000E100u)
#define NVIC_IPR_BYTE(n) (*(volatile uint8_t *)(0xE000E400u + (n)))
#define ADC1_2_IRQN 18u

static volatile uint32_t millis;

static void spin(uint32_t n) {
    while (n--) __asm__ volatile("nop");
}

static void clock_init(void) {
    FLASH_ACR = (FLASH_ACR & ~0xFu) | 4u | (1u << 8) | (1u << 9) | (1u << 10);
    while ((FLASH_ACR & 0xFu) != 4u) {}
    RCC_APB1ENR1 |= 1u << 28;  /* PWREN */
    PWR_CR5 &= ~(1u << 8);     /* R1MODE = 0: range 1 boost, needed above 150 MHz */
    RCC_PLLCFGR = 2u | (3u << 4) | (85u << 8) | (1u << 24); /* HSI16, M=4, N=85, R=2, REN */
    RCC_CR |= 1u << 24;        /* PLLON */
    while (!(RCC_CR & (1u << 25))) {}
    RCC_CFGR = (RCC_CFGR & ~0xF3u) | (8u << 4) | 3u; /* AHB /2 through the switch, SW=PLL */
    while (((RCC_CFGR >> 2) & 3u) != 3u) {}
    spin(200);                 /* >= 1 us at the intermediate 85 MHz */
    RCC_CFGR &= ~(0xFu << 4);  /* AHB /1: 170 MHz */
}

void hal_init(int argc, char **argv) {
    (void)argc;
    (void)argv;
    clock_init();
    SYST_RVR = SYSCLK_HZ / 1000u - 1u;
    SYST_CVR = 0;
    SYST_CSR = 7u;
    RCC_AHB2ENR |= (1u << 0) | (1u << 13) | (1u << 16); /* GPIOA, ADC12, DAC1 */
    RCC_APB1ENR1 |= 1u << 4;                             /* TIM6 */
    RCC_APB1ENR2 |= 1u << 0;                             /* LPUART1 */
    (void)RCC_APB1ENR2;
    /* PA0 (ADC1_IN1), PA4 (DAC1_OUT1) analog; PA2/PA3 AF12 (LPUART1 TX/RX). */
    GPIOA_MODER = (GPIOA_MODER & ~(0xFu << 4)) | (0xAu << 4);
    GPIOA_MODER |= (3u << 0) | (3u << 8);
    GPIOA_AFRL = (GPIOA_AFRL & ~(0xFFu << 8)) | (0xCu << 8) | (0xCu << 12);
    /* LPUART1: PCLK kernel clock, 2 Mbaud, FIFO mode, TX + RX. */
    RCC_CCIPR &= ~(3u << 10);
    LPUART_BRR = (uint32_t)((256ull * SYSCLK_HZ) / LINK_BAUD);
    LPUART_CR1 = (1u << 29) | (1u << 3) | (1u << 2) | 1u;
    /* DAC1 ch1: safe code before the output is enabled; HFSEL for AHB > 160 MHz. */
    DAC_MCR = (DAC_MCR & ~(3u << 14)) | (2u << 14);
    DAC_DHR12R1 = HAL_SAFE_DAC_CODE;
    DAC_CR |= 1u;
    /* ADC1: out of deep power-down, regulator, calibration, enable. */
    ADC12_CCR = (ADC12_CCR & ~(3u << 16)) | (3u << 16); /* HCLK/4 = 42.5 MHz */
    ADC_CR = 0;
    ADC_CR = 1u << 28;                                   /* ADVREGEN */
    spin(SYSCLK_HZ / 1000000u * 25u);                    /* t_ADCVREG_STUP 20 us */
    ADC_CR |= 1u << 31;                                  /* ADCAL (single-ended) */
    while (ADC_CR & (1u << 31)) {}
    spin(100);
    ADC_ISR = 1u;                                        /* clear ADRDY */
    ADC_CR |= 1u;                                        /* ADEN */
    while (!(ADC_ISR & 1u)) {}
    ADC_SMPR1 = 2u << 3;                                 /* channel 1: 12.5 cycles */
    ADC_SQR1 = (1u << 6);                                /* L = 1 conversion, SQ1 = IN1 */
    ADC_CFGR = (ADC_EXTSEL_TIM6_TRGO << 5) | (1u << 10) | (1u << 12); /* rising, OVRMOD */
    ADC_IER = (1u << 2) | (1u << 4);                     /* EOC, OVR */
    NVIC_IPR_BYTE(ADC1_2_IRQN) = 0;
    NVIC_ISER0 = 1u << ADC1_2_IRQN;
    ADC_CR |= 1u << 2;                                   /* ADSTART: wait for triggers */
}

void SysTick_Handler(void) { millis++; }

void ADC1_2_IRQHandler(void) {
    uint32_t isr = ADC_ISR;
    if (isr & (1u << 4)) {       /* OVR: a conversion was lost while we were busy */
        ADC_ISR = 1u << 4;
        fw_note_overrun();
    }
    if (isr & (1u << 2)) fw_on_sample((uint16_t)(ADC_DR & 0xFFFu)); /* reading DR clears EOC */
    if (TIM6_SR & 1u) TIM6_SR = 0; /* update flag is informational only */
}

uint32_t hal_millis(void) { return millis; }

int hal_sample_timer_start(float rate_hz) {
    float ticks_f = (float)SYSCLK_HZ / rate_hz;
    if (!(ticks_f >= 1000.0f) || ticks_f > 65536.0f * 65536.0f) return -1;
    uint32_t ticks = (uint32_t)(ticks_f + 0.5f);
    uint32_t psc = (ticks - 1u) / 65536u;
    TIM6_CR1 = 0;
    TIM6_PSC = psc;
    TIM6_ARR = ticks / (psc + 1u) - 1u;
    TIM6_CR2 = 2u << 4;   /* MMS = update -> TRGO */
    TIM6_EGR = 1u;        /* load PSC/ARR */
    TIM6_SR = 0;
    TIM6_CR1 = 1u << 0;   /* CEN */
    return 0;
}

void hal_sample_timer_stop(void) { TIM6_CR1 = 0; }
void hal_dac_write(uint16_t code) { DAC_DHR12R1 = code & 0xFFFu; }

size_t hal_uart_read(uint8_t *buf, size_t cap) {
    size_t n = 0;
    if (LPUART_ISR & (1u << 3)) LPUART_ICR = 1u << 3; /* ORE: the decoder resynchronizes */
    while (n < cap && (LPUART_ISR & (1u << 5))) buf[n++] = (uint8_t)LPUART_RDR;
    return n;
}

size_t hal_uart_write(const uint8_t *buf, size_t n) {
    size_t i = 0;
    while (i < n && (LPUART_ISR & (1u << 7))) LPUART_TDR = buf[i++]; /* TXFNF */
    return i;
}

uint32_t hal_uart_baud(void) { return LINK_BAUD; }

void hal_watchdog_start(void) {
    IWDG_KR = 0xCCCCu;  /* start (also starts the LSI) */
    IWDG_KR = 0x5555u;  /* unlock PR/RLR */
    IWDG_PR = 3u;       /* /32: 1 kHz */
    IWDG_RLR = 100u;    /* 100 ms */
    while (IWDG_SR & 7u) {}
    IWDG_KR = 0xAAAAu;
}

void hal_watchdog_kick(void) { IWDG_KR = 0xAAAAu; }
void hal_irq_disable(void) { __asm__ volatile("cpsid i" ::: "memory"); }
void hal_irq_enable(void) { __asm__ volatile("cpsie i" ::: "memory"); }
void hal_idle(void) {}
void hal_event(const char *what, uint32_t a, uint32_t b) { (void)what; (void)a; (void)b; }
