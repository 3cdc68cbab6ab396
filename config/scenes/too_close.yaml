# too_close: a room like indoor.yaml with one ball inside sim16's minimum visible depth.
#
# sim16 (16 cameras, r = 0.20 m, 80 deg hfov) sees every direction with two adjacent cameras only
# beyond 0.4275 m from the ring centre (`omnicap analyze coverage`, Schroers Eq. 17). The ball
# `intruder` spans 0.28 .. 0.38 m from the centre, between cam00 and cam01 (azimuth 11.25 deg):
# parts of it are seen by one camera only, so view interpolation ghosts there. Everything else is
# at least 1 m away. World frame of shared/spec/geometry.md (Y down, ring in y = 0).
scene:
  name: too_close
  background: [0.0, 0.0, 0.0]
  light: { ambient: 0.6, diffuse: 0.4, direction: [-0.2, -1.0, 0.3] }
objects:
  - name: intruder
    type: sphere
    position: [0.3236, 0.0, -0.0644]   # 0.33 m from the centre at azimuth 11.25 deg
    radius_m: 0.05
    texture: { type: checker, colors: [[0.9, 0.1, 0.1], [1.0, 1.0, 0.85]], cell_m: 0.015, harmonics: 2 }
  - name: walls
    type: cylinder
    radius_m: 4.0
    height_m: 3.2
    caps: true
    texture: { type: noise, colors: [[0.4, 0.45, 0.5], [0.85, 0.88, 0.9]], max_frequency_per_m: 5, octaves: 4, seed: 21 }
  - name: column
    type: cylinder
    position: [1.2, 0.0, -0.8]
    radius_m: 0.12
    height_m: 3.2
    texture: { type: stripes, colors: [[0.15, 0.15, 0.2], [0.8, 0.75, 0.6]], period_m: 0.25, direction: [0, 1, 0] }
  - name: cube
    type: box
    position: [-1.5, 0.4, 0.9]
    size_m: [0.6, 0.6, 0.6]
    rotation: { axis: [0.3, 1, 0.1], angle_deg: 35 }
    texture: { type: checker, colors: [[0.2, 0.3, 0.7], [0.9, 0.9, 0.95]], cell_m: 0.1 }
  - name: ball
    type: sphere
    position: [0.3, -0.4, 2.0]
    radius_m: 0.35
    texture: { type: noise, colors: [[0.2, 0.5, 0.2], [0.7, 0.95, 0.6]], max_frequency_per_m: 12, seed: 4 }
