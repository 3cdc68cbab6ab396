# moving: the indoor room with motion, for the temporal reuse of the renderer (issue 31).
#
# A person-sized figure (a body of 1.45 m and a head, 1.7 m tall) walks past the rig at 1.2 m/s
# on the line x = 1.0 m: 1.56 m from the centre at t = 0, 1.0 m (its nearest, azimuth 0) at
# t = 1 s, 1.56 m again at t = 2 s, turning a little as people do. A ball rolls along the far
# wall at 0.5 m/s, 2.7 m away. Everything else stands still, so most of each set is as it was
# the set before: what the renderer may keep. At 30 fps the figure moves 4 cm a set (about 2.3
# degrees of azimuth at its nearest), the far ball 1.7 cm.
#
# World frame of shared/spec/geometry.md: metres, origin at the ring centre, Y down (the floor is
# at y = +1.5, the ceiling at y = -1.5), the ring in y = 0; azimuth 0 looks along +X, 90 degrees
# along -Z. Band-limited textures as in indoor.yaml.
# Render: omnicap sim render --scene config/scenes/moving.yaml --out /tmp/moving
scene:
  name: moving
  background: [0.0, 0.0, 0.0]
  light: { ambient: 0.55, diffuse: 0.45, direction: [0.3, -1.0, 0.2] }
objects:
  - name: walls
    type: cylinder
    radius_m: 3.2
    height_m: 3.0
    caps: false
    texture:
      type: noise
      colors: [[0.55, 0.5, 0.42], [0.92, 0.88, 0.78]]
      max_frequency_per_m: 6
      octaves: 4
      seed: 11
  - name: floor
    type: disc
    position: [0, 1.5, 0]
    radius_m: 3.2
    texture: { type: checker, colors: [[0.25, 0.22, 0.2], [0.75, 0.7, 0.62]], cell_m: 0.25, harmonics: 4 }
  - name: ceiling
    type: disc
    position: [0, -1.5, 0]
    radius_m: 3.2
    texture: { type: stripes, colors: [0.85, 0.95], period_m: 0.4, direction: [1, 0, 1] }
  - name: crate
    type: box
    position: [-0.4, 0.6, -1.1]
    size_m: [0.5, 0.5, 0.5]
    rotation: { axis: [0, 1, 0], angle_deg: 25 }
    texture:
      type: sinusoids
      colors: [[0.35, 0.22, 0.1], [0.8, 0.6, 0.35]]
      waves:
        - { direction: [1, 0, 0], frequency_per_m: 8, amplitude: 0.3 }
        - { direction: [0, 1, 0.2], frequency_per_m: 20, amplitude: 0.12, phase_deg: 40 }
  - name: pillar
    type: cylinder
    position: [-1.6, 0.0, 1.2]
    radius_m: 0.15
    height_m: 3.0
    texture: { type: stripes, colors: [[0.2, 0.3, 0.6], [0.7, 0.8, 0.95]], period_m: 0.2, direction: [0, 1, 0], harmonics: 3 }
  - name: poster
    type: box
    position: [-2.0, -0.3, -1.2]
    size_m: [0.02, 0.6, 0.5]
    rotation: { axis: [0, 1, 0], angle_deg: -30 }
    texture: { type: checker, colors: [[0.1, 0.1, 0.1], [0.95, 0.95, 0.95]], cell_m: 0.1, harmonics: 3 }
  # The walker: body and head move together (the same motion from positions 0.78 m apart).
  - name: walker_body
    type: cylinder
    position: [1.0, 0.775, 1.2]
    radius_m: 0.18
    height_m: 1.45
    caps: true
    texture: { type: noise, colors: [[0.15, 0.25, 0.45], [0.55, 0.65, 0.85]], max_frequency_per_m: 14, octaves: 3, seed: 8 }
    motion: { velocity_m_s: [0, 0, -1.2], angular_velocity_deg_s: [0, 10, 0] }
  - name: walker_head
    type: sphere
    position: [1.0, -0.06, 1.2]
    radius_m: 0.11
    texture: { type: checker, colors: [[0.75, 0.55, 0.45], [0.95, 0.8, 0.7]], cell_m: 0.04, harmonics: 2 }
    motion: { velocity_m_s: [0, 0, -1.2] }
  - name: far_ball
    type: sphere
    position: [-2.4, -0.3, 1.1]
    radius_m: 0.3
    texture: { type: noise, colors: [[0.1, 0.4, 0.15], [0.6, 0.9, 0.5]], max_frequency_per_m: 15, octaves: 3, seed: 3 }
    motion: { velocity_m_s: [0, 0, -0.5], angular_velocity_deg_s: [0, 0, 20] }
