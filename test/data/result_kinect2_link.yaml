# virtual_sensor_calibration result: the pose of child_frame in parent_frame (metres, radians)
parent_frame: base_link
child_frame: kinect2_link
translation: [1.0713, 0.2587, 0.4061]
rotation_xyzw: [0.143318319, -0.024128955, -0.988823968, 0.033238738]
rpy: [0.0597, 0.2857, -3.0658]
converged: true
rmse_m: 0.00231
inlier_ratio: 0.83
frame_count: 3
stamp: "2026-12-13T19:30:00Z"
