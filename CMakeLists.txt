cmake_minimum_required(VERSION 3.10)
project(virtual_sensor_calibration)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(catkin REQUIRED COMPONENTS
  diagnostic_msgs
  diagnostic_updater
  geometry_msgs
  nodelet
  pcl_conversions
  pluginlib
  roscpp
  roslib
  rosbag_storage
  sensor_msgs
  std_srvs
  tf2
  tf2_eigen
  tf2_ros
  tf2_msgs
)
find_package(Eigen3 REQUIRED)
find_package(PCL REQUIRED COMPONENTS common io filters kdtree search features registration sample_consensus segmentation)
find_package(urdfdom REQUIRED)
find_package(urdfdom_headers REQUIRED)
find_package(assimp REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(Threads REQUIRED)
# Mesh simplification when a model is loaded (RobotModelOptions::mesh_simplification_m). Debian 12 has it;
# without it (Ubuntu 20.04), the package's own edge collapses (collapseEdges in src/core/mesh.cpp).
find_package(meshoptimizer QUIET)
if(NOT meshoptimizer_FOUND)
  message(WARNING "meshoptimizer not found: robot meshes are simplified by the package's own edge collapses, which "
                  "keep more triangles (libmeshoptimizer-dev)")
endif()
# Pictures of the tools only (calibrate --report, the masks of bench --real); the core does not link OpenCV.
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)

catkin_package(
  INCLUDE_DIRS include
  LIBRARIES ${PROJECT_NAME}_core ${PROJECT_NAME}_nodelets ${PROJECT_NAME}_sim_nodelets
  CATKIN_DEPENDS diagnostic_msgs diagnostic_updater geometry_msgs nodelet pcl_conversions pluginlib roscpp roslib
                 sensor_msgs std_srvs tf2 tf2_eigen tf2_ros tf2_msgs rosbag_storage
  DEPENDS EIGEN3 PCL urdfdom
)

set(VSC_WARNINGS -Wall -Wextra)

# assimp: the library and headers themselves. The exported target is not used: Ubuntu 20.04's assimp 5.0
# config gives it the include directory /usr/lib/include and a library under bin/, which do not exist.
find_library(VSC_ASSIMP_LIBRARY NAMES assimp HINTS ${ASSIMP_LIBRARY_DIRS})
find_path(VSC_ASSIMP_INCLUDE_DIR assimp/scene.h HINTS ${ASSIMP_INCLUDE_DIRS})
if(NOT VSC_ASSIMP_LIBRARY OR NOT VSC_ASSIMP_INCLUDE_DIR)
  message(FATAL_ERROR "assimp's library or headers not found (Debian and Ubuntu: libassimp-dev)")
endif()
set(VSC_ASSIMP_LIBRARIES ${VSC_ASSIMP_LIBRARY})
if(TARGET yaml-cpp::yaml-cpp)
  set(VSC_YAML_LIBRARIES yaml-cpp::yaml-cpp)
elseif(TARGET yaml-cpp)
  set(VSC_YAML_LIBRARIES yaml-cpp)
else()
  set(VSC_YAML_LIBRARIES ${YAML_CPP_LIBRARIES})
endif()

# ---- Core library: no ROS header, no ROS library --------------------------------------------------------
add_library(${PROJECT_NAME}_core
  src/core/common.cpp
  src/core/mesh.cpp
  src/core/mesh_loader.cpp
  src/core/robot_model.cpp
  src/core/virtual_sensor.cpp
  src/core/settings.cpp
  src/core/preprocessor.cpp
  src/core/plane_model.cpp
  src/core/registration.cpp
  src/core/projective_refinement.cpp
  src/core/coarse_search.cpp
  src/core/calibrator.cpp
  src/core/pose_suggestion.cpp
  src/core/tracker.cpp
  src/core/joint_state_buffer.cpp
  src/core/session.cpp
  src/core/result_io.cpp
  src/core/frame_io.cpp
  src/core/camera_info.cpp
  src/core/yaml_text.cpp
  src/core/labelled_kd_search.cpp
  src/core/point_kd_tree.cpp
)
# GCC 12 reports a false -Warray-bounds inside Eigen's umeyama, instantiated by PCL's SVD estimation.
set_source_files_properties(src/core/registration.cpp PROPERTIES COMPILE_OPTIONS "-Wno-array-bounds")
# The table plane's inlier test sums as PCL's model does (plane_model.h): no fused multiply-adds there.
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  set_source_files_properties(src/core/plane_model.cpp PROPERTIES COMPILE_OPTIONS "-ffp-contract=off")
endif()
target_include_directories(${PROJECT_NAME}_core PUBLIC include)
target_include_directories(${PROJECT_NAME}_core SYSTEM PUBLIC
  ${EIGEN3_INCLUDE_DIRS} ${PCL_INCLUDE_DIRS} ${urdfdom_INCLUDE_DIRS} ${urdfdom_headers_INCLUDE_DIRS})
target_include_directories(${PROJECT_NAME}_core SYSTEM PRIVATE ${VSC_ASSIMP_INCLUDE_DIR})
target_compile_definitions(${PROJECT_NAME}_core PUBLIC ${PCL_DEFINITIONS})
if(meshoptimizer_FOUND)
  target_compile_definitions(${PROJECT_NAME}_core PRIVATE VSC_HAVE_MESHOPTIMIZER)
  target_link_libraries(${PROJECT_NAME}_core meshoptimizer::meshoptimizer)
endif()
target_compile_options(${PROJECT_NAME}_core PRIVATE ${VSC_WARNINGS})
target_link_libraries(${PROJECT_NAME}_core
  ${PCL_COMMON_LIBRARIES} ${PCL_IO_LIBRARIES} ${PCL_FILTERS_LIBRARIES} ${PCL_KDTREE_LIBRARIES}
  ${PCL_SEARCH_LIBRARIES} ${PCL_FEATURES_LIBRARIES} ${PCL_REGISTRATION_LIBRARIES}
  ${PCL_SAMPLE_CONSENSUS_LIBRARIES} ${PCL_SEGMENTATION_LIBRARIES}
  ${urdfdom_LIBRARIES} ${VSC_ASSIMP_LIBRARIES} ${VSC_YAML_LIBRARIES} Threads::Threads)
# The library's worker threads (common.h, runOnWorker) wait in its code for as long as the process lives: a nodelet
# manager that unloads the last nodelet using it must not unmap it.
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  set_property(TARGET ${PROJECT_NAME}_core APPEND_STRING PROPERTY LINK_FLAGS " -Wl,-z,nodelete")
endif()

# ---- Simulator: the simulated Kinect V2, the fixture writer and the realistic world (a cell that differs from the model)
# Not part of the core: the calibration and its nodelet never link it; simulate, bench, the sim nodelets and
# their tests do.
add_library(${PROJECT_NAME}_sim STATIC
  src/sim/fixture_writer.cpp
  src/sim/kinect_simulator.cpp
  src/sim/ray_caster.cpp
  src/sim/realistic_world.cpp
)
set_target_properties(${PROJECT_NAME}_sim PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_compile_options(${PROJECT_NAME}_sim PRIVATE ${VSC_WARNINGS})
target_link_libraries(${PROJECT_NAME}_sim ${PROJECT_NAME}_core)

# Messages <-> core types, for the nodelets and for the tools that read bags.
add_library(${PROJECT_NAME}_ros STATIC src/ros/ros_conversions.cpp)
set_target_properties(${PROJECT_NAME}_ros PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_include_directories(${PROJECT_NAME}_ros SYSTEM PUBLIC ${catkin_INCLUDE_DIRS})
target_compile_options(${PROJECT_NAME}_ros PRIVATE ${VSC_WARNINGS})
target_link_libraries(${PROJECT_NAME}_ros ${PROJECT_NAME}_core ${catkin_LIBRARIES})

option(VSC_CORE_ONLY "Build only the core library and tools (no nodelets, no rostest)" OFF)

# ---- ROS layer: nodelets (wiring only) -------------------------------------------------------------------
if(NOT VSC_CORE_ONLY)
# The calibration nodelet, and its parts of its own (parameters, TF frames, messages to frames, status, rviz clouds).
add_library(${PROJECT_NAME}_nodelets
  src/ros/calibration_nodelet.cpp
  src/ros/calibration_parameters.cpp
  src/ros/calibration_status.cpp
  src/ros/camera_frames.cpp
  src/ros/debug_clouds.cpp
  src/ros/frame_intake.cpp
)
target_include_directories(${PROJECT_NAME}_nodelets SYSTEM PRIVATE ${catkin_INCLUDE_DIRS})
target_compile_options(${PROJECT_NAME}_nodelets PRIVATE ${VSC_WARNINGS})
target_link_libraries(${PROJECT_NAME}_nodelets ${PROJECT_NAME}_ros ${PROJECT_NAME}_core ${catkin_LIBRARIES})

# The simulated cell's nodelets (a simulated Kinect V2, a robot moving through poses): the only ROS code that
# links the simulator.
add_library(${PROJECT_NAME}_sim_nodelets
  src/ros/sim_sensor_nodelet.cpp
  src/ros/joint_motion_nodelet.cpp
)
target_include_directories(${PROJECT_NAME}_sim_nodelets SYSTEM PRIVATE ${catkin_INCLUDE_DIRS})
target_compile_options(${PROJECT_NAME}_sim_nodelets PRIVATE ${VSC_WARNINGS})
target_link_libraries(${PROJECT_NAME}_sim_nodelets ${PROJECT_NAME}_sim ${PROJECT_NAME}_ros ${PROJECT_NAME}_core
  ${catkin_LIBRARIES})
endif()

# ---- Tools -----------------------------------------------------------------------------------------------
# The residual images of calibrate --report (OpenCV). Only the tools link it.
add_library(${PROJECT_NAME}_report STATIC src/tools/image_report.cpp)
target_include_directories(${PROJECT_NAME}_report SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_compile_options(${PROJECT_NAME}_report PRIVATE ${VSC_WARNINGS})
target_link_libraries(${PROJECT_NAME}_report ${PROJECT_NAME}_core opencv_core opencv_imgproc opencv_imgcodecs)

cmake_host_system_information(RESULT VSC_CORES QUERY NUMBER_OF_PHYSICAL_CORES)
cmake_host_system_information(RESULT VSC_CPU QUERY PROCESSOR_DESCRIPTION)
# The package's own directory, through the workspace's links: ../shared beside it holds the real frames.
get_filename_component(VSC_PACKAGE_XML "${PROJECT_SOURCE_DIR}/package.xml" REALPATH)
get_filename_component(VSC_PACKAGE_ROOT "${VSC_PACKAGE_XML}" DIRECTORY)
foreach(tool calibrate simulate bench model_info)
  add_executable(${tool} src/tools/${tool}.cpp)
  target_compile_options(${tool} PRIVATE ${VSC_WARNINGS})
  target_link_libraries(${tool} ${PROJECT_NAME}_core)
endforeach()
target_include_directories(calibrate SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(calibrate ${PROJECT_NAME}_report)
target_sources(bench PRIVATE src/tools/real_bench.cpp src/tools/workload_bench.cpp src/tools/mismatch_bench.cpp)
target_sources(calibrate PRIVATE src/tools/bag_frames.cpp)
target_link_libraries(calibrate ${PROJECT_NAME}_ros)
target_include_directories(bench SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(bench opencv_core opencv_imgcodecs)
target_link_libraries(bench ${PROJECT_NAME}_sim)
# The search timing (--search-timing) replays the core's own neighbour search.
target_include_directories(bench PRIVATE src)
target_link_libraries(simulate ${PROJECT_NAME}_sim)
target_compile_definitions(bench PRIVATE VSC_DEFAULT_URDF="${PROJECT_SOURCE_DIR}/urdf/sia5.urdf"
  VSC_DETAILED_URDF="${VSC_PACKAGE_ROOT}/../shared/data/real/lbr_med7_zed2i/robot/med7.urdf"
  VSC_MACHINE_DESCRIPTION="${CMAKE_SYSTEM_NAME} ${CMAKE_SYSTEM_PROCESSOR}, ${VSC_CPU}, ${VSC_CORES} cores")
if(NOT VSC_CORE_ONLY)
add_executable(demo_monitor src/tools/demo_monitor.cpp)
target_include_directories(demo_monitor SYSTEM PRIVATE ${catkin_INCLUDE_DIRS})
target_compile_options(demo_monitor PRIVATE ${VSC_WARNINGS})
target_link_libraries(demo_monitor ${PROJECT_NAME}_core ${catkin_LIBRARIES})
add_executable(publish_result src/ros/publish_result_node.cpp)
target_include_directories(publish_result SYSTEM PRIVATE ${catkin_INCLUDE_DIRS})
target_compile_options(publish_result PRIVATE ${VSC_WARNINGS})
target_link_libraries(publish_result ${PROJECT_NAME}_ros ${PROJECT_NAME}_core ${catkin_LIBRARIES})
endif()

install(TARGETS ${PROJECT_NAME}_core
  ARCHIVE DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
  LIBRARY DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
  RUNTIME DESTINATION ${CATKIN_GLOBAL_BIN_DESTINATION})
install(TARGETS calibrate simulate bench model_info
  RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
if(NOT VSC_CORE_ONLY)
  install(TARGETS ${PROJECT_NAME}_nodelets ${PROJECT_NAME}_sim_nodelets
    ARCHIVE DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
    LIBRARY DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
    RUNTIME DESTINATION ${CATKIN_GLOBAL_BIN_DESTINATION})
  install(TARGETS demo_monitor publish_result RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
endif()
install(DIRECTORY include/${PROJECT_NAME}/ DESTINATION ${CATKIN_PACKAGE_INCLUDE_DESTINATION})
install(DIRECTORY launch config urdf DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
install(FILES nodelet_plugins.xml DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
install(PROGRAMS scripts/rviz_config.sh DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION}/scripts)

# ---- Tests -----------------------------------------------------------------------------------------------
if(CATKIN_ENABLE_TESTING)
  find_package(rostest REQUIRED)
  set(VSC_TEST_DEFS VSC_SOURCE_DIR="${PROJECT_SOURCE_DIR}" VSC_TOOL_DIR="${CATKIN_DEVEL_PREFIX}/${CATKIN_PACKAGE_BIN_DESTINATION}")
  foreach(t test_robot_model test_meshes test_virtual_sensor test_simulator test_calibration test_result_io test_tools
            test_joint_state_buffer test_refinement test_intrinsics test_fuzz test_session)
    catkin_add_gtest(${t} test/${t}.cpp)
    target_compile_definitions(${t} PRIVATE ${VSC_TEST_DEFS})
    target_compile_options(${t} PRIVATE ${VSC_WARNINGS})
    target_link_libraries(${t} ${PROJECT_NAME}_core)
  endforeach()
  # The tests that render with the simulated Kinect V2.
  foreach(t test_simulator test_intrinsics test_tools)
    target_link_libraries(${t} ${PROJECT_NAME}_sim)
  endforeach()
  catkin_add_gtest(test_kd_search test/test_kd_search.cpp)
  target_compile_definitions(test_kd_search PRIVATE ${VSC_TEST_DEFS})
  target_compile_options(test_kd_search PRIVATE ${VSC_WARNINGS})
  target_link_libraries(test_kd_search ${PROJECT_NAME}_core)
  catkin_add_gtest(test_realistic_world test/test_realistic_world.cpp)
  target_compile_definitions(test_realistic_world PRIVATE ${VSC_TEST_DEFS})
  target_compile_options(test_realistic_world PRIVATE ${VSC_WARNINGS})
  target_link_libraries(test_realistic_world ${PROJECT_NAME}_sim ${PROJECT_NAME}_core)
  add_dependencies(test_tools calibrate simulate bench model_info)
  # The robot masks of a dataset for bench --real.
  target_include_directories(test_tools SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
  target_link_libraries(test_tools opencv_core opencv_imgcodecs)
  add_dependencies(test_fuzz calibrate)
  # The same false -Warray-bounds as registration.cpp (PCL's SVD estimation).
  set_source_files_properties(test/test_kd_search.cpp PROPERTIES COMPILE_OPTIONS "-Wno-array-bounds")

  if(NOT VSC_CORE_ONLY)
  add_rostest_gtest(test_nodelet_ros test/nodelet.test test/test_nodelet_ros.cpp)
  target_include_directories(test_nodelet_ros SYSTEM PRIVATE ${catkin_INCLUDE_DIRS})
  target_compile_definitions(test_nodelet_ros PRIVATE ${VSC_TEST_DEFS})
  target_compile_options(test_nodelet_ros PRIVATE ${VSC_WARNINGS})
  target_link_libraries(test_nodelet_ros ${PROJECT_NAME}_ros ${PROJECT_NAME}_core ${catkin_LIBRARIES})
  add_dependencies(test_nodelet_ros ${PROJECT_NAME}_nodelets)

  add_rostest_gtest(test_bag_ros test/bag.test test/test_bag_ros.cpp)
  target_include_directories(test_bag_ros SYSTEM PRIVATE ${catkin_INCLUDE_DIRS})
  target_compile_definitions(test_bag_ros PRIVATE ${VSC_TEST_DEFS})
  target_compile_options(test_bag_ros PRIVATE ${VSC_WARNINGS})
  target_link_libraries(test_bag_ros ${PROJECT_NAME}_ros ${PROJECT_NAME}_core ${catkin_LIBRARIES})
  add_dependencies(test_bag_ros ${PROJECT_NAME}_sim_nodelets calibrate)

  add_rostest_gtest(test_sim_cell_ros test/sim_cell.test test/test_sim_cell_ros.cpp)
  target_include_directories(test_sim_cell_ros SYSTEM PRIVATE ${catkin_INCLUDE_DIRS})
  target_compile_definitions(test_sim_cell_ros PRIVATE ${VSC_TEST_DEFS})
  target_compile_options(test_sim_cell_ros PRIVATE ${VSC_WARNINGS})
  target_link_libraries(test_sim_cell_ros ${PROJECT_NAME}_ros ${PROJECT_NAME}_core ${catkin_LIBRARIES})
  add_dependencies(test_sim_cell_ros ${PROJECT_NAME}_nodelets ${PROJECT_NAME}_sim_nodelets)

  add_rostest_gtest(test_publish_result_ros test/publish_result.test test/test_publish_result_ros.cpp)
  target_include_directories(test_publish_result_ros SYSTEM PRIVATE ${catkin_INCLUDE_DIRS})
  target_compile_definitions(test_publish_result_ros PRIVATE ${VSC_TEST_DEFS})
  target_compile_options(test_publish_result_ros PRIVATE ${VSC_WARNINGS})
  target_link_libraries(test_publish_result_ros ${PROJECT_NAME}_ros ${PROJECT_NAME}_core ${catkin_LIBRARIES}
                        ${VSC_YAML_LIBRARIES})
  add_dependencies(test_publish_result_ros publish_result)
  endif()
endif()
