#include "omnicap/farm/slurm.h"

#include <fcntl.h>
#include <poll.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstring>

#include <fmt/format.h>

extern char** environ;

namespace omnicap::farm {

namespace fs = std::filesystem;

namespace {

/// Closes a descriptor when it goes.
struct Fd {
  int fd = -1;
  Fd() = default;
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  ~Fd() { reset(); }
  void reset() {
    if (fd >= 0) ::close(fd);
    fd = -1;
  }
};

std::string_view trim(std::string_view s) {
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front()))) s.remove_prefix(1);
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.remove_suffix(1);
  return s;
}

/// The value of `key=` among a scontrol line's space-separated key=value words, or empty.
std::string_view value_of(std::string_view line, std::string_view key) {
  std::size_t at = 0;
  while (at < line.size()) {
    const std::size_t end = std::min(line.find(' ', at), line.size());
    const std::string_view word = line.substr(at, end - at);
    if (word.size() > key.size() && word.substr(0, key.size()) == key && word[key.size()] == '=') {
      return word.substr(key.size() + 1);
    }
    at = end + 1;
  }
  return {};
}

std::optional<std::uint64_t> number(std::string_view s) {
  if (s.empty() || s.size() > 18) return std::nullopt;
  std::uint64_t v = 0;
  for (char c : s) {
    if (c < '0' || c > '9') return std::nullopt;
    v = v * 10 + static_cast<std::uint64_t>(c - '0');
  }
  return v;
}

/// "0-3,5,7-9%2" (a pending array's tasks; %N the array's limit) as indices.
std::vector<std::uint64_t> task_list(std::string_view text) {
  std::vector<std::uint64_t> tasks;
  text = text.substr(0, text.find('%'));
  while (!text.empty()) {
    const std::size_t comma = std::min(text.find(','), text.size());
    const std::string_view item = text.substr(0, comma);
    const std::size_t dash = item.find('-');
    const auto a = number(item.substr(0, dash));
    const auto b = dash == std::string_view::npos ? a : number(item.substr(dash + 1));
    if (a && b && *a <= *b && *b - *a < 1000000) {
      for (std::uint64_t i = *a; i <= *b; ++i) tasks.push_back(i);
    }
    text.remove_prefix(std::min(comma + 1, text.size()));
  }
  return tasks;
}

}  // namespace

Result<ProgramResult> run_program(const fs::path& program, const std::vector<std::string>& args) {
  std::array<Fd, 2> out_pipe, err_pipe;
  const auto make_pipe = [](std::array<Fd, 2>& p) {
    int fds[2];
    if (::pipe2(fds, O_CLOEXEC) != 0) return false;
    p[0].fd = fds[0];
    p[1].fd = fds[1];
    return true;
  };
  if (!make_pipe(out_pipe) || !make_pipe(err_pipe))
    return fail(program.string(), fmt::format("cannot start: {}", std::strerror(errno)));
  posix_spawn_file_actions_t actions;
  ::posix_spawn_file_actions_init(&actions);
  ::posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  ::posix_spawn_file_actions_adddup2(&actions, out_pipe[1].fd, 1);
  ::posix_spawn_file_actions_adddup2(&actions, err_pipe[1].fd, 2);
  std::vector<char*> argv;
  const std::string path = program.string();
  argv.push_back(const_cast<char*>(path.c_str()));
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  pid_t pid = 0;
  const int spawned = ::posix_spawn(&pid, path.c_str(), &actions, nullptr, argv.data(), environ);
  ::posix_spawn_file_actions_destroy(&actions);
  out_pipe[1].reset();
  err_pipe[1].reset();
  if (spawned != 0)
    return fail(program.string(), fmt::format("cannot start: {}", std::strerror(spawned)));

  // Both pipes read as they fill: a program that writes much to one must not block on it.
  ProgramResult result;
  std::array<pollfd, 2> polled = {pollfd{out_pipe[0].fd, POLLIN, 0},
                                  pollfd{err_pipe[0].fd, POLLIN, 0}};
  std::array<std::string*, 2> into = {&result.out, &result.err};
  int open = 2;
  while (open > 0) {
    if (::poll(polled.data(), polled.size(), -1) < 0) {
      if (errno == EINTR) continue;
      break;
    }
    for (std::size_t i = 0; i < polled.size(); ++i) {
      if (polled[i].fd < 0 || polled[i].revents == 0) continue;
      char buffer[4096];
      const ssize_t n = ::read(polled[i].fd, buffer, sizeof buffer);
      if (n > 0) {
        into[i]->append(buffer, static_cast<std::size_t>(n));
      } else if (n == 0 || errno != EINTR) {
        polled[i].fd = -1;
        --open;
      }
    }
  }
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return result;
}

std::optional<fs::path> find_on_path(std::string_view name, std::string_view path) {
  while (true) {
    const std::size_t colon = std::min(path.find(':'), path.size());
    const std::string_view dir = path.substr(0, colon);
    const fs::path candidate = fs::path(dir.empty() ? "." : std::string(dir)) / std::string(name);
    if (::access(candidate.c_str(), X_OK) == 0 && !fs::is_directory(candidate)) return candidate;
    if (colon >= path.size()) return std::nullopt;
    path.remove_prefix(colon + 1);
  }
}

bool is_final_state(std::string_view state) {
  return !(state == "PENDING" || state == "RUNNING" || state == "CONFIGURING" ||
           state == "COMPLETING" || state == "REQUEUED" || state == "RESIZING" ||
           state == "SUSPENDED" || state == "STAGE_OUT" || state == "SIGNALING" ||
           state == "REQUEUE_HOLD" || state == "REQUEUE_FED" || state == "RESV_DEL_HOLD" ||
           state == "STOPPED" || state == "SPECIAL_EXIT");
}

TaskStates parse_array_states(std::string_view output, std::string_view array_job) {
  TaskStates states;
  while (!output.empty()) {
    const std::size_t nl = std::min(output.find('\n'), output.size());
    const std::string_view line = output.substr(0, nl);
    output.remove_prefix(std::min(nl + 1, output.size()));
    if (value_of(line, "ArrayJobId") != array_job) continue;
    const std::string_view state = value_of(line, "JobState");
    if (state.empty()) continue;
    for (std::uint64_t task : task_list(value_of(line, "ArrayTaskId")))
      states[task] = std::string(state);
  }
  return states;
}

std::optional<std::string> parse_job_state(std::string_view output, std::string_view job) {
  while (!output.empty()) {
    const std::size_t nl = std::min(output.find('\n'), output.size());
    const std::string_view line = output.substr(0, nl);
    output.remove_prefix(std::min(nl + 1, output.size()));
    if (value_of(line, "JobId") == job) {
      const std::string_view state = value_of(line, "JobState");
      if (!state.empty()) return std::string(state);
    }
  }
  return std::nullopt;
}

Result<Slurm> Slurm::find(std::string_view path) {
  Slurm slurm;
  for (auto [name, into] :
       {std::pair{"sbatch", &slurm.sbatch_}, std::pair{"scontrol", &slurm.scontrol_},
        std::pair{"scancel", &slurm.scancel_}}) {
    const auto found = find_on_path(name, path);
    if (!found) {
      return fail(name, fmt::format("not found on PATH ({}): the farm commands run where Slurm's "
                                    "client commands are (Debian: apt-get install slurm-client, "
                                    "and the cluster's slurm.conf), for example its login node; "
                                    "`farm submit --dry-run` writes the scripts anywhere",
                                    path));
    }
    *into = *found;
  }
  return slurm;
}

Result<std::string> Slurm::submit(const fs::path& script,
                                  const std::vector<std::string>& args) const {
  std::vector<std::string> argv = {"--parsable"};
  argv.insert(argv.end(), args.begin(), args.end());
  argv.push_back(script.string());
  auto r = run_program(sbatch_, argv);
  if (!r) return tl::unexpected(r.error());
  if (r->exit_code != 0) {
    return fail(fmt::format("sbatch {}", script.string()),
                fmt::format("exit {}: {}", r->exit_code, trim(r->err)));
  }
  // --parsable: "JOBID" or "JOBID;CLUSTER".
  std::string_view id = trim(r->out);
  id = id.substr(0, id.find(';'));
  if (!number(id)) {
    return fail(fmt::format("sbatch {}", script.string()),
                fmt::format("answered '{}', not a job id", trim(r->out)));
  }
  return std::string(id);
}

Result<std::string> Slurm::show_job(const std::string& job) const {
  auto r = run_program(scontrol_, {"--oneliner", "show", "job", job});
  if (!r) return tl::unexpected(r.error());
  if (r->exit_code != 0) {
    // A job the controller has forgotten (MinJobAge) is no error: it is no longer known.
    if (r->err.find("Invalid job id") != std::string::npos) return std::string();
    return fail(fmt::format("scontrol show job {}", job),
                fmt::format("exit {}: {}", r->exit_code, trim(r->err)));
  }
  return std::move(r->out);
}

Result<TaskStates> Slurm::array_states(const std::string& job) const {
  auto out = show_job(job);
  if (!out) return tl::unexpected(out.error());
  return parse_array_states(*out, job);
}

Result<std::optional<std::string>> Slurm::job_state(const std::string& job) const {
  auto out = show_job(job);
  if (!out) return tl::unexpected(out.error());
  return parse_job_state(*out, job);
}

Result<void> Slurm::cancel(const std::string& job) const {
  auto r = run_program(scancel_, {job});
  if (!r) return tl::unexpected(r.error());
  if (r->exit_code != 0)
    return fail(fmt::format("scancel {}", job),
                fmt::format("exit {}: {}", r->exit_code, trim(r->err)));
  return {};
}

}  // namespace omnicap::farm
