// A take rendered to a video or an image sequence (take_render.h).

#include "omnicap/render/take_render.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <mutex>
#include <sstream>
#include <system_error>
#include <thread>
#include <utility>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "omnicap/pipeline/bounded_queue.h"
#include "omnicap/render/atomic_file.h"

namespace omnicap::render {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using json = nlohmann::json;

namespace {

constexpr const char* kStateDir = ".render-state";
constexpr const char* kStateFile = "state.json";

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

std::optional<std::uint64_t> number(std::string_view s) {
  std::uint64_t v = 0;
  const auto* end = s.data() + s.size();
  const auto r = std::from_chars(s.data(), end, v);
  if (r.ec != std::errc() || r.ptr != end || s.empty()) return std::nullopt;
  return v;
}

/// Makes a file's data and its name durable (a part counts as done only once both are).
void sync_file_and_dir(const fs::path& file) {
  if (const int fd = ::open(file.c_str(), O_RDONLY | O_CLOEXEC); fd >= 0) {
    (void)::fsync(fd);
    ::close(fd);
  }
  if (const int fd = ::open(file.parent_path().c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
      fd >= 0) {
    (void)::fsync(fd);
    ::close(fd);
  }
}

std::string part_name(std::uint64_t first, std::uint64_t end, VideoCodec codec, bool whole) {
  return fmt::format("part-{:08d}-{:08d}{}{}", first, end, whole ? "" : ".short",
                     container_extension(codec));
}

/// The end of the video part that starts at set index `first` of `range`: parts end at multiples
/// of `unit`, or where the range does.
std::uint64_t part_end(std::uint64_t first, SetRange range, std::uint64_t unit) {
  return std::min(range.end, (first / unit + 1) * unit);
}

/// A rendered frame on its way to the encoder.
struct EncodeItem {
  std::uint64_t index = 0;
  std::int64_t ticks = 0;  ///< on the take's time line
  cv::Mat frame;           ///< top-bottom; shared with the set it repeats
};

/// The first error any stage met; the others stop when there is one.
class FirstError {
 public:
  void set(Error e) {
    std::lock_guard lock(mutex_);
    if (!error_) error_ = std::move(e);
  }
  [[nodiscard]] std::optional<Error> get() const {
    std::lock_guard lock(mutex_);
    return error_;
  }

 private:
  mutable std::mutex mutex_;
  std::optional<Error> error_;
};

/// Busy time of a stage that runs on another thread, read after it ended.
struct StageTime {
  std::atomic<double> ms{0};
  void add(double v) {
    ms.store(ms.load(std::memory_order_relaxed) + v, std::memory_order_relaxed);
  }
};

}  // namespace

Result<Projection> parse_projection(std::string_view name) {
  if (name == "cylindrical") return Projection::cylindrical;
  if (name == "equirect") return Projection::equirect;
  return fail("--projection",
              fmt::format("unknown projection '{}' (cylindrical or equirect)", name));
}

std::string_view to_string(Projection projection) {
  return projection == Projection::equirect ? "equirect" : "cylindrical";
}

Result<SetRange> parse_set_range(std::string_view text, std::uint64_t sets) {
  const auto colon = text.find(':');
  const auto bad = [&](const std::string& why) {
    return fail(fmt::format("--sets {}", text), why);
  };
  if (colon == std::string_view::npos) return bad("give A:B, the half-open range of set indices");
  const std::string_view a = text.substr(0, colon);
  const std::string_view b = text.substr(colon + 1);
  const auto first = a.empty() ? std::optional<std::uint64_t>(0) : number(a);
  const auto end = b.empty() ? std::optional<std::uint64_t>(sets) : number(b);
  if (!first || !end) return bad("A and B are whole numbers of sets (A:B, A: or :B)");
  if (*first >= *end) return bad("empty: A must be below B");
  if (*end > sets) {
    return bad(fmt::format("outside the take, whose set indices run 0:{} ({} sets)", sets, sets));
  }
  return SetRange{*first, *end};
}

Result<ShardSpec> parse_shard(std::string_view text) {
  return parse_shard(text, [](const char* name) -> const char* { return std::getenv(name); });
}

Result<ShardSpec> parse_shard(std::string_view text, const EnvLookup& env) {
  const std::string where = fmt::format("--shard {}", text);
  const auto slash = text.find('/');
  if (slash == std::string_view::npos) {
    return fail(where, "give I/N, part I of N (0 <= I < N), or auto/N");
  }
  const std::string_view index_text = text.substr(0, slash);
  const auto n = number(text.substr(slash + 1));
  std::optional<std::uint64_t> i;
  if (index_text == "auto" && n && *n > 0) {
    // The part this task of an array job is (kShardIndexVariables).
    std::string source;
    for (const char* name : kShardIndexVariables) {
      const char* value = env(name);
      if (value == nullptr || *value == '\0') continue;
      const auto v = number(value);
      if (!v) return fail(where, fmt::format("{}='{}' is not a part number", name, value));
      if (i && *v != *i) {
        return fail(where, fmt::format("{} and {}={} disagree on the part", source, name, value));
      }
      i = v;
      source = fmt::format("{}={}", name, value);
    }
    if (!i) {
      return fail(where, fmt::format("auto takes the part from one of {}, and none is set: run it "
                                     "as a task of an array job, or give I/N",
                                     fmt::join(kShardIndexVariables, ", ")));
    }
    if (*i >= *n) {
      return fail(where, fmt::format("{} is not one of the {} parts 0..{}: the array's tasks "
                                     "must be numbered 0 to N-1",
                                     source, *n, *n - 1));
    }
    const char* slurm_id = env("SLURM_ARRAY_TASK_ID");
    const char* slurm_count = env("SLURM_ARRAY_TASK_COUNT");
    if (slurm_id != nullptr && slurm_count != nullptr && number(slurm_count) != n) {
      return fail(where, fmt::format("the Slurm array has SLURM_ARRAY_TASK_COUNT={} tasks, but "
                                     "this cuts {} parts: submit the array as 0-{}",
                                     slurm_count, *n, *n - 1));
    }
  } else {
    i = number(index_text);
  }
  if (!i || !n) return fail(where, "give I/N, part I of N (0 <= I < N), or auto/N");
  const ShardSpec shard{*i, *n};
  if (shard.count == 0 || shard.index >= shard.count) {
    return fail(where,
                fmt::format("part {} of {} does not exist (0 <= I < N)", shard.index, shard.count));
  }
  return shard;
}

Result<SetRange> shard_range(SetRange range, ShardSpec shard, std::uint64_t unit) {
  // Cut points at multiples of `unit`: the units the range touches, split near-equally.
  const std::uint64_t first_unit = range.first / unit;
  const std::uint64_t end_unit = (range.end + unit - 1) / unit;
  const std::uint64_t units = end_unit - first_unit;
  if (units < shard.count) {
    return fail(fmt::format("--shard {}/{}", shard.index, shard.count),
                fmt::format("sets {}:{} make only {} part{} of {} sets: use at most {} shards, or "
                            "a smaller --segment-sets",
                            range.first, range.end, units, units == 1 ? "" : "s", unit, units));
  }
  const std::uint64_t u0 = first_unit + shard.index * units / shard.count;
  const std::uint64_t u1 = first_unit + (shard.index + 1) * units / shard.count;
  return SetRange{std::max(range.first, u0 * unit), std::min(range.end, u1 * unit)};
}

double TakeRenderReport::sets_per_s() const {
  return pipeline_ms > 0 ? static_cast<double>(frames) / (pipeline_ms / 1e3) : 0;
}

std::uint64_t sets_completed(const fs::path& out_dir, SetRange range, std::uint64_t segment_sets,
                             std::optional<VideoCodec> video_codec) {
  const std::uint64_t unit = std::max<std::uint64_t>(1, segment_sets);
  std::error_code ec;
  std::uint64_t done = range.first;
  if (video_codec) {
    const fs::path state_dir = out_dir / kStateDir;
    while (done < range.end) {
      const std::uint64_t end = part_end(done, range, unit);
      if (!fs::exists(state_dir / part_name(done, end, *video_codec, true), ec)) break;
      done = end;
    }
  } else {
    while (done < range.end && fs::exists(out_dir / sequence_file_name(done), ec)) ++done;
  }
  return done - range.first;
}

std::string sequence_file_name(std::uint64_t index) {
  return fmt::format("stereo_tb_{:06d}.png", index);
}

Result<TakeRenderReport> render_take(const TakeSource& take, const TakeRenderOptions& o,
                                     const std::function<void(const TakeRenderProgress&)>& progress,
                                     const std::atomic<bool>& stop) {
  const auto started = Clock::now();
  TakeRenderReport report;
  report.range = o.range;
  if (o.range.first >= o.range.end || o.range.end > take.sets())
    return fail("--sets", fmt::format("{}:{} is not a range of the take's sets 0:{}", o.range.first,
                                      o.range.end, take.sets()));
  const std::uint64_t unit = std::max<std::uint64_t>(1, o.segment_sets);

  pipeline::RenderSettings settings = o.settings;
  const std::uint64_t key_every = std::max<std::uint64_t>(1, o.reuse_sets);
  settings.reuse = key_every > 1;
  const auto key_of = [key_every](std::uint64_t i) { return i - i % key_every; };
  auto created = pipeline::OmnistereoRenderer::create(take.rig, settings);
  if (!created) return fail("render settings", created.error().message());
  pipeline::OmnistereoRenderer& renderer = **created;
  report.slice = renderer.slice_size();
  std::optional<pipeline::EquirectProjection> equirect;
  if (o.projection == Projection::equirect) {
    auto p = pipeline::EquirectProjection::create(renderer.ideal(), report.slice, o.width, o.crop);
    if (!p) return tl::unexpected(p.error());
    equirect = std::move(*p);
    report.layout = equirect->layout();
  }
  const int eye_width = equirect ? equirect->layout().width : report.slice.width;
  const int eye_height = equirect ? equirect->layout().output.count : report.slice.height;
  report.frame_width = eye_width;
  report.frame_height = 2 * eye_height;
  // 4:2:0 needs an even width (the top-bottom frame's height, twice an eye's, always is).
  if (o.video && eye_width % 2 != 0) {
    return fail("--projection", fmt::format("{}: its {} x {} eyes make no video (4:2:0 needs an "
                                            "even width): use --projection equirect, or another "
                                            "--scale",
                                            to_string(o.projection), eye_width, eye_height));
  }

  // The output folder and its state: a start continues only a render of the same settings.
  std::error_code ec;
  fs::create_directories(o.out_dir, ec);
  if (ec || !fs::is_directory(o.out_dir))
    return fail(o.out_dir.string(), "cannot create the output folder" +
                                        (ec ? ": " + ec.message() : ": a file is in the way"));
  const fs::path state_dir = o.out_dir / kStateDir;
  const fs::path state_file = state_dir / kStateFile;
  if (fs::exists(state_file, ec)) {
    std::ifstream in(state_file);
    const json state = json::parse(in, nullptr, false);
    if (state.is_discarded() || !state.is_object() || !state.contains("fingerprint"))
      return fail(state_file.string(),
                  "damaged: remove it (and the render it describes) to start over");
    if (state["fingerprint"] != o.fingerprint) {
      return fail(o.out_dir.string(),
                  "holds a render of other settings (" + state_file.string() +
                      "): give another --out, or remove that folder to start over");
    }
    const bool output_there = !o.video || fs::exists(o.video->file, ec);
    if (state.value("complete", false) && output_there) {
      report.already_complete = true;
      report.complete = true;
      report.done_before = o.range.size();
      return report;
    }
  }
  fs::create_directories(state_dir, ec);
  if (ec) return fail(state_dir.string(), "cannot create: " + ec.message());
  if (auto w =
          write_text_atomically(state_file, json{{"fingerprint", o.fingerprint}}.dump(2) + "\n");
      !w) {
    return tl::unexpected(w.error());
  }

  // What earlier runs completed: whole parts (video) or images, from the range's start on.
  const VideoCodec codec = o.video ? o.video->codec : VideoCodec::h264;
  std::vector<fs::path> done_parts;
  std::uint64_t resume = o.range.first;
  if (o.video) {
    std::vector<fs::path> redone;  // a stop's short part, a killed run's open one
    for (const auto& e : fs::directory_iterator(state_dir, ec)) {
      const std::string name = e.path().filename().string();
      if (name.find(".short") != std::string::npos || name.rfind(".open-", 0) == 0)
        redone.push_back(e.path());
    }
    for (const fs::path& p : redone) fs::remove(p, ec);
    while (resume < o.range.end) {
      const std::uint64_t end = part_end(resume, o.range, unit);
      const fs::path part = state_dir / part_name(resume, end, codec, true);
      if (!fs::exists(part, ec)) break;
      auto info = probe_video(part);
      if (!info || info->frames != end - resume) {
        fs::remove(part, ec);
        break;
      }
      done_parts.push_back(part);
      resume = end;
    }
  } else {
    while (resume < o.range.end && fs::exists(o.out_dir / sequence_file_name(resume), ec)) ++resume;
  }
  report.done_before = resume - o.range.first;

  // The pipeline: reader thread -> (this thread) renderer -> encoder thread, through bounded
  // queues. The threads are declared after the queues and joined before the queues go; a stage
  // ends when its input is closed (the renderer has its own worker pool).
  report.setup_ms = ms_since(started);
  const auto pipeline_start = Clock::now();
  pipeline::BoundedQueue<TakeSet> sets(2);
  pipeline::BoundedQueue<EncodeItem> frames(2);
  FirstError first_error;
  StageTime read_time, encode_time;
  // From the repeat window's start, or the key set before `resume` where that is earlier.
  const std::uint64_t read_from =
      std::min(resume - std::min(resume, kRepeatWindow), key_of(resume));
  std::jthread reader([&](std::stop_token token) {
    auto t0 = Clock::now();
    auto r = read_sets(take, read_from, o.range.end, [&](TakeSet&& s) {
      read_time.add(ms_since(t0));
      const bool taken = sets.push(std::move(s), token) == pipeline::PushResult::ok;
      t0 = Clock::now();
      return taken && !first_error.get();
    });
    if (!r) first_error.set(r.error());
    sets.close();
  });

  // The encoder: images, or the video in parts (each closed, synced and renamed when whole).
  std::optional<fs::path> short_part;
  std::jthread encoder([&](const std::stop_token& token) {
    std::unique_ptr<VideoWriter> writer;
    fs::path open_path;
    VideoTags tags;
    std::uint64_t open_end = 0;  // the end of the part being written
    std::int64_t last_pts = -1;
    const auto period = std::max<std::int64_t>(
        1, static_cast<std::int64_t>(std::llround(take.period_s * kVideoTicksPerSecond)));
    const auto open_part = [&](const EncodeItem& item) -> Result<void> {
      open_end = part_end(item.index, o.range, unit);
      tags = {take.take_id, item.index, open_end - item.index, item.ticks,
              std::string(to_string(o.projection))};
      VideoSettings vs;
      vs.codec = codec;
      vs.width = report.frame_width;
      vs.height = report.frame_height;
      vs.crf = o.video->crf;
      vs.preset = o.video->preset;
      vs.fps = 1 / take.period_s;
      vs.equirect = equirect.has_value();
      if (equirect) {
        vs.bound_top = equirect->layout().bound_top();
        vs.bound_bottom = equirect->layout().bound_bottom();
      }
      vs.tags = tags;
      // Its extension last: the muxer goes by it.
      open_path = state_dir / (".open-" + part_name(item.index, open_end, codec, true));
      auto w = VideoWriter::create(open_path, vs);
      if (!w) return tl::unexpected(w.error());
      writer = std::move(*w);
      last_pts = -1;
      return {};
    };
    const auto close_part = [&]() -> Result<void> {
      const bool whole = writer->frames() == tags.sets;
      if (!whole) {
        // Stopped inside it: its tags say what it holds (the index is written at the close).
        tags.sets = writer->frames();
        writer->set_tags(tags);
      }
      auto closed = writer->close();
      writer.reset();
      if (!closed) return closed;
      const fs::path done =
          state_dir / part_name(tags.first_set, tags.first_set + tags.sets, codec, whole);
      std::error_code e;
      fs::rename(open_path, done, e);
      if (e) return fail(done.string(), "cannot rename: " + e.message());
      sync_file_and_dir(done);
      if (whole) {
        done_parts.push_back(done);
      } else {
        short_part = done;
      }
      return {};
    };
    const auto encode = [&](const EncodeItem& item) -> Result<void> {
      if (!o.video) {
        const fs::path path = o.out_dir / sequence_file_name(item.index);
        const fs::path temp = o.out_dir / ("." + sequence_file_name(item.index) + ".tmp.png");
        bool ok = false;
        try {
          ok = cv::imwrite(temp.string(), item.frame);
        } catch (const cv::Exception&) {
          ok = false;
        }
        std::error_code e;
        if (ok) fs::rename(temp, path, e);
        if (!ok || e)
          return fail(path.string(), "cannot write the image" + (e ? ": " + e.message() : ""));
        return {};
      }
      if (writer && item.index >= open_end) {
        if (auto r = close_part(); !r) return r;
      }
      if (!writer) {
        if (auto r = open_part(item); !r) return r;
      }
      // Presentation times increase within a part whatever the take's clock did.
      const std::int64_t pts = std::max(item.ticks - tags.start_ticks, last_pts + 1);
      last_pts = pts;
      return writer->write(item.frame, pts, period);
    };
    while (auto item = frames.pop(token)) {
      if (first_error.get()) continue;  // drain, so that the renderer never waits on us
      const auto t0 = Clock::now();
      auto r = encode(*item);
      encode_time.add(ms_since(t0));
      if (!r) first_error.set(r.error());
    }
    if (writer && !first_error.get()) {
      if (auto r = close_part(); !r) first_error.set(r.error());
    }
  });

  // However this thread leaves the loop below (an exception included), the stages see their
  // queues closed and end.
  struct CloseOnExit {
    pipeline::BoundedQueue<TakeSet>& sets;
    pipeline::BoundedQueue<EncodeItem>& frames;
    ~CloseOnExit() {
      frames.close();
      sets.close();
    }
  } close_on_exit{sets, frames};

  // The renderer, on this thread.
  struct Shown {
    std::uint64_t index = 0;
    cv::Mat frame;
  };
  std::optional<Shown> shown;
  std::optional<TakeSet> prelude;  // the last complete set before `resume`, rendered if needed
  std::optional<std::pair<std::uint64_t, std::uint64_t>> last_time;  // (index, time_ns)
  std::optional<TakeSet> ahead;
  bool sets_done = false;
  bool type_known = false;
  pipeline::RenderResult result;
  cv::Mat left, right;
  std::optional<std::uint64_t> history_key;  // the key set the renderer's reuse started at
  double reused_sum = 0;
  std::uint64_t reused_count = 0;
  const auto render_set = [&](const TakeSet& s) -> Result<cv::Mat> {
    if (history_key != key_of(s.index)) {
      renderer.forget_history();
      history_key = key_of(s.index);
    }
    auto t0 = Clock::now();
    auto r = renderer.render(s.frames, result);
    report.render_ms += ms_since(t0);
    if (r) {
      reused_sum += result.flow_usage.reused_fraction;
      ++reused_count;
    }
    if (!r) {
      const Error& e = r.error();
      return fail(
          fmt::format("{}: set {} (sequence {})", take.location.dir.string(), s.index, s.sequence),
          e.where.empty() ? e.reason : e.where + ": " + e.reason);
    }
    t0 = Clock::now();
    cv::Mat stereo;
    if (equirect) {
      equirect->project(result.slices[0], left);
      equirect->project(result.slices[1], right);
      cv::vconcat(left, right, stereo);
    } else {
      cv::vconcat(result.slices[0], result.slices[1], stereo);
    }
    report.project_ms += ms_since(t0);
    report.bits = stereo.depth() == CV_16U ? 16 : 8;
    report.channels = stereo.channels();
    return stereo;
  };
  const auto ticks_of = [&](std::uint64_t time_ns) {
    const double s = (static_cast<double>(time_ns) - static_cast<double>(take.first_time_ns)) / 1e9;
    return static_cast<std::int64_t>(std::llround(s * kVideoTicksPerSecond));
  };
  // A set before `resume` rendered as one run rendered it: the complete sets since its key
  // set first (read again: only a run that starts on lost sets repeats one from before the key
  // set of its start, whose sets it did not render on the way).
  const auto render_as_one_run = [&](const TakeSet& p) -> Result<cv::Mat> {
    if (history_key != key_of(p.index) && key_of(p.index) < p.index) {
      std::optional<Error> failed;
      auto r = read_sets(take, key_of(p.index), p.index, [&](TakeSet&& s) {
        if (!s.complete()) return true;
        auto done = render_set(s);
        if (!done) failed = done.error();
        ++report.warmed;
        return done.has_value();
      });
      if (!r) return tl::unexpected(r.error());
      if (failed) return tl::unexpected(*failed);
    }
    return render_set(p);
  };
  std::optional<Error> error;
  for (std::uint64_t i = resume; i < o.range.end && !error; ++i) {
    if (stop.load(std::memory_order_relaxed)) {
      report.interrupted = true;
      break;
    }
    if (auto e = first_error.get()) {
      error = e;
      break;
    }
    // The sets up to i: those before `resume` only tell what a repeat would show.
    while (!sets_done && (!ahead || ahead->index < i)) {
      if (ahead) {
        if (ahead->index >= read_from && ahead->index < resume) {
          last_time = std::pair{ahead->index, ahead->time_ns};
          if (ahead->complete() && key_every > 1 && ahead->index >= key_of(resume)) {
            // The sets since the key set: the reuse of the first output sets, as in one run.
            auto rendered = render_set(*ahead);
            if (!rendered) {
              error = rendered.error();
              break;
            }
            shown = Shown{ahead->index, *rendered};
            prelude.reset();
            ++report.warmed;
          } else if (ahead->complete()) {
            prelude = std::move(*ahead);
          }
        }
        ahead.reset();
      }
      ahead = sets.pop();
      if (!ahead) sets_done = true;
      if (ahead && !type_known) {
        // The output's type is the frames' (a black frame before any render has it too).
        for (const cv::Mat& f : ahead->frames) {
          if (f.empty()) continue;
          report.bits = f.depth() == CV_16U ? 16 : 8;
          report.channels = f.channels();
          type_known = true;
          break;
        }
      }
    }
    if (error) break;
    cv::Mat frame;
    std::int64_t ticks = 0;
    std::optional<std::string> why_not;
    if (ahead && ahead->index == i) {
      last_time = std::pair{i, ahead->time_ns};
      ticks = ticks_of(ahead->time_ns);
      if (ahead->complete()) {
        auto rendered = render_set(*ahead);
        if (!rendered) {
          error = rendered.error();
          break;
        }
        frame = *rendered;
        shown = Shown{i, frame};
        prelude.reset();
        ++report.rendered;
      } else {
        std::string ids;
        for (const auto& id : ahead->missing(take.rig)) ids += (ids.empty() ? "" : ", ") + id;
        why_not = "no frame of " + ids;
      }
      ahead.reset();
    } else {
      why_not = "lost in the take";
      if (last_time && i - last_time->first <= kRepeatWindow) {
        ticks = ticks_of(last_time->second) +
                static_cast<std::int64_t>(std::llround(static_cast<double>(i - last_time->first) *
                                                       take.period_s * kVideoTicksPerSecond));
      } else {
        ticks = static_cast<std::int64_t>(
            std::llround(static_cast<double>(i) * take.period_s * kVideoTicksPerSecond));
      }
    }
    if (why_not) {
      if (!shown && prelude) {
        auto rendered = render_as_one_run(*prelude);
        if (!rendered) {
          error = rendered.error();
          break;
        }
        shown = Shown{prelude->index, *rendered};
        prelude.reset();
      }
      RepeatedSet rep{i, *why_not, std::nullopt};
      if (shown && i - shown->index <= kRepeatWindow) {
        frame = shown->frame;
        rep.shows = shown->index;
      } else {
        frame = cv::Mat::zeros(report.frame_height, report.frame_width,
                               CV_MAKETYPE(report.bits == 16 ? CV_16U : CV_8U, report.channels));
        ++report.black;
      }
      ++report.repeated;
      report.repeats.push_back(std::move(rep));
    }
    ++report.frames;
    if (frames.push(EncodeItem{i, ticks, frame}) != pipeline::PushResult::ok) break;
    if (progress) {
      const double s = ms_since(pipeline_start) / 1e3;
      progress({i + 1 - o.range.first, o.range.size(),
                s > 0 ? static_cast<double>(report.frames) / s : 0});
    }
  }
  frames.close();  // the encoder drains what is queued
  sets.close();
  reader.join();
  encoder.join();
  report.pipeline_ms = ms_since(pipeline_start);
  report.read_ms = read_time.ms.load();
  report.encode_ms = encode_time.ms.load();
  if (!error) error = first_error.get();
  if (error) return tl::unexpected(*error);

  report.reused_fraction = reused_count > 0 ? reused_sum / static_cast<double>(reused_count) : 0;
  report.complete = !report.interrupted;
  if (o.video) {
    // Join what is done: the whole video, or (stopped) a playable file of what was done.
    std::vector<fs::path> parts = done_parts;
    std::sort(parts.begin(), parts.end());
    if (short_part) parts.push_back(*short_part);
    report.parts = parts.size();
    if (!parts.empty()) {
      const auto t0 = Clock::now();
      auto merged = merge_videos(parts, o.video->file, true);
      if (!merged) return tl::unexpected(merged.error());
      report.join_ms = ms_since(t0);
    }
  }
  if (report.complete) {
    if (o.video) {
      for (const fs::path& p : done_parts) fs::remove(p, ec);
    }
    if (auto w = write_text_atomically(
            state_file, json{{"fingerprint", o.fingerprint}, {"complete", true}}.dump(2) + "\n");
        !w) {
      return tl::unexpected(w.error());
    }
  }
  report.wall_ms = ms_since(started);
  return report;
}

}  // namespace omnicap::render
