/*
 * Time: TIM5, a free-running 32-bit up-counter at TICK_HZ (84 MHz on the chip, 1 GHz in
 * QEMU), extended to 64 bits in software.  time_ticks() must run at least once per wrap
 * (2^32 ticks: 51 s on the chip, 4.3 s in QEMU); the main loop calls it at least every
 * SysTick (1 ms).  Only the main loop calls it, never an interrupt.
 */
#include "board.h"

static uint32_t last;
static uint64_t high;

void time_init(void)
{
    /* clock_init started TIM5 (it bounds its waits with it); make sure it runs */
    TIM_CR1(TIM5) = 1u;
}

uint32_t time_raw(void) { return TIM_CNT(TIM5); }

uint64_t time_ticks(void)
{
    uint32_t now = TIM_CNT(TIM5);
    if (now < last) {
        high += 1ull << 32;
    }
    last = now;
    return high | now;
}

double time_seconds(void) { return (double)time_ticks() / (double)TICK_HZ; }
