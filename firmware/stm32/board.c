/* GPIO and NVIC helpers. */
#include "board.h"

void nvic_enable(int irq, uint8_t priority)
{
    NVIC_IPR8(irq) = (uint8_t)(priority << 4); /* the F405 implements the top 4 bits */
    NVIC_ISER(irq / 32) = 1u << (irq % 32);
}

static void gpio_mode(pin_t p, uint32_t mode)
{
    uint32_t shift = 2u * p.pin;
    GPIO_MODER(p.port) = (GPIO_MODER(p.port) & ~(3u << shift)) | (mode << shift);
}

void gpio_output(pin_t p)
{
    GPIO_OTYPER(p.port) &= ~(1u << p.pin);               /* push-pull */
    GPIO_OSPEEDR(p.port) |= 2u << (2u * p.pin);          /* fast: clean step edges */
    gpio_mode(p, 1u);
}

void gpio_alternate(pin_t p, uint32_t af, int pull_up)
{
    uint32_t shift = 2u * p.pin;
    GPIO_PUPDR(p.port) = (GPIO_PUPDR(p.port) & ~(3u << shift)) | ((pull_up ? 1u : 0u) << shift);
    GPIO_OSPEEDR(p.port) |= 2u << shift;
    if (p.pin < 8) {
        uint32_t s = 4u * p.pin;
        GPIO_AFRL(p.port) = (GPIO_AFRL(p.port) & ~(0xFu << s)) | (af << s);
    } else {
        uint32_t s = 4u * (p.pin - 8u);
        GPIO_AFRH(p.port) = (GPIO_AFRH(p.port) & ~(0xFu << s)) | (af << s);
    }
    gpio_mode(p, 2u);
}
