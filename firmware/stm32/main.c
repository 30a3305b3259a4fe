/*
 * The prism-stage controller: protocol version 2 (docs/protocol.md) on USART1, the device
 * state machine and motion law of firmware/core (device.h), STEP/DIR/ENABLE outputs.
 *
 * The main loop sleeps in WFI and wakes for a received byte (USART1 interrupt) or the 1 kHz
 * SysTick.  Received bytes go to device_receive, its replies to the TX ring; every SysTick
 * the device is stepped to the present time (its watchdog runs there, with no host traffic
 * too) and each axis's position and velocity become the step generator's reference.
 */
#include <stddef.h>
#include <stdint.h>

#include "board.h"
#include "device.h"

#define STEPS_PER_STAGE_RAD ((double)(STEPS_PER_RAD) * (double)(GEAR_RATIO))

/* the power-up angles [rad]: the step generator and encoders count from them */
static const double initial_position[2] = {INITIAL_POSITION_1, INITIAL_POSITION_2};

static device_t device;
static uint8_t replies[DEVICE_REPLY_CAP(8)]; /* the worst case of one 8-byte chunk */
static volatile uint32_t systicks;
volatile double encoder_max_error; /* [rad], ENCODER=1: largest |encoder - stepped| seen */

void SysTick_Handler(void) { systicks = systicks + 1u; }

/* The hardware maximum velocity: MAX_VELOCITY, or less if the step generator cannot emit
 * that many steps (STEP_TICK_HZ / 2 per second), with a 10 % margin.  IDENTITY reports it. */
static double max_velocity(void)
{
    double step_limit = 0.9 * ((double)STEP_TICK_HZ / 2.0) / STEPS_PER_STAGE_RAD;
    return MAX_VELOCITY < step_limit ? MAX_VELOCITY : step_limit;
}

static void follow(void)
{
    int moving = 0;
    for (int axis = 0; axis < 2; axis++) {
        double position, velocity;
        device_axis_state(&device, axis, &position, &velocity);
        steps_follow(axis, position - initial_position[axis], velocity);
        moving |= velocity != 0.0;
#if ENCODER
        double measured = encoder_position(axis) + initial_position[axis];
        device_measure(&device, axis, measured); /* STATUS reports where the stage is */
        double error = measured - position;
        error = error < 0.0 ? -error : error;
        if (error > encoder_max_error) {
            encoder_max_error = error;
        }
#endif
    }
    /* powered while enabled, and after a DISABLE until the stages stand and the steps are out */
    steps_power(device_enabled(&device) || moving || steps_busy());
}

int main(void)
{
    clock_init();
    time_init();
    steps_init();
    encoder_init();
    uart_init();

    static device_hw_t hw;
    hw.device_id = board_device_id();
    hw.max_velocity = max_velocity();
    hw.max_acceleration = MAX_ACCELERATION;
    hw.counts_per_turn = COUNTS_PER_TURN;
    device_options_t options = device_default_options();
    options.position1 = INITIAL_POSITION_1;
    options.position2 = INITIAL_POSITION_2;
    if (device_check(&hw, &options) != DEVICE_OK) {
        for (;;) {
            wait_for_interrupt(); /* a build setting the core refuses: no replies at all */
        }
    }
    (void)device_init_with(&device, &hw, &options, time_seconds());

    SYST_RVR = CPU_HZ / 1000u - 1u;
    SYST_CVR = 0u;
    SYST_CSR = 7u; /* processor clock, interrupt, enable */

    uint32_t seen = systicks;
    for (;;) {
        uint8_t in[8];
        size_t n;
        while ((n = uart_read(in, sizeof in)) > 0) {
            size_t m = device_receive(&device, in, n, time_seconds(), replies, sizeof replies);
            if (m > 0) {
                uart_write(replies, m);
            }
        }
        if (systicks != seen) {
            seen = systicks;
            device_step(&device, time_seconds()); /* also extends the time base: >= 1 kHz */
            follow();
        }
        /* Check and sleep with interrupts masked: an interrupt that comes after the check
         * stays pending and ends the WFI at once (PRIMASK masks the handler, not the wake-up),
         * and runs at the irq_enable. */
        irq_disable();
        if (!uart_rx_pending() && systicks == seen) {
            wait_for_interrupt();
        }
        irq_enable();
    }
}
