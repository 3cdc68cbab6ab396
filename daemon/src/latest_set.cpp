// The daemon core's newest complete set at full resolution (daemon.h's latest_set(), GET
// /sets/latest.tar): copied out of the ring's "sets" mailbox under the control mutex, encoded as
// a set archive (record/set_archive.h) once, on the first caller's thread.

#include <algorithm>
#include <chrono>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "daemon_parts.h"
#include "omnicap/pipeline/capture_session.h"
#include "omnicap/record/set_archive.h"

namespace omnicap::daemon {

// A complete set copied out of the ring, and its archive once a client asked for it.
struct Daemon::GrabbedSet {
  std::uint64_t sequence = 0;
  record::SetArchive archive;  // its frames are dropped once encoded
  std::once_flag encoded;
  std::string tar;
  std::string error;  // the encoding failed
};

Reply<std::shared_ptr<Daemon::GrabbedSet>> Daemon::grab(const pipeline::RigFrameSet& set) const {
  auto g = std::make_shared<GrabbedSet>();
  g->sequence = set.sequence();
  g->archive.rig = rig_.name;
  g->archive.sequence = set.sequence();
  g->archive.time_ns = set.time_ns();
  g->archive.skew_ns = set.skew_ns();
  g->archive.unix_time_s = std::chrono::duration_cast<std::chrono::seconds>(
                               std::chrono::system_clock::now().time_since_epoch())
                               .count();
  for (std::size_t i = 0; i < set.camera_count(); ++i) {
    const pipeline::SetMember& m = set[i];
    const std::string id = i < rig_.cameras.size() ? rig_.cameras[i].id : std::to_string(i);
    if (m.status != pipeline::MemberStatus::present || !m.frame) {
      return tl::unexpected(
          Refused{Refusal::failed, fmt::format("set {}: no frame of {}", g->sequence, id)});
    }
    const drivers::FrameInfo& info = m.frame.info();
    const std::size_t row =
        static_cast<std::size_t>(info.width) * drivers::bytes_per_pixel(info.pixel_format);
    const std::size_t stride = static_cast<std::size_t>(info.stride);
    if (info.width <= 0 || info.height <= 0 || stride < row ||
        m.frame.data().size() < stride * static_cast<std::size_t>(info.height - 1) + row) {
      return tl::unexpected(
          Refused{Refusal::failed,
                  fmt::format("set {}: {}'s frame ({}x{}, stride {}) has {} bytes", g->sequence, id,
                              info.width, info.height, info.stride, m.frame.data().size())});
    }
    int type = CV_8UC1;
    if (info.pixel_format == drivers::PixelFormat::mono16) type = CV_16UC1;
    if (info.pixel_format == drivers::PixelFormat::rgb8) type = CV_8UC3;
    // The ring's frames are immutable: the view is only read (const_cast for cv::Mat).
    const cv::Mat view(info.height, info.width, type,
                       const_cast<std::byte*>(m.frame.data().data()),  // NOLINT
                       stride);
    record::SetArchiveFrame f;
    f.camera = id;
    f.pixel_format = info.pixel_format;
    if (info.pixel_format == drivers::PixelFormat::rgb8) {
      cv::cvtColor(view, f.image, cv::COLOR_RGB2BGR);  // OpenCV's order; the PNG holds RGB
    } else {
      view.copyTo(f.image);
    }
    f.frame_id = info.frame_id;
    f.trigger_sequence = info.trigger_sequence;
    f.device_timestamp_ns = info.device_timestamp_ns;
    f.host_timestamp_ns = info.host_timestamp_ns;
    f.rig_time_ns = m.rig_time_ns;
    g->archive.frames.push_back(std::move(f));
  }
  return g;
}

std::string Daemon::why_no_complete_set() const {
  const pipeline::RingStats st = session_->ring().stats();
  const std::uint64_t published = st.sets_complete + st.sets_incomplete + st.sets_cut_at_start;
  if (published == 0) {
    return "the cameras stream, but the ring has published no set yet (try again in a second)";
  }
  std::vector<std::string> missing;
  for (const pipeline::CameraStats& c : st.cameras) {
    if (c.missing_in_sets == 0) continue;  // the take's edges (not started yet) are no loss
    const auto most = std::max_element(c.missing_by_status.begin(), c.missing_by_status.end()) -
                      c.missing_by_status.begin();
    missing.push_back(fmt::format("{} ({} sets, mostly {})", c.id, c.missing_in_sets,
                                  pipeline::to_string(static_cast<pipeline::MemberStatus>(most))));
  }
  if (missing.empty()) {
    return fmt::format(
        "none of the {} sets published is complete: the cameras were still "
        "starting (try again in a second)",
        published);
  }
  std::string cams;
  for (std::size_t i = 0; i < missing.size() && i < 8; ++i) {
    cams += (i == 0 ? "" : ", ") + missing[i];
  }
  if (missing.size() > 8) cams += fmt::format(" and {} more", missing.size() - 8);
  return fmt::format("none of the {} sets published is complete; missing: {}", published, cams);
}

Reply<Daemon::SetArchiveReply> Daemon::latest_set(std::optional<std::uint64_t> after,
                                                  std::chrono::milliseconds wait) {
  const auto until = Clock::now() + wait;
  for (;;) {
    const bool last = Clock::now() >= until;  // the last look
    std::shared_ptr<GrabbedSet> newest;
    std::string why_none;
    {
      std::lock_guard<std::mutex> lock(control_);
      const DaemonState s = state_.load();
      if ((s != DaemonState::streaming && s != DaemonState::recording) || !session_) {
        return tl::unexpected(
            Refused{Refusal::unavailable,
                    fmt::format("no sets: the cameras are not streaming (the daemon is {}{})",
                                to_string(s), fault_.empty() ? "" : ": " + fault_)});
      }
      // The mailbox holds the newest complete set not taken yet: copied out here and let go at
      // once, so the ring has its slot and the cameras their buffers back.
      if (std::optional<pipeline::SetRef> set = session_->ring().latest(kSetsConsumer).take()) {
        if ((*set)->complete()) {
          auto g = grab(**set);
          set->reset();
          if (!g) return tl::unexpected(g.error());
          grabbed_ = std::move(*g);
        }
      }
      newest = grabbed_;
      if (!newest && last) why_none = why_no_complete_set();
    }
    if (newest && (!after || newest->sequence > *after)) {
      std::call_once(newest->encoded, [&] {
        auto tar = record::write_set_archive(newest->archive);
        if (tar) {
          newest->tar = std::move(*tar);
        } else {
          newest->error = tar.error().message();
        }
        newest->archive.frames.clear();  // the archive holds them now
      });
      if (!newest->error.empty()) {
        return tl::unexpected(Refused{
            Refusal::failed,
            fmt::format("set {}: cannot make its archive: {}", newest->sequence, newest->error)});
      }
      return SetArchiveReply{newest->sequence,
                             std::shared_ptr<const std::string>(newest, &newest->tar)};
    }
    if (last) {
      if (!newest)
        return tl::unexpected(Refused{Refusal::unavailable, "no complete set yet: " + why_none});
      return tl::unexpected(Refused{
          Refusal::unavailable,
          fmt::format("no set newer than {} came within {} ms (the newest complete set is {})",
                      *after, wait.count(), newest->sequence)});
    }
    std::this_thread::sleep_for(
        std::min<Clock::duration>(std::chrono::milliseconds(10), until - Clock::now()));
  }
}

}  // namespace omnicap::daemon
