# distant: an open landscape where almost everything is far away (8 .. 60 m), with a ground plane
# 1.6 m below the ring (the only near surface, at the bottom of the images).
#
# Parallax between the eyes is small here (at 10 m, 64 mm ipd: about 2.5 px on sim16's 3834-px
# panorama), so this scene checks the far field: orientation, vertical alignment and seams.
# Textures are coarse enough for the distance: at 60 m a sim16 pixel covers about 0.1 m.
# World frame of shared/spec/geometry.md (Y down, ring in y = 0).
scene:
  name: distant
  background: [0.55, 0.7, 0.9]
  light: { ambient: 0.5, diffuse: 0.5, direction: [0.5, -1.0, -0.3] }
objects:
  - name: horizon
    type: cylinder
    radius_m: 60.0
    height_m: 30.0
    position: [0, -13.4, 0]     # from 1.6 m below the ring up to 28.4 m above it
    texture: { type: noise, colors: [[0.3, 0.45, 0.3], [0.65, 0.75, 0.55]], max_frequency_per_m: 0.8, octaves: 4, seed: 8 }
  - name: ground
    type: plane
    position: [0, 1.6, 0]
    texture: { type: checker, colors: [[0.35, 0.3, 0.2], [0.55, 0.5, 0.35]], cell_m: 2.0, harmonics: 2 }
  - name: tower
    type: box
    position: [25.0, -5.0, -8.0]
    size_m: [4.0, 13.2, 4.0]
    texture: { type: stripes, colors: [[0.5, 0.5, 0.55], [0.8, 0.8, 0.85]], period_m: 1.5, direction: [0, 1, 0] }
  - name: tank
    type: cylinder
    position: [-12.0, -1.0, 14.0]
    radius_m: 3.0
    height_m: 5.2
    caps: true
    texture: { type: stripes, colors: [[0.8, 0.3, 0.2], [0.9, 0.85, 0.8]], period_m: 1.0, direction: [0, 1, 0] }
  - name: boulder
    type: sphere
    position: [6.0, 0.6, 7.0]
    radius_m: 1.0
    texture: { type: noise, colors: [[0.35, 0.33, 0.3], [0.6, 0.58, 0.52]], max_frequency_per_m: 3, seed: 2 }
  - name: balloon
    type: sphere
    position: [-20.0, -12.0, -30.0]
    radius_m: 2.5
    texture: { type: stripes, colors: [[0.9, 0.2, 0.2], [0.95, 0.9, 0.3]], period_m: 1.2, direction: [0, 0, 1] }
    motion: { velocity_m_s: [1.0, -0.2, 0.0], angular_velocity_deg_s: [0, 20, 0] }
  - name: sign
    type: disc
    position: [9.0, -0.5, -9.0]
    normal: [-1.0, 0.0, 1.0]
    radius_m: 1.2
    texture: { type: checker, colors: [[0.05, 0.05, 0.05], [0.95, 0.95, 0.95]], cell_m: 0.3 }
