// sd_cmd: line-based command parser (docs/commands.md). No float: values are decimal
// fixed point converted with integer arithmetic into the settings' integer units.
// All text and tables live in flash on the AVR (progmem + LPM) to spare the UNO's 2 KB of
// RAM. One table row per parameter (field offset, width, kind) and one per kind (decimals,
// range, scale) drive both `set` (parse, range, store) and `get` (print), instead of
// per-parameter switch chains (docs/commands.md §3 lists the parameters).
#include "sd_cmd.h"
#include <stddef.h>
#include <string.h>
#include "sd_log.h"

#include "sd_flash.h"
static inline char flash_char(const char *p) { return (char)sd_flash_u8(p); }

namespace {
// Parameter names, one flash string, space separated; the position is the parameter id.
const char k_names[] SD_FLASH =
    "rate_hz gyro_range_dps accel_range_g mag_gain alpha kf_r kf_q kf_q_bias declination_deg "
    "taps soft_iron gyro_bias_x gyro_bias_y gyro_bias_z accel_offset_x accel_offset_y "
    "accel_offset_z mag_hard_iron_x mag_hard_iron_y mag_hard_iron_z mag_si_xx mag_si_xy "
    "mag_si_xz mag_si_yx mag_si_yy mag_si_yz mag_si_zx mag_si_zy mag_si_zz autostart_s "
    "backend stream sd_cs_pin dlpf baud max_duration_s";
enum {
  P_RATE,
  P_GYRO_RANGE,
  P_ACCEL_RANGE,
  P_MAG_GAIN,
  P_ALPHA,
  P_KF_R,
  P_KF_Q,
  P_KF_Q_BIAS,
  P_DECLINATION,
  P_TAPS,
  P_SOFT_IRON,
  P_GYRO_BIAS_X,
  P_ACCEL_OFFSET_X = P_GYRO_BIAS_X + 3,
  P_HARD_IRON_X = P_ACCEL_OFFSET_X + 3,
  P_SOFT_IRON_XX = P_HARD_IRON_X + 3,
  P_AUTOSTART = P_SOFT_IRON_XX + 9,
  P_BACKEND,
  P_STREAM,
  P_CS_PIN,
  P_DLPF,
  P_BAUD,
  P_MAX_DURATION,
  P_COUNT
};

// Commands; the first four take arguments, their usage texts are k_usage's items (same
// order); status .. save are the caller's actions SD_CMD_STATUS .. SD_CMD_SAVE (same order).
const char k_commands[] SD_FLASH = "get set preset calibrate status start stop save help defaults version";
enum {
  C_GET,
  C_SET,
  C_PRESET,
  C_CALIBRATE,
  C_STATUS,
  C_START,
  C_STOP,
  C_SAVE,
  C_HELP,
  C_DEFAULTS,
  C_VERSION
};
static_assert(SD_CMD_START == SD_CMD_STATUS + 1 && SD_CMD_STOP == SD_CMD_STATUS + 2 &&
                  SD_CMD_SAVE == SD_CMD_STATUS + 3,
              "actions follow k_commands");
// Refused while logging: a run has one configuration (recorded in its header), and an
// EEPROM write (~0.4 s) would stall sampling. `calibrate stop` stays allowed.
const uint16_t k_locked =
    (1u << C_SET) | (1u << C_PRESET) | (1u << C_CALIBRATE) | (1u << C_SAVE) | (1u << C_DEFAULTS);
const char k_usage[] SD_FLASH =  // ','-separated; help prints it whole
    " get [NAME], set NAME VALUE, preset paper|recommended, calibrate static|mag|stop";
const char k_presets[] SD_FLASH = "paper recommended";
const char k_cal[] SD_FLASH = "static mag stop";
const char k_backends[] SD_FLASH = "- sd serial both";  // index = SD_BACKEND_*
const char k_onoff[] SD_FLASH = "off on";

const char k_help_usage[] SD_FLASH = "\n# usage:";
const char k_help_names[] SD_FLASH = "\n# names: ";
const char k_version[] SD_FLASH = "ok version ";
#define SD_CMD_STR_(x) #x
#define SD_CMD_STR(x)  SD_CMD_STR_(x)
const char k_version_tail[] SD_FLASH = " log " SD_CMD_STR(SD_LOG_VERSION_MAJOR) "." SD_CMD_STR(
    SD_LOG_VERSION_MINOR) " params " SD_CMD_STR(SD_PARAMS_VERSION) "\n";
const char k_err[] SD_FLASH = "err ";
const char k_ok[] SD_FLASH = "ok ";
const char k_why[] SD_FLASH = ": ";  // "err <command>: <why>" (sd_cmd_reply)
const char k_hash[] SD_FLASH = "# ";
const char k_e_unknown_cmd[] SD_FLASH = "unknown command (try help)";
const char k_e_unknown_par[] SD_FLASH = "unknown parameter";
const char k_e_bad_value[] SD_FLASH = " bad value";
const char k_e_range[] SD_FLASH = " out of range";
const char k_e_too_long[] SD_FLASH = "line too long";
const char k_e_bad_char[] SD_FLASH = "bad character";
const char k_e_busy[] SD_FLASH = "busy: stop logging first";
const char k_e_usage[] SD_FLASH = "usage:";
const char k_e_noarg[] SD_FLASH = "no argument expected";
const char k_defaults[] SD_FLASH = "defaults (not saved)";
const char k_preset[] SD_FLASH = "preset ";

enum { ST_NORMAL = 0, ST_TOO_LONG = 1, ST_BAD_CHAR = 2 };

void putc_(sd_cmd_t *c, char ch) {
  if (c->put) c->put(c->put_ctx, ch);
}
void write_flash(sd_cmd_t *c, const char *f) {
  for (char ch; (ch = flash_char(f)) != 0; ++f) putc_(c, ch);
}
int end_line(sd_cmd_t *c) {
  putc_(c, '\n');
  return SD_CMD_DONE;
}

// Finds the NUL-terminated `word` in a space-separated flash list; its index or -1.
int8_t find_word(const char *list, const char *word) {
  int8_t idx = 0;
  const char *w = word;  // 0 once the current list word differs
  for (;; ++list) {
    char ch = flash_char(list);
    if (ch == ' ' || ch == 0) {
      if (w && *w == 0) return idx;
      if (ch == 0) return -1;
      ++idx;
      w = word;
    } else if (w && *w == ch) {
      ++w;
    } else {
      w = 0;
    }
  }
}
// Writes item `idx` of a `sep`-separated flash list.
void write_item(sd_cmd_t *c, const char *list, uint8_t idx, char sep) {
  while (idx) {
    char ch = flash_char(list++);
    if (ch == 0) return;
    if (ch == sep) --idx;
  }
  for (char ch; (ch = flash_char(list)) != 0 && ch != sep; ++list) putc_(c, ch);
}
void write_word(sd_cmd_t *c, const char *list, uint8_t idx) { write_item(c, list, idx, ' '); }

// Rounded (half away from zero) division by a positive denominator.
__attribute__((noinline)) int32_t sdiv_round(int32_t num, int32_t den) {
  const int32_t half = den >> 1;
  return (num < 0 ? num - half : num + half) / den;  // C division truncates toward zero
}

// How a parameter's text value maps to its field. The text value v (in 10^-dec units)
// must be in lo..hi; the field holds round(v * num / den) (get prints round(raw * den / num)),
// or, for den == 0, the k with v == num << k (MPU-6050 FS_SEL / AFS_SEL, k = 0..3).
// Combinations and the finer limits (rate divides 1 kHz, pins, baud, taps, kf_r > 0, ...)
// are sd_params_validate's, applied to every set.
struct kind_t {
  int32_t lo, hi;
  uint16_t num, den;
  uint8_t dec;
};
enum { K_UINT, K_MICRO, K_I16, K_ONOFF, K_GYRO, K_ACCEL, K_SOFT_IRON, K_ALPHA, K_DECL, K_BACKEND };
const kind_t k_kinds[K_BACKEND] SD_FLASH = {
    {0, 2147483647L, 1, 1, 0},          // K_UINT: plain unsigned (cmd_set: must fit the field)
    {0, 2147483647L, 1, 1, 6},          // K_MICRO: Kalman R, Q (micro units, 6 decimals)
    {-32768, 32767, 1, 1, 0},           // K_I16: calibration offsets in LSB (eqs. 1, 3, 10)
    {0, 1, 1, 1, 0},                    // K_ONOFF: 0/1 or off/on
    {250, 2000, 250, 0, 0},             // K_GYRO: 250 << FS_SEL deg/s
    {2, 16, 2, 0, 0},                   // K_ACCEL: 2 << AFS_SEL g
    {-19999, 19999, 1024, 625, 4},      // K_SOFT_IRON: q14 entry, v * 16384 / 10000, |x| < 2
    {0, 99999, 2048, 3125, 5},          // K_ALPHA: q16, v * 65536 / 100000 (eqs. 19-21: 0 <= a < 1)
    {-180000, 180000, 4096, 22500, 3},  // K_DECL: bam16, mdeg * 32768 / 180000 (+180 wraps to -180)
};

// One row per parameter id: byte offset in sd_params_t, kind << 3 | field width (1, 2, 4).
#define SD_F(m, kind, w)  (uint8_t) offsetof(sd_params_t, m), (uint8_t)((kind) << 3 | (w))
#define SD_F3(m, i, kind) SD_F(m[i], kind, 2), SD_F(m[i + 1], kind, 2), SD_F(m[i + 2], kind, 2)
const uint8_t k_fields[P_COUNT * 2] SD_FLASH = {SD_F(fusion.sample_rate_hz, K_UINT, 2),
                                                SD_F(fusion.gyro_range, K_GYRO, 1),
                                                SD_F(fusion.accel_range, K_ACCEL, 1),
                                                SD_F(fusion.mag_gain, K_UINT, 1),
                                                SD_F(fusion.cf_alpha_q16, K_ALPHA, 2),
                                                SD_F(fusion.kf_r_udeg2, K_MICRO, 4),
                                                SD_F(fusion.kf_q_angle_udeg2_per_s, K_MICRO, 4),
                                                SD_F(fusion.kf_q_bias_udps2_per_s, K_MICRO, 4),
                                                SD_F(fusion.declination_bam16, K_DECL, 2),
                                                SD_F(fusion.movmean_taps, K_UINT, 1),
                                                SD_F(fusion.flags, K_ONOFF, 1),
                                                SD_F3(fusion.gyro_bias_lsb, 0, K_I16),
                                                SD_F3(fusion.accel_offset_lsb, 0, K_I16),
                                                SD_F3(fusion.mag_hard_iron_lsb, 0, K_I16),
                                                SD_F3(fusion.mag_soft_iron_q14, 0, K_SOFT_IRON),
                                                SD_F3(fusion.mag_soft_iron_q14, 3, K_SOFT_IRON),
                                                SD_F3(fusion.mag_soft_iron_q14, 6, K_SOFT_IRON),
                                                SD_F(fw.autostart_s, K_UINT, 2),
                                                SD_F(fw.backend, K_BACKEND, 1),
                                                SD_F(fw.stream, K_ONOFF, 1),
                                                SD_F(fw.sd_cs_pin, K_UINT, 1),
                                                SD_F(fw.dlpf_cfg, K_UINT, 1),
                                                SD_F(fw.serial_baud, K_UINT, 4),
                                                SD_F(fw.max_duration_s, K_UINT, 2)};
#undef SD_F3
#undef SD_F
static_assert(sizeof(sd_params_t) < 256, "k_fields offsets are bytes");

struct field_t {
  uint8_t *p;
  uint8_t width, kind;
  kind_t k;  // RAM copy of k_kinds[kind] (unused for K_BACKEND)
};
field_t field_of(sd_params_t *pr, uint8_t id) {
  field_t f;
  f.p = (uint8_t *)pr + (uint8_t)flash_char((const char *)&k_fields[2 * id]);
  uint8_t wk = (uint8_t)flash_char((const char *)&k_fields[2 * id + 1]);
  f.width = wk & 7u;
  f.kind = wk >> 3;
  if (f.kind < K_BACKEND)
    for (uint8_t i = 0; i < sizeof(kind_t); ++i)
      ((char *)&f.k)[i] = flash_char((const char *)&k_kinds[f.kind] + i);
  return f;
}
// Raw field value; 16-bit fields of signed kinds (lo < 0) sign-extended.
int32_t load(const field_t &f) {
  if (f.width == 1) return *f.p;
  if (f.width == 2) return f.k.lo < 0 ? (int32_t) * (const int16_t *)f.p : *(const uint16_t *)f.p;
  return *(const int32_t *)f.p;
}
void store(const field_t &f, uint32_t v) {
  if (f.width == 1)
    *f.p = (uint8_t)v;
  else if (f.width == 2)
    *(uint16_t *)f.p = (uint16_t)v;
  else
    *(uint32_t *)f.p = v;
}

enum { V_OK = 0, V_BAD = -1, V_RANGE = -2 };
// Parses text `s` for field `f` into the raw field value.
int8_t parse_value(const field_t &f, const char *s, uint32_t *out) {
  int8_t w;
  int32_t v;
  if (f.kind == K_BACKEND) {
    w = find_word(k_backends, s);
    if (w < SD_BACKEND_SD) return V_BAD;
    *out = (uint32_t)w;
    return V_OK;
  }
  w = f.kind == K_ONOFF ? find_word(k_onoff, s) : -1;
  if (w >= 0)
    v = w;
  else if (sd_cmd_parse_decimal(s, f.k.dec, &v) != 0)
    return V_BAD;
  if (v < f.k.lo || v > f.k.hi) return V_RANGE;
  if (f.k.den == 0) {  // v = num << k (v is in lo..hi: 16 bits)
    uint8_t k = 0;
    for (uint16_t x = f.k.num; x != (uint16_t)v; x = (uint16_t)(x << 1))
      if (++k > 3) return V_RANGE;
    v = k;
  } else {
    v = sdiv_round(v * (int32_t)f.k.num, f.k.den);
  }
  *out = (uint32_t)v;
  return V_OK;
}

void write_value(sd_cmd_t *c, uint8_t id) {
  field_t f = field_of(c->params, id);
  int32_t raw = load(f);
  if (f.kind == K_BACKEND) {
    write_word(c, k_backends, raw <= SD_BACKEND_BOTH ? (uint8_t)raw : 0);
    return;
  }
  if (id == P_SOFT_IRON) raw &= SD_FUSION_FLAG_SOFT_IRON;
  if (f.k.den == 0)
    raw = (uint16_t)(f.k.num << (raw & 3));  // <= 2000
  else
    raw = sdiv_round(raw * (int32_t)f.k.den, f.k.num);
  sd_cmd_write_fixed(c, raw, f.k.dec);
}

void write_name_value(sd_cmd_t *c, const char *flash_prefix, uint8_t id) {
  write_flash(c, flash_prefix);
  write_word(c, k_names, id);
  putc_(c, ' ');
  write_value(c, id);
  putc_(c, '\n');
}

int reply_err(sd_cmd_t *c, const char *flash_msg) {
  write_flash(c, k_err);
  write_flash(c, flash_msg);
  return end_line(c);
}

int cmd_set(sd_cmd_t *c, const char *name, const char *value) {
  int8_t id = find_word(k_names, name);
  if (id < 0) return reply_err(c, k_e_unknown_par);
  field_t f = field_of(c->params, (uint8_t)id);
  uint32_t raw;
  int8_t st = parse_value(f, value, &raw);
  if (st == V_OK) {
    uint32_t old = (uint32_t)load(f);
    if (id == P_SOFT_IRON)
      raw = raw ? (old | SD_FUSION_FLAG_SOFT_IRON) : (old & ~(uint32_t)SD_FUSION_FLAG_SOFT_IRON);
    store(f, raw);
    // unsigned kinds must fit the field (the signed kinds' lo..hi do), then the whole set must validate
    if ((f.k.lo < 0 || (uint32_t)load(f) == raw) && sd_params_validate(c->params) == SD_PARAMS_OK) {
      write_name_value(c, k_ok, (uint8_t)id);
      return SD_CMD_DONE;
    }
    store(f, old);  // combination rejected: undo
    st = V_RANGE;
  }
  write_flash(c, k_err);
  write_word(c, k_names, (uint8_t)id);
  write_flash(c, st == V_BAD ? k_e_bad_value : k_e_range);
  return end_line(c);
}

// "ok <command word>\n"
int reply_ok_cmd(sd_cmd_t *c, uint8_t cmd) {
  write_flash(c, k_ok);
  write_word(c, k_commands, cmd);
  return end_line(c);
}

int run_line(sd_cmd_t *c, char *p) {
  // split into at most 4 NUL-terminated words (sd_cmd_feed turned tabs into spaces)
  char *tok[4];
  uint8_t ntok = 0;
  for (;;) {
    while (*p == ' ') *p++ = 0;
    if (*p == 0) break;
    if (ntok == 4) return reply_err(c, k_e_noarg);
    tok[ntok++] = p;
    while (*p != ' ' && *p != 0) ++p;
  }
  if (ntok == 0) return SD_CMD_NONE;
  int8_t cmd = find_word(k_commands, tok[0]);
  if (cmd < 0) return reply_err(c, k_e_unknown_cmd);
  int8_t sub = 0;  // preset / calibrate word; -1: usage
  if (cmd == C_GET)
    sub = ntok <= 2 ? 0 : -1;
  else if (cmd == C_SET)
    sub = ntok == 3 ? 0 : -1;
  else if (cmd <= C_CALIBRATE)
    sub = ntok == 2 ? find_word(cmd == C_PRESET ? k_presets : k_cal, tok[1]) : -1;
  else if (ntok != 1)
    return reply_err(c, k_e_noarg);
  if (sub < 0) {
    write_flash(c, k_err);
    write_flash(c, k_e_usage);
    write_item(c, k_usage, (uint8_t)cmd, ',');
    return end_line(c);
  }
  if (c->logging && ((k_locked >> cmd) & 1u) && !(cmd == C_CALIBRATE && sub == 2))
    return reply_err(c, k_e_busy);
  if (cmd >= C_STATUS && cmd <= C_SAVE) return SD_CMD_STATUS + (cmd - C_STATUS);
  switch (cmd) {
    case C_GET:
      if (ntok == 2) {
        int8_t id = find_word(k_names, tok[1]);
        if (id < 0) return reply_err(c, k_e_unknown_par);
        write_name_value(c, k_ok, (uint8_t)id);
        return SD_CMD_DONE;
      }
      for (uint8_t id = 0; id < P_COUNT; ++id) write_name_value(c, k_hash, id);
      return reply_ok_cmd(c, C_GET);
    case C_SET: return cmd_set(c, tok[1], tok[2]);
    case C_PRESET:
      if (sub == 0)
        sd_params_preset_paper(c->params);
      else
        sd_params_preset_recommended(c->params);
      write_flash(c, k_ok);
      write_flash(c, k_preset);
      write_word(c, k_presets, (uint8_t)sub);
      return end_line(c);
    case C_CALIBRATE:  // k_cal order: static, mag, stop
      static_assert(SD_CMD_CAL_MAG == SD_CMD_CAL_STATIC + 1 && SD_CMD_CAL_STOP == SD_CMD_CAL_STATIC + 2,
                    "calibrate actions follow k_cal");
      return SD_CMD_CAL_STATIC + sub;
    case C_HELP:
      write_flash(c, k_hash);
      write_flash(c, k_commands);
      write_flash(c, k_help_usage);
      write_flash(c, k_usage);
      write_flash(c, k_help_names);
      write_flash(c, k_names);
      putc_(c, '\n');
      return reply_ok_cmd(c, C_HELP);
    case C_VERSION:
      write_flash(c, k_version);
      if (c->firmware_version)
        write_flash(c, c->firmware_version);
      else
        putc_(c, '?');
      write_flash(c, k_version_tail);
      return SD_CMD_DONE;
    default:  // C_DEFAULTS
      sd_params_default(c->params);
      write_flash(c, k_ok);
      write_flash(c, k_defaults);
      return end_line(c);
  }
}

// Digits of `mag` with `dec` of them after a decimal point (at least one before it).
void write_digits(sd_cmd_t *c, uint32_t mag, uint8_t dec) {
  char buf[10];
  uint8_t n = 0;
  do {
    buf[n++] = (char)('0' + mag % 10u);
    mag /= 10u;
  } while (mag || n <= dec);
  while (n) {
    putc_(c, buf[--n]);
    if (n == dec && n) putc_(c, '.');
  }
}
}  // namespace

void sd_cmd_init(sd_cmd_t *c, sd_params_t *params, sd_cmd_put_fn put, void *put_ctx,
                 const char *firmware_version) {
  memset(c, 0, sizeof(*c));
  c->params = params;
  c->put = put;
  c->put_ctx = put_ctx;
  c->firmware_version = firmware_version;
}

int sd_cmd_feed(sd_cmd_t *c, uint8_t byte) {
  if (byte == '\n' || byte == '\r') {
    uint8_t st = c->state, len = c->len;
    c->state = ST_NORMAL;
    c->len = 0;
    if (st == ST_TOO_LONG) return reply_err(c, k_e_too_long);
    if (st == ST_BAD_CHAR) return reply_err(c, k_e_bad_char);
    if (!c->params) return SD_CMD_NONE;
    c->line[len] = 0;
    return run_line(c, c->line);
  }
  if (c->state != ST_NORMAL) return SD_CMD_NONE;  // discard the rest of a bad line
  if (byte == '\t') byte = ' ';
  if (byte < 0x20 || byte > 0x7E) {
    c->state = ST_BAD_CHAR;
    return SD_CMD_NONE;
  }
  if (c->len >= SD_CMD_LINE_MAX) {
    c->state = ST_TOO_LONG;
    return SD_CMD_NONE;
  }
  if (byte >= 'A' && byte <= 'Z') byte = (uint8_t)(byte + ('a' - 'A'));
  c->line[c->len++] = (char)byte;
  return SD_CMD_NONE;
}

int sd_cmd_execute(sd_cmd_t *c, const char *line) {
  int r = SD_CMD_NONE;
  for (; line && *line; ++line) {
    r = sd_cmd_feed(c, (uint8_t)*line);
    if (r != SD_CMD_NONE) return r;  // an embedded line end ends the command
  }
  return sd_cmd_feed(c, '\n');
}

void sd_cmd_write(sd_cmd_t *c, const char *s) {
  for (; s && *s; ++s) putc_(c, *s);
}

void sd_cmd_write_u32(sd_cmd_t *c, uint32_t v) { write_digits(c, v, 0); }

void sd_cmd_write_i32(sd_cmd_t *c, int32_t v) { sd_cmd_write_fixed(c, v, 0); }

void sd_cmd_write_fixed(sd_cmd_t *c, int32_t v, uint8_t decimals) {
  if (v < 0) putc_(c, '-');
  write_digits(c, v < 0 ? (uint32_t)0 - (uint32_t)v : (uint32_t)v, decimals > 9 ? 9 : decimals);
}

void sd_cmd_reply(sd_cmd_t *c, int action, const char *flash_why) {
  const uint8_t a = (uint8_t)action;
  const bool cal = a >= SD_CMD_CAL_STATIC;  // the three SD_CMD_CAL_* are `calibrate ...`
  write_flash(c, flash_why ? k_err : k_ok);
  write_word(c, k_commands, cal ? (uint8_t)C_CALIBRATE : (uint8_t)(a + (C_STATUS - SD_CMD_STATUS)));
  if (flash_why) {
    write_flash(c, k_why);
    write_flash(c, flash_why);
  } else if (cal) {
    putc_(c, ' ');
    write_word(c, k_cal, (uint8_t)(a - SD_CMD_CAL_STATIC));
  }
  end_line(c);
}

int sd_cmd_parse_decimal(const char *s, uint8_t decimals, int32_t *out) {
  if (!s || !out || decimals > 9) return -1;
  const bool neg = *s == '-';
  if (neg || *s == '+') ++s;
  uint32_t v = 0;
  bool digits = false, point = false;
  for (;; ++s) {
    char ch = *s;
    if (ch == '.' && !point) {
      point = true;
      continue;
    }
    if (ch == 0) {  // end: scale to `decimals` digits
      if (!digits) return -1;
      if (!decimals) break;
      point = true;
      --s;  // stay on the NUL, append a '0'
      ch = '0';
    } else if (ch < '0' || ch > '9') {
      return -1;
    } else {
      digits = true;
    }
    if (point && decimals-- == 0) return -1;  // more precision than the unit holds
    if (v > 214748364u) return -1;            // v * 10 + 9 would pass 2^31
    v = v * 10u + (uint8_t)(ch - '0');
  }
  if (v > 2147483647u + neg) return -1;
  *out = neg ? (int32_t)((uint32_t)0 - v) : (int32_t)v;
  return 0;
}
