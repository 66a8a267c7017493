#include "virtual_sensor_calibration/core/joint_state_buffer.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <set>

namespace virtual_sensor_calibration
{
namespace
{
std::string seconds(double s)
{
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.3f s", s);
  return buf;
}
}  // namespace

JointStateBuffer::JointStateBuffer(double duration_s, double max_hold_s)
  : duration_s_(std::max(2.0, duration_s)), max_hold_s_(std::max(0.0, max_hold_s))
{
}

bool JointStateBuffer::add(double stamp_s, const std::vector<std::string>& names, const std::vector<double>& positions,
                           std::string* error)
{
  auto fail = [error](const std::string& why) {
    if (error)
      *error = why;
    return false;
  };
  if (!std::isfinite(stamp_s))
    return fail("joint state stamp is not finite");
  if (names.size() != positions.size())
    return fail("joint state has " + std::to_string(names.size()) + " names but " + std::to_string(positions.size()) +
                " positions");
  if (names.empty())
    return fail("joint state has no joints");
  std::set<std::string> seen;
  for (std::size_t i = 0; i < names.size(); ++i)
  {
    if (names[i].empty())
      return fail("joint state has an empty joint name");
    if (!seen.insert(names[i]).second)
      return fail("joint state names joint '" + names[i] + "' twice");
    if (!std::isfinite(positions[i]))
      return fail("joint state position of '" + names[i] + "' is not finite");
  }
  // A stamp far older than the history is a clock that jumped back (a bag played in a loop, a
  // restarted simulation): start again rather than reject every message from now on.
  if (!series_.empty() && stamp_s < newest_s_ - duration_s_)
    clear();

  for (std::size_t i = 0; i < names.size(); ++i)
  {
    Series& s = series_[names[i]];
    auto it = std::lower_bound(s.begin(), s.end(), stamp_s,
                               [](const std::pair<double, double>& a, double t) { return a.first < t; });
    if (it != s.end() && it->first == stamp_s)
      it->second = positions[i];
    else
      s.insert(it, {stamp_s, positions[i]});
  }
  newest_s_ = messages_ == 0 ? stamp_s : std::max(newest_s_, stamp_s);
  ++messages_;
  prune();
  return true;
}

void JointStateBuffer::prune()
{
  const double oldest_kept = newest_s_ - duration_s_;
  for (auto& kv : series_)
  {
    Series& s = kv.second;
    // Keep one sample at or before the limit so lookups right at the limit still interpolate.
    while (s.size() > 1 && s[1].first <= oldest_kept)
      s.pop_front();
  }
}

bool JointStateBuffer::interpolate(const Series& s, double stamp_s, double& value) const
{
  if (s.empty())
    return false;
  if (stamp_s <= s.front().first)
  {
    value = s.front().second;
    return s.front().first - stamp_s <= max_hold_s_;
  }
  if (stamp_s >= s.back().first)
  {
    value = s.back().second;
    return stamp_s - s.back().first <= max_hold_s_;
  }
  auto hi = std::lower_bound(s.begin(), s.end(), stamp_s,
                             [](const std::pair<double, double>& a, double t) { return a.first < t; });
  auto lo = hi - 1;
  const double dt = hi->first - lo->first;
  const double w = dt > 0.0 ? (stamp_s - lo->first) / dt : 1.0;
  value = lo->second + w * (hi->second - lo->second);
  return true;
}

bool JointStateBuffer::velocities(double stamp_s, JointPositions& out, const std::vector<std::string>& joints,
                                  std::string* error) const
{
  constexpr double kHalfSpan = 0.02;
  JointPositions before, after;
  out.clear();
  if (!lookup(stamp_s - kHalfSpan, before, joints, error) || !lookup(stamp_s + kHalfSpan, after, joints, error))
    return false;
  for (const auto& b : before)
    out[b.first] = (after.at(b.first) - b.second) / (2.0 * kHalfSpan);
  return true;
}

bool JointStateBuffer::lookup(double stamp_s, JointPositions& out, const std::vector<std::string>& joints,
                              std::string* error) const
{
  out.clear();
  std::vector<std::string> wanted = joints.empty() ? jointNames() : joints;
  if (series_.empty())
  {
    if (error)
      *error = "no joint states received";
    return false;
  }
  std::string missing, stale;
  for (const auto& name : wanted)
  {
    auto it = series_.find(name);
    if (it == series_.end())
    {
      missing += (missing.empty() ? "" : ", ") + name;
      continue;
    }
    double value = 0.0;
    if (!interpolate(it->second, stamp_s, value))
    {
      const Series& s = it->second;
      const double gap = stamp_s > s.back().first ? stamp_s - s.back().first : s.front().first - stamp_s;
      if (stale.empty())
        stale = "joint '" + name + "' has no sample within " + seconds(max_hold_s_) + " of the stamp (nearest is " +
                seconds(gap) + (stamp_s > s.back().first ? " older)" : " newer)");
      continue;
    }
    out[name] = value;
  }
  if (!missing.empty() || !stale.empty())
  {
    if (error)
      *error = !missing.empty() ? "joint states lack joint(s): " + missing : stale;
    return false;
  }
  return true;
}

double JointStateBuffer::maxVelocity(double from_s, double to_s, std::string* fastest_joint) const
{
  double best = 0.0;
  for (const auto& kv : series_)
  {
    const Series& s = kv.second;
    for (std::size_t i = 1; i < s.size(); ++i)
    {
      const double t0 = s[i - 1].first, t1 = s[i].first;
      if (t1 < from_s || t0 > to_s)
        continue;
      const double dt = t1 - t0;
      if (dt <= 1e-6)
        continue;
      const double v = std::abs(s[i].second - s[i - 1].second) / dt;
      if (v > best)
      {
        best = v;
        if (fastest_joint)
          *fastest_joint = kv.first;
      }
    }
  }
  return best;
}

std::vector<std::string> JointStateBuffer::jointNames() const
{
  std::vector<std::string> names;
  names.reserve(series_.size());
  for (const auto& kv : series_)
    names.push_back(kv.first);
  return names;
}

void JointStateBuffer::clear()
{
  series_.clear();
  newest_s_ = 0.0;
  messages_ = 0;
}

}  // namespace virtual_sensor_calibration
