"""The one tolerance table of the test suite. Every bound a test asserts is named here."""

TOL = {
    # camera model (float64 closed forms)
    "roundtrip_px": 1e-9,  # project(unproject(uv)) vs uv, pixels (issue 2)
    "ray": 1e-12,  # unit-ray identities
    "angle_rad": 1e-12,  # Theorem 1 / eq. 2 inverses
    "resolution_rel": 1e-6,  # eq. 10 vs finite-difference area ratio (FD step limits it)
    "jacobian_rel": 1e-6,  # analytic vs central-difference Jacobians
    "opencv_px": 1e-6,  # cv2.omnidir.projectPoints vs project
    "mirror_m": 1e-12,  # mirror points on the hyperboloid, reflection law (metres, unit vectors)
    # general camera and exports (issue 12)
    "eucm_fit_px": 1e-6,  # EUCM fitted to a camera it represents exactly: max residual, px
    "eucm_fit_rel": 1e-6,  # ... and its parameters vs the closed form
    "eucm_residual_rel": 0.25,  # stated fit residual vs re-measured on other pixels
    "sensor_same_frac": 1e-3,  # pixels differing between omni_analytic and omni_mei (as_mei)
    "corner_bias_calibrated_px": 0.06,  # cornerSubPix bias per board, distorted calibrated render
    "evaluate_calibrated_m": 0.005,  # evaluate on a calibrated rig: mean 3D error, metres
    # error model
    "first_order_rel": 1e-6,  # Theorem 2 vs propagation through eq. 12's Jacobian
    "linearization_rel": 2e-3,  # Theorem 2 vs real triangulation of rays turned by 1e-5 rad
    # Sec. VII.A reproduction (issue 2's bars)
    "paper_position_m": 0.005,
    "paper_axis": 0.002,
    "paper_eps": 0.002,
    # Claim 1: max over the edge vs max(E(O), E(W2))
    "claim1_rel": 1e-9,
    # renderer against the model (issue 4)
    "aov_bias_px": 0.01,  # mean offset of AOV hits from their pixel centres
    "corner_bias_axis_px": 0.01,  # cornerSubPix at labels, board on axis (pixel convention)
    "corner_bias_px": 0.02,  # same, off axis
    "corner_rms_px": 0.15,  # cornerSubPix scatter on rendered boards
    "corner_max_px": 0.3,
    "mode_shift_px": 0.01,  # mesh vs analytic, least-squares image shift
    "mode_corner_px": 0.03,  # mesh vs analytic, mean cornerSubPix difference
    # corner detection and calibration (issue 5)
    "detect_mean_px": 0.05,  # the goal, on 600 x 600 renders
    "detect_max_px": 0.2,
    "detect_bias_px": 0.01,
    "calib_eps_rel": 0.005,
    "calib_f_rel": 0.005,
    "calib_centre_px": 0.3,
    # real-style catadioptric calibration (issue 12.2-4, calibrate/synth.py images, 640 x 480)
    "synth_corner_px": 0.1,  # cornerSubPix on the synthetic 8-bit blurred noisy image vs truth
    "rim_px": 1.0,  # mirror circle found in the images vs the truth mask
    "calib_real_rms_px": 0.1,  # reprojection rms of a real-style set (measured 0.02-0.03)
    "calib_real_model_px": 0.3,  # fitted vs true projection over the mirror, mean (meas. ~0.1)
    "rig_t_m": 0.003,  # calibrate-rig relative translation vs truth (baseline 0.3 m)
    "rig_rot_rad": 0.003,  # relative rotation vs truth
    # search and covariance (issue 3)
    "cone_rad": 1e-12,  # smallest cone vs brute force
    "cov_fd_rel": 1e-7,  # analytic covariance vs central finite differences
    # datasets (issue 10)
    "dataset_depth_rel": 0.02,  # depth AOV at a labelled corner's pixel vs its distance
    # compiled kernels (optimize/_jit.py) against their numpy references (issue 9)
    "kernel_rel": 1e-12,  # E of Theorem 2
    # E through a calibrated camera's resolution_dir (sqrt det J J^T) vs eq. (10): 9e-16 seen
    "resolution_dir_rel": 1e-11,
    # covariance measures: numpy's dot (einsum) and stacked matmul do not sum in source order
    # (bitwise equal for ~half the points), and near-parallel rays amplify the last bits
    # through the mid-point Jacobian's 1/(ac - b^2): seen up to 4e-12; det amplifies them
    # further by its condition number
    "kernel_cov_rel": 1e-11,
    "kernel_det_rel": 1e-10,
    # design previews (issue 11)
    "preview_mm_rel": 1e-12,  # spec sheet identities (c^2 = a^2 + b^2, lens focal length)
    "preview_E_rel": 1e-12,  # E maps vs Theorem 2 at the same points
    "panorama_px": 1e-3,  # panorama remap tables (float32) vs the camera model's projection
    "nonblank_frac": 0.02,  # least fraction of non-background pixels in the 3D view's canvas
    "preview_mei_rel": 1e-12,  # E of a designed camera vs its Mei export (general path)
    # built (misassembled, non-central) cameras (issue 19)
    "built_ideal_px": 1e-9,  # BuiltCamera without errors vs OmniCamera, pixels
    "built_roundtrip_px": 1e-9,  # unproject -> a point on the ray -> project, pixels
    "built_ray": 1e-9,  # the same world ray (origin distance to the ray, metres; direction)
    "built_jacobian_rel": 1e-5,  # central-difference Jacobian vs a wider-step one
    "built_corner_px": 0.05,  # misassembled camera: renders vs forward model, mean (issue 19)
    "tolerance_linear_rel": 0.02,  # first-order sensitivity at h vs at h/4 (linearity)
    "calibrated_absorbed_m": 1e-7,  # central errors after an ideal calibration (2e-14 seen)
    # N cameras (issue 20)
    "all_views_pair_rel": 1e-12,  # E_av of two cameras vs Theorem 2 (measured 6e-15)
    "all_views_sphere_rel": 1e-9,  # no sampled direction above the ascent's maximum
    "all_views_sampling_rel": 2e-3,  # 40,000 sampled directions reach the maximum to this
    "multi_heuristic_gap": 0.02,  # greedy + refinement vs exhaustive, small rooms (0 measured)
    # calibration from renders of built cameras (test rig, 4 spp): the fraction of the nominal
    # model's mean 3D error left (0.12 seen), the calibrated model's mean pixel error over the
    # region (0.04-0.09 px seen) and the mean 3D error left as a multiple of the ideal rig's
    # own after calibration from renders (3.7x seen)
    "calib_renders_left_frac": 0.2,
    "calib_renders_px": 0.15,
    "calib_renders_floor_x": 6.0,
    # bench_realism's sensor settings (issue 16 item 7): noise asked for vs got through the
    # sensor and 8-bit sRGB (relative), rim 10-90 % width asked for vs measured (px; the
    # profile is sampled every 0.25 px)
    "realism_noise_rel": 0.03,
    "realism_rim_px": 0.5,
    # bench_realism --gap's image statistics on synthetic images of known statistics:
    # power-spectrum slope of 1/f^beta noise (absolute; -2.08 measured for -2 through 64 px
    # Hann tiles), 16 px block std of Gaussian noise (relative; 9.98 for 10 DN)
    "gap_ps_slope": 0.2,
    "gap_block_std_rel": 0.03,
    # path_noise (issue 16 item 5): the median relative error against a 16x reference over
    # what the stated noise predicts (relative; measured 0.6 % and 9 % on the two cameras;
    # the estimate is a median of per-pixel spreads from a few rounds, and path-tracing
    # errors are not normal)
    "path_noise_rel": 0.2,
    # panoramas: lookup vs the model's projection (px); rectified triangulation (metres)
    "pano_px": 1e-6,
    "rectified_m": 1e-9,
    # optics (tests/test_optics.py): bloom's energy against the input's (relative, float64
    # FFT); a dot's centroid moved by chromatic aberration / kept by symmetric blurs (px;
    # bilinear resampling); a blur's measured sigma against the stated one (relative: the
    # polar resampling and the level blend)
    "bloom_energy_rel": 1e-9,
    "optics_centroid_px": 0.05,
    "optics_sigma_rel": 0.15,
    # the denoiser's error against a long-spp reference over the noisy render's (at most;
    # measured 0.67 at 64 px, 0.47 at 128 px: small images are mostly fine texture)
    "denoise_gain": 0.8,
}
