/*
 * STEP/DIR/ENABLE outputs per axis from TIM2's update interrupt at STEP_TICK_HZ.
 *
 * The main loop hands each axis a reference (steps_follow: the stage angle and velocity the
 * device's motion law gives, converted to steps with STEPS_PER_RAD x GEAR_RATIO); the
 * interrupt moves the reference on along its velocity every tick (fixed point, 16 fraction
 * bits) and emits a step when the output is a step or more behind it.  A step is one tick
 * high, then at least one tick low, so the highest step rate is STEP_TICK_HZ / 2 (20 kHz at
 * the default 40 kHz: STEP high 25 us).  A change of direction sets DIR one tick before the
 * next STEP edge (25 us of set-up; drivers want 0.2 to 5 us).  Between the main loop's updates
 * (every 1 ms) the steps are spread along the velocity, not bunched.
 *
 * When no axis has anything to do the interrupt switches itself off, and steps_follow turns
 * it back on: UIE first, then ARR written again, which is what re-arms QEMU's timer model (its
 * alarm reschedules itself only while UIE is set; the other order lost every interrupt there,
 * measured); harmless on the chip.
 * The output is open loop: the steps emitted are what the device reports as the position
 * (ENCODER=1 reads the real one, see encoder.c).
 */
#include "board.h"

#define FRAC 16
#define STEPS_PER_STAGE_RAD ((double)(STEPS_PER_RAD) * (double)(GEAR_RATIO))
#define TICK_ARR (TICK_HZ / STEP_TICK_HZ - 1u)
#define TIM_SR_UIF 1u
#define TIM_DIER_UIE 1u

typedef struct {
    pin_t step, dir, enable;
    int invert;
    int64_t ref;   /* reference [steps << FRAC] */
    int64_t rate;  /* reference velocity [steps << FRAC per tick] */
    int dir_now;   /* +1 / -1: the DIR output */
    int high;      /* STEP is high this tick */
} axis_out_t;

static axis_out_t axes[2]; /* the pins are set by steps_init */
/* Steps emitted per axis since power-up, signed (the output position): for a debugger, and
 * read by test_firmware_qemu.py through QEMU's monitor. */
volatile int64_t steps_emitted[2];
volatile uint32_t steps_ticks; /* the step generator's interrupts taken, likewise */
static volatile int lagging;
/* TIM2's UIE as last written (the register is not read back: in QEMU every device register
 * access takes QEMU's global lock, shared with its I/O thread) */
static volatile int ticking;
static int powered = -1; /* the ENABLE level last written, -1 before the first */

static void set_dir(axis_out_t *a, int dir)
{
    a->dir_now = dir;
    gpio_write(a->dir, (dir > 0) != (a->invert != 0));
}

void steps_power(int on)
{
    int level = (on != 0) != (ENABLE_ACTIVE_LOW != 0);
    if (level == powered) {
        return; /* called every SysTick: the pins are written on a change only */
    }
    powered = level;
    gpio_write(axes[0].enable, level);
    gpio_write(axes[1].enable, level);
}

void steps_init(void)
{
    RCC_AHB1ENR |= 1u << 2; /* GPIOC */
    RCC_APB1ENR |= 1u << 0; /* TIM2 */
    (void)RCC_APB1ENR;
    axes[0].step = PIN_STEP_1;
    axes[0].dir = PIN_DIR_1;
    axes[0].enable = PIN_EN_1;
    axes[0].invert = DIR_INVERT_1;
    axes[1].step = PIN_STEP_2;
    axes[1].dir = PIN_DIR_2;
    axes[1].enable = PIN_EN_2;
    axes[1].invert = DIR_INVERT_2;
    steps_power(0);
    for (int i = 0; i < 2; i++) {
        gpio_write(axes[i].step, 0);
        set_dir(&axes[i], 1);
        gpio_output(axes[i].step);
        gpio_output(axes[i].dir);
        gpio_output(axes[i].enable);
    }
    TIM_PSC(TIM2) = 0u;
    TIM_ARR(TIM2) = TICK_ARR;
    TIM_SR(TIM2) = ~TIM_SR_UIF;
    TIM_DIER(TIM2) = 0u; /* on when there is something to do */
    TIM_CR1(TIM2) = 1u;  /* CEN, up-counting, ARR not buffered */
    nvic_enable(IRQ_TIM2, 2);
}

static int64_t to_fixed(double steps)
{
    double x = steps * (double)(1 << FRAC);
    const double lim = 4.0e18; /* inside int64 */
    x = x > lim ? lim : x < -lim ? -lim : x;
    return (int64_t)(x + (x >= 0.0 ? 0.5 : -0.5));
}

void steps_follow(int axis, double position, double velocity)
{
    axis_out_t *a = &axes[axis & 1];
    int64_t ref = to_fixed(position * STEPS_PER_STAGE_RAD);
    int64_t rate = to_fixed(velocity * STEPS_PER_STAGE_RAD / (double)STEP_TICK_HZ);
    irq_disable();
    a->ref = ref;
    a->rate = rate;
    int idle = ((ref + (1 << (FRAC - 1))) >> FRAC) == steps_emitted[axis & 1] && rate == 0;
    if (!idle && !ticking) {
        ticking = 1;
        TIM_SR(TIM2) = ~TIM_SR_UIF;
        TIM_DIER(TIM2) = TIM_DIER_UIE;
        TIM_ARR(TIM2) = TICK_ARR; /* after UIE: re-arms QEMU's timer model */
    }
    irq_enable();
}

int steps_busy(void) { return lagging; }

void TIM2_IRQHandler(void)
{
    TIM_SR(TIM2) = ~TIM_SR_UIF;
    steps_ticks = steps_ticks + 1u;
    int busy = 0;
    for (int i = 0; i < 2; i++) {
        axis_out_t *a = &axes[i];
        a->ref += a->rate;
        if (a->high) {
            gpio_write(a->step, 0);
            a->high = 0;
            busy = 1;
            continue;
        }
        /* round to the nearest step: an arithmetic shift floors, also below zero */
        int64_t target = (a->ref + (1 << (FRAC - 1))) >> FRAC;
        int64_t pos = steps_emitted[i];
        if (target == pos) {
            busy |= a->rate != 0;
            continue;
        }
        busy = 1;
        int want = target > pos ? 1 : -1;
        if (want != a->dir_now) {
            set_dir(a, want); /* the step follows on the next tick */
            continue;
        }
        gpio_write(a->step, 1);
        a->high = 1;
        steps_emitted[i] = pos + want;
    }
    lagging = busy;
    if (!busy) {
        ticking = 0;
        TIM_DIER(TIM2) = 0u;
    }
}
