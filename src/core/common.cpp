#include "virtual_sensor_calibration/core/common.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <iostream>
#include <mutex>
#include <sstream>
#include <thread>
#include <vector>

namespace virtual_sensor_calibration
{
namespace
{
std::mutex& sinkMutex()
{
  static std::mutex mutex;
  return mutex;
}
LogSink& sinkRef()
{
  static LogSink sink = [](LogLevel level, const std::string& message) {
    if (level == LogLevel::Warn)
      std::cerr << "[warn] " << message << "\n";
    else if (level == LogLevel::Error)
      std::cerr << "[error] " << message << "\n";
  };
  return sink;
}
}  // namespace

int threadCount(int threads)
{
  if (threads > 0)
    return threads;
  if (const char* env = std::getenv("OMP_NUM_THREADS"))
  {
    const int n = std::atoi(env);
    if (n > 0)
      return n;
  }
  return static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
}

namespace
{
// Threads that wait for jobs. A worker is made when a job finds none idle; it then serves jobs until the process
// ends. The pool and its workers are never destroyed: a worker may still be waiting when static objects go away.
class WorkerPool
{
public:
  void run(std::function<void()> job, std::function<void()> then)
  {
    Worker* worker = nullptr;
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      if (!idle_.empty())
      {
        worker = idle_.back();
        idle_.pop_back();
      }
    }
    if (!worker)
    {
      worker = new Worker;
      std::thread([this, worker] { serve(*worker); }).detach();
      ++made_;
    }
    {
      const std::lock_guard<std::mutex> lock(worker->mutex);
      worker->job = std::move(job);
      worker->then = std::move(then);
    }
    worker->wake.notify_one();
  }

  std::size_t made() const { return made_; }

private:
  struct Worker
  {
    std::mutex mutex;
    std::condition_variable wake;
    std::function<void()> job, then;  // job empty while idle
  };

  void serve(Worker& worker)
  {
    for (;;)
    {
      std::function<void()> job, then;
      {
        std::unique_lock<std::mutex> lock(worker.mutex);
        worker.wake.wait(lock, [&] { return static_cast<bool>(worker.job); });
        job.swap(worker.job);
        then.swap(worker.then);
      }
      job();
      job = nullptr;  // what the job holds is released before the worker is idle again
      {
        const std::lock_guard<std::mutex> lock(mutex_);
        idle_.push_back(&worker);
      }
      // Idle before the job's end is told: a caller that goes on to another part finds this worker idle.
      if (then)
        then();
    }
  }

  std::mutex mutex_;
  std::vector<Worker*> idle_;
  std::atomic<std::size_t> made_{0};
};

WorkerPool& workerPool()
{
  static WorkerPool* pool = new WorkerPool;
  return *pool;
}
}  // namespace

void runOnWorker(std::function<void()> job, std::function<void()> then)
{
  workerPool().run(std::move(job), std::move(then));
}

std::size_t workerCount() { return workerPool().made(); }

void parallelFor(std::size_t n, int threads, const std::function<void(std::size_t)>& body)
{
  const std::size_t workers = std::min(n, static_cast<std::size_t>(std::max(1, threads)));
  if (workers <= 1)
  {
    for (std::size_t i = 0; i < n; ++i)
      body(i);
    return;
  }
  std::atomic<std::size_t> next{0};
  std::exception_ptr failure;
  std::mutex mutex;  // guards failure and helping
  std::condition_variable ended;
  std::size_t helping = workers - 1;  // the other threads still at work
  auto work = [&] {
    for (std::size_t i = next++; i < n; i = next++)
    {
      try
      {
        body(i);
      }
      catch (...)
      {
        const std::lock_guard<std::mutex> lock(mutex);
        if (!failure)
          failure = std::current_exception();
      }
    }
  };
  for (std::size_t t = 1; t < workers; ++t)
    runOnWorker(work, [&] {
      const std::lock_guard<std::mutex> lock(mutex);
      if (--helping == 0)
        ended.notify_one();
    });
  work();
  std::unique_lock<std::mutex> lock(mutex);
  ended.wait(lock, [&] { return helping == 0; });
  if (failure)
    std::rethrow_exception(failure);
}

void setLogSink(LogSink sink)
{
  std::lock_guard<std::mutex> lock(sinkMutex());
  sinkRef() = std::move(sink);
}

void logMessage(LogLevel level, const std::string& message)
{
  std::lock_guard<std::mutex> lock(sinkMutex());
  if (sinkRef())
    sinkRef()(level, message);
}

Eigen::Isometry3d poseFromXyzRpy(const Eigen::Vector3d& xyz_m, const Eigen::Vector3d& rpy_rad)
{
  const Eigen::Quaterniond q = Eigen::AngleAxisd(rpy_rad.z(), Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(rpy_rad.y(), Eigen::Vector3d::UnitY()) *
                               Eigen::AngleAxisd(rpy_rad.x(), Eigen::Vector3d::UnitX());
  return poseFromXyzQuat(xyz_m, q);
}

Eigen::Isometry3d poseFromXyzQuat(const Eigen::Vector3d& xyz_m, const Eigen::Quaterniond& q)
{
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = q.normalized().toRotationMatrix();
  T.translation() = xyz_m;
  return T;
}

Eigen::Vector3d rpyFromRotation(const Eigen::Matrix3d& R)
{
  // R = Rz(yaw) Ry(pitch) Rx(roll)
  const double sp = -R(2, 0);
  double roll, pitch, yaw;
  if (std::abs(sp) >= 1.0 - 1e-12)
  {
    pitch = std::copysign(M_PI / 2.0, sp);
    roll = 0.0;
    yaw = std::atan2(-R(0, 1), R(1, 1));
  }
  else
  {
    pitch = std::asin(sp);
    roll = std::atan2(R(2, 1), R(2, 2));
    yaw = std::atan2(R(1, 0), R(0, 0));
  }
  return {roll, pitch, yaw};
}

Eigen::Isometry3d parseXyzRpy(const std::string& text, const std::string& what)
{
  std::istringstream in(text);
  double v[6];
  for (int i = 0; i < 6; ++i)
  {
    if (!(in >> v[i]) || !std::isfinite(v[i]))
      throw InputError(what + ": expected 6 numbers \"x y z roll pitch yaw\" (metres, radians), got \"" + text + "\"");
  }
  std::string rest;
  if (in >> rest)
    throw InputError(what + ": expected 6 numbers \"x y z roll pitch yaw\", got extra text \"" + rest + "\"");
  return poseFromXyzRpy({v[0], v[1], v[2]}, {v[3], v[4], v[5]});
}

Eigen::Isometry3d lookAtOptical(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Vector3d& up)
{
  const Eigen::Vector3d z = (target - eye).normalized();
  Eigen::Vector3d x = z.cross(up);
  if (x.norm() < 1e-6)
    x = z.unitOrthogonal();  // looking along `up`: any horizontal axis will do
  x.normalize();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear().col(0) = x;
  T.linear().col(1) = z.cross(x);
  T.linear().col(2) = z;
  T.translation() = eye;
  return T;
}

double rotationAngleRad(const Eigen::Matrix3d& R_a, const Eigen::Matrix3d& R_b)
{
  return Eigen::AngleAxisd(R_a.transpose() * R_b).angle();
}

std::string describePose(const Eigen::Isometry3d& T)
{
  const Eigen::Vector3d rpy = rpyFromRotation(T.linear());
  char buf[160];
  std::snprintf(buf, sizeof(buf), "xyz (%.4f, %.4f, %.4f) m, rpy (%.4f, %.4f, %.4f) rad", T.translation().x(),
                T.translation().y(), T.translation().z(), rpy.x(), rpy.y(), rpy.z());
  return buf;
}

std::string describePoseError(const Eigen::Isometry3d& T_est, const Eigen::Isometry3d& T_true)
{
  const double t_mm = (T_est.translation() - T_true.translation()).norm() * 1000.0;
  const double r_deg = rotationAngleRad(T_est.linear(), T_true.linear()) * kRadToDeg;
  char buf[96];
  std::snprintf(buf, sizeof(buf), "%.2f mm, %.3f deg", t_mm, r_deg);
  return buf;
}

}  // namespace virtual_sensor_calibration
