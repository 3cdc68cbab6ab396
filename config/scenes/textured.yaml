# textured: the indoor room (indoor.yaml) with walls of fine, high-contrast noise (5 to 20 cycles
# per metre): a scene with the texture calibration from scene features needs, as a
# real room or set has it (omnicap calibrate extrinsics; docs/calibration.md).
scene:
  name: textured
  background: [0.0, 0.0, 0.0]
  light: { ambient: 0.55, diffuse: 0.45, direction: [0.3, -1.0, 0.2] }
objects:
  # The walls: a cylinder of radius 3.2 m around the rig, with floor and ceiling as its caps.
  - name: walls
    type: cylinder
    radius_m: 3.2
    height_m: 3.0
    caps: false
    texture:
      type: noise
      colors: [[0.55, 0.5, 0.42], [0.92, 0.88, 0.78]]
      max_frequency_per_m: 20
      octaves: 3
      seed: 11
      contrast: 1.6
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
  # Objects at 0.5 .. 3 m from the centre, all around the ring.
  - name: near_ball
    type: sphere
    position: [0.6, 0.05, 0.1]
    radius_m: 0.08
    texture: { type: checker, colors: [[0.8, 0.15, 0.1], [1.0, 0.9, 0.2]], cell_m: 0.03, harmonics: 2 }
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
  - name: table
    type: cylinder
    position: [1.2, 0.75, -1.4]
    radius_m: 0.45
    height_m: 0.06
    caps: true
    texture: { type: noise, colors: [[0.45, 0.3, 0.2], [0.7, 0.5, 0.3]], max_frequency_per_m: 25, octaves: 3, seed: 5 }
  - name: far_ball
    type: sphere
    position: [2.0, -0.3, 1.5]
    radius_m: 0.3
    texture: { type: noise, colors: [[0.1, 0.4, 0.15], [0.6, 0.9, 0.5]], max_frequency_per_m: 15, octaves: 3, seed: 3 }
  - name: poster
    type: box
    position: [-2.0, -0.3, -1.2]
    size_m: [0.02, 0.6, 0.5]
    rotation: { axis: [0, 1, 0], angle_deg: -30 }
    texture: { type: checker, colors: [[0.1, 0.1, 0.1], [0.95, 0.95, 0.95]], cell_m: 0.1, harmonics: 3 }
  # A dynamic object: a ball rolling past at 0.3 m/s, spinning.
  - name: rolling_ball
    type: sphere
    position: [0.2, 1.3, 1.8]
    radius_m: 0.2
    texture: { type: stripes, colors: [[0.9, 0.2, 0.5], [0.95, 0.95, 0.95]], period_m: 0.15, direction: [0, 0, 1] }
    motion: { velocity_m_s: [-0.3, 0, 0], angular_velocity_deg_s: [0, 0, 86] }
