# Pioneer P3-AT (ARCOS over RS-232 at 9600 baud, or TCP to a simulator on port 8101) with its own
# webcam: higher, tilted down and wider than the Create's, so the map must be shared across
# camera heights, tilts and intrinsics. Facts: ../shared/protocols/robot-protocols.md section 2.
robot:
  kind: p3at
  name: p3at
  port: /dev/robot/base-p3at         # or socket://127.0.0.1:8101 for a simulator
  baud: 9600                         # ARIA's default host baud
  wheel_base_m: 0.588                # effective skid-steer base: 2 / DiffConvFactor 0.0034 per mm
  max_speed_m_s: 0.40                # MaxVelocity 1.2 m/s
  max_turn_rate_rad_s: 1.0           # MaxRVelocity 300 deg/s
  max_accel_m_s2: 0.3
  max_turn_accel_rad_s2: 1.5
  command_timeout_s: 0.5             # PULSE/VEL at least every 500 ms; ARCOS stops after 2 s
  connect_timeout_s: 5.0
camera:
  kind: v4l2
  device: /dev/robot/camera
  width: 320
  height: 240
  fps: 15
  fx: 255.0                          # ~64 degrees horizontal field of view
  fy: 256.0
  cx: 157.5
  cy: 123.0
  distortion: [-0.12, 0.04, 0.0, 0.0, 0.0]
  mount:
    height_m: 0.55
    tilt_deg: 10.0                   # looking down 10 degrees
    offset_x_m: 0.15
    offset_y_m: 0.0
pan:
  kind: phidget
  channel: 0
  min_deg: -100.0
  max_deg: 100.0
  speed_deg_s: 100.0
  accel_deg_s2: 400.0
  center_position: 90.0
  position_per_deg: -1.0
  failsafe_ms: 1000
map:
  file: /var/lib/onboard/map.sqlite
