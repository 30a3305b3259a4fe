/*
 * Start-up of the STM32F405: the vector table and the reset handler.
 *
 * Reset_Handler turns the FPU on (the image is built for -mfloat-abi=hard, so any function
 * may use it), points VTOR at the table in flash, copies .data from flash to SRAM, zeroes
 * .bss and calls main.  A fault or an interrupt without a handler stops in Default_Handler
 * (a debugger shows where: the stacked PC).
 */
#include <stdint.h>

#include "board.h"

extern uint32_t _estack, _sidata, _sdata, _edata, _sbss, _ebss;
extern int main(void);

void Reset_Handler(void);
void Default_Handler(void);
void SysTick_Handler(void);
void TIM2_IRQHandler(void);
void USART1_IRQHandler(void);

__attribute__((noreturn)) void Default_Handler(void)
{
    for (;;) {
        wait_for_interrupt(); /* stay here without spinning the (emulated) core */
    }
}

/* Word loops through volatile pointers: GCC does not turn them into memcpy/memset calls,
 * which would run before .data and .bss exist. */
__attribute__((noreturn)) void Reset_Handler(void)
{
    SCB_CPACR |= 0xFu << 20; /* CP10, CP11: full access to the FPU */
    __asm volatile("dsb\n\tisb" ::: "memory");
    SCB_VTOR = 0x08000000u;
    volatile uint32_t *src = &_sidata;
    for (volatile uint32_t *dst = &_sdata; dst < &_edata;) {
        *dst++ = *src++;
    }
    for (volatile uint32_t *dst = &_sbss; dst < &_ebss;) {
        *dst++ = 0u;
    }
    main();
    Default_Handler();
}

typedef void (*vector_t)(void);
#define DH Default_Handler

/* The Cortex-M4 exceptions, then the F405's 82 interrupts (RM0090 table 61). */
__attribute__((section(".isr_vector"), used)) const vector_t vector_table[16 + 82] = {
    (vector_t)(uintptr_t)&_estack,
    Reset_Handler,
    DH, /* NMI */
    DH, /* HardFault */
    DH, /* MemManage */
    DH, /* BusFault */
    DH, /* UsageFault */
    0, 0, 0, 0,
    DH, /* SVCall */
    DH, /* DebugMon */
    0,
    DH, /* PendSV */
    SysTick_Handler,
    /* IRQ  0 */ DH, DH, DH, DH, DH, DH, DH, DH,
    /* IRQ  8 */ DH, DH, DH, DH, DH, DH, DH, DH,
    /* IRQ 16 */ DH, DH, DH, DH, DH, DH, DH, DH,
    /* IRQ 24 */ DH, DH, DH, DH, TIM2_IRQHandler, DH, DH, DH,
    /* IRQ 32 */ DH, DH, DH, DH, DH, USART1_IRQHandler, DH, DH,
    /* IRQ 40 */ DH, DH, DH, DH, DH, DH, DH, DH,
    /* IRQ 48 */ DH, DH, DH, DH, DH, DH, DH, DH,
    /* IRQ 56 */ DH, DH, DH, DH, DH, DH, DH, DH,
    /* IRQ 64 */ DH, DH, DH, DH, DH, DH, DH, DH,
    /* IRQ 72 */ DH, DH, DH, DH, DH, DH, DH, DH,
    /* IRQ 80 */ DH, DH,
};
