// Mesh loading (every supported format, from files written here), primitive tessellation and the
// TriangleMesh helpers.
#include "test_util.h"

#include "virtual_sensor_calibration/core/mesh.h"

#include <gtest/gtest.h>

#include <algorithm>

#include <cmath>
#include <sstream>

using namespace virtual_sensor_calibration;
using vsc_test::TempDir;
using vsc_test::writeFile;

namespace
{
constexpr double kTol = 1e-5;

void expectBounds(const TriangleMesh& m, const Eigen::Vector3d& min, const Eigen::Vector3d& max, double tol = kTol)
{
  ASSERT_FALSE(m.vertices.empty());
  const Eigen::AlignedBox3f box = m.bounds();
  for (int k = 0; k < 3; ++k)
  {
    EXPECT_NEAR(box.min()[k], min[k], tol) << "min, axis " << k;
    EXPECT_NEAR(box.max()[k], max[k], tol) << "max, axis " << k;
  }
}

// The fixture tetrahedron, moved by `offset`, in metres.
void expectTetrahedron(const TriangleMesh& m, const Eigen::Vector3d& offset = Eigen::Vector3d::Zero())
{
  EXPECT_EQ(m.triangles.size(), 4u);
  expectBounds(m, offset, offset + Eigen::Vector3d(vsc_test::kTetA, vsc_test::kTetB, vsc_test::kTetC));
  EXPECT_NEAR(m.surfaceArea(), vsc_test::kTetArea, 1e-5);
  EXPECT_TRUE(vsc_test::normalsPointOutwards(m));
}

std::string num(double v)
{
  std::ostringstream s;
  s.precision(9);
  s << v;
  return s.str();
}

// A COLLADA file holding the tetrahedron with its coordinates multiplied by `coordinate_scale`, in a node
// translated by `translate` (file units).
std::string colladaTetra(const std::string& unit_element, const std::string& up_axis, double coordinate_scale,
                         const Eigen::Vector3d& translate = Eigen::Vector3d::Zero())
{
  const double a = vsc_test::kTetA * coordinate_scale, b = vsc_test::kTetB * coordinate_scale,
               c = vsc_test::kTetC * coordinate_scale;
  std::string s = R"(<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset>
    <contributor><authoring_tool>fixture</authoring_tool></contributor>
    )" + unit_element + R"(
    <up_axis>)" + up_axis + R"(</up_axis>
  </asset>
  <library_geometries>
    <geometry id="tetra" name="tetra">
      <mesh>
        <source id="tetra-positions">
          <float_array id="tetra-positions-array" count="12">0 0 0 )" +
                  num(a) + " 0 0 0 " + num(b) + " 0 0 0 " + num(c) + R"(</float_array>
          <technique_common>
            <accessor source="#tetra-positions-array" count="4" stride="3">
              <param name="X" type="float"/>
              <param name="Y" type="float"/>
              <param name="Z" type="float"/>
            </accessor>
          </technique_common>
        </source>
        <vertices id="tetra-vertices">
          <input semantic="POSITION" source="#tetra-positions"/>
        </vertices>
        <triangles count="4">
          <input semantic="VERTEX" source="#tetra-vertices" offset="0"/>
          <p>0 2 1 0 1 3 0 3 2 1 2 3</p>
        </triangles>
      </mesh>
    </geometry>
  </library_geometries>
  <library_visual_scenes>
    <visual_scene id="Scene" name="Scene">
      <node id="tetra_node" name="tetra_node" type="NODE">
        <translate>)" + num(translate.x()) + " " + num(translate.y()) + " " + num(translate.z()) + R"(</translate>
        <instance_geometry url="#tetra"/>
      </node>
    </visual_scene>
  </library_visual_scenes>
  <scene>
    <instance_visual_scene url="#Scene"/>
  </scene>
</COLLADA>
)";
  return s;
}

// Tetrahedron vertices and faces (0-based), matching the fixture winding.
const double kTetVertices[4][3] = {
    {0, 0, 0}, {vsc_test::kTetA, 0, 0}, {0, vsc_test::kTetB, 0}, {0, 0, vsc_test::kTetC}};
const int kTetFaces[4][3] = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};

// The distance from p to the nearest triangle of m.
double distanceToMesh(const TriangleMesh& m, const Eigen::Vector3f& p)
{
  double best = 1e9;
  for (const auto& t : m.triangles)
    best = std::min(best, pointTriangleDistance(p.cast<double>(), m.vertices[t[0]].cast<double>(),
                                                m.vertices[t[1]].cast<double>(), m.vertices[t[2]].cast<double>()));
  return best;
}
}  // namespace

// ---- Primitives -------------------------------------------------------------------------------------------

TEST(Primitives, BoxHasItsSizeAreaAndOutwardNormals)
{
  const TriangleMesh box = makeBox({0.1, 0.2, 0.3});
  EXPECT_EQ(box.triangles.size(), 12u);
  expectBounds(box, {-0.05, -0.1, -0.15}, {0.05, 0.1, 0.15});
  EXPECT_NEAR(box.surfaceArea(), 2.0 * (0.1 * 0.2 + 0.2 * 0.3 + 0.1 * 0.3), 1e-6);
  EXPECT_TRUE(vsc_test::normalsPointOutwards(box));
}

TEST(Primitives, CylinderIsAlongZWithItsSizeAreaAndOutwardNormals)
{
  const double r = 0.05, length = 0.4;
  const int n = 32;
  const TriangleMesh cyl = makeCylinder(r, length, n);
  EXPECT_EQ(cyl.triangles.size(), 4u * n);
  expectBounds(cyl, {-r, -r, -0.2}, {r, r, 0.2});
  // A regular n-gon prism: n side rectangles of width 2 r sin(pi/n), two caps of area n/2 r^2 sin(2 pi/n).
  const double side = n * 2.0 * r * std::sin(M_PI / n) * length;
  const double caps = 2.0 * 0.5 * n * r * r * std::sin(2.0 * M_PI / n);
  EXPECT_NEAR(cyl.surfaceArea(), side + caps, 1e-6);
  EXPECT_NEAR(cyl.surfaceArea(), 2.0 * M_PI * r * length + 2.0 * M_PI * r * r, 0.01 * cyl.surfaceArea());
  EXPECT_TRUE(vsc_test::normalsPointOutwards(cyl));

  // Fewer segments than a triangle's worth are raised to three.
  EXPECT_EQ(makeCylinder(r, length, 1).triangles.size(), 12u);
}

TEST(Primitives, SphereHasItsRadiusAreaAndOutwardNormals)
{
  const double r = 0.07;
  const TriangleMesh sphere = makeSphere(r, 12, 24);
  expectBounds(sphere, {-r, -r, -r}, {r, r, r});
  for (const auto& v : sphere.vertices)
    EXPECT_NEAR(v.cast<double>().norm(), r, 1e-6);
  // Pole fans (2 x 24) plus two triangles per quad in the 10 middle bands.
  EXPECT_EQ(sphere.triangles.size(), 2u * 24u + 10u * 2u * 24u);
  const double exact = 4.0 * M_PI * r * r;
  EXPECT_LT(sphere.surfaceArea(), exact);  // inscribed polyhedron
  EXPECT_GT(sphere.surfaceArea(), 0.97 * exact);
  EXPECT_TRUE(vsc_test::normalsPointOutwards(sphere));
}

// ---- TriangleMesh helpers ---------------------------------------------------------------------------------

TEST(TriangleMesh, AppendMovesTheOtherMeshAndOffsetsIndices)
{
  TriangleMesh m = makeBox({1, 1, 1});
  const TriangleMesh other = makeBox({0.2, 0.4, 0.6});
  Eigen::Isometry3f T = Eigen::Isometry3f::Identity();
  T.translation() = Eigen::Vector3f(3, 0, 0);
  T.linear() = Eigen::AngleAxisf(static_cast<float>(M_PI / 2), Eigen::Vector3f::UnitZ()).toRotationMatrix();
  m.append(other, T);
  EXPECT_EQ(m.vertices.size(), 16u);
  EXPECT_EQ(m.triangles.size(), 24u);
  for (std::size_t i = 12; i < 24; ++i)
    for (auto idx : m.triangles[i])
      EXPECT_GE(idx, 8u);
  // The rotated small box spans x 3 +- 0.2, y +- 0.1.
  expectBounds(m, {-0.5, -0.5, -0.5}, {3.2, 0.5, 0.5});
  EXPECT_NEAR(m.surfaceArea(), 6.0 + 2.0 * (0.08 + 0.24 + 0.12), 1e-5);
}

TEST(TriangleMesh, ScaleAndMirrorKeepNormalsOutwards)
{
  TriangleMesh m = makeBox({1, 1, 1});
  m.scale({2, 3, 4});
  expectBounds(m, {-1, -1.5, -2}, {1, 1.5, 2});
  EXPECT_NEAR(m.surfaceArea(), 2.0 * (6 + 12 + 8), 1e-5);
  EXPECT_TRUE(vsc_test::normalsPointOutwards(m));

  TriangleMesh tet;
  for (const auto& v : kTetVertices)
    tet.vertices.emplace_back(v[0], v[1], v[2]);
  for (const auto& f : kTetFaces)
    tet.triangles.push_back({std::uint32_t(f[0]), std::uint32_t(f[1]), std::uint32_t(f[2])});
  ASSERT_TRUE(vsc_test::normalsPointOutwards(tet));
  tet.scale({-1, 1, 1});
  expectBounds(tet, {-vsc_test::kTetA, 0, 0}, {0, vsc_test::kTetB, vsc_test::kTetC});
  EXPECT_TRUE(vsc_test::normalsPointOutwards(tet));
  tet.scale({-1, -1, 1});  // two flips: a rotation, winding unchanged
  EXPECT_TRUE(vsc_test::normalsPointOutwards(tet));
}

TEST(TriangleMesh, EmptyMesh)
{
  const TriangleMesh m;
  EXPECT_TRUE(m.empty());
  EXPECT_EQ(m.surfaceArea(), 0.0);
  EXPECT_TRUE(m.bounds().isEmpty());
}

// ---- Formats ----------------------------------------------------------------------------------------------

TEST(MeshFormats, BinaryStl)
{
  TempDir dir;
  writeFile(dir.file("tet.stl"), vsc_test::binaryStl(vsc_test::tetrahedron(1.0f, {0.5f, -1.0f, 2.0f})));
  expectTetrahedron(loadMeshFile(dir.file("tet.stl")), {0.5, -1.0, 2.0});
}

TEST(MeshFormats, BinaryStlUpperCaseExtension)
{
  TempDir dir;
  writeFile(dir.file("TET.STL"), vsc_test::binaryStl(vsc_test::tetrahedron()));
  expectTetrahedron(loadMeshFile(dir.file("TET.STL")));
}

TEST(MeshFormats, AsciiStl)
{
  TempDir dir;
  const std::string text = vsc_test::asciiStl(vsc_test::tetrahedron(1.0f, {-0.25f, 0.0f, 1.0f}));
  ASSERT_EQ(text.compare(0, 5, "solid"), 0);
  writeFile(dir.file("tet_ascii.stl"), text);
  expectTetrahedron(loadMeshFile(dir.file("tet_ascii.stl")), {-0.25, 0.0, 1.0});
}

TEST(MeshFormats, BinaryStlWhoseHeaderStartsWithSolid)
{
  TempDir dir;
  const std::string data =
      vsc_test::binaryStl(vsc_test::tetrahedron(1.0f, {0.0f, 0.0f, 0.1f}), "solid exported by a CAD tool");
  ASSERT_EQ(data.compare(0, 5, "solid"), 0);
  ASSERT_EQ(data.size(), 84u + 4u * 50u);
  writeFile(dir.file("solid_header.stl"), data);
  expectTetrahedron(loadMeshFile(dir.file("solid_header.stl")), {0.0, 0.0, 0.1});
}

TEST(MeshFormats, ColladaInMillimetresComesOutInMetres)
{
  TempDir dir;
  // Coordinates and the node translation in millimetres; Z_UP, which assimp would turn to Y-up in its root node.
  writeFile(dir.file("tet_mm.dae"), colladaTetra(R"(<unit name="millimeter" meter="0.001"/>)", "Z_UP", 1000.0,
                                                 {1000.0, 0.0, -500.0}));
  expectTetrahedron(loadMeshFile(dir.file("tet_mm.dae")), {1.0, 0.0, -0.5});
}

TEST(MeshFormats, ColladaInCentimetres)
{
  TempDir dir;
  writeFile(dir.file("tet_cm.dae"), colladaTetra(R"(<unit meter="0.01" name="centimeter"/>)", "Z_UP", 100.0));
  expectTetrahedron(loadMeshFile(dir.file("tet_cm.dae")));
}

TEST(MeshFormats, ColladaYUpWithZUpVerticesComesOutAsRvizShowsIt)
{
  // Vendor files (the SIA5D's among them) say Y_UP, yet their vertices are already Z-up. rviz skips the
  // root node's transform, so the vertices must come out exactly as written, with no axis swap.
  TempDir dir;
  writeFile(dir.file("tet_yup.dae"), colladaTetra(R"(<unit name="meter" meter="1"/>)", "Y_UP", 1.0, {0.0, 0.0, 0.25}));
  expectTetrahedron(loadMeshFile(dir.file("tet_yup.dae")), {0.0, 0.0, 0.25});
  // The same in millimetres: the unit applies once, whatever the up axis.
  writeFile(dir.file("tet_yup_mm.dae"),
            colladaTetra(R"(<unit name="millimeter" meter="0.001"/>)", "Y_UP", 1000.0, {0.0, 0.0, 250.0}));
  expectTetrahedron(loadMeshFile(dir.file("tet_yup_mm.dae")), {0.0, 0.0, 0.25});
}

TEST(MeshFormats, ColladaXUpAndNoUnitAreUnchanged)
{
  TempDir dir;
  writeFile(dir.file("tet_xup.dae"), colladaTetra("", "X_UP", 1.0));
  expectTetrahedron(loadMeshFile(dir.file("tet_xup.dae")));
}

TEST(MeshFormats, ColladaWithInvalidUnitIsAnError)
{
  TempDir dir;
  writeFile(dir.file("bad_scale.dae"), colladaTetra(R"(<unit name="x" meter="-3"/>)", "Z_UP", 1.0));
  EXPECT_INPUT_ERROR(loadMeshFile(dir.file("bad_scale.dae")), dir.file("bad_scale.dae"), "<unit meter=\"-3\">");
}

TEST(MeshFormats, ObjWithQuadFaces)
{
  // A 0.1 x 0.2 x 0.3 box centred at (1, 2, 3), as six quads that must be triangulated.
  std::string obj = "# box\no box\n";
  for (int i = 0; i < 8; ++i)
    obj += "v " + num(1.0 + ((i & 1) ? 0.05 : -0.05)) + " " + num(2.0 + ((i & 2) ? 0.1 : -0.1)) + " " +
           num(3.0 + ((i & 4) ? 0.15 : -0.15)) + "\n";
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : quads)
    obj += "f " + std::to_string(q[0] + 1) + " " + std::to_string(q[1] + 1) + " " + std::to_string(q[2] + 1) + " " +
           std::to_string(q[3] + 1) + "\n";
  TempDir dir;
  writeFile(dir.file("box.obj"), obj);
  const TriangleMesh m = loadMeshFile(dir.file("box.obj"));
  EXPECT_EQ(m.triangles.size(), 12u);
  expectBounds(m, {0.95, 1.9, 2.85}, {1.05, 2.1, 3.15});
  EXPECT_NEAR(m.surfaceArea(), 0.22, 1e-5);
  EXPECT_TRUE(vsc_test::normalsPointOutwards(m));
}

TEST(MeshFormats, ObjTetrahedron)
{
  std::string obj;
  for (const auto& v : kTetVertices)
    obj += "v " + num(v[0]) + " " + num(v[1]) + " " + num(v[2]) + "\n";
  for (const auto& f : kTetFaces)
    obj += "f " + std::to_string(f[0] + 1) + " " + std::to_string(f[1] + 1) + " " + std::to_string(f[2] + 1) + "\n";
  TempDir dir;
  writeFile(dir.file("tet.obj"), obj);
  expectTetrahedron(loadMeshFile(dir.file("tet.obj")));
}

TEST(MeshFormats, PlyAscii)
{
  std::string ply =
      "ply\nformat ascii 1.0\ncomment fixture\nelement vertex 4\nproperty float x\nproperty float y\n"
      "property float z\nelement face 4\nproperty list uchar int vertex_indices\nend_header\n";
  for (const auto& v : kTetVertices)
    ply += num(v[0]) + " " + num(v[1]) + " " + num(v[2]) + "\n";
  for (const auto& f : kTetFaces)
    ply += "3 " + std::to_string(f[0]) + " " + std::to_string(f[1]) + " " + std::to_string(f[2]) + "\n";
  TempDir dir;
  writeFile(dir.file("tet_ascii.ply"), ply);
  expectTetrahedron(loadMeshFile(dir.file("tet_ascii.ply")));
}

TEST(MeshFormats, PlyBinaryLittleEndian)
{
  std::string ply =
      "ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
      "property float z\nelement face 4\nproperty list uchar int vertex_indices\nend_header\n";
  for (const auto& v : kTetVertices)
    for (double c : v)
    {
      const auto f = static_cast<float>(c + 0.5);  // moved by (0.5, 0.5, 0.5)
      ply.append(reinterpret_cast<const char*>(&f), 4);
    }
  for (const auto& face : kTetFaces)
  {
    ply.push_back(3);
    for (int idx : face)
    {
      const std::int32_t i = idx;
      ply.append(reinterpret_cast<const char*>(&i), 4);
    }
  }
  TempDir dir;
  writeFile(dir.file("tet_binary.ply"), ply);
  expectTetrahedron(loadMeshFile(dir.file("tet_binary.ply")), {0.5, 0.5, 0.5});
}

// ---- Bad mesh files ---------------------------------------------------------------------------------------

TEST(MeshErrors, MissingFileNamesIt)
{
  TempDir dir;
  EXPECT_INPUT_ERROR(loadMeshFile(dir.file("nope.stl")), dir.file("nope.stl"), "not found");
  EXPECT_INPUT_ERROR(loadMeshFile(dir.path()), dir.path(), "not found");  // a directory is no mesh
}

TEST(MeshErrors, EmptyFile)
{
  TempDir dir;
  for (const std::string name : {"zero_bytes.stl", "zero_bytes.dae", "zero_bytes.obj"})
  {
    writeFile(dir.file(name), "");
    EXPECT_INPUT_ERROR(loadMeshFile(dir.file(name)), dir.file(name), "file is empty");
  }
}

TEST(MeshErrors, GarbageBytesAreRejected)
{
  std::string garbage;
  std::uint32_t x = 12345;
  for (int i = 0; i < 1000; ++i)
  {
    x = x * 1664525u + 1013904223u;
    garbage.push_back(static_cast<char>(x >> 24));
  }
  TempDir dir;
  for (const std::string name : {"garbage.stl", "garbage.dae", "garbage.ply"})
  {
    writeFile(dir.file(name), garbage);
    EXPECT_INPUT_ERROR(loadMeshFile(dir.file(name)), dir.file(name), "assimp cannot read it");
  }
  // A binary STL cut short in its triangle data.
  const std::string stl = vsc_test::binaryStl(vsc_test::tetrahedron());
  writeFile(dir.file("truncated.stl"), stl.substr(0, 84 + 50 + 20));
  EXPECT_INPUT_ERROR(loadMeshFile(dir.file("truncated.stl")), dir.file("truncated.stl"), "assimp cannot read it");
  // Broken XML in a COLLADA file.
  writeFile(dir.file("broken.dae"), colladaTetra("", "Z_UP", 1.0).substr(0, 600));
  EXPECT_INPUT_ERROR(loadMeshFile(dir.file("broken.dae")), dir.file("broken.dae"), "assimp cannot read it");
}

TEST(MeshErrors, FileWithoutTrianglesIsAnError)
{
  // Each file holds points, lines or nothing at all, but no surface. Depending on the format assimp drops
  // the scene itself or hands over one without triangles; either way the error names the file.
  TempDir dir;
  writeFile(dir.file("lines.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nl 1 2\nl 2 3\n");
  writeFile(dir.file("no_facets.stl"), "solid nothing\nendsolid nothing\n");
  writeFile(dir.file("points.ply"),
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
            "end_header\n0 0 0\n1 0 0\n0 1 0\n");
  std::string no_geometry = colladaTetra("", "Z_UP", 1.0);
  const auto instance = no_geometry.find("<instance_geometry");
  no_geometry.erase(instance, no_geometry.find("/>", instance) + 2 - instance);
  writeFile(dir.file("no_geometry.dae"), no_geometry);
  writeFile(dir.file("words.obj"), "this is a text file that happens to end in .obj\nwith no vertex at all\n");
  for (const std::string name : {"lines.obj", "no_facets.stl", "points.ply", "no_geometry.dae", "words.obj"})
  {
    try
    {
      loadMeshFile(dir.file(name));
      ADD_FAILURE() << name << " loaded";
    }
    catch (const InputError& e)
    {
      const std::string what = e.what();
      EXPECT_NE(what.find(dir.file(name)), std::string::npos) << what;
      EXPECT_TRUE(what.find("holds no triangles") != std::string::npos ||
                  what.find("assimp cannot read it") != std::string::npos)
          << what;
    }
  }
}

TEST(MeshErrors, NonFiniteVerticesAreRejected)
{
  auto tris = vsc_test::tetrahedron();
  tris[3][2].z() = std::nanf("");
  TempDir dir;
  writeFile(dir.file("nan.stl"), vsc_test::binaryStl(tris));
  EXPECT_INPUT_ERROR(loadMeshFile(dir.file("nan.stl")), dir.file("nan.stl"), "non-finite");
}

// The simplified mesh stays within its error bound of the original: every original vertex, and points across
// the original faces, lie within the bound of the simplified surface (and the other way round).
TEST(Simplification, FewerTrianglesWithinTheErrorBound)
{
  if (!meshSimplificationAvailable())
    GTEST_SKIP() << "built without meshoptimizer";
  const TriangleMesh dense = makeSphere(0.1, 120, 240);  // 0.1 m radius, ~57k triangles
  const double bound_m = 0.001;
  const TriangleMesh simple = simplifyMesh(dense, bound_m);
  EXPECT_LT(simple.triangles.size(), dense.triangles.size() / 10) << simple.triangles.size();
  EXPECT_GT(simple.triangles.size(), 20u);
  double worst = 0.0;
  for (std::size_t i = 0; i < dense.vertices.size(); i += 37)
    worst = std::max(worst, distanceToMesh(simple, dense.vertices[i]));
  for (const auto& v : simple.vertices)
    worst = std::max(worst, std::abs(v.norm() - 0.1));  // the simplified vertices lie on the sphere too
  // meshoptimizer bounds the error in its own metric; allow a factor for the sphere's curvature.
  EXPECT_LT(worst, 2.0 * bound_m);
  EXPECT_NEAR(simple.surfaceArea(), dense.surfaceArea(), 0.02 * dense.surfaceArea());

  // 0 keeps the mesh; primitives are few triangles and are kept too.
  EXPECT_EQ(simplifyMesh(dense, 0.0).triangles.size(), dense.triangles.size());
  const TriangleMesh box = makeBox({0.2, 0.1, 0.3});
  EXPECT_EQ(simplifyMesh(box, 0.001).triangles.size(), box.triangles.size());
}

// A mesh as an STL file gives it, every triangle with corners of its own, simplifies as far as the same mesh welded:
// without the welding the simplifier keeps every seam, and nearly every triangle.
TEST(Simplification, SplitVerticesAreWeldedFirst)
{
  if (!meshSimplificationAvailable())
    GTEST_SKIP() << "built without meshoptimizer";
  const TriangleMesh dense = makeSphere(0.1, 60, 120);
  TriangleMesh split;
  for (const auto& t : dense.triangles)
  {
    const std::uint32_t first = static_cast<std::uint32_t>(split.vertices.size());
    for (int k = 0; k < 3; ++k)
      split.vertices.push_back(dense.vertices[t[static_cast<std::size_t>(k)]]);
    split.triangles.push_back({first, first + 1, first + 2});
  }
  const TriangleMesh welded = weldVertices(split);
  EXPECT_EQ(welded.vertices.size(), weldVertices(dense).vertices.size());
  EXPECT_LT(welded.vertices.size(), split.vertices.size() / 4);
  EXPECT_EQ(welded.triangles.size(), weldVertices(dense).triangles.size());
  EXPECT_NEAR(welded.surfaceArea(), dense.surfaceArea(), 1e-6 * dense.surfaceArea());

  const std::size_t from_split = simplifyMesh(split, 0.001).triangles.size();
  const std::size_t from_welded = simplifyMesh(dense, 0.001).triangles.size();
  EXPECT_LT(from_split, dense.triangles.size() / 10) << from_split << " of " << dense.triangles.size();
  EXPECT_LT(from_split, 2 * from_welded) << from_split << " against " << from_welded;
  EXPECT_NEAR(simplifyMesh(split, 0.001).surfaceArea(), dense.surfaceArea(), 0.02 * dense.surfaceArea());
}

// The package's own simplifier (a build without meshoptimizer): the original surface stays within the bound of it,
// its vertices are original ones (on the sphere), no triangle turns inwards, and a coarser bound keeps fewer.
TEST(Simplification, CollapsedEdgesStayWithinTheErrorBound)
{
  const TriangleMesh dense = makeSphere(0.1, 120, 240);  // 0.1 m radius, ~57k triangles
  std::size_t previous = dense.triangles.size();
  for (const double bound_m : {0.0002, 0.001, 0.01})
  {
    const TriangleMesh simple = collapseEdges(dense, bound_m);
    EXPECT_LT(simple.triangles.size(), previous) << bound_m;
    EXPECT_GT(simple.triangles.size(), 20u) << bound_m;
    previous = simple.triangles.size();
    double off_sphere = 0.0, off_surface = 0.0;
    for (const auto& v : simple.vertices)
      off_sphere = std::max(off_sphere, std::abs(v.norm() - 0.1));
    for (std::size_t i = 0; i < dense.vertices.size(); i += 37)
      off_surface = std::max(off_surface, distanceToMesh(simple, dense.vertices[i]));
    EXPECT_LT(off_sphere, 1e-6) << bound_m;
    EXPECT_LT(off_surface, bound_m) << bound_m;
    int inwards = 0;
    for (const auto& t : simple.triangles)
    {
      const Eigen::Vector3f a = simple.vertices[t[0]], b = simple.vertices[t[1]], c = simple.vertices[t[2]];
      inwards += (b - a).cross(c - a).dot(a + b + c) <= 0.0f;
    }
    EXPECT_EQ(inwards, 0) << bound_m;
    EXPECT_NEAR(simple.surfaceArea(), dense.surfaceArea(), 0.05 * dense.surfaceArea()) << bound_m;
  }
  EXPECT_LT(collapseEdges(dense, 0.001).triangles.size(), dense.triangles.size() / 8);
  EXPECT_EQ(collapseEdges(dense, 0.0).triangles.size(), dense.triangles.size());
  const TriangleMesh box = makeBox({0.2, 0.1, 0.3});
  EXPECT_EQ(collapseEdges(box, 0.001).triangles.size(), box.triangles.size()) << "a box's corners all carry planes";
}

int main(int argc, char** argv)
{
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
