#include "virtual_sensor_calibration/core/common.h"
#include "virtual_sensor_calibration/core/mesh.h"

#include <assimp/Importer.hpp>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <algorithm>
#include <cctype>
#include <fstream>
#include <regex>
#include <sstream>
#include <sys/stat.h>

namespace virtual_sensor_calibration
{
namespace
{
std::string lowerExtension(const std::string& path)
{
  const auto dot = path.find_last_of('.');
  std::string ext = dot == std::string::npos ? "" : path.substr(dot + 1);
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext;
}

// COLLADA <unit meter="..."/>; assimp puts it, like the up axis, into the root node's transform, which we skip
// as rviz does, so it is applied here.
double colladaUnitMeters(const std::string& path)
{
  std::ifstream in(path);
  std::string head(8192, '\0');
  in.read(&head[0], static_cast<std::streamsize>(head.size()));
  head.resize(static_cast<std::size_t>(in.gcount()));
  static const std::regex unit_re("<unit[^>]*meter\\s*=\\s*[\"']([^\"']+)[\"']");
  std::smatch m;
  if (std::regex_search(head, m, unit_re))
  {
    try
    {
      const double meters = std::stod(m[1].str());
      if (meters > 0.0 && std::isfinite(meters))
        return meters;
    }
    catch (const std::exception&)
    {
    }
    throw InputError("mesh '" + path + "': invalid COLLADA <unit meter=\"" + m[1].str() + "\">");
  }
  return 1.0;
}

void appendNodeMeshes(const aiScene* scene, const aiNode* node, const aiMatrix4x4& T, TriangleMesh& out)
{
  for (unsigned mi = 0; mi < node->mNumMeshes; ++mi)
  {
    const aiMesh* mesh = scene->mMeshes[node->mMeshes[mi]];
    const auto offset = static_cast<std::uint32_t>(out.vertices.size());
    for (unsigned vi = 0; vi < mesh->mNumVertices; ++vi)
    {
      const aiVector3D v = T * mesh->mVertices[vi];
      out.vertices.emplace_back(v.x, v.y, v.z);
    }
    for (unsigned fi = 0; fi < mesh->mNumFaces; ++fi)
    {
      const aiFace& f = mesh->mFaces[fi];
      if (f.mNumIndices != 3)
        continue;  // points and lines carry no surface
      out.triangles.push_back({offset + f.mIndices[0], offset + f.mIndices[1], offset + f.mIndices[2]});
    }
  }
}

void collectNode(const aiScene* scene, const aiNode* node, const aiMatrix4x4& T_parent, TriangleMesh& out)
{
  const aiMatrix4x4 T = T_parent * node->mTransformation;
  appendNodeMeshes(scene, node, T, out);
  for (unsigned ci = 0; ci < node->mNumChildren; ++ci)
    collectNode(scene, node->mChildren[ci], T, out);
}
}  // namespace

TriangleMesh loadMeshFile(const std::string& path)
{
  struct stat st;
  if (stat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode))
    throw InputError("mesh '" + path + "': file not found");
  if (st.st_size == 0)
    throw InputError("mesh '" + path + "': file is empty");

  Assimp::Importer importer;
  importer.SetPropertyInteger(AI_CONFIG_PP_SBP_REMOVE, aiPrimitiveType_POINT | aiPrimitiveType_LINE);
  // Read first, post-process after: a mesh without faces (a PLY of vertices only) has no primitive type, and
  // assimp 5.0 (Ubuntu 20.04) asserts on it in aiProcess_SortByPType, which aborts the process. Such a mesh is a
  // set of points, so it is marked as one and removed with the points and lines.
  const aiScene* scene = importer.ReadFile(path, 0);
  if (scene)
  {
    for (unsigned i = 0; i < scene->mNumMeshes; ++i)
      if (scene->mMeshes[i] && scene->mMeshes[i]->mPrimitiveTypes == 0)
        scene->mMeshes[i]->mPrimitiveTypes = aiPrimitiveType_POINT;
    scene = importer.ApplyPostProcessing(aiProcess_Triangulate | aiProcess_JoinIdenticalVertices | aiProcess_SortByPType |
                                         aiProcess_FindDegenerates);
  }
  if (!scene || !scene->mRootNode)
    throw InputError("mesh '" + path + "': assimp cannot read it (" + importer.GetErrorString() + ")");

  TriangleMesh mesh;
  // Skip the root node's own transform (assimp's up-axis and unit conversion), as rviz and MoveIt do.
  appendNodeMeshes(scene, scene->mRootNode, aiMatrix4x4(), mesh);
  for (unsigned ci = 0; ci < scene->mRootNode->mNumChildren; ++ci)
    collectNode(scene, scene->mRootNode->mChildren[ci], aiMatrix4x4(), mesh);
  if (mesh.triangles.empty())
    throw InputError("mesh '" + path + "': holds no triangles");
  for (const auto& v : mesh.vertices)
    if (!v.allFinite())
      throw InputError("mesh '" + path + "': has non-finite vertex coordinates");

  const std::string ext = lowerExtension(path);
  if (ext == "dae")
  {
    const float unit = static_cast<float>(colladaUnitMeters(path));
    if (unit != 1.0f)
      mesh.scale(Eigen::Vector3f::Constant(unit));
  }
  return mesh;
}

}  // namespace virtual_sensor_calibration
