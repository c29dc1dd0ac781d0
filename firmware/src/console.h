// console: the serial text interface. Owns the command line (sd_cmd), the replies to
// `status`, `start`, `stop`, `save` and `calibrate`, the calibration procedures (timing,
// results applied to the parameters), the boot banner, the sensor report and autostart.
// May call: logger (start/stop), acquisition (start/stop, reads its state, starts the
// calibration sums), settings, storage, sysinfo, i2c_bus (counters), uart, the core
// (sd_cmd, sd_acq/sd_calib calibration results).
#ifndef SD_CONSOLE_H
#define SD_CONSOLE_H
#include <stdint.h>

namespace console {
void begin();                       // the command interpreter and the UART (settings loaded first)
void banner();                      // "# strapdown <version> reset_cause n" + a parameter warning
void report_sensors();              // "# sensors mpu 0x68 mag 1 baro 1"
void autostart_arm();               // from the `autostart_s` parameter
void poll_commands();               // the received bytes (bounded work per call)
void poll_timers(uint32_t now_us);  // stop button, max_duration_s, calibration end, autostart
}
#endif
