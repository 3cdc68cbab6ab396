# omnicapd's config as installed (/etc/omnicap/omnicapd.yaml); docs/daemon.md describes every
# field. Relative paths are relative to this file's folder.
rig: rig.yaml            # the installed rig: the built-in sim16; replace it with your rig's
simulate: true           # every camera on the sim until the rig file names real cameras
cameras:
  fps: 30
  pixel_format: Mono8
recording:
  dir: /var/lib/omnicap/takes   # the unit's only writable directory (ReadWritePaths)
preview:
  enabled: true
  scale: 0.25
  rate_hz: 2
api:
  address: 127.0.0.1:8741
