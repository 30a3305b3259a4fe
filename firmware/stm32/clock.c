/*
 * Clocks: 168 MHz from the PLL (HSE 8 MHz crystal, or the internal HSI 16 MHz when the
 * crystal does not start), AHB 168 MHz, APB1 42 MHz (TIM2-5 at 84 MHz), APB2 84 MHz (USART1).
 *
 * Every wait for an RCC ready bit is bounded in time, measured on TIM5 (running from reset at
 * BOOT_TICK_HZ): QEMU models RCC as a placeholder that reads 0, where an unbounded wait, as
 * vendor start-up code does it, hangs.  The same code runs in both builds; in QEMU each wait
 * runs out (about 0.1 s in all) and clock_status says CLOCK_FAILED, which changes nothing there.
 * On the chip, CLOCK_FAILED (the PLL did not lock) leaves the core on the HSI at 16 MHz: then
 * TICK_HZ and the baud rate are wrong and the host sees no valid replies.
 */
#include "board.h"

volatile int clock_status = CLOCK_FAILED;

#define RCC_CR_HSION (1u << 0)
#define RCC_CR_HSIRDY (1u << 1)
#define RCC_CR_HSEON (1u << 16)
#define RCC_CR_HSERDY (1u << 17)
#define RCC_CR_PLLON (1u << 24)
#define RCC_CR_PLLRDY (1u << 25)
#define RCC_APB1ENR_TIM5 (1u << 3)

/* Wait until (*reg & mask) == want, at most `seconds`; return 1 when it came. */
static int wait_bits(volatile uint32_t *reg, uint32_t mask, uint32_t want, double seconds)
{
    uint32_t start = TIM_CNT(TIM5);
    uint32_t limit = (uint32_t)(seconds * (double)BOOT_TICK_HZ);
    while ((*reg & mask) != want) {
        if ((uint32_t)(TIM_CNT(TIM5) - start) > limit) {
            return 0;
        }
    }
    return 1;
}

void clock_init(void)
{
    /* TIM5 as the time base from here on (time.c keeps it running) */
    RCC_APB1ENR |= RCC_APB1ENR_TIM5;
    (void)RCC_APB1ENR;
    TIM_PSC(TIM5) = 0u;
    TIM_ARR(TIM5) = 0xFFFFFFFFu;
    TIM_CR1(TIM5) = 1u; /* CEN */

    /* Flash: 5 wait states at 168 MHz and 3.3 V, prefetch, instruction and data caches */
    FLASH_ACR = 5u | (1u << 8) | (1u << 9) | (1u << 10);

    RCC_CR |= RCC_CR_HSEON;
    int hse = wait_bits(&RCC_CR, RCC_CR_HSERDY, RCC_CR_HSERDY, 0.1); /* HAL's bound, 100 ms */
    uint32_t source, m;
    if (hse) {
        source = 1u << 22; /* PLLSRC = HSE */
        m = HSE_HZ / 1000000u;
    } else {
        RCC_CR &= ~RCC_CR_HSEON;
        RCC_CR |= RCC_CR_HSION;
        (void)wait_bits(&RCC_CR, RCC_CR_HSIRDY, RCC_CR_HSIRDY, 0.001);
        source = 0u; /* HSI, 16 MHz */
        m = 16u;
    }
    /* VCO in = 1 MHz; N = 336: VCO 336 MHz; P = 2: 168 MHz; Q = 7: 48 MHz (USB) */
    RCC_PLLCFGR = m | (336u << 6) | (0u << 16) | source | (7u << 24);
    RCC_CR |= RCC_CR_PLLON;
    int pll = wait_bits(&RCC_CR, RCC_CR_PLLRDY, RCC_CR_PLLRDY, 0.002); /* locks in ~0.1 ms */
    if (pll) {
        /* AHB /1, APB1 /4, APB2 /2, then SW = PLL (the prescalers first: APB1 <= 42 MHz) */
        RCC_CFGR = (RCC_CFGR & ~0xFCF0u) | (5u << 10) | (4u << 13);
        RCC_CFGR = (RCC_CFGR & ~3u) | 2u;
        pll = wait_bits(&RCC_CFGR, 0xCu, 0x8u, 0.002);
    }
    clock_status = !pll ? CLOCK_FAILED : hse ? CLOCK_HSE : CLOCK_HSI;
}
