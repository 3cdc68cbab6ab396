// The journal's words (daemon_parts.h): for the frames a camera lost between two polls, and for
// a take closed.

#include <string>
#include <vector>

#include <fmt/format.h>

#include "daemon_parts.h"

namespace omnicap::daemon {

std::string loss_report(const pipeline::CameraStats& was, const pipeline::CameraStats& now,
                        double deadline_ms, double tolerance_ms) {
  std::vector<std::string> parts;
  const auto grew = [](std::uint64_t a, std::uint64_t b) { return b > a ? b - a : 0; };
  const auto missing = [&](pipeline::MemberStatus s) {
    const auto k = static_cast<std::size_t>(s);
    return grew(was.missing_by_status[k], now.missing_by_status[k]);
  };
  using S = pipeline::MemberStatus;
  if (const auto n = missing(S::timeout)) {
    parts.push_back(
        fmt::format("{} set(s) published without it after their {:.0f} ms deadline "
                    "(timeout: its frame had not come; a driver thread held back?)",
                    n, deadline_ms));
  }
  if (const auto n = missing(S::lost)) {
    parts.push_back(
        fmt::format("{} set(s) without it: its frame ids skipped them (lost before "
                    "the ring had them: in the camera, the link, or the driver)",
                    n));
  }
  if (const auto n = missing(S::overflow)) {
    parts.push_back(
        fmt::format("{} set(s) without it: dropped at the hand-off (its queue of {} to "
                    "the synchronizer was full)",
                    n, now.queue_capacity));
  }
  if (const auto n = missing(S::skipped)) {
    parts.push_back(fmt::format("{} set(s) without it: it made no frame for them (skipped)", n));
  }
  if (const auto n = missing(S::disconnected)) {
    parts.push_back(fmt::format("{} set(s) without it: disconnected", n));
  }
  if (const auto n = missing(S::rejected)) {
    parts.push_back(
        fmt::format("{} set(s) without it: its frame was off its slot by more than "
                    "{:.1f} ms (rejected)",
                    n, tolerance_ms));
  }
  for (std::size_t k = 0; k < now.driver_lost_by_reason.size(); ++k) {
    const auto n = grew(was.driver_lost_by_reason[k], now.driver_lost_by_reason[k]);
    if (n == 0) continue;
    const auto reason = static_cast<drivers::LossReason>(k);
    if (reason == drivers::LossReason::no_buffer) {
      parts.push_back(
          fmt::format("the driver dropped {} frame(s): no free buffer (all {} held by "
                      "consumers; high water {})",
                      n, now.buffers, now.buffers_high_water));
    } else {
      parts.push_back(
          fmt::format("the driver lost {} frame(s): {}", n, drivers::to_string(reason)));
    }
  }
  if (const auto n = grew(was.id_gaps, now.id_gaps)) {
    parts.push_back(fmt::format("{} frame id(s) missing", n));
  }
  if (const auto n = grew(was.overflow, now.overflow)) {
    parts.push_back(fmt::format("{} frame(s) dropped at the hand-off queue", n));
  }
  if (const auto n = grew(was.late, now.late)) {
    parts.push_back(fmt::format("{} frame(s) came after their set was published (late)", n));
  }
  if (const auto n = grew(was.rejected, now.rejected)) {
    parts.push_back(fmt::format("{} frame(s) rejected", n));
  }
  if (const auto n = grew(was.duplicates, now.duplicates)) {
    parts.push_back(fmt::format("{} duplicate frame(s) for one set", n));
  }
  std::string out;
  for (const std::string& p : parts) out += (out.empty() ? "" : "; ") + p;
  return out;
}

std::string take_summary_text(const TakeSummary& take) {
  std::string text;
  if (take.counts) {
    const TakeCounts& c = *take.counts;
    text = fmt::format(
        "{:.1f} s, {} sets, {} frames, {} bytes in {} segment(s) ({:.1f} MB/s), {} sets lost",
        take.seconds, c.sets_written, c.frames_written, c.bytes_written, c.segments, take.mb_per_s,
        c.sets_lost);
  } else {
    text = fmt::format("{:.1f} s", take.seconds);
  }
  if (take.failed) text += "; failed: " + take.error;
  return text + " -> " + take.path;
}

}  // namespace omnicap::daemon
