/*
 * Optional quadrature encoders (ENCODER=1): TIM3 (PA6/PA7) for axis 1, TIM4 (PB6/PB7) for
 * axis 2, in encoder mode 3 (both edges of both channels: 4 counts per line), with the input
 * filter at 8 samples of the 84 MHz timer clock (rejects glitches shorter than ~0.1 us).
 * The 16-bit counters are extended in software: encoder_position must run at least once per
 * 32767 counts (the main loop calls it every 1 ms).
 *
 * What the reading is for: main.c hands it to the core every 1 ms (device_measure), and STATUS
 * reports it, so the host sees where the stages are (steps a drive lost included) and the
 * tracker's trace uses those angles; the step generator still follows the law open loop (a
 * closed-loop drive closes its own loop).  main.c also keeps the largest difference between the
 * encoder and the stepped position in encoder_max_error for a debugger.  QEMU does not model
 * encoder mode (its timers count at 1 GHz whatever SMCR says): build ENCODER=1 for the chip only.
 */
#include "board.h"

#if ENCODER
static const uint32_t timers[2] = {TIM3, TIM4};
static uint16_t last[2];
static int64_t count[2];

void encoder_init(void)
{
    RCC_AHB1ENR |= (1u << 0) | (1u << 1); /* GPIOA, GPIOB */
    RCC_APB1ENR |= (1u << 1) | (1u << 2); /* TIM3, TIM4 */
    (void)RCC_APB1ENR;
    gpio_alternate(PIN_ENC1_A, 2u, 1);
    gpio_alternate(PIN_ENC1_B, 2u, 1);
    gpio_alternate(PIN_ENC2_A, 2u, 1);
    gpio_alternate(PIN_ENC2_B, 2u, 1);
    for (int i = 0; i < 2; i++) {
        uint32_t t = timers[i];
        TIM_CR1(t) = 0u;
        TIM_SMCR(t) = 3u;                               /* SMS = 011: encoder mode 3 */
        TIM_CCMR1(t) = 1u | (3u << 4) | (1u << 8) | (3u << 12); /* CC1S = CC2S = TI, IC1F = IC2F = 8 */
        TIM_CCER(t) = 0u;                               /* both inputs not inverted */
        TIM_ARR(t) = 0xFFFFu;
        TIM_CR1(t) = 1u;
        last[i] = (uint16_t)TIM_CNT(t);
    }
}

double encoder_position(int axis)
{
    int i = axis & 1;
    uint16_t now = (uint16_t)TIM_CNT(timers[i]);
    count[i] += (int16_t)(uint16_t)(now - last[i]);
    last[i] = now;
    return (double)count[i] * (6.283185307179586 / (double)ENCODER_COUNTS_PER_TURN);
}
#else
void encoder_init(void) {}
double encoder_position(int axis)
{
    (void)axis;
    return 0.0;
}
#endif
