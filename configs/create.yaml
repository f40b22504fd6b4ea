# iRobot Create (the 2007 "Create 1", Open Interface v2) with a 320x240 Philips webcam on a Phidget
# RC servo, as in Erinc & Carpin 2009. For a Create 2 (Roomba 600 OI) use configs/create2.yaml.
# Facts: ../shared/protocols/robot-protocols.md section 1 (57600 8N1, wheel base 0.258 m, 0.5 m/s).
robot:
  kind: create1
  name: create
  port: /dev/robot/base-create       # udev name (systemd/99-onboard.rules); or /dev/ttyUSB0
  baud: 57600                        # Create 1 default at power-up
  wheel_base_m: 0.258
  max_speed_m_s: 0.30                # hardware limit 0.5 m/s; indoors, with a camera, slower
  max_turn_rate_rad_s: 1.0
  max_accel_m_s2: 0.5
  max_turn_accel_rad_s2: 2.0
  command_timeout_s: 0.5             # the Create has no motion watchdog: the host stops it
  connect_timeout_s: 3.0
camera:
  kind: v4l2
  device: /dev/robot/camera
  width: 320
  height: 240
  fps: 15
  fx: 290.0                          # ~58 degrees horizontal field of view
  fy: 290.0
  cx: 160.0
  cy: 120.0
  distortion: [-0.08, 0.02, 0.0, 0.0, 0.0]
  mount:
    height_m: 0.30
    tilt_deg: 0.0
    offset_x_m: 0.08                 # pan axis 8 cm ahead of the wheel axle
    offset_y_m: 0.0
pan:
  kind: phidget
  serial_number: -1
  channel: 0
  min_deg: -90.0
  max_deg: 90.0
  speed_deg_s: 120.0
  accel_deg_s2: 600.0
  center_position: 90.0              # RCServo position (0..180) that points the camera forward
  position_per_deg: -1.0             # servo position grows clockwise seen from above: + pan is left
  failsafe_ms: 1000
map:
  file: /var/lib/onboard/map.sqlite
