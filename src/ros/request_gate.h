// A request that one thread makes (a service call) and another carries out (the nodelet's worker): the caller
// waits for the answer, the worker sees that something is asked and answers every request made so far.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>

namespace virtual_sensor_calibration
{
class RequestGate
{
public:
  /// Makes a request, calls `wake` (to wake the worker) and waits up to `timeout_s` for the answer. Returns false
  /// with a message when there was none in time or the gate was stopped.
  bool ask(double timeout_s, const std::function<void()>& wake, bool& success, std::string& message)
  {
    std::unique_lock<std::mutex> lock(mutex_);
    const std::uint64_t id = ++requested_;
    lock.unlock();
    wake();
    lock.lock();
    if (!done_cv_.wait_for(lock, std::chrono::duration<double>(timeout_s), [&] { return stopped_ || answered_ >= id; }))
    {
      success = false;
      message = "calibration did not finish in time";
      return false;
    }
    success = !stopped_ && success_;
    message = stopped_ ? "shutting down" : message_;
    return !stopped_;
  }

  /// A request is waiting for its answer.
  bool pending() const
  {
    std::lock_guard<std::mutex> lock(mutex_);
    return answered_ < requested_;
  }

  /// Answers every request made so far; nothing when none is pending.
  void answer(bool success, const std::string& message)
  {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (answered_ >= requested_)
        return;
      answered_ = requested_;
      success_ = success;
      message_ = message;
    }
    done_cv_.notify_all();
  }

  /// Wakes every caller with "shutting down".
  void stop()
  {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stopped_ = true;
    }
    done_cv_.notify_all();
  }

private:
  mutable std::mutex mutex_;
  std::condition_variable done_cv_;
  std::uint64_t requested_ = 0, answered_ = 0;
  bool success_ = false, stopped_ = false;
  std::string message_;
};

}  // namespace virtual_sensor_calibration
