#include "virtual_sensor_calibration/core/settings.h"

#include "virtual_sensor_calibration/core/common.h"

#include "yaml_text.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <functional>
#include <sstream>

namespace virtual_sensor_calibration
{
namespace
{
using S = CalibrationSettings;
using T = ParameterInfo::Type;

struct Entry
{
  ParameterInfo info;
  std::function<double(const S&)> get_number;
  std::function<void(S&, double)> set_number;
  std::function<std::string(const S&)> get_string;
  std::function<void(S&, const std::string&)> set_string;
  std::function<std::vector<double>(const S&)> get_list;
  std::function<void(S&, const std::vector<double>&)> set_list;
};

template <typename Member>
Entry numberEntry(ParameterInfo info, Member accessor)
{
  Entry e;
  e.info = std::move(info);
  e.get_number = [accessor](const S& s) { return static_cast<double>(accessor(const_cast<S&>(s))); };
  e.set_number = [accessor](S& s, double v) {
    using V = std::remove_reference_t<decltype(accessor(s))>;
    accessor(s) = static_cast<V>(v);
  };
  return e;
}

#define VSC_NUM(name, type, unit, lo, hi, doc, field) \
  numberEntry({name, type, unit, doc, lo, hi, {}}, [](S & s) -> auto& { return s.field; })

const char* modeName(VirtualScanMode m) { return m == VirtualScanMode::Visible ? "visible" : "surface"; }
const char* downsampleName(Downsample d)
{
  return d == Downsample::Voxel ? "voxel" : d == Downsample::Uniform ? "uniform" : "none";
}
const char* methodName(IcpMethod m) { return m == IcpMethod::PointToPlane ? "point_to_plane" : "point_to_point"; }

std::vector<Entry> buildTable()
{
  std::vector<Entry> t;
  {
    Entry e;
    e.info = {"virtual_scan_mode", T::String, "", "virtual sensor: 'visible' (depth-buffer render of what the camera sees) or 'surface' (whole-surface sampling)", 0, 0, {"visible", "surface"}};
    e.get_string = [](const S& s) { return std::string(modeName(s.virtual_sensor.mode)); };
    e.set_string = [](S& s, const std::string& v) { s.virtual_sensor.mode = v == "visible" ? VirtualScanMode::Visible : VirtualScanMode::Surface; };
    t.push_back(e);
  }
  t.push_back(VSC_NUM("virtual_resolution_fraction", T::Double, "", 0.05, 1.0, "visible mode: render at this fraction of the sensor resolution", virtual_sensor.resolution_fraction));
  t.push_back(VSC_NUM("virtual_min_pixel_rad", T::Double, "rad", 0.0, 0.1, "visible mode: the render's pixels are at least this wide at the image centre, whatever the camera (0: the fraction alone)", virtual_sensor.min_pixel_rad));
  t.push_back(VSC_NUM("surface_points", T::Int, "points", 100, 5e6, "surface mode: number of samples", virtual_sensor.surface_points));
  t.push_back(VSC_NUM("surface_density_per_m2", T::Double, "1/m^2", 0, 1e8, "surface mode: samples per square metre (0: use surface_points)", virtual_sensor.surface_density_per_m2));
  t.push_back(VSC_NUM("mesh_simplification_m", T::Double, "m", 0.0, 0.05, "the robot's meshes are simplified when loaded, to this geometric error (0: as loaded)", virtual_sensor.mesh_simplification_m));
  t.push_back(VSC_NUM("min_range_m", T::Double, "m", 0.0, 100.0, "real points nearer than this are dropped, and the model's surfaces nearer than this are not expected to be seen", preprocess.min_range_m));
  t.push_back(VSC_NUM("max_range_m", T::Double, "m", 0.01, 100.0, "real points farther than this are dropped, and the model's surfaces farther than this are not expected to be seen", preprocess.max_range_m));
  t.push_back(VSC_NUM("crop_margin_m", T::Double, "m", 0.0, 2.0, "margin around the posed robot's box for the crop", preprocess.crop_margin_m));
  t.push_back(VSC_NUM("remove_table_plane", T::Bool, "", 0, 1, "remove the dominant plane at or below the robot's base", preprocess.remove_table_plane));
  t.push_back(VSC_NUM("plane_distance_m", T::Double, "m", 0.001, 0.1, "inlier distance of the table plane", preprocess.plane_distance_m));
  {
    Entry e;
    e.info = {"downsample", T::String, "", "downsampling of both clouds: 'voxel' (pcl::VoxelGrid), 'uniform' (pcl::UniformSampling) or 'none'", 0, 0, {"voxel", "uniform", "none"}};
    e.get_string = [](const S& s) { return std::string(downsampleName(s.preprocess.downsample)); };
    e.set_string = [](S& s, const std::string& v) {
      s.preprocess.downsample = v == "voxel" ? Downsample::Voxel : v == "uniform" ? Downsample::Uniform : Downsample::None;
    };
    t.push_back(e);
  }
  t.push_back(VSC_NUM("edge_radius_px", T::Int, "px", 0, 20, "organized clouds: a real pixel with a missing or much nearer or farther neighbour within this radius is at a depth discontinuity and left out (0 = off)", preprocess.edge_radius_px));
  t.push_back(VSC_NUM("edge_jump_fraction", T::Double, "", 0.001, 1, "depth difference to a neighbour, as a fraction of the pixel's depth, that makes a discontinuity", preprocess.edge_jump_fraction));
  t.push_back(VSC_NUM("voxel_leaf_m", T::Double, "m", 0.001, 0.2, "leaf size of the voxel grid / uniform sampling", preprocess.voxel_leaf_m));
  t.push_back(VSC_NUM("max_points", T::Int, "points", 0, 1e7, "real points per frame after downsampling, a random subsample with a fixed seed (0 = all)", preprocess.max_points));
  t.push_back(VSC_NUM("outlier_removal", T::Bool, "", 0, 1, "statistical outlier removal on the real cloud", preprocess.outlier_removal));
  t.push_back(VSC_NUM("outlier_mean_k", T::Int, "points", 2, 200, "neighbours for the outlier statistics", preprocess.outlier_mean_k));
  t.push_back(VSC_NUM("outlier_stddev", T::Double, "sigma", 0.1, 10.0, "outlier threshold in standard deviations", preprocess.outlier_stddev));
  {
    Entry e;
    e.info = {"icp_method", T::String, "", "'point_to_plane' (virtual normals) or 'point_to_point'", 0, 0, {"point_to_plane", "point_to_point"}};
    e.get_string = [](const S& s) { return std::string(methodName(s.registration.method)); };
    e.set_string = [](S& s, const std::string& v) { s.registration.method = v == "point_to_plane" ? IcpMethod::PointToPlane : IcpMethod::PointToPoint; };
    t.push_back(e);
  }
  {
    Entry e;
    e.info = {"correspondence_schedule_m", T::DoubleList, "m", "coarse-to-fine maximum correspondence distances, one ICP stage each", 0.0005, 2.0, {}};
    e.get_list = [](const S& s) { return s.registration.correspondence_schedule_m; };
    e.set_list = [](S& s, const std::vector<double>& v) { s.registration.correspondence_schedule_m = v; };
    t.push_back(e);
  }
  t.push_back(VSC_NUM("point_to_plane_below_m", T::Double, "m", 0, 2, "point-to-plane only in stages whose correspondence distance is at most this (wider stages: point-to-point)", registration.point_to_plane_below_m));
  t.push_back(VSC_NUM("max_iterations_per_stage", T::Int, "iterations", 1, 1000, "ICP iterations per schedule stage", registration.max_iterations_per_stage));
  t.push_back(VSC_NUM("transformation_epsilon", T::Double, "m^2", 0, 1, "squared translation change that ends a stage", registration.transformation_epsilon));
  t.push_back(VSC_NUM("max_normal_angle_rad", T::Double, "rad", 0, 3.1416, "reject correspondences whose normals differ more (0 = off)", registration.max_normal_angle_rad));
  t.push_back(VSC_NUM("projective_refinement", T::Bool, "", 0, 1, "last refinement: each real pixel paired with the model rendered along the same ray, reweighted by a Tukey biweight at the residuals' robust scale (organized clouds only)", registration.projective_refinement));
  t.push_back(VSC_NUM("projective_iterations", T::Int, "iterations", 1, 100, "re-renders of the last refinement, at most (it stops once its step is well inside the precision its pixels give)", registration.projective_iterations));
  t.push_back(VSC_NUM("projective_gate_m", T::Double, "m", 0.001, 0.2, "last refinement: pixels whose real point is farther than this from the rendered model's surface, along its normal, are left out", registration.projective_gate_m));
  t.push_back(VSC_NUM("robust_scale_floor_m", T::Double, "m", 1e-5, 0.1, "last refinement: the robust scale of the residuals (1.4826 median absolute residual) is at least this", registration.robust_scale_floor_m));
  t.push_back(VSC_NUM("estimate_depth_offset", T::Bool, "", 0, 1, "last refinement: estimate the sensor's depth offset b (each depth z taken as s z + b)", registration.estimate_depth_offset));
  t.push_back(VSC_NUM("depth_offset_prior_m", T::Double, "m", 1e-5, 1, "1-sigma of the zero-mean prior of the depth offset", registration.depth_offset_prior_m));
  t.push_back(VSC_NUM("estimate_depth_scale", T::Bool, "", 0, 1, "last refinement: estimate the sensor's depth scale s", registration.estimate_depth_scale));
  t.push_back(VSC_NUM("depth_scale_prior", T::Double, "", 1e-6, 0.5, "1-sigma of the prior of s - 1", registration.depth_scale_prior));
  t.push_back(VSC_NUM("estimate_time_offset", T::Bool, "", 0, 1, "last refinement: estimate the camera-to-robot clock offset from frames of a moving robot (the robot a cloud saw is the one at its stamp + the offset)", registration.estimate_time_offset));
  t.push_back(VSC_NUM("time_offset_prior_s", T::Double, "s", 1e-5, 1, "1-sigma of the zero-mean prior of the time offset; frames that tell it less well than this (a still robot) hold it at 0", registration.time_offset_prior_s));
  t.push_back(VSC_NUM("estimate_joint_offsets", T::Bool, "", 0, 1, "last refinement: estimate each observable joint's encoder offset", registration.estimate_joint_offsets));
  t.push_back(VSC_NUM("joint_offset_prior_rad", T::Double, "rad", 1e-6, 0.5, "1-sigma of the zero-mean prior of a joint offset; a joint the frames tell less well than this is held at 0", registration.joint_offset_prior_rad));
  t.push_back(VSC_NUM("projective_max_points", T::Int, "points", 100, 1e6, "last refinement: pixels per frame, a regular grid over the model's image (half as many a frame in a solve of several frames)", registration.projective_max_points));
  t.push_back(VSC_NUM("trim_ratio", T::Double, "", 0.1, 1.0, "keep this fraction of the closest correspondences (1 = off)", registration.trim_ratio));
  t.push_back(VSC_NUM("max_rescans", T::Int, "scans", 0, 50, "outer loop: re-scans of the virtual robot from the corrected estimate", registration.max_rescans));
  t.push_back(VSC_NUM("rescan_translation_tolerance_m", T::Double, "m", 0, 1, "outer loop stops when the estimate moves less than this ...", registration.rescan_translation_tolerance_m));
  t.push_back(VSC_NUM("rescan_rotation_tolerance_rad", T::Double, "rad", 0, 1, "... and turns less than this", registration.rescan_rotation_tolerance_rad));
  t.push_back(VSC_NUM("grid_search", T::Bool, "", 0, 1, "nearest neighbours from KD-trees of the virtual scan (one per frame), bounded by each stage's correspondence distance (exact); false: PCL's kd-tree", registration.grid_search));
  t.push_back(VSC_NUM("search_epsilon", T::Double, "", 0, 10, "kd-tree only: approximate nearest-neighbour search, a neighbour within (1 + this) times the nearest distance is accepted (0 = exact)", registration.search_epsilon));
  t.push_back(VSC_NUM("threads", T::Int, "threads", 0, 64, "threads for the frames of a solve, a tracking update's refinement beside its checks, the start search and a render of 16k triangles or more (0: one per core, or OMP_NUM_THREADS when set; 1: single-core); the results do not depend on it", registration.threads));
  t.push_back(VSC_NUM("start_search", T::Bool, "", 0, 1, "refine the guess by a low-resolution depth-image search (turns up to about 10 deg) before ICP", registration.start_search));
  t.push_back(VSC_NUM("coarse_init", T::Bool, "", 0, 1, "when the first solution fails the quality gate or passes it more than 0.5 m or 50 deg from the guess, try start hypotheses: templates of the robot slid over the depth image, clusters of the cloud, turns of the guess", registration.coarse_init));
  t.push_back(VSC_NUM("coarse_rotation_step_rad", T::Double, "rad", 0, 1.5, "rotation offset of the start hypotheses", registration.coarse_rotation_step_rad));
  t.push_back(VSC_NUM("coarse_translation_step_m", T::Double, "m", 0, 1, "translation offset of the start hypotheses", registration.coarse_translation_step_m));
  t.push_back(VSC_NUM("coarse_crop_margin_m", T::Double, "m", 0, 2, "crop margin while the estimate is still coarse", registration.coarse_crop_margin_m));
  t.push_back(VSC_NUM("inlier_distance_m", T::Double, "m", 0.0005, 0.5, "a real point this close to the virtual surface is an inlier", quality.inlier_distance_m));
  t.push_back(VSC_NUM("max_rmse_m", T::Double, "m", 0.0001, 0.5, "quality gate: largest accepted inlier RMSE", quality.max_rmse_m));
  t.push_back(VSC_NUM("min_inlier_ratio", T::Double, "", 0, 1, "quality gate: smallest accepted inlier ratio of the cropped real points", quality.min_inlier_ratio));
  t.push_back(VSC_NUM("min_points", T::Int, "points", 10, 1e7, "quality gate: cropped real points needed per frame", quality.min_points));
  t.push_back(VSC_NUM("min_virtual_coverage", T::Double, "", 0, 1, "quality gate: fraction of the virtual scan matched by real points", quality.min_virtual_coverage));
  t.push_back(VSC_NUM("depth_tolerance_m", T::Double, "m", 0.001, 0.5, "quality gate: a real depth this close to the rendered model agrees", quality.depth_tolerance_m));
  t.push_back(VSC_NUM("min_depth_match", T::Double, "", 0, 1, "quality gate: fraction of the robot's pixels (rendered at the result) whose real depth, the median of the sensor's pixels each covers, agrees within depth_tolerance_m", quality.min_depth_match));
  t.push_back(VSC_NUM("max_see_through", T::Double, "", 0, 1, "quality gate: largest fraction of the robot's pixels where the camera sees through the model", quality.max_see_through));
  t.push_back(VSC_NUM("weak_observability_ratio", T::Double, "", 0, 1, "warn when the smallest / largest information eigenvalue is below this", quality.weak_observability_ratio));
  t.push_back(VSC_NUM("max_predicted_translation_m", T::Double, "m", 1e-6, 10, "quality gate: largest accepted predicted 1-sigma uncertainty of the camera centre (organized clouds)", quality.max_predicted_translation_m));
  t.push_back(VSC_NUM("suggest_next_pose", T::Bool, "", 0, 1, "after a calibration: say which next robot pose would help most (each joint moved by suggestion_step_rad either way from each frame's pose, compared by the information they add)", quality.suggest_next_pose));
  t.push_back(VSC_NUM("suggestion_step_rad", T::Double, "rad", 0.01, 3.1416, "the candidate poses of suggest_next_pose: one joint moved by this from a frame's pose", quality.suggestion_step_rad));
  t.push_back(VSC_NUM("max_predicted_rotation_rad", T::Double, "rad", 1e-6, 3.1416, "quality gate: largest accepted predicted 1-sigma uncertainty of the orientation (organized clouds)", quality.max_predicted_rotation_rad));
  t.push_back(VSC_NUM("tracking_smoothing", T::Double, "", 0.01, 1.0, "weight of a new tracking estimate", tracking.smoothing));
  t.push_back(VSC_NUM("bump_rmse_m", T::Double, "m", 0.0005, 0.5, "tracking residual that counts as a jump (camera knocked)", tracking.bump_rmse_m));
  t.push_back(VSC_NUM("bump_frames", T::Int, "frames", 1, 1000, "frames above bump_rmse_m before re-calibrating", tracking.bump_frames));
  return t;
}

const std::vector<Entry>& table()
{
  static const std::vector<Entry> t = buildTable();
  return t;
}

const Entry& entry(const std::string& name)
{
  for (const auto& e : table())
    if (e.info.name == name)
      return e;
  throw InputError("unknown parameter '" + name + "'");
}

std::string formatNumber(double v)
{
  std::ostringstream out;
  out << v;
  return out.str();
}

std::string rangeText(const ParameterInfo& info)
{
  return "[" + formatNumber(info.min_value) + ", " + formatNumber(info.max_value) + "]";
}
}  // namespace

CalibrationSettings CalibrationSettings::paperPipeline()
{
  CalibrationSettings s;
  s.virtual_sensor.mode = VirtualScanMode::Surface;
  s.virtual_sensor.surface_points = 20000;
  s.preprocess.downsample = Downsample::Uniform;
  s.registration.method = IcpMethod::PointToPoint;
  s.registration.correspondence_schedule_m = {0.05};
  s.registration.max_iterations_per_stage = 100;
  s.registration.transformation_epsilon = 1e-9;  // its ICP is the result: it runs to convergence
  s.registration.max_normal_angle_rad = 0.0;
  s.registration.trim_ratio = 1.0;
  s.registration.projective_refinement = false;
  s.preprocess.edge_radius_px = 0;
  s.registration.estimate_depth_offset = false;
  s.registration.estimate_joint_offsets = false;
  s.registration.max_rescans = 0;
  s.registration.coarse_init = false;
  s.registration.start_search = false;
  s.registration.grid_search = false;  // PCL's kd-tree, as the method was published
  s.preprocess.max_points = 0;
  return s;
}

const std::vector<ParameterInfo>& parameterTable()
{
  static const std::vector<ParameterInfo> infos = [] {
    std::vector<ParameterInfo> v;
    for (const auto& e : table())
      v.push_back(e.info);
    return v;
  }();
  return infos;
}

void setParameter(CalibrationSettings& settings, const std::string& name, double value)
{
  const Entry& e = entry(name);
  if (!e.set_number)
    throw InputError("parameter '" + name + "' takes " + (e.set_list ? "a list of numbers" : "a string"));
  if (!std::isfinite(value) || value < e.info.min_value || value > e.info.max_value)
    throw InputError("parameter '" + name + "' = " + formatNumber(value) + " is outside " + rangeText(e.info) +
                     (e.info.unit.empty() ? "" : " " + e.info.unit));
  if (e.info.type == T::Int && value != std::floor(value))
    throw InputError("parameter '" + name + "' = " + formatNumber(value) + " must be an integer");
  if (e.info.type == T::Bool && value != 0.0 && value != 1.0)
    throw InputError("parameter '" + name + "' must be true or false");
  e.set_number(settings, value);
}

void setParameter(CalibrationSettings& settings, const std::string& name, const std::string& value)
{
  const Entry& e = entry(name);
  if (!e.set_string)
    throw InputError("parameter '" + name + "' takes a number, not \"" + value + "\"");
  if (std::find(e.info.choices.begin(), e.info.choices.end(), value) == e.info.choices.end())
  {
    std::string choices;
    for (const auto& c : e.info.choices)
      choices += (choices.empty() ? "" : ", ") + c;
    throw InputError("parameter '" + name + "' = \"" + value + "\" is not one of: " + choices);
  }
  e.set_string(settings, value);
}

void setParameter(CalibrationSettings& settings, const std::string& name, const std::vector<double>& value)
{
  const Entry& e = entry(name);
  if (!e.set_list)
    throw InputError("parameter '" + name + "' does not take a list");
  if (value.empty())
    throw InputError("parameter '" + name + "' needs at least one value");
  for (double v : value)
    if (!std::isfinite(v) || v < e.info.min_value || v > e.info.max_value)
      throw InputError("parameter '" + name + "': value " + formatNumber(v) + " is outside " + rangeText(e.info) + " " +
                       e.info.unit);
  e.set_list(settings, value);
}

double getNumericParameter(const CalibrationSettings& settings, const std::string& name)
{
  const Entry& e = entry(name);
  if (!e.get_number)
    throw InputError("parameter '" + name + "' is not a number");
  return e.get_number(settings);
}

std::string getStringParameter(const CalibrationSettings& settings, const std::string& name)
{
  const Entry& e = entry(name);
  if (!e.get_string)
    throw InputError("parameter '" + name + "' is not a string");
  return e.get_string(settings);
}

std::vector<double> getListParameter(const CalibrationSettings& settings, const std::string& name)
{
  const Entry& e = entry(name);
  if (!e.get_list)
    throw InputError("parameter '" + name + "' is not a list");
  return e.get_list(settings);
}

std::string parameterValueText(const CalibrationSettings& settings, const std::string& name)
{
  const Entry& e = entry(name);
  std::string text;
  if (e.get_string)
    text = e.get_string(settings);
  else if (e.get_list)
  {
    text = "[";
    for (double v : e.get_list(settings))
      text += (text.size() > 1 ? ", " : "") + formatNumber(v);
    text += "]";
  }
  else if (e.info.type == T::Bool)
    text = e.get_number(settings) != 0.0 ? "true" : "false";
  else
    text = formatNumber(e.get_number(settings));
  if (!e.info.unit.empty() && e.info.type != T::Bool && e.info.type != T::String)
    text += " " + e.info.unit;
  return text;
}

void loadParametersYaml(const std::string& path, CalibrationSettings& settings)
{
  const YAML::Node root = loadYamlFile(path, "params file '" + path + "'");
  if (root.IsNull())
    return;
  if (!root.IsMap())
    throw InputError("params file '" + path + "': expected a map of name: value");
  for (const auto& kv : root)
  {
    const std::string key = kv.first.as<std::string>();
    const ParameterInfo* info = nullptr;
    for (const auto& p : parameterTable())
      if (p.name == key)
        info = &p;
    if (!info)
      throw InputError("params file '" + path + "': unknown key '" + key + "'");
    try
    {
      switch (info->type)
      {
        case T::String:
          setParameter(settings, key, kv.second.as<std::string>());
          break;
        case T::DoubleList:
          setParameter(settings, key, kv.second.as<std::vector<double>>());
          break;
        case T::Bool:
          setParameter(settings, key, kv.second.as<bool>() ? 1.0 : 0.0);
          break;
        default:
          setParameter(settings, key, kv.second.as<double>());
      }
    }
    catch (const YAML::Exception& e)
    {
      throw InputError("params file '" + path + "': key '" + key + "' has a value of the wrong type");
    }
    catch (const InputError& e)
    {
      throw InputError("params file '" + path + "': " + e.what());
    }
  }
}

std::string parameterTableMarkdown()
{
  const CalibrationSettings defaults;
  std::ostringstream out;
  out << "| parameter | default | range | description |\n|---|---|---|---|\n";
  for (const auto& p : parameterTable())
  {
    std::string range;
    if (p.type == T::String)
      for (const auto& c : p.choices)
        range += (range.empty() ? "" : " \\| ") + c;
    else if (p.type == T::Bool)
      range = "true \\| false";
    else
      range = rangeText(p) + (p.unit.empty() ? "" : " " + p.unit);
    out << "| `" << p.name << "` | " << parameterValueText(defaults, p.name) << " | " << range << " | " << p.description
        << " |\n";
  }
  return out.str();
}

}  // namespace virtual_sensor_calibration
