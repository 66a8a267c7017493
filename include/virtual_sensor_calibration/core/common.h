// Shared vocabulary of the core library: errors, logging, joint maps and pose helpers.
//
// Conventions (see README): a transform T_a_b maps coordinates in frame b into frame a,
// p_a = T_a_b * p_b. Units are SI (metres, radians, seconds). Roll-pitch-yaw follows URDF:
// fixed axes, R = Rz(yaw) * Ry(pitch) * Rx(roll); it is used only at the edges (files, command line).
#pragma once

#include <Eigen/Geometry>

#include <algorithm>
#include <cstddef>

#include <exception>
#include <functional>
#include <future>
#include <map>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

namespace virtual_sensor_calibration
{
/// Bad user input (file, URDF, parameter, joint values). The message names the input.
class InputError : public std::runtime_error
{
public:
  using std::runtime_error::runtime_error;
};

/// Joint name -> position (rad or m).
using JointPositions = std::map<std::string, double>;

enum class LogLevel
{
  Debug,
  Info,
  Warn,
  Error
};
using LogSink = std::function<void(LogLevel, const std::string&)>;

/// Routes core log lines; the default sink writes warnings and errors to stderr.
/// The ROS layer installs a sink that forwards to rosconsole.
void setLogSink(LogSink sink);
void logMessage(LogLevel level, const std::string& message);

/// The threads that `threads` (RegistrationSettings::threads) asks for: 0 is one per core, or OMP_NUM_THREADS when
/// that is set to a positive number.
int threadCount(int threads);
/// Runs body(i) for every i in [0, n), on up to `threads` threads (the caller's included), each index once; with 1
/// thread, in order on the caller. The first exception a body throws is rethrown once all have ended. The other
/// threads are workers of runOnWorker().
void parallelFor(std::size_t n, int threads, const std::function<void(std::size_t)>& body);

/// Runs `job` on another thread: an idle worker of the process's pool, or a new worker when none is idle. Workers
/// live as long as the process and sleep while idle, so a job costs a wake-up, not a thread's start. `then`, when
/// given, runs after `job` once the worker is idle again (so that a caller it releases finds the worker idle): it may
/// only signal, never wait. Neither may throw (runBeside() hands an exception on to its future).
void runOnWorker(std::function<void()> job, std::function<void()> then = nullptr);
/// The workers that runOnWorker() has made so far, idle or not.
std::size_t workerCount();

/// The result of a job run beside the caller (runBeside()). As with std::async, the destructor waits for the job, so
/// what it refers to outlives it.
template <typename R>
class Beside
{
public:
  Beside() = default;
  explicit Beside(std::future<R> future) : future_(std::move(future)) {}
  Beside(Beside&&) = default;
  Beside& operator=(Beside&& other)
  {
    wait();
    future_ = std::move(other.future_);
    return *this;
  }
  ~Beside() { wait(); }
  bool valid() const { return future_.valid(); }
  /// The job's result, or its exception rethrown.
  R get() { return future_.get(); }

private:
  void wait()
  {
    if (future_.valid())
      future_.wait();
  }
  std::future<R> future_;
};

namespace detail
{
// A job's result (none for void) or exception, kept until it is handed to the job's future.
template <typename R>
struct Outcome
{
  std::optional<std::conditional_t<std::is_void_v<R>, bool, R>> value;
  std::exception_ptr error;
  template <typename F>
  void run(F& f)
  {
    try
    {
      if constexpr (std::is_void_v<R>)
      {
        f();
        value.emplace(true);
      }
      else
        value.emplace(f());
    }
    catch (...)
    {
      error = std::current_exception();
    }
  }
  void deliver(std::promise<R>& promise)
  {
    if (error)
      promise.set_exception(error);
    else if constexpr (std::is_void_v<R>)
      promise.set_value();
    else
      promise.set_value(std::move(*value));
  }
};
}  // namespace detail

/// std::async(std::launch::async, f) on a worker of runOnWorker().
template <typename F>
auto runBeside(F f) -> Beside<decltype(f())>
{
  using R = decltype(f());
  struct State
  {
    explicit State(F job) : f(std::move(job)) {}
    F f;
    detail::Outcome<R> outcome;
    std::promise<R> promise;
  };
  auto state = std::make_shared<State>(std::move(f));
  Beside<R> result(state->promise.get_future());
  runOnWorker([state] { state->outcome.run(state->f); }, [state] { state->outcome.deliver(state->promise); });
  return result;
}

Eigen::Isometry3d poseFromXyzRpy(const Eigen::Vector3d& xyz_m, const Eigen::Vector3d& rpy_rad);
Eigen::Isometry3d poseFromXyzQuat(const Eigen::Vector3d& xyz_m, const Eigen::Quaterniond& q);
/// URDF roll-pitch-yaw of a rotation; pitch in [-pi/2, pi/2].
Eigen::Vector3d rpyFromRotation(const Eigen::Matrix3d& R);
/// Parses "x y z roll pitch yaw" (metres, radians). Throws InputError naming `what` on bad text.
Eigen::Isometry3d parseXyzRpy(const std::string& text, const std::string& what);
/// A camera optical frame (z forward, x right, y down) at `eye` looking at `target`, its image x axis
/// horizontal with respect to `up` (the base z axis by default).
Eigen::Isometry3d lookAtOptical(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                                const Eigen::Vector3d& up = Eigen::Vector3d::UnitZ());
/// Angle of the rotation between two orientations, radians.
double rotationAngleRad(const Eigen::Matrix3d& R_a, const Eigen::Matrix3d& R_b);
/// "xyz (1.020, 0.300, 0.360) m, rpy (0.000, 0.175, 3.142) rad" for logs.
std::string describePose(const Eigen::Isometry3d& T);
/// "12.3 mm, 0.45 deg" style summary of the difference of two poses.
std::string describePoseError(const Eigen::Isometry3d& T_est, const Eigen::Isometry3d& T_true);

/// The element a sort would put at index size / 2 (the upper median); `values` is taken, and reordered. Undefined
/// for an empty vector.
template <class T>
T upperMedian(std::vector<T> values)
{
  const auto mid = values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2);
  std::nth_element(values.begin(), mid, values.end());
  return *mid;
}

constexpr double kRadToDeg = 57.29577951308232;
constexpr double kDegToRad = 0.017453292519943295;

}  // namespace virtual_sensor_calibration
