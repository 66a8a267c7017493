// Accuracy and speed on randomised simulated trials: the original method's pipeline ("paper") and the
// package's default, side by side on the same frames and initial guesses.
#include "real_bench.h"
#include "tool_common.h"

#include <pcl/console/print.h>
#include "virtual_sensor_calibration/calibrator.h"
#include "virtual_sensor_calibration/image_report.h"
#include "virtual_sensor_calibration/kinect_simulator.h"

#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <fstream>
#include <iostream>
#include <map>
#include <random>

namespace vsc = virtual_sensor_calibration;
using vsc::tools::Json;

namespace
{
struct Level
{
  std::string name;
  double distance_m;
  double angle_rad;
};

struct Samples
{
  std::vector<double> t_mm, r_deg, total, fk, scan, pre, reg;
  int success = 0;
};

double quantile(std::vector<double> v, double q)
{
  if (v.empty())
    return 0.0;
  std::sort(v.begin(), v.end());
  const double pos = q * (v.size() - 1);
  const std::size_t i = static_cast<std::size_t>(pos);
  const double frac = pos - i;
  return i + 1 < v.size() ? v[i] * (1 - frac) + v[i + 1] * frac : v[i];
}

Eigen::Vector3d randomUnit(std::mt19937& rng)
{
  std::normal_distribution<double> g(0.0, 1.0);
  Eigen::Vector3d v(g(rng), g(rng), g(rng));
  return v.normalized();
}

// Moves the camera centre by exactly `distance` and turns it by exactly `angle` about a random axis through
// its own centre.
Eigen::Isometry3d perturb(const Eigen::Isometry3d& T, double distance, double angle, std::mt19937& rng)
{
  Eigen::Isometry3d out = T;
  out.translation() += distance * randomUnit(rng);
  out.linear() = Eigen::AngleAxisd(angle, randomUnit(rng)).toRotationMatrix() * T.linear();
  return out;
}

double peakRssMb()
{
  struct rusage usage;
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;
}

void usage()
{
  std::cerr << "usage: bench [--urdf ROBOT.urdf] [--trials N] [--seed S] [--levels small,medium,large] [--json]\n"
               "             [--verbose] (one line per trial on stderr) [--params P.yaml] (tunables of 'default')\n"
               "             [--plot DIR] [--real DIR ...] (recorded frames, see README; only these when given)\n";
}
}  // namespace

int main(int argc, char** argv)
{
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);  // PCL's own notes are not for this tool's user
  std::string urdf = std::string(VSC_DEFAULT_URDF);
  int trials = 20;
  unsigned seed = 2026;
  bool json = false, verbose = false;
  std::string params;
  std::string plot_dir, level_filter = "small,medium,large";
  std::vector<std::string> real_dirs;
  bool real_singles_only = false;
  for (int i = 1; i < argc; ++i)
  {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc)
      {
        usage();
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--urdf")
      urdf = next();
    else if (a == "--trials")
      trials = std::stoi(next());
    else if (a == "--seed")
      seed = static_cast<unsigned>(std::stoul(next()));
    else if (a == "--json")
      json = true;
    else if (a == "--plot")
      plot_dir = next();
    else if (a == "--params")
      params = next();
    else if (a == "--verbose")
      verbose = true;
    else if (a == "--levels")
      level_filter = next();
    else if (a == "--real")
      real_dirs.push_back(next());
    else if (a == "--real-singles")
      real_singles_only = true;
    else
    {
      usage();
      return a == "--help" ? 0 : 2;
    }
  }
  std::shared_ptr<vsc::RobotModel> model;
  try
  {
    model = vsc::RobotModel::fromUrdfFile(urdf);
  }
  catch (const vsc::InputError& e)
  {
    std::cerr << "bench: " << e.what() << "\n";
    return 2;
  }
  std::vector<Level> levels;
  for (const Level& l : {Level{"small", 0.03, 3 * vsc::kDegToRad}, Level{"medium", 0.10, 10 * vsc::kDegToRad},
                         Level{"large", 0.25, 25 * vsc::kDegToRad}})
    if (level_filter.find(l.name) != std::string::npos)
      levels.push_back(l);

  vsc::CalibrationSettings tuned;
  try
  {
    if (!params.empty())
      vsc::loadParametersYaml(params, tuned);
  }
  catch (const vsc::InputError& e)
  {
    std::cerr << "bench: " << e.what() << "\n";
    return 2;
  }
  if (!real_dirs.empty())
  {
    // Real recorded frames: no ground truth, figures from the data alone.
    vsc::tools::RealBenchOptions options;
    options.seed = seed;
    options.verbose = verbose;
    options.levels = level_filter;
    options.splits_and_all = !real_singles_only;
    Json real;
    try
    {
      for (const auto& dir : real_dirs)
      {
        std::string name = dir;
        while (!name.empty() && name.back() == '/')
          name.pop_back();
        name = name.substr(name.find_last_of('/') + 1);
        real.add(name, vsc::tools::runRealBench(dir, tuned, options, json ? nullptr : stdout));
      }
    }
    catch (const vsc::InputError& e)
    {
      std::cerr << "bench: " << e.what() << "\n";
      return 2;
    }
    if (json)
    {
      Json out;
      out.add("machine", std::string(VSC_MACHINE_DESCRIPTION)).add("real", real).add("peak_rss_mb", peakRssMb());
      std::cout << out.str() << std::endl;
    }
    else
      std::printf("peak RSS %.0f MB\n", peakRssMb());
    return 0;
  }
  const std::map<std::string, vsc::CalibrationSettings> pipelines = {
      {"paper", vsc::CalibrationSettings::paperPipeline()}, {"default", tuned}};
  std::map<std::string, std::unique_ptr<vsc::Calibrator>> calibrators;
  for (const auto& p : pipelines)
    calibrators[p.first].reset(new vsc::Calibrator(model, p.second));
  vsc::KinectSimulator sim(*model);

  // Components on their own, one core: posing the robot, a visible scan at the sensor's full 512 x 424,
  // and a 20k-point surface scan after precomputation.
  std::vector<double> fk_us, visible_ms, surface_ms;
  {
    vsc::JointPositions joints;
    for (const auto& n : model->activeJointNames())
      joints[n] = 0.3;
    vsc::PosedRobot posed;
    const Eigen::Isometry3d T_cam = vsc::lookAtOptical({1.6, 0.4, 0.8}, {0.15, 0.0, 0.35});
    vsc::VirtualSensorSettings full;
    full.resolution_fraction = 1.0;
    vsc::VirtualSensor visible(*model, {}, full);
    vsc::VirtualSensorSettings surf;
    surf.mode = vsc::VirtualScanMode::Surface;
    surf.surface_points = 20000;
    vsc::VirtualSensor surface(*model, {}, surf);
    vsc::VirtualScan scan;
    using Clock = std::chrono::steady_clock;
    for (int i = 0; i < 200; ++i)
    {
      joints[model->activeJointNames().front()] = 0.001 * i;
      auto t0 = Clock::now();
      model->forwardKinematics(joints, posed);
      fk_us.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
      if (i % 4)
        continue;
      t0 = Clock::now();
      visible.scan(posed, T_cam, scan);
      visible_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
      t0 = Clock::now();
      surface.scan(posed, T_cam, scan);
      surface_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    }
  }

  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::map<std::string, std::map<std::string, Samples>> samples;
  std::vector<double> tracking_ms;
  struct Point
  {
    std::string pipeline;
    double offset;
    double t_mm;
  };
  std::vector<Point> scatter;
  const auto& names = model->activeJointNames();

  for (int trial = 0; trial < trials; ++trial)
  {
    // A random pose of the arm, above the table.
    vsc::JointPositions joints;
    const std::map<std::string, std::pair<double, double>> ranges = {
        {"joint_s", {-1.5, 1.5}}, {"joint_l", {-0.6, 0.7}}, {"joint_e", {-1.5, 1.5}}, {"joint_u", {-0.6, 1.2}},
        {"joint_r", {-1.5, 1.5}}, {"joint_b", {-1.2, 1.2}}, {"joint_t", {-1.5, 1.5}}};
    for (const auto& n : names)
    {
      const auto it = ranges.find(n);
      const auto r = it == ranges.end() ? std::make_pair(-0.5, 0.5) : it->second;
      joints[n] = r.first + (r.second - r.first) * unit(rng);
    }
    // The camera 1.0 to 2.5 m from the robot, in front of it, looking at it.
    const double distance = 1.0 + 1.5 * unit(rng);
    const double azimuth = (-60.0 + 120.0 * unit(rng)) * vsc::kDegToRad;
    const double elevation = (5.0 + 30.0 * unit(rng)) * vsc::kDegToRad;
    const Eigen::Vector3d target(0.15, 0.0, 0.35);
    const Eigen::Vector3d eye = target + distance * Eigen::Vector3d(std::cos(elevation) * std::cos(azimuth),
                                                                    std::cos(elevation) * std::sin(azimuth),
                                                                    std::sin(elevation));
    const Eigen::Isometry3d T_true = vsc::lookAtOptical(eye, target);
    const vsc::SimulatedFrame sim_frame = sim.render(joints, T_true, seed + 100 + static_cast<unsigned>(trial));
    const vsc::CalibrationFrame frame{sim_frame.cloud, joints};

    for (const auto& level : levels)
    {
      const Eigen::Isometry3d T_guess = perturb(T_true, level.distance_m, level.angle_rad, rng);
      for (auto& c : calibrators)
      {
        const vsc::CalibrationResult r = c.second->calibrate({frame}, T_guess);
        Samples& s = samples[c.first][level.name];
        const double t_mm = (r.T_base_camera.translation() - T_true.translation()).norm() * 1e3;
        const double r_deg = vsc::rotationAngleRad(r.T_base_camera.linear(), T_true.linear()) * vsc::kRadToDeg;
        s.t_mm.push_back(t_mm);
        s.r_deg.push_back(r_deg);
        s.total.push_back(r.ms.total);
        s.fk.push_back(r.ms.forward_kinematics);
        s.scan.push_back(r.ms.virtual_scan);
        s.pre.push_back(r.ms.preprocess);
        s.reg.push_back(r.ms.registration);
        s.success += (t_mm < 5.0 && r_deg < 0.5) ? 1 : 0;
        scatter.push_back({c.first, level.distance_m, t_mm});
        if (verbose)
          std::fprintf(stderr, "trial %d %-7s %-6s camera %.2f m: %8.2f mm %7.3f deg %s %s\n", trial, c.first.c_str(),
                       level.name.c_str(), distance, t_mm, r_deg, r.converged ? "converged" : "rejected:",
                       r.reason.c_str());
        if (c.first == "default" && &level == &levels.front())
        {
          // A continuous-tracking update from the last estimate, camera unmoved.
          const vsc::CalibrationResult tr = c.second->track(frame, r.T_base_camera);
          tracking_ms.push_back(tr.ms.total);
        }
      }
    }
    std::cerr << "bench: trial " << trial + 1 << "/" << trials << "\r" << std::flush;
  }
  std::cerr << "\n";

  auto levelJson = [&](const Samples& s) {
    Json ms;
    ms.add("total", quantile(s.total, 0.5))
        .add("forward_kinematics", quantile(s.fk, 0.5))
        .add("virtual_scan", quantile(s.scan, 0.5))
        .add("preprocess", quantile(s.pre, 0.5))
        .add("registration", quantile(s.reg, 0.5));
    Json t, r, l;
    t.add("median", quantile(s.t_mm, 0.5)).add("p95", quantile(s.t_mm, 0.95));
    r.add("median", quantile(s.r_deg, 0.5)).add("p95", quantile(s.r_deg, 0.95));
    const int n = static_cast<int>(s.t_mm.size());
    l.add("trials", n)
        .add("success_rate", n ? static_cast<double>(s.success) / n : 0.0)
        .add("translation_mm", t)
        .add("rotation_deg", r)
        .add("ms", ms);
    return l;
  };

  if (json)
  {
    Json pipes;
    for (const auto& p : {"paper", "default"})
    {
      Json lv;
      for (const auto& level : levels)
        lv.add(level.name, levelJson(samples[p][level.name]));
      pipes.add(p, lv);
    }
    Json track;
    track.add("median", quantile(tracking_ms, 0.5)).add("p95", quantile(tracking_ms, 0.95));
    Json components;
    components.add("forward_kinematics_us", quantile(fk_us, 0.5))
        .add("visible_scan_512x424_ms", quantile(visible_ms, 0.5))
        .add("surface_scan_20k_ms", quantile(surface_ms, 0.5));
    Json out;
    out.add("machine", std::string(VSC_MACHINE_DESCRIPTION))
        .add("trials_per_level", trials)
        .add("pipelines", pipes)
        .add("tracking_update_ms", track)
        .add("peak_rss_mb", peakRssMb())
        .add("components_median", components);
    std::cout << out.str() << std::endl;
  }
  else
  {
    std::printf("%-8s %-7s %6s %8s %10s %10s %10s %10s %9s %7s %7s %7s %7s\n", "pipeline", "level", "trials", "success",
                "t_med_mm", "t_p95_mm", "r_med_deg", "r_p95_deg", "total_ms", "fk_ms", "scan_ms", "prep_ms", "reg_ms");
    for (const auto& p : {"paper", "default"})
      for (const auto& level : levels)
      {
        const Samples& s = samples[p][level.name];
        const int n = static_cast<int>(s.t_mm.size());
        std::printf("%-8s %-7s %6d %7.0f%% %10.2f %10.2f %10.3f %10.3f %9.1f %7.3f %7.2f %7.2f %7.2f\n", p,
                    level.name.c_str(), n, n ? 100.0 * s.success / n : 0.0, quantile(s.t_mm, 0.5),
                    quantile(s.t_mm, 0.95), quantile(s.r_deg, 0.5), quantile(s.r_deg, 0.95), quantile(s.total, 0.5),
                    quantile(s.fk, 0.5), quantile(s.scan, 0.5), quantile(s.pre, 0.5), quantile(s.reg, 0.5));
      }
    std::printf("tracking update: median %.1f ms, p95 %.1f ms\npeak RSS %.0f MB\n", quantile(tracking_ms, 0.5),
                quantile(tracking_ms, 0.95), peakRssMb());
    std::printf("components (median): forward kinematics + posing %.1f us, visible scan 512x424 %.2f ms, surface scan "
                "20k points %.2f ms\n",
                quantile(fk_us, 0.5), quantile(visible_ms, 0.5), quantile(surface_ms, 0.5));
  }

  if (!plot_dir.empty())
  {
    // Error against initial offset (log scale in mm), and the median time per stage.
    vsc::RgbImage chart(640, 400);
    const int x0 = 60, y0 = 340, w = 540, h = 300;
    chart.line(x0, y0, x0 + w, y0, {0, 0, 0});
    chart.line(x0, y0, x0, y0 - h, {0, 0, 0});
    auto ymap = [&](double mm) { return y0 - static_cast<int>(h * (std::log10(std::max(mm, 0.1)) + 1.0) / 4.0); };
    for (double mm : {0.1, 1.0, 10.0, 100.0, 1000.0})
    {
      chart.line(x0 - 4, ymap(mm), x0 + w, ymap(mm), {220, 220, 220});
      char buf[16];
      std::snprintf(buf, sizeof(buf), "%g", mm);
      chart.text(8, ymap(mm) - 3, buf, {0, 0, 0});
    }
    chart.line(x0, ymap(5.0), x0 + w, ymap(5.0), {0, 160, 0});
    std::mt19937 jitter(1);
    for (const auto& p : scatter)
    {
      const int x = x0 + static_cast<int>(w * p.offset / 0.28) + (p.pipeline == "paper" ? -8 : 8) +
                    static_cast<int>(std::uniform_int_distribution<int>(-5, 5)(jitter));
      const auto c = p.pipeline == "paper" ? std::array<std::uint8_t, 3>{200, 60, 40} : std::array<std::uint8_t, 3>{30, 80, 200};
      chart.fillRect(x - 1, ymap(p.t_mm) - 1, x + 1, ymap(p.t_mm) + 1, c);
    }
    for (const auto& level : levels)
    {
      const int x = x0 + static_cast<int>(w * level.distance_m / 0.28);
      chart.text(x - 20, y0 + 8, level.name, {0, 0, 0});
    }
    chart.text(x0, 10, "POSITION ERROR MM (LOG) VS INITIAL OFFSET", {0, 0, 0});
    chart.text(x0, 24, "RED PAPER  BLUE DEFAULT  GREEN 5 MM", {0, 0, 0});
    vsc::writePng(plot_dir + "/error_vs_offset.png", chart);

    vsc::RgbImage bars(640, 400);
    const std::vector<std::pair<std::string, std::array<std::uint8_t, 3>>> stages = {
        {"FK", {120, 120, 120}}, {"SCAN", {60, 160, 60}}, {"PREP", {230, 160, 30}}, {"REG", {40, 90, 200}}};
    double max_total = 1.0;
    for (const auto& p : {"paper", "default"})
      for (const auto& level : levels)
        max_total = std::max(max_total, quantile(samples[p][level.name].total, 0.5));
    max_total /= 0.9;  // room above the tallest bar for its figure, below the legend
    int col = 0;
    for (const auto& p : {"paper", "default"})
      for (const auto& level : levels)
      {
        const Samples& s = samples[p][level.name];
        const double parts[4] = {quantile(s.fk, 0.5), quantile(s.scan, 0.5), quantile(s.pre, 0.5), quantile(s.reg, 0.5)};
        int top = y0;
        const int x = x0 + 20 + col * 85;
        for (int k = 0; k < 4; ++k)
        {
          const int hgt = static_cast<int>(h * parts[k] / max_total);
          bars.fillRect(x, top - hgt, x + 50, top, stages[k].second);
          top -= hgt;
        }
        char buf[32];
        std::snprintf(buf, sizeof(buf), "%.0f", quantile(s.total, 0.5));
        bars.text(x + 5, top - 12, buf, {0, 0, 0});
        bars.text(x, y0 + 8, p, {0, 0, 0});
        bars.text(x, y0 + 20, level.name.substr(0, 6), {0, 0, 0});
        ++col;
      }
    bars.line(x0, y0, x0 + w, y0, {0, 0, 0});
    bars.text(x0, 10, "MEDIAN MS PER STAGE", {0, 0, 0});
    int lx = x0;
    for (const auto& s : stages)
    {
      bars.fillRect(lx, 26, lx + 10, 34, s.second);
      bars.text(lx + 14, 27, s.first, {0, 0, 0});
      lx += 80;
    }
    vsc::writePng(plot_dir + "/time_per_stage.png", bars);
    std::cerr << "bench: wrote " << plot_dir << "/error_vs_offset.png and time_per_stage.png\n";
  }
  return 0;
}
