# ground truth: pose of the cloud's optical frame in base_link (m, rad)
parent_frame: base_link
child_frame: camera_optical
translation: [1.55, 0.65, 0.95]
rotation_xyzw: [0.4440227197, 0.6956995242, -0.4759809085, -0.3037896824]
rpy: [-1.941539279, -0, 2.005466542]
xyz_rpy: "1.55 0.65 0.95 -1.941539279 -0 2.005466542"
seed: 11
noise: true
