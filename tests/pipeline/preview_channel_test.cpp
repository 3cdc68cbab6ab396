// The live preview's shared-memory channel (pipeline/preview_channel.h): a frame round trip with
// every field, a reader copying while the writer publishes as fast as it can (never a torn
// frame), segments with a wrong magic or layout version refused, and a replaced segment noticed.

#include "omnicap/pipeline/preview_channel.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

namespace omnicap::pipeline {
namespace {

// A name of this test process's own: tests of several processes never share one.
std::string unique_name(const std::string& what) {
  return "/omnicap-test-" + what + "-" + std::to_string(::getpid());
}

PreviewFrame random_frame(cv::Size eye, int cameras, std::uint64_t sequence) {
  PreviewFrame f;
  f.sequence = sequence;
  f.present = static_cast<std::size_t>(cameras);
  f.skew_ns = -1234567;
  f.skew_exceeded = true;
  f.mono = true;
  f.capture_ns = 987654321012;
  f.ready_ns = 987754321012;
  f.left.create(eye, CV_8UC3);
  f.right.create(eye, CV_8UC3);
  f.left_support.create(eye, CV_8UC1);
  f.right_support.create(eye, CV_8UC1);
  cv::randu(f.left, 0, 256);
  cv::randu(f.right, 0, 256);
  cv::randu(f.left_support, 0, 256);
  cv::randu(f.right_support, 0, 256);
  f.timings = {1.5, 2.25, 3.125, 7.0};
  SliceCoverage c;
  c.unsupported_fraction = 0.125;
  c.out_of_view_fraction = 0.0625;
  c.unsupported_regions = {cv::Rect(1, 2, 3, 4), cv::Rect(5, 6, 7, 8)};
  f.coverage = {c, SliceCoverage{0.5, 0.25, {}}};
  for (int i = 0; i < cameras; ++i) {
    cv::Mat t(13 + i, 17, CV_8UC3);  // odd sizes: no multiple of 8 bytes
    cv::randu(t, 0, 256);
    f.thumbnails.push_back(i == 1 ? cv::Mat() : t);  // camera 1 missed the set
  }
  return f;
}

bool same(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() &&
         (a.empty() || cv::countNonZero(a.reshape(1) != b.reshape(1)) == 0);
}

TEST(PreviewChannel, RoundTripsEveryFieldOfAFrame) {
  auto writer = PreviewChannelWriter::create(unique_name("round"));
  ASSERT_TRUE(writer) << writer.error().message();
  // No segment before the first frame.
  EXPECT_FALSE(PreviewChannelReader::open((*writer)->name()));
  const PreviewFrame in = random_frame({61, 23}, 3, 42);
  ASSERT_TRUE((*writer)->publish(in));
  auto reader = PreviewChannelReader::open((*writer)->name());
  ASSERT_TRUE(reader) << reader.error().message();
  EXPECT_EQ((*reader)->writer_pid(), ::getpid());
  EXPECT_EQ((*reader)->eye_size(), cv::Size(61, 23));

  PreviewFrame out;
  ASSERT_EQ((*reader)->read(out), ChannelRead::fresh);
  EXPECT_EQ(out.version, 1u);
  EXPECT_EQ(out.sequence, 42u);
  EXPECT_EQ(out.present, 3u);
  EXPECT_EQ(out.skew_ns, -1234567);
  EXPECT_TRUE(out.skew_exceeded);
  EXPECT_TRUE(out.mono);
  EXPECT_EQ(out.capture_ns, in.capture_ns);
  EXPECT_EQ(out.ready_ns, in.ready_ns);
  EXPECT_EQ(out.timings.slice_ms, 3.125);
  EXPECT_EQ(out.timings.total_ms, 7.0);
  EXPECT_TRUE(same(out.left, in.left));
  EXPECT_TRUE(same(out.right, in.right));
  EXPECT_TRUE(same(out.left_support, in.left_support));
  EXPECT_TRUE(same(out.right_support, in.right_support));
  ASSERT_EQ(out.thumbnails.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) EXPECT_TRUE(same(out.thumbnails[i], in.thumbnails[i])) << i;
  EXPECT_TRUE(out.thumbnails[1].empty());
  ASSERT_EQ(out.coverage.size(), 2u);
  EXPECT_EQ(out.coverage[0].unsupported_fraction, 0.125);
  EXPECT_EQ(out.coverage[0].out_of_view_fraction, 0.0625);
  EXPECT_EQ(out.coverage[0].unsupported_regions, in.coverage[0].unsupported_regions);
  EXPECT_EQ(out.coverage[1].unsupported_fraction, 0.5);
  EXPECT_TRUE(out.coverage[1].unsupported_regions.empty());

  // Nothing newer: unchanged, and `out` as it was.
  EXPECT_EQ((*reader)->read(out), ChannelRead::unchanged);
  EXPECT_EQ(out.sequence, 42u);
  const PreviewFrame next = random_frame({61, 23}, 3, 43);
  ASSERT_TRUE((*writer)->publish(next));
  ASSERT_EQ((*reader)->read(out), ChannelRead::fresh);
  EXPECT_EQ(out.version, 2u);
  EXPECT_EQ(out.sequence, 43u);
  EXPECT_TRUE(same(out.left, next.left));
  EXPECT_EQ((*writer)->published(), 2u);
}

#if defined(__SANITIZE_THREAD__)
constexpr int kRaceSeconds = 3;
#else
constexpr int kRaceSeconds = 10;
#endif

TEST(PreviewChannel, AReaderDuringContinuousWritesNeverSeesATornFrame) {
  auto writer = PreviewChannelWriter::create(unique_name("torn"));
  ASSERT_TRUE(writer);
  // Every byte of frame n is n mod 251 (a prime: neighbouring frames differ in every byte).
  const auto fill = [](PreviewFrame& f, std::uint64_t n) {
    const auto v = static_cast<std::uint8_t>(n % 251);
    f.sequence = n;
    f.capture_ns = static_cast<std::int64_t>(n);
    for (cv::Mat* m : {&f.left, &f.right, &f.left_support, &f.right_support}) m->setTo(v);
    for (cv::Mat& t : f.thumbnails) t.setTo(v);
  };
  PreviewFrame frame = random_frame({320, 160}, 4, 0);
  frame.thumbnails[1] = cv::Mat(13, 17, CV_8UC3);
  fill(frame, 1);
  ASSERT_TRUE((*writer)->publish(frame));
  auto reader = PreviewChannelReader::open((*writer)->name());
  ASSERT_TRUE(reader) << reader.error().message();

  std::atomic<bool> stop{false};
  std::thread writing([&] {
    for (std::uint64_t n = 2; !stop.load(); ++n) {
      fill(frame, n);
      ASSERT_TRUE((*writer)->publish(frame));
    }
  });
  PreviewFrame out;
  std::uint64_t fresh = 0, torn = 0, last = 0, backwards = 0;
  // At least 0.7 s, and on until the writer has overwritten a slot being copied (10 s at most;
  // 5 to 120 times in 0.7 s here).
  const auto t0 = std::chrono::steady_clock::now();
  const auto elapsed = [&] { return std::chrono::steady_clock::now() - t0; };
  while (elapsed() < std::chrono::milliseconds(700) ||
         ((*reader)->discarded() == 0 && elapsed() < std::chrono::seconds(kRaceSeconds))) {
    if ((*reader)->read(out) != ChannelRead::fresh) continue;
    ++fresh;
    const auto v = static_cast<std::uint8_t>(out.sequence % 251);
    bool whole = out.capture_ns == static_cast<std::int64_t>(out.sequence);
    for (const cv::Mat* m : {&out.left, &out.right, &out.left_support, &out.right_support}) {
      whole = whole && cv::countNonZero(m->reshape(1) != v) == 0;
    }
    for (const cv::Mat& t : out.thumbnails)
      whole = whole && cv::countNonZero(t.reshape(1) != v) == 0;
    torn += whole ? 0 : 1;
    backwards += out.sequence <= last ? 1 : 0;
    last = out.sequence;
  }
  stop.store(true);
  writing.join();
  EXPECT_EQ(torn, 0u) << "of " << fresh << " frames read";
  EXPECT_EQ(backwards, 0u);
  EXPECT_GT(fresh, 20u);
  // The race the seqlock is for did happen: the writer overwrote slots the reader was copying
  // (those copies were thrown away, none of them reached `out`). Under ThreadSanitizer, which
  // checks the seqlock's atomics instead, both threads run so slowly that the reader kept pace
  // with the writer for 3 s (721 written, 720 read, none overwritten), so there it is only
  // printed.
#if !defined(__SANITIZE_THREAD__)
  EXPECT_GT((*reader)->discarded(), 0u)
      << fresh << " frames read, " << (*writer)->published() << " written";
#endif
  std::printf("%llu frames written, %llu read whole, %llu copies torn and thrown away\n",
              static_cast<unsigned long long>((*writer)->published()),
              static_cast<unsigned long long>(fresh),
              static_cast<unsigned long long>((*reader)->discarded()));
}

// A segment made by hand: 4096 zero bytes with `magic` and `version` in its first two words.
class HandMadeSegment {
 public:
  HandMadeSegment(const std::string& name, std::uint64_t magic, std::uint64_t version)
      : name_(name) {
    const int fd = ::shm_open(name.c_str(), O_CREAT | O_TRUNC | O_RDWR, 0600);
    EXPECT_GE(fd, 0);
    EXPECT_EQ(::ftruncate(fd, 4096), 0);
    const std::uint64_t words[2] = {magic, version};
    EXPECT_EQ(::pwrite(fd, words, sizeof(words), 0), static_cast<ssize_t>(sizeof(words)));
    ::close(fd);
  }
  ~HandMadeSegment() { ::shm_unlink(name_.c_str()); }
  HandMadeSegment(const HandMadeSegment&) = delete;
  HandMadeSegment& operator=(const HandMadeSegment&) = delete;

 private:
  std::string name_;
};

TEST(PreviewChannel, RefusesAWrongMagicOrLayoutVersionOrNoSegment) {
  const std::string name = unique_name("bad");
  {
    const auto r = PreviewChannelReader::open(name);
    ASSERT_FALSE(r);
    EXPECT_NE(r.error().message().find("not found"), std::string::npos) << r.error().message();
    EXPECT_NE(r.error().message().find("/dev/shm" + name), std::string::npos);
  }
  {
    HandMadeSegment s(name, 0x1122334455667788ULL, kPreviewChannelVersion);
    const auto r = PreviewChannelReader::open(name);
    ASSERT_FALSE(r);
    EXPECT_NE(r.error().message().find("not an omnicap preview channel"), std::string::npos)
        << r.error().message();
  }
  {
    HandMadeSegment s(name, kPreviewChannelMagic, kPreviewChannelVersion + 1);
    const auto r = PreviewChannelReader::open(name);
    ASSERT_FALSE(r);
    const std::string said = "layout version " + std::to_string(kPreviewChannelVersion + 1) +
                             ", this omnicap reads version " +
                             std::to_string(kPreviewChannelVersion);
    EXPECT_NE(r.error().message().find(said), std::string::npos) << r.error().message();
  }
  {
    // The right magic and version but a header whose sizes do not fit: nothing read past it.
    HandMadeSegment s(name, kPreviewChannelMagic, kPreviewChannelVersion);
    const auto r = PreviewChannelReader::open(name);
    ASSERT_FALSE(r);
    EXPECT_NE(r.error().message().find("does not fit"), std::string::npos) << r.error().message();
  }
  {
    // A segment of the layout before this one (an older omnicapd): refused, saying so.
    HandMadeSegment s(name, kPreviewChannelMagic, 1);
    const auto r = PreviewChannelReader::open(name);
    ASSERT_FALSE(r);
    EXPECT_NE(r.error().message().find("layout version 1, this omnicap reads version 2 (omnicap "
                                       "and omnicapd are of different builds)"),
              std::string::npos)
        << r.error().message();
  }
  EXPECT_FALSE(PreviewChannelWriter::create("/no/slashes"));
  EXPECT_FALSE(PreviewChannelWriter::create(""));
}

// A segment's header words made by hand (16 words, the rest of 4096 bytes zero), to play the
// writers of other versions and the ones that died at odd moments. Removed when it goes out of
// scope if still there.
class HandMadeHeader {
 public:
  HandMadeHeader(const std::string& name, std::map<std::size_t, std::uint64_t> words)
      : name_(name) {
    fd_ = ::shm_open(name.c_str(), O_CREAT | O_TRUNC | O_RDWR, 0600);
    EXPECT_GE(fd_, 0);
    EXPECT_EQ(::ftruncate(fd_, 4096), 0);
    for (const auto& [at, value] : words) {
      EXPECT_EQ(::pwrite(fd_, &value, 8, static_cast<off_t>(8 * at)), 8);
    }
  }
  ~HandMadeHeader() {
    ::close(fd_);
    ::shm_unlink(name_.c_str());
  }
  HandMadeHeader(const HandMadeHeader&) = delete;
  HandMadeHeader& operator=(const HandMadeHeader&) = delete;
  [[nodiscard]] int fd() const { return fd_; }
  /// Its modification time `seconds` ago.
  void age(int seconds) const {
    timespec times[2] = {{::time(nullptr) - seconds, 0}, {::time(nullptr) - seconds, 0}};
    EXPECT_EQ(::futimens(fd_, times), 0);
  }

 private:
  std::string name_;
  int fd_ = -1;
};

std::uint64_t start_ticks_of_self() {
  std::ifstream in("/proc/self/stat");
  std::string stat;
  std::getline(in, stat);
  std::istringstream fields(stat.substr(stat.rfind(')') + 1));
  std::string field;
  for (int i = 3; i <= 22; ++i) fields >> field;
  return std::stoull(field);
}

bool in_dev_shm(const std::string& name) {
  return std::filesystem::exists("/dev/shm" + name);
}

TEST(PreviewChannel, StaleSegmentsAreRemovedAndLiveOnesKept) {
  // Names of this process's own: the sweep looks at this prefix only, not at real daemons'.
  const std::string prefix = "omnicap-test-stale-" + std::to_string(::getpid()) + "-";
  const auto named = [&](const std::string& what) { return "/" + prefix + what; };
  const PreviewFrame frame = random_frame({40, 20}, 2, 1);
  // Header words (preview_channel.cpp): 0 magic, 1 version, 8 pid, 10 closed, 12 start time.
  const std::uint64_t me = static_cast<std::uint64_t>(::getpid());
  const std::uint64_t my_start = start_ticks_of_self();

  // A live writer (this process) and a writer killed with SIGKILL after its first frame.
  auto live = PreviewChannelWriter::create(named("live"));
  ASSERT_TRUE(live);
  ASSERT_TRUE((*live)->publish(frame));
  const pid_t child = ::fork();
  if (child == 0) {
    auto w = PreviewChannelWriter::create(named("killed"));
    if (w && (*w)->publish(frame)) ::kill(::getpid(), SIGKILL);
    ::_exit(1);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL);
  ASSERT_TRUE(in_dev_shm(named("killed")));
  const std::uint64_t dead = static_cast<std::uint64_t>(child);

  HandMadeHeader closed(named("closed"), {{0, kPreviewChannelMagic}, {1, 2}, {8, me}, {10, 1}});
  // Unlocked, naming this process but another start time: its writer's pid was reused.
  HandMadeHeader reused(named("reused"),
                        {{0, kPreviewChannelMagic}, {1, 2}, {8, me}, {12, my_start + 1}});
  HandMadeHeader v1_dead(named("v1-dead"), {{0, kPreviewChannelMagic}, {1, 1}, {8, dead}});
  HandMadeHeader v1_alive(named("v1-alive"), {{0, kPreviewChannelMagic}, {1, 1}, {8, me}});
  HandMadeHeader v9_dead(named("v9-dead"), {{0, kPreviewChannelMagic}, {1, 9}, {8, dead}});
  HandMadeHeader v9_locked(named("v9-locked"), {{0, kPreviewChannelMagic}, {1, 9}, {8, dead}});
  ASSERT_EQ(::flock(v9_locked.fd(), LOCK_SH), 0);  // a later build's live writer
  HandMadeHeader blank_new(named("blank-new"), {});
  HandMadeHeader blank_old(named("blank-old"), {});
  blank_old.age(60);
  HandMadeHeader foreign(named("foreign"), {{0, 0x1122334455667788ULL}, {1, 2}, {8, dead}});

  std::map<std::string, StaleChannel> removed;
  for (StaleChannel& s : remove_stale_preview_channels(prefix)) {
    EXPECT_EQ(s.error, "") << s.path;
    removed[s.path.substr(std::string("/dev/shm/").size() + prefix.size())] = s;
  }
  const auto why = [&](const std::string& what) {
    return removed.count(what) != 0 ? removed[what].why : std::string("(kept)");
  };
  const std::string dead_pid = std::to_string(child);
  const std::string my_pid = std::to_string(::getpid());
  EXPECT_EQ(why("killed"), "its writer, pid " + dead_pid + ", is gone");
  EXPECT_EQ(removed["killed"].writer_pid, child);
  EXPECT_EQ(why("closed"), "its writer, pid " + my_pid + ", marked it closed");
  EXPECT_EQ(why("reused"),
            "its writer, pid " + my_pid + ", is gone (the pid is another process's now)");
  EXPECT_EQ(why("v1-dead"), "its writer, pid " + dead_pid + ", is gone (layout version 1)");
  EXPECT_EQ(why("v9-dead"), "its writer, pid " + dead_pid + ", is gone (layout version 9)");
  EXPECT_EQ(why("blank-old"), "never set up by its writer");
  EXPECT_EQ(removed.size(), 6u);
  for (const char* gone : {"killed", "closed", "reused", "v1-dead", "v9-dead", "blank-old"}) {
    EXPECT_FALSE(in_dev_shm(named(gone))) << gone;
  }
  for (const char* kept : {"live", "v1-alive", "v9-locked", "blank-new", "foreign"}) {
    EXPECT_TRUE(in_dev_shm(named(kept))) << kept;
  }
  // The live writer goes on, unharmed; a reader of it sees its pid.
  ASSERT_TRUE((*live)->publish(random_frame({40, 20}, 2, 2)));
  auto reader = PreviewChannelReader::open(named("live"));
  ASSERT_TRUE(reader) << reader.error().message();
  PreviewFrame out;
  ASSERT_EQ((*reader)->read(out), ChannelRead::fresh);
  EXPECT_EQ(out.sequence, 2u);
  EXPECT_EQ((*reader)->writer_pid(), ::getpid());
  EXPECT_TRUE(remove_stale_preview_channels(prefix).empty());  // nothing more to do
  live->reset();
  EXPECT_FALSE(in_dev_shm(named("live")));
}

TEST(PreviewChannel, AReaderNoticesANewGeometryAndAWriterThatWentAway) {
  const std::string name = unique_name("replaced");
  auto writer = PreviewChannelWriter::create(name);
  ASSERT_TRUE(writer);
  ASSERT_TRUE((*writer)->publish(random_frame({40, 20}, 2, 1)));
  auto reader = PreviewChannelReader::open(name);
  ASSERT_TRUE(reader);
  PreviewFrame out;
  ASSERT_EQ((*reader)->read(out), ChannelRead::fresh);
  // New preview settings: a frame of another size makes a new segment under the same name.
  ASSERT_TRUE((*writer)->publish(random_frame({80, 40}, 2, 2)));
  EXPECT_EQ((*reader)->read(out), ChannelRead::replaced);
  auto again = PreviewChannelReader::open(name);
  ASSERT_TRUE(again) << again.error().message();
  EXPECT_EQ((*again)->eye_size(), cv::Size(80, 40));
  ASSERT_EQ((*again)->read(out), ChannelRead::fresh);
  EXPECT_EQ(out.sequence, 2u);
  EXPECT_EQ(out.left.size(), cv::Size(80, 40));
  // A daemon that was killed (its segment never closed) and a new one on the same name: after
  // a second with nothing new the reader looks at the name and sees another segment.
  auto second = PreviewChannelWriter::create(name);
  ASSERT_TRUE(second);
  ASSERT_TRUE((*second)->publish(random_frame({80, 40}, 2, 3)));
  EXPECT_EQ((*again)->read(out), ChannelRead::unchanged);
  std::this_thread::sleep_for(std::chrono::milliseconds(1100));
  EXPECT_EQ((*again)->read(out), ChannelRead::replaced);
  auto third = PreviewChannelReader::open(name);
  ASSERT_TRUE(third);
  ASSERT_EQ((*third)->read(out), ChannelRead::fresh);
  EXPECT_EQ(out.sequence, 3u);
  second->reset();  // the daemon stopped: segment closed and unlinked
  EXPECT_EQ((*third)->read(out), ChannelRead::replaced);
  EXPECT_FALSE(PreviewChannelReader::open(name));
  writer->reset();  // the first one's name is gone already: nothing else is unlinked
}

}  // namespace
}  // namespace omnicap::pipeline
