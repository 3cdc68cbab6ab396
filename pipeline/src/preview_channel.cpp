// The live preview's shared-memory channel (preview_channel.h).

#include "omnicap/pipeline/preview_channel.h"

#include <dirent.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <fstream>
#include <limits>
#include <optional>
#include <sstream>
#include <thread>

#include <fmt/format.h>

namespace omnicap::pipeline {
namespace {

// Header words.
enum : std::size_t {
  kMagic = 0,
  kVersion,
  kHeaderBytes,
  kSlotBytes,
  kSegmentBytes,
  kWidth,
  kHeight,
  kCameras,
  kWriterPid,
  kCreatedNs,
  kClosed,
  kLatest,       // counter * 2 + slot of the newest frame; 0 = none yet
  kWriterStart,  // the writer's start time: /proc/PID/stat's starttime (version 2)
  kThumbnailSizes = 16,
};
// Slot words, then the images.
enum : std::size_t {
  kSeq = 0,  // the seqlock: odd while the writer fills the slot
  kCounter,
  kSequence,
  kPresent,
  kSkewNs,
  kSkewExceeded,
  kMono,
  kCaptureNs,
  kReadyNs,
  kTimings,  // 4 doubles
  kCoverageCount = kTimings + 4,
  kCoverage,  // kMaxCoverage entries of kCoverageWords
};
constexpr std::size_t kMaxCoverage = 4;
constexpr std::size_t kCoverageWords = 3 + 4 * kMaxReportedRegions;
constexpr std::size_t kMaxCameras = 4096;
constexpr int kMaxSide = 16384;

std::size_t round_up(std::size_t n, std::size_t to) {
  return (n + to - 1) / to * to;
}
std::size_t words_of(std::size_t bytes) {
  return round_up(bytes, 8) / 8;
}

struct Geometry {
  cv::Size eye;
  std::vector<cv::Size> thumbnails;
  bool operator==(const Geometry&) const = default;

  [[nodiscard]] std::size_t header_bytes() const {
    return round_up(8 * (kThumbnailSizes + 2 * thumbnails.size()), 64);
  }
  [[nodiscard]] std::size_t meta_words() const {
    return kCoverage + kMaxCoverage * kCoverageWords + thumbnails.size();
  }
  [[nodiscard]] std::size_t eye_words() const {
    return words_of(static_cast<std::size_t>(eye.area()) * 3);
  }
  [[nodiscard]] std::size_t support_words() const {
    return words_of(static_cast<std::size_t>(eye.area()));
  }
  [[nodiscard]] std::size_t thumbnail_words(std::size_t i) const {
    return words_of(static_cast<std::size_t>(thumbnails[i].area()) * 3);
  }
  [[nodiscard]] std::size_t slot_bytes() const {
    std::size_t w = meta_words() + 2 * eye_words() + 2 * support_words();
    for (std::size_t i = 0; i < thumbnails.size(); ++i) w += thumbnail_words(i);
    return round_up(8 * w, 64);
  }
  [[nodiscard]] std::size_t segment_bytes() const { return header_bytes() + 2 * slot_bytes(); }
};

Geometry geometry_of(const PreviewFrame& f) {
  Geometry g;
  g.eye = f.left.size();
  for (const cv::Mat& t : f.thumbnails) g.thumbnails.push_back(t.empty() ? cv::Size() : t.size());
  return g;
}

// Every shared word goes through the atomic builtins (they take const pointers for loads).
std::uint64_t load(const std::uint64_t* w) {
  return __atomic_load_n(w, __ATOMIC_ACQUIRE);
}
void store(std::uint64_t* w, std::uint64_t v) {
  __atomic_store_n(w, v, __ATOMIC_RELEASE);
}
void store_bytes(std::uint64_t* dst, const void* src, std::size_t bytes) {
  const auto* s = static_cast<const unsigned char*>(src);
  const std::size_t full = bytes / 8;
  for (std::size_t i = 0; i < full; ++i) {
    std::uint64_t v = 0;
    std::memcpy(&v, s + 8 * i, 8);
    store(dst + i, v);
  }
  if (const std::size_t tail = bytes % 8; tail != 0) {
    std::uint64_t v = 0;
    std::memcpy(&v, s + 8 * full, tail);
    store(dst + full, v);
  }
}
void load_bytes(void* dst, const std::uint64_t* src, std::size_t bytes) {
  auto* d = static_cast<unsigned char*>(dst);
  const std::size_t full = bytes / 8;
  for (std::size_t i = 0; i < full; ++i) {
    const std::uint64_t v = load(src + i);
    std::memcpy(d + 8 * i, &v, 8);
  }
  if (const std::size_t tail = bytes % 8; tail != 0) {
    const std::uint64_t v = load(src + full);
    std::memcpy(d + 8 * full, &v, tail);
  }
}
std::uint64_t bits(double d) {
  return std::bit_cast<std::uint64_t>(d);
}
double from_bits(std::uint64_t w) {
  return std::bit_cast<double>(w);
}

std::int64_t steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

Result<std::string> checked_name(std::string name) {
  if (!name.empty() && name[0] != '/') name = "/" + name;
  const bool ok = name.size() >= 2 && name.size() <= 201 &&
                  std::all_of(name.begin() + 1, name.end(), [](char c) {
                    return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') ||
                           (c >= '0' && c <= '9') || c == '.' || c == '_' || c == '-';
                  });
  if (!ok) {
    return fail("preview channel",
                fmt::format("'{}' is not a shared-memory name: '/' and 1 to 200 of "
                            "[A-Za-z0-9._-]",
                            name.substr(0, 210)));
  }
  return name;
}

std::string where(const std::string& name) {
  return "preview channel " + name + " (/dev/shm" + name + ")";
}

/// A process's start time in clock ticks after boot (field 22 of /proc/PID/stat), if it exists.
std::optional<std::uint64_t> process_start_ticks(int pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string stat;
  if (!std::getline(in, stat)) return std::nullopt;
  // The command name (field 2) is in parentheses and may hold anything: count after the last ')'.
  const std::size_t close = stat.rfind(')');
  if (close == std::string::npos) return std::nullopt;
  std::istringstream fields(stat.substr(close + 1));
  std::string field;
  for (int i = 3; i <= 22; ++i) {
    if (!(fields >> field)) return std::nullopt;
  }
  try {
    return std::stoull(field);
  } catch (const std::exception&) {
    return std::nullopt;
  }
}

/// Whether process `pid` exists (in this pid namespace): kill(pid, 0) finds it or is refused it.
bool process_exists(int pid) {
  return pid > 0 && (::kill(pid, 0) == 0 || errno == EPERM);
}

/// The writer's shared lock on a new segment. A sweeper tries its exclusive lock for a moment
/// only (never waiting), so a few tries are enough; a short wait rather than blocking, so that a
/// sweeper stopped while it holds one cannot hang the render thread.
bool lock_shared(int fd) {
  for (int attempt = 0; attempt < 200; ++attempt) {
    if (::flock(fd, LOCK_SH | LOCK_NB) == 0) return true;
    if (errno != EWOULDBLOCK && errno != EINTR) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return false;
}

}  // namespace

std::string preview_channel_name(int port) {
  return fmt::format("/omnicap-preview-{}", port);
}

// ---- Writer -------------------------------------------------------------------------------------

struct PreviewChannelWriter::Segment {
  Geometry geometry;
  std::uint64_t* words = nullptr;
  std::size_t bytes = 0;
  dev_t dev = 0;  // which segment it is: the name may have been taken over since
  ino_t ino = 0;
  int fd = -1;  // kept open: it holds the shared lock that says the writer is alive
  ~Segment() {
    if (words != nullptr) ::munmap(words, bytes);
    if (fd >= 0) ::close(fd);  // lets go of the lock
  }
};

Result<std::unique_ptr<PreviewChannelWriter>> PreviewChannelWriter::create(std::string name) {
  auto checked = checked_name(std::move(name));
  if (!checked) return tl::unexpected(checked.error());
  return std::unique_ptr<PreviewChannelWriter>(new PreviewChannelWriter(std::move(*checked)));
}

PreviewChannelWriter::PreviewChannelWriter(std::string name) : name_(std::move(name)) {}

PreviewChannelWriter::~PreviewChannelWriter() {
  close_segment();
}

void PreviewChannelWriter::close_segment() {
  if (!segment_) return;
  store(segment_->words + kClosed, 1);
  // Unlinked only if the name is still ours (another writer may have replaced it).
  const int fd = ::shm_open(name_.c_str(), O_RDONLY | O_CLOEXEC, 0);
  if (fd >= 0) {
    struct stat st {};
    const bool ours =
        ::fstat(fd, &st) == 0 && st.st_dev == segment_->dev && st.st_ino == segment_->ino;
    ::close(fd);
    if (ours) ::shm_unlink(name_.c_str());
  }
  segment_.reset();
}

Result<void> PreviewChannelWriter::replace_segment(const PreviewFrame& frame) {
  close_segment();
  auto s = std::make_unique<Segment>();
  s->geometry = geometry_of(frame);
  const Geometry& g = s->geometry;
  if (g.eye.width <= 0 || g.eye.height <= 0 || g.eye.width > kMaxSide || g.eye.height > kMaxSide ||
      g.thumbnails.size() > kMaxCameras) {
    return fail(where(name_), fmt::format("a {}x{} frame with {} cameras cannot be published",
                                          g.eye.width, g.eye.height, g.thumbnails.size()));
  }
  s->bytes = g.segment_bytes();
  // A segment left by a daemon that was killed: replaced (its readers notice the new one).
  ::shm_unlink(name_.c_str());
  const int fd = ::shm_open(name_.c_str(), O_CREAT | O_EXCL | O_RDWR | O_CLOEXEC, 0644);
  if (fd < 0) return fail(where(name_), fmt::format("shm_open: {}", std::strerror(errno)));
  s->fd = fd;  // closed with the segment, on every path below
  // Held for the segment's life: a sweeper that gets its exclusive lock knows the writer died.
  if (!lock_shared(fd)) {
    const int e = errno;
    ::shm_unlink(name_.c_str());
    return fail(where(name_), fmt::format("flock: {}", std::strerror(e)));
  }
  // Readable by every local user, like /status and /snapshot.png (whatever the umask).
  (void)::fchmod(fd, 0644);
  struct stat st {};
  if (::fstat(fd, &st) == 0) {
    s->dev = st.st_dev;
    s->ino = st.st_ino;
  }
  if (::ftruncate(fd, static_cast<off_t>(s->bytes)) != 0) {
    const int e = errno;
    ::shm_unlink(name_.c_str());
    return fail(where(name_), fmt::format("ftruncate to {} bytes: {}", s->bytes, std::strerror(e)));
  }
  void* m = ::mmap(nullptr, s->bytes, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
  if (m == MAP_FAILED) {
    const int e = errno;
    ::shm_unlink(name_.c_str());
    return fail(where(name_), fmt::format("mmap of {} bytes: {}", s->bytes, std::strerror(e)));
  }
  s->words = static_cast<std::uint64_t*>(m);
  std::uint64_t* h = s->words;  // zero-filled by ftruncate
  store(h + kVersion, kPreviewChannelVersion);
  store(h + kHeaderBytes, g.header_bytes());
  store(h + kSlotBytes, g.slot_bytes());
  store(h + kSegmentBytes, s->bytes);
  store(h + kWidth, static_cast<std::uint64_t>(g.eye.width));
  store(h + kHeight, static_cast<std::uint64_t>(g.eye.height));
  store(h + kCameras, g.thumbnails.size());
  store(h + kWriterPid, static_cast<std::uint64_t>(::getpid()));
  store(h + kCreatedNs, static_cast<std::uint64_t>(steady_ns()));
  store(h + kWriterStart, process_start_ticks(::getpid()).value_or(0));
  for (std::size_t i = 0; i < g.thumbnails.size(); ++i) {
    store(h + kThumbnailSizes + 2 * i, static_cast<std::uint64_t>(g.thumbnails[i].width));
    store(h + kThumbnailSizes + 2 * i + 1, static_cast<std::uint64_t>(g.thumbnails[i].height));
  }
  store(h + kMagic, kPreviewChannelMagic);  // last: a reader takes the header as set up then
  segment_ = std::move(s);
  return {};
}

Result<void> PreviewChannelWriter::publish(const PreviewFrame& f) {
  const auto same_type = [](const cv::Mat& m, int type, cv::Size size) {
    return m.type() == type && m.size() == size && m.isContinuous();
  };
  const cv::Size eye = f.left.size();
  if (!same_type(f.left, CV_8UC3, eye) || !same_type(f.right, CV_8UC3, eye) ||
      !same_type(f.left_support, CV_8UC1, eye) || !same_type(f.right_support, CV_8UC1, eye)) {
    return fail(where(name_),
                "a frame needs continuous 8-bit BGR eyes and 8-bit supports of one size");
  }
  for (const cv::Mat& t : f.thumbnails) {
    if (!t.empty() && !same_type(t, CV_8UC3, t.size())) {
      return fail(where(name_), "a frame's thumbnails must be continuous 8-bit BGR");
    }
  }
  if (!segment_ || segment_->geometry != geometry_of(f)) {
    if (auto ok = replace_segment(f); !ok) return ok;
  }
  const Geometry& g = segment_->geometry;
  std::uint64_t* h = segment_->words;
  const std::uint64_t latest = load(h + kLatest);
  const std::size_t slot_index = latest == 0 ? 0 : 1 - (latest & 1);
  std::uint64_t* slot = h + (g.header_bytes() + slot_index * g.slot_bytes()) / 8;
  const std::uint64_t counter = ++counter_;

  // Odd: being written. Acquire (with release) keeps the data stores below after it.
  __atomic_fetch_add(slot + kSeq, 1, __ATOMIC_ACQ_REL);
  store(slot + kCounter, counter);
  store(slot + kSequence, f.sequence);
  store(slot + kPresent, f.present);
  store(slot + kSkewNs, static_cast<std::uint64_t>(f.skew_ns));
  store(slot + kSkewExceeded, f.skew_exceeded ? 1 : 0);
  store(slot + kMono, f.mono ? 1 : 0);
  store(slot + kCaptureNs, static_cast<std::uint64_t>(f.capture_ns));
  store(slot + kReadyNs, static_cast<std::uint64_t>(f.ready_ns));
  store(slot + kTimings + 0, bits(f.timings.rectify_ms));
  store(slot + kTimings + 1, bits(f.timings.flow_ms));
  store(slot + kTimings + 2, bits(f.timings.slice_ms));
  store(slot + kTimings + 3, bits(f.timings.total_ms));
  const std::size_t coverage = std::min(kMaxCoverage, f.coverage.size());
  store(slot + kCoverageCount, coverage);
  for (std::size_t c = 0; c < coverage; ++c) {
    std::uint64_t* e = slot + kCoverage + c * kCoverageWords;
    const SliceCoverage& sc = f.coverage[c];
    const std::size_t regions = std::min(kMaxReportedRegions, sc.unsupported_regions.size());
    store(e + 0, bits(sc.unsupported_fraction));
    store(e + 1, bits(sc.out_of_view_fraction));
    store(e + 2, regions);
    for (std::size_t r = 0; r < regions; ++r) {
      const cv::Rect& b = sc.unsupported_regions[r];
      store(e + 3 + 4 * r + 0, static_cast<std::uint64_t>(b.x));
      store(e + 3 + 4 * r + 1, static_cast<std::uint64_t>(b.y));
      store(e + 3 + 4 * r + 2, static_cast<std::uint64_t>(b.width));
      store(e + 3 + 4 * r + 3, static_cast<std::uint64_t>(b.height));
    }
  }
  std::uint64_t* present = slot + kCoverage + kMaxCoverage * kCoverageWords;
  for (std::size_t i = 0; i < g.thumbnails.size(); ++i) {
    store(present + i, f.thumbnails[i].empty() ? 0 : 1);
  }
  std::uint64_t* p = slot + g.meta_words();
  const auto put = [&](const cv::Mat& m, std::size_t words) {
    store_bytes(p, m.data, m.total() * m.elemSize());
    p += words;
  };
  put(f.left, g.eye_words());
  put(f.right, g.eye_words());
  put(f.left_support, g.support_words());
  put(f.right_support, g.support_words());
  for (std::size_t i = 0; i < g.thumbnails.size(); ++i) {
    if (!f.thumbnails[i].empty()) store_bytes(p, f.thumbnails[i].data, f.thumbnails[i].total() * 3);
    p += g.thumbnail_words(i);
  }
  __atomic_fetch_add(slot + kSeq, 1, __ATOMIC_RELEASE);  // even: complete
  store(h + kLatest, counter * 2 + slot_index);
  published_.store(counter);
  return {};
}

// ---- Stale segments -----------------------------------------------------------------------------

namespace {

/// Why the segment open as `fd` (a file in /dev/shm) is stale, or nothing when it is not (or is
/// not a preview channel at all). `pid` gets the writer's pid its header names.
std::optional<std::string> stale_because(int fd, const struct stat& st, int& pid) {
  std::uint64_t h[kThumbnailSizes] = {};
  const std::size_t have = static_cast<std::size_t>(std::max<off_t>(st.st_size, 0));
  if (have > 0) {
    const ssize_t n = ::pread(fd, h, std::min(sizeof(h), have), 0);
    if (n < 0) return std::nullopt;
  }
  pid = static_cast<int>(h[kWriterPid]);
  const std::uint64_t magic = h[kMagic];
  const std::uint64_t version = h[kVersion];
  const bool closed = magic == kPreviewChannelMagic && h[kClosed] != 0;
  // Version 2 and later writers hold a shared lock for the segment's life: taking the
  // exclusive one means none does. (Held by the caller until it has unlinked the segment.)
  const bool unlocked = ::flock(fd, LOCK_EX | LOCK_NB) == 0;
  if (magic == 0) {
    // Not set up yet: a writer between creating and filling in its header (it takes its lock
    // first), or one killed in between. Only an old, unlocked one is stale.
    const auto age = std::chrono::system_clock::now() -
                     std::chrono::system_clock::from_time_t(st.st_mtim.tv_sec);
    if (unlocked && age > std::chrono::seconds(10)) return "never set up by its writer";
    return std::nullopt;
  }
  if (magic != kPreviewChannelMagic) return std::nullopt;  // not ours: not touched
  const std::string writer = fmt::format("its writer, pid {},", pid);
  if (version == kPreviewChannelVersion) {
    if (!unlocked) return std::nullopt;  // its writer lives
    if (closed) return writer + " marked it closed";
    const std::optional<std::uint64_t> start = process_start_ticks(pid);
    if (!start) return writer + " is gone";
    if (*start != h[kWriterStart]) return writer + " is gone (the pid is another process's now)";
    return writer + " no longer holds its lock";
  }
  if (!unlocked) return std::nullopt;  // a later build's writer that locks, alive
  if (closed) return fmt::format("{} marked it closed (layout version {})", writer, version);
  if (!process_exists(pid)) return fmt::format("{} is gone (layout version {})", writer, version);
  if (version > 1) {
    const std::optional<std::uint64_t> start = process_start_ticks(pid);
    if (start && h[kWriterStart] != 0 && *start != h[kWriterStart]) {
      return fmt::format("{} is gone (the pid is another process's now; layout version {})", writer,
                         version);
    }
  }
  return std::nullopt;  // version 1 of a pid that exists: maybe its writer, which never locks
}

}  // namespace

std::vector<StaleChannel> remove_stale_preview_channels(std::string_view prefix) {
  std::vector<StaleChannel> out;
  const std::string dir = "/dev/shm";
  DIR* d = ::opendir(dir.c_str());
  if (d == nullptr) return out;
  std::vector<std::string> names;
  while (const dirent* e = ::readdir(d)) {
    const std::string_view name = e->d_name;
    if (!prefix.empty() && name.substr(0, prefix.size()) == prefix) names.emplace_back(name);
  }
  ::closedir(d);
  for (const std::string& name : names) {
    const std::string path = dir + "/" + name;
    const int fd = ::open(path.c_str(), O_RDONLY | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) continue;  // gone meanwhile, or not ours to read
    struct stat st {};
    int pid = 0;
    std::optional<std::string> why;
    if (::fstat(fd, &st) == 0 && S_ISREG(st.st_mode)) why = stale_because(fd, st, pid);
    if (why) {
      StaleChannel s{path, pid, *why, ""};
      // Unlinked only if the name still names the file judged (a new writer on that name
      // unlinks the old one before it creates its own), while this holds its lock.
      struct stat now {};
      if (::stat(path.c_str(), &now) != 0 || now.st_ino != st.st_ino || now.st_dev != st.st_dev) {
        ::close(fd);
        continue;  // removed or replaced meanwhile
      }
      if (::unlink(path.c_str()) != 0) {
        if (errno == ENOENT) {
          ::close(fd);
          continue;  // another sweeper was first
        }
        s.error = std::strerror(errno);
      }
      out.push_back(std::move(s));
    }
    ::close(fd);
  }
  return out;
}

// ---- Reader -------------------------------------------------------------------------------------

Result<std::unique_ptr<PreviewChannelReader>> PreviewChannelReader::open(std::string name) {
  auto checked = checked_name(std::move(name));
  if (!checked) return tl::unexpected(checked.error());
  std::unique_ptr<PreviewChannelReader> r(new PreviewChannelReader());
  r->name_ = *checked;
  const std::string at = where(r->name_);
  r->fd_ = ::shm_open(r->name_.c_str(), O_RDONLY | O_CLOEXEC, 0);
  if (r->fd_ < 0) {
    if (errno == ENOENT) {
      return fail(at,
                  "not found (omnicapd is not running, its preview is off, or it has not "
                  "rendered a panorama yet)");
    }
    return fail(at, fmt::format("shm_open: {}", std::strerror(errno)));
  }
  struct stat st {};
  if (::fstat(r->fd_, &st) != 0) return fail(at, fmt::format("fstat: {}", std::strerror(errno)));
  r->bytes_ = static_cast<std::size_t>(st.st_size);
  if (r->bytes_ < 8 * kThumbnailSizes) {
    return fail(at, fmt::format("{} bytes: too small for a preview channel's header", r->bytes_));
  }
  void* m = ::mmap(nullptr, r->bytes_, PROT_READ, MAP_SHARED, r->fd_, 0);
  if (m == MAP_FAILED) {
    r->bytes_ = 0;
    return fail(at, fmt::format("mmap: {}", std::strerror(errno)));
  }
  r->words_ = static_cast<const std::uint64_t*>(m);
  const std::uint64_t* h = r->words_;
  const std::uint64_t magic = load(h + kMagic);
  if (magic == 0) return fail(at, "still being set up by its writer (try again)");
  if (magic != kPreviewChannelMagic) {
    return fail(at, fmt::format("not an omnicap preview channel (magic {:#018x})", magic));
  }
  if (const std::uint64_t v = load(h + kVersion); v != kPreviewChannelVersion) {
    return fail(at, fmt::format("layout version {}, this omnicap reads version {} (omnicap and "
                                "omnicapd are of different builds)",
                                v, kPreviewChannelVersion));
  }
  const std::uint64_t width = load(h + kWidth);
  const std::uint64_t height = load(h + kHeight);
  const std::uint64_t cameras = load(h + kCameras);
  if (width == 0 || height == 0 || width > kMaxSide || height > kMaxSide || cameras > kMaxCameras ||
      8 * (kThumbnailSizes + 2 * cameras) > r->bytes_) {
    return fail(at, fmt::format("a header of {}x{} with {} cameras does not fit its {} bytes",
                                width, height, cameras, r->bytes_));
  }
  Geometry g;
  g.eye = cv::Size(static_cast<int>(width), static_cast<int>(height));
  for (std::uint64_t i = 0; i < cameras; ++i) {
    const std::uint64_t tw = load(h + kThumbnailSizes + 2 * i);
    const std::uint64_t th = load(h + kThumbnailSizes + 2 * i + 1);
    if (tw > kMaxSide || th > kMaxSide) {
      return fail(at, fmt::format("thumbnail {} of {}x{}: not a thumbnail", i, tw, th));
    }
    g.thumbnails.emplace_back(static_cast<int>(tw), static_cast<int>(th));
  }
  // The sizes must be what this build computes for that geometry: nothing is read past the end.
  if (load(h + kHeaderBytes) != g.header_bytes() || load(h + kSlotBytes) != g.slot_bytes() ||
      load(h + kSegmentBytes) != g.segment_bytes() || g.segment_bytes() > r->bytes_) {
    return fail(at, fmt::format("its header's sizes ({} + 2 x {} = {} bytes) do not match its "
                                "geometry or its size ({} bytes)",
                                load(h + kHeaderBytes), load(h + kSlotBytes),
                                load(h + kSegmentBytes), r->bytes_));
  }
  r->eye_ = g.eye;
  r->thumbnails_ = g.thumbnails;
  r->header_bytes_ = g.header_bytes();
  r->slot_bytes_ = g.slot_bytes();
  r->writer_pid_ = static_cast<int>(load(h + kWriterPid));
  r->last_check_ns_ = steady_ns();
  return r;
}

PreviewChannelReader::~PreviewChannelReader() {
  if (words_ != nullptr) ::munmap(const_cast<std::uint64_t*>(words_), bytes_);
  if (fd_ >= 0) ::close(fd_);
}

bool PreviewChannelReader::name_replaced() {
  const int fd = ::shm_open(name_.c_str(), O_RDONLY | O_CLOEXEC, 0);
  if (fd < 0) return true;  // unlinked
  struct stat now {};
  struct stat mine {};
  const bool same = ::fstat(fd, &now) == 0 && ::fstat(fd_, &mine) == 0 &&
                    now.st_ino == mine.st_ino && now.st_dev == mine.st_dev;
  ::close(fd);
  return !same;
}

ChannelRead PreviewChannelReader::read(PreviewFrame& out) {
  const std::uint64_t* h = words_;
  if (load(h + kClosed) != 0) return ChannelRead::replaced;
  Geometry g;
  g.eye = eye_;
  g.thumbnails = thumbnails_;
  // A writer overwrites the slot being copied only if the copy takes longer than a frame:
  // a few tries, then "unchanged" (the caller comes back).
  for (int attempt = 0; attempt < 4; ++attempt) {
    const std::uint64_t latest = load(h + kLatest);
    const std::uint64_t counter = latest / 2;
    if (latest == 0 || counter == last_) {
      // Nothing new for a second: was the daemon killed and another segment made?
      const std::int64_t now = steady_ns();
      if (now - last_check_ns_ > 1'000'000'000) {
        last_check_ns_ = now;
        if (name_replaced()) return ChannelRead::replaced;
      }
      return ChannelRead::unchanged;
    }
    const std::uint64_t* slot = h + (header_bytes_ + (latest & 1) * slot_bytes_) / 8;
    const std::uint64_t s1 = load(slot + kSeq);
    if (s1 % 2 != 0 || load(slot + kCounter) != counter) {
      ++discarded_;  // the writer is in it already
      continue;
    }
    PreviewFrame& f = scratch_;  // into out only when whole
    f.sequence = load(slot + kSequence);
    f.present = static_cast<std::size_t>(load(slot + kPresent));
    f.skew_ns = static_cast<std::int64_t>(load(slot + kSkewNs));
    f.skew_exceeded = load(slot + kSkewExceeded) != 0;
    f.mono = load(slot + kMono) != 0;
    f.capture_ns = static_cast<std::int64_t>(load(slot + kCaptureNs));
    f.ready_ns = static_cast<std::int64_t>(load(slot + kReadyNs));
    f.timings.rectify_ms = from_bits(load(slot + kTimings + 0));
    f.timings.flow_ms = from_bits(load(slot + kTimings + 1));
    f.timings.slice_ms = from_bits(load(slot + kTimings + 2));
    f.timings.total_ms = from_bits(load(slot + kTimings + 3));
    const std::size_t coverage = std::min<std::size_t>(kMaxCoverage, load(slot + kCoverageCount));
    f.coverage.resize(coverage);
    for (std::size_t c = 0; c < coverage; ++c) {
      const std::uint64_t* e = slot + kCoverage + c * kCoverageWords;
      SliceCoverage& sc = f.coverage[c];
      sc.unsupported_fraction = from_bits(load(e + 0));
      sc.out_of_view_fraction = from_bits(load(e + 1));
      const std::size_t regions = std::min<std::size_t>(kMaxReportedRegions, load(e + 2));
      sc.unsupported_regions.resize(regions);
      for (std::size_t r = 0; r < regions; ++r) {
        sc.unsupported_regions[r] = cv::Rect(
            static_cast<int>(load(e + 3 + 4 * r + 0)), static_cast<int>(load(e + 3 + 4 * r + 1)),
            static_cast<int>(load(e + 3 + 4 * r + 2)), static_cast<int>(load(e + 3 + 4 * r + 3)));
      }
    }
    const std::uint64_t* present = slot + kCoverage + kMaxCoverage * kCoverageWords;
    const std::uint64_t* p = slot + g.meta_words();
    const auto get = [&](cv::Mat& m, cv::Size size, int type, std::size_t words) {
      m.create(size, type);
      load_bytes(m.data, p, m.total() * m.elemSize());
      p += words;
    };
    get(f.left, g.eye, CV_8UC3, g.eye_words());
    get(f.right, g.eye, CV_8UC3, g.eye_words());
    get(f.left_support, g.eye, CV_8UC1, g.support_words());
    get(f.right_support, g.eye, CV_8UC1, g.support_words());
    f.thumbnails.resize(g.thumbnails.size());
    for (std::size_t i = 0; i < g.thumbnails.size(); ++i) {
      if (load(present + i) != 0 && g.thumbnails[i].area() > 0) {
        get(f.thumbnails[i], g.thumbnails[i], CV_8UC3, g.thumbnail_words(i));
      } else {
        f.thumbnails[i].release();
        p += g.thumbnail_words(i);
      }
    }
    f.inputs.clear();
    if (load(slot + kSeq) != s1) {  // overwritten meanwhile: torn, copy again
      ++discarded_;
      continue;
    }
    std::swap(out, scratch_);
    out.version = counter;
    last_ = counter;
    last_check_ns_ = steady_ns();
    return ChannelRead::fresh;
  }
  return ChannelRead::unchanged;
}

}  // namespace omnicap::pipeline
