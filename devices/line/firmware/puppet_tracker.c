/*
 * puppet_tracker.c - reference firmware for a home-made position tracker that
 * speaks puppet's line protocol over a USB CDC serial port (115200 8N1).
 *
 * Every sample is one line:
 *
 *     $PT,<seq>,<t_us>,<x_mm>,<y_mm>,<z_mm>,<buttons_hex>*<CS>\r\n
 *
 *   seq      sample counter (uint32, wraps); the host counts gaps as drops
 *   t_us     the board's clock in microseconds (uint32, wraps)
 *   x/y/z    position in millimetres, two decimals
 *   buttons  bitmask in hex, bit 0 = button 0
 *   CS       XOR of every byte between '$' and '*', two hex digits
 *
 * At boot the board prints a banner line starting with '#', which the host shows
 * and otherwise ignores. Boards that reset when DTR rises: puppet keeps DTR low
 * by default (tracker:line:/dev/ttyACM0?dtr=1 raises it for boards that wait for it).
 *
 * Port it by filling in the four hal_* functions for your board and sensor
 * (e.g. on Arduino: micros(), Serial.write(), digitalRead(), and your sensor's
 * driver). Built with -DPUPPET_HOST it runs on a PC and prints simulated samples
 * to stdout, which is how puppet's tests check it:
 *
 *     cc -std=c99 -DPUPPET_HOST -o puppet_tracker puppet_tracker.c -lm
 *     ./puppet_tracker 100        # 100 lines
 */

#include <stdint.h>
#include <stdio.h>

#define PUPPET_RATE_HZ 240u

/* ---- hardware abstraction: replace these on your board ------------------- */
uint32_t hal_micros(void);                       /* free-running microsecond clock */
void hal_write(const char *data, int length);    /* bytes to the USB CDC port */
int hal_read_position_mm(float xyz[3]);          /* 0 if no new measurement */
uint32_t hal_buttons(void);                      /* bit i set = button i pressed */

/* ---- the protocol: portable, no dynamic memory ------------------------------ */
static int format_mm(char *out, float v)
{
    /* Fixed-point with two decimals, without printf's float support (absent on
     * many small libc builds). */
    int32_t hundredths = (int32_t)(v * 100.0f + (v < 0 ? -0.5f : 0.5f));
    const char *sign = "";
    if (hundredths < 0) {
        sign = "-";
        hundredths = -hundredths;
    }
    return sprintf(out, "%s%ld.%02ld", sign, (long)(hundredths / 100), (long)(hundredths % 100));
}

/* Builds one line into out (at least 96 bytes); returns its length. */
int puppet_format_line(char *out, uint32_t seq, uint32_t t_us, const float xyz[3], uint32_t buttons)
{
    char x[16], y[16], z[16];
    uint8_t cs = 0;
    int n, i;
    format_mm(x, xyz[0]);
    format_mm(y, xyz[1]);
    format_mm(z, xyz[2]);
    n = sprintf(out, "$PT,%lu,%lu,%s,%s,%s,%lX", (unsigned long)seq, (unsigned long)t_us, x, y, z,
                (unsigned long)buttons);
    for (i = 1; i < n; i++) /* between '$' and '*' */
        cs ^= (uint8_t)out[i];
    n += sprintf(out + n, "*%02X\r\n", cs);
    return n;
}

static uint32_t seq;

void puppet_setup(void)
{
    static const char banner[] = "# puppet_tracker 1\r\n";
    hal_write(banner, (int)sizeof banner - 1);
    seq = 0;
}

/* Call as often as possible; emits a line when the sensor has a new sample. */
void puppet_loop(void)
{
    char line[96];
    float xyz[3];
    if (!hal_read_position_mm(xyz))
        return;
    hal_write(line, puppet_format_line(line, seq++, hal_micros(), xyz, hal_buttons()));
}

#ifdef PUPPET_HOST
/* ---- a PC stand-in for the board: a simulated sensor circling at 240 Hz ---- */
#include <math.h>
#include <stdlib.h>

static uint32_t now_us;

uint32_t hal_micros(void) { return now_us; }
void hal_write(const char *data, int length) { fwrite(data, 1, (size_t)length, stdout); }
uint32_t hal_buttons(void) { return (now_us / 500000u) % 2u ? 0x1u : 0x0u; }

int hal_read_position_mm(float xyz[3])
{
    double t, a;
    now_us += 1000000u / PUPPET_RATE_HZ; /* "wait" for the next measurement */
    t = now_us / 1e6;
    a = 2.0 * 3.14159265358979 * 0.5 * t;
    xyz[0] = (float)(300.0 + 200.0 * cos(a));
    xyz[1] = (float)(200.0 * sin(a));
    xyz[2] = (float)(-100.0 + 50.0 * sin(3.0 * a));
    return 1;
}

int main(int argc, char **argv)
{
    long i, count = argc > 1 ? atol(argv[1]) : 240;
    now_us = argc > 2 ? (uint32_t)strtoul(argv[2], NULL, 10) : 0u;
    puppet_setup();
    for (i = 0; i < count; i++)
        puppet_loop();
    return 0;
}
#endif
