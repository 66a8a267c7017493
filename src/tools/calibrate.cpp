// Offline calibration on PCD files or a recorded bag: the pose of the clouds' frame in the robot's base frame.
// Exit codes: 0 converged, 3 not converged (the JSON carries a "reason"), 2 bad input.
#include "bag_frames.h"
#include "image_report.h"
#include "tool_common.h"

#include <pcl/console/print.h>
#include "virtual_sensor_calibration/core/calibrator.h"
#include "virtual_sensor_calibration/core/camera_info.h"
#include "virtual_sensor_calibration/core/frame_io.h"
#include "virtual_sensor_calibration/core/result_io.h"

#include <sys/stat.h>

#include <iostream>

namespace vsc = virtual_sensor_calibration;

namespace
{
void usage(std::ostream& out)
{
  out << "usage: calibrate --urdf ROBOT.urdf --frame JOINTS.yaml CLOUD.pcd [--frame JOINTS2.yaml CLOUD2.pcd ...]\n"
         "                 --initial \"x y z roll pitch yaw\" [--base-frame LINK] [--params P.yaml]\n"
         "                 [--camera-info CAMERA.yaml] [--output RESULT.yaml [--child-frame FRAME]] [--report DIR]\n"
         "                 [--missing-joint NAME=POSITION ...] [--json]\n"
         "       calibrate --urdf ROBOT.urdf --bag FILE.bag (--initial \"x y z roll pitch yaw\" | --initial-frame FRAME)\n"
         "                 [--cloud-topic T] [--joint-topic T] [--camera-info-topic T] [--tf-topic T]\n"
         "                 [--tf-static-topic T] [--camera-frame FRAME]\n"
         "                 [--frames N] [--min-pose-change RAD] [--max-joint-velocity RAD_PER_S] [other options as above]\n"
         "  --initial   guessed pose of the clouds' frame in the base frame (m, rad, URDF roll-pitch-yaw)\n"
         "  --frame     a joint-state YAML and the cloud taken at that state; several frames are views of one\n"
         "              fixed camera with the robot in different poses, solved together\n"
         "  --camera-info  the camera's intrinsics (ROS camera_info YAML); without it they are fitted from the\n"
         "              organized cloud, or are the Kinect V2 defaults for an unorganized one\n"
         "  --params    YAML of tunables (see README); unknown keys are an error\n"
         "  --output    result YAML, plus .launch and .urdf snippets beside it\n"
         "  --child-frame  the clouds' frame, named in the --output files (default camera_optical)\n"
         "  --report    directory for before/after residual images (PNG)\n"
         "  --json      print one JSON object on stdout\n"
         "  --bag       a rosbag of the cell: the clouds taken while the robot held still, at distinct poses (the\n"
         "              nodelet's rules), with the bag's joint states, camera_info and TF\n"
         "  --cloud-topic / --joint-topic / --camera-info-topic  default /kinect2/sd/points, /joint_states, and\n"
         "              camera_info beside the cloud topic\n"
         "  --tf-topic / --tf-static-topic  the bag's TF topics (default /tf and /tf_static)\n"
         "  --camera-frame  the camera's root frame (kinect2_link): with its TF to the clouds' frame in the bag, the\n"
         "              --output files are for it\n"
         "  --initial-frame  a TF frame of the bag at the guessed pose of --camera-frame (or of the clouds' frame)\n"
         "  --frames    at most this many frames from the bag (default 5)\n"
         "  --min-pose-change  largest joint change (rad) that makes a pose distinct (default 0.05)\n"
         "  --max-joint-velocity  joint speed (rad/s) above which a cloud is not used (default 0.05)\n"
         "  --missing-joint  the position (rad, m) of a joint that the joints files or the bag's joint states may\n"
         "              lack (a gripper driven apart, a passive joint); where they have it, theirs is used\n"
         "  --list-params  print every tunable of --params (name, default, range, meaning) and exit\n"
         "exit: 0 converged, 3 not converged, 2 bad input\n";
}

struct Args
{
  std::string urdf, base_frame, params, output, report, camera_info, child_frame = "camera_optical";
  std::vector<std::pair<std::string, std::string>> frames;
  std::string initial;
  bool json = false, have_initial = false;
  vsc::tools::BagOptions bag;  ///< bag.path empty: PCD frames
};

Args parse(int argc, char** argv)
{
  Args a;
  bool have_initial = false, child_frame_given = false;
  for (int i = 1; i < argc; ++i)
  {
    const std::string arg = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc)
        throw vsc::InputError(arg + " needs a value");
      return argv[++i];
    };
    if (arg == "--urdf")
      a.urdf = next();
    else if (arg == "--frame")
    {
      const std::string joints = next();
      a.frames.emplace_back(joints, next());
    }
    else if (arg == "--initial")
      a.initial = next(), have_initial = true;
    else if (arg == "--base-frame")
      a.base_frame = next();
    else if (arg == "--params")
      a.params = next();
    else if (arg == "--camera-info")
      a.camera_info = next();
    else if (arg == "--output")
      a.output = next();
    else if (arg == "--child-frame")
    {
      a.child_frame = next();
      child_frame_given = true;
      if (a.child_frame.empty() || a.child_frame.find_first_of(" \t\n\"'<>&") != std::string::npos)
        throw vsc::InputError("--child-frame '" + a.child_frame + "' is not a TF frame name");
    }
    else if (arg == "--report")
      a.report = next();
    else if (arg == "--json")
      a.json = true;
    else if (arg == "--bag")
      a.bag.path = next();
    else if (arg == "--cloud-topic")
      a.bag.cloud_topic = next();
    else if (arg == "--joint-topic")
      a.bag.joint_topic = next();
    else if (arg == "--camera-info-topic")
      a.bag.camera_info_topic = next();
    else if (arg == "--tf-topic")
      a.bag.tf_topic = next();
    else if (arg == "--tf-static-topic")
      a.bag.tf_static_topic = next();
    else if (arg == "--camera-frame")
      a.bag.camera_frame = next();
    else if (arg == "--initial-frame")
      a.bag.initial_frame = next();
    else if (arg == "--frames")
      a.bag.max_frames = static_cast<int>(vsc::tools::parseNumber(next(), arg, 1, 50));
    else if (arg == "--min-pose-change")
      a.bag.rules.min_pose_change_rad = vsc::tools::parseNumber(next(), arg, 0.0, 10.0);
    else if (arg == "--max-joint-velocity")
      a.bag.rules.max_joint_velocity = vsc::tools::parseNumber(next(), arg, 0.0, 100.0);
    else if (arg == "--missing-joint")
    {
      const std::string value = next();
      const auto eq = value.find('=');
      if (eq == std::string::npos || eq == 0)
        throw vsc::InputError("--missing-joint '" + value + "': give NAME=POSITION (rad, or m for a prismatic joint)");
      // The nodelet's rules hold them for a bag; the joints files take them from there too.
      a.bag.rules.missing_joint_positions[value.substr(0, eq)] =
          vsc::tools::parseNumber(value.substr(eq + 1), "--missing-joint " + value.substr(0, eq), -1e6, 1e6);
    }
    else
      throw vsc::InputError("unknown argument '" + arg + "' (see --help)");
  }
  if (a.urdf.empty())
    throw vsc::InputError("--urdf is required");
  if (a.frames.empty() && a.bag.path.empty())
    throw vsc::InputError("at least one --frame JOINTS.yaml CLOUD.pcd, or --bag FILE.bag, is required");
  if (!a.frames.empty() && !a.bag.path.empty())
    throw vsc::InputError("give either --frame ... or --bag, not both");
  if (!a.bag.initial_frame.empty() && a.bag.path.empty())
    throw vsc::InputError("--initial-frame names a TF frame of a --bag");
  if (have_initial == !a.bag.initial_frame.empty())
    throw vsc::InputError(a.bag.path.empty() ? "--initial \"x y z roll pitch yaw\" is required"
                                             : "give either --initial \"x y z roll pitch yaw\" or --initial-frame");
  a.have_initial = have_initial;
  if (child_frame_given && a.output.empty())
    throw vsc::InputError("--child-frame names the frame in the --output files: give --output too");
  return a;
}

vsc::tools::Json intrinsicsJson(const vsc::ResolvedIntrinsics& r)
{
  vsc::tools::Json j;
  j.add("source", vsc::intrinsicsSourceName(r.source))
      .add("origin", r.origin)
      .add("width", r.intrinsics.width)
      .add("height", r.intrinsics.height)
      .add("fx", r.intrinsics.fx)
      .add("fy", r.intrinsics.fy)
      .add("cx", r.intrinsics.cx)
      .add("cy", r.intrinsics.cy);
  if (r.source == vsc::IntrinsicsSource::FittedFromCloud || r.source == vsc::IntrinsicsSource::FittedFromRays)
    j.add("fit_rms_px", r.fit.rms_px).add("fit_pixels", r.fit.points);
  if (r.image)
    j.add("placed_on_pixels", true);
  if (r.outside_view)
    j.add("outside_view_points", static_cast<int>(r.outside_view));
  return j;
}

vsc::tools::Json resultJson(const vsc::CalibrationResult& r, const vsc::ResolvedIntrinsics& intrinsics)
{
  using vsc::tools::Json;
  const Eigen::Isometry3d& T = r.T_base_camera;
  Json ms;
  ms.add("total", r.ms.total)
      .add("forward_kinematics", r.ms.forward_kinematics)
      .add("virtual_scan", r.ms.virtual_scan)
      .add("preprocess", r.ms.preprocess)
      .add("registration", r.ms.registration);
  Json obs;
  obs.add("eigenvalues", std::vector<double>(r.observability.eigenvalues.begin(), r.observability.eigenvalues.end()))
      .add("ratio", r.observability.ratio)
      .add("weak", r.observability.weak)
      .add("weakest_direction", r.observability.weak_direction);
  Json j;
  j.add("converged", r.converged)
      .add("frame_count", r.frame_count)
      .add("translation", vsc::tools::toVector(T.translation()))
      .add("rotation_xyzw", vsc::tools::quaternionXyzw(T.linear()))
      .add("rpy", vsc::tools::toVector(vsc::rpyFromRotation(T.linear())))
      .add("rmse_m", r.rmse_m)
      .add("inlier_ratio", r.inlier_ratio)
      .add("time_ms", ms);
  if (!r.converged)
    j.add("reason", r.reason);
  j.add("consistent", r.consistent);  // every check of the fit passed; converged also needs the uncertainty gate
  j.add("fitness", r.fitness)
      .add("depth_match_ratio", r.depth_match_ratio)
      .add("see_through_ratio", r.see_through_ratio)
      .add("iterations", r.iterations)
      .add("rescans", r.rescans)
      .add("hypotheses", r.hypotheses)
      .add("initial_rmse_m", r.initial_rmse_m)
      .add("initial_inlier_ratio", r.initial_inlier_ratio)
      .add("source_points", r.source_points)
      .add("target_points", r.target_points)
      .add("observability", obs)
      .add("intrinsics", intrinsicsJson(intrinsics));
  if (r.uncertainty.valid)
  {
    Json u;
    u.add("translation_m", r.uncertainty.translation_m)
        .add("rotation_rad", r.uncertainty.rotation_rad)
        .add("displacement_at_robot_m", r.uncertainty.displacement_m);
    j.add("uncertainty", u);
  }
  const vsc::ModelCorrections& c = r.corrections;
  if (c.depth_offset_estimated || c.depth_scale_estimated || c.time_offset_estimated || !c.joints.empty())
  {
    Json corr;
    if (c.depth_offset_estimated)
      corr.add("depth_offset_m", Json()
                                     .add("value", c.depth_offset_m)
                                     .add("sigma", c.depth_offset_sigma_m)
                                     .add("estimated", c.depth_offset_observed));
    if (c.depth_scale_estimated)
      corr.add("depth_scale",
               Json().add("value", c.depth_scale).add("sigma", c.depth_scale_sigma).add("estimated", c.depth_scale_observed));
    if (c.time_offset_estimated)
      corr.add("time_offset_s", Json()
                                    .add("value", c.time_offset_s)
                                    .add("sigma", c.time_offset_sigma_s)
                                    .add("estimated", c.time_offset_observed));
    if (!c.joints.empty())
    {
      Json joints;
      for (const auto& e : c.joints)
      {
        Json one;
        one.add("value", e.offset_rad).add("sigma", e.sigma_rad).add("estimated", e.estimated).add("observable", e.observable);
        if (!e.observability_hint.empty())
          one.add("hint", e.observability_hint);
        joints.add(e.joint, one);
      }
      corr.add("joint_offsets_rad", joints);
    }
    j.add("corrections", corr);
  }
  if (r.next_pose.valid)
  {
    const vsc::PoseSuggestion& p = r.next_pose;
    Json joints;
    for (const auto& q : p.joints)
      joints.add(q.first, q.second);
    std::string observable = "[";
    for (std::size_t i = 0; i < p.newly_observable.size(); ++i)
      observable += (i ? ", " : "") + Json::quote(p.newly_observable[i]);
    j.add("next_pose", Json()
                           .add("change", p.change)
                           .add("joints", joints)
                           .add("camera_sigma_m", p.camera_sigma_m)
                           .add("camera_sigma_after_m", p.camera_sigma_after_m)
                           .add("displacement_m", p.displacement_m)
                           .add("displacement_after_m", p.displacement_after_m)
                           .raw("newly_observable", observable + "]"));
  }
  std::string warnings = "[";
  for (std::size_t i = 0; i < r.warnings.size(); ++i)
    warnings += (i ? ", " : "") + Json::quote(r.warnings[i]);
  j.raw("warnings", warnings + "]");
  return j;
}
}  // namespace

int main(int argc, char** argv)
{
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);  // PCL's own notes are not for this tool's user
  for (int i = 1; i < argc; ++i)
  {
    if (std::string(argv[i]) == "--help" || std::string(argv[i]) == "-h")
    {
      usage(std::cout);
      return 0;
    }
    if (std::string(argv[i]) == "--list-params")
    {
      std::cout << vsc::parameterTableMarkdown();
      return 0;
    }
  }
  Args args;
  std::shared_ptr<vsc::RobotModel> model;
  vsc::CalibrationSettings settings;
  std::vector<vsc::CalibrationFrame> frames;
  std::vector<std::string> frame_names;  // the clouds, as messages name them
  vsc::ResolvedIntrinsics intrinsics;
  Eigen::Isometry3d T_initial = Eigen::Isometry3d::Identity();
  vsc::tools::BagFrames bag;
  try
  {
    args = parse(argc, argv);
    if (args.have_initial)
      T_initial = vsc::parseXyzRpy(args.initial, "--initial");
    if (!args.params.empty())
      vsc::loadParametersYaml(args.params, settings);
    vsc::RobotModelOptions options;
    options.base_frame = args.base_frame;
    options.mesh_simplification_m = settings.virtual_sensor.mesh_simplification_m;
    model = vsc::RobotModel::fromUrdfFile(args.urdf, options);
    const auto known = model->jointNames();
    vsc::checkMissingJointPositions(args.bag.rules.missing_joint_positions, model->activeJointNames(),
                                    "--missing-joint");
    for (const auto& f : args.frames)
    {
      vsc::CalibrationFrame frame;
      frame.joints = vsc::loadJointsYaml(f.first);
      vsc::checkJointNames(frame.joints, known, "joints file '" + f.first + "'");
      for (const auto& kv : args.bag.rules.missing_joint_positions)
        frame.joints.insert(kv);  // only where the file lacks the joint
      try
      {
        model->forwardKinematics(frame.joints);  // every joint the model moves has a position
      }
      catch (const vsc::InputError& e)
      {
        const bool lacking = std::string(e.what()).compare(0, 20, "joint positions lack") == 0;
        throw vsc::InputError("joints file '" + f.first + "': " + e.what() +
                              (lacking ? " (list them in the file, or give --missing-joint NAME=POSITION)" : ""));
      }
      frame.cloud = vsc::loadCloudPcd(f.second);
      frames.push_back(frame);
      frame_names.push_back("cloud '" + f.second + "'");
    }
    if (!args.bag.path.empty())
    {
      args.bag.base_frame = model->baseFrame();
      args.bag.rules.moving_frames = settings.registration.estimate_time_offset;
      bag = vsc::tools::readBagFrames(args.bag, *model, std::cerr);
      frames = bag.frames;
      for (std::size_t k = 0; k < frames.size(); ++k)
        frame_names.push_back("cloud at " + std::to_string(bag.stamps_s[k]) + " s in bag '" + args.bag.path + "'");
      if (bag.T_base_cloud_initial)
        T_initial = *bag.T_base_cloud_initial;
    }
    // One camera: every view the same size, all with the intrinsics given or fitted from the first.
    vsc::IntrinsicsResolver resolver;
    if (!args.camera_info.empty())
      resolver.setCameraInfo(vsc::loadCameraInfoYaml(args.camera_info), "camera_info '" + args.camera_info + "'");
    else if (bag.camera_info)
      resolver.setCameraInfo(*bag.camera_info, bag.camera_info_origin);
    // Unorganized clouds (and clouds with lens distortion) come back as images of the intrinsics.
    std::vector<pcl::PointCloud<pcl::PointXYZ>::ConstPtr> clouds;
    for (const auto& frame : frames)
      clouds.push_back(frame.cloud);
    try
    {
      intrinsics = resolver.resolveViews(clouds, frame_names);
    }
    catch (const vsc::InputError& e)
    {
      // Where the message asks for the camera's camera_info, say how to give it.
      const std::string message = e.what(), ask = "camera_info";
      if (!args.camera_info.empty() || message.size() < ask.size() ||
          message.compare(message.size() - ask.size(), ask.size(), ask) != 0)
        throw;
      throw vsc::InputError(message + " (--camera-info CAMERA.yaml)");
    }
    for (std::size_t f = 0; f < frames.size(); ++f)
      frames[f].cloud = clouds[f];
    std::cerr << "calibrate: intrinsics " << intrinsics.summary() << "\n";
    if (intrinsics.source == vsc::IntrinsicsSource::FittedFromCloud ||
        intrinsics.source == vsc::IntrinsicsSource::FittedFromRays ||
        intrinsics.source == vsc::IntrinsicsSource::CoveringPoints)
      std::cerr << "  (give --camera-info CAMERA.yaml to use the camera's own calibration instead)\n";
    if (intrinsics.source == vsc::IntrinsicsSource::Default)
      std::cerr << "  (for another camera, give --camera-info CAMERA.yaml)\n";
    if (!args.report.empty())
    {
      mkdir(args.report.c_str(), 0755);
      struct stat st;
      if (stat(args.report.c_str(), &st) != 0 || !S_ISDIR(st.st_mode))
        throw vsc::InputError("--report '" + args.report + "': cannot create the directory");
    }
  }
  catch (const vsc::InputError& e)
  {
    std::cerr << "calibrate: " << e.what() << "\n";
    return 2;
  }

  vsc::CalibrationResult result;
  try
  {
    std::cerr << "calibrate: " << frames.size() << " frame(s), initial guess " << vsc::tools::poseText(T_initial) << "\n";
    vsc::Calibrator calibrator(model, settings, intrinsics.intrinsics);
    result = calibrator.calibrate(frames, T_initial);
    if (settings.quality.suggest_next_pose)
      calibrator.suggestNextPose(frames, result);
  }
  catch (const vsc::InputError& e)
  {
    std::cerr << "calibrate: " << e.what() << "\n";
    return 2;
  }

  const Eigen::Isometry3d delta = T_initial.inverse() * result.T_base_camera;
  std::fprintf(stderr,
               "calibrate: %s\n  pose  %s\n  moved %.1f mm, %.2f deg from the guess\n  RMSE  %.2f mm (at the guess "
               "%.2f mm), inliers %.0f %%, %d ICP iterations, %d re-scans, %d hypotheses\n  time  %.1f ms (kinematics "
               "%.1f, virtual scan %.1f, preprocess %.1f, registration %.1f)\n",
               result.converged ? "converged" : ("NOT converged: " + result.reason).c_str(),
               vsc::tools::poseText(result.T_base_camera).c_str(), delta.translation().norm() * 1e3,
               Eigen::AngleAxisd(delta.linear()).angle() * vsc::kRadToDeg, result.rmse_m * 1e3,
               result.initial_rmse_m * 1e3, result.inlier_ratio * 100.0, result.iterations, result.rescans,
               result.hypotheses, result.ms.total, result.ms.forward_kinematics, result.ms.virtual_scan,
               result.ms.preprocess, result.ms.registration);
  if (result.uncertainty.valid)
    std::fprintf(stderr,
                 "  predicted 1-sigma: %.2f mm at the camera centre, %.3f deg, %.2f mm displacement at the robot\n",
                 result.uncertainty.translation_m * 1e3, result.uncertainty.rotation_rad * vsc::kRadToDeg,
                 result.uncertainty.displacement_m * 1e3);
  for (const auto& line : vsc::correctionsText(result.corrections))
    std::cerr << "  " << line << "\n";
  if (result.next_pose.valid)
    std::cerr << "  " << vsc::nextPoseText(result.next_pose) << "\n";
  for (const auto& w : result.warnings)
    std::cerr << "  warning: " << w << "\n";

  try
  {
    if (!args.output.empty())
    {
      if (!result.converged)
        std::cerr << "calibrate: not converged, " << args.output << " is left as it was\n";
      else
      {
        // With the camera's own chain from the bag, the file is for its root frame, as the nodelet writes it.
        const vsc::ResultRecord record =
            bag.T_camera_cloud
                ? vsc::makeRecord(result, model->baseFrame(), args.bag.camera_frame, bag.T_camera_cloud->inverse())
                : vsc::makeRecord(result, model->baseFrame(), args.child_frame);
        vsc::writeResultFiles(record, args.output, model.get());
        std::cerr << "calibrate: wrote " << args.output << " (+ .launch, .urdf"
                  << (vsc::hasJointOffsets(record) ? ", .joint_offsets.yaml, .joints.urdf" : "") << ")\n";
      }
    }
    if (!args.report.empty())
    {
      for (std::size_t f = 0; f < frames.size(); ++f)
      {
        const vsc::PosedRobot posed = model->forwardKinematics(frames[f].joints);
        vsc::tools::ResidualImageStats before, after;
        const std::string stem = args.report + "/frame" + std::to_string(f);
        vsc::tools::writePng(stem + "_before.png",
                             vsc::tools::residualImage(*model, posed, *frames[f].cloud, T_initial, intrinsics.intrinsics,
                                                       "frame " + std::to_string(f) + " before (initial guess)", &before));
        vsc::tools::writePng(stem + "_after.png",
                             vsc::tools::residualImage(*model, posed, *frames[f].cloud, result.T_base_camera,
                                                       intrinsics.intrinsics,
                                                       "frame " + std::to_string(f) + " after (result)", &after));
        std::fprintf(stderr, "calibrate: report %s_{before,after}.png, median distance %.1f mm -> %.1f mm\n",
                     stem.c_str(), before.median_mm, after.median_mm);
      }
    }
  }
  catch (const vsc::InputError& e)
  {
    std::cerr << "calibrate: " << e.what() << "\n";
    return 2;
  }

  if (args.json)
    std::cout << resultJson(result, intrinsics).str() << std::endl;
  else
    std::cout << "translation: [" << result.T_base_camera.translation().transpose() << "]\nrpy: ["
              << vsc::rpyFromRotation(result.T_base_camera.linear()).transpose() << "]\n";
  return result.converged ? 0 : 3;
}
