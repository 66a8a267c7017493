# ground truth: pose of the cloud's optical frame in base_link (m, rad)
parent_frame: base_link
child_frame: camera_optical
translation: [0.8, 0.5, 0.9]
rotation_xyzw: [-0.815582744, 0, -0, 0.5786404649]
rpy: [-1.907471146, -0, -0]
xyz_rpy: "0.8 0.5 0.9 -1.907471146 -0 -0"
seed: 31
noise: true
