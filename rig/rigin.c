/* Scenario input .rigin (docs/architecture.md section 3): 64-byte header
 * "SDRIGIN1", uint32 version = 1, uint32 row_rate_hz, uint32 n_rows, zeros; then
 * n_rows rows of 11 float32 LE: gyro_dps[3] accel_g[3] mag_gauss[3] temp_c pressure_pa. */
#include "rig.h"
#include <fcntl.h>
#include <math.h>
#include <string.h>
#include <unistd.h>
#include <sys/mman.h>
#include <sys/stat.h>

#define ROW_FLOATS 11

static uint32_t le32(const uint8_t *p) {
  return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

int rigin_open(rigin_t *in, const char *path, char *err, size_t err_len) {
  memset(in, 0, sizeof *in);
  int fd = open(path, O_RDONLY);
  if (fd < 0) {
    snprintf(err, err_len, "--input: cannot open %s", path);
    return -1;
  }
  struct stat sb;
  if (fstat(fd, &sb) || sb.st_size < 64) {
    close(fd);
    snprintf(err, err_len, "--input %s: too short for a .rigin header", path);
    return -1;
  }
  void *map = mmap(NULL, (size_t)sb.st_size, PROT_READ, MAP_PRIVATE, fd, 0);
  close(fd);
  if (map == MAP_FAILED) {
    snprintf(err, err_len, "--input %s: mmap failed", path);
    return -1;
  }
  const uint8_t *h = map;
  if (memcmp(h, "SDRIGIN1", 8)) {
    munmap(map, (size_t)sb.st_size);
    snprintf(err, err_len, "--input %s: not a .rigin file (magic)", path);
    return -1;
  }
  uint32_t version = le32(h + 8), rate = le32(h + 12), n = le32(h + 16);
  const char *why = NULL;
  if (version != 1)
    why = "unsupported version";
  else if (rate == 0)
    why = "row_rate_hz is 0";
  else if (n == 0)
    why = "no rows";
  else if ((uint64_t)sb.st_size < 64 + (uint64_t)n * ROW_FLOATS * 4)
    why = "file shorter than n_rows rows";
  if (why) {
    munmap(map, (size_t)sb.st_size);
    snprintf(err, err_len, "--input %s: %s", path, why);
    return -1;
  }
  in->row_rate_hz = rate;
  in->n_rows = n;
  in->rows = (const float *)(h + 64);
  in->map = map;
  in->map_len = (size_t)sb.st_size;
  /* reject NaN / inf: the parts would quantize garbage silently */
  for (uint64_t i = 0; i < (uint64_t)n * ROW_FLOATS; i++)
    if (!isfinite(in->rows[i])) {
      snprintf(err, err_len, "--input %s: row %llu column %llu is not finite", path,
               (unsigned long long)(i / ROW_FLOATS), (unsigned long long)(i % ROW_FLOATS));
      rigin_close(in);
      return -1;
    }
  return 0;
}

void rigin_close(rigin_t *in) {
  if (in->map) munmap(in->map, in->map_len);
  memset(in, 0, sizeof *in);
}

void rigin_sample(const rigin_t *in, double t_s, rig_row_t *out) {
  double x = t_s * in->row_rate_hz;
  float v[ROW_FLOATS];
  if (x <= 0 || in->n_rows == 1)
    memcpy(v, in->rows, sizeof v);
  else if (x >= in->n_rows - 1)
    memcpy(v, in->rows + (size_t)(in->n_rows - 1) * ROW_FLOATS, sizeof v);
  else {
    size_t i = (size_t)x;
    double f = x - (double)i;
    const float *a = in->rows + i * ROW_FLOATS, *b = a + ROW_FLOATS;
    for (int k = 0; k < ROW_FLOATS; k++) v[k] = (float)(a[k] + (b[k] - a[k]) * f);
  }
  memcpy(out, v, sizeof v);
}
