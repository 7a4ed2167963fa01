# The GP3Net observation O = [O_c; O_p; O_f; O_m] (gp3_ros/observation; channel table in
# msg_docs/observation_channels.md). Every key is optional in a user file: missing keys keep
# these defaults. Default layout = the paper's 21 BEV input channels:
#   O_c  3: road, route, lane_boundaries                               (Roach's 3 context masks)
#   O_p 12: vehicles x4, pedestrians x4, lights(+stop signs) x4 frames  (t-1.2, -0.8, -0.4 s, now)
#   O_f  6: future occupancy of vehicles + pedestrians, t+0.4 .. t+2.4 s (predictor horizon 7)
# Deviations from the paper / Roach (why in msg_docs/observation_channels.md):
#   - past frames 0.4 s apart as the paper states (Roach: 0.5 s);
#   - O_f holds 6 of the 7 predicted steps so that 3 + 12 + 6 = 21 (the paper's first conv);
#   - pedestrians are drawn in O_f too (paper: vehicles; set future.classes: [vehicle]);
#   - stop signs share the lights channel at their own intensity (Roach-style).
# crop geometry
bev:
  width_px: 192  # crop width (px)
  height_px: 192  # crop height (px)
  px_per_m: 5.0  # resolution (px per metre)
  ego_from_bottom_m: 8.0  # distance of the ego box centre above the bottom edge (m)
# static map rasterisation
static_map:
  lane_marking_width_m: 0.6  # drawn width of a lane marking (m; 3 px at 5 px/m stays connected when the crop rotates)
  dash_length_m: 3.0  # length of one dash of a broken lane boundary (m)
  dash_gap_m: 3.0  # gap between dashes of a broken lane boundary (m)
  tile_px: 512  # side of one raster tile (px); empty tiles are not stored
  max_decoded_mb: 64.0  # LRU budget of decoded tiles in memory (MiB)
  margin_m: 5.0  # margin around the network's bounding box (m)
# O_c context masks
context:
  route_width_m: 3.0  # drawn width of the mission route polyline (m)
  lane_solid_value: 255  # lane-boundary channel value of solid boundaries
  lane_broken_value: 127  # lane-boundary channel value of broken boundaries
  sidewalks: false  # add a sidewalk/crossing channel to O_c (not in the paper)
# O_p past masks
past:
  frames: 4  # k: past frames in O_p (now included)
  stride_steps: 4  # simulation steps between past frames (4 x 0.1 s = 0.4 s)
  vehicle_min_size_m: 1.0  # vehicle boxes are drawn at least this long/wide (m)
  pedestrian_min_size_m: 1.0  # pedestrian boxes at least this size (m): visible
  stop_line_width_m: 1.0  # drawn width of light and stop-sign lines (m)
  green_value: 80  # lights channel value of a green light
  yellow_value: 170  # lights channel value of a yellow light
  red_value: 255  # lights channel value of a red light
  stop_sign_value: 210  # lights channel value of a stop-sign line
  stop_signs_channel: false  # stop signs get their own channel per frame instead of sharing the lights channel
# O_f future occupancy masks
future:
  steps: 6  # future masks rendered: predicted steps 1..steps (0.4 s apart)
  classes: [vehicle, pedestrian]  # agent classes drawn in O_f (vehicle, pedestrian)
  separate_classes: false  # one mask per class and step instead of one per step
  sigma_floor_px: 4.0  # smallest Gaussian sigma (px); 4 px = 0.8 m at 5 px/m
  sigma_scale: 1.0  # sigma_px = max(floor, sigma_m * px_per_m * sigma_scale)
  truncate_sigmas: 3.0  # patch radius in sigmas (zero beyond)
  modes: most_likely  # most_likely: the paper's most probable trajectory; weighted: every mode, peak scaled by prob / max prob
# trajectory prediction input
prediction:
  history_length: 8  # observed positions per agent fed to the predictor (3.2 s)
  stride_steps: 4  # simulation steps between history samples (0.4 s)
  range_m: 50.0  # only agents within this distance of the ego are predicted (m)
  every_steps: 4  # predict every this many 0.1 s steps (4 = 0.4 s, the cadence of the predictor's inputs; 1 = every step); in between the last prediction is interpolated in time
  lag_steps: 0  # O_f of a step draws the prediction of the cadence step at or before this many steps earlier, advanced to now (0: a prediction step draws its own fresh prediction, what the shipped policies were trained on; 1: the previous one, 0.1 s older, so that the stack predicts off the command's critical path)
  # constant-velocity predictor (default and fallback)
  baseline:
    horizon: 7  # prediction steps of dt (7 x 0.4 s = 2.8 s)
    sigma0: 0.3  # position std at the first predicted step offset (m)
    sigma_growth: 0.6  # growth of the position std per second of horizon (m/s)
