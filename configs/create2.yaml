# iRobot Create 2 (Roomba 600 Open Interface): 115200 8N1, wheel base 0.235 m, encoder odometry.
# Facts: ../shared/protocols/robot-protocols.md section 1. Camera and servo as on the Create 1.
robot:
  kind: create2
  name: create2
  port: /dev/robot/base-create
  baud: 115200
  wheel_base_m: 0.235
  max_speed_m_s: 0.30
  max_turn_rate_rad_s: 1.0
  max_accel_m_s2: 0.5
  max_turn_accel_rad_s2: 2.0
  command_timeout_s: 0.5
camera:
  kind: v4l2
  device: /dev/robot/camera
  width: 320
  height: 240
  fps: 15
  fx: 290.0
  fy: 290.0
  cx: 160.0
  cy: 120.0
  distortion: [-0.08, 0.02, 0.0, 0.0, 0.0]
  mount:
    height_m: 0.30
    tilt_deg: 0.0
    offset_x_m: 0.08
pan:
  kind: phidget
  center_position: 90.0
  position_per_deg: -1.0
map:
  file: /var/lib/onboard/map.sqlite
