/* Entry point shared by every build: the HAL owns the clocks, the app owns the rest. */
#include "fw_app.h"
#include "hal.h"

int main(int argc, char **argv) {
    hal_init(argc, argv);
    fw_init();
    hal_watchdog_start();
    for (;;) {
        fw_poll();
        hal_idle();
    }
}
