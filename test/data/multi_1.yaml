header:
  seq: 0
  stamp:
    secs: 0
    nsecs: 0
  frame_id: ''
name: [joint_s, joint_l, joint_e, joint_u, joint_r, joint_b, joint_t]
position: [-0.9, -0.3, 0.8, 1.1, -0.6, 0.9, -0.4]
velocity: []
effort: []
---
