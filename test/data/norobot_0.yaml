header:
  seq: 0
  stamp:
    secs: 0
    nsecs: 0
  frame_id: ''
name: [joint_s, joint_l, joint_e, joint_u, joint_r, joint_b, joint_t]
position: [0.3, 0.4, 0.2, 0.6, 0.3, -0.5, 0.2]
velocity: []
effort: []
---
