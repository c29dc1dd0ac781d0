// sd_fat32: the logger's FAT32 allocator on real images made by dosfstools (mkfs.vfat) and
// populated with mtools; every result is judged by the independent tools: fsck.fat -n must
// find the volume clean, mcopy must read the log back byte for byte, other files must be
// untouched. Skips (with the reason) when dosfstools/mtools are missing (.ci/setup.sh
// installs them).
#include <gtest/gtest.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include <algorithm>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>
#include "sd_fat32.h"

namespace {

std::string g_dir;  // scratch directory of this test program

std::string sh(const std::string &cmd, int *rc = nullptr) {
  std::string out;
  FILE *p = popen((cmd + " 2>&1").c_str(), "r");
  if (!p) {
    if (rc) *rc = -1;
    return out;
  }
  char buf[512];
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  int st = pclose(p);
  if (rc) *rc = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return out;
}

bool have_tools() {
  int rc;
  sh("command -v mkfs.vfat && command -v fsck.fat && command -v mcopy && command -v mdel", &rc);
  return rc == 0;
}
#define NEED_TOOLS() \
  if (!have_tools()) GTEST_SKIP() << "needs dosfstools (mkfs.vfat, fsck.fat) and mtools (mcopy, mdel)"

std::string path(const std::string &name) { return g_dir + "/" + name; }

std::vector<uint8_t> pattern(size_t n, uint32_t seed) {
  std::vector<uint8_t> v(n);
  std::mt19937 rng(seed);
  for (auto &b : v) b = (uint8_t)rng();
  return v;
}

void write_file(const std::string &p, const std::vector<uint8_t> &v) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write((const char *)v.data(), (std::streamsize)v.size());
}

std::vector<uint8_t> read_file(const std::string &p) {
  std::ifstream f(p, std::ios::binary);
  return std::vector<uint8_t>((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

// An image file seen through the sd_fat32 callbacks (pread/pwrite: the images are sparse
// and up to 2 GiB, because mtools needs >= 65525 clusters to treat a volume as FAT32), with
// failure injection and an undo journal. part_lba: where the FAT volume starts (MBR).
struct Disk {
  std::string file;
  int fd = -1;
  uint64_t size = 0;
  uint32_t part_lba = 0;
  long calls = 0, fail_at = -1, reads = 0, writes = 0;
  int failed = 0;  // 1 read, 2 write: the kind of the injected failure
  bool journal_on = false;
  std::vector<std::pair<uint32_t, std::vector<uint8_t>>> journal;

  std::string mt() const {  // mtools image spec
    return "-i '" + file + (part_lba ? "@@" + std::to_string(part_lba * 512ull) : "") + "'";
  }
  void open_file() {
    if (fd >= 0) ::close(fd);
    fd = ::open(file.c_str(), O_RDWR);
    EXPECT_GE(fd, 0) << file;
    struct stat st;
    fstat(fd, &st);
    size = (uint64_t)st.st_size;
  }
  bool get(uint64_t off, void *p, size_t n) const { return pread(fd, p, n, (off_t)off) == (ssize_t)n; }
  bool put(uint64_t off, const void *p, size_t n) const { return pwrite(fd, p, n, (off_t)off) == (ssize_t)n; }
  std::vector<uint8_t> sector(uint32_t lba) const {
    std::vector<uint8_t> b(512);
    get((uint64_t)lba * 512, b.data(), 512);
    return b;
  }
  void revert() {  // undo every write since the journal was started
    for (size_t i = journal.size(); i-- > 0;)
      put((uint64_t)journal[i].first * 512, journal[i].second.data(), 512);
    journal.clear();
    calls = reads = writes = failed = 0;
  }
  ~Disk() {
    if (fd >= 0) ::close(fd);
  }
  Disk() = default;
  Disk(const Disk &) = delete;
  Disk &operator=(const Disk &) = delete;
};

// One device call of `kind` (1 read, 2 write): counts it, injects the failure at call
// fail_at, refuses sectors beyond the image.
static bool dev_admit(Disk *d, uint32_t lba, int kind) {
  (kind == 1 ? d->reads : d->writes)++;
  if (d->calls++ == d->fail_at) {
    d->failed = kind;
    return false;
  }
  return (uint64_t)lba * 512 + 512 <= d->size;
}

bool dev_read(void *ctx, uint32_t lba, uint8_t *buf) {
  Disk *d = static_cast<Disk *>(ctx);
  return dev_admit(d, lba, 1) && d->get((uint64_t)lba * 512, buf, 512);
}

bool dev_write(void *ctx, uint32_t lba, const uint8_t *buf) {
  Disk *d = static_cast<Disk *>(ctx);
  if (!dev_admit(d, lba, 2)) return false;
  if (d->journal_on) d->journal.emplace_back(lba, d->sector(lba));
  return d->put((uint64_t)lba * 512, buf, 512);
}

// mkfs.vfat -F <fat> -s <spc> on a fresh sparse image of `mib` MiB; with part_mib > 0 the
// volume goes into partition 1 of an MBR (type 0x0C, LBA) starting at that offset.
void make_disk(Disk &d, const std::string &name, unsigned mib, unsigned spc, int fat = 32,
               unsigned part_mib = 0, const std::string &extra = "") {
  d.file = path(name + ".img");
  unlink(d.file.c_str());
  d.part_lba = part_mib * 2048u;
  uint32_t sectors = mib * 2048u - d.part_lba;
  std::string cmd = "truncate -s " + std::to_string(mib) + "M '" + d.file + "' && mkfs.vfat -F " +
                    std::to_string(fat) + " -s " + std::to_string(spc) + " " + extra + " ";
  if (d.part_lba)
    cmd += "--offset " + std::to_string(d.part_lba) + " -h " + std::to_string(d.part_lba) + " '" + d.file +
           "' " + std::to_string(sectors / 2);
  else
    cmd += "'" + d.file + "'";
  int rc;
  std::string out = sh(cmd, &rc);
  ASSERT_EQ(rc, 0) << out;
  d.open_file();
  if (d.part_lba) {  // MBR: one partition entry, type 0x0C (FAT32 LBA), signature 0x55AA
    std::vector<uint8_t> mbr(512, 0);
    uint8_t *e = &mbr[446];
    e[4] = 0x0C;
    for (int i = 0; i < 4; i++) {
      e[8 + i] = (uint8_t)(d.part_lba >> (8 * i));
      e[12 + i] = (uint8_t)(sectors >> (8 * i));
    }
    mbr[510] = 0x55;
    mbr[511] = 0xAA;
    d.put(0, mbr.data(), 512);
  }
}

void raw_disk(Disk &d, const std::string &name, const std::vector<uint8_t> &bytes) {
  d.file = path(name + ".img");
  write_file(d.file, bytes);
  d.open_file();
}

void mcopy_in(Disk &d, const std::string &name, const std::vector<uint8_t> &data) {
  std::string local = path("in.bin");
  write_file(local, data);
  int rc;
  std::string out = sh("mcopy -o " + d.mt() + " '" + local + "' '::/" + name + "'", &rc);
  ASSERT_EQ(rc, 0) << out;
}

void mdel(Disk &d, const std::string &name) {
  int rc;
  std::string out = sh("mdel " + d.mt() + " '::/" + name + "'", &rc);
  ASSERT_EQ(rc, 0) << out;
}

// false when the file is missing
bool mcopy_out(const Disk &d, const std::string &name, std::vector<uint8_t> *data) {
  std::string local = path("out.bin");
  unlink(local.c_str());
  int rc;
  sh("mcopy -n " + d.mt() + " '::/" + name + "' '" + local + "'", &rc);
  if (rc != 0) return false;
  *data = read_file(local);
  return true;
}

// mkfs.vfat -F 32 below 65525 clusters makes fsck.fat warn (dosfstools accepts the volume)
bool benign(const std::string &line) {
  return line.rfind("Warning: Filesystem is FAT32 according", 0) == 0 ||
         line.rfind("  but has only ", 0) == 0 || line.rfind("  This may lead to problems", 0) == 0;
}

// fsck.fat -n on the volume (copied out of its partition when there is one). *clean =
// exit status 0 and nothing reported between the banner and the summary line.
std::string fsck(const Disk &d, bool *clean, long *used_clusters = nullptr) {
  std::string f = d.file;
  if (d.part_lba) {
    f = path("part.img");
    sh("dd if='" + d.file + "' of='" + f + "' bs=1M skip=" + std::to_string(d.part_lba / 2048) +
       " conv=sparse status=none");
  }
  int rc;
  std::string out = sh("fsck.fat -n '" + f + "'", &rc);
  std::istringstream in(out);
  std::string line;
  bool other = false;
  while (std::getline(in, line)) {
    if (line.rfind("fsck.fat ", 0) == 0 || benign(line)) continue;
    size_t k = line.find(" files, ");
    if (k != std::string::npos) {
      if (used_clusters) *used_clusters = strtol(line.c_str() + k + 8, nullptr, 10);
      continue;
    }
    other = true;
  }
  *clean = rc == 0 && !other;
  return out;
}

#define EXPECT_CLEAN(d)                  \
  do {                                   \
    bool clean_;                         \
    std::string o_ = fsck((d), &clean_); \
    EXPECT_TRUE(clean_) << o_;           \
  } while (0)

long used_clusters(const Disk &d) {
  bool clean;
  long used = -1;
  fsck(d, &clean, &used);
  return used;
}

// the firmware's part: raw sector writes into the preallocated file (CMD25 on the card)
std::vector<uint8_t> write_log(Disk &d, const sd_fat32_t &v, uint32_t sectors, uint32_t seed) {
  std::vector<uint8_t> data = pattern((size_t)sectors * 512, seed);
  EXPECT_LE(sectors, v.sectors);
  if (d.journal_on)
    for (uint32_t i = 0; i < sectors; i++) d.journal.emplace_back(v.first_lba + i, d.sector(v.first_lba + i));
  d.put((uint64_t)v.first_lba * 512, data.data(), data.size());
  return data;
}

std::string log_name(uint32_t n) {
  char s[16];
  snprintf(s, sizeof s, "LOG%05u.BIN", (unsigned)n);
  return s;
}

const uint32_t kMiB = 2048;  // sectors

struct Vol {
  sd_fat32_t v;
  uint8_t buf[512];
  Vol() { memset(&v, 0, sizeof v); }
  int8_t mount(Disk &d) { return sd_fat32_mount(&v, dev_read, dev_write, &d, buf); }
  int8_t create(uint32_t want, uint32_t min = kMiB) { return sd_fat32_create(&v, buf, want, min); }
  int8_t close(uint32_t bytes) { return sd_fat32_close(&v, buf, bytes); }
};

// one complete run: mount, create, write `blocks`, close with `bytes`, then check
void one_run(Disk &d, uint32_t want, uint32_t blocks, uint32_t bytes, uint32_t expect_number, uint32_t seed) {
  Vol f;
  ASSERT_EQ(f.mount(d), SD_FAT32_OK);
  ASSERT_EQ(f.create(want), SD_FAT32_OK);
  EXPECT_EQ(f.v.file_number, expect_number);
  std::vector<uint8_t> data = write_log(d, f.v, blocks, seed);
  ASSERT_EQ(f.close(bytes), SD_FAT32_OK);
  EXPECT_CLEAN(d);
  std::vector<uint8_t> back;
  ASSERT_TRUE(mcopy_out(d, log_name(expect_number), &back));
  data.resize(bytes);
  EXPECT_TRUE(back == data) << "read back " << back.size() << " bytes, expected " << bytes;
}

}  // namespace

TEST(Fat32, FreshVolumesAllClusterSizes) {
  NEED_TOOLS();
  const unsigned spcs[] = {1, 8, 64}, mibs[] = {40, 300, 2100};  // >= 65525 clusters each
  for (int k = 0; k < 3; k++) {
    unsigned spc = spcs[k];
    SCOPED_TRACE("sectors per cluster " + std::to_string(spc));
    Disk d;
    make_disk(d, "fresh" + std::to_string(spc), mibs[k], spc);
    long used0 = used_clusters(d);
    Vol f;
    ASSERT_EQ(f.mount(d), SD_FAT32_OK);
    // the allocator works at every size; the logger refuses clusters below 8 KiB
    EXPECT_EQ(sd_fat32_suits(&f.v),
              spc < (1u << SD_FAT32_MIN_CLUSTER_LOG2) ? SD_FAT32_E_SMALL_CLUSTERS : SD_FAT32_OK);
    ASSERT_EQ(f.create(8 * kMiB), SD_FAT32_OK);
    EXPECT_EQ(f.v.file_number, 1u);
    EXPECT_EQ(f.v.sectors, 8 * kMiB);
    EXPECT_EQ(f.v.first_lba, f.v.data_lba + ((f.v.first_cluster - 2) << f.v.spc_log2));
    // power-cut view: the directory already holds the full preallocated size
    std::vector<uint8_t> back;
    ASSERT_TRUE(mcopy_out(d, "LOG00001.BIN", &back));
    EXPECT_EQ(back.size(), 8u << 20);
    EXPECT_CLEAN(d);
    std::vector<uint8_t> data = write_log(d, f.v, 300, spc);
    const uint32_t bytes = 300 * 512 - 100;  // a partial last cluster
    ASSERT_EQ(f.close(bytes), SD_FAT32_OK);
    EXPECT_CLEAN(d);
    uint32_t cluster_bytes = 512u * spc;
    EXPECT_EQ(used_clusters(d) - used0, (long)((bytes + cluster_bytes - 1) / cluster_bytes));  // rest freed
    ASSERT_TRUE(mcopy_out(d, "LOG00001.BIN", &back));
    data.resize(bytes);
    EXPECT_TRUE(back == data);
    EXPECT_EQ(f.close(bytes), SD_FAT32_E_STATE);  // already closed
    one_run(d, 8 * kMiB, 20, 20 * 512, 2, 100 + spc);
  }
}

TEST(Fat32, SequenceNumberingSkipsForeignEntries) {
  NEED_TOOLS();
  // volume label "LOG00020BIN" (attribute 0x08) must not count; nor a deleted LOG00030
  Disk d;
  make_disk(d, "seq", 40, 1, 32, 0, "-n LOG00020BIN");
  std::vector<uint8_t> a = pattern(5000, 1), b = pattern(70000, 2), c = pattern(123, 3), l = pattern(999, 4);
  mcopy_in(d, "LOG00001.BIN", a);
  mcopy_in(d, "LOG00007.BIN", b);
  mcopy_in(d, "log00012.bin", c);  // lower case: its 8.3 entry is LOG00012.BIN
  mcopy_in(d, "A long file name with spaces.txt", l);
  mcopy_in(d, "LOG00030.BIN", a);
  mdel(d, "LOG00030.BIN");
  mcopy_in(d, "LOG0004X.BIN", a);  // not a number
  one_run(d, 2 * kMiB, 40, 40 * 512, 13, 11);
  one_run(d, 2 * kMiB, 41, 41 * 512, 14, 12);
  std::vector<uint8_t> back;
  ASSERT_TRUE(mcopy_out(d, "LOG00001.BIN", &back));
  EXPECT_TRUE(back == a);
  ASSERT_TRUE(mcopy_out(d, "LOG00007.BIN", &back));
  EXPECT_TRUE(back == b);
  ASSERT_TRUE(mcopy_out(d, "log00012.bin", &back));
  EXPECT_TRUE(back == c);
  ASSERT_TRUE(mcopy_out(d, "A long file name with spaces.txt", &back));
  EXPECT_TRUE(back == l);
  EXPECT_FALSE(mcopy_out(d, "LOG00030.BIN", &back));
}

TEST(Fat32, ExhaustedNumbersAndStateErrors) {
  NEED_TOOLS();
  Disk d;
  make_disk(d, "names", 40, 1);
  Vol f;
  EXPECT_EQ(f.close(0), SD_FAT32_E_STATE);
  EXPECT_EQ(f.create(kMiB), SD_FAT32_E_STATE);  // not mounted
  mcopy_in(d, "LOG99999.BIN", pattern(10, 5));
  ASSERT_EQ(f.mount(d), SD_FAT32_OK);
  EXPECT_EQ(f.create(kMiB), SD_FAT32_E_NAMES);
  EXPECT_EQ(f.close(0), SD_FAT32_E_STATE);
  EXPECT_EQ(d.writes, 0);
  mdel(d, "LOG99999.BIN");
  mcopy_in(d, "LOG99998.BIN", pattern(10, 5));
  ASSERT_EQ(f.mount(d), SD_FAT32_OK);
  ASSERT_EQ(f.create(kMiB), SD_FAT32_OK);
  EXPECT_EQ(f.v.file_number, 99999u);
  EXPECT_EQ(f.close(f.v.sectors * 512 + 1), SD_FAT32_E_STATE);  // beyond the file
  EXPECT_EQ(f.close(512), SD_FAT32_OK);
  EXPECT_CLEAN(d);
}

// fill the volume completely with one more file
void fill_up(Disk &d, std::vector<uint8_t> *filler) {
  Vol f;
  ASSERT_EQ(f.mount(d), SD_FAT32_OK);
  long used = used_clusters(d);
  uint64_t cluster_bytes = 512u << f.v.spc_log2;
  *filler = pattern((size_t)(((uint64_t)f.v.max_cluster - 1 - (uint64_t)used) * cluster_bytes), 99);
  mcopy_in(d, "FILLER.DAT", *filler);
}

// free space cut into holes by deleting files that mtools laid out one after another
TEST(Fat32, FragmentedFreeSpaceFindsARunAndHalves) {
  NEED_TOOLS();
  Disk d;
  make_disk(d, "frag", 40, 1);
  std::vector<std::vector<uint8_t>> files;
  for (int i = 0; i < 10; i++) {
    files.push_back(pattern(3u << 20, 100 + i));
    mcopy_in(d, "F" + std::to_string(i) + ".DAT", files.back());
  }
  std::vector<uint8_t> filler;
  fill_up(d, &filler);
  for (int i : {1, 3, 6, 7}) mdel(d, "F" + std::to_string(i) + ".DAT");  // holes 3, 3, 6 MiB
  EXPECT_CLEAN(d);

  Vol f;  // 6 MiB exists once (F6 + F7), wherever the hint points
  ASSERT_EQ(f.mount(d), SD_FAT32_OK);
  ASSERT_EQ(f.create(6 * kMiB), SD_FAT32_OK);
  EXPECT_EQ(f.v.sectors, 6 * kMiB);
  write_log(d, f.v, 6 * kMiB, 7);
  ASSERT_EQ(f.close(6u << 20), SD_FAT32_OK);
  EXPECT_CLEAN(d);
  // now only 3 MiB holes are left: 8 -> 4 -> 2 MiB
  ASSERT_EQ(f.mount(d), SD_FAT32_OK);
  ASSERT_EQ(f.create(8 * kMiB), SD_FAT32_OK);
  EXPECT_EQ(f.v.sectors, 2 * kMiB);
  EXPECT_EQ(f.v.file_number, 2u);
  std::vector<uint8_t> data = write_log(d, f.v, 2 * kMiB, 8);
  ASSERT_EQ(f.close(2u << 20), SD_FAT32_OK);
  EXPECT_CLEAN(d);
  std::vector<uint8_t> back;
  ASSERT_TRUE(mcopy_out(d, "LOG00002.BIN", &back));
  EXPECT_TRUE(back == data);
  for (int i : {0, 2, 4, 5, 8, 9}) {
    ASSERT_TRUE(mcopy_out(d, "F" + std::to_string(i) + ".DAT", &back));
    EXPECT_TRUE(back == files[i]) << i;
  }
  ASSERT_TRUE(mcopy_out(d, "FILLER.DAT", &back));
  EXPECT_TRUE(back == filler);
}

TEST(Fat32, CardTooFullIsAClearErrorAndWritesNothing) {
  NEED_TOOLS();
  Disk d;
  make_disk(d, "full", 40, 1);
  // 512 KiB files, every other one deleted: free space enough, no 1 MiB run
  for (int i = 0; i < 60; i++) mcopy_in(d, "S" + std::to_string(i) + ".DAT", pattern(512u << 10, i));
  std::vector<uint8_t> filler;
  fill_up(d, &filler);
  for (int i = 0; i < 60; i += 2) mdel(d, "S" + std::to_string(i) + ".DAT");
  Vol f;
  ASSERT_EQ(f.mount(d), SD_FAT32_OK);
  EXPECT_EQ(f.create(256 * kMiB), SD_FAT32_E_NO_SPACE);
  EXPECT_EQ(d.writes, 0);
  // with a smaller minimum the holes are used: 256 MiB halved down to 512 KiB
  ASSERT_EQ(f.create(256 * kMiB, kMiB / 2), SD_FAT32_OK);
  EXPECT_EQ(f.v.sectors, kMiB / 2);
  ASSERT_EQ(f.close(1000), SD_FAT32_OK);
  EXPECT_CLEAN(d);
}

TEST(Fat32, RootDirectoryFullAndMultiClusterRoot) {
  NEED_TOOLS();
  Disk d;
  make_disk(d, "root", 40, 1);  // 512-byte clusters: the root cluster holds 16 entries
  for (int i = 0; i < 16; i++) mcopy_in(d, "A" + std::to_string(i) + ".TXT", pattern(10, i));
  Vol f;
  ASSERT_EQ(f.mount(d), SD_FAT32_OK);
  EXPECT_EQ(f.create(kMiB), SD_FAT32_E_DIR_FULL);
  EXPECT_EQ(d.writes, 0);
  // mtools grows the root to a second cluster; the scan follows the chain
  mcopy_in(d, "LOG00004.BIN", pattern(10, 44));
  mcopy_in(d, "B.TXT", pattern(10, 45));
  one_run(d, 2 * kMiB, 10, 10 * 512, 5, 46);
  mdel(d, "A3.TXT");  // a deleted slot in the first cluster is reused
  one_run(d, 2 * kMiB, 10, 10 * 512, 6, 47);
}

TEST(Fat32, MbrPartitionedCard) {
  NEED_TOOLS();
  Disk d;
  make_disk(d, "mbr", 48, 1, 32, 1);
  mcopy_in(d, "LOG00002.BIN", pattern(777, 3));
  one_run(d, 4 * kMiB, 500, 500 * 512, 3, 21);
  one_run(d, 4 * kMiB, 8192, 8192 * 512, 4, 22);  // exactly full
  std::vector<uint8_t> back;
  ASSERT_TRUE(mcopy_out(d, "LOG00002.BIN", &back));
  EXPECT_TRUE(back == pattern(777, 3));
}

TEST(Fat32, PowerCutBeforeCloseLeavesACleanFullSizeFile) {
  NEED_TOOLS();
  Disk d;
  make_disk(d, "cut", 40, 1);
  Vol f;
  ASSERT_EQ(f.mount(d), SD_FAT32_OK);
  ASSERT_EQ(f.create(4 * kMiB), SD_FAT32_OK);
  std::vector<uint8_t> data = write_log(d, f.v, 77, 31);
  EXPECT_CLEAN(d);  // power cut: no close
  std::vector<uint8_t> back;
  ASSERT_TRUE(mcopy_out(d, "LOG00001.BIN", &back));
  ASSERT_EQ(back.size(), 4u << 20);
  EXPECT_TRUE(std::equal(data.begin(), data.end(), back.begin()));
  one_run(d, 4 * kMiB, 3, 3 * 512, 2, 32);  // next boot: a new file after it
}

TEST(Fat32, ZeroLengthCloseKeepsAnEmptyFile) {
  NEED_TOOLS();
  Disk d;
  make_disk(d, "zero", 40, 1);
  long used0 = used_clusters(d);
  Vol f;
  ASSERT_EQ(f.mount(d), SD_FAT32_OK);
  ASSERT_EQ(f.create(4 * kMiB), SD_FAT32_OK);
  ASSERT_EQ(f.close(0), SD_FAT32_OK);
  EXPECT_CLEAN(d);
  EXPECT_EQ(used_clusters(d), used0);
  std::vector<uint8_t> back;
  ASSERT_TRUE(mcopy_out(d, "LOG00001.BIN", &back));
  EXPECT_EQ(back.size(), 0u);
  one_run(d, 4 * kMiB, 5, 5 * 512, 2, 33);
}

TEST(Fat32, NotFat32AndDamagedSectorZero) {
  NEED_TOOLS();
  Vol f;
  Disk d16, d12;
  make_disk(d16, "fat16", 40, 4, 16);
  EXPECT_EQ(f.mount(d16), SD_FAT32_E_FAT16);
  make_disk(d12, "fat12", 4, 4, 12);
  EXPECT_EQ(f.mount(d12), SD_FAT32_E_FAT16);
  std::vector<uint8_t> fat16_boot = d16.sector(0);
  EXPECT_EQ(f.create(kMiB), SD_FAT32_E_STATE);

  std::vector<uint8_t> img(4u << 20, 0);
  {
    Disk d;
    raw_disk(d, "erased", img);
    EXPECT_EQ(f.mount(d), SD_FAT32_E_NO_SIGNATURE);  // erased card
  }
  img = pattern(4u << 20, 77);
  img[510] = 0x12;
  {
    Disk d;
    raw_disk(d, "garbage", img);
    EXPECT_EQ(f.mount(d), SD_FAT32_E_NO_SIGNATURE);  // garbage
  }
  img[0] = 0;
  img[510] = 0x55;
  img[511] = 0xAA;
  memset(&img[446], 0, 64);
  struct Case {
    int entry, type;
    uint32_t lba;
    int8_t expect;
  };
  const Case cases[] = {
      {0, 0x00, 0, SD_FAT32_E_NO_PARTITION},     // MBR without partitions
      {0, 0x07, 2048, SD_FAT32_E_NO_SIGNATURE},  // exFAT / NTFS partition holding junk
      {0, 0x06, 2048, SD_FAT32_E_NO_SIGNATURE},  // FAT16 partition holding junk
      {1, 0x0C, 8, SD_FAT32_E_NO_SIGNATURE},     // FAT32 entry -> junk without 0x55AA
      {1, 0x0B, 0x40000000, SD_FAT32_E_READ},    // FAT32 entry beyond the card
  };
  for (const Case &c : cases) {
    uint8_t *e = &img[446 + 16 * c.entry];
    e[4] = (uint8_t)c.type;
    for (int i = 0; i < 4; i++) e[8 + i] = (uint8_t)(c.lba >> (8 * i));
    img[8 * 512 + 510] = 0;
    Disk d;
    raw_disk(d, "mbrjunk", img);
    EXPECT_EQ(f.mount(d), c.expect) << "type " << c.type;
  }
  // exFAT superfloppy: jump, "EXFAT   ", zeroed BPB
  img.assign(1u << 20, 0);
  const uint8_t exfat[] = {0xEB, 0x76, 0x90, 'E', 'X', 'F', 'A', 'T', ' ', ' ', ' '};
  memcpy(&img[0], exfat, sizeof exfat);
  img[510] = 0x55;
  img[511] = 0xAA;
  {
    Disk d;
    raw_disk(d, "exfat", img);
    EXPECT_EQ(f.mount(d), SD_FAT32_E_EXFAT);
  }
  // what the SD formatter makes: an MBR whose first partition (not FAT32) holds the
  // volume; its boot sector says FAT16 / exFAT / NTFS
  const uint8_t ntfs[] = {0xEB, 0x52, 0x90, 'N', 'T', 'F', 'S', ' ', ' ', ' ', ' ', 0x00, 0x02, 8};
  struct Part {
    int type;
    const uint8_t *boot;
    size_t n;
    int8_t expect;
  };
  const Part parts[] = {{0x06, fat16_boot.data(), 512, SD_FAT32_E_FAT16},
                        {0x07, exfat, sizeof exfat, SD_FAT32_E_EXFAT},
                        {0x07, ntfs, sizeof ntfs, SD_FAT32_E_NOT_FAT32}};
  for (const Part &p : parts) {
    img.assign(2u << 20, 0);
    img[446 + 4] = (uint8_t)p.type;
    img[446 + 9] = 2048 >> 8;  // LBA 2048
    img[510] = img[2048 * 512 + 510] = 0x55;
    img[511] = img[2048 * 512 + 511] = 0xAA;
    memcpy(&img[2048 * 512], p.boot, p.n);
    Disk d;
    raw_disk(d, "mbrvol", img);
    EXPECT_EQ(f.mount(d), p.expect) << "type " << p.type;
  }

  // FAT32 boot sectors with insane fields
  Disk g;
  make_disk(g, "geom", 40, 1);
  std::vector<uint8_t> good = g.sector(0);
  ASSERT_EQ(f.mount(g), SD_FAT32_OK);
  struct Patch {
    int off, len, value;
    int8_t expect;
  };
  const Patch patches[] = {
      {13, 1, 3, SD_FAT32_E_GEOMETRY},          // sectors per cluster not 2^n
      {13, 1, 0, SD_FAT32_E_GEOMETRY},          // 0 sectors per cluster
      {44, 4, 0, SD_FAT32_E_GEOMETRY},          // root cluster 0
      {44, 4, 0x7FFFFFF, SD_FAT32_E_GEOMETRY},  // root cluster beyond the volume
      {16, 1, 0, SD_FAT32_E_GEOMETRY},          // no FAT
      {42, 2, 1, SD_FAT32_E_GEOMETRY},          // FSVer 0.1
      {22, 2, 100, SD_FAT32_E_FAT16},           // BPB_FATSz16 set: FAT12/16
      {17, 2, 512, SD_FAT32_E_FAT16},           // fixed root directory: FAT12/16
      {36, 4, 0, SD_FAT32_E_NOT_FAT32},         // no FAT32 size
      {32, 4, 100, SD_FAT32_E_GEOMETRY},        // total sectors inside the FATs
  };
  for (const Patch &p : patches) {
    std::vector<uint8_t> b = good;
    for (int i = 0; i < p.len; i++) b[p.off + i] = (uint8_t)(p.value >> (8 * i));
    g.put(0, b.data(), 512);
    EXPECT_EQ(f.mount(g), p.expect) << "offset " << p.off;
  }
  std::vector<uint8_t> b = good;
  memset(&b[32], 0xFF, 4);  // total sectors beyond the card: the FAT size bounds the clusters
  g.put(0, b.data(), 512);
  EXPECT_EQ(f.mount(g), SD_FAT32_OK);
  EXPECT_LE(f.v.max_cluster + 1, f.v.fat_sectors * 128);
  b = good;
  b[12] = 4;  // 1024 bytes per sector: not taken as a boot sector, then no FAT32 partition
  g.put(0, b.data(), 512);
  EXPECT_LT(f.mount(g), 0);
  g.put(0, good.data(), 512);
  EXPECT_EQ(f.mount(g), SD_FAT32_OK);
}

// A broken root chain (into a reserved cluster, or a loop) is reported, not followed.
TEST(Fat32, BrokenRootChain) {
  NEED_TOOLS();
  Disk d;
  make_disk(d, "chain", 40, 1);
  for (int i = 0; i < 16; i++) mcopy_in(d, "A" + std::to_string(i) + ".TXT", pattern(10, i));
  Vol f;
  ASSERT_EQ(f.mount(d), SD_FAT32_OK);
  uint32_t root = f.v.root_cluster;
  uint64_t off = (uint64_t)f.v.fat_lba * 512 + root * 4;
  const uint32_t bad[] = {1, root, f.v.max_cluster + 1};
  for (uint32_t x : bad) {
    d.put(off, &x, 4);  // little-endian host
    EXPECT_EQ(f.create(kMiB), SD_FAT32_E_CHAIN) << x;
  }
}

// Every read and write of a complete run fails once, in turn: the call returns the code of
// that kind, nothing crashes, and what reached the image is at worst what a power cut
// leaves (fsck.fat: lost clusters, a stale free count, FAT copies differing, size/chain).
TEST(Fat32, EveryCallbackFailureIsReported) {
  NEED_TOOLS();
  Disk d;
  make_disk(d, "fail", 40, 1);
  mcopy_in(d, "LOG00003.BIN", pattern(5000, 1));
  mcopy_in(d, "A long file name.txt", pattern(100, 2));
  mdel(d, "LOG00003.BIN");
  mcopy_in(d, "LOG00004.BIN", pattern(5000, 1));
  d.journal_on = true;
  int failures = 0, write_failures = 0;
  for (long i = 0;; i++) {
    d.revert();
    d.fail_at = i;
    Vol f;
    int8_t rc = f.mount(d);
    if (rc == SD_FAT32_OK) rc = f.create(kMiB, kMiB / 2);
    if (rc == SD_FAT32_OK) {
      write_log(d, f.v, 20, 9);
      rc = f.close(20 * 512);
    }
    if (!d.failed) {
      EXPECT_EQ(rc, SD_FAT32_OK);
      EXPECT_GT(i, 10);
      break;
    }
    failures++;
    EXPECT_EQ(rc, d.failed == 1 ? SD_FAT32_E_READ : SD_FAT32_E_WRITE) << "call " << i;
    if (d.failed == 2) write_failures++;
    bool clean;
    std::string o = fsck(d, &clean);
    if (clean) continue;
    std::istringstream in(o);
    std::string line;
    while (std::getline(in, line)) {
      static const char *const allowed[] = {"fsck.fat ",
                                            " files, ",
                                            "Free cluster summary",
                                            "Auto-correcting",
                                            "FATs differ",
                                            "Using first FAT",
                                            "unused clusters",
                                            "Leaving filesystem unchanged",
                                            "runcat",
                                            "cluster chain length",
                                            "Reclaimed",
                                            "/LOG0000"};
      bool ok = line.empty() || benign(line);
      for (const char *a : allowed) ok = ok || line.find(a) != std::string::npos;
      EXPECT_TRUE(ok) << "call " << i << ": " << line << "\n" << o;
    }
  }
  d.journal_on = false;
  d.revert();
  EXPECT_CLEAN(d);
  EXPECT_GT(write_failures, 5);
  EXPECT_GT(failures, 10);
}

int main(int argc, char **argv) {
  ::testing::InitGoogleTest(&argc, argv);
  char tmpl[] = "/tmp/test_fat32.XXXXXX";
  if (!mkdtemp(tmpl)) return 2;
  g_dir = tmpl;
  setenv("MTOOLS_SKIP_CHECK", "1", 1);
  int rc = RUN_ALL_TESTS();
  sh("rm -rf '" + g_dir + "'");
  return rc;
}
