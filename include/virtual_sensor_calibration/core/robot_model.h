// The robot's shape at any joint configuration: a URDF parsed by urdfdom, link geometry loaded once
// (assimp meshes and tessellated primitives, in each link's frame), and forward kinematics.
//
// Frames: `base` is the URDF root link unless RobotModelOptions::base_frame names another link.
// forwardKinematics() returns T_base_link for every link.
#pragma once

#include "virtual_sensor_calibration/core/common.h"
#include "virtual_sensor_calibration/core/mesh.h"

#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace virtual_sensor_calibration
{
struct RobotModelOptions
{
  /// Load <collision> instead of <visual> geometry.
  bool use_collision = false;
  /// A link whose mesh cannot be loaded is skipped with a warning instead of failing.
  bool skip_missing_meshes = false;
  /// Explicit package name -> directory mappings for package:// URIs (searched first).
  std::map<std::string, std::string> package_dirs;
  /// Optional resolver for package:// URIs (the ROS layer plugs ros::package::getPath in).
  /// Returns an empty string when the package is unknown.
  std::function<std::string(const std::string&)> package_resolver;
  /// Frame the poses are expressed in; empty means the URDF root link.
  std::string base_frame;
  int cylinder_segments = 32;
  /// Meshes (not boxes, cylinders, spheres) are simplified when loaded, to this geometric error (m); 0 keeps
  /// them as they are. See simplifyMesh().
  double mesh_simplification_m = 0.0;
  /// The low-resolution renders (the start search, the start hypotheses, the depth checks: a pixel of 1 cm or
  /// more at 1 m) use the meshes simplified further, and cylinders of fewer sides, to this geometric error (m); 0:
  /// the same geometry.
  double coarse_mesh_error_m = 0.01;
  /// The virtual scans of the ICP stage (a pixel of 5 mm or more at 1 m, downsampled to 1 cm) use the meshes
  /// simplified to this geometric error (m); the last refinement, which makes the result, renders them as
  /// mesh_simplification_m leaves them. 0: the same meshes. Boxes, cylinders and spheres are scanned as they are.
  double scan_mesh_error_m = 0.001;
};

/// The geometry of one link (all its visuals, their origins and scales applied), in the link frame.
struct LinkGeometry
{
  std::string link;
  int link_index = -1;
  TriangleMesh mesh;
  /// The same surface within RobotModelOptions::coarse_mesh_error_m; empty when that has no fewer triangles.
  TriangleMesh coarse_mesh;
  /// The same surface within RobotModelOptions::scan_mesh_error_m, for the virtual scans; empty when that has no
  /// fewer triangles.
  TriangleMesh scan_mesh;
};

/// A posed robot: link transforms and the geometry bounding box, all in the base frame.
struct PosedRobot
{
  std::vector<Eigen::Isometry3d> T_base_link;  ///< indexed like RobotModel::linkNames()
  std::vector<Eigen::Isometry3f> T_base_geometry;  ///< indexed like RobotModel::geometry()
  Eigen::AlignedBox3d bounds_base;  ///< axis-aligned box of all posed geometry
  /// All geometry merged into one mesh in the base frame.
  TriangleMesh mergedMesh(const std::vector<LinkGeometry>& geometry) const;
};

/// An active joint as the base frame sees it at one configuration: what the derivative of the posed geometry
/// with respect to the joint's position needs.
struct JointAxis
{
  std::string name;
  bool revolute = true;  ///< else prismatic
  Eigen::Vector3d origin_base = Eigen::Vector3d::Zero();  ///< a point on the axis, base frame
  Eigen::Vector3d axis_base = Eigen::Vector3d::UnitZ();  ///< unit direction, base frame
  std::vector<char> moves_link;  ///< indexed like RobotModel::linkNames(): 1 where the joint moves the link
};

/// A movable joint as the URDF gives it: its origin in the parent link and its axis in the joint frame.
struct JointOrigin
{
  std::string name;
  bool revolute = true;  ///< else prismatic
  Eigen::Isometry3d T_parent_joint = Eigen::Isometry3d::Identity();
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  ///< unit
};

class RobotModel
{
public:
  /// `urdf_dir` anchors relative mesh paths. Throws InputError on invalid URDF or missing meshes.
  static std::shared_ptr<RobotModel> fromUrdfString(const std::string& urdf_xml, const RobotModelOptions& options = {},
                                                    const std::string& urdf_dir = "");
  /// A URDF file's meshes are looked for beside the path given and, where that is a symbolic link, beside the file
  /// it links to.
  static std::shared_ptr<RobotModel> fromUrdfFile(const std::string& path, const RobotModelOptions& options = {});

  const std::string& name() const { return name_; }
  const std::string& baseFrame() const { return base_frame_; }
  const std::string& rootLink() const { return root_link_; }
  const std::vector<std::string>& linkNames() const { return link_names_; }
  int linkIndex(const std::string& link) const;
  /// Joints whose positions must be given (movable, not mimic), in URDF order.
  const std::vector<std::string>& activeJointNames() const { return active_joints_; }
  bool hasJoint(const std::string& joint) const;
  /// Every joint of the URDF, fixed and mimic ones included.
  std::vector<std::string> jointNames() const;
  const std::vector<LinkGeometry>& geometry() const { return geometry_; }
  std::size_t triangleCount() const;

  /// T_base_link for every link and the posed geometry. Throws InputError naming every missing joint,
  /// or a joint whose position is not finite. Positions beyond the URDF limits only warn (once per joint).
  PosedRobot forwardKinematics(const JointPositions& positions) const;
  /// Same, reusing `out`'s storage (for per-frame use).
  void forwardKinematics(const JointPositions& positions, PosedRobot& out) const;

  /// Every active joint (activeJointNames() order) at `posed`. A joint upstream of the base frame (when the
  /// base is not the root) moves no link here.
  std::vector<JointAxis> jointAxes(const PosedRobot& posed) const;
  /// The URDF origin and axis of a movable joint. Throws InputError naming a joint that is unknown or fixed.
  JointOrigin jointOrigin(const std::string& joint) const;
  /// A joint's URDF limits. False when it has none (continuous); throws InputError for an unknown joint.
  bool jointLimits(const std::string& joint, double& lower, double& upper) const;

  /// Resolves a mesh URI (package://, file://, absolute, relative to the URDF). Empty if not found. A package is
  /// looked up in options.package_dirs, then options.package_resolver, then on ROS_PACKAGE_PATH, and last, for a
  /// URDF file (`urdf_dir` not empty), beside it: the URDF's directory or an ancestor (up to 4 levels) that
  /// declares the package or carries its name, or a directory of its name within one of them.
  static std::string resolveUri(const std::string& uri, const std::string& urdf_dir, const RobotModelOptions& options);

private:
  RobotModel() = default;
  /// Each mesh is resolved against the first of `urdf_dirs` that holds it.
  static std::shared_ptr<RobotModel> fromUrdf(const std::string& urdf_xml, const RobotModelOptions& options,
                                              const std::vector<std::string>& urdf_dirs);

  enum class JointType
  {
    Fixed,
    Revolute,
    Prismatic
  };
  struct Joint
  {
    std::string name;
    JointType type = JointType::Fixed;
    int parent_link = -1;
    int child_link = -1;
    Eigen::Isometry3d T_parent_joint = Eigen::Isometry3d::Identity();
    Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
    bool has_limits = false;
    double lower = 0.0, upper = 0.0;
    std::string mimic_of;  ///< empty unless mimic
    double multiplier = 1.0, offset = 0.0;
  };

  std::string name_, base_frame_, root_link_;
  std::vector<std::string> link_names_;
  std::vector<Joint> joints_;  ///< topological order: a parent's joint before its children's
  std::vector<std::string> active_joints_;
  std::vector<LinkGeometry> geometry_;
  int base_link_index_ = 0;
  mutable std::mutex warn_mutex_;
  mutable std::map<std::string, bool> warned_limits_;
};

}  // namespace virtual_sensor_calibration
