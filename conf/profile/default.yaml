# @package _global_
# A laptop CPU: the paper's settings where they fit, 640x480 scans.
profile: default
resolution:
  width: 640
  height: 480
scan:
  frames: 90
splat:
  # measured on cucumber_basket_s0 (held-out keyframes 26-32 at 344 px): without the appearance
  # model held-out 20.8 dB raw / 26.4 dB exposure-matched (SSIM 0.918), planning views 23.0 dB,
  # depth error 2.5 mm; with it (learned SH-2 background, per-frame exposure, clamped render)
  # 21.0 raw / 27.6 dB matched (SSIM 0.927), planning views 23.7 dB, depth error 2.4 mm. The scan's
  # auto-exposure (gains 0.8-1.2) is unpredictable for an unseen frame: `psnr` is exposure-matched
  # (per-channel least-squares gain per frame), `psnr_raw` is not. With the numba training backend
  # (the default on CPU) this fit takes 285 s of CPU on one thread (torch: ~950 ms/step at the end,
  # numba ~310; bench/results/splat_default_fit.md): 27.5 dB matched, SSIM 0.927, depth 2.6 mm.
  # Training at 320 px instead of 240 (bench/results/splat_levers.md; 45 % of the 240 px fit's
  # held-out error sat on the 10 % of pixels at edges, and 240 px caps a 344 px frame at 31.6 dB):
  # cucumber_basket_s0 28.84 dB matched / 21.49 raw, SSIM 0.939, depth 3.13 mm, chamfer 2.7 mm,
  # 427 s CPU;
  # water_plant_s0 28.60 / 21.08 dB, SSIM 0.936, depth 2.85 mm, chamfer 2.0 mm, 400 s CPU.
  train_width: 320
  eval_width: 344
  # 5,000 grey seeds above the table (SfM put 35 of 10,710 points near play_drum_s0's drum, so its
  # surfels grew out of the table's and sat 1-2 cm behind its walls along the rays). Measured on
  # play_drum_s0 / water_plant_s0 (same poses, one fit each): held-out 28.74 -> 28.90 / 28.84 ->
  # 28.87 dB, median depth error 3.05 -> 2.6 / 2.87 -> 2.62 mm; twin drum F@5mm 0.50 -> 0.65,
  # chamfer 7.8 -> 5.3 mm; plant pot F 0.67 -> 0.63, centroid 4.7 -> 2.9 mm; stick and cup the same.
  init_above_table: 5000
  train:
    iterations: 1000
    densify_until_iter: 600
    max_gaussians: 20000
    reg_from_iter: 500
    learn_background: true
    bg_sh_degree: 2
    exposure: true
    clamp_render: true
