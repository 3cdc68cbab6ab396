#pragma once
// A real one-node Slurm cluster for the farm tests (issue 29): munged, slurmctld and slurmd
// (Debian's slurm-wlm, installed by scripts/install-deps) started by the test as its own child
// processes, on this machine (localhost, 2 CPUs), with a generated slurm.conf and munge key in a
// folder under the build folder, on free ports, and stopped afterwards: no system service is
// used or left behind. Slurm's clients (sbatch, scontrol, sinfo, the omnicap farm commands the
// tests run) find it through SLURM_CONF, which start() sets for this process and its children.
//
// Root runs it all here (SlurmUser=root), as on a CI machine; proctrack/linuxproc and
// task/none need no cgroups or systemd.

#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "support/process.h"
#include "support/wait.h"

namespace omnicap::test {

class SlurmCluster {
 public:
  explicit SlurmCluster(std::filesystem::path dir) : dir_(std::move(dir)) {}
  SlurmCluster(const SlurmCluster&) = delete;
  SlurmCluster& operator=(const SlurmCluster&) = delete;
  ~SlurmCluster() {
    stop();
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);  // its logs' ends are in any failure's message
  }

  /// Starts the daemons and waits until the node takes jobs. Empty on success, else why not
  /// (the program missing, a daemon that exited, its log's end).
  std::string start() {
    namespace fs = std::filesystem;
    for (const char* program : {"/usr/sbin/munged", "/usr/sbin/slurmctld", "/usr/sbin/slurmd",
                                "/usr/bin/sbatch", "/usr/bin/scontrol", "/usr/bin/sinfo"}) {
      if (::access(program, X_OK) != 0) {
        return fmt::format(
            "{} is missing: scripts/install-deps installs Slurm (slurmctld, "
            "slurmd, slurm-client) and munge",
            program);
      }
    }
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "state");
    fs::create_directories(dir_ / "spool");
    // munge: a key of its own (1024 random bytes, owner read only, as munged demands).
    {
      std::random_device random;
      std::ofstream key(dir_ / "munge.key", std::ios::binary);
      for (int i = 0; i < 1024; ++i) key.put(static_cast<char>(random() & 0xff));
    }
    fs::permissions(dir_ / "munge.key", fs::perms::owner_read);
    socket_ = (dir_ / "munge.socket").string();
    munged_ = spawn({"/usr/sbin/munged", "-F", "--force", "--key-file=" + path("munge.key"),
                     "--socket=" + socket_, "--pid-file=" + path("munged.pid"),
                     "--log-file=" + path("munged.log"), "--seed-file=" + path("munged.seed")},
                    "munged.out");
    if (!wait_until([&] { return fs::exists(socket_); }, std::chrono::seconds(10)))
      return "munged did not start: " + tail("munged.log") + tail("munged.out");

    conf_ = path("slurm.conf");
    const int controller_port = free_port();
    const int node_port = free_port();
    if (controller_port == 0 || node_port == 0) return "no free TCP port on 127.0.0.1";
    std::ofstream(conf_) << fmt::format(
        "ClusterName=omnicaptest\n"
        "SlurmctldHost=localhost(127.0.0.1)\n"
        "AuthType=auth/munge\nAuthInfo=socket={0}\nCredType=cred/munge\n"
        "SlurmUser=root\nSlurmdUser=root\n"
        "SlurmctldPort={1}\nSlurmdPort={2}\n"
        "StateSaveLocation={3}/state\nSlurmdSpoolDir={3}/spool\n"
        "SlurmctldPidFile={3}/slurmctld.pid\nSlurmdPidFile={3}/slurmd.pid\n"
        "SlurmctldLogFile={3}/slurmctld.log\nSlurmdLogFile={3}/slurmd.log\n"
        "ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\n"
        "SchedulerType=sched/backfill\nSelectType=select/cons_tres\n"
        "SelectTypeParameters=CR_CPU\nReturnToService=2\nMpiDefault=none\n"
        "JobCompType=jobcomp/none\nAccountingStorageType=accounting_storage/none\n"
        // A cancelled task's render gets SIGTERM and this long to stop cleanly.
        "KillWait=10\n"
        "NodeName=localhost NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN\n"
        "PartitionName=test Nodes=localhost Default=YES MaxTime=INFINITE State=UP\n",
        socket_, controller_port, node_port, dir_.string());
    ::setenv("SLURM_CONF", conf_.c_str(), 1);
    slurmctld_ = spawn({"/usr/sbin/slurmctld", "-D", "-f", conf_}, "slurmctld.out");
    slurmd_ = spawn({"/usr/sbin/slurmd", "-D", "-f", conf_, "-N", "localhost"}, "slurmd.out");
    std::string seen;
    const bool idle = wait_until(
        [&] {
          seen = run_process("/usr/bin/sinfo", {"--noheader", "--format=%T"}).out;
          return seen.find("idle") != std::string::npos;
        },
        std::chrono::seconds(60), std::chrono::milliseconds(250));
    if (!idle) {
      return fmt::format("the node is not idle after 60 s (sinfo: '{}'): {}{}", seen,
                         tail("slurmctld.log"), tail("slurmd.log"));
    }
    return "";
  }

  /// Stops slurmd, slurmctld and munged and waits for them.
  void stop() {
    if (slurmctld_ > 0) (void)run_process("/usr/bin/scontrol", {"shutdown"});
    for (pid_t* pid : {&slurmd_, &slurmctld_, &munged_}) {
      if (*pid <= 0) continue;
      int status = 0;
      if (!wait_until([&] { return ::waitpid(*pid, &status, WNOHANG) == *pid; },
                      std::chrono::seconds(10))) {
        ::kill(*pid, SIGKILL);
        ::waitpid(*pid, &status, 0);
      }
      *pid = -1;
    }
  }

  /// The end of one of its logs ("slurmctld.log", "slurmd.log", ...), for a failure's message.
  std::string tail(const std::string& log) const {
    std::ifstream in(dir_ / log);
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (text.size() > 2000) text = text.substr(text.size() - 2000);
    return fmt::format("\n--- {} ---\n{}", log, text);
  }

 private:
  std::string path(const std::string& name) const { return (dir_ / name).string(); }

  /// A daemon in the foreground, as a child: its output into `log` in the folder.
  pid_t spawn(const std::vector<std::string>& argv, const std::string& log) {
    const pid_t pid = ::fork();
    if (pid == 0) {
      // A daemon goes with the test binary, also one that is killed (Slurm's stop on SIGTERM).
      ::prctl(PR_SET_PDEATHSIG, SIGTERM);
      const int out = ::open(path(log).c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      const int null_fd = ::open("/dev/null", O_RDONLY);
      ::dup2(null_fd, 0);
      ::dup2(out, 1);
      ::dup2(out, 2);
      std::vector<char*> args;
      for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
      args.push_back(nullptr);
      ::execv(args[0], args.data());
      ::_exit(127);
    }
    return pid;
  }

  /// A TCP port nothing listens on now (the kernel's choice).
  static int free_port() {
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    addr.sin_port = 0;
    socklen_t size = sizeof addr;
    const bool bound = ::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0 &&
                       ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &size) == 0;
    ::close(fd);
    return bound ? ntohs(addr.sin_port) : 0;
  }

  std::filesystem::path dir_;
  std::string socket_;
  std::string conf_;
  pid_t munged_ = -1;
  pid_t slurmctld_ = -1;
  pid_t slurmd_ = -1;
};

}  // namespace omnicap::test
