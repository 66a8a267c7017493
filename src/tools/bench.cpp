// Accuracy and speed on randomised simulated trials: the original method's pipeline ("paper") and the
// package's default, side by side on the same frames and initial guesses. The suites, and real frames:
// - ideal: the package's own Kinect simulator, from the same model and noise model the calibrator assumes;
// - realistic: a world that differs from the model (sim/realistic_world.h), rendered by a ray caster, with
//   intrinsics fitted from each cloud as the calibrate tool does;
// - multi: groups of five frames of one fixed camera in the realistic world, solved jointly and one by one.
// - mismatch: such groups with the depth offset, depth scale, encoder and time offsets estimated (mismatch_bench.h).
// - workloads: detailed meshes and cameras of several resolutions (workload_bench.h).
// - real (--real DIR): recorded frames of a fixed camera, scored without ground truth (real_bench.h).
#include "bench_common.h"
#include "real_bench.h"
#include "mismatch_bench.h"
#include "workload_bench.h"
#include "tool_common.h"

#include <pcl/console/print.h>
#include "core/labelled_kd_search.h"
#include "core/pipeline.h"
#include "virtual_sensor_calibration/sim/realistic_world.h"
#include "virtual_sensor_calibration/core/calibrator.h"
#include "virtual_sensor_calibration/core/camera_info.h"
#include "virtual_sensor_calibration/sim/fixture_writer.h"
#include "virtual_sensor_calibration/sim/kinect_simulator.h"
#include "virtual_sensor_calibration/core/frame_io.h"

#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <functional>
#include <ctime>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <random>
#include <set>
#include <sstream>

namespace vsc = virtual_sensor_calibration;
using vsc::tools::Json;
using vsc::tools::Errors;
using vsc::tools::Samples;
using vsc::tools::levelJson;
using vsc::tools::medianP95;
using vsc::tools::kSuccessDeg;
using vsc::tools::kSuccessMm;
using vsc::tools::msSince;
using vsc::tools::poseErrors;
using vsc::tools::perturb;
using vsc::tools::paperMountCamera;
using vsc::tools::intrinsicsFromCloud;
using vsc::tools::quantile;
using vsc::tools::randomCamera;
using vsc::tools::randomJoints;

namespace
{
struct Level
{
  std::string name;
  double distance_m;
  double angle_rad;
};

/// Turns off the named parts of the realistic world (--realistic-off), to see what each one costs.
bool switchOff(const std::string& list, vsc::sim::RealisticWorldSettings& w)
{
  std::stringstream ss(list);
  std::string name;
  while (std::getline(ss, name, ','))
  {
    auto& s = w.sensor;
    if (name == "detail")
    {
      w.min_robot_triangles = 0;
      w.surface_offset_max_m = 0.0;
    }
    else if (name == "cable")
      w.cable = false;
    else if (name == "tool")
      w.tool = false;
    else if (name == "second_robot")
      w.second_robot = false;
    else if (name == "base_clutter")
      w.base_clutter_boxes = 0;
    else if (name == "encoder")
      w.joint_offset_min_rad = w.joint_offset_max_rad = 0.0;
    else if (name == "intrinsics")
      w.focal_error_max = w.principal_point_error_max_px = 0.0;
    else if (name == "flying")
      s.flying_pixels = false;
    else if (name == "multipath")
      s.multipath = false;
    else if (name == "depth_offset")
      s.depth_offset_min_m = s.depth_offset_max_m = 0.0;
    else if (name == "noise")
    {
      s.axial_sigma_base_m = s.axial_sigma_quadratic_m = s.fixed_pattern_sigma_m = s.lateral_sigma_px = 0.0;
      s.depth_quantum_m = 0.0;
    }
    else if (name == "axial_noise")
      s.axial_sigma_base_m = s.axial_sigma_quadratic_m = 0.0;
    else if (name == "depth_steps")
      s.depth_quantum_m = 0.0;
    else if (name == "fixed_pattern")
      s.fixed_pattern_sigma_m = 0.0;
    else if (name == "lateral_jitter")
      s.lateral_sigma_px = 0.0;
    else if (name == "dropouts")
    {
      s.random_dropout = 0.0;
      s.grazing_start_rad = s.grazing_full_rad = M_PI;
    }
    else if (name == "sensor")
      s.enabled = false;
    else if (!name.empty())
      return false;
  }
  return true;
}

/// The current time, UTC, ISO 8601 to the second ("2026-12-13T09:41:00Z").
std::string utcNow()
{
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &utc);
  return buf;
}

double peakRssMb()
{
  struct rusage usage;
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;
}


// ---- bench --search-timing: the registration's own searches, recorded and replayed ------------------------

/// One call of the registration's target search: the query (base frame, metres, and its label), the radius the
/// registration had selected (setSearchRadius, metres), and either a k-nearest search or a radius search.
struct SearchOp
{
  float x, y, z, label;
  double selected_radius_m;
  double radius_m;  ///< radius searches only
  int k;            ///< k of a nearest search; max_nn of a radius search
  bool radius_search;
};

/// Every search made over one target (one tree of the calibrator). The ICP queries it from several threads at once.
struct RecordedSearch
{
  vsc::RegCloud::ConstPtr target;
  std::vector<SearchOp> ops;
  std::mutex mutex;  ///< guards ops
  void record(const SearchOp& op)
  {
    const std::lock_guard<std::mutex> lock(mutex);
    ops.push_back(op);
  }
};

/// The registration's search, recording each query before answering it.
class RecordingSearch : public vsc::LabelledKdSearch
{
public:
  explicit RecordingSearch(RecordedSearch* log) : log_(log) {}
  using vsc::LabelledKdSearch::nearestKSearch;
  using vsc::LabelledKdSearch::radiusSearch;
  int nearestKSearch(const PointT& p, int k, vsc::SearchIndices& indices, std::vector<float>& sq) const override
  {
    log_->record({p.x, p.y, p.z, p.intensity, getSearchRadius(), 0.0, k, false});
    return vsc::LabelledKdSearch::nearestKSearch(p, k, indices, sq);
  }
  int radiusSearch(const PointT& p, double radius, vsc::SearchIndices& indices, std::vector<float>& sq,
                   unsigned int max_nn) const override
  {
    log_->record({p.x, p.y, p.z, p.intensity, getSearchRadius(), radius, static_cast<int>(max_nn), true});
    return vsc::LabelledKdSearch::radiusSearch(p, radius, indices, sq, max_nn);
  }

private:
  RecordedSearch* log_;
};

/// A search method under test: how to build it over a recorded target, how to select a radius.
struct SearchMethod
{
  std::string name;
  std::function<vsc::RegTree::Ptr(const RecordedSearch&)> build;
  std::function<void(vsc::RegTree&, double)> select_radius;
};

/// The answers of one replay, to check that the methods agree: per op, the nearest squared distance (nearest
/// searches, -1 for none) or the neighbour count (radius searches).
struct ReplayTimes
{
  double build_ms = 0.0, query_ms = 0.0;
};

ReplayTimes replay(const SearchMethod& m, const RecordedSearch& rec, std::vector<float>* answers)
{
  using Clock = std::chrono::steady_clock;
  ReplayTimes t;
  auto t0 = Clock::now();
  const vsc::RegTree::Ptr search = m.build(rec);
  t.build_ms = msSince(t0);
  vsc::SearchIndices indices;
  std::vector<float> sq;
  double selected = -1.0;
  vsc::RegPoint q;
  t0 = Clock::now();
  for (const SearchOp& op : rec.ops)
  {
    if (op.selected_radius_m != selected)
    {
      m.select_radius(*search, op.selected_radius_m);
      selected = op.selected_radius_m;
    }
    q.x = op.x;
    q.y = op.y;
    q.z = op.z;
    q.intensity = op.label;
    const int n = op.radius_search ? search->radiusSearch(q, op.radius_m, indices, sq, static_cast<unsigned>(op.k))
                                   : search->nearestKSearch(q, op.k, indices, sq);
    if (answers)
      answers->push_back(op.radius_search ? static_cast<float>(n) : (n > 0 ? sq[0] : -1.0f));
  }
  t.query_ms = msSince(t0);
  return t;
}

/// Replays every recorded search with each method, `repeats` times (the methods interleaved), and returns the
/// figures as JSON; prints them as a table on `out` when given.
Json searchTiming(const std::vector<std::unique_ptr<RecordedSearch>>& recorded, int repeats, std::FILE* out)
{
  auto distinctRadii = [](const RecordedSearch& rec) {
    std::vector<double> radii;
    for (const SearchOp& op : rec.ops)
      if (op.selected_radius_m > 0.0 && std::find(radii.begin(), radii.end(), op.selected_radius_m) == radii.end())
        radii.push_back(op.selected_radius_m);
    return radii;
  };
  // The first is the registration's own (the reference of the ratios and of the agreement check).
  auto labelled = [](bool bounded) {
    return SearchMethod{bounded ? "the package's KD-tree, bounded by the radius" : "the package's KD-tree, unbounded",
                        [](const RecordedSearch& rec) {
                          vsc::RegTree::Ptr s(new vsc::LabelledKdSearch());
                          s->setInputCloud(rec.target);
                          return s;
                        },
                        [bounded](vsc::RegTree& s, double r) {
                          if (bounded)
                            static_cast<vsc::LabelledKdSearch&>(s).setSearchRadius(r);
                        }};
  };
  const std::vector<SearchMethod> methods = {
      labelled(true), labelled(false),
      {"PCL KdTreeFLANN, 4-D labelled (grid_search: false)",
       [](const RecordedSearch& rec) { return vsc::makeLabelledTree(rec.target, 0.0, false); },
       [](vsc::RegTree&, double) {}}};
  std::size_t nearest_ops = 0, radius_ops = 0, target_points = 0, radii = 0, max_radii = 0;
  for (const auto& rec : recorded)
  {
    for (const SearchOp& op : rec->ops)
      (op.radius_search ? radius_ops : nearest_ops) += 1;
    target_points += rec->target->size();
    const std::size_t n = distinctRadii(*rec).size();
    radii += n;
    max_radii = std::max(max_radii, n);
  }
  // Agreement with the first method (one replay): nearest distances equal, radius counts equal.
  std::vector<std::vector<float>> answers(methods.size());
  for (std::size_t m = 0; m < methods.size(); ++m)
    for (const auto& rec : recorded)
      replay(methods[m], *rec, &answers[m]);
  std::vector<std::size_t> disagreements(methods.size(), 0);
  for (std::size_t m = 1; m < methods.size(); ++m)
    for (std::size_t i = 0; i < answers[0].size(); ++i)
    {
      const float a = answers[0][i], b = answers[m][i];
      // Without a bound a "none" of the bounded search is a far neighbour: that is not a disagreement.
      const bool unbounded_far = a < 0.0f && b >= 0.0f && methods[m].name.find("bounded by") == std::string::npos;
      if (a != b && !unbounded_far)
        ++disagreements[m];
    }
  std::vector<std::vector<double>> build(methods.size()), query(methods.size()), total(methods.size());
  for (int r = 0; r < repeats; ++r)
    for (std::size_t m = 0; m < methods.size(); ++m)
    {
      double b = 0.0, q = 0.0;
      for (const auto& rec : recorded)
      {
        const ReplayTimes t = replay(methods[m], *rec, nullptr);
        b += t.build_ms;
        q += t.query_ms;
      }
      build[m].push_back(b);
      query[m].push_back(q);
      total[m].push_back(b + q);
    }
  Json out_methods;
  if (out)
    std::fprintf(out,
                 "\nsearch timing: %zu targets (%zu points, %.1f distinct radii each, at most %zu), %zu nearest and %zu "
                 "radius searches, replayed %d times; medians of the sums over all targets\n"
                 "%-52s %10s %10s %10s %12s %10s %13s\n",
                 recorded.size(), target_points, recorded.empty() ? 0.0 : static_cast<double>(radii) / recorded.size(),
                 max_radii, nearest_ops, radius_ops, repeats, "method", "build_ms", "query_ms", "total_ms",
                 "ns_per_query", "vs_first", "disagreements");
  const double first_total = quantile(total[0], 0.5);
  for (std::size_t m = 0; m < methods.size(); ++m)
  {
    const double b = quantile(build[m], 0.5), q = quantile(query[m], 0.5), t = quantile(total[m], 0.5);
    const double per_query_ns = 1e6 * q / std::max<std::size_t>(1, nearest_ops + radius_ops);
    if (out)
      std::fprintf(out, "%-52s %10.2f %10.2f %10.2f %12.1f %9.2fx %13zu\n", methods[m].name.c_str(), b, q, t,
                   per_query_ns, t / first_total, disagreements[m]);
    Json j;
    j.add("build_ms", b)
        .add("query_ms", q)
        .add("total_ms", t)
        .add("ns_per_query", per_query_ns)
        .add("total_over_first", t / first_total)
        .add("build_ms_each_repeat", build[m])
        .add("query_ms_each_repeat", query[m])
        .add("disagreements_with_first", static_cast<int>(disagreements[m]));
    out_methods.add(methods[m].name, j);
  }
  Json j;
  j.add("targets", static_cast<int>(recorded.size()))
      .add("target_points", static_cast<int>(target_points))
      .add("nearest_searches", static_cast<int>(nearest_ops))
      .add("radius_searches", static_cast<int>(radius_ops))
      .add("repeats", repeats)
      .add("methods", out_methods);
  return j;
}

void usage(std::ostream& out = std::cerr)
{
  out << "usage: bench [--urdf ROBOT.urdf] [--trials N] [--seed S] [--levels small,medium,large] [--json]\n"
         "             [--suite ideal,realistic,multi,mismatch,workloads] [--groups N] (multi-frame and mismatch\n"
         "             groups of 5 frames) [--mismatch-estimate depth_offset,depth_scale,joint_offsets]\n"
         "             [--detailed-urdf ROBOT.urdf] (the workloads' detailed robot; default the LBR Med7 of\n"
         "             ../shared/data/real, skipped when absent)\n"
         "             [--verbose] (one line per trial on stderr) [--params P.yaml] (tunables of 'default')\n"
         "             [--dump-realistic DIR] (each realistic trial's cloud, nominal joints, truth and guesses, as\n"
         "             DIR/trial_N.pcd, trial_N.yaml, trial_N_truth.yaml, to replay with calibrate)\n"
         "             [--unorganized] (the simulated clouds given unorganized, as calibrate takes them without\n"
         "             camera_info)\n"
         "             [--realistic-off detail,cable,tool,second_robot,base_clutter,encoder,\n"
         "             intrinsics,flying,multipath,depth_offset,noise,dropouts,sensor; noise is\n"
         "             axial_noise,depth_steps,fixed_pattern,lateral_jitter]\n"
         "             [--real DIR ...] [--real-singles] (recorded frames, see README; only these when given)\n"
         "             [--search-timing [--search-repeats N]] (replays the registration's searches of the run\n"
         "             with the package's KD-trees, bounded and not, and PCL's kd-tree; after the suites)\n"
         "Charts: bench --json > bench.json; scripts/plot_bench.py bench.json --out DIR (or make bench)\n";
}
}  // namespace

int main(int argc, char** argv)
{
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);  // PCL's own notes are not for this tool's user
  std::string urdf = std::string(VSC_DEFAULT_URDF);
  int trials = 20, groups = 10;
  unsigned seed = 2026;
  bool json = false, verbose = false, search_timing = false, unorganized = false;
  std::string dump_realistic;  // a directory for every realistic trial's frame, to replay with calibrate
  int search_repeats = 7;
  std::string params, mismatch_estimate;
  std::string level_filter = "small,medium,large", suite_filter = "ideal,realistic,multi", realistic_off;
  std::vector<std::string> real_dirs;
  std::string detailed_urdf = VSC_DETAILED_URDF;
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
    else if (a == "--detailed-urdf")
      detailed_urdf = next();
    else if (a == "--trials")
      trials = std::stoi(next());
    else if (a == "--groups")
      groups = std::stoi(next());
    else if (a == "--seed")
      seed = static_cast<unsigned>(std::stoul(next()));
    else if (a == "--json")
      json = true;
    else if (a == "--search-timing")
      search_timing = true;
    else if (a == "--search-repeats")
      search_repeats = std::max(1, std::stoi(next()));
    else if (a == "--params")
      params = next();
    else if (a == "--verbose")
      verbose = true;
    else if (a == "--dump-realistic")
      dump_realistic = next();
    else if (a == "--unorganized")
      unorganized = true;
    else if (a == "--levels")
      level_filter = next();
    else if (a == "--real")
      real_dirs.push_back(next());
    else if (a == "--real-singles")
      real_singles_only = true;
    else if (a == "--suite")
      suite_filter = next();
    else if (a == "--realistic-off")
      realistic_off = next();
    else if (a == "--mismatch-estimate")
      mismatch_estimate = next();
    else if (a == "--help")
    {
      usage(std::cout);
      return 0;
    }
    else
    {
      usage();
      return 2;
    }
  }
  std::set<std::string> suites;
  {
    std::stringstream ss(suite_filter);
    std::string name;
    while (std::getline(ss, name, ','))
    {
      if (name != "ideal" && name != "realistic" && name != "multi" && name != "mismatch" && name != "workloads")
      {
        std::cerr << "bench: --suite: unknown suite '" << name << "' (ideal, realistic, multi, mismatch, workloads)\n";
        return 2;
      }
      suites.insert(name);
    }
  }
  if (trials < 0 || groups < 0)
  {
    std::cerr << "bench: --trials and --groups must be 0 or more\n";
    return 2;
  }
  vsc::sim::RealisticWorldSettings world_settings;
  if (!switchOff(realistic_off, world_settings))
  {
    std::cerr << "bench: --realistic-off: unknown part in '" << realistic_off << "'\n";
    usage();
    return 2;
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
      out.add("machine", std::string(VSC_MACHINE_DESCRIPTION))
          .add("date", utcNow())
          .add("real", real)
          .add("peak_rss_mb", peakRssMb());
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
  using Clock = std::chrono::steady_clock;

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
    full.min_pixel_rad = 0.0;
    vsc::VirtualSensor visible(*model, {}, full);
    vsc::VirtualSensorSettings surf;
    surf.mode = vsc::VirtualScanMode::Surface;
    surf.surface_points = 20000;
    vsc::VirtualSensor surface(*model, {}, surf);
    vsc::VirtualScan scan;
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
      visible_ms.push_back(msSince(t0));
      t0 = Clock::now();
      surface.scan(posed, T_cam, scan);
      surface_ms.push_back(msSince(t0));
    }
  }

  // --search-timing: every target search the registration builds is recorded (its own search, logging its
  // queries), to be replayed by each method after the suites.
  std::vector<std::unique_ptr<RecordedSearch>> recorded_searches;
  if (search_timing)
    vsc::setLabelledSearchFactory([&recorded_searches](const vsc::RegCloud::ConstPtr& target) {
      recorded_searches.emplace_back(new RecordedSearch);
      recorded_searches.back()->target = target;
      vsc::RegTree::Ptr search(new RecordingSearch(recorded_searches.back().get()));
      search->setInputCloud(target);
      return search;
    });

  std::map<std::string, std::map<std::string, Samples>> samples;  // the ideal suite
  std::vector<double> tracking_ms;
  const auto& names = model->activeJointNames();
  const auto bench_start = Clock::now();

  // ---- Ideal suite: the world is the model -------------------------------------------------------------
  std::mt19937 rng(seed);
  for (int trial = 0; suites.count("ideal") && trial < trials; ++trial)
  {
    const vsc::JointPositions joints = randomJoints(names, rng);
    double distance = 0.0;
    const Eigen::Isometry3d T_true = randomCamera(rng, distance);
    const vsc::SimulatedFrame sim_frame = sim.render(joints, T_true, seed + 100 + static_cast<unsigned>(trial));
    vsc::CalibrationFrame frame{sim_frame.cloud, joints};
    if (unorganized)
    {
      std::vector<pcl::PointCloud<pcl::PointXYZ>::ConstPtr> clouds{frame.cloud};
      const vsc::CameraIntrinsics K = vsc::tools::resolveAsUnorganized(clouds);
      frame.cloud = clouds[0];
      for (auto& c : calibrators)
        c.second->setIntrinsics(K);
    }

    for (const auto& level : levels)
    {
      const Eigen::Isometry3d T_guess = perturb(T_true, level.distance_m, level.angle_rad, rng);
      for (auto& c : calibrators)
      {
        const vsc::CalibrationResult r = c.second->calibrate({frame}, T_guess);
        const Errors e = samples[c.first][level.name].add(r, T_true);
        if (verbose)
          std::fprintf(stderr, "ideal trial %d %-7s %-6s camera %.2f m: %8.2f mm %7.3f deg (predicted %.2f mm %.3f deg) %s %s\n",
                       trial, c.first.c_str(), level.name.c_str(), distance, e.t_mm, e.r_deg,
                       r.uncertainty.translation_m * 1e3, r.uncertainty.rotation_rad * vsc::kRadToDeg,
                       r.converged ? "converged" : "rejected:", r.reason.c_str());
        if (c.first == "default" && &level == &levels.front())
        {
          // A continuous-tracking update from the last estimate, camera unmoved.
          const vsc::CalibrationResult tr = c.second->track(frame, r.T_base_camera);
          tracking_ms.push_back(tr.ms.total);
        }
      }
    }
    std::cerr << "bench: ideal trial " << trial + 1 << "/" << trials << "\r" << std::flush;
  }
  const double ideal_s = msSince(bench_start) * 1e-3;
  if (suites.count("ideal"))
    std::cerr << "\n";

  // ---- Workloads: detailed meshes and cameras of several resolutions, the two pipelines side by side ----------
  Json workloads_json;
  double workloads_s = 0.0;
  if (suites.count("workloads"))
  {
    const auto t0 = Clock::now();
    vsc::tools::WorkloadOptions wo;
    wo.seed = seed;
    wo.trials = std::max(1, std::min(trials, 8));
    wo.robots.push_back({"sia5", urdf});
    std::ifstream detailed(detailed_urdf);
    if (detailed)
      wo.robots.push_back({"detailed", detailed_urdf});
    else
      std::cerr << "bench: workloads: no detailed robot at '" << detailed_urdf << "' (--detailed-urdf), skipped\n";
    try
    {
      workloads_json = vsc::tools::runWorkloadBench(wo, tuned, json ? nullptr : stdout);
    }
    catch (const vsc::InputError& e)
    {
      std::cerr << "bench: " << e.what() << "\n";
      return 2;
    }
    workloads_s = msSince(t0) * 1e-3;
  }

  // ---- Realistic suite: a world that differs from the model ------------------------------------------------
  std::unique_ptr<vsc::sim::RealisticWorld> world;
  double world_build_ms = 0.0;
  if (suites.count("realistic") || suites.count("multi") || suites.count("mismatch"))
  {
    const auto t0 = Clock::now();
    world.reset(new vsc::sim::RealisticWorld(model, world_settings, seed));
    world_build_ms = msSince(t0);
  }
  std::map<std::string, std::map<std::string, Samples>> realistic;
  std::vector<double> render_ms;
  int paper_mount_trials = 0, fit_failures = 0;
  const auto realistic_start = Clock::now();
  std::mt19937 rng_real(seed + 1);
  for (int trial = 0; suites.count("realistic") && trial < trials; ++trial)
  {
    const vsc::JointPositions joints = randomJoints(names, rng_real);
    const bool paper_mount = trial % 4 == 3;  // a quarter of the trials
    double distance = 0.0;
    const Eigen::Isometry3d T_true = paper_mount ? paperMountCamera(rng_real, distance) : randomCamera(rng_real, distance);
    paper_mount_trials += paper_mount ? 1 : 0;
    const vsc::sim::RealisticScene scene = world->drawScene(seed * 131u + 7u + static_cast<unsigned>(trial));
    auto t0 = Clock::now();
    const vsc::sim::RealisticFrame rendered = world->render(scene, joints, T_true, seed + 5000 + static_cast<unsigned>(trial));
    render_ms.push_back(msSince(t0));
    std::vector<pcl::PointCloud<pcl::PointXYZ>::ConstPtr> clouds{rendered.cloud};
    const vsc::CameraIntrinsics K = unorganized ? vsc::tools::resolveAsUnorganized(clouds)
                                                : intrinsicsFromCloud(*rendered.cloud, fit_failures);
    const vsc::CalibrationFrame frame{clouds[0], joints};  // the nominal joints, not the world's
    const std::string dump_stem = dump_realistic.empty() ? "" : dump_realistic + "/trial_" + std::to_string(trial);
    std::string truth_text;
    if (!dump_stem.empty())
    {
      std::vector<double> positions;
      for (const auto& name : names)
        positions.push_back(joints.at(name));
      try
      {
        vsc::writeFixtureCloud(dump_stem + ".pcd", *rendered.cloud, false);
        vsc::writeFixtureText(dump_stem + ".yaml", vsc::jointsYaml(names, positions));
      }
      catch (const vsc::InputError& e)
      {
        std::cerr << "bench: --dump-realistic: " << e.what() << "\n";
        return 2;
      }
      truth_text = vsc::fixtureTruthYaml(model->rootLink(), T_true, seed + 5000 + static_cast<unsigned>(trial), true);
    }
    std::map<std::string, std::unique_ptr<vsc::Calibrator>> fitted;
    for (const auto& p : pipelines)
      fitted[p.first].reset(new vsc::Calibrator(model, p.second, K));
    for (const auto& level : levels)
    {
      const Eigen::Isometry3d T_guess = perturb(T_true, level.distance_m, level.angle_rad, rng_real);
      if (!dump_stem.empty())
      {
        const Eigen::Vector3d t = T_guess.translation(), rpy = vsc::rpyFromRotation(T_guess.linear());
        char line[256];
        std::snprintf(line, sizeof(line), "guess_%s: \"%.6f %.6f %.6f %.6f %.6f %.6f\"\n", level.name.c_str(), t.x(), t.y(),
                      t.z(), rpy.x(), rpy.y(), rpy.z());
        truth_text += line;
      }
      for (auto& c : fitted)
      {
        const vsc::CalibrationResult r = c.second->calibrate({frame}, T_guess);
        const Errors e = realistic[c.first][level.name].add(r, T_true);
        if (verbose)
          std::fprintf(stderr,
                       "realistic trial %d %-7s %-6s camera %.2f m%s: %8.2f mm %7.3f deg (predicted %.2f mm %.3f deg) %s %s\n",
                       trial, c.first.c_str(), level.name.c_str(), distance, paper_mount ? " (paper mount)" : "", e.t_mm,
                       e.r_deg, r.uncertainty.translation_m * 1e3, r.uncertainty.rotation_rad * vsc::kRadToDeg,
                       r.converged ? "converged" : "rejected:", r.reason.c_str());
      }
    }
    if (!dump_stem.empty())
      try
      {
        vsc::writeFixtureText(dump_stem + "_truth.yaml", truth_text);
      }
      catch (const vsc::InputError& e)
      {
        std::cerr << "bench: --dump-realistic: " << e.what() << "\n";
        return 2;
      }
    std::cerr << "bench: realistic trial " << trial + 1 << "/" << trials << "\r" << std::flush;
  }
  const double realistic_s = msSince(realistic_start) * 1e-3;
  if (suites.count("realistic"))
    std::cerr << "\n";

  // ---- Multi-frame: groups of 5 frames of one fixed camera, robot in 5 poses -----------------------------
  const int kFramesPerGroup = 5;
  const Level multi_level{"medium", 0.10, 10 * vsc::kDegToRad};
  Samples multi, single_all;
  std::vector<double> best_single_t, best_single_r, median_single_t, median_single_r;
  const auto multi_start = Clock::now();
  std::mt19937 rng_multi(seed + 2);
  for (int g = 0; suites.count("multi") && g < groups; ++g)
  {
    const bool paper_mount = g % 4 == 3;
    double distance = 0.0;
    const Eigen::Isometry3d T_true = paper_mount ? paperMountCamera(rng_multi, distance) : randomCamera(rng_multi, distance);
    const vsc::sim::RealisticScene scene = world->drawScene(seed * 137u + 100003u + static_cast<unsigned>(g));
    std::vector<vsc::CalibrationFrame> frames;
    for (int f = 0; f < kFramesPerGroup; ++f)
    {
      const vsc::JointPositions joints = randomJoints(names, rng_multi);
      auto t0 = Clock::now();
      const vsc::sim::RealisticFrame rendered =
          world->render(scene, joints, T_true, seed + 9000 + static_cast<unsigned>(g * kFramesPerGroup + f));
      render_ms.push_back(msSince(t0));
      frames.push_back({rendered.cloud, joints});
    }
    vsc::CameraIntrinsics K = intrinsicsFromCloud(*frames.front().cloud, fit_failures);
    if (unorganized)
    {
      std::vector<pcl::PointCloud<pcl::PointXYZ>::ConstPtr> clouds;
      for (const auto& frame : frames)
        clouds.push_back(frame.cloud);
      K = vsc::tools::resolveAsUnorganized(clouds);
      for (std::size_t f = 0; f < frames.size(); ++f)
        frames[f].cloud = clouds[f];
    }
    vsc::Calibrator calibrator(model, pipelines.at("default"), K);
    const Eigen::Isometry3d T_guess = perturb(T_true, multi_level.distance_m, multi_level.angle_rad, rng_multi);
    const vsc::CalibrationResult r = calibrator.calibrate(frames, T_guess);
    const Errors e = multi.add(r, T_true);
    std::vector<Errors> singles;
    std::vector<vsc::CalibrationResult> single_results;
    for (const auto& frame : frames)
    {
      single_results.push_back(calibrator.calibrate({frame}, T_guess));
      singles.push_back(single_all.add(single_results.back(), T_true));
    }
    const auto best = std::min_element(singles.begin(), singles.end(),
                                       [](const Errors& a, const Errors& b) { return a.t_mm < b.t_mm; });
    best_single_t.push_back(best->t_mm);
    best_single_r.push_back(best->r_deg);
    std::vector<double> t, rd;
    for (const auto& x : singles)
    {
      t.push_back(x.t_mm);
      rd.push_back(x.r_deg);
    }
    median_single_t.push_back(quantile(t, 0.5));
    median_single_r.push_back(quantile(rd, 0.5));
    if (verbose)
    {
      std::fprintf(stderr, "multi group %d camera %.2f m%s: joint %8.2f mm %7.3f deg %s %s; single frames (mm):", g,
                   distance, paper_mount ? " (paper mount)" : "", e.t_mm, e.r_deg,
                   r.converged ? "converged" : "rejected:", r.reason.c_str());
      for (const auto& x : singles)
        std::fprintf(stderr, " %.2f", x.t_mm);
      std::fprintf(stderr, "\n  joint %.1f ms (%d iterations, %d rescans, %d hypotheses); single frames (ms, iterations,"
                           " hypotheses):", r.ms.total, r.iterations, r.rescans, r.hypotheses);
      for (const auto& x : single_results)
        std::fprintf(stderr, " %.1f/%d/%d", x.ms.total, x.iterations, x.hypotheses);
      std::fprintf(stderr, "\n");
    }
    std::cerr << "bench: multi-frame group " << g + 1 << "/" << groups << "\r" << std::flush;
  }
  const double multi_s = msSince(multi_start) * 1e-3;
  if (suites.count("multi"))
    std::cerr << "\n";

  // ---- Mismatch trials: what the model gets wrong, estimated beside the camera (mismatch_bench.h) -------------
  Json mismatch_json;
  std::string mismatch_text;
  if (suites.count("mismatch"))
  {
    vsc::tools::MismatchOptions options;
    options.groups = groups;
    options.seed = seed;
    options.verbose = verbose;
    if (!mismatch_estimate.empty())
      options.estimate = mismatch_estimate;
    char* buffer = nullptr;
    std::size_t size = 0;
    std::FILE* text = json ? nullptr : open_memstream(&buffer, &size);
    try
    {
      mismatch_json = vsc::tools::runMismatchBench(model, *world, tuned, options, text);
    }
    catch (const vsc::InputError& e)
    {
      std::cerr << "bench: --mismatch-estimate: " << e.what() << "\n";
      return 2;
    }
    if (text)
    {
      std::fclose(text);
      mismatch_text.assign(buffer, size);
      std::free(buffer);
    }
  }

  Json search_json;
  if (search_timing)
  {
    vsc::setLabelledSearchFactory(nullptr);
    std::cerr << "bench: replaying " << recorded_searches.size() << " recorded searches\n";
    search_json = searchTiming(recorded_searches, search_repeats, json ? nullptr : stdout);
    recorded_searches.clear();
  }

  auto pipelinesJson = [&](std::map<std::string, std::map<std::string, Samples>>& suite) {
    Json pipes;
    for (const auto& p : {"paper", "default"})
    {
      Json lv;
      for (const auto& level : levels)
        lv.add(level.name, levelJson(suite[p][level.name]));
      pipes.add(p, lv);
    }
    return pipes;
  };
  const std::string world_text =
      world ? "world robot " + std::to_string(world->robotTriangleCount()) + " triangles (model " +
                  std::to_string(model->triangleCount()) + "), surface offset up to " +
                  std::to_string(world_settings.surface_offset_max_m * 1e3).substr(0, 4) + " mm" +
                  (realistic_off.empty() ? std::string() : ", off: " + realistic_off)
            : std::string();

  if (json)
  {
    Json track;
    track.add("median", quantile(tracking_ms, 0.5)).add("p95", quantile(tracking_ms, 0.95));
    Json components;
    components.add("forward_kinematics_us", quantile(fk_us, 0.5))
        .add("visible_scan_512x424_ms", quantile(visible_ms, 0.5))
        .add("surface_scan_20k_ms", quantile(surface_ms, 0.5));
    Json level_offsets;
    for (const auto& level : levels)
    {
      Json l;
      l.add("distance_m", level.distance_m).add("angle_deg", level.angle_rad * vsc::kRadToDeg);
      level_offsets.add(level.name, l);
    }
    Json out;
    out.add("machine", std::string(VSC_MACHINE_DESCRIPTION))
        .add("date", utcNow())
        .add("seed", static_cast<int>(seed))
        .add("levels", level_offsets)
        .add("trials_per_level", trials)
        .add("pipelines", pipelinesJson(samples))
        .add("tracking_update_ms", track)
        .add("peak_rss_mb", peakRssMb())
        .add("components_median", components);
    if (unorganized)
      out.add("unorganized_clouds", true);
    if (world)
    {
      Json w;
      w.add("robot_triangles", static_cast<int>(world->robotTriangleCount()))
          .add("model_triangles", static_cast<int>(model->triangleCount()))
          .add("surface_offset_max_mm", world_settings.surface_offset_max_m * 1e3)
          .add("effects_off", realistic_off)
          .add("build_ms", world_build_ms)
          .add("render_ms", medianP95(render_ms))
          .add("intrinsics_fit_failures", fit_failures);
      out.add("world", w);
    }
    if (suites.count("realistic"))
    {
      Json r;
      r.add("trials_per_level", trials).add("paper_mount_trials", paper_mount_trials).add("pipelines", pipelinesJson(realistic));
      out.add("realistic", r);
    }
    if (suites.count("multi"))
    {
      Json m = levelJson(multi);
      Json best, med;
      best.add("translation_mm", medianP95(best_single_t)).add("rotation_deg", medianP95(best_single_r));
      med.add("translation_mm", medianP95(median_single_t)).add("rotation_deg", medianP95(median_single_r));
      Json rm;
      rm.add("groups", multi.n())
          .add("frames", kFramesPerGroup)
          .add("pipeline", "default")
          .add("level", multi_level.name)
          .add("multi", m)
          .add("best_single", best)
          .add("median_single", med)
          .add("single", levelJson(single_all));
      out.add("realistic_multi", rm);
    }
    if (suites.count("mismatch"))
      out.add("mismatch", mismatch_json);
    if (search_timing)
      out.add("search_timing", search_json);
    if (suites.count("workloads"))
      out.add("workloads", workloads_json);
    Json secs;
    secs.add("ideal", ideal_s).add("realistic", realistic_s).add("multi", multi_s).add("workloads", workloads_s);
    out.add("suite_seconds", secs);
    std::cout << out.str() << std::endl;
  }
  else
  {
    auto header = [](const char* title) {
      std::printf("%s\n%-8s %-7s %6s %8s %9s %10s %10s %10s %10s %9s %7s %7s %7s %7s\n", title, "pipeline", "level",
                  "trials", "success", "wrong_acc", "t_med_mm", "t_p95_mm", "r_med_deg", "r_p95_deg", "total_ms",
                  "fk_ms", "scan_ms", "prep_ms", "reg_ms");
    };
    auto row = [](const std::string& pipeline, const std::string& level, const Samples& s) {
      std::printf("%-8s %-7s %6d %7.0f%% %8.0f%% %10.2f %10.2f %10.3f %10.3f %9.1f %7.3f %7.2f %7.2f %7.2f\n",
                  pipeline.c_str(), level.c_str(), s.n(), 100.0 * s.rate(s.success), 100.0 * s.rate(s.wrongly_accepted),
                  quantile(s.t_mm, 0.5), quantile(s.t_mm, 0.95), quantile(s.r_deg, 0.5), quantile(s.r_deg, 0.95),
                  quantile(s.total, 0.5), quantile(s.fk, 0.5), quantile(s.scan, 0.5), quantile(s.pre, 0.5),
                  quantile(s.reg, 0.5));
    };
    if (suites.count("ideal"))
    {
      header("ideal suite (the world is the model)");
      for (const auto& p : {"paper", "default"})
        for (const auto& level : levels)
          row(p, level.name, samples[p][level.name]);
      std::printf("tracking update: median %.1f ms, p95 %.1f ms\n", quantile(tracking_ms, 0.5),
                  quantile(tracking_ms, 0.95));
    }
    if (suites.count("realistic"))
    {
      std::printf("\n");
      header(("realistic suite (" + world_text + "; " + std::to_string(paper_mount_trials) +
              " trials at the paper's mount)").c_str());
      for (const auto& p : {"paper", "default"})
        for (const auto& level : levels)
          row(p, level.name, realistic[p][level.name]);
    }
    if (suites.count("multi"))
    {
      std::printf("\n");
      header(("realistic multi-frame (" + std::to_string(multi.n()) + " groups of " + std::to_string(kFramesPerGroup) +
              " frames, one camera each, default pipeline, medium guess; per group: best and median single frame)")
                 .c_str());
      row("joint", "medium", multi);
      row("single", "medium", single_all);
      std::printf("best single frame per group: translation median %.2f mm (p95 %.2f), rotation median %.3f deg\n"
                  "median single frame per group: translation median %.2f mm (p95 %.2f), rotation median %.3f deg\n",
                  quantile(best_single_t, 0.5), quantile(best_single_t, 0.95), quantile(best_single_r, 0.5),
                  quantile(median_single_t, 0.5), quantile(median_single_t, 0.95), quantile(median_single_r, 0.5));
    }
    std::fputs(mismatch_text.c_str(), stdout);
    if (world)
      std::printf("\nrealistic world: %s; built in %.0f ms, render median %.0f ms; intrinsics fit failures %d\n",
                  world_text.c_str(), world_build_ms, quantile(render_ms, 0.5), fit_failures);
    std::printf("peak RSS %.0f MB; time: ideal %.0f s, realistic %.0f s, multi %.0f s\n", peakRssMb(), ideal_s,
                realistic_s, multi_s);
    std::printf("components (median): forward kinematics + posing %.1f us, visible scan 512x424 %.2f ms, surface scan "
                "20k points %.2f ms\n",
                quantile(fk_us, 0.5), quantile(visible_ms, 0.5), quantile(surface_ms, 0.5));
  }

  return 0;
}
