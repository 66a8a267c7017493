// Camera intrinsics for any camera (camera_info.h): the camera_info YAML reader, the pinhole fit from an
// organized cloud, the size and projection checks, the units of a cloud, the resolver's order, and the calibration
// of the SIA5 cell seen by a Kinect V2 (SD, QHD, HD), a RealSense and a ZED, with fitted intrinsics and with a
// camera_info file.
#include "fixtures.h"
#include "test_util.h"

#include "virtual_sensor_calibration/core/camera_info.h"
#include "virtual_sensor_calibration/core/frame_io.h"
#include "virtual_sensor_calibration/sim/kinect_simulator.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

namespace vsc = virtual_sensor_calibration;
using vsc::CameraIntrinsics;
using vsc_test::TempDir;

namespace
{
bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

CameraIntrinsics intrinsics(int width, int height, double fx, double fy, double cx, double cy)
{
  CameraIntrinsics K;
  K.width = width;
  K.height = height;
  K.fx = fx;
  K.fy = fy;
  K.cx = cx;
  K.cy = cy;
  return K;
}

struct Camera
{
  const char* name;
  CameraIntrinsics K;
};

// Nominal intrinsics of the cameras the package must work with (depth clouds in each camera's own image).
const std::vector<Camera>& cameras()
{
  static const std::vector<Camera> list = {
      {"Kinect V2 SD", CameraIntrinsics()},
      {"Kinect V2 QHD", intrinsics(960, 540, 529.97, 529.97, 477.44, 261.87)},
      {"Kinect V2 HD", intrinsics(1920, 1080, 1059.95, 1059.95, 954.88, 523.74)},
      {"RealSense 1280x720", intrinsics(1280, 720, 910.4, 910.1, 643.2, 366.8)},
      {"ZED 2i 960x540", intrinsics(960, 540, 534.6265, 534.6265, 478.0846, 260.9944)},
  };
  return list;
}

// camera_calibration_parsers' format, as `rosrun camera_calibration_parsers convert` and the ZED wrapper write it.
std::string cameraInfoYaml(const CameraIntrinsics& K, const std::string& projection = "")
{
  std::ostringstream o;
  o.precision(12);
  o << "image_width: " << K.width << "\nimage_height: " << K.height << "\ncamera_name: test\n"
    << "camera_matrix:\n  rows: 3\n  cols: 3\n  data: [" << K.fx << ", 0, " << K.cx << ", 0, " << K.fy << ", " << K.cy
    << ", 0, 0, 1]\n"
    << "distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0, 0, 0, 0, 0]\n"
    << "rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n"
    << "projection_matrix:\n  rows: 3\n  cols: 4\n  data: ";
  if (projection.empty())
    o << "[" << K.fx << ", 0, " << K.cx << ", 0, 0, " << K.fy << ", " << K.cy << ", 0, 0, 0, 1, 0]\n";
  else
    o << projection << "\n";
  return o.str();
}

// The `multi` fixture's view of the SIA5: the camera 1.7 m from the robot, looking at its middle.
Eigen::Isometry3d cellCamera()
{
  return vsc::lookAtOptical(Eigen::Vector3d(1.55, 0.65, 0.95), Eigen::Vector3d(0.15, 0.0, 0.35));
}
const vsc::JointPositions& cellJoints()
{
  static const vsc::JointPositions q = {{"joint_s", 0.3}, {"joint_l", 0.4}, {"joint_e", 0.2}, {"joint_u", 0.6},
                                        {"joint_r", 0.3}, {"joint_b", -0.5}, {"joint_t", 0.2}};
  return q;
}

pcl::PointCloud<pcl::PointXYZ>::Ptr render(const CameraIntrinsics& K, bool noise, unsigned seed = 3)
{
  vsc::KinectNoiseSettings n;
  n.enabled = noise;
  vsc::KinectSimulator sim(*vsc_test::sia5(), vsc::CellSettings(), n, K);
  return sim.render(cellJoints(), cellCamera(), seed).cloud;
}

// The finite points of a cloud, as an unorganized cloud.
pcl::PointCloud<pcl::PointXYZ>::Ptr unorganized(const pcl::PointCloud<pcl::PointXYZ>& cloud)
{
  pcl::PointCloud<pcl::PointXYZ>::Ptr out(new pcl::PointCloud<pcl::PointXYZ>);
  for (const auto& p : cloud)
    if (std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z))
      out->push_back(p);
  out->width = static_cast<std::uint32_t>(out->size());
  out->height = 1;
  return out;
}

void expectIntrinsicsNear(const CameraIntrinsics& a, const CameraIntrinsics& b, double tolerance_px)
{
  EXPECT_EQ(a.width, b.width);
  EXPECT_EQ(a.height, b.height);
  EXPECT_NEAR(a.fx, b.fx, tolerance_px);
  EXPECT_NEAR(a.fy, b.fy, tolerance_px);
  EXPECT_NEAR(a.cx, b.cx, tolerance_px);
  EXPECT_NEAR(a.cy, b.cy, tolerance_px);
}
}  // namespace

// ---- camera_info YAML ------------------------------------------------------------------------------------

TEST(CameraInfoYaml, ReadsTheCameraCalibrationParsersFormat)
{
  TempDir dir;
  const CameraIntrinsics zed = cameras()[4].K;
  const std::string path = dir.file("zed.yaml");
  vsc_test::writeFile(path, cameraInfoYaml(zed));
  expectIntrinsicsNear(vsc::loadCameraInfoYaml(path), zed, 1e-9);
}

// `rostopic echo -n 1 /camera/depth/camera_info > info.yaml`, as a ROS 1 (Noetic) rostopic writes it.
TEST(CameraInfoYaml, ReadsTheMessageAsRostopicEchoWritesIt)
{
  TempDir dir;
  const std::string path = dir.file("echo.yaml");
  vsc_test::writeFile(path,
                      "header: \n  seq: 1042\n  stamp: \n    secs: 1700000000\n    nsecs: 5000000\n"
                      "  frame_id: \"camera_depth_optical_frame\"\nheight: 720\nwidth: 1280\n"
                      "distortion_model: \"plumb_bob\"\nD: [0.0, 0.0, 0.0, 0.0, 0.0]\n"
                      "K: [910.4, 0.0, 643.2, 0.0, 910.1, 366.8, 0.0, 0.0, 1.0]\n"
                      "R: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]\n"
                      "P: [910.4, 0.0, 643.2, 0.0, 0.0, 910.1, 366.8, 0.0, 0.0, 0.0, 1.0, 0.0]\n"
                      "binning_x: 0\nbinning_y: 0\nroi: \n  x_offset: 0\n  y_offset: 0\n  height: 0\n  width: 0\n"
                      "  do_rectify: False\n---\n");
  expectIntrinsicsNear(vsc::loadCameraInfoYaml(path), cameras()[3].K, 1e-9);
  // Its own key names in its errors.
  vsc_test::writeFile(path, "height: 720\nwidth: 1280\nK: [910.4, 0.0, 643.2, 0.0, 910.1, 366.8, 0.0, 0.0]\n");
  EXPECT_INPUT_ERROR(vsc::loadCameraInfoYaml(path), "echo.yaml", "'K' needs a 'data' list of 9");
}

TEST(CameraInfoYaml, PrefersTheProjectionMatrix)
{
  // A depth cloud comes from the rectified image, which P describes; K is the raw camera's.
  TempDir dir;
  const std::string path = dir.file("c.yaml");
  vsc_test::writeFile(path, cameraInfoYaml(intrinsics(640, 480, 600, 601, 320, 240),
                                           "[590, 0, 315, 0, 0, 591, 238, 0, 0, 0, 1, 0]"));
  expectIntrinsicsNear(vsc::loadCameraInfoYaml(path), intrinsics(640, 480, 590, 591, 315, 238), 1e-9);
}

TEST(CameraInfoYaml, AZeroProjectionMatrixFallsBackToTheCameraMatrix)
{
  TempDir dir;
  const std::string path = dir.file("c.yaml");
  const CameraIntrinsics K = intrinsics(640, 480, 600, 601, 320, 240);
  vsc_test::writeFile(path, cameraInfoYaml(K, "[0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]"));
  expectIntrinsicsNear(vsc::loadCameraInfoYaml(path), K, 1e-9);
  // And a file without any projection matrix.
  vsc_test::writeFile(path, "image_width: 640\nimage_height: 480\n"
                            "camera_matrix: {rows: 3, cols: 3, data: [600, 0, 320, 0, 601, 240, 0, 0, 1]}\n");
  expectIntrinsicsNear(vsc::loadCameraInfoYaml(path), K, 1e-9);
}

TEST(CameraInfoYaml, BadFilesNameTheFileAndTheKey)
{
  const std::string k = "camera_matrix: {rows: 3, cols: 3, data: [600, 0, 320, 0, 601, 240, 0, 0, 1]}\n";
  const std::string size = "image_width: 640\nimage_height: 480\n";
  struct Case
  {
    const char* name;
    std::string content;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {"no width", "image_height: 480\n" + k, "'image_width'"},
      {"no height", "image_width: 640\n" + k, "'image_height'"},
      {"width not a number", "image_width: wide\nimage_height: 480\n" + k, "'image_width' is not an integer"},
      {"zero height", "image_width: 640\nimage_height: 0\n" + k, "'image_height' = 0"},
      {"no camera matrix", size, "no 'camera_matrix'"},
      {"short camera matrix", size + "camera_matrix: {rows: 3, cols: 3, data: [600, 0, 320, 0, 601, 240, 0, 0]}\n",
       "'camera_matrix' needs a 'data' list of 9"},
      {"camera matrix of text", size + "camera_matrix: {rows: 3, cols: 3, data: [600, 0, cx, 0, 601, 240, 0, 0, 1]}\n",
       "'camera_matrix' holds a value that is not a number"},
      {"non-finite value", size + "camera_matrix: {rows: 3, cols: 3, data: [.nan, 0, 320, 0, 601, 240, 0, 0, 1]}\n",
       "'camera_matrix' holds a value that is not finite"},
      {"column-major camera matrix",
       size + "camera_matrix: {rows: 3, cols: 3, data: [600, 0, 0, 0, 601, 0, 320, 240, 1]}\n",
       "'camera_matrix' is not of the form"},
      {"all zero (uncalibrated)",
       size + "camera_matrix: {rows: 3, cols: 3, data: [0, 0, 0, 0, 0, 0, 0, 0, 0]}\n"
              "projection_matrix: {rows: 3, cols: 4, data: [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]}\n",
       "positive focal lengths"},
      {"short projection matrix", size + k + "projection_matrix: {rows: 3, cols: 4, data: [600, 0, 320, 0]}\n",
       "'projection_matrix' needs a 'data' list of 12"},
      {"not a map", "- 1\n- 2\n", "expected a map"},
      {"not YAML", "image_width: [640\n", "not valid YAML"},
  };
  TempDir dir;
  for (const auto& c : cases)
  {
    SCOPED_TRACE(c.name);
    const std::string path = dir.file("bad.yaml");
    vsc_test::writeFile(path, c.content);
    try
    {
      vsc::loadCameraInfoYaml(path);
      ADD_FAILURE() << "accepted";
    }
    catch (const vsc::InputError& e)
    {
      EXPECT_TRUE(contains(e.what(), path)) << e.what();
      EXPECT_TRUE(contains(e.what(), c.expected)) << e.what();
    }
  }
  try
  {
    vsc::loadCameraInfoYaml(dir.file("missing.yaml"));
    ADD_FAILURE() << "a missing file was accepted";
  }
  catch (const vsc::InputError& e)
  {
    EXPECT_TRUE(contains(e.what(), "missing.yaml")) << e.what();
    EXPECT_TRUE(contains(e.what(), "not found")) << e.what();
  }
}

TEST(CameraInfoYaml, CheckIntrinsicsRejectsWhatNoCameraHas)
{
  EXPECT_NO_THROW(vsc::checkIntrinsics(CameraIntrinsics(), "defaults"));
  EXPECT_THROW(vsc::checkIntrinsics(intrinsics(0, 480, 600, 600, 320, 240), "t"), vsc::InputError);
  EXPECT_THROW(vsc::checkIntrinsics(intrinsics(640, 480, -600, 600, 320, 240), "t"), vsc::InputError);
  EXPECT_THROW(vsc::checkIntrinsics(intrinsics(640, 480, 600, 600, std::nan(""), 240), "t"), vsc::InputError);
}

// ---- the fit from an organized cloud ---------------------------------------------------------------------

TEST(IntrinsicsFit, ExactOnANoiseFreeOrganizedCloud)
{
  for (const Camera& camera : {cameras()[0], cameras()[4]})
  {
    SCOPED_TRACE(camera.name);
    const auto cloud = render(camera.K, false);
    const vsc::IntrinsicsFit fit = vsc::fitIntrinsicsFromCloud(*cloud);
    ASSERT_TRUE(fit.ok) << fit.reason;
    EXPECT_GT(fit.points, 10000);
    EXPECT_LT(fit.rms_px, 0.01);
    expectIntrinsicsNear(fit.intrinsics, camera.K, 0.01);
  }
}

TEST(IntrinsicsFit, CloseOnANoisyCloud)
{
  // Kinect V2 noise: 0.3 px lateral jitter, flying pixels along their own rays, axial noise.
  const CameraIntrinsics K = cameras()[3].K;
  const vsc::IntrinsicsFit fit = vsc::fitIntrinsicsFromCloud(*render(K, true));
  ASSERT_TRUE(fit.ok) << fit.reason;
  EXPECT_LT(fit.rms_px, 0.6);
  expectIntrinsicsNear(fit.intrinsics, K, 0.1);
}

TEST(IntrinsicsFit, AFewCorruptPixelsDoNotTiltTheFit)
{
  // Pixels whose points are a broken driver's: far off their rays, huge, or at a grazing angle.
  const CameraIntrinsics K = cameras()[0].K;
  auto cloud = render(K, false);
  std::size_t corrupted = 0;
  for (std::size_t i = 0; i < cloud->size() && corrupted < 40; i += 997)
  {
    auto& p = (*cloud)[i];
    if (!std::isfinite(p.z))
      continue;
    const pcl::PointXYZ bad[] = {{9999.0f, -5000.0f, 0.002f}, {3.0f, 2.0f, 0.5f}, {-2e4f, 0.0f, 1.0f}, {1e30f, 1.0f, 1.0f}};
    p = bad[corrupted++ % 4];
  }
  ASSERT_EQ(corrupted, 40u);
  const vsc::IntrinsicsFit fit = vsc::fitIntrinsicsFromCloud(*cloud);
  ASSERT_TRUE(fit.ok) << fit.reason;
  expectIntrinsicsNear(fit.intrinsics, K, 0.01);

  // Many such pixels are no camera's: refused, not fitted around.
  for (std::size_t i = 0; i < cloud->size(); i += 37)
    if (std::isfinite((*cloud)[i].z))
      (*cloud)[i] = pcl::PointXYZ(3.0f, 2.0f, 0.5f);
  const vsc::IntrinsicsFit refused = vsc::fitIntrinsicsFromCloud(*cloud);
  EXPECT_FALSE(refused.ok);
  EXPECT_TRUE(contains(refused.reason, "pinhole")) << refused.reason;
}

TEST(ScreenCloud, InfiniteAndHugePointsBecomeNaNAndTheOrganizationStays)
{
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>(4, 2));
  for (auto& p : *cloud)
    p = pcl::PointXYZ(0.1f, 0.2f, 1.0f);
  const float inf = std::numeric_limits<float>::infinity(), nan = std::numeric_limits<float>::quiet_NaN();
  (*cloud)[1].x = inf;
  (*cloud)[2].z = 2e4f;
  (*cloud)[3].y = nan;
  (*cloud)[4].z = -1e30f;
  cloud->is_dense = true;  // the header claims no NaN
  const vsc::ScreenedCloud s = vsc::screenCloud(cloud);
  EXPECT_EQ(s.usable, 4u);
  EXPECT_EQ(s.replaced, 3u);
  ASSERT_NE(s.cloud, cloud) << "the input is not changed in place";
  EXPECT_EQ(s.cloud->width, 4u);
  EXPECT_EQ(s.cloud->height, 2u);
  EXPECT_FALSE(s.cloud->is_dense);
  for (std::size_t i = 0; i < s.cloud->size(); ++i)
    EXPECT_EQ(vsc::usablePoint((*s.cloud)[i]), i == 0 || i >= 5) << i;
  EXPECT_TRUE(std::isinf((*cloud)[1].x));

  // A clean cloud is passed through as it is.
  pcl::PointCloud<pcl::PointXYZ>::Ptr clean(new pcl::PointCloud<pcl::PointXYZ>(3, 1));
  for (auto& p : *clean)
    p = pcl::PointXYZ(0.0f, 0.0f, 2.0f);
  clean->is_dense = true;
  EXPECT_EQ(vsc::screenCloud(clean).cloud, clean);
}

TEST(IntrinsicsFit, RefusesAnUnorganizedCloud)
{
  const vsc::IntrinsicsFit fit = vsc::fitIntrinsicsFromCloud(*unorganized(*render(CameraIntrinsics(), false)));
  EXPECT_FALSE(fit.ok);
  EXPECT_TRUE(contains(fit.reason, "not organized")) << fit.reason;
}

TEST(IntrinsicsFit, RefusesACloudThatIsNoPinholeCamera)
{
  // Radial distortion left in the points (a cloud from the raw, unrectified image).
  auto cloud = render(CameraIntrinsics(), false);
  for (auto& p : *cloud)
  {
    if (!std::isfinite(p.z))
      continue;
    const float a = p.x / p.z, b = p.y / p.z, k = 1.0f + 0.3f * (a * a + b * b);
    p.x *= k;
    p.y *= k;
  }
  const vsc::IntrinsicsFit fit = vsc::fitIntrinsicsFromCloud(*cloud);
  EXPECT_FALSE(fit.ok);
  EXPECT_TRUE(contains(fit.reason, "pinhole")) << fit.reason;
}

TEST(IntrinsicsFit, RefusesACloudWithTooFewPixels)
{
  pcl::PointCloud<pcl::PointXYZ> cloud(64, 48);
  for (auto& p : cloud)
    p.x = p.y = p.z = std::numeric_limits<float>::quiet_NaN();
  for (int i = 0; i < 10; ++i)
    cloud.at(i, i) = pcl::PointXYZ(0.0f, 0.0f, 1.0f);
  const vsc::IntrinsicsFit fit = vsc::fitIntrinsicsFromCloud(cloud);
  EXPECT_FALSE(fit.ok);
  EXPECT_TRUE(contains(fit.reason, "valid pixels")) << fit.reason;
}

// ---- size checks -----------------------------------------------------------------------------------------

TEST(IntrinsicsSize, MismatchPrintsBothSizesAndNamesTheInputs)
{
  const pcl::PointCloud<pcl::PointXYZ> cloud(512, 424);
  try
  {
    vsc::checkIntrinsicsMatchCloud(cameras()[4].K, cloud, "camera_info 'zed.yaml' and cloud 'kinect.pcd'");
    ADD_FAILURE() << "accepted";
  }
  catch (const vsc::InputError& e)
  {
    for (const char* part : {"960x540", "512x424", "zed.yaml", "kinect.pcd"})
      EXPECT_TRUE(contains(e.what(), part)) << e.what();
  }
  EXPECT_NO_THROW(vsc::checkIntrinsicsMatchCloud(CameraIntrinsics(), cloud, "same size"));
  EXPECT_NO_THROW(
      vsc::checkIntrinsicsMatchCloud(cameras()[4].K, pcl::PointCloud<pcl::PointXYZ>(5000, 1), "unorganized"));
}

TEST(IntrinsicsSize, ViewsOfOneCameraMustHaveOneSize)
{
  const pcl::PointCloud<pcl::PointXYZ> sd(512, 424), qhd(960, 540), loose(3000, 1), looser(4000, 1);
  EXPECT_NO_THROW(vsc::checkSameCameraSize(sd, "a", pcl::PointCloud<pcl::PointXYZ>(512, 424), "b"));
  EXPECT_NO_THROW(vsc::checkSameCameraSize(loose, "a", looser, "b"));
  try
  {
    vsc::checkSameCameraSize(sd, "cloud 'a.pcd'", qhd, "cloud 'b.pcd'");
    ADD_FAILURE() << "accepted";
  }
  catch (const vsc::InputError& e)
  {
    for (const char* part : {"960x540", "512x424", "a.pcd", "b.pcd"})
      EXPECT_TRUE(contains(e.what(), part)) << e.what();
  }
  EXPECT_THROW(vsc::checkSameCameraSize(sd, "a", loose, "b"), vsc::InputError);
}

// ---- the resolver's order ----------------------------------------------------------------------------------

TEST(IntrinsicsResolver, CameraInfoThenParametersThenFitThenDefaults)
{
  const CameraIntrinsics zed = cameras()[4].K;
  const auto cloud = render(zed, false);
  vsc::IntrinsicsResolver resolver;
  vsc::ResolvedIntrinsics r = resolver.resolve(*cloud, "cloud 'z.pcd'");
  EXPECT_EQ(r.source, vsc::IntrinsicsSource::FittedFromCloud);
  expectIntrinsicsNear(r.intrinsics, zed, 0.01);
  EXPECT_TRUE(contains(r.summary(), "fitted")) << r.summary();
  EXPECT_TRUE(contains(r.summary(), "z.pcd")) << r.summary();
  EXPECT_EQ(vsc::intrinsicsSourceName(r.source), "fitted");

  // Nominal values a little off the unit's own (0.2 %) are taken as given.
  CameraIntrinsics nominal = zed;
  nominal.fx = 535.7;
  resolver.setNominal(nominal, "parameters");
  r = resolver.resolve(*cloud, "cloud 'z.pcd'");
  EXPECT_EQ(r.source, vsc::IntrinsicsSource::Parameters);
  EXPECT_EQ(r.intrinsics.fx, 535.7);

  resolver.setCameraInfo(zed, "camera_info 'zed.yaml'");
  r = resolver.resolve(*cloud, "cloud 'z.pcd'");
  EXPECT_EQ(r.source, vsc::IntrinsicsSource::CameraInfo);
  EXPECT_TRUE(vsc::sameIntrinsics(r.intrinsics, zed));
  EXPECT_EQ(vsc::intrinsicsSourceName(r.source), "camera_info");

  // A camera_info of another size is an error, never replaced by the fit.
  resolver.setCameraInfo(CameraIntrinsics(), "camera_info 'kinect.yaml'");
  try
  {
    resolver.resolve(*cloud, "cloud 'z.pcd'");
    ADD_FAILURE() << "accepted";
  }
  catch (const vsc::InputError& e)
  {
    for (const char* part : {"960x540", "512x424", "kinect.yaml", "z.pcd"})
      EXPECT_TRUE(contains(e.what(), part)) << e.what();
  }
}

// Given intrinsics of the cloud's size that do not project its points to their own pixels: a camera_info of
// another stream of that size (a RealSense's colour camera for its depth cloud), nominal values far off, or a cloud
// that is not in the optical frame. Each is an error that prints both intrinsics, never a silently wrong result.
TEST(IntrinsicsResolver, GivenIntrinsicsThatDoNotProjectTheCloudAreAnInputError)
{
  const CameraIntrinsics depth = intrinsics(1280, 720, 641.9, 641.9, 637.6, 357.3);
  const CameraIntrinsics colour = cameras()[3].K;  // 1280x720, fx 910.4
  const auto cloud = render(depth, true);
  EXPECT_NEAR(vsc::medianReprojectionPx(depth, *cloud), 0.0, 0.5);
  EXPECT_GT(vsc::medianReprojectionPx(colour, *cloud), 50.0);
  EXPECT_LT(vsc::medianReprojectionPx(colour, *unorganized(*cloud)), 0.0);  // no pixels to compare
  {
    vsc::IntrinsicsResolver resolver;
    resolver.setCameraInfo(colour, "camera_info 'color.yaml'");
    EXPECT_INPUT_ERROR(resolver.resolve(*cloud, "cloud 'depth.pcd'"), "color.yaml", "depth.pcd", "fx 910.40",
                       "fx 641.90", "another stream");
  }
  {
    // Unorganized, the same cloud reaches outside the colour camera's narrower view.
    vsc::IntrinsicsResolver resolver;
    resolver.setCameraInfo(colour, "camera_info 'color.yaml'");
    EXPECT_INPUT_ERROR(resolver.resolve(*unorganized(*cloud), "cloud 'loose.pcd'"), "color.yaml", "loose.pcd",
                       "field of view", "fx 910.40");
    resolver.setCameraInfo(depth, "camera_info 'depth.yaml'");
    EXPECT_EQ(resolver.resolve(*unorganized(*cloud), "cloud 'loose.pcd'").source, vsc::IntrinsicsSource::CameraInfo);
  }
  {
    // Nominal values 5 % off: the error says to leave them out; without them the fit is taken.
    CameraIntrinsics nominal = depth;
    nominal.fx = nominal.fy = 1.05 * depth.fx;
    vsc::IntrinsicsResolver resolver;
    resolver.setNominal(nominal, "the ~fx ... parameters");
    EXPECT_INPUT_ERROR(resolver.resolve(*cloud, "cloud 'depth.pcd'"), "~fx", "depth.pcd", "Leave them out");
    EXPECT_EQ(vsc::IntrinsicsResolver().resolve(*cloud, "cloud").source, vsc::IntrinsicsSource::FittedFromCloud);
  }
  {
    // The same cloud in a body frame (x forward, z up): its own pixels give no pinhole camera either.
    pcl::PointCloud<pcl::PointXYZ> body = *cloud;
    for (auto& p : body)
      p = pcl::PointXYZ(p.z, -p.x, -p.y);
    vsc::IntrinsicsResolver resolver;
    resolver.setCameraInfo(depth, "camera_info 'depth.yaml'");
    EXPECT_INPUT_ERROR(resolver.resolve(body, "cloud 'body.pcd'"), "depth.yaml", "body.pcd", "no pinhole camera",
                       "body frame (x forward");
    // Without intrinsics the fit fails, and says the same.
    EXPECT_INPUT_ERROR(vsc::IntrinsicsResolver().resolve(body, "cloud 'body.pcd'"), "body.pcd",
                       "body frame (x forward", "give the cloud in the camera's optical frame");
    // A cloud that is no camera's in either frame gets no such hint.
    pcl::PointCloud<pcl::PointXYZ> scrambled = *cloud;
    for (std::size_t i = 0; i < scrambled.size(); ++i)
      std::swap(scrambled[i], scrambled[(i * 7919) % scrambled.size()]);
    try
    {
      vsc::IntrinsicsResolver().resolve(scrambled, "cloud 'scrambled.pcd'");
      ADD_FAILURE() << "accepted";
    }
    catch (const vsc::InputError& e)
    {
      EXPECT_FALSE(contains(e.what(), "body frame")) << e.what();
      EXPECT_TRUE(contains(e.what(), "give the camera's camera_info")) << e.what();
    }
  }
}

// A cloud in millimetres, organized or not: the calibration names the frame and the unit, whatever its intrinsics.
TEST(CloudUnits, ACloudInMillimetresIsAnInputError)
{
  const auto cloud = render(CameraIntrinsics(), true);
  const double metres = vsc::medianRangeM(*cloud);
  EXPECT_GT(metres, 1.0);
  EXPECT_LT(metres, 6.0);
  EXPECT_NO_THROW(vsc::checkMetricUnits(*cloud, "frame 0"));
  vsc::Calibrator calibrator(vsc_test::sia5(), vsc::CalibrationSettings(), CameraIntrinsics());
  // Organized, unorganized, and organized with the pixels without a return at the origin (as some drivers put them).
  for (const char* kind : {"organized", "unorganized", "origin"})
  {
    SCOPED_TRACE(kind);
    const bool organized = std::string(kind) != "unorganized";
    pcl::PointCloud<pcl::PointXYZ>::Ptr mm(
        new pcl::PointCloud<pcl::PointXYZ>(organized ? *cloud : *unorganized(*cloud)));
    for (auto& p : *mm)
      if (std::isfinite(p.z))
        p.getVector3fMap() *= 1000.0f;
      else if (std::string(kind) == "origin")
        p.x = p.y = p.z = 0.0f;
    EXPECT_NEAR(vsc::medianRangeM(*mm), 1000.0 * metres, 50.0 * metres);
    const vsc::CalibrationFrame good{cloud, cellJoints()}, bad{mm, cellJoints()};
    EXPECT_INPUT_ERROR(calibrator.calibrate({good, bad}, cellCamera()), "frame 1", "millimetres", "metres");
  }
  // A cloud with hardly any point: the median of those there.
  pcl::PointCloud<pcl::PointXYZ> sparse(512, 424);
  for (auto& p : sparse)
    p.x = p.y = p.z = std::numeric_limits<float>::quiet_NaN();
  sparse[1000] = pcl::PointXYZ(0.0f, 0.0f, 2.0f);
  EXPECT_FLOAT_EQ(vsc::medianRangeM(sparse), 2.0f);
}

TEST(IntrinsicsResolver, KeepsTheFitWhileTheSizeStays)
{
  vsc::IntrinsicsResolver resolver;
  const vsc::ResolvedIntrinsics first = resolver.resolve(*render(CameraIntrinsics(), true, 1), "cloud 1");
  const vsc::ResolvedIntrinsics second = resolver.resolve(*render(CameraIntrinsics(), true, 2), "cloud 2");
  EXPECT_TRUE(vsc::sameIntrinsics(first.intrinsics, second.intrinsics));
  EXPECT_EQ(second.origin, "cloud 1");
  // Another size is fitted again.
  const vsc::ResolvedIntrinsics other = resolver.resolve(*render(cameras()[1].K, false), "cloud 3");
  EXPECT_EQ(other.intrinsics.width, 960);
  EXPECT_EQ(other.origin, "cloud 3");
}

TEST(IntrinsicsResolver, UnorganizedCloudsGetTheKinectDefaultsOnlyWhenTheyFit)
{
  // The simulated sensor's rays pass through jittered points of their pixels, so they lie on no pixel grid.
  vsc::IntrinsicsResolver resolver;
  const vsc::ResolvedIntrinsics r = resolver.resolve(*unorganized(*render(CameraIntrinsics(), true)), "cloud 'k.pcd'");
  EXPECT_EQ(r.source, vsc::IntrinsicsSource::Default);
  EXPECT_TRUE(vsc::sameIntrinsics(r.intrinsics, CameraIntrinsics()));
  EXPECT_TRUE(contains(r.summary(), "unorganized")) << r.summary();
  ASSERT_TRUE(r.image);  // its points fill the Kinect V2's pixels
  EXPECT_EQ(r.image->width, 512u);
  EXPECT_TRUE(contains(r.summary(), "placed on their pixels")) << r.summary();
}

// An unorganized cloud of a wider camera, whose rays lie on no grid (jittered), reaches outside the Kinect V2's view:
// it gets a camera of its points' own spacing that holds them all, and is placed on its pixels.
TEST(IntrinsicsResolver, AnUnorganizedCloudOfAnotherCameraGetsACameraOfItsOwnSpacing)
{
  const CameraIntrinsics zed = cameras()[4].K;
  const auto loose = unorganized(*render(zed, true));
  vsc::IntrinsicsResolver resolver;
  const vsc::ResolvedIntrinsics r = resolver.resolve(*loose, "cloud 'z.pcd'");
  EXPECT_EQ(r.source, vsc::IntrinsicsSource::CoveringPoints);
  EXPECT_EQ(vsc::intrinsicsSourceName(r.source), "covering");
  EXPECT_TRUE(contains(r.summary(), "spacing")) << r.summary();
  // Pixels of the points' spacing, or up to a third larger where jittered rays would leave too many holes.
  EXPECT_GT(r.intrinsics.fx, 0.65 * zed.fx) << r.summary();
  EXPECT_LT(r.intrinsics.fx, 1.1 * zed.fx) << r.summary();
  EXPECT_EQ(vsc::fractionOutsideView(r.intrinsics, *loose), 0.0);
  ASSERT_TRUE(r.image) << r.summary();
  const vsc::PointsAsImage placement = vsc::imageOfPoints(r.intrinsics, *loose);
  EXPECT_LT(placement.collided, vsc::kMaxCollidedFraction * loose->size());
  // A later view reaching further (2.5 % of its points) grows the camera by whole pixels; the first view's pixels stay
  // where they were. A few points beyond it are left out instead.
  pcl::PointCloud<pcl::PointXYZ> few_beyond = *loose, wider = *loose;
  few_beyond.push_back(pcl::PointXYZ(-3.0f, 0.0f, 2.0f));  // 56 deg left of the axis
  EXPECT_TRUE(vsc::sameIntrinsics(resolver.resolve(few_beyond, "cloud 'z1.pcd'").intrinsics, r.intrinsics));
  for (std::size_t i = 0; i < loose->size(); i += 40)
  {
    pcl::PointXYZ p = (*loose)[i];
    p.x = -1.5f * p.z;  // 56 deg left of the axis
    wider.push_back(p);
  }
  const vsc::ResolvedIntrinsics grown = resolver.resolve(wider, "cloud 'z2.pcd'");
  EXPECT_EQ(grown.intrinsics.fx, r.intrinsics.fx);
  const double shift = grown.intrinsics.cx - r.intrinsics.cx;
  EXPECT_GT(shift, 100.0);
  EXPECT_NEAR(shift, std::round(shift), 1e-9);
  EXPECT_EQ(vsc::fractionOutsideView(grown.intrinsics, wider), 0.0);
  EXPECT_EQ(grown.origin, "cloud 'z.pcd'");
  // A cloud with its points behind the camera is not in an optical frame.
  pcl::PointCloud<pcl::PointXYZ> body = *loose;
  for (auto& p : body)
    p = pcl::PointXYZ(p.z, -p.x, -p.y);
  EXPECT_INPUT_ERROR(vsc::IntrinsicsResolver().resolve(body, "cloud 'body.pcd'"), "body.pcd", "behind the camera",
                     "optical frame");
}

// ---- unorganized clouds as images ---------------------------------------------------------------------------

// A depth image's cloud: each pixel's point on its own ray, with the sensor's depth noise along the ray.
pcl::PointCloud<pcl::PointXYZ>::Ptr depthImageCloud(const CameraIntrinsics& K, unsigned seed = 3)
{
  auto cloud = render(K, true, seed);
  vsc_test::putPointsOnTheirRays(*cloud, K);
  return cloud;
}

// Whether `image` is `organized` seen through a window starting at its pixel (u0, v0): the same points, NaN alike.
void expectWindowOf(const pcl::PointCloud<pcl::PointXYZ>& image, const pcl::PointCloud<pcl::PointXYZ>& organized,
                    int u0, int v0)
{
  std::size_t differ = 0, points = 0;
  for (int v = 0; v < static_cast<int>(organized.height); ++v)
    for (int u = 0; u < static_cast<int>(organized.width); ++u)
    {
      const auto& p = organized.at(u, v);
      const int iu = u - u0, iv = v - v0;
      const bool inside = iu >= 0 && iv >= 0 && iu < static_cast<int>(image.width) && iv < static_cast<int>(image.height);
      if (!std::isfinite(p.z))
      {
        differ += inside && std::isfinite(image.at(iu, iv).z);
        continue;
      }
      ++points;
      differ += !inside || image.at(iu, iv).getVector3fMap() != p.getVector3fMap();
    }
  EXPECT_GT(points, 1000u);
  EXPECT_EQ(differ, 0u) << "of " << points << " points";
}

TEST(RayGrid, AnUnorganizedDepthImageGivesItsPixelGridAndItsImageBack)
{
  for (const auto& camera : cameras())
  {
    SCOPED_TRACE(camera.name);
    const CameraIntrinsics& K = camera.K;
    const auto organized = depthImageCloud(K);
    const auto loose = unorganized(*organized);
    const vsc::IntrinsicsFit fit = vsc::intrinsicsFromRayGrid(*loose);
    ASSERT_TRUE(fit.ok) << fit.reason;
    EXPECT_NEAR(fit.intrinsics.fx, K.fx, 1e-4 * K.fx);
    EXPECT_NEAR(fit.intrinsics.fy, K.fy, 1e-4 * K.fy);
    EXPECT_LT(fit.rms_px, 0.01);
    // The principal point up to whole pixels: where the image of the points starts.
    const double u0 = K.cx - fit.intrinsics.cx, v0 = K.cy - fit.intrinsics.cy;
    EXPECT_NEAR(u0, std::round(u0), 0.01);
    EXPECT_NEAR(v0, std::round(v0), 0.01);
    EXPECT_GE(std::round(u0), 0.0);
    EXPECT_LE(fit.intrinsics.width + std::round(u0), K.width);
    const vsc::PointsAsImage placement = vsc::imageOfPoints(fit.intrinsics, *loose);
    EXPECT_EQ(placement.placed, loose->size());
    EXPECT_EQ(placement.collided + placement.outside, 0u);
    std::string why;
    EXPECT_TRUE(vsc::usableAsImage(placement, why)) << why;
    expectWindowOf(*placement.image, *organized, static_cast<int>(std::round(u0)), static_cast<int>(std::round(v0)));
  }
}

TEST(RayGrid, RaysThatLieOnNoGridAreNotTakenForOne)
{
  const CameraIntrinsics K = cameras()[4].K;
  // Lateral noise: the simulated sensor's rays pass through jittered points of their pixels.
  vsc::IntrinsicsFit fit = vsc::intrinsicsFromRayGrid(*unorganized(*render(K, true)));
  EXPECT_FALSE(fit.ok);
  EXPECT_TRUE(contains(fit.reason, "pixel grid")) << fit.reason;
  // The depth image's cloud turned by 2 deg about the camera's y axis (not the camera's optical frame).
  auto turned = unorganized(*depthImageCloud(K));
  const Eigen::Matrix3f R = Eigen::AngleAxisf(2.0f * static_cast<float>(M_PI) / 180.0f, Eigen::Vector3f::UnitY()).matrix();
  for (auto& p : *turned)
    p.getVector3fMap() = R * p.getVector3fMap();
  fit = vsc::intrinsicsFromRayGrid(*turned);
  EXPECT_FALSE(fit.ok);
  EXPECT_TRUE(contains(fit.reason, "pixel grid")) << fit.reason;
  // An organized cloud has its pixels already; a handful of points is no grid.
  EXPECT_FALSE(vsc::intrinsicsFromRayGrid(*depthImageCloud(K)).ok);
  pcl::PointCloud<pcl::PointXYZ> few;
  for (int i = 0; i < 50; ++i)
    few.push_back(pcl::PointXYZ(0.01f * i, 0.0f, 1.0f));
  EXPECT_FALSE(vsc::intrinsicsFromRayGrid(few).ok);
}

// The columns of a depth image's cloud from `first` to `last`, unorganized.
pcl::PointCloud<pcl::PointXYZ>::Ptr columns(const pcl::PointCloud<pcl::PointXYZ>& organized, int first, int last)
{
  pcl::PointCloud<pcl::PointXYZ> window(static_cast<std::uint32_t>(last - first + 1), organized.height);
  for (int v = 0; v < static_cast<int>(organized.height); ++v)
    for (int u = first; u <= last; ++u)
      window.at(u - first, v) = organized.at(u, v);
  return unorganized(window);
}

TEST(RayGrid, ThePixelGridGrowsToHoldEveryCloudOfTheCamera)
{
  const CameraIntrinsics K = cameras()[4].K;
  const auto organized = depthImageCloud(K);
  const auto left = columns(*organized, 100, 600), right = columns(*organized, 350, 900);
  const vsc::IntrinsicsFit a = vsc::intrinsicsFromRayGrid(*left), b = vsc::intrinsicsFromRayGrid(*right);
  ASSERT_TRUE(a.ok && b.ok) << a.reason << b.reason;
  const std::optional<CameraIntrinsics> both = vsc::unionOfRayGrids(a.intrinsics, b.intrinsics);
  ASSERT_TRUE(both);
  EXPECT_NEAR(both->cx, K.cx - 100.0, 0.01);
  EXPECT_EQ(both->width, 801);
  expectIntrinsicsNear(*vsc::unionOfRayGrids(b.intrinsics, a.intrinsics), *both, 0.01);
  CameraIntrinsics other = b.intrinsics;
  other.fx *= 1.01;
  EXPECT_FALSE(vsc::unionOfRayGrids(a.intrinsics, other));
  other = b.intrinsics;
  other.cx += 0.5;
  EXPECT_FALSE(vsc::unionOfRayGrids(a.intrinsics, other));

  // The resolver: the first cloud's grid, grown for the second; the first then comes back on the grown one.
  vsc::IntrinsicsResolver resolver;
  const vsc::ResolvedIntrinsics first = resolver.resolve(*left, "cloud 'left.pcd'");
  EXPECT_EQ(first.source, vsc::IntrinsicsSource::FittedFromRays);
  EXPECT_EQ(vsc::intrinsicsSourceName(first.source), "fitted");
  EXPECT_EQ(first.intrinsics.width, 501);
  ASSERT_TRUE(first.image);
  EXPECT_TRUE(contains(first.summary(), "pixel grid")) << first.summary();
  const vsc::ResolvedIntrinsics second = resolver.resolve(*right, "cloud 'right.pcd'");
  EXPECT_TRUE(vsc::sameIntrinsics(second.intrinsics, *both));
  EXPECT_EQ(second.origin, "cloud 'left.pcd'");
  const vsc::ResolvedIntrinsics again = resolver.resolve(*left, "cloud 'left.pcd'");
  EXPECT_TRUE(vsc::sameIntrinsics(again.intrinsics, *both));
  ASSERT_TRUE(again.image && second.image);
  pcl::PointCloud<pcl::PointXYZ> left_only = *organized;
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u)
      if (u < 100 || u > 600)
        left_only.at(u, v).z = std::numeric_limits<float>::quiet_NaN();
  expectWindowOf(*again.image, left_only, 100, 0);

  // Both views of one run at once: each placed on the grown grid, whichever comes first.
  std::vector<pcl::PointCloud<pcl::PointXYZ>::ConstPtr> views = {left, right};
  const vsc::ResolvedIntrinsics both_views =
      vsc::IntrinsicsResolver().resolveViews(views, {"cloud 'left.pcd'", "cloud 'right.pcd'"});
  EXPECT_TRUE(vsc::sameIntrinsics(both_views.intrinsics, *both));
  for (const auto& view : views)
  {
    EXPECT_EQ(view->width, 801u);
    EXPECT_EQ(view->height, static_cast<std::uint32_t>(K.height));
  }
  expectWindowOf(*views[0], left_only, 100, 0);
  // Views of two cameras (a grid, and jittered rays of a camera of their own spacing) are no views of one camera.
  views = {left, unorganized(*render(K, true))};
  EXPECT_INPUT_ERROR(vsc::IntrinsicsResolver().resolveViews(views, {"cloud 'left.pcd'", "cloud 'jittered.pcd'"}),
                     "images of one camera", "left.pcd", "camera_info");
}

TEST(IntrinsicsResolver, UnorganizedCloudsComeBackAsImagesOfTheirIntrinsics)
{
  const CameraIntrinsics K = cameras()[3].K;  // RealSense 1280x720
  const auto organized = depthImageCloud(K);
  {
    // With its camera_info: the image itself.
    vsc::IntrinsicsResolver resolver;
    resolver.setCameraInfo(K, "camera_info 'rs.yaml'");
    const vsc::ResolvedIntrinsics r = resolver.resolve(*unorganized(*organized), "cloud 'rs.pcd'");
    EXPECT_EQ(r.source, vsc::IntrinsicsSource::CameraInfo);
    ASSERT_TRUE(r.image);
    expectWindowOf(*r.image, *organized, 0, 0);
    EXPECT_TRUE(contains(r.summary(), "placed on its pixels")) << r.summary();
    // Lateral noise moves some points to a neighbouring pixel: still an image, with a few pixels lost.
    const auto jittered = unorganized(*render(K, true));
    const vsc::PointsAsImage placement = vsc::imageOfPoints(K, *jittered);
    EXPECT_GT(placement.collided, 0u);
    EXPECT_LT(placement.collided, vsc::kMaxCollidedFraction * jittered->size());
    EXPECT_TRUE(resolver.resolve(*jittered, "cloud 'jittered.pcd'").image);
  }
  {
    // A thinned cloud (every third pixel in each direction) would be mostly holes: used as it is.
    pcl::PointCloud<pcl::PointXYZ> thinned;
    for (int v = 0; v < K.height; v += 3)
      for (int u = 0; u < K.width; u += 3)
        if (std::isfinite(organized->at(u, v).z))
          thinned.push_back(organized->at(u, v));
    vsc::IntrinsicsResolver resolver;
    resolver.setCameraInfo(K, "camera_info 'rs.yaml'");
    EXPECT_FALSE(resolver.resolve(thinned, "cloud 'thin.pcd'").image);
    std::string why;
    EXPECT_FALSE(vsc::usableAsImage(vsc::imageOfPoints(K, thinned), why));
    EXPECT_TRUE(contains(why, "neighbour")) << why;
    // Every other column (as a voxel grid of about two pixels leaves a cloud): no point alone, but holes between
    // them, where image normals and depth checks would find too few neighbours. Used as it is.
    pcl::PointCloud<pcl::PointXYZ> columns_only;
    for (int v = 0; v < K.height; ++v)
      for (int u = 0; u < K.width; u += 2)
        if (std::isfinite(organized->at(u, v).z))
          columns_only.push_back(organized->at(u, v));
    const vsc::PointsAsImage striped = vsc::imageOfPoints(K, columns_only);
    EXPECT_LT(striped.alone, striped.placed / 100);
    EXPECT_FALSE(vsc::usableAsImage(striped, why));
    EXPECT_TRUE(contains(why, "holes")) << why;
    EXPECT_FALSE(resolver.resolve(columns_only, "cloud 'striped.pcd'").image);
    // Two views merged into one cloud share pixels: used as it is.
    pcl::PointCloud<pcl::PointXYZ> merged = *unorganized(*organized);
    merged += *unorganized(*depthImageCloud(K, 9));
    EXPECT_FALSE(vsc::usableAsImage(vsc::imageOfPoints(K, merged), why));
    EXPECT_TRUE(contains(why, "share a pixel")) << why;
  }
}

// ---- calibration with any camera -----------------------------------------------------------------------------

// The SIA5 cell from a 3 cm / 3 deg guess, for each camera: with the intrinsics fitted from the noisy cloud,
// and with the camera's camera_info file.
TEST(AnyCamera, CalibratesWithFittedIntrinsicsAndWithCameraInfo)
{
  const Eigen::Isometry3d truth = cellCamera();
  Eigen::Isometry3d guess = truth;
  guess.translation() += 0.03 * Eigen::Vector3d(0.6, -0.48, 0.64);
  const Eigen::Vector3d axis = Eigen::Vector3d(0.3, -1.0, 0.5).normalized();
  guess.linear() = truth.linear() * Eigen::AngleAxisd(3.0 * vsc::kDegToRad, axis).toRotationMatrix();
  ASSERT_NEAR(vsc_test::errorMm(guess, truth), 30.0, 1e-6);
  ASSERT_NEAR(vsc_test::errorDeg(guess, truth), 3.0, 1e-6);
  TempDir dir;
  for (const Camera& camera : cameras())
  {
    SCOPED_TRACE(camera.name);
    const vsc::CalibrationFrame frame{render(camera.K, true, 5), cellJoints()};
    const std::string info = dir.file("camera_info.yaml");
    vsc_test::writeFile(info, cameraInfoYaml(camera.K));
    vsc::IntrinsicsResolver fitted, given;
    given.setCameraInfo(vsc::loadCameraInfoYaml(info), "camera_info");
    for (auto* resolver : {&fitted, &given})
    {
      const vsc::ResolvedIntrinsics K = resolver->resolve(*frame.cloud, "cloud");
      SCOPED_TRACE(K.summary());
      // This checks the intrinsics, not the gate on the predicted uncertainty (test_calibration does): a far
      // camera's single view may predict a little over its default of 1 mm.
      vsc::CalibrationSettings settings;
      settings.quality.max_predicted_translation_m = 0.003;
      vsc::Calibrator calibrator(vsc_test::sia5(), settings, K.intrinsics);
      const vsc::CalibrationResult result = calibrator.calibrate({frame}, guess);
      EXPECT_TRUE(result.converged) << result.reason;
      EXPECT_LT(vsc_test::errorMm(result.T_base_camera, truth), 3.0);
      EXPECT_LT(vsc_test::errorDeg(result.T_base_camera, truth), 0.2);
      std::string key = std::string(camera.name) + " " + vsc::intrinsicsSourceName(K.source);
      std::replace(key.begin(), key.end(), ' ', '_');
      RecordProperty(key + "_mm", std::to_string(vsc_test::errorMm(result.T_base_camera, truth)));
    }
  }
}

// The cell's camera moved by about the bench's 3 cm / 3 deg level.
Eigen::Isometry3d cellGuessSmall()
{
  Eigen::Isometry3d guess = cellCamera();
  guess.translation() += 0.03 * Eigen::Vector3d(0.6, -0.48, 0.64);
  guess.linear() = guess.linear() * Eigen::AngleAxisd(3.0 * vsc::kDegToRad, Eigen::Vector3d::UnitY()).toRotationMatrix();
  return guess;
}

// The defaults, with the gate's bound on the predicted uncertainty at 3 mm: the cell's camera sees the robot from afar.
vsc::CalibrationSettings cellViewSettings()
{
  vsc::CalibrationSettings settings;
  settings.quality.max_predicted_translation_m = 0.003;
  return settings;
}

// A depth image's cloud that still carries radial lens distortion (as the Azure Kinect's and the Orbbec Femto's
// drivers publish them, the points unprojected through the lens model): the pixel (u, v) holds the point whose ray
// the lens bends onto it, u = fx a (1 + k1 r^2) + cx for a = x / z. Of two points on one pixel the nearer is kept.
// The image is K's; `rays` may be of a wider camera, whose rays a barrel lens bends into K's image.
pcl::PointCloud<pcl::PointXYZ>::Ptr withLensDistortion(const pcl::PointCloud<pcl::PointXYZ>& rays,
                                                       const CameraIntrinsics& K, double k1)
{
  pcl::PointXYZ nan;
  nan.x = nan.y = nan.z = std::numeric_limits<float>::quiet_NaN();
  pcl::PointCloud<pcl::PointXYZ>::Ptr out(new pcl::PointCloud<pcl::PointXYZ>(K.width, K.height, nan));
  out->is_dense = false;
  for (const auto& p : rays)
  {
    if (!std::isfinite(p.z))
      continue;
    const double a = p.x / p.z, b = p.y / p.z, k = 1.0 + k1 * (a * a + b * b);
    const int u = static_cast<int>(std::lround(K.fx * a * k + K.cx)), v = static_cast<int>(std::lround(K.fy * b * k + K.cy));
    if (u < 0 || v < 0 || u >= K.width || v >= K.height)
      continue;
    auto& q = out->at(u, v);
    if (!std::isfinite(q.z) || p.z < q.z)
      q = p;
  }
  return out;
}

TEST(AnyCamera, AnOrganizedCloudWithLensDistortionIsPlacedOnItsCameraInfosPixels)
{
  const CameraIntrinsics K = cameras()[4].K;  // ZED 960x540
  const auto rays = depthImageCloud(K, 5);
  const auto distorted = withLensDistortion(*rays, K, -0.12);
  ASSERT_GT(vsc::medianReprojectionPx(K, *distorted), vsc::kMaxReprojectionPx);
  ASSERT_FALSE(vsc::fitIntrinsicsFromCloud(*distorted).ok);
  // Without its camera_info: its pixels give no pinhole camera, and the error says what to give.
  EXPECT_INPUT_ERROR(vsc::IntrinsicsResolver().resolve(*distorted, "cloud 'azure.pcd'"), "azure.pcd", "pinhole",
                     "give the camera's camera_info");
  // With it: each point back on the pixel of its own ray.
  vsc::IntrinsicsResolver resolver;
  resolver.setCameraInfo(K, "camera_info 'azure.yaml'");
  const vsc::ResolvedIntrinsics r = resolver.resolve(*distorted, "cloud 'azure.pcd'");
  EXPECT_EQ(r.source, vsc::IntrinsicsSource::CameraInfo);
  ASSERT_TRUE(r.image);
  EXPECT_TRUE(r.image_undistorts);
  EXPECT_TRUE(contains(r.summary(), "lens distortion")) << r.summary();
  std::size_t placed = 0, moved = 0;
  for (std::size_t i = 0; i < r.image->size(); ++i)
    if (std::isfinite((*r.image)[i].z))
    {
      ++placed;
      moved += (*r.image)[i].getVector3fMap() != (*rays)[i].getVector3fMap();
    }
  EXPECT_GT(placed, 100000u);
  EXPECT_EQ(moved, 0u);
  // And calibrated as the undistorted cloud is, from the cell's 3 cm / 3 deg guess.
  const Eigen::Isometry3d truth = cellCamera();
  const Eigen::Isometry3d guess = cellGuessSmall();
  const vsc::CalibrationSettings settings = cellViewSettings();
  vsc::Calibrator calibrator(vsc_test::sia5(), settings, K);
  const vsc::CalibrationResult result = calibrator.calibrate({{r.image, cellJoints()}}, guess);
  EXPECT_TRUE(result.converged) << result.reason;
  EXPECT_LT(vsc_test::errorMm(result.T_base_camera, truth), 3.0);
  EXPECT_LT(vsc_test::errorDeg(result.T_base_camera, truth), 0.2);
  // The camera_info of another stream still is an error: the cloud's own pixels give a pinhole camera.
  CameraIntrinsics other = K;
  other.fx = other.fy = 1.3 * K.fx;
  resolver.setCameraInfo(other, "camera_info 'other.yaml'");
  EXPECT_INPUT_ERROR(resolver.resolve(*rays, "cloud 'rays.pcd'"), "other.yaml", "another stream");
}

TEST(AnyCamera, AWideLensAndAMildOneArePlacedOnTheCameraInfosPixelsToo)
{
  const CameraIntrinsics K = cameras()[4].K;  // ZED 960x540
  // The rays of a camera 120 px wider on every side, for the rays that a barrel lens bends into the image.
  CameraIntrinsics wide = K;
  wide.width += 240;
  wide.height += 240;
  wide.cx += 120;
  wide.cy += 120;
  const auto rays = depthImageCloud(wide, 5);
  const Eigen::Isometry3d truth = cellCamera();
  const Eigen::Isometry3d guess = cellGuessSmall();
  const vsc::CalibrationSettings settings = cellViewSettings();
  vsc::Calibrator calibrator(vsc_test::sia5(), settings, K);
  for (const double k1 : {-0.12, -0.02})
  {
    SCOPED_TRACE(k1);
    const auto distorted = withLensDistortion(*rays, K, k1);
    const double reprojection_px = vsc::medianReprojectionPx(K, *distorted);
    const double outside = vsc::fractionOutsideView(K, *distorted);
    if (k1 < -0.1)
    {
      // A wide lens: points beyond the pinhole view (once more than 1 % refused as another stream's camera_info).
      ASSERT_GT(reprojection_px, vsc::kMaxReprojectionPx);
      ASSERT_GT(outside, 0.01);
      ASSERT_LT(outside, vsc::kMaxOutsideDistortedFraction);
    }
    else
    {
      // A mild lens: within kMaxReprojectionPx (once used as it was, its edges' pixels looking along other rays).
      ASSERT_GT(reprojection_px, vsc::kDistortedReprojectionPx);
      ASSERT_LT(reprojection_px, vsc::kMaxReprojectionPx);
    }
    vsc::IntrinsicsResolver resolver;
    resolver.setCameraInfo(K, "camera_info 'lens.yaml'");
    const vsc::ResolvedIntrinsics r = resolver.resolve(*distorted, "cloud 'lens.pcd'");
    ASSERT_TRUE(r.image);
    EXPECT_TRUE(r.image_undistorts);
    EXPECT_EQ(r.outside_view > 0, outside > 0.0);
    if (outside > 0.0)
    {
      EXPECT_TRUE(contains(r.summary(), "outside its view left out")) << r.summary();
    }
    // Every point placed is back on the pixel of its own ray.
    std::size_t placed = 0, moved = 0;
    for (int v = 0; v < K.height; ++v)
      for (int u = 0; u < K.width; ++u)
        if (std::isfinite(r.image->at(u, v).z))
        {
          ++placed;
          moved += r.image->at(u, v).getVector3fMap() != rays->at(u + 120, v + 120).getVector3fMap();
        }
    EXPECT_GT(placed, 100000u);
    EXPECT_EQ(moved, 0u);
    const vsc::CalibrationResult result = calibrator.calibrate({{r.image, cellJoints()}}, guess);
    EXPECT_TRUE(result.converged) << result.reason;
    EXPECT_LT(vsc_test::errorMm(result.T_base_camera, truth), 3.0);
    EXPECT_LT(vsc_test::errorDeg(result.T_base_camera, truth), 0.2);
  }
  // A lens so wide that a third of its points lie beyond the pinhole view: refused, saying so.
  {
    CameraIntrinsics wider = K;
    wider.width += 1200;
    wider.height += 1200;
    wider.cx += 600;
    wider.cy += 600;
    const auto fisheye = withLensDistortion(*depthImageCloud(wider, 5), K, -0.22);
    ASSERT_GT(vsc::fractionOutsideView(K, *fisheye), vsc::kMaxOutsideDistortedFraction);
    vsc::IntrinsicsResolver resolver;
    resolver.setCameraInfo(K, "camera_info 'wfov.yaml'");
    EXPECT_INPUT_ERROR(resolver.resolve(*fisheye, "cloud 'wfov.pcd'"), "wfov.yaml", "wfov.pcd", "wide-angle",
                       "outside the view");
  }
  // A pinhole cloud whose camera_info is 0.6 % off its own intrinsics (a unit's calibration against another's) is
  // placed on the camera_info's pixels too, and still refused at 5 % (the camera_info of another stream).
  const auto pinhole = depthImageCloud(K, 5);
  for (const double scale : {1.006, 1.05})
  {
    SCOPED_TRACE(scale);
    CameraIntrinsics given = K;
    given.fx *= scale;
    given.fy *= scale;
    vsc::IntrinsicsResolver resolver;
    resolver.setCameraInfo(given, "camera_info 'unit.yaml'");
    if (scale > 1.01)
    {
      EXPECT_INPUT_ERROR(resolver.resolve(*pinhole, "cloud 'unit.pcd'"), "unit.yaml", "another stream");
      continue;
    }
    const double reprojection_px = vsc::medianReprojectionPx(given, *pinhole);
    ASSERT_GT(reprojection_px, vsc::kDistortedReprojectionPx);
    ASSERT_LT(reprojection_px, vsc::kMaxReprojectionPx);
    const vsc::ResolvedIntrinsics r = resolver.resolve(*pinhole, "cloud 'unit.pcd'");
    ASSERT_TRUE(r.image);
    EXPECT_TRUE(r.image_undistorts);
    EXPECT_LT(vsc::medianReprojectionPx(given, *r.image), 0.5);
    vsc::Calibrator unit(vsc_test::sia5(), settings, given);
    const vsc::CalibrationResult result = unit.calibrate({{r.image, cellJoints()}}, guess);
    EXPECT_TRUE(result.converged) << result.reason;
    EXPECT_LT(vsc_test::errorMm(result.T_base_camera, truth), 3.0);
  }
}

TEST(AnyCamera, AnIntrinsicsSizeThatDisagreesWithTheCloudIsAnInputError)
{
  // The Calibrator itself refuses, so no caller can get a silently wrong result.
  vsc::Calibrator calibrator(vsc_test::sia5(), vsc::CalibrationSettings(), cameras()[4].K);
  const vsc::CalibrationFrame frame{render(CameraIntrinsics(), false), cellJoints()};
  try
  {
    calibrator.calibrate({frame}, cellCamera());
    ADD_FAILURE() << "accepted";
  }
  catch (const vsc::InputError& e)
  {
    EXPECT_TRUE(contains(e.what(), "960x540")) << e.what();
    EXPECT_TRUE(contains(e.what(), "512x424")) << e.what();
  }
  EXPECT_THROW(calibrator.track(frame, cellCamera()), vsc::InputError);
  calibrator.setIntrinsics(CameraIntrinsics());
  EXPECT_TRUE(vsc::sameIntrinsics(calibrator.intrinsics(), CameraIntrinsics()));
  EXPECT_NO_THROW(calibrator.track(frame, cellCamera()));
}

int main(int argc, char** argv)
{
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
