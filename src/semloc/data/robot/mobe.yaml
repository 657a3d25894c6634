# MOB-E's base profile: a differential robot with an Asus Xtion (paper §V).
# Read by semloc.bridge.motion.load_profile (the bridge clamps every teleop
# command to these limits; `semloc teleop` clamps too). Units: m/s, rad/s,
# m/s^2, rad/s^2, s. Only these keys are allowed; all must be positive.
# The paper gives no figures for MOB-E: these are conservative limits for an
# indoor differential base of its class; measure yours and edit.
name: MOB-E
drive: differential
max_linear: 0.5          # forward/backward speed limit
max_angular: 1.5         # turn rate limit
max_linear_accel: 0.8    # linear acceleration limit
max_angular_accel: 2.5   # angular acceleration limit
deadman_timeout: 0.5     # zero velocity after this long without a command
