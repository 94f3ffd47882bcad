/* Host hardware layer: the firmware as a Linux process.
 *
 * ADC/DAC: a board model (board_model.c) sampled through a 12-bit +-10 V ADC with
 * optional Gaussian noise, driven through a 12-bit DAC whose new value takes effect
 * --dac-delay-us after the sample (the MCU's compute time). Timer: the host monotonic
 * clock; a sample "interrupt" delivered more than one period late (the VM was
 * descheduled) is counted as an overrun and the model catches up sample by sample.
 * UART: a pseudo-terminal (its slave path printed as "PTY <path>" on stdout), throttled
 * to --baud like the real link. Watchdog: SIGALRM checks the last kick. */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <pty.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <sys/time.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "board_model.h"
#include "hal.h"

static struct {
    int fd;
    board_model model;
    double noise_v, dac_delay_s, baud, watchdog_s;
    uint64_t rng;
    FILE *events;
    /* timer */
    int running;
    double t0, h, tokens, tokens_t;
    uint32_t k;
    /* DAC */
    uint16_t dac_now, dac_written;
    int in_sample;
    volatile double last_kick;
    int watchdog_on;
} H = {.fd = -1, .model = {0.09375, 1.0912, 0.5, 0.0}, .dac_delay_s = 10e-6, .baud = 2e6,
       .watchdog_s = 1.0, .rng = 0x9E3779B97F4A7C15ull, .dac_now = HAL_SAFE_DAC_CODE,
       .dac_written = HAL_SAFE_DAC_CODE};

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double uniform01(void) {
    H.rng ^= H.rng << 13; H.rng ^= H.rng >> 7; H.rng ^= H.rng << 17;
    return ((double)(H.rng >> 11) + 0.5) * (1.0 / 9007199254740992.0);
}

static double gauss(void) {
    return sqrt(-2.0 * log(uniform01())) * cos(6.283185307179586 * uniform01());
}

static double code_v(uint16_t c) { return ((double)c - 2048.0) * 20.0 / 4096.0; }

static uint16_t adc_convert(double v) {
    double c = floor(v * 4096.0 / 20.0 + 0.5) + 2048.0;
    return (uint16_t)(c < 0.0 ? 0.0 : c > 4095.0 ? 4095.0 : c);
}

static void on_alarm(int sig) {
    (void)sig;
    if (H.watchdog_on && now_s() - H.last_kick > H.watchdog_s) {
        static const char msg[] = "vdp_fw: watchdog reset (main loop stalled)\n";
        ssize_t w = write(2, msg, sizeof msg - 1);
        (void)w;
        _exit(3);
    }
}

static void usage(const char *arg) {
    fprintf(stderr, "vdp_fw: bad argument %s (options: --eps E --b B --x1 V --x2 V "
            "--noise-v V --seed N --baud N --dac-delay-us US --watchdog-ms MS --events FILE "
            "--link PATH)\n", arg);
    exit(2);
}

void hal_init(int argc, char **argv) {
    const char *link = NULL;
    for (int i = 1; i < argc; i++) {
        const char *o = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!v) usage(o);
        char *end;
        double x = strtod(v, &end);
        int num = *end == 0;
        if (!strcmp(o, "--eps") && num) H.model.eps = x;
        else if (!strcmp(o, "--b") && num) H.model.b = x;
        else if (!strcmp(o, "--x1") && num) H.model.x1 = x;
        else if (!strcmp(o, "--x2") && num) H.model.x2 = x;
        else if (!strcmp(o, "--noise-v") && num && x >= 0) H.noise_v = x;
        else if (!strcmp(o, "--seed") && num) H.rng ^= (uint64_t)x * 0x2545F4914F6CDD1Dull;
        else if (!strcmp(o, "--baud") && num && x >= 9600) H.baud = x;
        else if (!strcmp(o, "--dac-delay-us") && num && x >= 0) H.dac_delay_s = x * 1e-6;
        else if (!strcmp(o, "--watchdog-ms") && num && x > 0) H.watchdog_s = x * 1e-3;
        else if (!strcmp(o, "--events")) {
            H.events = fopen(v, "w");
            if (!H.events) { perror(v); exit(2); }
        } else if (!strcmp(o, "--link")) link = v;
        else usage(o);
        i++;
    }
    int slave;
    char name[256];
    if (openpty(&H.fd, &slave, name, NULL, NULL) < 0) { perror("openpty"); exit(2); }
    struct termios tio;
    tcgetattr(slave, &tio);
    cfmakeraw(&tio);
    tcsetattr(slave, TCSANOW, &tio);
    close(slave);
    fcntl(H.fd, F_SETFL, fcntl(H.fd, F_GETFL) | O_NONBLOCK);
    if (link) {
        unlink(link);
        if (symlink(name, link) < 0) { perror(link); exit(2); }
    }
    printf("PTY %s\n", name);
    fflush(stdout);
    H.tokens_t = H.last_kick = now_s();
    prctl(PR_SET_TIMERSLACK, 1000UL, 0UL, 0UL, 0UL); /* wake within ~1 us of a deadline */
    signal(SIGALRM, on_alarm);
    struct itimerval it = {{0, 20000}, {0, 20000}};
    setitimer(ITIMER_REAL, &it, NULL);
}

uint32_t hal_millis(void) { return (uint32_t)(uint64_t)(now_s() * 1000.0); }

int hal_sample_timer_start(float rate_hz) {
    H.h = 1.0 / (double)rate_hz;
    H.t0 = now_s();
    H.k = 0;
    H.running = 1;
    return 0;
}

void hal_sample_timer_stop(void) { H.running = 0; }

void hal_dac_write(uint16_t code) {
    H.dac_written = code;
    if (!H.in_sample) H.dac_now = code; /* outside a sample: effective at once */
}

size_t hal_uart_read(uint8_t *buf, size_t cap) {
    ssize_t n = read(H.fd, buf, cap);
    return n > 0 ? (size_t)n : 0; /* EAGAIN, or EIO while no host has the port open */
}

size_t hal_uart_write(const uint8_t *buf, size_t n) {
    double t = now_s();
    H.tokens += (t - H.tokens_t) * H.baud / 10.0;
    H.tokens_t = t;
    if (H.tokens > 4096.0) H.tokens = 4096.0;
    if ((double)n > H.tokens) n = (size_t)H.tokens;
    if (!n) return 0;
    ssize_t w = write(H.fd, buf, n);
    if (w <= 0) return 0;
    H.tokens -= (double)w;
    return (size_t)w;
}

uint32_t hal_uart_baud(void) { return (uint32_t)H.baud; }
void hal_watchdog_start(void) { H.last_kick = now_s(); H.watchdog_on = 1; }
void hal_watchdog_kick(void) { H.last_kick = now_s(); }
void hal_irq_disable(void) {}
void hal_irq_enable(void) {}

void hal_event(const char *what, uint32_t a, uint32_t b) {
    if (H.events) {
        fprintf(H.events, "%.6f %s %u %u\n", now_s(), what, a, b);
        fflush(H.events);
    }
}

static void one_sample(void) {
    /* Model time: sample k at k h. The previous DAC value held for dac_delay, then the
     * value written in the previous sample's interrupt. */
    if (H.k > 0) {
        double d = H.dac_delay_s < H.h ? H.dac_delay_s : H.h;
        board_advance(&H.model, code_v(H.dac_now), d);
        H.dac_now = H.dac_written;
        board_advance(&H.model, code_v(H.dac_now), H.h - d);
    }
    double y = H.model.x1 + (H.noise_v > 0.0 ? H.noise_v * gauss() : 0.0);
    H.in_sample = 1;
    fw_on_sample(adc_convert(y));
    H.in_sample = 0;
    if (!H.running) H.dac_now = H.dac_written; /* stopped inside: safe value at once */
    H.k++;
}

void hal_idle(void) {
    double t = now_s();
    if (H.running) {
        double due = H.t0 + (double)H.k * H.h;
        if (t >= due) {
            if (t - due > H.h) fw_note_overrun();
            one_sample();
            return; /* back to fw_poll between samples, as the MCU's main loop */
        }
    }
    double wait = H.running ? H.t0 + (double)H.k * H.h - t : 0.005;
    if (wait > 0.005) wait = 0.005;
    struct timespec ts = {0, (long)(wait * 1e9)};
    struct pollfd p = {H.fd, POLLIN, 0};
    if (ppoll(&p, 1, &ts, NULL) > 0 && (p.revents & POLLHUP))
        nanosleep(&ts, NULL); /* no host on the port: the master polls as hung up */
}
