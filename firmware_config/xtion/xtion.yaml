# Asus Xtion (PrimeSense PS1080, USB vendor 1d27) as semloc uses it.
# camera_node reads width/height/fps from rosparam (~width, ~height, ~fps);
# these are the values robot.launch relies on, and the modes the device
# offers through OpenNI2.
device:
  usb_vendor: "1d27"          # ASUSTeK / PrimeSense
  usb_products: ["0600", "0601", "0609"]  # Xtion, Xtion PRO LIVE, Xtion 2 variants
  openni2_uri: "#1"           # first device; or the URI/serial (see `lsusb -v -d 1d27:`)
streams:
  color:
    mode: {width: 640, height: 480, fps: 30, pixel_format: rgb8}
    alternatives:
      - {width: 320, height: 240, fps: 30, pixel_format: rgb8}
      - {width: 640, height: 480, fps: 15, pixel_format: rgb8}
  depth:
    mode: {width: 640, height: 480, fps: 30, pixel_format: depth_1_mm}
    alternatives:
      - {width: 320, height: 240, fps: 30, pixel_format: depth_1_mm}
      - {width: 320, height: 240, fps: 60, pixel_format: depth_1_mm}
registration: depth_to_color   # depth pixels registered to the colour image
frame_sync: true               # colour and depth frames share a stamp
mirroring: false
auto_exposure: true
auto_white_balance: true
# Nominal intrinsics at VGA (58° horizontal FOV), used when a recording or the
# device gives none (semloc.drivers.CameraIntrinsics.xtion).
intrinsics_vga: {fx: 570.3, fy: 570.3, cx: 319.5, cy: 239.5}
