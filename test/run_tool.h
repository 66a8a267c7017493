// Runs a built tool as a subprocess with stdout and stderr captured, for the tests of the command-line tools.
#pragma once

#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <ostream>
#include <string>
#include <vector>

namespace vsc_test
{
struct RunResult
{
  int code = -1;        // exit status, or 128 + signal when the tool was killed
  bool signaled = false;
  bool timed_out = false;
  std::string out, err;
  double seconds = 0.0;
  std::string command;
};

inline std::ostream& operator<<(std::ostream& os, const RunResult& r)
{
  return os << "command: " << r.command << "\nexit: " << r.code << (r.signaled ? " (signal)" : "")
            << (r.timed_out ? " (timed out)" : "") << "\n--- stdout ---\n"
            << r.out << "\n--- stderr ---\n"
            << r.err;
}

// Runs `program args...` with stdout and stderr captured separately; kills it after `timeout_s`.
inline RunResult run(const std::string& program, const std::vector<std::string>& args, double timeout_s = 60.0)
{
  RunResult r;
  r.command = program;
  for (const auto& a : args)
    r.command += " '" + a + "'";
  int out_pipe[2], err_pipe[2];
  if (pipe(out_pipe) != 0 || pipe(err_pipe) != 0)
  {
    r.err = "pipe() failed";
    return r;
  }
  const auto start = std::chrono::steady_clock::now();
  const pid_t pid = fork();
  if (pid < 0)
  {
    r.err = "fork() failed";
    return r;
  }
  if (pid == 0)
  {
    dup2(out_pipe[1], STDOUT_FILENO);
    dup2(err_pipe[1], STDERR_FILENO);
    close(out_pipe[0]);
    close(out_pipe[1]);
    close(err_pipe[0]);
    close(err_pipe[1]);
    std::vector<char*> argv;
    argv.push_back(const_cast<char*>(program.c_str()));
    for (const auto& a : args)
      argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(program.c_str(), argv.data());
    _exit(127);
  }
  close(out_pipe[1]);
  close(err_pipe[1]);
  pollfd fds[2] = {{out_pipe[0], POLLIN, 0}, {err_pipe[0], POLLIN, 0}};
  std::string* sinks[2] = {&r.out, &r.err};
  int open_fds = 2;
  char buf[65536];
  while (open_fds > 0)
  {
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (elapsed > timeout_s)
    {
      kill(pid, SIGKILL);
      r.timed_out = true;
      break;
    }
    const int ready = poll(fds, 2, 200);
    if (ready < 0 && errno != EINTR)
      break;
    for (int i = 0; i < 2; ++i)
    {
      if (fds[i].fd < 0 || !(fds[i].revents & (POLLIN | POLLHUP | POLLERR)))
        continue;
      const ssize_t n = read(fds[i].fd, buf, sizeof(buf));
      if (n > 0)
        sinks[i]->append(buf, static_cast<std::size_t>(n));
      else if (n == 0 || errno != EINTR)
      {
        close(fds[i].fd);
        fds[i].fd = -1;
        --open_fds;
      }
    }
  }
  for (auto& f : fds)
    if (f.fd >= 0)
      close(f.fd);
  int status = 0;
  waitpid(pid, &status, 0);
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (WIFEXITED(status))
    r.code = WEXITSTATUS(status);
  else if (WIFSIGNALED(status))
  {
    r.signaled = true;
    r.code = 128 + WTERMSIG(status);
  }
  return r;
}

}  // namespace vsc_test
