// sd_cmd: the text command interface on serial (docs/commands.md). Bytes in, one line per
// command, bounded line buffer; replies go out through a put-char callback. Every command
// ends in exactly one line starting "ok" or "err"; informational lines start with "#".
// Commands that need hardware (status, start, stop, save, calibrate) are returned to the
// caller as an action code; the caller does the work and writes the final ok/err line
// (helpers below). Parameter values are parsed as decimal fixed point, never float.
#ifndef SD_CMD_H
#define SD_CMD_H
#include <stddef.h>
#include <stdint.h>
#include "sd_params.h"

#define SD_CMD_LINE_MAX 48  // characters per line, without the line end

enum sd_cmd_action_t {
  SD_CMD_NONE = 0,  // no complete line yet (or an empty line)
  SD_CMD_DONE,      // handled; the reply is written
  SD_CMD_STATUS,    // caller prints '#' status lines, then "ok status"
  SD_CMD_START,     // caller starts logging ("ok start" / "err ...")
  SD_CMD_STOP,
  SD_CMD_SAVE,        // caller writes sd_params_save() image to EEPROM
  SD_CMD_CAL_STATIC,  // caller runs the 60 s rest calibration (paper §3.1)
  SD_CMD_CAL_MAG,     // caller runs the hard-iron rotation calibration (eq. 10)
  SD_CMD_CAL_STOP,    // caller ends a running calibration
};

typedef void (*sd_cmd_put_fn)(void *ctx, char c);

struct sd_cmd_t {
  sd_params_t *params;  // edited in place by set/defaults/preset (RAM copy)
  sd_cmd_put_fn put;    // reply output (one char at a time)
  void *put_ctx;
  const char *firmware_version;  // SD_FLASH string for `version` (may be 0; sd_flash.h)
  uint8_t logging;               // set by the caller: 1 while logging (set/save refused)
  uint8_t len;                   // characters in line
  uint8_t state;                 // internal: 0 normal, 1 too long, 2 bad character
  char line[SD_CMD_LINE_MAX + 1];
};

void sd_cmd_init(sd_cmd_t *c, sd_params_t *params, sd_cmd_put_fn put, void *put_ctx,
                 const char *firmware_version);
// Feeds one received byte. Returns SD_CMD_NONE until a line ends ('\n' or '\r'), then
// the action for that line.
int sd_cmd_feed(sd_cmd_t *c, uint8_t byte);
// Executes one complete line (without line end); same result as feeding it + '\n'.
int sd_cmd_execute(sd_cmd_t *c, const char *line);

// Output helpers for the caller's replies (RAM strings).
void sd_cmd_write(sd_cmd_t *c, const char *s);
void sd_cmd_write_i32(sd_cmd_t *c, int32_t v);
void sd_cmd_write_u32(sd_cmd_t *c, uint32_t v);
// Writes v / 10^decimals with exactly `decimals` digits after the point.
void sd_cmd_write_fixed(sd_cmd_t *c, int32_t v, uint8_t decimals);

// The final line of an action (SD_CMD_STATUS .. SD_CMD_CAL_STOP) the caller carried out.
// flash_why 0: "ok status", "ok start", "ok stop", "ok save", "ok calibrate static",
// "ok calibrate mag" (`calibrate stop` replies with the kind it ended: SD_CMD_CAL_STATIC or
// SD_CMD_CAL_MAG). Otherwise "err start: <why>", "err calibrate: <why>", ... (flash_why:
// an SD_FLASH string, sd_flash.h).
void sd_cmd_reply(sd_cmd_t *c, int action, const char *flash_why);

// Decimal fixed-point parsing (exposed for tests): "[+-]digits[.digits]" with at most
// `decimals` digits after the point; *out = value * 10^decimals. Returns 0, or -1 for
// bad syntax, too many decimals or a value outside int32.
int sd_cmd_parse_decimal(const char *s, uint8_t decimals, int32_t *out);
#endif
