// sd_fat32: see sd_fat32.h. Offsets: fatgen103 sections 3 (BPB), 4 (FAT), 5 (FSInfo),
// 6 (directory entry). Written for small AVR code: one sector cache (the lent buffer),
// 32-bit shifts in shared helpers, no string constants (they would take RAM on the AVR).
#include "sd_fat32.h"
#include <string.h>

#if defined(__AVR__) && defined(__GNUC__)
// Cold code (runs at run start/stop only): avr-gcc 5.4's loop optimisation and wide-type
// splitting make this module ~85 B larger for no use here; the UNO image is flash-bound.
#pragma GCC optimize("no-tree-loop-optimize", "no-split-wide-types")
#endif

#define TRY(x)         \
  do {                 \
    int8_t e_ = (x);   \
    if (e_) return e_; \
  } while (0)
#define SD_FAT32_NOINLINE __attribute__((noinline))

static const uint32_t kNoSector = 0xFFFFFFFFUL;
static const uint32_t kEoc = 0x0FFFFFFFUL;      // end-of-chain value written
static const uint32_t kUnknown = 0xFFFFFFFFUL;  // FSInfo "unknown" free count
// 2020-01-01 00:00:00: date = (year - 1980) << 9 | month << 5 | day (fatgen103 section 6)
static const uint16_t kDate = (40u << 9) | (1u << 5) | 1u;

SD_FAT32_NOINLINE static uint16_t rd16(const uint8_t *p) { return (uint16_t)(p[0] | (uint16_t)p[1] << 8); }
SD_FAT32_NOINLINE static uint32_t rd32(const uint8_t *p) {
  uint32_t x = 0;
  for (uint8_t i = 4; i;) x = x << 8 | p[--i];
  return x;
}
SD_FAT32_NOINLINE static void wr32(uint8_t *p, uint32_t x) {
  for (uint8_t i = 0; i < 4; i++, x >>= 8) p[i] = (uint8_t)x;
}
SD_FAT32_NOINLINE static void wr16(uint8_t *p, uint16_t x) {
  p[0] = (uint8_t)x;
  p[1] = (uint8_t)(x >> 8);
}
SD_FAT32_NOINLINE static uint32_t shl(uint32_t x, uint8_t n) { return x << n; }
SD_FAT32_NOINLINE static uint32_t shr(uint32_t x, uint8_t n) { return x >> n; }

SD_FAT32_NOINLINE static int8_t load(sd_fat32_t *v, uint32_t lba) {
  if (v->buf_lba == lba) return SD_FAT32_OK;
  v->buf_lba = kNoSector;
  if (!v->read(v->ctx, lba, v->buf)) return SD_FAT32_E_READ;
  v->buf_lba = lba;
  return SD_FAT32_OK;
}

SD_FAT32_NOINLINE static int8_t store(sd_fat32_t *v, uint32_t lba) {
  v->buf_lba = kNoSector;
  if (!v->write(v->ctx, lba, v->buf)) return SD_FAT32_E_WRITE;
  v->buf_lba = lba;
  return SD_FAT32_OK;
}

static void begin_call(sd_fat32_t *v, uint8_t *buf512) {
  v->buf = buf512;
  v->buf_lba = kNoSector;
}

static uint32_t cluster_lba(const sd_fat32_t *v, uint32_t c) { return v->data_lba + shl(c - 2, v->spc_log2); }

// the FAT entry of cluster c (in FAT copy 0, loaded into the buffer); 0 when the read fails
SD_FAT32_NOINLINE static uint8_t *fat_entry(sd_fat32_t *v, uint32_t c) {
  if (load(v, v->fat_lba + shr(c, 7))) return 0;
  return v->buf + ((uint8_t)c & 127u) * 4u;
}

// Entries c..c1 := c + 1 below `eoc`, end of chain at `eoc`, free above it; the reserved
// top 4 bits are kept. Each FAT sector goes to every FAT copy before the next one.
SD_FAT32_NOINLINE static int8_t fat_set(sd_fat32_t *v, uint32_t c, uint32_t c1, uint32_t eoc) {
  while (c <= c1) {
    uint32_t sec = v->fat_lba + shr(c, 7);
    uint8_t *p = fat_entry(v, c);
    if (!p) return SD_FAT32_E_READ;
    do {
      uint32_t x = c < eoc ? c + 1 : (c == eoc ? kEoc : 0);
      wr32(p, (rd32(p) & 0xF0000000UL) | x);
      p += 4;
      c++;
    } while (c <= c1 && ((uint8_t)c & 127u));
    for (uint8_t k = v->n_fats; k; k--, sec += v->fat_sectors) TRY(store(v, sec));
  }
  return SD_FAT32_OK;
}

// FSInfo (advisory, ignored when missing or invalid): `next` -> next-free hint and the free
// count moved by `delta` (kept unknown when it is unknown, set unknown when it would leave
// 0..clusters); with next == 0 only the hint is read into v->first_cluster.
SD_FAT32_NOINLINE static int8_t fsinfo(sd_fat32_t *v, int32_t delta, uint32_t next) {
  if (!v->fsinfo_lba) return SD_FAT32_OK;
  TRY(load(v, v->fsinfo_lba));
  uint8_t *b = v->buf;
  if (rd32(b) != 0x41615252UL || rd32(b + 484) != 0x61417272UL) return SD_FAT32_OK;
  if (!next) {
    v->first_cluster = rd32(b + 492);
    return SD_FAT32_OK;
  }
  uint32_t n = rd32(b + 488);
  if (n != kUnknown) {
    n += (uint32_t)delta;
    if (n > v->max_cluster - 1) n = kUnknown;  // inconsistent before: say unknown
  }
  wr32(b + 488, n);
  wr32(b + 492, next);
  return store(v, v->fsinfo_lba);
}

static bool has_signature(const uint8_t *b) { return rd16(b + 510) == 0xAA55u; }
static bool is_exfat(const uint8_t *b) { return b[3] == 'E' && b[4] == 'X' && b[5] == 'F'; }  // "EXFAT   "

int8_t sd_fat32_mount(sd_fat32_t *v, sd_fat32_read_fn rd, sd_fat32_write_fn wr, void *ctx, uint8_t *buf512) {
  v->read = rd;
  v->write = wr;
  v->ctx = ctx;
  begin_call(v, buf512);
  v->state = 0;
  TRY(load(v, 0));
  const uint8_t *b = buf512;
  if (!has_signature(b)) return SD_FAT32_E_NO_SIGNATURE;
  uint32_t vol = 0;
  // A boot sector starts with a jump (EB xx / E9 xx xx) and states 512 bytes/sector, or
  // is exFAT (BPB zeroed); anything else is read as an MBR.
  if (!((b[0] == 0xEB || b[0] == 0xE9) && (rd16(b + 11) == 512 || is_exfat(b)))) {
    const uint8_t *p = b + 446;  // 4 partition entries
    for (; p < b + 510; p += 16)
      if (p[4] == 0x0B || p[4] == 0x0C) break;  // FAT32 (CHS / LBA)
    if (p == b + 510) p = b + 446;              // else the first: its boot sector says what it is
    if (!p[4] || !(vol = rd32(p + 8))) return SD_FAT32_E_NO_PARTITION;
    TRY(load(v, vol));
    if (!has_signature(b)) return SD_FAT32_E_NO_SIGNATURE;
  }
  // BPB (fatgen103 section 3): FAT12/16 have BPB_FATSz16 or BPB_RootEntCnt set; exFAT and
  // NTFS have no FAT fields
  if (is_exfat(b)) return SD_FAT32_E_EXFAT;
  if (b[17] | b[18] | b[22] | b[23]) return SD_FAT32_E_FAT16;
  uint16_t reserved = rd16(b + 14);
  v->fat_sectors = rd32(b + 36);
  if (!v->fat_sectors || !reserved) return SD_FAT32_E_NOT_FAT32;
  uint8_t l = 0;
  while (l < 8 && (uint8_t)(1u << l) != b[13]) l++;  // sectors per cluster 2^l
  v->spc_log2 = l;
  v->n_fats = b[16];
  // at most 2^21 FAT sectors = 2^28 entries: cluster numbers stay 28-bit, no overflow
  if (b[11] || b[12] != 2 || l == 8 || !v->n_fats || (b[42] | b[43]) || b[39] || b[38] > 0x1F)
    return SD_FAT32_E_GEOMETRY;
  uint32_t total = rd16(b + 19);
  if (!total) total = rd32(b + 32);
  v->fat_lba = vol + reserved;
  uint32_t data_rel = reserved;
  for (uint8_t k = v->n_fats; k; k--) data_rel += v->fat_sectors;
  v->data_lba = vol + data_rel;
  if (total <= data_rel) return SD_FAT32_E_GEOMETRY;
  uint32_t clusters = shr(total - data_rel, l), fat_max = shl(v->fat_sectors, 7) - 2;
  if (clusters > fat_max) clusters = fat_max;  // the FAT is shorter
  v->max_cluster = clusters + 1;
  v->root_cluster = rd32(b + 44);
  if (!clusters || v->root_cluster < 2 || v->root_cluster > v->max_cluster) return SD_FAT32_E_GEOMETRY;
  uint16_t fsi = rd16(b + 48);
  v->fsinfo_lba = (fsi && fsi < reserved) ? vol + fsi : 0;
  v->state = 1;
  return SD_FAT32_OK;
}

int8_t sd_fat32_suits(const sd_fat32_t *v) {
  return v->spc_log2 < SD_FAT32_MIN_CLUSTER_LOG2 ? SD_FAT32_E_SMALL_CLUSTERS : SD_FAT32_OK;
}

// 8.3 name "LOGnnnnnBIN" with five decimal digits
static bool is_log_name(const uint8_t *e) {
  if (e[0] != 'L' || e[1] != 'O' || e[2] != 'G' || e[8] != 'B' || e[9] != 'I' || e[10] != 'N') return false;
  for (uint8_t j = 3; j < 8; j++)
    if ((uint8_t)(e[j] - '0') > 9) return false;
  return true;
}

// Root directory: the highest LOGnnnnn.BIN into v->digits (fixed width, so the byte order
// is the numeric order) and the first free entry (deleted or end) into dir_lba/dir_slot.
static int8_t scan_dir(sd_fat32_t *v) {
  uint32_t c = v->root_cluster;
  uint16_t guard = 0;
  v->dir_lba = 0;
  memset(v->digits, '0', 5);
  for (;;) {
    uint32_t lba = cluster_lba(v, c);
    uint8_t s = 0;
    do {
      TRY(load(v, lba));
      const uint8_t *e = v->buf;
      for (uint8_t i = 0; i < 16; i++, e += 32) {
        if (e[0] == 0x00 || e[0] == 0xE5) {  // end of directory / deleted
          if (!v->dir_lba) {
            v->dir_lba = lba;
            v->dir_slot = i;
          }
          if (e[0] == 0x00) return SD_FAT32_OK;
        } else if (!(e[11] & 0x08) && is_log_name(e) &&  // not a label / long-name part
                   memcmp(e + 3, v->digits, 5) > 0) {
          memcpy(v->digits, e + 3, 5);
        }
      }
      lba++;
    } while (++s < (uint8_t)(1u << v->spc_log2));
    const uint8_t *p = fat_entry(v, c);
    if (!p) return SD_FAT32_E_READ;
    c = rd32(p) & 0x0FFFFFFFUL;
    if (c >= 0x0FFFFFF8UL) return SD_FAT32_OK;
    if (c < 2 || c > v->max_cluster || !++guard) return SD_FAT32_E_CHAIN;
  }
}

// Longest free run, stopping at `want` clusters: first from the hint in v->first_cluster to
// the end, then (not found, and the hint was not 2) over the whole FAT. Start ->
// v->first_cluster, length -> *len. A FAT sector is loaded once and its entries walked in
// the buffer: a big card's FAT is thousands of sectors.
static int8_t find_run(sd_fat32_t *v, uint32_t want, uint32_t *len) {
  uint32_t c = v->first_cluster, best = 0;
  if (c < 2 || c > v->max_cluster) c = 2;
  for (uint8_t pass = c == 2 ? 1 : 2; pass--; c = 2) {
    const uint8_t *p = 0;
    for (uint32_t run = 0; c <= v->max_cluster; c++, p += 4) {
      if (!p || !((uint8_t)c & 127u)) {
        p = fat_entry(v, c);
        if (!p) return SD_FAT32_E_READ;
      }
      run = (p[0] | p[1] | p[2] | (p[3] & 0x0F)) ? 0 : run + 1;  // 28-bit entry 0 = free
      if (run > best) {
        best = run;
        v->first_cluster = c + 1 - run;
        if (run >= want) goto found;
      }
    }
  }
found:
  *len = best;
  return SD_FAT32_OK;
}

int8_t sd_fat32_create(sd_fat32_t *v, uint8_t *buf512, uint32_t want_sectors, uint32_t min_sectors) {
  if (!v->state) return SD_FAT32_E_STATE;
  v->state = 1;
  begin_call(v, buf512);
  const uint8_t l = v->spc_log2;

  // 1. root directory: next number and a free entry
  TRY(scan_dir(v));
  uint8_t j = 5;
  while (j && ++v->digits[j - 1] > '9') v->digits[--j] = '0';  // + 1 in ASCII
  if (!j) return SD_FAT32_E_NAMES;                             // 99999 + 1
  if (!v->dir_lba) return SD_FAT32_E_DIR_FULL;

  // 2. a contiguous free run, halving `want` until one exists
  if (want_sectors > 0x007FFFFFUL) want_sectors = 0x007FFFFFUL;  // size field < 4 GiB
  uint32_t want = shr(want_sectors, l), min = shr(min_sectors, l), best;
  if (!want) want = 1;
  if (!min) min = 1;
  v->first_cluster = 2;
  TRY(fsinfo(v, 0, 0));  // hint
  TRY(find_run(v, want, &best));
  while (want > best) want >>= 1;
  if (want < min) return SD_FAT32_E_NO_SPACE;

  // 3. chain into every FAT copy, 4. directory entry with the full size, 5. FSInfo
  uint32_t first = v->first_cluster, last = first + want - 1;
  TRY(fat_set(v, first, last, last));
  TRY(load(v, v->dir_lba));
  uint8_t *e = buf512 + v->dir_slot * 32u;
  memset(e, 0, 32);
  e[0] = 'L';
  e[1] = 'O';
  e[2] = 'G';
  memcpy(e + 3, v->digits, 5);
  e[8] = 'B';
  e[9] = 'I';
  e[10] = 'N';
  e[11] = 0x20;         // archive
  wr16(e + 16, kDate);  // created (time 0 = 00:00:00)
  wr16(e + 18, kDate);  // accessed
  wr16(e + 20, (uint16_t)(first >> 16));
  wr16(e + 24, kDate);  // written
  wr16(e + 26, (uint16_t)first);
  v->sectors = shl(want, l);
  wr32(e + 28, shl(v->sectors, 9));
  TRY(store(v, v->dir_lba));
  TRY(fsinfo(v, -(int32_t)want, last + 1 > v->max_cluster ? 2 : last + 1));

  uint32_t n = 0;
  for (j = 0; j < 5; j++) n = n * 10u + (uint8_t)(v->digits[j] - '0');
  v->file_number = n;
  v->clusters = want;
  v->first_lba = cluster_lba(v, first);
  v->state = 2;
  return SD_FAT32_OK;
}

int8_t sd_fat32_close(sd_fat32_t *v, uint8_t *buf512, uint32_t bytes) {
  if (v->state != 2) return SD_FAT32_E_STATE;
  begin_call(v, buf512);
  const uint8_t s = (uint8_t)(v->spc_log2 + 9);
  uint32_t used = shr(bytes, s);
  if (shl(used, s) != bytes) used++;  // a partly used last cluster
  if (used > v->clusters) return SD_FAT32_E_STATE;
  TRY(load(v, v->dir_lba));
  uint8_t *e = buf512 + v->dir_slot * 32u;
  wr32(e + 28, bytes);
  if (!used) {
    wr16(e + 20, 0);
    wr16(e + 26, 0);
  }
  TRY(store(v, v->dir_lba));
  if (used < v->clusters) {
    uint32_t first = v->first_cluster, keep = first + used;  // first cluster freed
    uint32_t eoc = used ? keep - 1 : 0;                      // 0: none, all freed
    TRY(fat_set(v, used ? eoc : first, first + v->clusters - 1, eoc));
    TRY(fsinfo(v, (int32_t)(v->clusters - used), keep));
  }
  v->state = 1;
  return SD_FAT32_OK;
}
