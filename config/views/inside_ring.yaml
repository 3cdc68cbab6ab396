# A perspective view from inside the sim16 ring (omnicap ibr --frames DIR --view this), 10 cm
# forward of the centre, looking towards azimuth 30 degrees (phi = azimuth + 90, geometry.md's
# ring against Ichimura's convention), 70 degrees wide. Format: docs/ibr-format.md.
tx: 0.0866
tz: -0.05
phi_deg: 120
f_px: 457
width: 640
height: 480
focal_surface: { depth_m: 2.5 }
