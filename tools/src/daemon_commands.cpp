// The commands that drive a running omnicapd over its control API (daemon/api_server.h), through
// its client (daemon/api_client.h):
// omnicap status, omnicap record start|stop, omnicap set, omnicap snapshot. Each takes --api URL
// (default $OMNICAP_API, else http://127.0.0.1:8741) and --token (default $OMNICAP_API_TOKEN,
// needed only from another host). A request the daemon refuses (4xx) exits 2 with its reason;
// a daemon that cannot be reached, or fails (5xx), exits 1.

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "api_args.h"
#include "cli.h"

namespace omnicap::cli {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

std::string or_dash(const json& v, const char* format = "{:.1f}") {
  if (v.is_null()) return "-";
  if (v.is_number()) return fmt::format(fmt::runtime(format), v.get<double>());
  return v.is_string() ? v.get<std::string>() : v.dump();
}

void print_status(const ApiArgs& a, const json& s) {
  std::string head = fmt::format("omnicapd at {}: {}", a.url, s["state"].get<std::string>());
  if (!s["fault"].is_null()) head += " (" + s["fault"].get<std::string>() + ")";
  fmt::print("{}\n", head);
  const json& rec = s["recorder"];
  if (!rec["take"].is_null()) {
    const json& t = rec["take"];
    fmt::print("take {}: {:.1f} s, {} sets, {:.1f} MB, {:.1f} MB/s, {} sets lost -> {}\n",
               t["name"].get<std::string>(), t["seconds"].get<double>(),
               t["sets_written"].get<std::uint64_t>(), t["bytes_written"].get<double>() / 1e6,
               rec["mb_per_s"].get<double>(), t["sets_lost"].get<std::uint64_t>(),
               t["path"].get<std::string>());
  }
  fmt::print("recording dir {} ({:.2f} GB free)\n", rec["dir"].get<std::string>(),
             rec["free_bytes"].get<double>() / 1e9);
  const json& sets = s["sets"];
  fmt::print("rig {} ({} cameras): {} sets ({} incomplete), skew p50 {:.3f} ms, p99 {:.3f} ms\n",
             s["rig"]["name"].get<std::string>(), s["rig"]["cameras"].get<int>(),
             sets["count"].get<std::uint64_t>(), sets["incomplete"].get<std::uint64_t>(),
             sets["skew_p50_ms"].get<double>(), sets["skew_p99_ms"].get<double>());
  fmt::print("{:<12} {:<7} {:<13} {:>6} {:>9} {:>6} {:>7}\n", "camera", "driver", "state", "fps",
             "frames", "drops", "temp_C");
  for (const json& c : s["cameras"]) {
    fmt::print("{:<12} {:<7} {:<13} {:>6.1f} {:>9} {:>6} {:>7}\n", c["id"].get<std::string>(),
               c["driver"].get<std::string>(), c["state"].get<std::string>(),
               c["fps"].get<double>(), c["frames"].get<std::uint64_t>(),
               c["drops"].get<std::uint64_t>(), or_dash(c["temperature_c"]));
  }
  const json& p = s["preview"];
  if (p["enabled"].get<bool>()) {
    fmt::print("preview {}x{}, {} panoramas, latency {} ms{}\n", p["width"].get<int>(),
               p["height"].get<int>(), p["renders"].get<std::uint64_t>(),
               or_dash(s["pipeline"]["latency_ms"]),
               p["error"].is_null() ? "" : " (" + p["error"].get<std::string>() + ")");
  } else {
    fmt::print("preview off\n");
  }
}

}  // namespace

void add_daemon_commands(CLI::App& app) {
  {
    auto a = std::make_shared<ApiArgs>();
    CLI::App* cmd = app.add_subcommand(
        "status", "The running daemon (omnicapd): its state, each camera, the sets, the take");
    add_api_options(cmd, *a, true);
    cmd->callback([a] {
      const std::string body = body_or_throw(*a, api_client(*a).status());
      if (a->json) {
        std::cout << body;
        return;
      }
      print_status(*a, json::parse(body));
    });
  }
  {
    auto a = std::make_shared<ApiArgs>();
    auto camera = std::make_shared<std::string>();
    auto feature = std::make_shared<std::string>();
    auto value = std::make_shared<std::string>();
    CLI::App* cmd = app.add_subcommand(
        "set", "Set a GenICam feature of one of the daemon's cameras now (Aravis cameras)");
    cmd->add_option("CAMERA", *camera, "Camera id (the rig's)")->required();
    cmd->add_option("FEATURE", *feature, "Feature name (e.g. ExposureTime)")->required();
    cmd->add_option("VALUE", *value, "Its value, as text")->required();
    add_api_options(cmd, *a, true);
    cmd->callback([a, camera, feature, value] {
      const std::string body =
          body_or_throw(*a, api_client(*a).set_feature(*camera, *feature, *value));
      if (a->json) {
        std::cout << body;
        return;
      }
      const json j = json::parse(body);
      fmt::print("{}: {} = {}\n", j["camera"].get<std::string>(), j["name"].get<std::string>(),
                 j["value"].get<std::string>());
    });
  }
  {
    auto a = std::make_shared<ApiArgs>();
    auto file = std::make_shared<std::string>();
    CLI::App* cmd = app.add_subcommand(
        "snapshot",
        "Save the daemon's latest preview panorama (left eye on top, right below) as PNG or "
        "JPEG, by FILE's extension");
    cmd->add_option("FILE", *file, "Where to write it: .png, .jpg or .jpeg")->required();
    add_api_options(cmd, *a, false);
    cmd->callback([a, file] {
      const std::string ext = fs::path(*file).extension().string();
      if (ext != ".png" && ext != ".jpg" && ext != ".jpeg") {
        throw BadInput(fmt::format("{}: the file must end in .png, .jpg or .jpeg", *file));
      }
      // Checked before asking the daemon: a folder that is not there is the user's to fix.
      const fs::path parent = fs::path(*file).parent_path();
      std::error_code ec;
      if (!parent.empty() && !fs::is_directory(parent, ec)) {
        throw BadInput(fmt::format("{}: cannot write: the folder {} {}", *file, parent.string(),
                                   fs::exists(parent, ec) ? "is not a folder" : "does not exist"));
      }
      const std::string body =
          body_or_throw(*a, api_client(*a).snapshot(ext == ".png" ? "png" : "jpg"));
      // Written beside and renamed: no half image under the name.
      const fs::path tmp = fs::path(*file).concat(".partial");
      {
        std::ofstream out(tmp, std::ios::binary);
        if (!out) {
          throw CommandFailed(
              fmt::format("{}: cannot write: {}", tmp.string(), std::strerror(errno)));
        }
        out.write(body.data(), static_cast<std::streamsize>(body.size()));
        out.close();
        if (!out) {
          const int err = errno;
          fs::remove(tmp, ec);
          throw CommandFailed(fmt::format("{}: cannot write: {}", tmp.string(),
                                          err != 0 ? std::strerror(err) : "write failed"));
        }
      }
      fs::rename(tmp, *file, ec);
      if (ec) throw CommandFailed(fmt::format("{}: cannot write: {}", *file, ec.message()));
      fmt::print("{}: {} bytes\n", *file, body.size());
    });
  }
}

void add_record_control_commands(CLI::App& record) {
  {
    auto a = std::make_shared<ApiArgs>();
    auto name = std::make_shared<std::string>();
    CLI::App* cmd = record.add_subcommand(
        "start", "Tell the running daemon to record a take NAME (into its recording directory)");
    cmd->add_option("NAME", *name, "Take name: letters, digits, '_' and '-'")->required();
    add_api_options(cmd, *a, true);
    cmd->callback([a, name] {
      const std::string body = body_or_throw(*a, api_client(*a).start_recording(*name));
      if (a->json) {
        std::cout << body;
        return;
      }
      const json j = json::parse(body);
      fmt::print("recording take {} into {}\n", j["take"].get<std::string>(),
                 j["path"].get<std::string>());
    });
  }
  {
    auto a = std::make_shared<ApiArgs>();
    CLI::App* cmd = record.add_subcommand("stop", "Tell the running daemon to close its take");
    add_api_options(cmd, *a, true);
    cmd->callback([a] {
      const std::string body = body_or_throw(*a, api_client(*a).stop_recording());
      if (a->json) {
        std::cout << body;
        return;
      }
      const json j = json::parse(body);
      fmt::print("take {} closed: {:.1f} s, {} sets, {:.1f} MB, {} sets lost -> {}\n",
                 j["take"].get<std::string>(), j["seconds"].get<double>(),
                 j.value("sets_written", std::uint64_t{0}), j.value("bytes_written", 0.0) / 1e6,
                 j.value("sets_lost", std::uint64_t{0}), j["path"].get<std::string>());
      if (j.value("failed", false)) {
        throw CommandFailed("the take was not written whole: " + j.value("error", std::string()));
      }
    });
  }
}

}  // namespace omnicap::cli
