/*
 * The firmware core on the host: runs a scripted session through device_t and prints what it
 * produces, so test/firmware/test_firmware_core.py can compare it with
 * risley_core.hardware.device.Device fed the same inputs.
 *
 * Usage: device_session [--max-velocity V] [--max-acceleration A] [--counts-per-turn N]
 *            [--watchdog-timeout W] [--now T] [--positions P1 P2] [--max-substep S]
 *            [--device-id ID]
 * (Device's constructor arguments and defaults).  Standard input, one directive a line
 * (blank lines and lines starting with '#' are skipped):
 *   <time_s> <hexbytes>|-      bytes received at time_s (device_receive; '-': none)
 *   step <time_s>              advance the device (device_step)
 *   measure <axis> <position>  axis 0 or 1's encoder reads position [rad] (device_measure)
 *   encode <type> <seq> <hex>|-               a frame, by the core's encoder
 *   encode_status <seq> <error> <state> <request> <cpt> <time> <p1> <v1> <p2> <v2>
 *   crc <hex>|-                CRC-16/CCITT-FALSE of the bytes
 * Standard output, one line a directive:
 *   R <reply hex>|- <p1> <v1> <p2> <v2> <enabled> <tracking>   (after a receive)
 *   S <p1> <v1> <p2> <v2> <enabled> <tracking>                 (after a step, a measure)
 *   F <frame hex>                                              (encode, encode_status)
 *   C <crc, 4 hex digits>                                      (crc)
 * positions and velocities are the axes' true state, printed with 17 significant digits
 * (exact round trip).  Exit status 2 for bad arguments or input, with a message on stderr.
 */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "device.h"

static void die(const char *what, const char *detail)
{
    fprintf(stderr, "device_session: %s%s%s\n", what, detail ? ": " : "", detail ? detail : "");
    exit(2);
}

static double number(const char *s)
{
    char *end;
    double v = strtod(s, &end);
    if (end == s || *end) die("not a number", s);
    return v;
}

static unsigned long integer(const char *s, unsigned long max)
{
    char *end;
    unsigned long v = strtoul(s, &end, 0);
    if (end == s || *end || v > max || s[0] == '-') die("not an integer in range", s);
    return v;
}

/* Parse hex ("-" is empty) into a malloc'ed buffer; return its length. */
static size_t unhex(const char *s, uint8_t **out)
{
    size_t n = strcmp(s, "-") == 0 ? 0 : strlen(s);
    if (n % 2) die("odd number of hex digits", s);
    uint8_t *buf = malloc(n / 2 + 1);
    if (!buf) die("out of memory", NULL);
    for (size_t i = 0; i < n / 2; i++) {
        unsigned int byte;
        if (sscanf(s + 2 * i, "%2x", &byte) != 1) die("not hex", s);
        buf[i] = (uint8_t)byte;
    }
    *out = buf;
    return n / 2;
}

static void print_hex(const uint8_t *data, size_t n)
{
    if (!n) fputs("-", stdout);
    for (size_t i = 0; i < n; i++) printf("%02x", data[i]);
}

static void print_axes(const device_t *d)
{
    for (int k = 0; k < 2; k++) {
        double p, v;
        device_axis_state(d, k, &p, &v);
        printf(" %.17g %.17g", p, v);
    }
    printf(" %d %d\n", device_enabled(d), device_tracking(d));
}

#define MAX_WORDS 16

int main(int argc, char **argv)
{
    device_hw_t hw = {"risley emulator", 150.0 * (MOTION_PI / 180.0),
                      3000.0 * (MOTION_PI / 180.0), 65536u};  /* math.radians(150), (3000) */
    device_options_t opt = device_default_options();
    double now = 0.0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        int more = argc - i - 1;
        if (!strcmp(a, "--max-velocity") && more >= 1) hw.max_velocity = number(argv[++i]);
        else if (!strcmp(a, "--max-acceleration") && more >= 1)
            hw.max_acceleration = number(argv[++i]);
        else if (!strcmp(a, "--counts-per-turn") && more >= 1)
            hw.counts_per_turn = (uint32_t)integer(argv[++i], 0xFFFFFFFFul);
        else if (!strcmp(a, "--watchdog-timeout") && more >= 1)
            opt.watchdog_timeout = number(argv[++i]);
        else if (!strcmp(a, "--now") && more >= 1) now = number(argv[++i]);
        else if (!strcmp(a, "--positions") && more >= 2) {
            opt.position1 = number(argv[++i]);
            opt.position2 = number(argv[++i]);
        } else if (!strcmp(a, "--max-substep") && more >= 1) opt.max_substep = number(argv[++i]);
        else if (!strcmp(a, "--device-id") && more >= 1) hw.device_id = argv[++i];
        else die("unknown or incomplete option", a);
    }
    static device_t dev;  /* as on the MCU: static, no heap */
    int rc = device_init_with(&dev, &hw, &opt, now);
    if (rc != DEVICE_OK) {
        static const char *why[] = {"", "counts_per_turn must be >= 1",
                                    "watchdog_timeout must be > 0 and finite",
                                    "limits must be > 0 and finite",
                                    "device_id must be 1 to 32 printable ASCII characters",
                                    "max_substep must be > 0 and finite"};
        die("bad settings", why[-rc]);
    }

    char *line = NULL;
    size_t size = 0;
    while (getline(&line, &size, stdin) >= 0) {
        char *word[MAX_WORDS];
        int n = 0;
        for (char *tok = strtok(line, " \t\r\n"); tok && n < MAX_WORDS;
             tok = strtok(NULL, " \t\r\n")) {
            word[n++] = tok;
        }
        if (n == 0 || word[0][0] == '#') continue;
        if (!strcmp(word[0], "step") && n == 2) {
            device_step(&dev, number(word[1]));
            printf("S");
            print_axes(&dev);
        } else if (!strcmp(word[0], "measure") && n == 3) {
            device_measure(&dev, (int)integer(word[1], 1), number(word[2]));
            printf("S");
            print_axes(&dev);
        } else if (!strcmp(word[0], "encode") && n == 4) {
            uint8_t *payload, frame[PROTO_MAX_FRAME];
            size_t len = unhex(word[3], &payload);
            size_t m = proto_encode_frame((uint8_t)integer(word[1], 255),
                                          (uint8_t)integer(word[2], 255), payload, len, frame,
                                          sizeof frame);
            free(payload);
            if (!m) die("payload too long", word[3]);
            printf("F ");
            print_hex(frame, m);
            printf("\n");
        } else if (!strcmp(word[0], "crc") && n == 2) {
            uint8_t *data;
            size_t len = unhex(word[1], &data);
            printf("C %04x\n", proto_crc16(data, len, PROTO_CRC_INIT));
            free(data);
        } else if (!strcmp(word[0], "encode_status") && n == 11) {
            proto_status_t s = {
                (uint8_t)integer(word[1], 255), (uint8_t)integer(word[2], 255),
                (uint8_t)integer(word[3], 255), (uint8_t)integer(word[4], 255),
                (uint32_t)integer(word[5], 0xFFFFFFFFul), number(word[6]), number(word[7]),
                number(word[8]), number(word[9]), number(word[10])};
            uint8_t frame[PROTO_STATUS_FRAME];
            size_t m = proto_encode_status(&s, frame, sizeof frame);
            printf("F ");
            print_hex(frame, m);
            printf("\n");
        } else if (n == 2) {
            double t = number(word[0]);
            uint8_t *data;
            size_t len = unhex(word[1], &data);
            size_t cap = DEVICE_REPLY_CAP(len);
            uint8_t *out = malloc(cap);
            if (!out) die("out of memory", NULL);
            size_t m = device_receive(&dev, data, len, t, out, cap);
            printf("R ");
            print_hex(out, m);
            print_axes(&dev);
            free(out);
            free(data);
        } else {
            die("bad directive", word[0]);
        }
    }
    free(line);
    if (dev.replies_dropped) die("replies were dropped", NULL);  /* DEVICE_REPLY_CAP is wrong */
    return fflush(stdout) == 0 ? 0 : 1;
}
