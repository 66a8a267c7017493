// The virtual sensor: what a depth camera at T_base_camera would measure of a posed triangle scene.
//
// Frames: the camera frame is an optical frame (REP 103: z forward, x right, y down). Points and
// normals of a VirtualScan are in the base frame.
#pragma once

#include "virtual_sensor_calibration/core/mesh.h"
#include "virtual_sensor_calibration/core/robot_model.h"

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <array>
#include <cstdint>
#include <vector>

namespace virtual_sensor_calibration
{
/// Pinhole intrinsics, pixels. Defaults: the Kinect V2 depth (IR) camera.
struct CameraIntrinsics
{
  int width = 512;
  int height = 424;
  double fx = 365.5;
  double fy = 365.5;
  double cx = 255.5;
  double cy = 207.5;

  /// The same camera at `fraction` of the resolution (0 < fraction <= 1).
  CameraIntrinsics scaled(double fraction) const;
  /// The same camera with pixels of at least `pixel_rad` across at the image centre: scaled down where its own are
  /// finer, as it is otherwise. A render for a coarse comparison then costs about the same for any camera.
  CameraIntrinsics withPixelsOf(double pixel_rad) const;
  /// The camera of every stride-th pixel in both directions: its pixel (u, v) is this one's (stride u, stride v).
  CameraIntrinsics strided(int stride) const;
  /// The camera of a window of the image: its pixel (u, v) is this one's (u0 + u, v0 + v).
  CameraIntrinsics window(int u0, int v0, int window_width, int window_height) const;
  /// The pixel nearest to the projection of a point in the optical frame (rounded half away from zero); false
  /// for a point not in front of the camera or projecting outside the image.
  /// Computed in the point's own precision (float: about twice as fast, for a low-resolution image).
  template <typename Scalar>
  bool pixelOf(Scalar x, Scalar y, Scalar z, int& u, int& v) const
  {
    if (!(z > Scalar(0)))
      return false;
    const Scalar inv_z = Scalar(1) / z;
    const Scalar uf = static_cast<Scalar>(fx) * x * inv_z + static_cast<Scalar>(cx);
    const Scalar vf = static_cast<Scalar>(fy) * y * inv_z + static_cast<Scalar>(cy);
    const Scalar half(0.5);
    const Scalar u_end = static_cast<Scalar>(width) - half, v_end = static_cast<Scalar>(height) - half;
    if (!(uf > -half && uf < u_end && vf > -half && vf < v_end))
      return false;
    u = static_cast<int>(uf + half);
    v = static_cast<int>(vf + half);
    return true;
  }
};

/// Which of a link's meshes a render takes (see LinkGeometry).
enum class MeshDetail
{
  Full,    ///< LinkGeometry::mesh: the last refinement, and the renders a result is shown or scored on
  Scan,    ///< LinkGeometry::scan_mesh where there is one: the virtual scans of the ICP stage
  Coarse,  ///< LinkGeometry::coarse_mesh where there is one: renders of a pixel of a centimetre or more
};

/// A scene of triangles in the base frame, each tagged with an id (a link index, or -1 for the environment).
struct TriangleScene
{
  std::vector<Eigen::Vector3f> vertices;  ///< base frame, shared by the triangles of a mesh
  std::vector<std::array<std::uint32_t, 3>> corners;  ///< per triangle: its corners' indices into `vertices`
  std::vector<Eigen::Vector3f> normal;  ///< unit outward face normals, base frame
  std::vector<int> tag;

  /// Corner k (0, 1 or 2) of triangle t.
  const Eigen::Vector3f& corner(std::size_t t, int k) const
  {
    return vertices[corners[t][static_cast<std::size_t>(k)]];
  }

  void clear();
  /// Room for this many triangles and vertices in all.
  void reserve(std::size_t triangles, std::size_t vertex_count);
  void add(const TriangleMesh& mesh, const Eigen::Isometry3f& T_base_mesh, int tag);
  /// The posed robot: every link's geometry, tagged with its link index, in the detail given.
  void addRobot(const RobotModel& model, const PosedRobot& posed, MeshDetail detail = MeshDetail::Full);
  std::size_t size() const { return tag.size(); }
};

/// A z-buffer render: per pixel the depth along the optical axis (NaN for no hit) and the triangle hit.
struct DepthImage
{
  int width = 0, height = 0;
  std::vector<float> depth_m;
  std::vector<std::int32_t> triangle;  ///< index into the scene, -1 for no hit
  std::vector<float> inverse_depth;  ///< the z-buffer (1 / depth, 0 for no hit), kept to be reused by the next render
  /// The second thread's z-buffer and triangles (see renderDepth), kept to be reused.
  std::vector<float> inverse_depth_second;
  std::vector<std::int32_t> triangle_second;
  /// The scene's vertices in the camera frame and their pixel coordinates (for those in front of the near plane),
  /// computed once a render and kept to be reused.
  std::vector<Eigen::Vector3f> vertex_camera;
  std::vector<Eigen::Vector2f> vertex_pixel;
};

/// Renders `scene` seen from T_base_camera into `out`. Back faces (normal pointing away from the camera)
/// are skipped when `cull_back_faces` is true. Depth is exact per pixel (ray-plane intersection). `threads` 2 or
/// more: a scene of many triangles (16k or more) is rasterized in two halves on two threads, to the same image.
void renderDepth(const TriangleScene& scene, const CameraIntrinsics& intrinsics, const Eigen::Isometry3d& T_base_camera,
                 bool cull_back_faces, DepthImage& out, int threads = 1);

/// Virtual measurement: points with their triangle normals and link indices, all in the base frame.
struct VirtualScan
{
  pcl::PointCloud<pcl::PointNormal> points;
  std::vector<int> link_index;
};

enum class VirtualScanMode
{
  Visible,  ///< the surfaces the camera sees from its pose (depth-buffer render)
  Surface   ///< area-uniform random samples of the whole surface, as in the original method
};

struct VirtualSensorSettings
{
  VirtualScanMode mode = VirtualScanMode::Visible;
  /// Visible mode: render at this fraction of the sensor resolution (0..1].
  double resolution_fraction = 0.5;
  /// Visible mode: the render's pixels are at least this wide at the image centre (rad; 0: the fraction alone), so
  /// that a camera of fine pixels costs what one of these would. The points are downsampled to a voxel leaf anyway.
  /// The default leaves a Kinect V2 (fx 365.5 px) at half its resolution and renders a 1280 x 720 RealSense
  /// (fx 912 px) at 0.22 of its own.
  double min_pixel_rad = 0.005;
  /// Surface mode: number of samples, or, when > 0, samples per square metre instead.
  int surface_points = 20000;
  double surface_density_per_m2 = 0.0;
  unsigned surface_seed = 42;
  /// The robot's meshes are simplified when the model is loaded, to this geometric error (m; 0: as loaded), so
  /// that a render costs about the same for a vendor mesh of 300k triangles as for a few thousand.
  double mesh_simplification_m = 0.0002;
};

/// Per-link data computed once (link frames); every scan moves it by the posed robot.
class VirtualSensor
{
public:
  /// `threads`: for each render (see renderDepth).
  VirtualSensor(const RobotModel& model, const CameraIntrinsics& intrinsics, const VirtualSensorSettings& settings,
                int threads = 1);

  /// Scans the posed robot from T_base_camera (the camera's optical frame in the base frame).
  void scan(const PosedRobot& posed, const Eigen::Isometry3d& T_base_camera, VirtualScan& out);

  const CameraIntrinsics& intrinsics() const { return intrinsics_; }
  const VirtualSensorSettings& settings() const { return settings_; }

private:
  void scanVisible(const PosedRobot& posed, const Eigen::Isometry3d& T_base_camera, VirtualScan& out);
  void scanSurface(const PosedRobot& posed, VirtualScan& out) const;

  const RobotModel& model_;
  CameraIntrinsics intrinsics_;
  CameraIntrinsics render_intrinsics_;
  VirtualSensorSettings settings_;
  int threads_;
  TriangleScene scene_;
  DepthImage depth_;
  // Surface sampling: cumulative triangle areas over all geometry, and each triangle's geometry index.
  std::vector<double> cumulative_area_;
  std::vector<std::pair<int, int>> triangle_ref_;  ///< (geometry index, triangle index)
  std::vector<Eigen::Vector3f> triangle_normal_;  ///< unit face normals in the link frame
};

}  // namespace virtual_sensor_calibration
