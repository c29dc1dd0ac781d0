// sd_fat32: the smallest FAT32 file system a logger needs. It finds the next
// free name LOGnnnnn.BIN in the root directory, preallocates ONE contiguous cluster run for
// it and returns its first sector and length; the caller then streams raw sector writes
// there (SD CMD25) without touching the FAT. At the end sd_fat32_close() sets the size and
// frees the clusters beyond it. No other file operation exists.
//
// Layout facts are from Microsoft's "FAT32 File System Specification" (fatgen103, 2000):
// BPB offsets (section 3), FAT type = FAT32 iff BPB_FATSz16 == 0 and BPB_RootEntCnt == 0
// (as dosfstools and the Linux driver decide; mkfs.vfat -F 32 makes small FAT32 volumes
// below the spec's 65525-cluster threshold), FAT32 entries are 28 bits with the top 4
// reserved (kept), end of chain >= 0x0FFFFFF8, FSInfo (section 5) signatures 0x41615252 /
// 0x61417272, free count and next-free hint (0xFFFFFFFF = unknown), directory entries
// (section 6): 0x00 = end, 0xE5 = deleted, attribute 0x0F = long-name part.
//
// Block device: two callbacks on 512-byte sectors, and ONE 512-byte buffer lent by the
// caller for each call (the firmware's log block buffer, idle outside a run).
//
// Power-cut safety (every step leaves a volume fsck.fat calls clean, or at worst reports
// lost clusters / a stale FSInfo free count / FAT copies that differ in the one sector
// being written):
//   create: FAT chain into every FAT copy first, then the directory entry with the FULL
//           preallocated size (so the file exists and covers every sector the caller will
//           write), then the FSInfo free count and hint. A cut before close = a complete
//           file of the preallocated size whose tail holds stale data (the log reader
//           recognises it: run number in every block, docs/log-format.md).
//   close:  directory entry (size, and cluster 0 for an empty file) first, then the FAT
//           (end of chain at the last used cluster, the rest freed), then FSInfo.
// Timestamps: no RTC, every file gets 2020-01-01 00:00:00 (created, written, accessed).
// The root directory is never extended: when it has no free entry, create fails with
// SD_FAT32_E_DIR_FULL (a 32 KiB-cluster card holds 1024 entries in its first cluster).
// C++11, no heap, no string constants (RAM on the AVR); 3.7 KB of AVR code (docs/firmware.md
// "SD backend").
#ifndef SD_FAT32_H
#define SD_FAT32_H
#include <stdint.h>

enum sd_fat32_status_t {
  SD_FAT32_OK = 0,
  SD_FAT32_E_READ = -1,            // the read callback failed
  SD_FAT32_E_WRITE = -2,           // the write callback failed
  SD_FAT32_E_NO_SIGNATURE = -3,    // sector 0 (or the partition's boot sector) lacks 0x55AA
  SD_FAT32_E_NO_PARTITION = -4,    // an MBR with no partition at all
  SD_FAT32_E_NOT_FAT32 = -5,       // NTFS or another file system (FAT12/16 and exFAT: below)
  SD_FAT32_E_GEOMETRY = -6,        // FAT32 boot sector with values not supported / not sane
  SD_FAT32_E_NAMES = -7,           // LOG99999.BIN exists: no next file number
  SD_FAT32_E_DIR_FULL = -8,        // no free entry in the root directory's clusters
  SD_FAT32_E_NO_SPACE = -9,        // no contiguous free run of the minimum size
  SD_FAT32_E_CHAIN = -10,          // the root directory's cluster chain is broken
  SD_FAT32_E_STATE = -11,          // not mounted / no file open / close beyond the file
  SD_FAT32_E_FAT16 = -12,          // a FAT12 or FAT16 volume (the SD formatter's choice <= 2 GB)
  SD_FAT32_E_EXFAT = -13,          // an exFAT volume (the SD formatter's choice >= 64 GB)
  SD_FAT32_E_SMALL_CLUSTERS = -14  // FAT32, clusters below SD_FAT32_MIN_CLUSTER_LOG2 (sd_fat32_suits)
};

// Smallest cluster the logger accepts: 2^4 sectors = 8 KiB. The 256 MiB preallocation's
// chain is written into every FAT copy at each run start and freed at each stop:
// 2^21 / cluster bytes FAT sectors per copy, so start and stop take twice as long with each
// halving of the cluster (rig, 500 us card busy per sector: 32 KiB 0.7 s start / 0.4 s
// stop, 16 KiB 1.2 / 0.7 s, 8 KiB 2.1 / 1.5 s, 4 KiB > 3 s; real cards are slower), and the
// root directory (one cluster, never extended) holds cluster bytes / 32 entries (4 KiB:
// 128 logs). The streaming write itself does not depend on the cluster size.
#define SD_FAT32_MIN_CLUSTER_LOG2 4

// true on success; buf512 is the caller's lent buffer.
typedef bool (*sd_fat32_read_fn)(void *ctx, uint32_t lba, uint8_t *buf512);
typedef bool (*sd_fat32_write_fn)(void *ctx, uint32_t lba, const uint8_t *buf512);

struct sd_fat32_t {
  sd_fat32_read_fn read;
  sd_fat32_write_fn write;
  void *ctx;
  uint8_t *buf;           // lent buffer of the current call
  uint32_t buf_lba;       // sector now in buf (0xFFFFFFFF: none)
  uint32_t fat_lba;       // first sector of FAT copy 0
  uint32_t fat_sectors;   // sectors per FAT copy
  uint32_t data_lba;      // first sector of cluster 2
  uint32_t max_cluster;   // highest usable cluster number
  uint32_t root_cluster;  // first cluster of the root directory
  uint32_t fsinfo_lba;    // FSInfo sector, 0 = none
  uint8_t n_fats;
  uint8_t spc_log2;   // log2(sectors per cluster)
  uint8_t state;      // 0 unmounted, 1 mounted, 2 file open
  uint8_t dir_slot;   // entry index (0..15) of the open file in dir_lba
  uint8_t digits[5];  // nnnnn of the file (ASCII); during create: the highest seen
  uint32_t dir_lba;   // sector holding the open file's directory entry
  // the open file (valid after sd_fat32_create until sd_fat32_close)
  uint32_t file_number;  // nnnnn of LOGnnnnn.BIN (1..99999)
  uint32_t first_cluster;
  uint32_t clusters;   // preallocated clusters
  uint32_t first_lba;  // first data sector of the file (absolute on the device)
  uint32_t sectors;    // preallocated sectors (the directory entry says sectors * 512)
};

// Reads sector 0: an MBR (first partition of type 0x0B/0x0C, else the first partition
// at all, so its boot sector tells what it holds) or a boot sector (superfloppy),
// validates the volume. SD_FAT32_OK or a negative sd_fat32_status_t: FAT12/16 and exFAT
// have their own codes (what the user must change).
int8_t sd_fat32_mount(sd_fat32_t *v, sd_fat32_read_fn rd, sd_fat32_write_fn wr, void *ctx, uint8_t *buf512);
// Whether a mounted volume suits the logger: SD_FAT32_OK, or SD_FAT32_E_SMALL_CLUSTERS
// (the volume is usable, but start and stop are slow: SD_FAT32_MIN_CLUSTER_LOG2).
int8_t sd_fat32_suits(const sd_fat32_t *v);
// Creates LOG<highest + 1>.BIN with want_sectors (rounded down to whole clusters, at most
// 4 GiB - 512 B) preallocated in one contiguous run, halving the size while the volume
// has no such run, down to min_sectors. The search runs from FSInfo's next-free hint to the
// end of the FAT, then (no run of the full size found) over the whole FAT once more.
// On success v->file_number, first_lba and sectors describe the file.
int8_t sd_fat32_create(sd_fat32_t *v, uint8_t *buf512, uint32_t want_sectors, uint32_t min_sectors);
// Sets the file's size to `bytes` (<= sectors * 512) and frees the clusters beyond it;
// 0 bytes keeps an empty file (first cluster 0). After an error the file stays open and
// close may be retried (every step is idempotent).
int8_t sd_fat32_close(sd_fat32_t *v, uint8_t *buf512, uint32_t bytes);
#endif
