# sim16: the built-in default rig of omnicap (compiled into the library; default_rig()).
#
# 16 simulated cameras evenly spaced on a ring of radius 0.20 m, each looking outward along its
# ring angle alpha_deg = 0, 22.5, ..., 337.5 degrees. Every camera is an ideal 1024 x 1024 pinhole
# with an 80 degree horizontal field of view: fx = fy = 512 / tan(40 deg) = 610.1778394082355 px,
# principal point at the image centre (511.5, 511.5) in OpenCV's pixel-centre convention.
# No lens distortion, and no `pose` entries: every camera sits at its ideal pose
# (shared/spec/geometry.md, Eq. 2). The `sim` driver renders the images.
#
# Format: shared/spec/interfaces.md, "Rig file (YAML)". Check a rig with `omnicap rig check`.
rig:
  name: sim16
  radius_m: 0.20
  ideal: { width: 1024, height: 1024, fx: 610.1778394082355, fy: 610.1778394082355, cx: 511.5, cy: 511.5 }
cameras:
  - id: cam00
    alpha_deg: 0.0
    source: { driver: sim, device: "" }
    intrinsics: { width: 1024, height: 1024, fx: 610.1778394082355, fy: 610.1778394082355, cx: 511.5, cy: 511.5 }
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  - id: cam01
    alpha_deg: 22.5
    source: { driver: sim, device: "" }
    intrinsics: { width: 1024, height: 1024, fx: 610.1778394082355, fy: 610.1778394082355, cx: 511.5, cy: 511.5 }
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  - id: cam02
    alpha_deg: 45.0
    source: { driver: sim, device: "" }
    intrinsics: { width: 1024, height: 1024, fx: 610.1778394082355, fy: 610.1778394082355, cx: 511.5, cy: 511.5 }
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  - id: cam03
    alpha_deg: 67.5
    source: { driver: sim, device: "" }
    intrinsics: { width: 1024, height: 1024, fx: 610.1778394082355, fy: 610.1778394082355, cx: 511.5, cy: 511.5 }
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  - id: cam04
    alpha_deg: 90.0
    source: { driver: sim, device: "" }
    intrinsics: { width: 1024, height: 1024, fx: 610.1778394082355, fy: 610.1778394082355, cx: 511.5, cy: 511.5 }
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  - id: cam05
    alpha_deg: 112.5
    source: { driver: sim, device: "" }
    intrinsics: { width: 1024, height: 1024, fx: 610.1778394082355, fy: 610.1778394082355, cx: 511.5, cy: 511.5 }
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  - id: cam06
    alpha_deg: 135.0
    source: { driver: sim, device: "" }
    intrinsics: { width: 1024, height: 1024, fx: 610.1778394082355, fy: 610.1778394082355, cx: 511.5, cy: 511.5 }
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  - id: cam07
    alpha_deg: 157.5
    source: { driver: sim, device: "" }
    intrinsics: { width: 1024, height: 1024, fx: 610.1778394082355, fy: 610.1778394082355, cx: 511.5, cy: 511.5 }
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  - id: cam08
    alpha_deg: 180.0
    source: { driver: sim, device: "" }
    intrinsics: { width: 1024, height: 1024, fx: 610.1778394082355, fy: 610.1778394082355, cx: 511.5, cy: 511.5 }
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  - id: cam09
    alpha_deg: 202.5
    source: { driver: sim, device: "" }
    intrinsics: { width: 1024, height: 1024, fx: 610.1778394082355, fy: 610.1778394082355, cx: 511.5, cy: 511.5 }
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  - id: cam10
    alpha_deg: 225.0
    source: { driver: sim, device: "" }
    intrinsics: { width: 1024, height: 1024, fx: 610.1778394082355, fy: 610.1778394082355, cx: 511.5, cy: 511.5 }
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  - id: cam11
    alpha_deg: 247.5
    source: { driver: sim, device: "" }
    intrinsics: { width: 1024, height: 1024, fx: 610.1778394082355, fy: 610.1778394082355, cx: 511.5, cy: 511.5 }
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  - id: cam12
    alpha_deg: 270.0
    source: { driver: sim, device: "" }
    intrinsics: { width: 1024, height: 1024, fx: 610.1778394082355, fy: 610.1778394082355, cx: 511.5, cy: 511.5 }
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  - id: cam13
    alpha_deg: 292.5
    source: { driver: sim, device: "" }
    intrinsics: { width: 1024, height: 1024, fx: 610.1778394082355, fy: 610.1778394082355, cx: 511.5, cy: 511.5 }
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  - id: cam14
    alpha_deg: 315.0
    source: { driver: sim, device: "" }
    intrinsics: { width: 1024, height: 1024, fx: 610.1778394082355, fy: 610.1778394082355, cx: 511.5, cy: 511.5 }
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  - id: cam15
    alpha_deg: 337.5
    source: { driver: sim, device: "" }
    intrinsics: { width: 1024, height: 1024, fx: 610.1778394082355, fy: 610.1778394082355, cx: 511.5, cy: 511.5 }
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
