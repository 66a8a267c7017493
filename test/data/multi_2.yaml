header:
  seq: 0
  stamp:
    secs: 0
    nsecs: 0
  frame_id: ''
name: [joint_s, joint_l, joint_e, joint_u, joint_r, joint_b, joint_t]
position: [1.2, 0.6, -1, 0.2, 1, -1.1, 0.8]
velocity: []
effort: []
---
